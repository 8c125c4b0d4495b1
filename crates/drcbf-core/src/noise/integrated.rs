//! The integrated CDF `G(t) = E[(t − X)₊]` of a law, in closed form: what the
//! exact W1 to samples and the adversarial laws' solvers are built on.

use super::*;

impl Noise {
    /// `G(t) = ∫_{−∞}^t F(s) ds = E[(t − X)₊]` of a law (∞ for a Student-t with
    /// ν ≤ 1, which has no mean).
    ///
    /// Closed forms: Gaussian `(t−μ)Φ(z) + σφ(z)`; Laplace `(b/2)e^{z}` for `z < 0`,
    /// `(t−μ) + (b/2)e^{−z}` otherwise; Student-t `s[z F_ν(z) + (ν+z²)/(ν−1) f_ν(z)]`;
    /// uniform `(t−lo)²/(2(hi−lo))` inside; a mixture the weighted sum.
    ///
    /// Adversarial push-forwards `T#P` ([`Noise::CvarWorst`], [`Noise::ChanceWorst`],
    /// base `P` continuous with `G_P`) through `L(x, b) = E_P[(x − W)₊ 1{W ≤ b}] =
    /// G_P(min(x, b)) + (x − b)₊ F_P(b)`: splitting `E[(t − T(W))₊]` over the pieces
    /// of the map,
    ///
    /// ```text
    ///   CVaR-worst:   L(t, q) + [L(t − δ, cut) − L(t − δ, q)] + (t − hi)₊ m_hi + [G_P(t) − L(t, hi)]
    ///   chance-worst: L(t, lo) + (t − t⁺)₊ m + [G_P(t) − L(t, thr)]
    /// ```
    ///
    /// (`W < q` stays, `[q, cut)` shifts by δ, `[cut, hi]` is the atom `m_hi` at `hi`,
    /// `W > hi` stays; see [`CvarWorstMap`] and
    /// [`ChanceWorstMap`]).
    pub fn integrated_cdf(&self, t: f64) -> f64 {
        g_of(self, t)
    }

    /// The upper CVaR at level `alpha ∈ (0, 1)`, exact: the mean of the upper
    /// `1 − α` tail, `CVaR_α(W) = q + E[(W − q)₊]/(1 − α)` with `q = F⁻¹(α)` (the
    /// Rockafellar–Uryasev minimum, exact also with atoms at q) and
    /// `E[(W − q)₊] = E[W] − q + G(q)`. NaN for a law without a mean (Student-t
    /// with ν ≤ 1) or `alpha` outside `(0, 1)`.
    pub fn cvar_upper(&self, alpha: f64) -> f64 {
        if !(alpha > 0.0 && alpha < 1.0) {
            return f64::NAN;
        }
        let Some(mean) = self.mean() else {
            return f64::NAN;
        };
        let q = self.quantile(alpha);
        let tail = (mean - q + self.integrated_cdf(q)).max(0.0);
        q + tail / (1.0 - alpha)
    }

    /// `(F(t), G(t))` together ([`Noise::integrated_cdf`]): for the Gaussian one Φ
    /// and one φ serve both.
    pub fn cdf_and_integrated(&self, t: f64) -> (f64, f64) {
        cdf_and_g(self, t)
    }
}

fn g_of(law: &Noise, t: f64) -> f64 {
    match *law {
        Noise::Gaussian { mean, std } => gaussian_g(t, mean, std),
        Noise::Laplace { mean, scale } => {
            let z = (t - mean) / scale;
            if z < 0.0 {
                0.5 * scale * z.exp()
            } else {
                (t - mean) + 0.5 * scale * (-z).exp()
            }
        }
        Noise::StudentT { mean, scale, dof } => {
            if dof <= 1.0 {
                return f64::INFINITY;
            }
            let z = (t - mean) / scale;
            // f_ν(z) = s · pdf(t): the law's density at t times its scale.
            let f = scale * law.pdf(t);
            scale * (z * student_t_cdf(z, dof) + (dof + z * z) / (dof - 1.0) * f)
        }
        Noise::Uniform { lo, hi } => {
            if t <= lo {
                0.0
            } else if t >= hi {
                t - 0.5 * (lo + hi)
            } else {
                (t - lo).powi(2) / (2.0 * (hi - lo))
            }
        }
        Noise::Mixture {
            mean1,
            std1,
            mean2,
            std2,
            weight,
        } => (1.0 - weight) * gaussian_g(t, mean1, std1) + weight * gaussian_g(t, mean2, std2),
        Noise::CvarWorst { ref base, .. } => match law.adversarial_map() {
            Some(AdversarialMap::CvarWorst(m)) => {
                let mut g = lower_g(base, t, m.q);
                if m.cut > m.q {
                    let s = t - m.delta;
                    g += lower_g(base, s, m.cut) - lower_g(base, s, m.q);
                }
                if m.hi.is_finite() {
                    g += (t - m.hi).max(0.0) * m.atom_mass;
                    g += g_of(base, t) - lower_g(base, t, m.hi);
                }
                g
            }
            _ => f64::NAN,
        },
        Noise::ChanceWorst { ref base, .. } => match law.adversarial_map() {
            Some(AdversarialMap::ChanceWorst(m)) => {
                lower_g(base, t, m.lo)
                    + (t - m.atom).max(0.0) * m.mass
                    + (g_of(base, t) - lower_g(base, t, m.threshold))
            }
            _ => f64::NAN,
        },
    }
}

/// `L(x, b) = E[(x − W)₊ 1{W ≤ b}] = G(min(x, b)) + (x − b)₊ F(b)` (`b = +∞`
/// gives `G(x)`).
fn lower_g(law: &Noise, x: f64, b: f64) -> f64 {
    if b >= x {
        g_of(law, x)
    } else {
        g_of(law, b) + (x - b) * law.cdf(b)
    }
}

/// `(F(t), G(t))` together: for the Gaussian one Φ and one φ serve both.
fn cdf_and_g(law: &Noise, t: f64) -> (f64, f64) {
    match *law {
        Noise::Gaussian { mean, std } => {
            let z = (t - mean) / std;
            let f = normal_cdf(z);
            (f, (t - mean) * f + std * normal_pdf(z))
        }
        _ => (law.cdf(t), g_of(law, t)),
    }
}

fn gaussian_g(t: f64, mean: f64, std: f64) -> f64 {
    let z = (t - mean) / std;
    (t - mean) * normal_cdf(z) + std * normal_pdf(z)
}
