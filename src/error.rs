//! Typed errors of the library. Each module has its own error enum naming the bad
//! value; [`Error`](enum@Error) is the parameter error of the noise laws and
//! barriers, and converts every module's error (`?` into `drcbf::Result`) for
//! callers that handle everything in one place.

use thiserror::Error;

/// Any error of the library.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum Error {
    /// A parameter outside its valid range, named with its value (noise laws,
    /// barrier specifications).
    #[error("invalid parameter `{name}` = {value}: {reason}")]
    InvalidParameter {
        /// Parameter name as the user spells it.
        name: &'static str,
        /// The offending value, formatted.
        value: String,
        /// What the valid range is.
        reason: &'static str,
    },
    /// Dynamics parameters.
    #[error(transparent)]
    Dynamics(#[from] crate::dynamics::DynamicsError),
    /// The risk layer.
    #[error(transparent)]
    Risk(#[from] crate::risk::RiskError),
    /// Differentiation through a convex program.
    #[error(transparent)]
    DiffOpt(#[from] crate::diffopt::DiffOptError),
    /// Filter configuration or step.
    #[error(transparent)]
    Filter(#[from] crate::filter::FilterError),
    /// A caller's sampler.
    #[error(transparent)]
    Sampler(#[from] crate::filter::SamplerError),
    /// A scenario file or override.
    #[error(transparent)]
    Scenario(#[from] crate::scenario::ScenarioError),
    /// Writing an output file.
    #[error(transparent)]
    Output(#[from] crate::fsio::OutputError),
    /// MuJoCo models and plants.
    #[cfg(feature = "mujoco")]
    #[error(transparent)]
    Sim(#[from] crate::sim::SimError),
    /// A MuJoCo episode.
    #[cfg(feature = "mujoco")]
    #[error(transparent)]
    Episode(#[from] crate::episode::EpisodeError),
    /// A batch of episodes.
    #[error(transparent)]
    Batch(#[from] crate::batch::BatchError),
    /// A Rerun recording.
    #[cfg(feature = "rerun")]
    #[error(transparent)]
    Record(#[from] crate::record::RecordError),
}

/// Result alias of the library.
pub type Result<T, E = Error> = std::result::Result<T, E>;
