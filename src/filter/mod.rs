//! Safety filters: the paper's CLF-CBF QP with a (distributionally robust) barrier
//! row per obstacle, and its baselines, behind one [`SafetyFilter`].
//!
//! Per obstacle `j`, each step, the filter forms a scalar function `φ_j(x)` and its
//! gradient, then one row `∇φ_j·(f + g u) + κ φ_j ≤ 0` of the QP:
//!
//! | kind | `φ` | relative degree |
//! |---|---|---|
//! | `cbf` | `h(x, 0)` or `h(x, w₁)` (one noisy measurement) | 1 (2: `ψ = ḣ + κ₁h`) |
//! | `dr-cbf` | `R(x) = ρ(h(x, w₁..w_N))`, `∇R = Σ π_m ∇h(x, w_m)` | 1 |
//! | `cvar-cbc` | — the row is `CVaR_α` over samples of the per-sample barrier condition (Long et al. 2022), or its worst case over the W1 ball (`measure = wasserstein-ball`, additive noise) | 1 or 2 |
//! | `ho-dr-cbf` approximate | `ρ(ψ₁..ψ_N)`, `ψ_m = ∇h_m·f + κ₁ h_m` (paper Sec. III.C) | 2 |
//! | `ho-dr-cbf` exact | `ψ = ∇R·f + κ₁R` with `∇ψ = ∇²R f + J_fᵀ∇R + κ₁∇R` | 2 |
//!
//! The exact high-order method is the paper's future work 3. For the LP measures
//! the optimal dual weights are locally constant, so almost everywhere ∇²R is the
//! dual-weighted sum of the Hessians of *every* data term that depends on x:
//! `∇²R = Σ π_m ∇²h_m + d_hi ∇²c_hi + d_lo ∇²c_lo + d_r ε ∇²σ` (support bounds
//! `c_hi = h₀ + σ ξ_hi`, `c_lo = h₀ + σ ξ_lo`, ball radius `σε`; see
//! `add_support_terms`). Dropping the support terms is wrong exactly where the ball
//! is capped (`R = h + w_hi`, every π = 0).
//!
//! When the barrier rows and the input box conflict, the filter re-solves with a
//! nonnegative slack on every barrier row at a large penalty and reports
//! [`FilterStatus::Relaxed`]; if Clarabel fails outright it returns the nominal
//! input clamped to the box, flagged [`FilterStatus::Fallback`]. Neither panics.

pub mod active_set;
mod cbc_exact;
mod qp;

pub use qp::{DenseQp, QpOutcome, QpSolver, QpStats};

use std::time::{Duration, Instant};

use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::barrier::{Barrier, NoiseEntry};
use crate::dynamics::ControlAffine;
use crate::noise::Noise;
use crate::risk::{self, Measure, RiskError};

/// Which filter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FilterKind {
    /// No filter: the nominal input, clamped to the box.
    None,
    /// Vanilla CBF on the nominal barrier (the paper's baseline).
    Cbf,
    /// The paper's Algorithm 1: barrier row on the risk `R(x)`.
    DrCbf,
    /// CVaR over samples of the per-sample barrier condition (Long et al. 2022).
    CvarCbc,
    /// High-order DR-CBF, the paper's approximate method (risk of `ψ_m`).
    HoDrCbfApprox,
    /// High-order DR-CBF, exact (`∇²R = Σ π_m ∇²h_m`).
    HoDrCbfExact,
}

impl FilterKind {
    /// Parses the CLI spelling: `none`, `cbf`, `dr-cbf`, `cvar-cbc`, `ho-dr-cbf`
    /// (= exact), `ho-dr-cbf-exact`, `ho-dr-cbf-approx`.
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "none" | "nominal" => FilterKind::None,
            "cbf" => FilterKind::Cbf,
            "dr-cbf" => FilterKind::DrCbf,
            "cvar-cbc" => FilterKind::CvarCbc,
            "ho-dr-cbf" | "ho-dr-cbf-exact" => FilterKind::HoDrCbfExact,
            "ho-dr-cbf-approx" | "ho-dr-cbf-approximate" => FilterKind::HoDrCbfApprox,
            _ => return None,
        })
    }

    /// The CLI spelling.
    pub fn as_str(&self) -> &'static str {
        match self {
            FilterKind::None => "none",
            FilterKind::Cbf => "cbf",
            FilterKind::DrCbf => "dr-cbf",
            FilterKind::CvarCbc => "cvar-cbc",
            FilterKind::HoDrCbfApprox => "ho-dr-cbf-approx",
            FilterKind::HoDrCbfExact => "ho-dr-cbf",
        }
    }

    /// All spellings, for error messages.
    pub const NAMES: &'static str =
        "none, cbf, dr-cbf, cvar-cbc, ho-dr-cbf (exact), ho-dr-cbf-approx";
}

/// What the vanilla CBF sees of the noise.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CbfMeasurement {
    /// The noise-free barrier `h(x, 0)`.
    #[default]
    NoiseFree,
    /// One noisy measurement `h(x, w)` per step, `w` from the nominal model.
    OneSample,
}

/// How the controller's noise samples are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Sampling {
    /// Fresh samples every control step.
    #[default]
    PerStep,
    /// One fixed sample set for the whole episode (the data-driven setting).
    PerEpisode,
}

/// Where the controller's noise samples come from (the episode loop supplies them
/// through [`SafetyFilter::step_with_samples`] for all but `Nominal`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SampleSource {
    /// The controller's nominal noise model (`controller_noise`): model mismatch
    /// when the world is shifted, the samples never see it.
    #[default]
    Nominal,
    /// N fresh draws from the world's law at each step: the paper's data-driven
    /// setting, the samples follow a shift at once.
    True,
    /// The last N noise values the robot observed, one per control step (the
    /// world's realised `w_t`). Warm-up: until N are observed the window is topped
    /// up with draws from the nominal model, so a shift reaches the samples at a
    /// rate of one per step, as real data does.
    Window,
}

impl SampleSource {
    /// The spelling in files: `nominal`, `true`, `window`.
    pub fn as_str(&self) -> &'static str {
        match self {
            SampleSource::Nominal => "nominal",
            SampleSource::True => "true",
            SampleSource::Window => "window",
        }
    }
}

/// The QP objective.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Objective {
    /// The paper's CLF-CBF QP: `min uᵀQu + q δ²` with the CLF row
    /// `∇V·(f + g u) + γ V ≤ δ`, `V = ½‖x − x_goal‖²` (full state, as in the paper).
    Clf {
        /// Goal state `x_goal`.
        goal: Vec<f64>,
        /// Diagonal of `Q`.
        q_u: Vec<f64>,
        /// Weight `q` of the CLF relaxation `δ²`.
        q_delta: f64,
        /// CLF rate `γ`.
        rate: f64,
    },
    /// Minimally invasive: `min ‖u − u_nom‖²` for a nominal input supplied each step.
    MinNorm,
}

/// Class-K gains of one obstacle: `κ₁` (first order) and `κ₂` (second order).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Gains {
    /// First-order gain κ₁ (`κ` of a first-order condition).
    pub k1: f64,
    /// Second-order gain κ₂ (only used at relative degree 2).
    pub k2: f64,
}

/// Configuration of a [`SafetyFilter`].
#[derive(Debug, Clone, PartialEq)]
pub struct FilterConfig {
    /// Which filter.
    pub kind: FilterKind,
    /// What the vanilla CBF sees.
    pub cbf_measurement: CbfMeasurement,
    /// Risk measure of the DR filters (and `α` of `cvar-cbc`).
    pub measure: Measure,
    /// Closed form or Clarabel program.
    pub path: risk::Path,
    /// Number of noise samples `N_s` per step.
    pub n_samples: usize,
    /// Fresh samples per step or one set per episode.
    pub sampling: Sampling,
    /// The controller's nominal noise model (what it samples), per noise dimension.
    pub noise: Noise,
    /// Gains per obstacle (one entry is broadcast to all).
    pub gains: Vec<Gains>,
    /// Relative degree of the position barriers (1: unicycle, 2: quadcopter).
    pub relative_degree: u8,
    /// The QP objective.
    pub objective: Objective,
    /// Penalty on the barrier-row slacks of the relaxed QP.
    pub slack_penalty: f64,
    /// Update Clarabel's data in place instead of rebuilding each step.
    pub reuse_solver: bool,
    /// The QP solver tried first (the exact active-set method by default).
    pub qp_solver: QpSolver,
    /// Seed of the controller's sampling RNG.
    pub seed: u64,
}

impl Default for FilterConfig {
    fn default() -> Self {
        Self {
            kind: FilterKind::DrCbf,
            cbf_measurement: CbfMeasurement::NoiseFree,
            measure: Measure::Worst,
            path: risk::Path::ClosedForm,
            n_samples: 100,
            sampling: Sampling::PerStep,
            noise: Noise::default(),
            gains: vec![Gains { k1: 1.0, k2: 1.0 }],
            relative_degree: 1,
            objective: Objective::MinNorm,
            slack_penalty: 1e4,
            reuse_solver: true,
            qp_solver: QpSolver::ActiveSet,
            seed: 0,
        }
    }
}

/// Errors of the filter.
#[derive(Debug, Error)]
pub enum FilterError {
    /// A configuration value outside its valid range.
    #[error("invalid filter setting `{name}` = {value}: {reason}")]
    InvalidConfig {
        /// Setting name.
        name: &'static str,
        /// The offending value.
        value: String,
        /// Why.
        reason: String,
    },
    /// The state handed to the filter has a non-finite entry.
    #[error("non-finite state: x[{index}] = {value}")]
    NonFiniteState {
        /// Index.
        index: usize,
        /// Value.
        value: f64,
    },
    /// The risk layer failed (bad input or solver failure).
    #[error("risk layer, obstacle `{obstacle}`: {source}")]
    Risk {
        /// Obstacle name.
        obstacle: String,
        /// Cause.
        #[source]
        source: RiskError,
    },
}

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
    /// on a step although the previous step's row held (see README).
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
#[derive(Debug, Clone)]
pub struct FilterOutput {
    /// The input to apply.
    pub u: Vec<f64>,
    /// Everything the filter used.
    pub diagnostics: StepDiagnostics,
}

/// Per-sample `φ_m`, `∇φ_m`, the gain and the distributionally robust margin of one
/// `cvar-cbc` obstacle (its row reads `CVaR_α(cond_m) + margin ≤ 0`).
struct CbcRows {
    vals: Vec<f64>,
    /// `∇φ_m` row-major, `N × n` (one buffer: no allocation per sample).
    grads: Vec<f64>,
    gain: f64,
    margin: f64,
}

/// One scalar barrier function `φ(x)` ready for a first-order row.
struct Row {
    value: f64,
    grad: DVector<f64>,
    gain: f64,
}

/// A filter over a model and a set of barriers. Holds its RNG, sample buffers and
/// QP solvers (built once, updated in place each step).
pub struct SafetyFilter {
    cfg: FilterConfig,
    model: Box<dyn ControlAffine + Send + Sync>,
    barriers: Vec<Box<dyn Barrier>>,
    gains: Vec<Gains>,
    rng: ChaCha8Rng,
    engine: risk::RiskEngine,
    /// Samples per obstacle: `N × noise_dim`, row-major.
    samples: Vec<Vec<f64>>,
    episode_samples_drawn: bool,
    qp_hard: DenseQp,
    qp_relaxed: DenseQp,
    layout: Layout,
    u_lo: DVector<f64>,
    u_hi: DVector<f64>,
    // Scratch.
    grad_buf: Vec<f64>,
    hess_buf: Vec<f64>,
    relaxed_count: u64,
    fallback_count: u64,
    /// The exact `cvar-cbc` QP (cutting planes over the active-set method) and its
    /// data, rebuilt in place each step.
    cbc_solver: cbc_exact::CbcCutSolver,
    cbc_prob: cbc_exact::CbcProblem,
    /// `cvar-cbc` solves the cutting-plane loop left to Clarabel.
    cbc_handed_over: u64,
    /// Phase times of the current step (see [`StepDiagnostics::sample_time`]).
    sample_time: Duration,
    gradient_time: Duration,
}

impl std::fmt::Debug for SafetyFilter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SafetyFilter")
            .field("cfg", &self.cfg)
            .field("barriers", &self.barriers)
            .finish()
    }
}

/// Variable and row layout of the QP.
///
/// Variables `z = [u (m) | δ (1 if CLF) | per cvar-cbc obstacle: η, s_1..s_N | slacks σ_j (relaxed only)]`.
/// Rows, each `aᵀz ≤ b`:
/// ```text
///   CLF        ∇V·g u − δ            ≤ −∇V·f − γV                     (if CLF)
///   barrier j  ∇φ_j·g u  [− σ_j]     ≤ −∇φ_j·f − κ_j φ_j              (not cvar-cbc)
///   cvar-cbc j η_j + Σ_m p_m s_jm/(1−α) ≤ 0  [− σ_j]
///              ∇φ_jm·g u − η_j − s_jm ≤ −∇φ_jm·f − κ_j φ_jm,  −s_jm ≤ 0
///   box        u ≤ u_hi,  −u ≤ −u_lo
///   slacks     −σ_j ≤ 0                                              (relaxed only)
/// ```
#[derive(Debug, Clone, Copy)]
struct Layout {
    m: usize,
    has_delta: bool,
    n_obs: usize,
    /// Samples per obstacle in cvar-cbc (0 otherwise).
    cbc_n: usize,
}

impl Layout {
    fn delta(&self) -> usize {
        self.m
    }
    fn cbc_base(&self, j: usize) -> usize {
        self.m + self.has_delta as usize + j * (1 + self.cbc_n)
    }
    fn n_hard(&self) -> usize {
        self.m
            + self.has_delta as usize
            + if self.cbc_n > 0 {
                self.n_obs * (1 + self.cbc_n)
            } else {
                0
            }
    }
    fn slack(&self, j: usize) -> usize {
        self.n_hard() + j
    }
    fn rows_barrier(&self) -> usize {
        if self.cbc_n > 0 {
            self.n_obs * (1 + 2 * self.cbc_n)
        } else {
            self.n_obs
        }
    }
    fn row_clf(&self) -> usize {
        0
    }
    fn row_barrier0(&self) -> usize {
        self.has_delta as usize
    }
    fn row_box0(&self) -> usize {
        self.row_barrier0() + self.rows_barrier()
    }
    fn m_hard(&self) -> usize {
        self.row_box0() + 2 * self.m
    }

    /// Whether `A[row][col]` is a structural entry (the rows listed above).
    fn stored(&self, row: usize, col: usize, relaxed: bool) -> bool {
        let is_u = col < self.m;
        let is_slack = relaxed && col >= self.n_hard();
        let slack_j = col.wrapping_sub(self.n_hard());
        if self.has_delta && row == self.row_clf() {
            return is_u || col == self.delta();
        }
        let rb = self.row_barrier0();
        if row >= rb && row < self.row_box0() {
            if self.cbc_n == 0 {
                let j = row - rb;
                return is_u || (is_slack && slack_j == j);
            }
            let per = 1 + 2 * self.cbc_n;
            let j = (row - rb) / per;
            let k = (row - rb) % per;
            let base = self.cbc_base(j);
            return match k {
                0 => (col >= base && col <= base + self.cbc_n) || (is_slack && slack_j == j),
                k if k <= self.cbc_n => is_u || col == base || col == base + k,
                k => col == base + (k - self.cbc_n),
            };
        }
        if row >= self.row_box0() && row < self.m_hard() {
            return col == (row - self.row_box0()) / 2;
        }
        // Slack rows of the relaxed QP.
        relaxed && row >= self.m_hard() && is_slack && slack_j == row - self.m_hard()
    }
}

fn invalid(
    name: &'static str,
    value: impl std::fmt::Display,
    reason: impl Into<String>,
) -> FilterError {
    FilterError::InvalidConfig {
        name,
        value: value.to_string(),
        reason: reason.into(),
    }
}

/// `α` of the `cvar-cbc` rows: the measure must be `cvar` (Long et al.'s CVaR of
/// the barrier condition) or `wasserstein-ball` (its distributionally robust
/// variant); [`SafetyFilter::new`] rejects the others, so α is never defaulted.
fn cbc_alpha(m: &Measure) -> Option<f64> {
    match *m {
        Measure::Cvar { alpha } | Measure::WassersteinBall { alpha, .. } => Some(alpha),
        _ => None,
    }
}

/// The noise support of a measure, if it has one.
fn support_of(m: &Measure) -> Option<(f64, f64)> {
    match m {
        Measure::PaperCase2 { support, .. } | Measure::WassersteinPenalty { support, .. } => {
            Some((support.lo, support.hi))
        }
        Measure::WassersteinBall { support, .. } => support.as_ref().map(|s| (s.lo, s.hi)),
        _ => None,
    }
}

impl SafetyFilter {
    /// Builds a filter; checks the configuration against the model and barriers.
    pub fn new(
        cfg: FilterConfig,
        model: Box<dyn ControlAffine + Send + Sync>,
        barriers: Vec<Box<dyn Barrier>>,
    ) -> Result<Self, FilterError> {
        let m = model.input_dim();
        let n = model.state_dim();
        let n_obs = barriers.len();
        if cfg.n_samples == 0 {
            return Err(invalid("n_samples", 0, "must be ≥ 1"));
        }
        if !(cfg.relative_degree == 1 || cfg.relative_degree == 2) {
            return Err(invalid(
                "relative_degree",
                cfg.relative_degree,
                "must be 1 or 2",
            ));
        }
        cfg.noise
            .validate()
            .map_err(|e| invalid("noise", format!("{:?}", cfg.noise), e.to_string()))?;
        match cfg.kind {
            FilterKind::DrCbf if cfg.relative_degree == 2 => {
                return Err(invalid(
                    "filter",
                    "dr-cbf",
                    "needs relative degree 1; use ho-dr-cbf or ho-dr-cbf-approx for the quadcopter",
                ))
            }
            FilterKind::HoDrCbfApprox | FilterKind::HoDrCbfExact if cfg.relative_degree == 1 => {
                return Err(invalid(
                    "filter",
                    cfg.kind.as_str(),
                    "is for relative degree 2; use dr-cbf",
                ))
            }
            _ => {}
        }
        if cfg.kind == FilterKind::CvarCbc {
            if cbc_alpha(&cfg.measure).is_none() {
                return Err(invalid(
                    "measure",
                    format!("{:?}", cfg.measure),
                    "cvar-cbc is the CVaR_α of the barrier condition: use measure = cvar (α), or wasserstein-ball (α, ε) for its distributionally robust variant",
                ));
            }
            if let Measure::WassersteinBall { epsilon, .. } = cfg.measure {
                let x0 = vec![0.0; n];
                if let Some(b) = barriers
                    .iter()
                    .find(|b| epsilon > 0.0 && !matches!(b.noise_entry(&x0), NoiseEntry::Additive))
                {
                    return Err(invalid(
                        "obstacle",
                        b.name(),
                        "the distributionally robust cvar-cbc needs additive noise (h = h₀ + w: the condition is affine in w with a state-independent slope, so its worst case over the ball is exact); use dr-cbf for this obstacle",
                    ));
                }
            }
        }
        if !(cfg.slack_penalty.is_finite() && cfg.slack_penalty > 0.0) {
            return Err(invalid(
                "slack_penalty",
                cfg.slack_penalty,
                "must be finite and > 0",
            ));
        }
        let gains = match cfg.gains.len() {
            1 => vec![cfg.gains[0]; n_obs],
            k if k == n_obs => cfg.gains.clone(),
            k => {
                return Err(invalid(
                    "gains",
                    k,
                    format!("give one pair for all obstacles or one per obstacle ({n_obs})"),
                ))
            }
        };
        for g in &gains {
            if !(g.k1.is_finite() && g.k1 > 0.0 && g.k2.is_finite() && g.k2 > 0.0) {
                return Err(invalid(
                    "gains",
                    format!("{g:?}"),
                    "κ must be finite and > 0",
                ));
            }
        }
        let has_delta = match &cfg.objective {
            Objective::Clf {
                goal,
                q_u,
                q_delta,
                rate,
            } => {
                if goal.len() != n {
                    return Err(invalid(
                        "goal",
                        goal.len(),
                        format!("needs {n} entries (the state)"),
                    ));
                }
                if q_u.len() != m || q_u.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
                    return Err(invalid(
                        "q_u",
                        format!("{q_u:?}"),
                        format!("needs {m} entries > 0"),
                    ));
                }
                if !(q_delta.is_finite() && *q_delta > 0.0) {
                    return Err(invalid("q_delta", q_delta, "must be > 0"));
                }
                if !(rate.is_finite() && *rate > 0.0) {
                    return Err(invalid("clf_rate", rate, "must be > 0"));
                }
                true
            }
            Objective::MinNorm => false,
        };
        let cbc_n = if cfg.kind == FilterKind::CvarCbc {
            cfg.n_samples
        } else {
            0
        };
        let layout = Layout {
            m,
            has_delta,
            n_obs,
            cbc_n,
        };
        // The full cvar-cbc QP (zero cost on η, s_m) is outside the active-set
        // method, so its dense copy serves only Clarabel; no NNLS workspace for it.
        let dense_solver = if cbc_n > 0 {
            QpSolver::Clarabel
        } else {
            cfg.qp_solver
        };
        let qp_hard = DenseQp::with_pattern(
            layout.n_hard(),
            layout.m_hard(),
            cfg.reuse_solver,
            |r, c| layout.stored(r, c, false),
        )
        .with_solver(dense_solver)
        .with_tight_tolerances(cbc_n > 0);
        let qp_relaxed = DenseQp::with_pattern(
            layout.n_hard() + n_obs,
            layout.m_hard() + n_obs,
            cfg.reuse_solver,
            |r, c| layout.stored(r, c, true),
        )
        .with_solver(dense_solver)
        .with_tight_tolerances(cbc_n > 0);
        let (u_lo, u_hi) = model.input_bounds();
        let rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        let samples = barriers
            .iter()
            .map(|b| vec![0.0; cfg.n_samples * b.noise_dim()])
            .collect();
        let mut f = Self {
            cfg,
            model,
            barriers,
            gains,
            rng,
            engine: risk::RiskEngine::new(),
            samples,
            episode_samples_drawn: false,
            qp_hard,
            qp_relaxed,
            layout,
            u_lo,
            u_hi,
            grad_buf: vec![0.0; n],
            hess_buf: vec![0.0; n * n],
            relaxed_count: 0,
            fallback_count: 0,
            cbc_solver: cbc_exact::CbcCutSolver::default(),
            cbc_prob: cbc_exact::CbcProblem::default(),
            cbc_handed_over: 0,
            sample_time: Duration::ZERO,
            gradient_time: Duration::ZERO,
        };
        f.init_costs();
        Ok(f)
    }

    /// The configuration.
    pub fn config(&self) -> &FilterConfig {
        &self.cfg
    }

    /// The barriers.
    pub fn barriers(&self) -> &[Box<dyn Barrier>] {
        &self.barriers
    }

    /// The model.
    pub fn model(&self) -> &(dyn ControlAffine + Send + Sync) {
        self.model.as_ref()
    }

    /// Steps that needed the relaxed QP, and steps that fell back, so far.
    pub fn counts(&self) -> (u64, u64) {
        (self.relaxed_count, self.fallback_count)
    }

    /// QP solves the active-set method left to Clarabel, so far (0 with
    /// [`QpSolver::Clarabel`]).
    pub fn qp_handed_over(&self) -> u64 {
        self.qp_hard.handed_over() + self.qp_relaxed.handed_over() + self.cbc_handed_over
    }

    /// Reseeds the sampling RNG and forgets per-episode samples (a new episode).
    pub fn reset(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        self.episode_samples_drawn = false;
    }

    /// The current noise samples of obstacle `j` (`N × noise_dim`, row-major).
    pub fn samples(&self, j: usize) -> &[f64] {
        &self.samples[j]
    }

    fn init_costs(&mut self) {
        let l = self.layout;
        for qp in [&mut self.qp_hard, &mut self.qp_relaxed] {
            match &self.cfg.objective {
                Objective::Clf { q_u, q_delta, .. } => {
                    // uᵀQu + qδ² = ½ zᵀ (2 diag(Q, q)) z
                    for (i, qi) in q_u.iter().enumerate() {
                        qp.set_p_diag(i, 2.0 * qi);
                    }
                    qp.set_p_diag(l.delta(), 2.0 * q_delta);
                }
                Objective::MinNorm => {
                    for i in 0..l.m {
                        qp.set_p_diag(i, 2.0);
                    }
                }
            }
        }
        // Relaxed QP: penalty M (σ² + σ) on each slack: exact for small violations.
        let pen = self.cfg.slack_penalty;
        for j in 0..l.n_obs {
            let s = l.slack(j);
            self.qp_relaxed.set_p_diag(s, 2.0 * pen);
            self.qp_relaxed.q_mut()[s] = pen;
        }
    }

    fn draw_samples(&mut self) {
        let fresh = match self.cfg.sampling {
            Sampling::PerStep => true,
            Sampling::PerEpisode => !self.episode_samples_drawn,
        };
        if !fresh {
            return;
        }
        let support = support_of(&self.cfg.measure);
        for buf in self.samples.iter_mut() {
            self.cfg.noise.fill(&mut self.rng, buf);
            if let Some((lo, hi)) = support {
                // The controller's samples live in the declared support.
                buf.iter_mut().for_each(|w| *w = w.clamp(lo, hi));
            }
        }
        self.episode_samples_drawn = true;
    }

    /// One filter step at state `x` and time `t` on samples the filter draws from
    /// its own noise model (`FilterConfig::noise`, per step or per episode); `u_nom`
    /// is required for the min-norm objective (ignored by the CLF objective, which
    /// has its own nominal).
    pub fn step(
        &mut self,
        t: f64,
        x: &[f64],
        u_nom: Option<&[f64]>,
    ) -> Result<FilterOutput, FilterError> {
        let t0 = Instant::now();
        self.draw_samples();
        self.sample_time = t0.elapsed();
        self.step_on_current_samples(t, x, u_nom)
    }

    /// One filter step on the caller's samples: `samples[j]` holds obstacle `j`'s
    /// `N × noise_dim` values, row-major (`N = FilterConfig::n_samples`) — data the
    /// robot observed, draws from another simulator, or the world's own law. With a
    /// declared support, samples outside it are clamped into it, as the filter's own
    /// draws are: the ball is a set of laws on the support.
    pub fn step_with_samples(
        &mut self,
        t: f64,
        x: &[f64],
        u_nom: Option<&[f64]>,
        samples: &[&[f64]],
    ) -> Result<FilterOutput, FilterError> {
        if samples.len() != self.barriers.len() {
            return Err(invalid(
                "samples",
                samples.len(),
                format!(
                    "needs one sample set per obstacle ({})",
                    self.barriers.len()
                ),
            ));
        }
        let t0 = Instant::now();
        let support = support_of(&self.cfg.measure);
        for (j, given) in samples.iter().enumerate() {
            let want = self.samples[j].len();
            if given.len() != want {
                return Err(invalid(
                    "samples",
                    given.len(),
                    format!(
                        "obstacle `{}` needs N × noise_dim = {want} values",
                        self.barriers[j].name()
                    ),
                ));
            }
            if let Some((index, v)) = given.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(invalid(
                    "samples",
                    v,
                    format!(
                        "non-finite at index {index} of obstacle `{}`",
                        self.barriers[j].name()
                    ),
                ));
            }
            let buf = &mut self.samples[j];
            buf.copy_from_slice(given);
            if let Some((lo, hi)) = support {
                buf.iter_mut().for_each(|w| *w = w.clamp(lo, hi));
            }
        }
        self.episode_samples_drawn = true;
        self.sample_time = t0.elapsed();
        self.step_on_current_samples(t, x, u_nom)
    }

    fn step_on_current_samples(
        &mut self,
        t: f64,
        x: &[f64],
        u_nom: Option<&[f64]>,
    ) -> Result<FilterOutput, FilterError> {
        let _ = t;
        let n = self.model.state_dim();
        if x.len() != n {
            return Err(invalid("state", x.len(), format!("needs {n} entries")));
        }
        if let Some((index, &value)) = x.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(FilterError::NonFiniteState { index, value });
        }
        let l = self.layout;
        let xv = DVector::from_column_slice(x);
        let f = self.model.f(&xv);
        let g = self.model.g(&xv);
        let jf = self.model.jac_f(&xv);

        let u_nom = match (&self.cfg.objective, u_nom) {
            (Objective::MinNorm, Some(u)) if u.len() == l.m => DVector::from_column_slice(u),
            (Objective::MinNorm, _) => {
                return Err(invalid(
                    "u_nom",
                    "missing",
                    format!("min-norm needs {} entries", l.m),
                ))
            }
            (Objective::Clf { .. }, _) => self.clf_nominal(&xv, &f, &g),
        };
        let mut diag = StepDiagnostics {
            u_nom: u_nom.iter().copied().collect(),
            sample_time: std::mem::take(&mut self.sample_time),
            ..Default::default()
        };
        self.gradient_time = Duration::ZERO;
        if self.cfg.kind == FilterKind::None {
            let u: Vec<f64> = (0..l.m)
                .map(|i| u_nom[i].clamp(self.u_lo[i], self.u_hi[i]))
                .collect();
            diag.u = u.clone();
            diag.status = Some(FilterStatus::Unfiltered);
            for j in 0..self.barriers.len() {
                let od = ObstacleDiagnostics {
                    name: self.barriers[j].name().to_owned(),
                    h: self.barriers[j].value(x, &[0.0, 0.0]),
                    risk: self.observed_risk(j, x),
                    ..Default::default()
                };
                diag.obstacles.push(od);
            }
            return Ok(FilterOutput {
                u,
                diagnostics: diag,
            });
        }

        // ---- risk and barrier rows --------------------------------------------
        let t_risk = Instant::now();
        let mut rows: Vec<Row> = Vec::with_capacity(self.barriers.len());
        let mut cbc_rows: Vec<CbcRows> = Vec::new();
        for j in 0..self.barriers.len() {
            let h_nom = self.barriers[j].value(x, &[0.0, 0.0]);
            let mut od = ObstacleDiagnostics {
                name: self.barriers[j].name().to_owned(),
                h: h_nom,
                ..Default::default()
            };
            let gains = self.gains[j];
            match self.cfg.kind {
                FilterKind::Cbf => {
                    let w = match self.cfg.cbf_measurement {
                        CbfMeasurement::NoiseFree => vec![0.0; self.barriers[j].noise_dim()],
                        CbfMeasurement::OneSample => {
                            let d = self.barriers[j].noise_dim();
                            self.samples[j][..d].to_vec()
                        }
                    };
                    let (v, gr, he) = self.eval(j, x, &w);
                    let row = if self.cfg.relative_degree == 1 {
                        Row {
                            value: v,
                            grad: gr,
                            gain: gains.k1,
                        }
                    } else {
                        let (psi, dpsi) = hocbf_psi(v, &gr, &he, &f, &jf, gains.k1);
                        Row {
                            value: psi,
                            grad: dpsi,
                            gain: gains.k2,
                        }
                    };
                    od.row_value = Some(row.value);
                    rows.push(row);
                }
                FilterKind::DrCbf => {
                    let est = self.risk_of_h(j, x, false)?;
                    est.describe(&mut od);
                    rows.push(Row {
                        value: est.value,
                        grad: est.grad,
                        gain: gains.k1,
                    });
                }
                FilterKind::HoDrCbfExact => {
                    let est = self.risk_of_h(j, x, true)?;
                    est.describe(&mut od);
                    let hess = est.hess.unwrap_or_else(|| DMatrix::zeros(n, n));
                    let (psi, dpsi) = hocbf_psi(est.value, &est.grad, &hess, &f, &jf, gains.k1);
                    od.row_value = Some(psi);
                    rows.push(Row {
                        value: psi,
                        grad: dpsi,
                        gain: gains.k2,
                    });
                }
                FilterKind::HoDrCbfApprox => {
                    let est = self.risk_of_psi(j, x, &f, &jf, gains.k1)?;
                    // ρ(ψ_m) is the row's value, not R(x) (observed below).
                    od.var = est.var;
                    od.nonunique = est.nonunique;
                    od.row_value = Some(est.value);
                    rows.push(Row {
                        value: est.value,
                        grad: est.grad,
                        gain: gains.k2,
                    });
                }
                FilterKind::CvarCbc => {
                    let cbc = self.cbc_rows(j, x, &f, &jf, gains)?;
                    // The margin L·Δ is on the condition's scale; on φ's it is
                    // Δ (κ₁Δ at relative degree 2), i.e. margin / gain.
                    od.row_value = Some(
                        cbc_value(&mut self.engine, &self.cfg.measure, &cbc.vals)
                            + cbc.margin / cbc.gain,
                    );
                    rows.push(Row {
                        value: od.row_value.unwrap_or(f64::NAN),
                        grad: DVector::zeros(n),
                        gain: cbc.gain,
                    });
                    cbc_rows.push(cbc);
                }
                FilterKind::None => {}
            }
            diag.obstacles.push(od);
        }
        diag.risk_time = t_risk.elapsed();
        diag.gradient_time = self.gradient_time;
        // R(x) of the filters whose rows do not compute it, observed outside the
        // timed part so that latencies stay comparable.
        if matches!(
            self.cfg.kind,
            FilterKind::Cbf | FilterKind::HoDrCbfApprox | FilterKind::CvarCbc
        ) {
            for j in 0..self.barriers.len() {
                diag.obstacles[j].risk = self.observed_risk(j, x);
            }
        }

        // ---- QP ----------------------------------------------------------------
        let t_qp = Instant::now();
        // cvar-cbc on the active-set solver: the exact cutting-plane loop first; the
        // full Rockafellar–Uryasev QP goes to Clarabel only when the loop gives up.
        let exact_cbc =
            self.cfg.kind == FilterKind::CvarCbc && self.cfg.qp_solver == QpSolver::ActiveSet;
        let mut filled = false;
        let hard = match exact_cbc
            .then(|| self.solve_cbc_exact(false, &xv, &f, &g, &u_nom, &cbc_rows))
            .flatten()
        {
            Some(o) => {
                diag.qp_iterations = self.cbc_solver.iterations();
                diag.qp_solver = Some(QpSolver::ActiveSet);
                o
            }
            None => {
                self.fill_qp(&xv, &f, &g, &u_nom, &rows, &cbc_rows);
                filled = true;
                let o = self.qp_hard.solve();
                diag.qp_iterations = self.qp_hard.stats().iterations;
                diag.qp_solver = Some(self.qp_hard.stats().solver);
                o
            }
        };
        let (z, y, status, qp_used_relaxed) = match hard {
            QpOutcome::Solved { z, y, .. } => (Some(z), y, FilterStatus::Optimal, false),
            QpOutcome::Infeasible | QpOutcome::Failed(_) => {
                let hard_reason = match &hard {
                    QpOutcome::Failed(r) => r.clone(),
                    _ => "infeasible".to_owned(),
                };
                let exact = exact_cbc
                    .then(|| self.solve_cbc_exact(true, &xv, &f, &g, &u_nom, &cbc_rows))
                    .flatten();
                let relaxed = match exact {
                    Some(o) => {
                        diag.qp_iterations += self.cbc_solver.iterations();
                        diag.qp_solver = Some(QpSolver::ActiveSet);
                        o
                    }
                    None => {
                        if !filled {
                            self.fill_qp(&xv, &f, &g, &u_nom, &rows, &cbc_rows);
                        }
                        let o = self.qp_relaxed.solve();
                        diag.qp_iterations += self.qp_relaxed.stats().iterations;
                        diag.qp_solver = Some(self.qp_relaxed.stats().solver);
                        o
                    }
                };
                match relaxed {
                    QpOutcome::Solved { z, y, .. } => {
                        let max_slack = (0..l.n_obs)
                            .map(|j| z[l.slack(j)].max(0.0))
                            .fold(0.0, f64::max);
                        self.relaxed_count += 1;
                        (Some(z), y, FilterStatus::Relaxed { max_slack }, true)
                    }
                    other => {
                        let relaxed_reason = match other {
                            QpOutcome::Failed(r) => r,
                            _ => "infeasible".to_owned(),
                        };
                        self.fallback_count += 1;
                        (
                            None,
                            vec![],
                            FilterStatus::Fallback {
                                reason: format!(
                                    "hard QP {hard_reason}; relaxed QP {relaxed_reason}"
                                ),
                            },
                            false,
                        )
                    }
                }
            }
        };
        diag.qp_time = t_qp.elapsed();

        let u: Vec<f64> = match &z {
            Some(z) => (0..l.m)
                .map(|i| z[i].clamp(self.u_lo[i], self.u_hi[i]))
                .collect(),
            None => (0..l.m)
                .map(|i| u_nom[i].clamp(self.u_lo[i], self.u_hi[i]))
                .collect(),
        };
        if let (Some(z), true) = (&z, l.has_delta) {
            diag.delta = z[l.delta()];
        }
        // Barrier-condition values at the applied input, slacks and activity.
        let uv = DVector::from_column_slice(&u);
        let xdot = &f + &g * &uv;
        for (j, row) in rows.iter().enumerate() {
            let od = &mut diag.obstacles[j];
            od.condition = if self.cfg.kind == FilterKind::CvarCbc {
                let cbc = &cbc_rows[j];
                let conds: Vec<f64> = cbc
                    .vals
                    .iter()
                    .zip(cbc.grads.chunks_exact(n))
                    .map(|(v, gr)| dot(gr, xdot.as_slice()) + cbc.gain * v)
                    .collect();
                cbc_value(&mut self.engine, &self.cfg.measure, &conds) + cbc.margin
            } else {
                row.grad.dot(&xdot) + row.gain * row.value
            };
            if let Some(z) = &z {
                if qp_used_relaxed {
                    od.slack = z[l.slack(j)].max(0.0);
                }
            }
            let r = self.first_row_of_obstacle(j);
            od.active = y.get(r).is_some_and(|v| *v > 1e-6);
        }
        diag.u = u.clone();
        diag.status = Some(status);
        Ok(FilterOutput {
            u,
            diagnostics: diag,
        })
    }

    /// The `cvar-cbc` rows of obstacle `j`: per-sample `φ_m` (`h_m`, or `ψ_m` at
    /// relative degree 2) with `∇φ_m`, and the margin that makes them
    /// distributionally robust.
    ///
    /// With additive noise `h_m = h₀ + w_m` every `∇φ_m` is the same, so the
    /// condition is `cond_m(u) = a(u) + L w_m` with `L = κ` (`L = κ₁κ₂` at relative
    /// degree 2): affine in w with a state- and input-independent slope. Its worst
    /// CVaR over the W1 ball of radius ε around the samples is then
    /// `a(u) + L·ρ_ball(w) = CVaR_α(cond) + L·Δ` with
    /// `Δ = ρ_ball(w) − CVaR_α(w) = min(Kε, w_hi − CVaR_α(w))` (`Kε` without a
    /// support), independent of u: the DR row is Long et al.'s row with the
    /// right-hand side lowered by `L·Δ`. Δ = 0 for `measure = cvar`.
    fn cbc_rows(
        &mut self,
        j: usize,
        x: &[f64],
        f: &DVector<f64>,
        jf: &DMatrix<f64>,
        gains: Gains,
    ) -> Result<CbcRows, FilterError> {
        let d = self.barriers[j].noise_dim();
        let ns = self.cfg.n_samples;
        let n = x.len();
        let mut vals = Vec::with_capacity(ns);
        let mut grads = Vec::with_capacity(ns * n);
        for s in 0..ns {
            let w = &self.samples[j][s * d..(s + 1) * d];
            if self.cfg.relative_degree == 1 {
                // No Hessian at relative degree 1.
                let b = &self.barriers[j];
                vals.push(b.value(x, w));
                b.gradient(x, w, &mut self.grad_buf);
                grads.extend_from_slice(&self.grad_buf);
            } else {
                let w = w.to_vec();
                let (v, gr, he) = self.eval(j, x, &w);
                let (psi, dpsi) = hocbf_psi(v, &gr, &he, f, jf, gains.k1);
                vals.push(psi);
                grads.extend_from_slice(dpsi.as_slice());
            }
        }
        let (gain, slope) = if self.cfg.relative_degree == 1 {
            (gains.k1, gains.k1)
        } else {
            (gains.k2, gains.k1 * gains.k2)
        };
        let margin = match self.cfg.measure {
            Measure::WassersteinBall {
                alpha,
                epsilon,
                support,
            } if epsilon > 0.0 => {
                if !matches!(self.barriers[j].noise_entry(x), NoiseEntry::Additive) {
                    return Err(invalid(
                        "obstacle",
                        self.barriers[j].name(),
                        "the distributionally robust cvar-cbc needs additive noise",
                    ));
                }
                let k = 1.0 / (1.0 - alpha);
                let w: Vec<f64> = self.samples[j].chunks_exact(d).map(|c| c[0]).collect();
                let cvar_w = cvar_value(&mut self.engine, &w, alpha);
                let delta = match support {
                    Some(s) => (k * epsilon).min(s.hi - cvar_w).max(0.0),
                    None => k * epsilon,
                };
                slope * delta
            }
            _ => 0.0,
        };
        Ok(CbcRows {
            vals,
            grads,
            gain,
            margin,
        })
    }

    /// `R(x) = ρ(h(x, w_m))` on the current samples, value only (NaN if the risk
    /// layer rejects the input, which the configuration checks make unreachable).
    fn observed_risk(&mut self, j: usize, x: &[f64]) -> f64 {
        self.risk_of_h(j, x, false)
            .map(|e| e.value)
            .unwrap_or(f64::NAN)
    }

    /// The risk `R(x)` of obstacle `j` with `∇R` and `∇²R` (`Σ π_m ∇²h_m`), on the
    /// current samples (drawn if none are yet; never redrawn here) — what the
    /// `dr-cbf` row uses. Lets callers check gradients by finite differences.
    pub fn risk_at(
        &mut self,
        j: usize,
        x: &[f64],
    ) -> Result<(f64, DVector<f64>, DMatrix<f64>), FilterError> {
        if j >= self.barriers.len() {
            return Err(invalid(
                "obstacle",
                j,
                format!("only {} obstacles", self.barriers.len()),
            ));
        }
        if !self.episode_samples_drawn {
            self.draw_samples();
        }
        let n = x.len();
        let est = self.risk_of_h(j, x, true)?;
        Ok((
            est.value,
            est.grad,
            est.hess.unwrap_or_else(|| DMatrix::zeros(n, n)),
        ))
    }

    fn first_row_of_obstacle(&self, j: usize) -> usize {
        let l = self.layout;
        if l.cbc_n > 0 {
            l.row_barrier0() + j * (1 + 2 * l.cbc_n)
        } else {
            l.row_barrier0() + j
        }
    }

    /// The CLF-QP's own nominal: `min uᵀQu + qδ²` s.t. the CLF row, without
    /// barriers, in closed form (the row is the only constraint), then clamped.
    fn clf_nominal(&self, x: &DVector<f64>, f: &DVector<f64>, g: &DMatrix<f64>) -> DVector<f64> {
        let Objective::Clf {
            goal,
            q_u,
            q_delta,
            rate,
        } = &self.cfg.objective
        else {
            return DVector::zeros(self.layout.m);
        };
        let e = x - DVector::from_column_slice(goal);
        let v = 0.5 * e.norm_squared();
        let a = g.transpose() * &e; // ∇V·g
        let b = -e.dot(f) - rate * v;
        let mut u = DVector::zeros(self.layout.m);
        if b < 0.0 {
            // Active: u = −μ Q⁻¹a/2, δ = μ/(2q), μ = −2b/(aᵀQ⁻¹a + 1/q).
            let aqa: f64 = (0..a.len()).map(|i| a[i] * a[i] / q_u[i]).sum();
            let mu = -2.0 * b / (aqa + 1.0 / q_delta);
            for i in 0..a.len() {
                u[i] = (-mu * a[i] / (2.0 * q_u[i])).clamp(self.u_lo[i], self.u_hi[i]);
            }
        }
        u
    }

    /// `h`, `∇h`, `∇²h` of obstacle `j` at `(x, w)`.
    fn eval(&mut self, j: usize, x: &[f64], w: &[f64]) -> (f64, DVector<f64>, DMatrix<f64>) {
        let n = x.len();
        let b = &self.barriers[j];
        let v = b.value(x, w);
        b.gradient(x, w, &mut self.grad_buf);
        b.hessian(x, w, &mut self.hess_buf);
        (
            v,
            DVector::from_column_slice(&self.grad_buf),
            DMatrix::from_row_slice(n, n, &self.hess_buf),
        )
    }

    /// `R(x) = ρ(h(x, w_m))` with `∇R` (and `∇²R` when asked) for obstacle `j`.
    fn risk_of_h(&mut self, j: usize, x: &[f64], want_hess: bool) -> Result<RiskEval, FilterError> {
        let n = x.len();
        let ns = self.cfg.n_samples;
        let d = self.barriers[j].noise_dim();
        let entry = self.barriers[j].noise_entry(x);
        let name = self.barriers[j].name().to_owned();
        let wrap = |source| FilterError::Risk {
            obstacle: name.clone(),
            source,
        };
        if d == 2 {
            if let Measure::WassersteinBall { alpha, epsilon, .. } = self.cfg.measure {
                // Uncertain centre: the exact SOCP over the 2-D ball.
                let (c, r) = self.barriers[j].geometry();
                let dvec = [x[0] - c[0], x[1] - c[1]];
                let pts: Vec<[f64; 2]> = self.samples[j]
                    .chunks_exact(2)
                    .map(|s| [s[0], s[1]])
                    .collect();
                let est =
                    risk::uncertain_centre_ball(alpha, epsilon, r, dvec, &pts).map_err(wrap)?;
                let mut grad = DVector::zeros(n);
                grad[0] = est.gradient[0];
                grad[1] = est.gradient[1];
                // The SOCP's second-order sensitivity (its duals differentiated
                // through the KKT conditions) on the position block. Where it is
                // not defined (a tie at the VaR, a sample on a face of the dual
                // ball) the sample-Hessian sum −2Σπ I stands in, flagged non-unique.
                let degenerate = est.hessian.is_none();
                let hess = want_hess.then(|| {
                    let mut h = DMatrix::zeros(n, n);
                    match est.hessian {
                        Some(m) => {
                            for r in 0..2 {
                                for c in 0..2 {
                                    h[(r, c)] = m[r][c];
                                }
                            }
                        }
                        None => {
                            let s: f64 = est.pi.iter().sum();
                            h[(0, 0)] = -2.0 * s;
                            h[(1, 1)] = -2.0 * s;
                        }
                    }
                    h
                });
                return Ok(RiskEval {
                    value: est.value,
                    var: Some(est.var),
                    grad,
                    hess,
                    nonunique: want_hess && degenerate,
                });
            }
        }
        // Per-sample values and the additive noise as the risk layer sees it.
        let mut values = Vec::with_capacity(ns);
        let mut noise = Vec::with_capacity(ns);
        for s in 0..ns {
            let w = &self.samples[j][s * d..(s + 1) * d];
            values.push(self.barriers[j].value(x, w));
            noise.push(match entry {
                NoiseEntry::Additive => w[0],
                NoiseEntry::Scaled { sigma, .. } => sigma * w[0],
                NoiseEntry::General => 0.0,
            });
        }
        let scale = match entry {
            NoiseEntry::Additive | NoiseEntry::General => 1.0,
            NoiseEntry::Scaled { sigma, .. } => sigma,
        };
        let noise_arg = (!matches!(entry, NoiseEntry::General)).then_some(&noise[..]);
        let est = scaled_risk_call(
            &mut self.engine,
            &self.cfg.measure,
            self.cfg.path,
            &values,
            noise_arg,
            scale,
        )
        .map_err(wrap)?;
        // ∇R = Σ π_m ∇h_m + ∂ρ/∂radius · ε ∇σ + ∂ρ/∂c_hi ∇c_hi + ∂ρ/∂c_lo ∇c_lo.
        let t_grad = Instant::now();
        let mut grad = DVector::zeros(n);
        let mut hess = if want_hess {
            Some(DMatrix::zeros(n, n))
        } else {
            None
        };
        for s in 0..ns {
            let p = est.pi[s];
            if p == 0.0 {
                continue;
            }
            // In the scratch buffers (no allocation per sample); the same
            // operations as `grad += p ∇h_m`, `H += ∇²h_m p`, so the same bits.
            let w = &self.samples[j][s * d..(s + 1) * d];
            let b = &self.barriers[j];
            b.gradient(x, w, &mut self.grad_buf);
            for (g, v) in grad.iter_mut().zip(&self.grad_buf) {
                *g += p * v;
            }
            if let Some(h) = hess.as_mut() {
                b.hessian(x, w, &mut self.hess_buf);
                // hess_buf is row-major, H column-major.
                for r in 0..n {
                    for c in 0..n {
                        h[(r, c)] += self.hess_buf[r * n + c] * p;
                    }
                }
            }
        }
        self.add_support_terms(j, x, &est, &mut grad, hess.as_mut());
        self.gradient_time += t_grad.elapsed();
        Ok(RiskEval {
            value: est.value,
            var: est.var,
            grad,
            hess,
            nonunique: est.nonunique,
        })
    }

    /// Adds the state derivatives of the data terms other than the samples, each
    /// weighted by its sensitivity: the support bounds `c_hi = h₀ + σ ξ_hi`,
    /// `c_lo = h₀ + σ ξ_lo` and the ball radius `σ ε` (σ = 1 for additive noise):
    ///
    /// ```text
    ///   ∇R  += (d_hi + d_lo) ∇h₀  + (d_hi ξ_hi + d_lo ξ_lo + d_r ε + c_λ) ∇σ
    ///   ∇²R += (d_hi + d_lo) ∇²h₀ + (d_hi ξ_hi + d_lo ξ_lo + d_r ε + c_λ) ∇²σ
    /// ```
    ///
    /// The duals are locally constant, so the Hessian is the dual-weighted sum of
    /// every data term's Hessian (dropping the support terms gives ∇²R = 0 on a capped
    /// ball, where R = h₀ + ξ_hi). `c_λ` is the penalised forms' λ term: on the
    /// c-scale their penalty is λ/σ(x) (the paper penalises |ξ − ξ_m|), and when
    /// λ/σ < 1 every sample is moved to the bound, `ĉ_m = h₀ + σ ξ_hi − λ(ξ_hi − ξ_m)`,
    /// so `∇ĉ_m = ∇c_hi`; the risk layer's split `λ'∇c_m + (1 − λ')∇c_hi` misses
    /// `c_λ = Σ_m π_m (ξ_hi − ξ_m)` (with `π_m = λ' π̂_m` as it returns them).
    fn add_support_terms(
        &mut self,
        j: usize,
        x: &[f64],
        est: &RiskSummary,
        grad: &mut DVector<f64>,
        hess: Option<&mut DMatrix<f64>>,
    ) {
        let entry = self.barriers[j].noise_entry(x);
        let (lo, hi) = support_of(&self.cfg.measure).unwrap_or((0.0, 0.0));
        let c_lambda = match (entry, self.cfg.measure) {
            (
                NoiseEntry::Scaled { sigma, .. },
                Measure::WassersteinPenalty { lambda, .. } | Measure::PaperCase2 { lambda, .. },
            ) if lambda < sigma => {
                let d = self.barriers[j].noise_dim();
                est.pi
                    .iter()
                    .zip(self.samples[j].chunks_exact(d))
                    .map(|(p, w)| p * (hi - w[0]))
                    .sum()
            }
            _ => 0.0,
        };
        if est.d_hi == 0.0 && est.d_lo == 0.0 && est.d_radius == 0.0 && c_lambda == 0.0 {
            return;
        }
        let eps = match self.cfg.measure {
            Measure::WassersteinBall { epsilon, .. } => epsilon,
            _ => 0.0,
        };
        let zero = vec![0.0; self.barriers[j].noise_dim()];
        let (_, g0, h0) = self.eval(j, x, &zero);
        let (ds, d2s) = match entry {
            NoiseEntry::Scaled {
                dsigma, d2sigma, ..
            } => (dsigma, d2sigma),
            _ => ([0.0; 2], [0.0; 4]),
        };
        let w_h0 = est.d_hi + est.d_lo;
        let w_sigma = est.d_hi * hi + est.d_lo * lo + est.d_radius * eps + c_lambda;
        grad.axpy(w_h0, &g0, 1.0);
        grad[0] += w_sigma * ds[0];
        grad[1] += w_sigma * ds[1];
        if let Some(h) = hess {
            *h += h0 * w_h0;
            h[(0, 0)] += w_sigma * d2s[0];
            h[(0, 1)] += w_sigma * d2s[1];
            h[(1, 0)] += w_sigma * d2s[2];
            h[(1, 1)] += w_sigma * d2s[3];
        }
    }

    /// The paper's approximate high-order risk: `ρ(ψ_1..ψ_N)` with
    /// `ψ_m = ∇h_m·f + κ₁ h_m` and `∇ψ_m = ∇²h_m f + J_fᵀ ∇h_m + κ₁ ∇h_m`.
    fn risk_of_psi(
        &mut self,
        j: usize,
        x: &[f64],
        f: &DVector<f64>,
        jf: &DMatrix<f64>,
        k1: f64,
    ) -> Result<RiskEval, FilterError> {
        let n = x.len();
        let ns = self.cfg.n_samples;
        let d = self.barriers[j].noise_dim();
        let entry = self.barriers[j].noise_entry(x);
        let name = self.barriers[j].name().to_owned();
        let mut values = Vec::with_capacity(ns);
        let mut grads = Vec::with_capacity(ns);
        let additive = matches!(entry, NoiseEntry::Additive);
        if additive {
            // h(x, w) = h₀(x) + w: every sample shares ∇h and ∇²h, so ψ_m = ψ₀ + κ₁ w_m
            // and ∇ψ_m = ∇ψ₀ — one evaluation instead of N (same numbers).
            let zero = vec![0.0; d];
            let (v0, g0, he0) = self.eval(j, x, &zero);
            let (psi0, dpsi0) = hocbf_psi(v0, &g0, &he0, f, jf, k1);
            values.extend((0..ns).map(|s| psi0 + k1 * self.samples[j][s * d]));
            grads.push(dpsi0);
        } else {
            for s in 0..ns {
                let w = self.samples[j][s * d..(s + 1) * d].to_vec();
                let (v, gr, he) = self.eval(j, x, &w);
                let (psi, dpsi) = hocbf_psi(v, &gr, &he, f, jf, k1);
                values.push(psi);
                grads.push(dpsi);
            }
        }
        // ψ_m = ψ₀ + κ₁ w_m (additive): noise κ₁ w_m, support κ₁·[lo, hi], radius κ₁ε.
        // For state-dependent or general noise the support-aware measures are not
        // defined on ψ; those combinations are rejected.
        let noise: Vec<f64> = match entry {
            NoiseEntry::Additive => (0..ns).map(|s| k1 * self.samples[j][s * d]).collect(),
            _ => {
                if support_of(&self.cfg.measure).is_some()
                    || matches!(self.cfg.measure, Measure::WassersteinBall { .. })
                {
                    return Err(invalid(
                        "measure",
                        format!("{:?}", self.cfg.measure),
                        "ho-dr-cbf-approx supports support-aware measures only with additive noise; use ho-dr-cbf (exact)",
                    ));
                }
                vec![0.0; ns]
            }
        };
        let noise_arg = matches!(entry, NoiseEntry::Additive).then_some(&noise[..]);
        let est = scaled_risk_call(
            &mut self.engine,
            &self.cfg.measure,
            self.cfg.path,
            &values,
            noise_arg,
            k1,
        )
        .map_err(|source| FilterError::Risk {
            obstacle: name,
            source,
        })?;
        let mut grad = DVector::zeros(n);
        if additive {
            // ∇R = (Σ π_m) ∇ψ₀.
            grad.axpy(est.pi.iter().sum::<f64>(), &grads[0], 1.0);
        } else {
            for (s, gr) in grads.iter().enumerate() {
                grad.axpy(est.pi[s], gr, 1.0);
            }
        }
        if est.d_hi != 0.0 || est.d_lo != 0.0 {
            // c_hi = ψ₀ + κ₁ w_hi: ∇c_hi = ∇ψ₀ (additive noise: ∇ψ_m is the same for all m).
            grad.axpy(est.d_hi + est.d_lo, &grads[0], 1.0);
        }
        Ok(RiskEval {
            value: est.value,
            var: est.var,
            grad,
            hess: None,
            nonunique: est.nonunique,
        })
    }

    /// The hard (`relaxed = false`) or relaxed `cvar-cbc` QP by the exact
    /// cutting-plane loop ([`cbc_exact`]), its answer in the full QP's layout
    /// (`η`, `s_m` and every row's multiplier recovered); `None` (counted as handed
    /// over) when the loop cannot certify one.
    fn solve_cbc_exact(
        &mut self,
        relaxed: bool,
        x: &DVector<f64>,
        f: &DVector<f64>,
        g: &DMatrix<f64>,
        u_nom: &DVector<f64>,
        cbc: &[CbcRows],
    ) -> Option<QpOutcome> {
        let l = self.layout;
        let alpha = cbc_alpha(&self.cfg.measure)?;
        let m = l.m;
        let nd = l.has_delta as usize;
        let prob = &mut self.cbc_prob;
        prob.m = m;
        prob.has_delta = l.has_delta;
        prob.relaxed = relaxed;
        prob.beta = 1.0 - alpha;
        let n_obs = cbc.len();
        let nv = m + nd + if relaxed { n_obs } else { 0 };
        prob.p.clear();
        prob.p.resize(nv, 0.0);
        prob.q.clear();
        prob.q.resize(nv, 0.0);
        match &self.cfg.objective {
            Objective::Clf { q_u, q_delta, .. } => {
                for (i, qi) in q_u.iter().enumerate() {
                    prob.p[i] = 2.0 * qi;
                }
                prob.p[m] = 2.0 * q_delta;
            }
            Objective::MinNorm => {
                for i in 0..m {
                    prob.p[i] = 2.0;
                    prob.q[i] = -2.0 * u_nom[i];
                }
            }
        }
        if relaxed {
            for j in 0..n_obs {
                prob.p[m + nd + j] = 2.0 * self.cfg.slack_penalty;
                prob.q[m + nd + j] = self.cfg.slack_penalty;
            }
        }
        // Fixed rows: CLF, box, σ ≥ 0 — in the order the multipliers map back.
        prob.fixed_a.clear();
        prob.fixed_b.clear();
        if let Objective::Clf { goal, rate, .. } = &self.cfg.objective {
            let e = x - DVector::from_column_slice(goal);
            let a = g.transpose() * &e;
            let start = prob.fixed_a.len();
            prob.fixed_a.resize(start + nv, 0.0);
            prob.fixed_a[start..start + m].copy_from_slice(a.as_slice());
            prob.fixed_a[start + m] = -1.0;
            prob.fixed_b.push(-e.dot(f) - rate * 0.5 * e.norm_squared());
        }
        for i in 0..m {
            for (sign, bound) in [(1.0, self.u_hi[i]), (-1.0, -self.u_lo[i])] {
                let start = prob.fixed_a.len();
                prob.fixed_a.resize(start + nv, 0.0);
                prob.fixed_a[start + i] = sign;
                prob.fixed_b.push(bound);
            }
        }
        if relaxed {
            for j in 0..n_obs {
                let start = prob.fixed_a.len();
                prob.fixed_a.resize(start + nv, 0.0);
                prob.fixed_a[start + m + nd + j] = -1.0;
                prob.fixed_b.push(0.0);
            }
        }
        // c_m(u) = (gᵀ∇φ_m)·u + ∇φ_m·f + κ φ_m.
        prob.obstacles.resize_with(n_obs, Default::default);
        for (o, rows) in prob.obstacles.iter_mut().zip(cbc) {
            o.lg.clear();
            o.d.clear();
            let n = f.len();
            for (v, gr) in rows.vals.iter().zip(rows.grads.chunks_exact(n)) {
                for i in 0..m {
                    o.lg.push(dot(g.column(i).as_slice(), gr));
                }
                o.d.push(dot(gr, f.as_slice()) + rows.gain * v);
            }
            o.margin = rows.margin;
        }
        let Some(out) = self.cbc_solver.solve(&self.cbc_prob) else {
            self.cbc_handed_over += 1;
            return None;
        };
        let (v, y_fixed, obstacles) = match out {
            cbc_exact::CbcOutcome::Infeasible => return Some(QpOutcome::Infeasible),
            cbc_exact::CbcOutcome::Solved {
                v,
                y_fixed,
                obstacles,
            } => (v, y_fixed, obstacles),
        };
        let extra = if relaxed { n_obs } else { 0 };
        let mut z = vec![0.0; l.n_hard() + extra];
        z[..m + nd].copy_from_slice(&v[..m + nd]);
        let mut y = vec![0.0; l.m_hard() + extra];
        let mut k = 0;
        if l.has_delta {
            y[l.row_clf()] = y_fixed[0];
            k = 1;
        }
        for r in 0..2 * m {
            y[l.row_box0() + r] = y_fixed[k + r];
        }
        let ns = l.cbc_n;
        let w = 1.0 / (ns as f64 * (1.0 - alpha));
        for (j, od) in obstacles.iter().enumerate() {
            let base = l.cbc_base(j);
            z[base] = od.eta;
            z[base + 1..base + 1 + ns].copy_from_slice(&od.s);
            let r0 = self.first_row_of_obstacle(j);
            y[r0] = od.lambda;
            for s in 0..ns {
                y[r0 + 1 + s] = od.mu[s];
                // Stationarity in s_m: λ/(βN) = μ_m + ν_m.
                y[r0 + 1 + ns + s] = (od.lambda * w - od.mu[s]).max(0.0);
            }
            if relaxed {
                z[l.slack(j)] = v[m + nd + j];
                y[l.m_hard() + j] = y_fixed[k + 2 * m + j];
            }
        }
        Some(QpOutcome::Solved {
            z,
            y,
            reduced_accuracy: false,
        })
    }

    fn fill_qp(
        &mut self,
        x: &DVector<f64>,
        f: &DVector<f64>,
        g: &DMatrix<f64>,
        u_nom: &DVector<f64>,
        rows: &[Row],
        cbc: &[CbcRows],
    ) {
        let l = self.layout;
        let alpha = cbc_alpha(&self.cfg.measure).unwrap_or(0.5);
        let clf = match &self.cfg.objective {
            Objective::Clf { goal, rate, .. } => {
                let e = x - DVector::from_column_slice(goal);
                Some((
                    g.transpose() * &e,
                    -e.dot(f) - rate * 0.5 * e.norm_squared(),
                ))
            }
            Objective::MinNorm => None,
        };
        for (qi, qp) in [&mut self.qp_hard, &mut self.qp_relaxed]
            .into_iter()
            .enumerate()
        {
            let relaxed = qi == 1;
            // Cost: −2 u_nom for min-norm; the CLF objective has no linear term.
            if let Objective::MinNorm = self.cfg.objective {
                for i in 0..l.m {
                    qp.q_mut()[i] = -2.0 * u_nom[i];
                }
            }
            if let Some((a, b)) = &clf {
                let r = l.row_clf();
                for i in 0..l.m {
                    qp.set_a(r, i, a[i]);
                }
                qp.set_a(r, l.delta(), -1.0);
                qp.set_b(r, *b);
            }
            if l.cbc_n == 0 {
                for (j, row) in rows.iter().enumerate() {
                    let r = l.row_barrier0() + j;
                    let lg = g.transpose() * &row.grad;
                    for i in 0..l.m {
                        qp.set_a(r, i, lg[i]);
                    }
                    qp.set_b(r, -row.grad.dot(f) - row.gain * row.value);
                    if relaxed {
                        qp.set_a(r, l.slack(j), -1.0);
                    }
                }
            } else {
                let ns = l.cbc_n;
                let p = 1.0 / ns as f64;
                for (j, rows) in cbc.iter().enumerate() {
                    let (vals, grads, gain) = (&rows.vals, &rows.grads, rows.gain);
                    let r0 = l.row_barrier0() + j * (1 + 2 * ns);
                    let base = l.cbc_base(j);
                    // η + Σ p s_m/(1−α) ≤ 0
                    qp.set_a(r0, base, 1.0);
                    for s in 0..ns {
                        qp.set_a(r0, base + 1 + s, p / (1.0 - alpha));
                    }
                    qp.set_b(r0, -rows.margin);
                    if relaxed {
                        qp.set_a(r0, l.slack(j), -1.0);
                    }
                    for s in 0..ns {
                        let r = r0 + 1 + s;
                        let gr = &grads[s * x.len()..(s + 1) * x.len()];
                        for i in 0..l.m {
                            qp.set_a(r, i, dot(g.column(i).as_slice(), gr));
                        }
                        qp.set_a(r, base, -1.0);
                        qp.set_a(r, base + 1 + s, -1.0);
                        qp.set_b(r, -dot(gr, f.as_slice()) - gain * vals[s]);
                        let r2 = r0 + 1 + ns + s;
                        qp.set_a(r2, base + 1 + s, -1.0);
                        qp.set_b(r2, 0.0);
                    }
                }
            }
            let rb = l.row_box0();
            for i in 0..l.m {
                qp.set_a(rb + 2 * i, i, 1.0);
                qp.set_b(rb + 2 * i, self.u_hi[i]);
                qp.set_a(rb + 2 * i + 1, i, -1.0);
                qp.set_b(rb + 2 * i + 1, -self.u_lo[i]);
            }
            if relaxed {
                let rs = l.m_hard();
                for j in 0..l.n_obs {
                    qp.set_a(rs + j, l.slack(j), -1.0);
                    qp.set_b(rs + j, 0.0);
                }
            }
        }
    }
}

/// What the filter keeps of a risk estimate.
struct RiskEval {
    value: f64,
    var: Option<f64>,
    grad: DVector<f64>,
    hess: Option<DMatrix<f64>>,
    nonunique: bool,
}

impl RiskEval {
    /// Copies the risk, VaR and uniqueness flag into the step's diagnostics.
    fn describe(&self, od: &mut ObstacleDiagnostics) {
        od.risk = self.value;
        od.var = self.var;
        od.nonunique = self.nonunique;
    }
}

/// Risk-layer output as the filter consumes it.
struct RiskSummary {
    value: f64,
    var: Option<f64>,
    pi: Vec<f64>,
    d_hi: f64,
    d_lo: f64,
    d_radius: f64,
    nonunique: bool,
}

/// The measure on the c-scale of noise `s ξ` with `ξ ∈ [lo, hi]`: the support
/// becomes `s·[lo, hi]` and the penalty λ of the penalised forms `λ/|s|`, because
/// the paper penalises the transport of ξ, `λ|ξ − ξ_m| = (λ/|s|)|sξ − sξ_m|` (the
/// ball radius is scaled by the caller through the radius scale `|s|`).
fn scaled_measure(measure: &Measure, s: f64) -> Measure {
    // s = 0: the noise vanishes and any λ' ≥ 1 gives the same value.
    let per_c = |lambda: f64| {
        let l = lambda / s.abs();
        if l.is_finite() {
            l
        } else {
            f64::MAX
        }
    };
    let scale = |sup: &risk::Support| {
        let (a, b) = (s * sup.lo, s * sup.hi);
        risk::Support {
            lo: a.min(b),
            hi: a.max(b),
        }
    };
    match measure {
        Measure::PaperCase2 {
            alpha,
            lambda,
            support,
        } => Measure::PaperCase2 {
            alpha: *alpha,
            lambda: per_c(*lambda),
            support: scale(support),
        },
        Measure::WassersteinPenalty {
            alpha,
            lambda,
            support,
        } => Measure::WassersteinPenalty {
            alpha: *alpha,
            lambda: per_c(*lambda),
            support: scale(support),
        },
        Measure::WassersteinBall {
            alpha,
            epsilon,
            support,
        } => Measure::WassersteinBall {
            alpha: *alpha,
            epsilon: *epsilon,
            support: support.as_ref().map(scale),
        },
        other => *other,
    }
}

/// Calls the risk layer on values `c_m = φ₀ + s ξ_m`: `noise` holds the additive
/// parts `s ξ_m`, the support becomes `s·[lo, hi]` and the ball radius `|s| ε`
/// (`noise = None` for noise that enters otherwise).
fn scaled_risk_call(
    engine: &mut risk::RiskEngine,
    measure: &Measure,
    path: risk::Path,
    values: &[f64],
    noise: Option<&[f64]>,
    s: f64,
) -> Result<RiskSummary, RiskError> {
    let m = scaled_measure(measure, s);
    let mut input = risk::RiskInput::new(values).with_radius_scale(s.abs());
    if let Some(w) = noise {
        input = input.with_noise(w);
    }
    let est = engine.estimate(&m, &input, path)?;
    Ok(RiskSummary {
        value: est.value,
        var: est.var,
        pi: est.pi,
        d_hi: est.d_support_hi,
        d_lo: est.d_support_lo,
        d_radius: est.d_radius,
        nonunique: est.nonunique,
    })
}

/// The (undisturbed) CVaR_α of `cvar-cbc` values: α from the measure, which the
/// constructor has checked to be `cvar` or `wasserstein-ball`.
fn cbc_value(engine: &mut risk::RiskEngine, measure: &Measure, values: &[f64]) -> f64 {
    match cbc_alpha(measure) {
        Some(alpha) => cvar_value(engine, values, alpha),
        None => f64::NAN,
    }
}

/// Empirical CVaR_α of `values` (closed form), NaN if the input is invalid.
fn cvar_value(engine: &mut risk::RiskEngine, values: &[f64], alpha: f64) -> f64 {
    engine
        .estimate(
            &Measure::Cvar { alpha },
            &risk::RiskInput::new(values),
            risk::Path::ClosedForm,
        )
        .map(|e| e.value)
        .unwrap_or(f64::NAN)
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// First layer of a high-order CBF: `ψ = ∇φ·f + κ₁ φ`, `∇ψ = ∇²φ f + J_fᵀ∇φ + κ₁∇φ`
/// (valid when `∇φ·g = 0`, i.e. `φ` has relative degree 2).
fn hocbf_psi(
    v: f64,
    grad: &DVector<f64>,
    hess: &DMatrix<f64>,
    f: &DVector<f64>,
    jf: &DMatrix<f64>,
    k1: f64,
) -> (f64, DVector<f64>) {
    let psi = grad.dot(f) + k1 * v;
    let dpsi = hess * f + jf.transpose() * grad + grad * k1;
    (psi, dpsi)
}
