//! One error for callers that handle everything in one place. Each module has its
//! own error enum naming the bad value; [`Error`](enum@Error) converts every one of
//! them (`?` into `drcbf::Result`), and the parameter error of the noise laws and
//! barriers ([`drcbf_core::ParamError`]) into [`Error::InvalidParameter`].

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
    Dynamics(#[from] drcbf_core::dynamics::DynamicsError),
    /// The risk layer.
    #[error(transparent)]
    Risk(#[from] drcbf_core::risk::RiskError),
    /// Differentiation through a convex program.
    #[error(transparent)]
    DiffOpt(#[from] drcbf_core::diffopt::DiffOptError),
    /// Filter configuration or step.
    #[error(transparent)]
    Filter(#[from] drcbf_core::filter::FilterError),
    /// A caller's sampler.
    #[error(transparent)]
    Sampler(#[from] drcbf_core::filter::SamplerError),
    /// A scenario file or override.
    #[error(transparent)]
    Scenario(#[from] drcbf_core::scenario::ScenarioError),
    /// Writing an output file.
    #[error(transparent)]
    Output(#[from] drcbf_core::fsio::OutputError),
    /// MuJoCo models and plants.
    #[cfg(feature = "mujoco")]
    #[error(transparent)]
    Sim(#[from] drcbf_sim::SimError),
    /// A MuJoCo episode.
    #[cfg(feature = "mujoco")]
    #[error(transparent)]
    Episode(#[from] drcbf_sim::episode::EpisodeError),
    /// A batch of episodes.
    #[error(transparent)]
    Batch(#[from] drcbf_core::batch::BatchError),
    /// A Rerun recording.
    #[cfg(feature = "rerun")]
    #[error(transparent)]
    Record(#[from] drcbf_record::RecordError),
    /// An application service: scenario loading, a run, the falsifier.
    #[cfg(feature = "lab")]
    #[error(transparent)]
    Lab(#[from] drcbf_lab::LabError),
}

impl From<drcbf_core::ParamError> for Error {
    fn from(e: drcbf_core::ParamError) -> Self {
        Error::InvalidParameter {
            name: e.name,
            value: e.value,
            reason: e.reason,
        }
    }
}

/// Result alias of the library.
pub type Result<T, E = Error> = std::result::Result<T, E>;

#[cfg(test)]
mod tests {
    use super::*;
    use drcbf_core::dynamics::QuadcopterParams;
    use drcbf_core::noise::Noise;

    /// Module errors convert into the crate-wide error, keeping the name and value.
    #[test]
    fn module_errors_convert_keeping_the_name() {
        let e = QuadcopterParams::new(-2.0, 0.005, 0.2, 9.81, 10.0).expect_err("negative mass");
        let crate_err: Error = e.into();
        assert!(crate_err.to_string().contains("mass_kg"), "{crate_err}");
        let p = Noise::Gaussian {
            mean: 0.0,
            std: -1.0,
        }
        .validate()
        .expect_err("negative std");
        let crate_err: Error = p.clone().into();
        match crate_err {
            Error::InvalidParameter { name, value, .. } => {
                assert_eq!((name, value.as_str()), (p.name, p.value.as_str()));
            }
            other => panic!("expected InvalidParameter, got {other:?}"),
        }
    }
}
