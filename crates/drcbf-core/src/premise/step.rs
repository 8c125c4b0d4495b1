//! The premise of the guarantee at one step, and the world's violation
//! probability it is judged by.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::barrier::{Barrier, NoiseEntry};
use crate::noise::Noise;

/// The premise of the DR guarantee for one obstacle at one step (see
/// [`crate::premise`]): the theorem says `R(x_t) ≤ 0` implies
/// `P_true(h(x_t, w) > 0) ≤ 1 − α` when the world's law is in the ambiguity set.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct PremiseStep {
    /// Exact `W1` between the world's law at this step and the empirical law of the
    /// controller's samples (NaN for noise of dimension ≠ 1: not evaluated).
    pub w1_to_samples: f64,
    /// The world's mass outside the declared support (0 without a support).
    pub mass_outside_support: f64,
    /// Bounds on that W1 where it has no closed form (the uncertain centre's
    /// planar noise, [`super::planar`]); both equal `w1_to_samples` otherwise.
    pub w1_lower: f64,
    /// The upper bound.
    pub w1_upper: f64,
    /// Whether the filter's own `R(x_t) ≤ 0` held on those samples.
    pub risk_nonpositive: bool,
    /// The premise could not be decided: `w1_lower ≤ ε < w1_upper` (and the rest
    /// held). Counted apart, never as held.
    pub undecided: bool,
    /// `W1 ≤ ε` (its upper bound, for planar noise), no mass outside the support,
    /// and `R ≤ 0` (ε = 0 for measures other than the ball, so the premise then
    /// never holds for a continuous law).
    pub holds: bool,
    /// The premise held and `P_true > 1 − α` at the state the controller read (its
    /// estimate under `mismatch.state_noise_std`, where its `R` was evaluated): the
    /// theorem says this cannot happen, so it is a defect of the implementation.
    pub theorem_violated: bool,
    /// `W1` between the world's law *clamped onto the support* and the samples
    /// (equal to `w1_to_samples` without a support; [`super::w1_clamped_to_empirical`]).
    pub w1_clamped: f64,
    /// The premise on the support: `w1_clamped ≤ ε` and `R ≤ 0`. It implies the
    /// weaker `P_true ≤ 1 − α + support_slack` (additive noise, or scaled noise
    /// `h₀ + σξ` with σ > 0 and the support on ξ).
    pub holds_on_support: bool,
    /// The slack of that bound, the one-sided `P(w > hi)`: clamping onto the
    /// support lowers only the values above hi (0 without a support).
    pub support_slack: f64,
    /// `holds_on_support` and `P_true > 1 − α + support_slack`: a defect too.
    pub support_bound_violated: bool,
    /// The world's exact `CVaR_α(h(x, w))` at the state the controller read
    /// (measure `wasserstein-ball`, additive or scaled scalar noise; NaN otherwise).
    pub cvar_world: f64,
    /// The premise held and `cvar_world > R` beyond rounding: a defect.
    pub cvar_violated: bool,
}

/// Exact true violation probability `P_true(h(x, w) > 0)` of one barrier under the
/// true noise law `truth` (components of a multi-dimensional `w` i.i.d.).
///
/// * [`NoiseEntry::Additive`] `h₀ + w`: `P(w > −h₀)`, the survival function.
/// * [`NoiseEntry::Scaled`] `h₀ + σξ`: `P(ξ > −h₀/σ)` (σ > 0), else the indicator.
/// * [`NoiseEntry::UncertainCentre`] `h = ρ² − ‖p − (c + w)‖²`, `w ∈ ℝ²` (or a
///   [`NoiseEntry::General`] barrier recognised as that formula by checking `h`,
///   with `(c, ρ)` from its [`Shape::disc`](crate::barrier::Shape::disc), at four
///   probe values of `w`): `P(‖d − w‖ < ρ)`, `d = p − c`, by [`Noise::disc_probability`] — exact
///   non-central χ² series for Gaussian noise, adaptive Gauss–Legendre quadrature
///   (absolute error ≤ 1e-12) for every other law. No Monte Carlo.
/// * any other `General` barrier (none is built in): a Monte-Carlo estimate over
///   `mc` (`noise_dim`-sized rows of true-noise draws); when `mc` holds no full row,
///   over 2000 rows drawn here from `truth` with a fixed seed.
pub fn violation_probability(b: &dyn Barrier, x: &[f64], truth: &Noise, mc: &[f64]) -> f64 {
    let h0 = b.value(x, &[0.0, 0.0]);
    match b.noise_entry(x) {
        // h₀ + w > 0  ⇔  w > −h₀
        NoiseEntry::Additive => truth.sf(-h0),
        // h₀ + σ ξ > 0  ⇔  ξ > −h₀/σ  (σ > 0)
        NoiseEntry::Scaled { sigma, .. } if sigma > 0.0 => truth.sf(-h0 / sigma),
        NoiseEntry::Scaled { .. } => (h0 > 0.0) as u8 as f64,
        NoiseEntry::UncertainCentre {
            centre,
            radius,
            position: [i, j],
        } => truth.disc_probability([x[i] - centre[0], x[j] - centre[1]], radius),
        NoiseEntry::General => {
            let (c, rho) = crate::barrier::disc(b).unwrap_or(([0.0; 2], f64::NAN));
            let d = [x[0] - c[0], x[1] - c[1]];
            let disc = |w: &[f64; 2]| rho * rho - (d[0] - w[0]).powi(2) - (d[1] - w[1]).powi(2);
            let probes = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [-0.7, 0.3]];
            let is_centre = b.noise_dim() == 2
                && probes.iter().all(|w| {
                    let (v, m) = (b.value(x, w), disc(w));
                    (v - m).abs() <= 1e-9 * (1.0 + m.abs())
                });
            if is_centre {
                // h > 0  ⇔  ‖d − w‖ < ρ
                return truth.disc_probability(d, rho);
            }
            let dim = b.noise_dim().max(1);
            let own: Vec<f64>;
            let draws = if mc.len() >= dim {
                mc
            } else {
                let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_7e57);
                own = (0..2000 * dim).map(|_| truth.sample(&mut rng)).collect();
                &own
            };
            let n = draws.len() / dim;
            let hits = draws
                .chunks_exact(dim)
                .filter(|w| b.value(x, w) > 0.0)
                .count();
            hits as f64 / n.max(1) as f64
        }
    }
}
