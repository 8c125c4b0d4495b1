//! What a filter step reports: the QP status, per-obstacle and per-step diagnostics.

use std::time::Duration;

use serde::Serialize;

use super::qp::QpSolver;

/// Outcome of the control QP.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum FilterStatus {
    /// The hard QP was solved.
    Optimal,
    /// The hard QP was infeasible; the barrier rows were relaxed by slacks.
    Relaxed {
        /// Largest slack used.
        max_slack: f64,
    },
    /// No QP solution at all: the nominal input clamped to the box.
    Fallback {
        /// Why.
        reason: String,
    },
    /// No filter (`kind = none`).
    Unfiltered,
}

impl FilterStatus {
    /// A small integer for time-series plots: 0 optimal, 1 relaxed, 2 fallback, −1 none.
    pub fn code(&self) -> i32 {
        match self {
            FilterStatus::Optimal => 0,
            FilterStatus::Relaxed { .. } => 1,
            FilterStatus::Fallback { .. } => 2,
            FilterStatus::Unfiltered => -1,
        }
    }
}

/// Per-obstacle diagnostics of a step.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ObstacleDiagnostics {
    /// Obstacle name.
    pub name: String,
    /// Noise-free barrier value `h(x, 0)`.
    pub h: f64,
    /// The risk `R(x) = ρ(h(x, w_1..w_N))` of the filter's measure on the
    /// controller's samples of this step, for every filter kind (the first-order
    /// rows of `dr-cbf` keep it ≤ 0; for the others it is observed, not enforced).
    /// Samples are redrawn every step under `sampling = per-step`, so R can exceed 0
    /// on a step although the previous step's row held (see `docs/math.md`, modelling notes).
    pub risk: f64,
    /// The function the QP row keeps ≤ 0 when it is not `R` itself: `h(x, 0)` (or
    /// `h(x, w₁)`) for `cbf`; at relative degree 2 the first high-order layer —
    /// `ψ = ∇h·f + κ₁h` (`cbf`), `ψ = ∇R·f + κ₁R` (`ho-dr-cbf`), `ρ(ψ_1..ψ_N)`
    /// (`ho-dr-cbf-approx`); for `cvar-cbc` the (DR) CVaR of the per-sample `φ_m`.
    /// `None` for `dr-cbf` and `none`, whose row value is `risk`.
    pub row_value: Option<f64>,
    /// VaR / η of the risk program where defined.
    pub var: Option<f64>,
    /// Barrier-condition value at the chosen input (≤ 0 when satisfied).
    pub condition: f64,
    /// Slack used on this row by the relaxed QP (0 otherwise).
    pub slack: f64,
    /// Whether the row is active (positive dual).
    pub active: bool,
    /// Whether the risk sensitivities were not unique (a subgradient was used).
    pub nonunique: bool,
}

/// Diagnostics of one filter step.
#[derive(Debug, Clone, Default, Serialize)]
pub struct StepDiagnostics {
    /// Nominal input.
    pub u_nom: Vec<f64>,
    /// Filtered input.
    pub u: Vec<f64>,
    /// Per obstacle.
    pub obstacles: Vec<ObstacleDiagnostics>,
    /// CLF relaxation δ (0 for min-norm).
    pub delta: f64,
    /// QP outcome.
    pub status: Option<FilterStatus>,
    /// QP iterations (summed over the hard and relaxed solves).
    pub qp_iterations: u32,
    /// Which solver answered the last QP of the step (`None` without a QP).
    pub qp_solver: Option<QpSolver>,
    /// Time in risk + gradients + barrier rows (sampling is `sample_time`).
    #[serde(serialize_with = "ser_us")]
    pub risk_time: Duration,
    /// Time in the QP(s).
    #[serde(serialize_with = "ser_us")]
    pub qp_time: Duration,
    /// Time drawing (or copying and clamping) the step's samples, outside
    /// `risk_time` (for the per-phase budget; not serialised).
    #[serde(skip)]
    pub sample_time: Duration,
    /// The part of `risk_time` spent on the gradients `Σ π_m ∇h_m` and the
    /// support terms (not serialised).
    #[serde(skip)]
    pub gradient_time: Duration,
}

fn ser_us<S: serde::Serializer>(d: &Duration, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_f64(d.as_secs_f64() * 1e6)
}

/// The result of a filter step.
#[derive(Debug, Clone, Default)]
pub struct FilterOutput {
    /// The input to apply.
    pub u: Vec<f64>,
    /// Everything the filter used.
    pub diagnostics: StepDiagnostics,
}
