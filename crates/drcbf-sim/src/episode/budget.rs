//! Where an episode's time goes: the per-phase sums of [`StepBudget`] and the
//! clock reads behind them (none when timing is off).

use std::time::{Duration, Instant};

use drcbf_core::filter::StepDiagnostics;
use serde::Serialize;

/// Where the control steps' time went, summed over the steps of the episodes run
/// with [`run_episode_budgeted`](super::run_episode_budgeted).
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct StepBudget {
    /// Control steps timed.
    pub steps: u64,
    /// MuJoCo: the control write and the substeps.
    #[serde(serialize_with = "ser_dur_us")]
    pub physics: Duration,
    /// The filter drawing (or taking) its samples.
    #[serde(serialize_with = "ser_dur_us")]
    pub sampling: Duration,
    /// Risk estimates and barrier rows, gradients excluded.
    #[serde(serialize_with = "ser_dur_us")]
    pub risk: Duration,
    /// Risk gradients `Σ π_m ∇h_m` (and support terms).
    #[serde(serialize_with = "ser_dur_us")]
    pub gradient: Duration,
    /// The QP(s).
    #[serde(serialize_with = "ser_dur_us")]
    pub qp: Duration,
    /// The rest of the filter step (model terms, nominal, diagnostics).
    #[serde(serialize_with = "ser_dur_us")]
    pub filter_other: Duration,
    /// Per-step metrics ([`EpisodeMetrics::on_step`](drcbf_core::metrics::EpisodeMetrics::on_step)): P_true, clearance, the premise
    /// (W1 to the samples), path and tracking errors.
    #[serde(serialize_with = "ser_dur_us")]
    pub metrics: Duration,
    /// Observers' `on_step`.
    #[serde(serialize_with = "ser_dur_us")]
    pub observers: Duration,
    /// Everything else in the loop (state read, goal check, world noise).
    #[serde(serialize_with = "ser_dur_us")]
    pub other: Duration,
}

fn ser_dur_us<S: serde::Serializer>(d: &Duration, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_f64(d.as_secs_f64() * 1e6)
}

impl StepBudget {
    /// The filter step: sampling + risk + gradient + QP + the rest of the step.
    pub fn filter(&self) -> Duration {
        self.sampling + self.risk + self.gradient + self.qp + self.filter_other
    }

    /// The whole loop.
    pub fn total(&self) -> Duration {
        self.filter() + self.physics + self.metrics + self.observers + self.other
    }
}

/// A clock read when timing is on.
pub(super) fn clock(on: bool) -> Option<Instant> {
    on.then(Instant::now)
}

/// The time since `from` (zero when timing is off).
pub(super) fn lap(from: Option<Instant>) -> Duration {
    from.map_or(Duration::ZERO, |t| t.elapsed())
}

impl StepBudget {
    /// Adds one control step: the filter's phases from its diagnostics `d`, and
    /// `[filter, physics, metrics, observers]` times; the rest of the time since
    /// `t_step` is `other`.
    pub(super) fn add_step(
        &mut self,
        d: &StepDiagnostics,
        times: [Duration; 4],
        t_step: Option<Instant>,
    ) {
        let [filter_time, physics_time, metrics_time, observers] = times;
        let grad = d.gradient_time.min(d.risk_time);
        let inner = d.sample_time + d.risk_time + d.qp_time;
        self.steps += 1;
        self.physics += physics_time;
        self.sampling += d.sample_time;
        self.risk += d.risk_time - grad;
        self.gradient += grad;
        self.qp += d.qp_time;
        self.filter_other += filter_time.saturating_sub(inner);
        self.metrics += metrics_time;
        self.observers += observers;
        self.other +=
            lap(t_step).saturating_sub(filter_time + metrics_time + physics_time + observers);
    }
}
