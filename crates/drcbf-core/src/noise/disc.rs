//! The probability that a 2-D noise with i.i.d. components lands in a disc: the
//! non-central χ² series for Gaussian noise, adaptive Gauss–Legendre quadrature
//! for every other law.

use super::*;

/// A numerical integral with its error estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quadrature {
    /// The integral.
    pub value: f64,
    /// Σ over accepted panels of `|I_fine − I_coarse|` (see [`Noise::disc_probability_quadrature`]).
    pub error: f64,
    /// `false` if a panel hit the depth/panel cap before meeting the tolerance.
    pub converged: bool,
}

/// Absolute tolerance of [`Noise::disc_probability_quadrature`].
pub const DISC_QUADRATURE_TOL: f64 = 1e-12;

/// Largest Poisson mean `λ/2` for which [`Noise::disc_probability`] uses the
/// non-central χ² series for Gaussian noise (beyond it: the quadrature).
pub(super) const GAUSSIAN_SERIES_MAX_HALF_LAMBDA: f64 = 1.0e4;

impl Noise {
    /// `P(a < W ≤ b)`, from the survival function when `a` is right of the law's
    /// centre (no cancellation of `1 − 1` in the upper tail). Both forms are the
    /// same number; the centre only picks the better-conditioned one.
    pub(super) fn interval_mass(&self, a: f64, b: f64) -> f64 {
        if b <= a {
            return 0.0;
        }
        if a > self.centre() {
            (self.sf(a) - self.sf(b)).max(0.0)
        } else {
            (self.cdf(b) - self.cdf(a)).max(0.0)
        }
    }

    /// A central location (the median's neighbourhood) that picks the better
    /// conditioned of `F` and `1 − F` in [`Noise::interval_mass`].
    pub(super) fn centre(&self) -> f64 {
        match *self {
            Noise::Gaussian { mean, .. }
            | Noise::Laplace { mean, .. }
            | Noise::StudentT { mean, .. } => mean,
            Noise::Uniform { lo, hi } => 0.5 * (lo + hi),
            Noise::Mixture {
                mean1,
                mean2,
                weight,
                ..
            } => (1.0 - weight) * mean1 + weight * mean2,
            Noise::CvarWorst { ref base, .. } | Noise::ChanceWorst { ref base, .. } => {
                base.centre()
            }
        }
    }

    /// [`Noise::pdf`] as a closure with the Student-t normalising constant
    /// computed once (for quadrature loops).
    pub(super) fn density(&self) -> impl Fn(f64) -> f64 + '_ {
        let ln_c = match *self {
            Noise::StudentT { dof, .. } => student_t_ln_norm(dof),
            _ => 0.0,
        };
        move |t| match *self {
            Noise::StudentT { mean, scale, dof } => {
                let z = (t - mean) / scale;
                (ln_c - 0.5 * (dof + 1.0) * (z * z / dof).ln_1p()).exp() / scale
            }
            _ => self.pdf(t),
        }
    }

    /// `(location, scale)` of each smooth bump of the density (one per mixture
    /// component); quadratures put panel ends around them so no bump is missed.
    pub(super) fn bumps(&self) -> Vec<(f64, f64)> {
        match *self {
            Noise::Gaussian { mean, std } => vec![(mean, std)],
            Noise::Laplace { mean, scale } | Noise::StudentT { mean, scale, .. } => {
                vec![(mean, scale)]
            }
            Noise::Uniform { lo, hi } => vec![(0.5 * (lo + hi), 0.5 * (hi - lo))],
            Noise::Mixture {
                mean1,
                std1,
                mean2,
                std2,
                ..
            } => vec![(mean1, std1), (mean2, std2)],
            Noise::CvarWorst { ref base, .. } | Noise::ChanceWorst { ref base, .. } => {
                let mut out = base.bumps();
                if let Some(AdversarialMap::CvarWorst(m)) = self.solved_map() {
                    if m.delta.is_finite() && m.cut > m.q {
                        let moved: Vec<_> = out.iter().map(|&(l, s)| (l + m.delta, s)).collect();
                        out.extend(moved);
                    }
                }
                out
            }
        }
    }

    /// Points where the density is not smooth (Laplace: its location, a kink;
    /// uniform: its end points, jumps). Quadrature panels end exactly there.
    /// Adversarial laws: the base's kinks and their images, the ends of the gap
    /// the moved mass left and the atom (jumps of the CDF).
    pub(super) fn kinks(&self) -> Vec<f64> {
        match *self {
            Noise::Laplace { mean, .. } => vec![mean],
            Noise::Uniform { lo, hi } => vec![lo, hi],
            Noise::CvarWorst { ref base, .. } | Noise::ChanceWorst { ref base, .. } => {
                let base_kinks = base.kinks();
                let mut out = base_kinks.clone();
                match self.solved_map() {
                    Some(AdversarialMap::CvarWorst(m)) => {
                        out.extend(base_kinks.iter().map(|&k| m.apply(k)));
                        out.push(m.q);
                        if m.cut > m.q {
                            out.push(m.q + m.delta);
                        }
                        out.push(m.hi);
                    }
                    Some(AdversarialMap::ChanceWorst(m)) => {
                        out.extend([m.lo, m.threshold, m.atom]);
                    }
                    None => {}
                }
                out.retain(|k| k.is_finite());
                out
            }
            _ => Vec::new(),
        }
    }

    /// Probability that the uncertain centre swallows the point:
    /// `P(‖d − w‖ < ρ)` for `w = (w₁, w₂)` with i.i.d. components drawn from
    /// `self`, where `d = p − c` is the point relative to the nominal centre.
    /// This is `P_true(h > 0)` of the uncertain-centre barrier
    /// `h = ρ² − ‖p − (c + w)‖²`.
    ///
    /// * Gaussian `N(μ, σ²)`: exact, [`gaussian_disc_probability`] (non-central χ²
    ///   with 2 degrees of freedom), relative error ≲ 1e-12; for a Poisson mean
    ///   `λ/2 > 10⁴` (a point more than ~140 σ from the centre while the disc is
    ///   wider than ~100 σ) the quadrature below is used instead.
    /// * every other law: [`Noise::disc_probability_quadrature`], absolute error
    ///   ≤ its reported `error` (≤ [`DISC_QUADRATURE_TOL`] = 1e-12 when converged).
    ///
    /// `ρ ≤ 0` gives 0.
    pub fn disc_probability(&self, d: [f64; 2], rho: f64) -> f64 {
        if let Noise::Gaussian { mean, std } = *self {
            let lam_half = 0.5 * ((d[0] - mean).powi(2) + (d[1] - mean).powi(2)) / (std * std);
            if std.is_nan()
                || std <= 0.0
                || lam_half.is_nan()
                || lam_half <= GAUSSIAN_SERIES_MAX_HALF_LAMBDA
            {
                return gaussian_disc_probability(mean, std, d, rho);
            }
        }
        self.disc_probability_quadrature(d, rho).value
    }

    /// `P(‖d − w‖ < ρ)` (see [`Noise::disc_probability`]) for any law, by the 1-D
    /// integral over the first component
    ///
    /// `P = ∫ f(w₁) [F(d₂ + s) − F(d₂ − s)] dw₁,  s = √(ρ² − (w₁ − d₁)²)`,
    ///
    /// with `w₁ = d₁ + ρ sin θ`, `dw₁ = ρ cos θ dθ`, `s = ρ cos θ`, which removes
    /// the square-root end-point singularity:
    ///
    /// `P = ∫_{−π/2}^{π/2} f(d₁ + ρ sin θ) [F(d₂ + ρ cos θ) − F(d₂ − ρ cos θ)] ρ cos θ dθ`.
    ///
    /// Method: θ ∈ [−π/2, π/2] is first cut at every angle where `d₁ + ρ sin θ` or
    /// `d₂ ± ρ cos θ` crosses a non-smooth point of the law (Laplace location,
    /// uniform ends: the integrand is smooth on each piece) or a bump marker
    /// `μ + k·scale`, `k ∈ {0, ±4}` (so no narrow bump falls between
    /// nodes). Each piece is integrated by adaptive bisection with 10-point
    /// Gauss–Legendre: a panel's one-rule value `I_n` is compared with the
    /// two-half-panel value `I_2n`; the panel is accepted (keeping `I_2n`) when
    /// `|I_2n − I_n| ≤ tol_panel` (the tolerance is halved with each bisection,
    /// starting from `tol = 1e-12` for the whole interval, so the accepted
    /// tolerances sum to ≤ 1e-12), or at roundoff level `≤ 1e-14·|I_2n|`.
    /// Error bound: `|I_2n − I_n|` estimates the error of the *coarse* rule, and
    /// for an integrand smooth on the panel (guaranteed by the cuts) the error of
    /// the kept 2n-node value is far smaller, so `error = Σ |I_2n − I_n|` over
    /// accepted panels is a conservative bound, ≤ 1e-12 (+ roundoff ~1e-16) when
    /// `converged` (panel depth ≤ 48 and ≤ 20 000 panels).
    pub fn disc_probability_quadrature(&self, d: [f64; 2], rho: f64) -> Quadrature {
        if rho.is_nan() || rho <= 0.0 {
            return Quadrature {
                value: 0.0,
                error: 0.0,
                converged: true,
            };
        }
        let half_pi = std::f64::consts::FRAC_PI_2;
        let mut cuts = vec![-half_pi, half_pi];
        let mut marks = self.kinks();
        for (loc, scale) in self.bumps() {
            for k in [-4.0, 0.0, 4.0] {
                marks.push(loc + k * scale);
            }
        }
        for m in marks {
            // w₁ = d₁ + ρ sin θ = m
            let s = (m - d[0]) / rho;
            if s.abs() < 1.0 {
                cuts.push(s.asin());
            }
            // d₂ ± ρ cos θ = m  ⇔  cos θ = |m − d₂| / ρ
            let c = (m - d[1]).abs() / rho;
            if c > 0.0 && c < 1.0 {
                let t = c.acos();
                cuts.push(t);
                cuts.push(-t);
            }
        }
        cuts.sort_by(f64::total_cmp);
        cuts.dedup();
        let pdf = self.density();
        let integrand = |theta: f64| {
            let (s, c) = theta.sin_cos();
            let half = rho * c.max(0.0);
            let fw = pdf(d[0] + rho * s);
            if fw == 0.0 || half == 0.0 {
                return 0.0;
            }
            fw * self.interval_mass(d[1] - half, d[1] + half) * half
        };
        let mut q = adaptive_gauss_legendre(&integrand, &cuts, DISC_QUADRATURE_TOL);
        // Atoms of the first component (adversarial laws; the density above is
        // their continuous part): mass × P(|w₂ − d₂| < √(ρ² − (x − d₁)²)).
        for (x, m) in self.atoms() {
            let dx = x - d[0];
            if dx.abs() < rho {
                let half = (rho * rho - dx * dx).sqrt();
                q.value += m * self.interval_mass(d[1] - half, d[1] + half);
            }
        }
        q.value = q.value.clamp(0.0, 1.0);
        q
    }
}

/// `P(‖d − w‖ < ρ)` for `w = μ(1, 1) + σ z`, `z ~ N(0, I₂)`: the non-central χ²
/// law with 2 degrees of freedom, `P(χ'²₂(λ) < x)` with `λ = ‖d − μ(1,1)‖²/σ²`,
/// `x = ρ²/σ²` (equivalently `1 − Q₁(√λ, √x)`, Marcum Q).
///
/// With `a = λ/2`, `y = x/2` the Poisson mixture is
/// `P = Σ_j e^{−a} a^j / j! · P(j+1, y)`, `P(s, y)` the regularised lower
/// incomplete gamma — i.e. `P(N_y > N_a)` for independent Poisson variables.
/// The terms `t_j` are log-concave in `j`, so the sum starts at their peak
/// (found by bisection on `log t_{j+1} − log t_j` over `[0, ⌊a⌋]`), walks
/// outwards in log space, and stops in each direction once the geometric bound
/// on the rest, `t_j·r/(1 − r)` with `r` the current term ratio, is below
/// `1e-17` of the sum. `P(s, y)` comes from its power series (`y < s + 1`) or
/// from `1 − Q(s, y)` with the continued fraction for `Q`, both with full
/// relative precision. Relative error ≈ 1e-15 for moderate λ, ≲ 1e-12 deep in
/// the tail (P ~ 1e-200, from ln Γ at large `j`; checked against 50-digit mpmath).
///
/// Shortcuts: `a = 0` gives `1 − e^{−y}`; a distance more than `38.6 σ` outside
/// (inside) the disc gives 0 (1), by the Rayleigh bound
/// `P(‖z − v‖ ≥ r) ≤ e^{−(r − ‖v‖)²/2}` (< 1e-323). `σ = 0` (degenerate) gives
/// the indicator of `‖d − μ(1,1)‖ < ρ`; `ρ ≤ 0` gives 0.
pub fn gaussian_disc_probability(mean: f64, std: f64, d: [f64; 2], rho: f64) -> f64 {
    let r0 = ((d[0] - mean).powi(2) + (d[1] - mean).powi(2)).sqrt();
    if rho.is_nan() || rho <= 0.0 {
        return 0.0;
    }
    if std.is_nan() || std <= 0.0 {
        return if r0 < rho { 1.0 } else { 0.0 };
    }
    let (r, k) = (r0 / std, rho / std);
    if r - k > 38.6 {
        return 0.0;
    }
    if k - r > 38.6 {
        return 1.0;
    }
    let a = 0.5 * r * r;
    let y = 0.5 * k * k;
    if a == 0.0 {
        return -(-y).exp_m1();
    }
    let ln_a = a.ln();
    let ln_term = |j: f64| -a + j * ln_a - ln_gamma(j + 1.0) + ln_reg_lower_gamma(j + 1.0, y);
    // Peak of the log-concave t_j: the first j with t_{j+1} < t_j (≤ ⌊a⌋).
    let (mut lo, mut hi) = (0.0_f64, a.floor());
    if ln_term(1.0) - ln_term(0.0) < 0.0 {
        hi = 0.0;
    }
    while hi - lo > 1.0 {
        let mid = (0.5 * (lo + hi)).floor();
        if ln_term(mid + 1.0) - ln_term(mid) < 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    let peak = if hi == 0.0 || ln_term(hi) >= ln_term(lo) {
        hi
    } else {
        lo
    };
    let ln_peak = ln_term(peak);
    let mut sum = 1.0;
    for dir in [1.0, -1.0] {
        let mut prev = ln_peak;
        let mut j = peak;
        for _ in 0..10_000_000u32 {
            j += dir;
            if j < 0.0 {
                break;
            }
            let ln_t = ln_term(j);
            let rel = (ln_t - ln_peak).exp();
            sum += rel;
            let ratio = (ln_t - prev).exp();
            prev = ln_t;
            if rel == 0.0 || (ratio < 1.0 && rel * ratio / (1.0 - ratio) < 1e-17 * sum) {
                break;
            }
        }
    }
    (ln_peak.exp() * sum).clamp(0.0, 1.0)
}

/// `ln P(s, y)`, `P` the regularised lower incomplete gamma, `s > 0`, `y > 0`:
/// the series `P = e^{−y} y^s / Γ(s+1) · Σ_k y^k / ((s+1)…(s+k))` for `y < s + 1`,
/// else `ln(1 − Q)` with the (modified Lentz) continued fraction for `Q`.
pub(super) fn ln_reg_lower_gamma(s: f64, y: f64) -> f64 {
    if y.is_nan() || y <= 0.0 {
        return f64::NEG_INFINITY;
    }
    let ln_front = -y + s * y.ln();
    if y < s + 1.0 {
        let (mut term, mut sum, mut n) = (1.0, 1.0, s);
        for _ in 0..1_000_000u32 {
            n += 1.0;
            term *= y / n;
            sum += term;
            if term < sum * 1e-17 {
                break;
            }
        }
        ln_front - ln_gamma(s + 1.0) + sum.ln()
    } else {
        let tiny = 1e-300;
        let mut b = y + 1.0 - s;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..1_000_000u32 {
            let i = f64::from(i);
            let an = -i * (i - s);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-16 {
                break;
            }
        }
        let q = (ln_front - ln_gamma(s) + h.ln()).exp();
        (-q).ln_1p()
    }
}
