//! Risk measures of sampled constraint values, their closed forms, their convex
//! programs (Clarabel), and their sensitivities.
//!
//! Sign convention: safe means `c ≤ 0`, larger `c` is worse. Every measure ρ here is
//! translation equivariant, `ρ(c + t) = ρ(c) + t`.
//!
//! ## Data model
//! A [`RiskInput`] holds the per-sample values `c_m` (`m = 1..N`), optional
//! probability weights `p_m` (uniform `1/N` by default) and, for the support-aware
//! measures, the additive noise samples `w_m` with `c_m = h_m + w_m`. With the noise
//! support `[lo, hi]` (a [`Support`]) each sample has the support bounds on `c`
//!
//! ```text
//!   u_m = c_m + (hi − w_m)  (= h + hi),      l_m = c_m − (w_m − lo)  (= h + lo).
//! ```
//!
//! For additive noise with one nominal `h` all `u_m` coincide (`c_hi = h + hi`) and
//! the measures below are exact; with per-sample `h_m` they are the formulas
//! evaluated sample-wise (documented per measure).
//!
//! ## Sensitivities and the state gradient
//! Every estimate carries `π_m = ∂ρ/∂c_m` **holding the support bounds on `c`
//! fixed**, `d_support_hi = ∂ρ/∂c_hi` and `d_support_lo = ∂ρ/∂c_lo` (a common shift
//! of all `u_m`, resp. all `l_m`), and `d_radius = ∂ρ/∂r` with `r = σ ε` the
//! effective Wasserstein radius on `c` (a ball of radius ε on ξ, with `w = σ(x) ξ`, is
//! a ball of radius σε on `c`). A caller with state `x` forms
//!
//! ```text
//!   ∇R = Σ_m π_m ∇c_m + d_support_hi ∇c_hi + d_support_lo ∇c_lo + d_radius ∇(σ ε),
//! ```
//!
//! and translation equivariance reads `Σ π_m + d_support_hi + d_support_lo = 1`.
//! [`chain_rule`] does the first sum (and `Σ π_m ∇²c_m`) for given per-sample
//! gradients and Hessians.
//!
//! ## Paths
//! [`Path::ClosedForm`] evaluates a closed form (allocation-free in steady state
//! through [`RiskEngine::evaluate`]); [`Path::Program`] builds the measure's LP and
//! solves it with Clarabel, reading π from the optimal duals (envelope theorem).
//! Both give the same numbers; the tests check that on hundreds of random cases.
//!
//! The uncertain-obstacle-centre measure (non-additive, two-dimensional noise) is in
//! [`centre`].
//!
//! Worked derivations: `docs/math.md#empirical-cvar`, `#wasserstein-dr-cvar` and
//! `#sensitivities-and-the-state-gradient`.

pub mod centre;
pub(crate) mod cvar;
mod programs;

use std::time::{Duration, Instant};

use nalgebra::{DMatrix, DVector};
use thiserror::Error;

use crate::diffopt::{DiffOptError, ReusableSolver, SolveOptions};
pub use centre::{
    uncertain_centre_ball, uncertain_centre_ball_with_norm, GroundNorm, UncertainCentreEstimate,
};

/// Bounds `[lo, hi]` of the additive noise `w` (not of `c`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Support {
    /// Lower bound of the noise.
    pub lo: f64,
    /// Upper bound of the noise.
    pub hi: f64,
}

/// A risk measure of the sampled values `c_1..c_N`. `K = 1/(1−α)` throughout.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Measure {
    /// `Σ_m p_m c_m`. π = p.
    Mean,
    /// `max_m c_m`, the sample worst case. Its program is the paper's "case 1" LP
    /// (eq. 1stcase): `min η + K Σ p_m s_m  s.t.  c_m − η ≤ s_m, c_m − η ≤ 0, s_m ≥ 0`,
    /// whose value is the maximum whatever α (the program path uses
    /// K = 1 since this measure has no α). π = 1 on the argmax.
    Worst,
    /// Empirical CVaR, `min_η η + K Σ_m p_m (c_m − η)₊` (Rockafellar–Uryasev LP).
    /// Closed form: sort descending, hand out mass 1−α: `π_m = p_m/(1−α)` for the
    /// samples fully in the tail, the remainder for the boundary sample, 0 after.
    /// With uniform weights and `k = (1−α)N ≤ 1` it is the maximum.
    Cvar {
        /// Confidence level α ∈ (0, 1).
        alpha: f64,
    },
    /// The paper's eq. (2ndcase) **exactly as written** — degenerate, never a default.
    ///
    /// **Warning.** Its three "≥ 0" rows per sample force
    /// `η ≤ min_m l_m = h + w_lo`, and as the objective coefficient of η is
    /// `1 − 2K < 0` the optimum sits there. Closed form (proved in the module source,
    /// checked against the LP in the tests):
    ///
    /// ```text
    ///   V = (1 − 2K) min_m l_m + K Σ_m p_m (u_m + ĉ_m),   ĉ_m = c_m + (1−λ)₊ (u_m − c_m),
    /// ```
    ///
    /// which for one `h` is ≥ `h + w_hi + α/(1−α)(w_hi − w_lo)`, far above even the
    /// robust worst case `h + w_hi` (≈ +19 at α = 0.95, support ±0.5): a CBF built on it
    /// is infeasible almost everywhere. π_m = K p_m min(λ, 1),
    /// d_support_hi = K(2 − min(λ,1)), d_support_lo = 1 − 2K.
    PaperCase2 {
        /// Confidence level α ∈ (0, 1).
        alpha: f64,
        /// Fixed penalty λ ≥ 0.
        lambda: f64,
        /// Noise support.
        support: Support,
    },
    /// The paper's penalised Wasserstein form with fixed λ and the inner sup exact
    /// (proved in the closed form below): `min_η η + K Σ p_m sup_{w∈[lo,hi]} [(h+w−η)₊ − λ|w − w_m|]`.
    /// The sup is attained at `w_m` or `hi`, so the value is the empirical CVaR of
    /// `ĉ_m = c_m + (1−λ)₊(u_m − c_m)`; with λ ≥ 1 it *is* the empirical CVaR. It
    /// upper-bounds the ball's worst case only after adding `λε/(1−α)`.
    /// π_m = min(λ,1) π̂_m, d_support_hi = 1 − min(λ,1) (π̂ the CVaR weights of ĉ).
    WassersteinPenalty {
        /// Confidence level α ∈ (0, 1).
        alpha: f64,
        /// Fixed penalty λ ≥ 0.
        lambda: f64,
        /// Noise support.
        support: Support,
    },
    /// Worst-case CVaR over the type-1 Wasserstein ball of radius ε (ground metric
    /// |·|) around the empirical distribution, λ optimised (Mohajerin Esfahani & Kuhn
    /// 2018). Unbounded support: `CVaR_emp + K r`; bounded:
    /// `min(c_hi, CVaR_emp + K r)` with `r = σ ε` the effective radius
    /// ([`RiskInput::radius_scale`]). `w_lo` never matters. With per-sample `h_m` the
    /// closed form is `min(CVaR(u), CVaR(c) + K r)`, the program restricted to
    /// λ ∈ {0, K}: an upper bound on the program, equal to it when the `h_m` coincide.
    WassersteinBall {
        /// Confidence level α ∈ (0, 1).
        alpha: f64,
        /// Radius ε ≥ 0 (on the noise ξ; multiplied by the radius scale σ).
        epsilon: f64,
        /// Noise support, or `None` for the whole line.
        support: Option<Support>,
    },
}

impl Measure {
    fn name(&self) -> &'static str {
        match self {
            Measure::Mean => "Mean",
            Measure::Worst => "Worst",
            Measure::Cvar { .. } => "Cvar",
            Measure::PaperCase2 { .. } => "PaperCase2",
            Measure::WassersteinPenalty { .. } => "WassersteinPenalty",
            Measure::WassersteinBall { .. } => "WassersteinBall",
        }
    }
    /// The same measure for data multiplied by `k > 0`: support and radius scale,
    /// α and λ do not.
    fn scaled(&self, k: f64) -> Measure {
        let sup = |s: Support| Support {
            lo: s.lo * k,
            hi: s.hi * k,
        };
        match *self {
            Measure::PaperCase2 {
                alpha,
                lambda,
                support,
            } => Measure::PaperCase2 {
                alpha,
                lambda,
                support: sup(support),
            },
            Measure::WassersteinPenalty {
                alpha,
                lambda,
                support,
            } => Measure::WassersteinPenalty {
                alpha,
                lambda,
                support: sup(support),
            },
            Measure::WassersteinBall {
                alpha,
                epsilon,
                support,
            } => Measure::WassersteinBall {
                alpha,
                epsilon: epsilon * k,
                support: support.map(sup),
            },
            m => m,
        }
    }

    fn support(&self) -> Option<Support> {
        match *self {
            Measure::PaperCase2 { support, .. } | Measure::WassersteinPenalty { support, .. } => {
                Some(support)
            }
            Measure::WassersteinBall { support, .. } => support,
            _ => None,
        }
    }
}

/// How to evaluate a measure; spelled `closed-form` / `program` in scenario files,
/// on the command line and in outputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum Path {
    /// The closed form (every measure here has one).
    #[default]
    ClosedForm,
    /// The measure's convex program, solved by Clarabel; π from its duals.
    Program,
}

/// The samples a measure is evaluated on.
#[derive(Debug, Clone, Copy)]
pub struct RiskInput<'a> {
    /// Per-sample values `c_m`.
    pub values: &'a [f64],
    /// Probability weights `p_m ≥ 0`, summing to 1 within 1e-9; `None` = uniform.
    pub weights: Option<&'a [f64]>,
    /// Additive noise samples `w_m` (`c_m = h_m + w_m`), needed by support-aware
    /// measures (PaperCase2, WassersteinPenalty, WassersteinBall with a support).
    pub noise: Option<&'a [f64]>,
    /// σ ≥ 0: the ball radius on `c` is `σ ε` (state-dependent noise `w = σ(x) ξ`).
    pub radius_scale: f64,
}

impl<'a> RiskInput<'a> {
    /// Values only, uniform weights, radius scale 1.
    pub fn new(values: &'a [f64]) -> Self {
        Self {
            values,
            weights: None,
            noise: None,
            radius_scale: 1.0,
        }
    }
    /// With probability weights.
    pub fn with_weights(mut self, weights: &'a [f64]) -> Self {
        self.weights = Some(weights);
        self
    }
    /// With the additive noise samples `w_m`.
    pub fn with_noise(mut self, noise: &'a [f64]) -> Self {
        self.noise = Some(noise);
        self
    }
    /// With the radius scale σ.
    pub fn with_radius_scale(mut self, sigma: f64) -> Self {
        self.radius_scale = sigma;
        self
    }
}

/// How an estimate was obtained.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub enum SolveStatus {
    /// A closed form.
    #[default]
    ClosedForm,
    /// Clarabel, with its status (`Solved` or `AlmostSolved`) and iterations.
    Clarabel {
        /// Clarabel's status (serialised as its name).
        #[serde(serialize_with = "crate::diffopt::serialize_status")]
        status: clarabel::solver::SolverStatus,
        /// Interior-point iterations.
        iterations: u32,
    },
}

/// A risk value with its sensitivities (see the module docs for their meaning).
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct RiskEstimate {
    /// ρ(c).
    pub value: f64,
    /// The VaR η at the optimum, where the measure has one.
    pub var: Option<f64>,
    /// π_m = ∂ρ/∂c_m in input order (support bounds on c held fixed).
    pub pi: Vec<f64>,
    /// ∂ρ/∂r, r = σε the effective radius (0 where no radius enters).
    pub d_radius: f64,
    /// ∂ρ/∂c_hi, a common shift of the upper support bounds on c.
    pub d_support_hi: f64,
    /// ∂ρ/∂c_lo, a common shift of the lower support bounds on c.
    pub d_support_lo: f64,
    /// Which path produced the numbers.
    pub path: Path,
    /// Closed form, or Clarabel's status and iterations.
    pub status: SolveStatus,
    /// Wall time of the evaluation (Clarabel's solve time on the program path).
    pub solve_time: Duration,
    /// The optimal η or the dual weights are not unique (ties across the VaR
    /// boundary, integral (1−α)N, the ball's cap switch, a sample on the bound that
    /// decides PaperCase2): `π` is then one valid subgradient.
    pub nonunique: bool,
}

/// Errors of the risk layer; each names the bad value.
#[derive(Debug, Clone, Error, PartialEq)]
pub enum RiskError {
    /// A scalar parameter outside its range.
    #[error("invalid parameter `{name}` = {value}: {reason}")]
    InvalidParameter {
        /// Parameter name (`alpha`, `epsilon`, `lambda`, `radius_scale`, `weights`).
        name: &'static str,
        /// Its value (for `weights`, their sum).
        value: f64,
        /// The valid range.
        reason: &'static str,
    },
    /// No samples.
    #[error("no samples (N = 0)")]
    Empty,
    /// Two arrays of different lengths.
    #[error("`{name}` has {got} entries, expected {expected}")]
    LengthMismatch {
        /// Which array.
        name: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// NaN or ±∞ in the data.
    #[error("non-finite `{name}` at index {index}: {value}")]
    NonFinite {
        /// Which array or parameter.
        name: &'static str,
        /// Index into it (0 for a scalar).
        index: usize,
        /// The value.
        value: f64,
    },
    /// A value so large that sums of it overflow.
    #[error("`{name}` at index {index} = {value:e} exceeds 1e150 in magnitude")]
    TooLarge {
        /// Which array.
        name: &'static str,
        /// Index into it.
        index: usize,
        /// The value.
        value: f64,
    },
    /// `lo > hi`.
    #[error("support inverted: lo = {lo} > hi = {hi}")]
    SupportInverted {
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
    /// A noise sample outside `[lo, hi]`.
    #[error("noise sample {index} = {value} outside the support [{lo}, {hi}]")]
    OutsideSupport {
        /// Index of the sample.
        index: usize,
        /// Its value.
        value: f64,
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
    /// A negative weight.
    #[error("weight {index} = {value} is negative")]
    NegativeWeight {
        /// Index of the weight.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// A support-aware measure was given no noise samples.
    #[error("measure {measure} needs the noise samples w_m (RiskInput::with_noise)")]
    MissingNoise {
        /// The measure.
        measure: &'static str,
    },
    /// Clarabel did not solve the program.
    #[error("Clarabel status {status} after {iterations} iterations")]
    Solver {
        /// Clarabel's status.
        status: clarabel::solver::SolverStatus,
        /// Iterations taken.
        iterations: u32,
    },
    /// The conic program could not be set up (a bug, reported rather than hidden).
    #[error("conic program setup failed: {0}")]
    Program(String),
}

impl From<DiffOptError> for RiskError {
    fn from(e: DiffOptError) -> Self {
        match e {
            DiffOptError::Solver { status, iterations } => RiskError::Solver { status, iterations },
            other => RiskError::Program(other.to_string()),
        }
    }
}

fn check_alpha(alpha: f64) -> Result<(), RiskError> {
    if alpha > 0.0 && alpha < 1.0 {
        Ok(())
    } else {
        Err(RiskError::InvalidParameter {
            name: "alpha",
            value: alpha,
            reason: "must lie in (0, 1)",
        })
    }
}

fn check_nonneg(name: &'static str, v: f64) -> Result<(), RiskError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(RiskError::InvalidParameter {
            name,
            value: v,
            reason: "must be finite and ≥ 0",
        })
    }
}

/// Largest magnitude of data a measure accepts: sums of a few values and support
/// shifts must stay finite (`f64::MAX + 1.9` is `inf`), with room to spare.
pub const MAX_MAGNITUDE: f64 = 1e150;

fn check_finite_slice(name: &'static str, v: &[f64]) -> Result<(), RiskError> {
    // One branch-free pass first (it vectorises; NaN and ±∞ fail `≤` too): the
    // filter calls this on every step's N values, and N reaches 10⁴.
    if all_within(v, MAX_MAGNITUDE) {
        return Ok(());
    }
    if let Some(index) = v.iter().position(|x| !x.is_finite()) {
        return Err(RiskError::NonFinite {
            name,
            index,
            value: v[index],
        });
    }
    match v.iter().position(|x| x.abs() > MAX_MAGNITUDE) {
        Some(index) => Err(RiskError::TooLarge {
            name,
            index,
            value: v[index],
        }),
        None => Ok(()),
    }
}

/// Whether every `|x| ≤ bound` (false for NaN), without early exit.
fn all_within(v: &[f64], bound: f64) -> bool {
    v.iter().fold(true, |ok, x| ok & (x.abs() <= bound))
}

/// Whether every `lo ≤ x ≤ hi` (false for NaN), without early exit.
fn all_in(v: &[f64], lo: f64, hi: f64) -> bool {
    v.iter().fold(true, |ok, &x| ok & (x >= lo) & (x <= hi))
}

pub(crate) fn check_support(s: Support) -> Result<(), RiskError> {
    if !s.lo.is_finite() {
        return Err(RiskError::NonFinite {
            name: "support.lo",
            index: 0,
            value: s.lo,
        });
    }
    if !s.hi.is_finite() {
        return Err(RiskError::NonFinite {
            name: "support.hi",
            index: 0,
            value: s.hi,
        });
    }
    if s.lo > s.hi {
        return Err(RiskError::SupportInverted { lo: s.lo, hi: s.hi });
    }
    check_finite_slice("support", &[s.lo, s.hi])
}

pub(crate) fn check_weights(w: &[f64], n: usize) -> Result<(), RiskError> {
    if w.len() != n {
        return Err(RiskError::LengthMismatch {
            name: "weights",
            expected: n,
            got: w.len(),
        });
    }
    check_finite_slice("weights", w)?;
    if let Some(index) = w.iter().position(|&x| x < 0.0) {
        return Err(RiskError::NegativeWeight {
            index,
            value: w[index],
        });
    }
    let sum: f64 = w.iter().sum();
    if (sum - 1.0).abs() > 1e-9 {
        return Err(RiskError::InvalidParameter {
            name: "weights",
            value: sum,
            reason: "must sum to 1 within 1e-9",
        });
    }
    Ok(())
}

/// Validate a measure and its input; never panics.
pub fn validate(measure: &Measure, input: &RiskInput<'_>) -> Result<(), RiskError> {
    let n = input.values.len();
    if n == 0 {
        return Err(RiskError::Empty);
    }
    if n > u32::MAX as usize {
        return Err(RiskError::LengthMismatch {
            name: "values",
            expected: u32::MAX as usize,
            got: n,
        });
    }
    check_finite_slice("values", input.values)?;
    if let Some(w) = input.weights {
        check_weights(w, n)?;
    }
    check_nonneg("radius_scale", input.radius_scale)?;
    match *measure {
        Measure::Mean | Measure::Worst => {}
        Measure::Cvar { alpha } => check_alpha(alpha)?,
        Measure::PaperCase2 { alpha, lambda, .. }
        | Measure::WassersteinPenalty { alpha, lambda, .. } => {
            check_alpha(alpha)?;
            check_nonneg("lambda", lambda)?;
        }
        Measure::WassersteinBall { alpha, epsilon, .. } => {
            check_alpha(alpha)?;
            check_nonneg("epsilon", epsilon)?;
        }
    }
    if let Some(s) = measure.support() {
        check_support(s)?;
        let w = input.noise.ok_or(RiskError::MissingNoise {
            measure: measure.name(),
        })?;
        if w.len() != n {
            return Err(RiskError::LengthMismatch {
                name: "noise",
                expected: n,
                got: w.len(),
            });
        }
        check_finite_slice("noise", w)?;
        if all_in(w, s.lo, s.hi) {
            return Ok(());
        }
        if let Some(index) = w.iter().position(|&x| x < s.lo || x > s.hi) {
            return Err(RiskError::OutsideSupport {
                index,
                value: w[index],
                lo: s.lo,
                hi: s.hi,
            });
        }
    }
    Ok(())
}

/// Reusable buffers (and solver settings) for evaluating measures every control
/// step. On the closed-form path, once the buffers have grown to N,
/// [`RiskEngine::evaluate`] does not allocate.
#[derive(Debug, Default)]
pub struct RiskEngine {
    pairs: Vec<(f64, u32)>,
    upper: Vec<f64>,
    lower: Vec<f64>,
    shifted: Vec<f64>,
    scratch_pi: Vec<f64>,
    solver: Option<ReusableSolver>,
    /// Clarabel tolerances for the program path.
    pub solve_options: SolveOptions,
    /// Keep the Clarabel solver between program-path calls of the same structure
    /// (measure, N, support) and update its data in place. Off by default: on this
    /// machine (2 cores) it saved 10–40 % at N ≤ 100 for most measures (CVaR N = 10:
    /// 53 → 33 µs) but was within noise or slower in a few cells (ball N = 10:
    /// 62 → 75 µs); see `benches/risk.rs`, `program_reuse`.
    pub reuse_solver: bool,
}

impl RiskEngine {
    /// An engine with default (tight, 1e-10) solver tolerances.
    pub fn new() -> Self {
        Self::default()
    }

    /// An engine with the given solver tolerances.
    pub fn with_solve_options(solve_options: SolveOptions) -> Self {
        Self {
            solve_options,
            ..Self::default()
        }
    }

    /// Evaluate and return a fresh estimate (allocates `pi`).
    pub fn estimate(
        &mut self,
        measure: &Measure,
        input: &RiskInput<'_>,
        path: Path,
    ) -> Result<RiskEstimate, RiskError> {
        let mut out = RiskEstimate::default();
        self.evaluate(measure, input, path, &mut out)?;
        Ok(out)
    }

    /// Evaluate into `out`, reusing its `pi` buffer.
    pub fn evaluate(
        &mut self,
        measure: &Measure,
        input: &RiskInput<'_>,
        path: Path,
        out: &mut RiskEstimate,
    ) -> Result<(), RiskError> {
        let start = Instant::now();
        validate(measure, input)?;
        let n = input.values.len();
        out.pi.clear();
        out.pi.resize(n, 0.0);
        out.d_radius = 0.0;
        out.d_support_hi = 0.0;
        out.d_support_lo = 0.0;
        out.var = None;
        out.nonunique = false;
        out.path = path;
        out.status = SolveStatus::ClosedForm;
        if let (Some(s), Some(w)) = (measure.support(), input.noise) {
            self.upper.clear();
            self.lower.clear();
            // u_m − c_m = hi − w_m ≥ 0 exactly in floating point.
            self.upper
                .extend(input.values.iter().zip(w).map(|(&c, &wm)| c + (s.hi - wm)));
            // The ball's closed form reads only the upper bounds.
            let needs_lower = path == Path::Program
                || matches!(
                    measure,
                    Measure::PaperCase2 { .. } | Measure::WassersteinPenalty { .. }
                );
            if needs_lower {
                self.lower
                    .extend(input.values.iter().zip(w).map(|(&c, &wm)| c - (wm - s.lo)));
            }
        }
        self.closed_form(measure, input, out);
        if path == Path::Program {
            // The closed form has set the uniqueness flag; the program overwrites the numbers.
            let nonunique = out.nonunique;
            let mut run = programs::Runner {
                opts: &self.solve_options,
                cache: if self.reuse_solver {
                    Some(&mut self.solver)
                } else {
                    None
                },
            };
            // Clarabel's tolerances are partly absolute, so data of order 1e9 came
            // back "Solved" but percents off. Every measure here is positively
            // homogeneous when c, w, the support and ε scale together (λ, π and
            // the sensitivities are invariant), so the program solves a copy
            // scaled by a power of two (exact in floating point) and the value is
            // scaled back. Data of ordinary size is solved as it is.
            let scale = program_scale(measure, input, &self.upper, &self.lower);
            let sol = if scale == 1.0 {
                programs::solve(measure, input, &self.upper, &self.lower, &mut run, out)?
            } else {
                let inv = 1.0 / scale;
                let sc = |v: &[f64]| -> Vec<f64> { v.iter().map(|x| x * inv).collect() };
                let values = sc(input.values);
                let noise = input.noise.map(sc);
                let (upper, lower) = (sc(&self.upper), sc(&self.lower));
                let scaled = RiskInput {
                    values: &values,
                    weights: input.weights,
                    noise: noise.as_deref(),
                    radius_scale: input.radius_scale,
                };
                let sol =
                    programs::solve(&measure.scaled(inv), &scaled, &upper, &lower, &mut run, out)?;
                out.value *= scale;
                out.var = out.var.map(|v| v * scale);
                sol
            };
            out.nonunique = nonunique;
            out.status = SolveStatus::Clarabel {
                status: sol.status,
                iterations: sol.iterations,
            };
            out.solve_time = sol.solve_time;
        } else {
            out.solve_time = start.elapsed();
        }
        // Inputs within MAX_MAGNITUDE keep every sum finite; a radius near f64::MAX
        // can still overflow K·r, which is reported rather than returned as ∞.
        if !out.value.is_finite() {
            return Err(RiskError::NonFinite {
                name: "value (overflow)",
                index: 0,
                value: out.value,
            });
        }
        Ok(())
    }

    // The closed forms index c, u, l and π by the same m; keep the loops explicit.
    #[allow(clippy::needless_range_loop)]
    fn closed_form(&mut self, measure: &Measure, input: &RiskInput<'_>, out: &mut RiskEstimate) {
        let c = input.values;
        let n = c.len();
        let p = input.weights;
        let weight = |m: usize| p.map_or(1.0 / n as f64, |w| w[m]);
        match *measure {
            Measure::Mean => {
                let total: f64 = (0..n).map(weight).sum();
                let mut v = 0.0;
                for m in 0..n {
                    out.pi[m] = weight(m) / total;
                    v += out.pi[m] * c[m];
                }
                out.value = v;
            }
            Measure::Worst => {
                let (mut best, mut arg, mut ties) = (f64::NEG_INFINITY, 0, false);
                for (m, &v) in c.iter().enumerate() {
                    if v > best {
                        (best, arg, ties) = (v, m, false);
                    } else if v == best {
                        ties = true;
                    }
                }
                out.pi[arg] = 1.0;
                out.value = best;
                out.var = Some(best);
                out.nonunique = ties;
            }
            Measure::Cvar { alpha } => {
                let r = cvar::cvar_kernel(c, p, 1.0 - alpha, &mut self.pairs, &mut out.pi);
                out.value = r.value;
                out.var = Some(r.var);
                out.nonunique = r.nonunique;
            }
            Measure::PaperCase2 { alpha, lambda, .. } => {
                // Proof of the closed form. Per sample the rows give
                //   s_m ≥ max(u, l, c) − η = u_m − η,
                //   L_m ≥ max(c + (1−λ)(u−c), c − (1+λ)(c−l), c) − η = ĉ_m − η,
                //   η ≤ min(u, l, c) = l_m;
                // so V = min_{η ≤ min l} η(1 − 2K) + K Σ p (u + ĉ), and 1 − 2K < 0
                // puts η at min_m l_m.
                let k = 1.0 / (1.0 - alpha);
                let lam = lambda.min(1.0);
                let lmin = self.lower.iter().fold(f64::INFINITY, |a, &l| a.min(l));
                let mut v = (1.0 - 2.0 * k) * lmin;
                for m in 0..n {
                    let chat = c[m] + (1.0 - lam) * (self.upper[m] - c[m]);
                    v += k * weight(m) * (self.upper[m] + chat);
                    out.pi[m] = k * weight(m) * lam;
                }
                out.value = v;
                out.var = Some(lmin);
                out.d_support_hi = k * (2.0 - lam);
                out.d_support_lo = 1.0 - 2.0 * k;
                // A sample on a support bound makes two rows of the LP coincide; their
                // duals can split between π and d_support.
                out.nonunique = on_a_bound(c, &self.upper, &self.lower);
            }
            Measure::WassersteinPenalty { alpha, lambda, .. } => {
                let lam = lambda.min(1.0);
                self.shifted.clear();
                self.shifted.extend(
                    c.iter()
                        .zip(&self.upper)
                        .map(|(&cm, &u)| cm + (1.0 - lam) * (u - cm)),
                );
                let r =
                    cvar::cvar_kernel(&self.shifted, p, 1.0 - alpha, &mut self.pairs, &mut out.pi);
                out.value = r.value;
                out.var = Some(r.var);
                out.d_support_hi = 1.0 - lam;
                out.pi.iter_mut().for_each(|q| *q *= lam);
                // A sample on a support bound makes two candidate rows coincide: ĉ has
                // a kink in (c_m, u_m) there, and the duals can split.
                out.nonunique = r.nonunique || on_a_bound(c, &self.upper, &self.lower);
            }
            Measure::WassersteinBall {
                alpha,
                epsilon,
                support,
            } => {
                let k = 1.0 / (1.0 - alpha);
                let radius = epsilon * input.radius_scale;
                let r = cvar::cvar_kernel(c, p, 1.0 - alpha, &mut self.pairs, &mut out.pi);
                let ball = r.value + k * radius;
                out.value = ball;
                out.var = Some(r.var);
                out.d_radius = k;
                out.nonunique = r.nonunique;
                if support.is_some() && !cap_surely_above(&out.pi, &self.upper, ball) {
                    self.scratch_pi.clear();
                    self.scratch_pi.resize(n, 0.0);
                    let cap = cvar::cvar_kernel(
                        &self.upper,
                        p,
                        1.0 - alpha,
                        &mut self.pairs,
                        &mut self.scratch_pi,
                    );
                    let scale = 1.0 + cap.value.abs().max(ball.abs());
                    if (cap.value - ball).abs() <= 1e-12 * scale {
                        out.nonunique = true;
                    }
                    if cap.value < ball {
                        // λ* = 0: the worst case moves every atom to its upper bound.
                        out.value = cap.value;
                        out.var = Some(cap.var);
                        out.d_radius = 0.0;
                        out.d_support_hi = 1.0;
                        out.pi.iter_mut().for_each(|q| *q = 0.0);
                        out.nonunique |=
                            cap.nonunique && self.upper.iter().any(|&u| u != self.upper[0]);
                    }
                }
            }
        }
    }
}

/// Whether `CVaR(upper) > ball` by far more than rounding, without computing it:
/// CVaR is the largest `q·u` over its dual set, which holds the π just found for
/// c, so `CVaR(upper) ≥ π·upper`. Then the capped branch is not taken and the
/// near-tie flag stays off, exactly as the full evaluation decides (the margin,
/// 1e-9 relative plus N roundings, is far above both sums' rounding error and
/// the 1e-12 tie tolerance), and the second kernel call can be skipped.
fn cap_surely_above(pi: &[f64], upper: &[f64], ball: f64) -> bool {
    if pi.len() != upper.len() || upper.is_empty() {
        return false;
    }
    let (mut lb, mut big) = (0.0, ball.abs());
    for (&p, &u) in pi.iter().zip(upper) {
        lb += p * u;
        big = big.max(u.abs());
    }
    let tol = (1e-9 + 4.0 * upper.len() as f64 * f64::EPSILON) * (1.0 + big + lb.abs());
    lb.is_finite() && lb - ball > tol
}

fn on_a_bound(c: &[f64], upper: &[f64], lower: &[f64]) -> bool {
    c.iter()
        .zip(upper.iter().zip(lower))
        .any(|(&cm, (&u, &l))| cm == u || cm == l)
}

/// One-shot evaluation (allocates an engine; use [`RiskEngine`] in a loop).
pub fn estimate(
    measure: &Measure,
    input: &RiskInput<'_>,
    path: Path,
) -> Result<RiskEstimate, RiskError> {
    RiskEngine::new().estimate(measure, input, path)
}

/// The power of two the program's data is divided by: 1 while the largest
/// magnitude (values, support-shifted values, radius) is within [2⁻¹⁰, 2¹⁰].
fn program_scale(measure: &Measure, input: &RiskInput<'_>, upper: &[f64], lower: &[f64]) -> f64 {
    let radius = match *measure {
        Measure::WassersteinBall { epsilon, .. } => epsilon * input.radius_scale,
        _ => 0.0,
    };
    let big = input
        .values
        .iter()
        .chain(upper)
        .chain(lower)
        .fold(radius.abs(), |m, v| m.max(v.abs()));
    const LO: f64 = 1.0 / 1024.0;
    const HI: f64 = 1024.0;
    if !(big.is_finite() && big > 0.0) || (LO..=HI).contains(&big) {
        1.0
    } else {
        2f64.powi(big.log2().round() as i32)
    }
}

/// Chain rule through the sensitivities: `∇R = Σ_m π_m ∇c_m` and, when per-sample
/// Hessians are given, `∇²R = Σ_m π_m ∇²c_m` (exact almost everywhere for the LP
/// measures, whose π is locally constant). The support and radius
/// terms (`d_support_hi ∇c_hi + d_radius ∇(σε)`) are left to the caller.
///
/// `grads\[m\]` is `∇_x c_m` (all of one dimension n); `hessians\[m\]` is `∇²_x c_m`
/// (n × n).
pub fn chain_rule(
    pi: &[f64],
    grads: &[DVector<f64>],
    hessians: Option<&[DMatrix<f64>]>,
) -> Result<(DVector<f64>, Option<DMatrix<f64>>), RiskError> {
    if pi.is_empty() {
        return Err(RiskError::Empty);
    }
    if grads.len() != pi.len() {
        return Err(RiskError::LengthMismatch {
            name: "grads",
            expected: pi.len(),
            got: grads.len(),
        });
    }
    let dim = grads[0].len();
    let mut g = DVector::zeros(dim);
    for (gm, &w) in grads.iter().zip(pi) {
        if gm.len() != dim {
            return Err(RiskError::LengthMismatch {
                name: "gradient dimension",
                expected: dim,
                got: gm.len(),
            });
        }
        g.axpy(w, gm, 1.0);
    }
    let h = match hessians {
        None => None,
        Some(hs) => {
            if hs.len() != pi.len() {
                return Err(RiskError::LengthMismatch {
                    name: "hessians",
                    expected: pi.len(),
                    got: hs.len(),
                });
            }
            let mut h = DMatrix::zeros(dim, dim);
            for (hm, &w) in hs.iter().zip(pi) {
                if hm.shape() != (dim, dim) {
                    return Err(RiskError::LengthMismatch {
                        name: "hessian dimension",
                        expected: dim * dim,
                        got: hm.len(),
                    });
                }
                h += hm * w;
            }
            Some(h)
        }
    };
    Ok((g, h))
}
