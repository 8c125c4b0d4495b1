//! The filter a scenario declares: its `[filter]` and `[qp]` tables, the risk
//! measure and the controller's noise model as a [`FilterConfig`].

use thiserror::Error;

use super::{QpObjective, Scenario};
use crate::filter::{FilterConfig, FilterKind, Objective};

/// Why a scenario declares no filter configuration.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum FilterConfigError {
    /// `qp.objective = "clf"` without a `[goal]`: the CLF row needs its goal state.
    #[error("clf objective needs a goal")]
    ClfWithoutGoal,
}

impl Scenario {
    /// The QP objective of `[qp]`: the CLF-QP towards the goal, or min-norm.
    pub fn objective(&self) -> Result<Objective, FilterConfigError> {
        Ok(match self.qp.objective {
            QpObjective::Clf => {
                let goal = self
                    .goal
                    .as_ref()
                    .ok_or(FilterConfigError::ClfWithoutGoal)?;
                Objective::Clf {
                    goal: goal.state.clone(),
                    q_u: self.qp.q_u.clone(),
                    q_delta: self.qp.q_delta,
                    rate: self.qp.clf_rate,
                }
            }
            QpObjective::MinNorm => Objective::MinNorm,
        })
    }

    /// The configuration of a `kind` filter on this scenario, its sampling RNG
    /// seeded `seed` (the kind and seed are the caller's: a comparison runs several
    /// kinds, a batch several seeds, on one scenario). The filter validates it when
    /// built.
    pub fn filter_config(
        &self,
        kind: FilterKind,
        seed: u64,
    ) -> Result<FilterConfig, FilterConfigError> {
        let objective = self.objective()?;
        Ok(FilterConfig {
            kind,
            cbf_measurement: self.filter.cbf_measurement,
            measure: self.measure(),
            path: self.filter.path,
            n_samples: self.filter.n_samples,
            sampling: self.filter.sampling,
            noise: self.controller_noise.clone(),
            gains: self.gains(),
            objective,
            slack_penalty: self.filter.slack_penalty,
            reuse_solver: self.filter.reuse_solver,
            qp_solver: self.filter.qp_solver,
            seed,
        })
    }
}
