//! The field's risk-aware baselines as measures of the same samples: two moment
//! forms (Gaussian chance constraint, Cantelli's distribution-free bound) and two
//! order statistics (the conformal / scenario quantile and the sample VaR with a
//! binomial confidence correction).
//!
//! With the empirical law's mean `m = Σ p_m c_m` and standard deviation
//! `s = sqrt(Σ p_m (c_m − m)²)`:
//!
//! ```text
//!   gaussian:   ρ = m + Φ⁻¹(α) s                 exact VaR_α when c is Gaussian with (m, s)
//!   moment:     ρ = m + sqrt(α/(1−α)) s          Cantelli: P(c > 0) ≤ 1 − α for every law
//!                                                with mean m and std s once ρ ≤ 0 (it is also
//!                                                the worst-case CVaR_α over those laws)
//!   conformal:  ρ = c_(k),  k = ⌈(N + 1) α⌉      P(c_new ≤ c_(k)) ≥ α over draws of the samples
//!   sample-var: ρ = c_(k),  k = min{k : P(Bin(N, α) ≤ k − 1) ≥ 1 − δ}
//!                                                P(c_(k) ≥ VaR_α) ≥ 1 − δ over draws of the samples
//! ```
//!
//! (`c_(k)` the k-th smallest.) Sensitivities: `∂m/∂c_m = p_m`,
//! `∂s/∂c_m = p_m (c_m − m)/s`, so `π_m = p_m (1 + z (c_m − m)/s)` (Σ π = 1); at
//! `s = 0` the one-sided derivative is used (`π = p`, flagged non-unique). The
//! order statistics put `π = 1` on the selected sample (ties flagged, as the CVaR
//! kernel does). None of them has a convex program: the moment forms are a
//! closed form already, an order statistic is not convex in `c`.
//!
//! The moment forms are not linear in `c`, so `∇²ρ ≠ Σ π_m ∇²c_m` in general:
//! `∇²ρ = Σ π_m ∇²c_m + (z/s) [Σ p_m D_m D_mᵀ − ∇s ∇sᵀ]`, `D_m = ∇c_m − ∇m`
//! ([`SpreadCurvature`]). The bracket vanishes when every `c_m = h₀(x) + σ(x) w_m`
//! (additive and scaled noise: `D_m = (w_m − w̄) ∇σ` and `∇s = sd(w) ∇σ`).

use nalgebra::{DMatrix, DVector};

use super::RiskError;

/// `Φ⁻¹(α)`, the standard normal quantile (statrs' `erfc_inv`, about 1e-15).
pub fn gaussian_score(alpha: f64) -> f64 {
    -std::f64::consts::SQRT_2 * statrs::function::erf::erfc_inv(2.0 * alpha)
}

/// `sqrt(α/(1 − α))`, Cantelli's one-sided factor: `P(X − μ ≥ kσ) ≤ 1/(1 + k²)`,
/// and `1/(1 + k²) = 1 − α`.
pub fn cantelli_score(alpha: f64) -> f64 {
    (alpha / (1.0 - alpha)).sqrt()
}

/// The conformal rank `⌈(N + 1) α⌉` (1-based), `None` when it exceeds N (then no
/// sample promises coverage α: N must be at least `⌈α/(1 − α)⌉`).
pub fn conformal_rank(n: usize, alpha: f64) -> Option<usize> {
    // (N + 1)·α in floating point can land a hair above an integer it equals.
    let x = (n as f64 + 1.0) * alpha;
    let k = if (x - x.round()).abs() <= 1e-9 * x.max(1.0) {
        x.round()
    } else {
        x.ceil()
    };
    let k = (k as usize).max(1);
    (k <= n).then_some(k)
}

/// `P(Bin(n, p) ≤ j)`, through the regularised incomplete beta:
/// `I_{1−p}(n − j, j + 1)` for `j < n`.
pub fn binomial_cdf(j: usize, n: usize, p: f64) -> f64 {
    if j >= n {
        return 1.0;
    }
    statrs::function::beta::checked_beta_reg((n - j) as f64, j as f64 + 1.0, 1.0 - p)
        .unwrap_or(f64::NAN)
}

/// The sample-VaR rank: the least k with `P(Bin(N, α) ≤ k − 1) ≥ 1 − δ`, so that
/// `c_(k) ≥ VaR_α` with probability at least `1 − δ` over i.i.d. samples of a
/// continuous law (`c_(k) < VaR_α` needs k samples below the α-quantile). `None`
/// when even `c_(N)` cannot (`α^N > δ`: N must be at least `ln δ / ln α`).
pub fn sample_var_rank(n: usize, alpha: f64, delta: f64) -> Option<usize> {
    if n == 0 || binomial_cdf(n - 1, n, alpha) < 1.0 - delta {
        return None;
    }
    // The CDF rises with k: bisect on the least k that reaches 1 − δ.
    let (mut lo, mut hi) = (1usize, n);
    while lo < hi {
        let mid = lo + (hi - lo) / 2;
        if binomial_cdf(mid - 1, n, alpha) >= 1.0 - delta {
            hi = mid;
        } else {
            lo = mid + 1;
        }
    }
    Some(lo)
}

/// What the moment forms keep for their Hessian ([`SpreadCurvature`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Spread {
    /// The score `z` of `ρ = m + z s`.
    pub score: f64,
    /// The empirical mean m.
    pub mean: f64,
    /// The empirical standard deviation s.
    pub std: f64,
}

/// `ρ = m + z s` into `(value, π)`; returns the [`Spread`] and whether `s = 0`.
pub(super) fn moment_form(
    c: &[f64],
    weights: Option<&[f64]>,
    score: f64,
    pi: &mut [f64],
) -> (f64, Spread, bool) {
    let n = c.len();
    let p = |m: usize| weights.map_or(1.0 / n as f64, |w| w[m]);
    let mean: f64 = (0..n).map(|m| p(m) * c[m]).sum();
    let var: f64 = (0..n).map(|m| p(m) * (c[m] - mean).powi(2)).sum();
    let std = var.sqrt();
    // s = 0, or NaN from no spread at all.
    let flat = std.is_nan() || std <= 0.0;
    for (m, q) in pi.iter_mut().enumerate() {
        *q = if flat {
            p(m)
        } else {
            p(m) * (1.0 + score * (c[m] - mean) / std)
        };
    }
    (mean + score * std, Spread { score, mean, std }, flat)
}

/// The k-th smallest of `c` (1-based) with `π = 1` on it; `(value, ties)`.
pub(super) fn order_statistic(
    c: &[f64],
    k: usize,
    pairs: &mut Vec<(f64, u32)>,
    pi: &mut [f64],
) -> (f64, bool) {
    pi.iter_mut().for_each(|q| *q = 0.0);
    pairs.clear();
    pairs.extend(c.iter().enumerate().map(|(i, &v)| (v, i as u32)));
    let (_, &mut (v, i), _) = pairs.select_nth_unstable_by(k - 1, |a, b| a.0.total_cmp(&b.0));
    pi[i as usize] = 1.0;
    let ties = c.iter().filter(|&&x| x == v).count() > 1;
    (v, ties)
}

/// The rank an order-statistic measure selects for N samples, or the error that
/// says how many it needs.
pub(super) fn rank_or_error(
    measure: &'static str,
    n: usize,
    rank: Option<usize>,
    needed: impl Fn() -> usize,
) -> Result<usize, RiskError> {
    rank.ok_or_else(|| RiskError::TooFewSamples {
        measure,
        got: n,
        needed: needed(),
    })
}

/// The least N for which [`conformal_rank`] exists.
pub fn conformal_min_samples(alpha: f64) -> usize {
    // ⌈(N + 1)α⌉ ≤ N  ⇔  N ≥ α/(1 − α), up to rounding: start just below.
    let guess = (alpha / (1.0 - alpha)).floor().max(1.0) as usize;
    (guess.saturating_sub(2).max(1)..)
        .find(|&n| conformal_rank(n, alpha).is_some())
        .unwrap_or(usize::MAX)
}

/// The least N for which [`sample_var_rank`] exists (`α^N ≤ δ`).
pub fn sample_var_min_samples(alpha: f64, delta: f64) -> usize {
    let guess = (delta.ln() / alpha.ln()).floor().max(1.0) as usize;
    (guess.saturating_sub(2).max(1)..)
        .find(|&n| sample_var_rank(n, alpha, delta).is_some())
        .unwrap_or(usize::MAX)
}

/// The least N an order-statistic measure accepts (`None` for every other
/// measure, and for parameters outside their ranges, which validation refuses).
pub fn min_samples(measure: &super::Measure) -> Option<usize> {
    let unit = |v: f64| v > 0.0 && v < 1.0;
    match *measure {
        super::Measure::Conformal { alpha } if unit(alpha) => Some(conformal_min_samples(alpha)),
        super::Measure::SampleVar { alpha, delta } if unit(alpha) && unit(delta) => {
            Some(sample_var_min_samples(alpha, delta))
        }
        _ => None,
    }
}

/// Accumulates the moment forms' extra Hessian term
/// `(z/s) [Σ p_m D_m D_mᵀ − ∇s ∇sᵀ]` from per-sample gradients (module docs):
/// `Σ p D Dᵀ = Σ p ∇c ∇cᵀ − ∇m ∇mᵀ` and `s ∇s = Σ p (c_m − m) ∇c_m`.
#[derive(Debug, Clone)]
pub struct SpreadCurvature {
    second: DMatrix<f64>,
    mean_grad: DVector<f64>,
    std_grad: DVector<f64>,
}

impl SpreadCurvature {
    /// An accumulator for states of dimension `n`.
    pub fn new(n: usize) -> Self {
        Self {
            second: DMatrix::zeros(n, n),
            mean_grad: DVector::zeros(n),
            std_grad: DVector::zeros(n),
        }
    }
    /// Starts a new sum (no allocation).
    pub fn clear(&mut self) {
        self.second.fill(0.0);
        self.mean_grad.fill(0.0);
        self.std_grad.fill(0.0);
    }
    /// Adds sample m: its weight `p_m`, value `c_m` and gradient `∇c_m`.
    pub fn add(&mut self, spread: &Spread, p: f64, c: f64, grad: &[f64]) {
        let n = self.mean_grad.len();
        for r in 0..n {
            self.mean_grad[r] += p * grad[r];
            self.std_grad[r] += p * (c - spread.mean) * grad[r];
            for k in 0..n {
                self.second[(r, k)] += p * grad[r] * grad[k];
            }
        }
    }
    /// Adds the term into `hess` (nothing at `s = 0`, where ρ has no Hessian).
    pub fn add_to(&self, spread: &Spread, hess: &mut DMatrix<f64>) {
        let s = spread.std;
        if s.is_nan() || s <= 0.0 {
            return;
        }
        let f = spread.score / s;
        let n = self.mean_grad.len();
        for r in 0..n {
            for k in 0..n {
                let d = self.second[(r, k)]
                    - self.mean_grad[r] * self.mean_grad[k]
                    - self.std_grad[r] * self.std_grad[k] / (s * s);
                hess[(r, k)] += f * d;
            }
        }
    }
}

#[cfg(test)]
mod tests;
