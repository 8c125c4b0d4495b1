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
//! [`EvalPath::ClosedForm`] evaluates a closed form (allocation-free in steady state
//! through [`RiskEngine::evaluate`]); [`EvalPath::Program`] builds the measure's LP and
//! solves it with Clarabel, reading π from the optimal duals (envelope theorem).
//! Both give the same numbers; the tests check that on hundreds of random cases.
//!
//! The field's baselines (Gaussian, Cantelli moment, conformal and sample-VaR
//! order statistics) are closed forms only; see [`baselines`].
//!
//! The uncertain-obstacle-centre measure (non-additive, two-dimensional noise) is in
//! [`centre`].
//!
//! Worked derivations: `docs/math.md#empirical-cvar`, `#wasserstein-dr-cvar` and
//! `#sensitivities-and-the-state-gradient`.
//!
//! Files: `measure` (the measures), `types` (input and estimate), `checks`
//! (validation), `engine` (the evaluation and its closed forms), `programs` (the
//! LPs), `chain` ([`chain_rule`]), `error`, `cvar` (the CVaR kernel) and
//! [`centre`].

pub mod baselines;
pub mod centre;
mod chain;
mod checks;
pub(crate) mod cvar;
mod engine;
mod error;
mod measure;
mod measure_name;
mod programs;
mod types;

pub use baselines::{Spread, SpreadCurvature};
pub use centre::{
    uncertain_centre_ball, uncertain_centre_ball_with_norm, GroundNorm, UncertainCentreEstimate,
};
pub use chain::chain_rule;
pub use checks::{validate, MAX_MAGNITUDE};
pub use engine::{estimate, RiskEngine, PROGRAM_TOLERANCE};
pub use error::RiskError;
pub use measure::{Measure, Support};
pub use measure_name::{MeasureName, DEFAULT_DELTA};
pub use types::{EvalPath, RiskEstimate, RiskInput, SolveStatus};
