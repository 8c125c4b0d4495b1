//! What stops an episode before it starts, or interrupts it.

use thiserror::Error;

use crate::SimError;

/// Errors that stop an episode before it starts.
#[derive(Debug, Error)]
pub enum EpisodeError {
    /// The model could not be loaded or does not fit the scenario.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The filter configuration is invalid.
    #[error(transparent)]
    Filter(#[from] drcbf_core::filter::FilterError),
    /// The scenario and model disagree.
    #[error("{0}")]
    Mismatch(String),
    /// The observer asked the loop to stop (Ctrl-C in the Python package); the
    /// episode has no summary.
    #[error("interrupted")]
    Interrupted,
}
