//! The premise of the distributionally robust guarantee, computed exactly.
//!
//! The DR-CBF's `R(x) ≤ 0` (worst-case CVaR over the type-1 Wasserstein ball of
//! radius ε around the controller's samples, optionally restricted to a support
//! `[lo, hi]`) implies `P(h(x, w) > 0) ≤ 1 − α` for the true law `P` only if `P` is
//! in that ambiguity set:
//!
//! ```text
//!   W1(P, P̂_N) ≤ ε      and, when a support is declared,  P(w ∉ [lo, hi]) = 0,
//! ```
//!
//! where `P̂_N` is the empirical law of the samples the controller used *at that
//! step*. This module computes both quantities from the true law's CDF — no
//! sampling — and the finite-sample radius that covers `P` with a given
//! confidence.
//!
//! ## W1 between a law and samples
//! In one dimension `W1(P, P̂_N) = ∫ |F(t) − F̂_N(t)| dt`. With the sorted samples
//! `s_1 ≤ … ≤ s_N`, `F̂_N = k/N` on `[s_k, s_{k+1})`, so the integral splits into the
//! two tails and `N − 1` pieces on which `F − k/N` changes sign at most once (F is
//! monotone). Each piece is exact through the integrated CDF
//! `G(t) = ∫_{−∞}^t F = E[(t − X)₊]`, which every law here has in closed form:
//!
//! ```text
//!   ∫_{−∞}^{s_1} F = G(s_1),    ∫_{s_N}^{∞} (1 − F) = E[(X − s_N)₊] = G(s_N) − s_N + E[X],
//!   ∫_a^b (F − c) = G(b) − G(a) − c (b − a),   split at F(t*) = c when F − c changes sign.
//! ```
//!
//! The theorem, the per-step check and what a violation means:
//! `docs/math.md#the-guarantee-and-its-premise`.

mod obstacle;
pub mod planar;
mod step;
pub use obstacle::{
    ObstacleStep, ObstacleVerdict, PremiseJudge, PremiseSet, CVAR_TOLERANCE, P_TOLERANCE,
};
pub use planar::{w1_bounds_iid2, PlanarW1};
pub use step::{violation_probability, PremiseStep};

use crate::noise::Noise;

/// `E[X]` (NaN for a Student-t with ν ≤ 1).
pub fn mean(law: &Noise) -> f64 {
    match *law {
        Noise::Gaussian { mean, .. } | Noise::Laplace { mean, .. } => mean,
        Noise::StudentT { mean, dof, .. } => {
            if dof > 1.0 {
                mean
            } else {
                f64::NAN
            }
        }
        Noise::Uniform { lo, hi } => 0.5 * (lo + hi),
        Noise::Mixture {
            mean1,
            mean2,
            weight,
            ..
        } => (1.0 - weight) * mean1 + weight * mean2,
        // T only moves mass up, by the transport cost in total.
        Noise::CvarWorst { ref base, .. } | Noise::ChanceWorst { ref base, .. } => {
            mean(base) + law.adversarial_map().map_or(f64::NAN, |m| m.cost())
        }
    }
}

/// The point `t ∈ [a, b]` with `F(t) = c`, for `F(a) < c < F(b)`: Newton steps
/// from the secant guess, kept inside the bracket (bisection when a step leaves
/// it). The integrand |F − c| vanishes at the crossing, so an error δ in `t`
/// changes the integral by only `f(t)·δ²`.
fn crossing(law: &Noise, c: f64, (mut a, fa): (f64, f64), (mut b, fb): (f64, f64)) -> f64 {
    let mut t = a + (c - fa) / (fb - fa) * (b - a);
    for _ in 0..60 {
        let ft = law.cdf(t);
        let r = ft - c;
        if r == 0.0 {
            return t;
        }
        if r < 0.0 {
            a = t;
        } else {
            b = t;
        }
        let slope = law.pdf(t);
        let next = t - r / slope;
        let next = if slope > 0.0 && next > a && next < b {
            next
        } else {
            0.5 * (a + b)
        };
        if (next - t).abs() <= 1e-15 * (1.0 + t.abs()) || b - a <= 1e-15 * (1.0 + t.abs()) {
            return next;
        }
        t = next;
    }
    t
}

/// `∫_a^b |F(t) − c| dt` for `a ≤ b`, exact through `G`, given `F` and `G` at the
/// ends.
fn abs_dev(law: &Noise, c: f64, (a, fa, ga): (f64, f64, f64), (b, fb, gb): (f64, f64, f64)) -> f64 {
    if b <= a {
        return 0.0;
    }
    let above = |g0: f64, g1: f64, t0: f64, t1: f64| (g1 - g0) - c * (t1 - t0);
    if fa >= c {
        above(ga, gb, a, b).max(0.0)
    } else if fb <= c {
        (-above(ga, gb, a, b)).max(0.0)
    } else {
        let t = crossing(law, c, (a, fa), (b, fb));
        let gt = law.integrated_cdf(t);
        (-above(ga, gt, a, t)).max(0.0) + above(gt, gb, t, b).max(0.0)
    }
}

/// Exact `W1(P, P̂_N) = ∫ |F − F̂_N|` between a law and the empirical law of
/// `samples` (uniform weights; `scratch` is reused for the sorted copy).
///
/// ∞ when the law has no mean; NaN for no samples or a non-finite sample.
pub fn w1_to_empirical(law: &Noise, samples: &[f64], scratch: &mut Vec<f64>) -> f64 {
    if samples.is_empty() || samples.iter().any(|s| !s.is_finite()) {
        return f64::NAN;
    }
    let mu = mean(law);
    if !mu.is_finite() {
        return f64::INFINITY;
    }
    scratch.clear();
    scratch.extend_from_slice(samples);
    scratch.sort_by(f64::total_cmp);
    let s = &scratch[..];
    let n = s.len();
    let first = s[0];
    let last = s[n - 1];
    // F and G once per sample, then one piece per gap.
    let mut prev = (first, law.cdf(first), law.integrated_cdf(first));
    let mut w = prev.2.max(0.0);
    for (k, &b) in s.iter().enumerate().skip(1) {
        let next = if b == prev.0 {
            prev
        } else {
            (b, law.cdf(b), law.integrated_cdf(b))
        };
        w += abs_dev(law, k as f64 / n as f64, prev, next);
        prev = next;
    }
    w += (prev.2 - last + mu).max(0.0);
    w
}

/// Exact `W1(T#P, P̂_N)` for the law clamped onto the support, `T(w) = clamp(w, lo,
/// hi)`, against samples inside `[lo, hi]`: `∫_lo^hi |F − F̂_N|` (both CDFs are 0
/// below lo and 1 from hi on). Clamping is 1-Lipschitz and fixes the samples, so
/// `W1(T#P, P̂_N) ≤ W1(P, P̂_N)`, and `T#P` lies on the support: when it is ≤ ε the
/// ball contains `T#P`, and for additive noise
/// `P(h > 0) ≤ T#P(h > 0) + P(w ∉ [lo, hi]) ≤ 1 − α + P(w ∉ [lo, hi])` wherever
/// R ≤ 0. NaN for no samples, a sample outside `[lo, hi]`, or `lo > hi`.
pub fn w1_clamped_to_empirical(
    law: &Noise,
    samples: &[f64],
    (lo, hi): (f64, f64),
    scratch: &mut Vec<f64>,
) -> f64 {
    if samples.is_empty() || lo > hi || samples.iter().any(|s| !(*s >= lo && *s <= hi)) {
        return f64::NAN;
    }
    scratch.clear();
    scratch.extend_from_slice(samples);
    scratch.sort_by(f64::total_cmp);
    let s = &scratch[..];
    let n = s.len();
    let at = |t: f64| (t, law.cdf(t), law.integrated_cdf(t));
    let mut prev = at(lo);
    let mut w = 0.0;
    for (k, &b) in s.iter().enumerate() {
        let next = if b == prev.0 { prev } else { at(b) };
        w += abs_dev(law, k as f64 / n as f64, prev, next);
        prev = next;
    }
    let end = at(hi);
    w + abs_dev(law, 1.0, prev, end)
}

/// `W1(P, P̂_N)` for one law and many sample sets of the same size N — the
/// per-step premise — without a root search per gap.
///
/// In quantile form `W1 = Σ_k ∫_{(k−1)/N}^{k/N} |Q(u) − s_(k)| du`. With the partial
/// first moment `M(u) = ∫_0^u Q = Q(u)·u − G(Q(u))`, each piece splits at
/// `u* = F(s_(k))` (clamped into its interval), where `M(u*) = s F(s) − G(s)`:
///
/// ```text
///   ∫ |Q − s| = s(u* − u_{k−1}) − (M(u*) − M_{k−1}) + (M_k − M(u*)) − s(u_k − u*).
/// ```
///
/// `M_k = M(k/N)` depend on the law and N only and are cached (N quantiles, once);
/// a sample set then costs a sort and one `(F, G)` per sample. The W1 of the law
/// clamped onto a support `[lo, hi]` holding the samples follows in O(1):
/// `W1(T#P, P̂) = W1(P, P̂) − G(lo) − (G(hi) − hi + E X)`.
///
/// Most samples lie outside their piece's level interval (`F(s_(k)) ∉ (u_{k−1},
/// u_k)`), and then the piece needs only which side, not `F` or `G`: the grid
/// also keeps the quantiles `Q(u_k)` widened by a guard band that is checked
/// against `F` itself when the grid is built, and a sample clearly beyond a guard
/// skips its `(F, G)` — the same branch, so the same sum, bit for bit.
#[derive(Debug, Clone, Default)]
pub struct W1ToSamples {
    law: Option<Noise>,
    n: usize,
    /// `M_k`, k = 0..=N.
    m: Vec<f64>,
    /// Below `below[k]` the computed `F` is ≤ u_k; above `above[k]`, ≥ u_k.
    below: Vec<f64>,
    above: Vec<f64>,
    mean: f64,
    sorted: Vec<f64>,
    /// `(lo, hi)` and the two tails `G(lo) + (G(hi) − hi + E X)` outside it.
    tails: Option<((f64, f64), f64)>,
}

impl W1ToSamples {
    /// An empty calculator (the grid is built on first use).
    pub fn new() -> Self {
        Self::default()
    }

    fn prepare(&mut self, law: &Noise, n: usize) {
        if self.n == n && self.law.as_ref() == Some(law) {
            return;
        }
        self.law = Some(law.clone());
        self.n = n;
        self.mean = mean(law);
        self.tails = None;
        self.m.clear();
        self.m.push(0.0);
        self.below.clear();
        self.above.clear();
        // F ≥ 0 = u_0 everywhere; F ≤ 1 = u_N everywhere.
        self.below.push(f64::NEG_INFINITY);
        self.above.push(f64::NEG_INFINITY);
        for k in 1..n {
            let u = k as f64 / n as f64;
            let q = law.quantile(u);
            self.m.push(q * u - law.integrated_cdf(q));
            // Q(u) = inf{t : F(t) ≥ u}, so F < u below it and F ≥ u above it; the
            // band absorbs the rounding of Q and F, and is kept only where F
            // confirms it (a flat or jumping F, or a band lost in rounding, leaves
            // that side to the full evaluation).
            let band = 1e-7 * (1.0 + q.abs());
            let (lo, hi) = (q - band, q + band);
            let ok = q.is_finite() && lo < q && hi > q;
            self.below.push(if ok && law.cdf(lo) < u {
                lo
            } else {
                f64::NEG_INFINITY
            });
            self.above.push(if ok && law.cdf(hi) >= u {
                hi
            } else {
                f64::INFINITY
            });
        }
        self.m.push(self.mean);
        self.below.push(f64::INFINITY);
        self.above.push(f64::INFINITY);
    }

    /// Exact `W1(P, P̂_N)` (∞ for a law without a mean, NaN for no samples or a
    /// non-finite one); equal to [`w1_to_empirical`] up to rounding.
    pub fn w1(&mut self, law: &Noise, samples: &[f64]) -> f64 {
        if samples.is_empty() || samples.iter().any(|s| !s.is_finite()) {
            return f64::NAN;
        }
        let n = samples.len();
        self.prepare(law, n);
        if !self.mean.is_finite() {
            return f64::INFINITY;
        }
        self.sorted.clear();
        self.sorted.extend_from_slice(samples);
        self.sorted.sort_by(f64::total_cmp);
        let nf = n as f64;
        let mut w = 0.0;
        for (i, &s) in self.sorted.iter().enumerate() {
            let (u0, u1) = (i as f64 / nf, (i + 1) as f64 / nf);
            let (m0, m1) = (self.m[i], self.m[i + 1]);
            let (u, m) = if s < self.below[i] {
                (u0, m0)
            } else if s > self.above[i + 1] {
                (u1, m1)
            } else {
                let (f, g) = law.cdf_and_integrated(s);
                if f <= u0 {
                    (u0, m0)
                } else if f >= u1 {
                    (u1, m1)
                } else {
                    (f, s * f - g)
                }
            };
            w += (s * (u - u0) - (m - m0)).max(0.0) + ((m1 - m) - s * (u1 - u)).max(0.0);
        }
        w
    }

    /// [`Self::w1`] with every `(F, G)` evaluated (no guard bands): the reference
    /// the fast path must equal bit for bit.
    pub fn w1_unguarded(&mut self, law: &Noise, samples: &[f64]) -> f64 {
        if samples.is_empty() || samples.iter().any(|s| !s.is_finite()) {
            return f64::NAN;
        }
        let n = samples.len();
        self.prepare(law, n);
        if !self.mean.is_finite() {
            return f64::INFINITY;
        }
        self.sorted.clear();
        self.sorted.extend_from_slice(samples);
        self.sorted.sort_by(f64::total_cmp);
        let nf = n as f64;
        let mut w = 0.0;
        for (i, &s) in self.sorted.iter().enumerate() {
            let (u0, u1) = (i as f64 / nf, (i + 1) as f64 / nf);
            let (m0, m1) = (self.m[i], self.m[i + 1]);
            let (f, g) = law.cdf_and_integrated(s);
            let (u, m) = if f <= u0 {
                (u0, m0)
            } else if f >= u1 {
                (u1, m1)
            } else {
                (f, s * f - g)
            };
            w += (s * (u - u0) - (m - m0)).max(0.0) + ((m1 - m) - s * (u1 - u)).max(0.0);
        }
        w
    }

    /// `W1(T#P, P̂_N)` for the law clamped onto `[lo, hi]`, all samples inside
    /// (see [`w1_clamped_to_empirical`]); NaN if a sample lies outside.
    pub fn w1_clamped(&mut self, law: &Noise, samples: &[f64], (lo, hi): (f64, f64)) -> f64 {
        if lo > hi || samples.iter().any(|s| !(*s >= lo && *s <= hi)) {
            return f64::NAN;
        }
        let full = self.w1(law, samples);
        self.clamped_from(full, law, (lo, hi))
    }

    /// The clamped W1 from an unclamped `full = self.w1(law, samples)` of samples
    /// inside `[lo, hi]`, in O(1): the two tails outside the support drop out.
    pub fn clamped_from(&mut self, full: f64, law: &Noise, (lo, hi): (f64, f64)) -> f64 {
        let tails = match self.tails {
            // Cached for the law of the grid (reset when the law changes).
            Some((b, t)) if b == (lo, hi) && self.law.as_ref() == Some(law) => t,
            _ => {
                let mu = mean(law);
                let t = law.integrated_cdf(lo) + (law.integrated_cdf(hi) - hi + mu);
                if self.law.as_ref() == Some(law) {
                    self.tails = Some(((lo, hi), t));
                }
                t
            }
        };
        (full - tails).max(0.0)
    }
}

/// The mass a law puts outside `[lo, hi]`: `F(lo) + 1 − F(hi)`.
pub fn mass_outside(law: &Noise, lo: f64, hi: f64) -> f64 {
    (law.cdf(lo) + law.sf(hi)).clamp(0.0, 1.0)
}

/// The radius that covers the true law with probability ≥ 1 − β from N samples on
/// a support of width D, by the Dvoretzky–Kiefer–Wolfowitz inequality
/// `P(sup|F̂_N − F| > s) ≤ 2e^{−2Ns²}` and `W1 ≤ D · sup|F̂_N − F|`:
/// `ε = D·sqrt(ln(2/β)/(2N))`. Loose (N = 100, β = 0.05, D = 1 gives 0.136), but a
/// guarantee; NaN for β ∉ (0, 1), N = 0 or D < 0.
pub fn dkw_epsilon(width: f64, n: usize, beta: f64) -> f64 {
    let valid = beta > 0.0 && beta < 1.0 && n > 0 && width >= 0.0;
    if !valid {
        return f64::NAN;
    }
    width * ((2.0 / beta).ln() / (2.0 * n as f64)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::noise::normal_cdf;

    /// `∫ |F − F̂_N|` by the midpoint rule, separately on each piece between
    /// consecutive samples (where F̂_N is constant) and on the two tails.
    fn w1_numeric(law: &Noise, samples: &[f64], lo: f64, hi: f64) -> f64 {
        let mut s = samples.to_vec();
        s.sort_by(f64::total_cmp);
        let n = s.len() as f64;
        let mut knots = vec![lo];
        knots.extend_from_slice(&s);
        knots.push(hi);
        let mut total = 0.0;
        for (k, w) in knots.windows(2).enumerate() {
            let c = k as f64 / n;
            let m = 100_000;
            let h = (w[1] - w[0]) / m as f64;
            for i in 0..m {
                let t = w[0] + (i as f64 + 0.5) * h;
                total += (law.cdf(t) - c).abs() * h;
            }
        }
        total
    }

    fn laws() -> Vec<Noise> {
        vec![
            Noise::Gaussian {
                mean: 0.02,
                std: 0.1,
            },
            Noise::Laplace {
                mean: -0.01,
                scale: 0.07,
            },
            Noise::StudentT {
                mean: 0.0,
                scale: 0.08,
                dof: 3.0,
            },
            Noise::Uniform { lo: -0.2, hi: 0.3 },
            Noise::Mixture {
                mean1: 0.0,
                std1: 0.1,
                mean2: 0.3,
                std2: 0.05,
                weight: 0.2,
            },
        ]
    }

    #[test]
    fn integrated_cdf_is_the_integral_of_the_cdf() {
        for law in laws() {
            for (a, b) in [(-0.3, -0.1), (-0.05, 0.12), (0.1, 0.6)] {
                let n = 20_000;
                let h = (b - a) / n as f64;
                let num: f64 = (0..n).map(|i| law.cdf(a + (i as f64 + 0.5) * h) * h).sum();
                let exact = law.integrated_cdf(b) - law.integrated_cdf(a);
                assert!(
                    (num - exact).abs() < 1e-9,
                    "{law:?} [{a}, {b}]: {num} vs {exact}"
                );
            }
            // G(t) → 0 far left, G(t) − (t − E X) → 0 far right (the Student-t's
            // tails are heavy: farther out).
            let far = 1e3;
            assert!(law.integrated_cdf(-far).abs() < 1e-5, "{law:?}");
            assert!(
                (law.integrated_cdf(far) - far + mean(&law)).abs() < 1e-5,
                "{law:?}"
            );
        }
    }

    #[test]
    fn w1_to_samples_matches_numerical_integration() {
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut scratch = vec![];
        for law in laws() {
            for n in [1, 7, 30] {
                let mut samples = vec![0.0; n];
                Noise::Gaussian {
                    mean: 0.0,
                    std: 0.12,
                }
                .fill(&mut rng, &mut samples);
                if n == 7 {
                    samples[3] = samples[1]; // a tie
                }
                let exact = w1_to_empirical(&law, &samples, &mut scratch);
                // The numerical reference stops at ±40: negligible for every law
                // but the Student-t (ν = 3), whose tails beyond hold ≈ 3.6e-7.
                let num = w1_numeric(&law, &samples, -40.0, 40.0);
                let tol = if matches!(law, Noise::StudentT { .. }) {
                    1e-6
                } else {
                    // Midpoint error at the CDF's kinks (uniform) and crossings.
                    1e-7
                };
                assert!(
                    (exact - num).abs() < tol,
                    "{law:?}, N = {n}: exact {exact} vs numerical {num}"
                );
            }
        }
    }

    #[test]
    fn w1_to_a_single_point_is_the_mean_absolute_deviation() {
        // W1(P, δ_a) = E|X − a|; for N(0, σ²) at a = 0 that is σ√(2/π).
        let law = Noise::Gaussian {
            mean: 0.0,
            std: 0.1,
        };
        let w = w1_to_empirical(&law, &[0.0], &mut vec![]);
        assert!((w - 0.1 * (2.0 / std::f64::consts::PI).sqrt()).abs() < 1e-14);
    }

    #[test]
    fn w1_of_the_clamped_law_is_the_integral_over_the_support() {
        let law = Noise::Gaussian {
            mean: 0.1,
            std: 0.2,
        };
        let samples = [-0.3, -0.1, 0.0, 0.05, 0.2, 0.4];
        let (lo, hi) = (-0.5, 0.5);
        let exact = w1_clamped_to_empirical(&law, &samples, (lo, hi), &mut vec![]);
        // Midpoint rule over [lo, hi] only, split at the samples.
        let mut knots = vec![lo];
        knots.extend_from_slice(&samples);
        knots.push(hi);
        let mut num = 0.0;
        for (k, w) in knots.windows(2).enumerate() {
            let c = k as f64 / samples.len() as f64;
            let m = 100_000;
            let h = (w[1] - w[0]) / m as f64;
            for i in 0..m {
                num += (law.cdf(w[0] + (i as f64 + 0.5) * h) - c).abs() * h;
            }
        }
        assert!((exact - num).abs() < 1e-9, "{exact} vs {num}");
        // Never more than the unclamped distance, equal when the support is wide.
        let full = w1_to_empirical(&law, &samples, &mut vec![]);
        assert!(exact < full);
        let wide = w1_clamped_to_empirical(&law, &samples, (-20.0, 20.0), &mut vec![]);
        assert!((wide - full).abs() < 1e-12, "{wide} vs {full}");
        assert!(w1_clamped_to_empirical(&law, &[0.7], (lo, hi), &mut vec![]).is_nan());
    }

    #[test]
    fn cached_quantile_form_equals_the_direct_integral() {
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let mut calc = W1ToSamples::new();
        let mut worst: f64 = 0.0;
        for law in laws() {
            for n in [1, 2, 10, 100] {
                for _ in 0..5 {
                    let mut s = vec![0.0; n];
                    law.fill(&mut rng, &mut s);
                    if n > 2 {
                        s[1] = s[0]; // a tie
                    }
                    let direct = w1_to_empirical(&law, &s, &mut vec![]);
                    let fast = calc.w1(&law, &s);
                    worst = worst.max((fast - direct).abs());
                    assert!(
                        (fast - direct).abs() < 1e-10,
                        "{law:?} N = {n}: {fast} vs {direct}"
                    );
                    let (lo, hi) = (-0.6, 0.7);
                    let c: Vec<f64> = s.iter().map(|w| w.clamp(lo, hi)).collect();
                    let a = w1_clamped_to_empirical(&law, &c, (lo, hi), &mut vec![]);
                    let b = calc.w1_clamped(&law, &c, (lo, hi));
                    assert!((a - b).abs() < 1e-10, "{law:?} N = {n} clamped: {b} vs {a}");
                }
            }
        }
        println!("quantile form vs direct integral: worst difference {worst:.1e}");
    }

    #[test]
    fn guarded_path_is_bit_identical_to_the_full_evaluation() {
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
        let (mut fast, mut full) = (W1ToSamples::new(), W1ToSamples::new());
        let mut skipped_some = false;
        for law in laws() {
            for n in [1, 3, 10, 100, 400] {
                for rep in 0..20 {
                    let mut s = vec![0.0; n];
                    // Draws from the law itself and from a shifted, wider one.
                    law.fill(&mut rng, &mut s);
                    if rep % 2 == 1 {
                        s.iter_mut().for_each(|v| *v = 1.5 * *v + 0.05);
                    }
                    // Samples on the grid's quantiles and on its guard bands.
                    if n >= 10 {
                        fast.prepare(&law, n);
                        for (k, v) in s.iter_mut().enumerate().take(n / 2) {
                            let g = 1 + k % (n - 1);
                            *v = match k % 3 {
                                0 => law.quantile(g as f64 / n as f64),
                                1 => fast.below[g],
                                _ => fast.above[g],
                            };
                            if !v.is_finite() {
                                *v = 0.0;
                            }
                        }
                        skipped_some |= fast.below.iter().any(|b| b.is_finite());
                    }
                    let a = fast.w1(&law, &s);
                    let b = full.w1_unguarded(&law, &s);
                    assert_eq!(a.to_bits(), b.to_bits(), "{law:?} N = {n}: {a} vs {b}");
                }
            }
        }
        assert!(skipped_some, "no guard band was ever set");
    }

    #[test]
    fn dkw_radius_matches_the_formula() {
        assert!((dkw_epsilon(1.0, 100, 0.05) - 0.1358).abs() < 1e-4);
        assert!(dkw_epsilon(1.0, 0, 0.05).is_nan());
        assert!(dkw_epsilon(1.0, 10, 1.0).is_nan());
    }

    #[test]
    fn mass_outside_the_support() {
        let law = Noise::Gaussian {
            mean: 0.0,
            std: 0.1,
        };
        let m = mass_outside(&law, -0.5, 0.5);
        assert!((m - 2.0 * normal_cdf(-5.0)).abs() < 1e-15, "{m}");
        assert_eq!(
            mass_outside(&Noise::Uniform { lo: -0.2, hi: 0.2 }, -0.5, 0.5),
            0.0
        );
    }
}
