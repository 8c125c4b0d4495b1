//! The closed loop in MuJoCo: read the state → sample → filter → write `ctrl` → step
//! the substeps → metrics ([`EpisodeMetrics`]) → observers. Physical collisions are
//! MuJoCo contacts. An episode ends at the goal, at timeout, at a collision, or at a
//! non-finite state, and says why.
//!
//! Observers ([`Observer`]) see every step as plain data — the Rerun recorder is one;
//! the loop itself knows nothing of recording.
//!
//! The module's files, one job each: `build` (model, barriers, filter),
//! `closed_loop` (the loop), `nominal` (the nominal controller), `samples` (the
//! controller's samples and the world's realised noise), `world` (the world's side
//! of a step: its noise, an adversary's answer, the realised obstacles in MuJoCo),
//! `estimate` (state noise), `observer`, `budget` (step timing), `error`, and `mjcf`
//! (an MJCF robot's controller model, barriers and nominal). This file re-exports
//! what other crates use, and the two entry points.

use std::time::Duration;

use drcbf_core::filter::{FilterKind, FilterStatus, StepDiagnostics};
use drcbf_core::scenario::Scenario;

use crate::SharedModel;

mod budget;
mod build;
mod closed_loop;
mod error;
mod estimate;
pub(crate) mod mjcf;
mod nominal;
mod observer;
mod samples;
mod world;

use self::closed_loop::run_episode_inner;

pub use self::budget::StepBudget;
pub use self::build::{build_barriers, build_filter, load_model};
pub use self::error::EpisodeError;
pub use self::estimate::StateEstimate;
pub use self::mjcf::guarded_point_at;
pub use self::observer::{NoObserver, Observer, StepView};

pub use drcbf_core::outcome::Outcome;

pub use drcbf_core::metrics::{
    self, premise_ball, EpisodeEnd, EpisodeMetrics, EpisodeSummary, MetricsStep, PathMetrics,
    StuckEvent,
};
pub use drcbf_core::premise::{violation_probability, PremiseStep};
pub use drcbf_core::stats::quantile;

/// Runs one episode of `kind` on a fresh plant.
pub fn run_episode(
    scn: &Scenario,
    kind: FilterKind,
    label: &str,
    shared: &SharedModel,
    observer: &mut dyn Observer,
) -> Result<EpisodeSummary, EpisodeError> {
    run_episode_inner(scn, kind, label, shared, observer, None)
}

/// [`run_episode`] that also adds each control step's phase times to `budget`
/// (a few clock reads per step; the results are the same).
pub fn run_episode_budgeted(
    scn: &Scenario,
    kind: FilterKind,
    label: &str,
    shared: &SharedModel,
    observer: &mut dyn Observer,
    budget: &mut StepBudget,
) -> Result<EpisodeSummary, EpisodeError> {
    run_episode_inner(scn, kind, label, shared, observer, Some(budget))
}

/// Whether a filter status is the hard QP's optimum.
pub fn is_optimal(s: &Option<FilterStatus>) -> bool {
    matches!(s, Some(FilterStatus::Optimal))
}

/// Filter latency of a step (risk + QP).
pub fn latency(d: &StepDiagnostics) -> Duration {
    d.risk_time + d.qp_time
}
