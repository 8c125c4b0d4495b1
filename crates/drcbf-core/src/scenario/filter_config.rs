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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_config_carries_the_scenario_and_the_callers_kind_and_seed() {
        for (name, _) in crate::scenario::BUILTINS {
            let scn = Scenario::builtin(name, &[]).expect("a built-in loads");
            let cfg = scn
                .filter_config(FilterKind::Cbf, 7)
                .expect("a built-in declares its filter");
            assert_eq!((cfg.kind, cfg.seed), (FilterKind::Cbf, 7));
            assert_eq!(cfg.n_samples, scn.filter.n_samples);
            assert_eq!(cfg.measure, scn.measure());
            assert_eq!(cfg.gains, scn.gains());
            assert_eq!(cfg.noise, scn.controller_noise);
            assert_eq!(cfg.slack_penalty, scn.filter.slack_penalty);
        }
    }

    #[test]
    fn a_clf_objective_needs_a_goal() {
        let mut scn = Scenario::builtin("dubins", &[]).expect("a built-in loads");
        scn.qp.objective = QpObjective::Clf;
        assert!(matches!(
            scn.objective(),
            Ok(Objective::Clf { ref goal, .. }) if goal.len() == 3
        ));
        scn.goal = None;
        let e = scn.filter_config(FilterKind::DrCbf, 1).unwrap_err();
        assert_eq!(e, FilterConfigError::ClfWithoutGoal);
        assert_eq!(e.to_string(), "clf objective needs a goal");
    }
}
