//! Distribution functions of a law: CDF, survival function, density, quantile,
//! mean and standard deviation.

use super::*;

impl Noise {
    /// Cumulative distribution function `P(W ≤ t)`.
    pub fn cdf(&self, t: f64) -> f64 {
        match *self {
            Noise::Gaussian { mean, std } => normal_cdf((t - mean) / std),
            Noise::Laplace { mean, scale } => {
                let z = (t - mean) / scale;
                if z < 0.0 {
                    0.5 * z.exp()
                } else {
                    1.0 - 0.5 * (-z).exp()
                }
            }
            Noise::StudentT { mean, scale, dof } => student_t_cdf((t - mean) / scale, dof),
            Noise::Uniform { lo, hi } => ((t - lo) / (hi - lo)).clamp(0.0, 1.0),
            Noise::Mixture {
                mean1,
                std1,
                mean2,
                std2,
                weight,
            } => {
                (1.0 - weight) * normal_cdf((t - mean1) / std1)
                    + weight * normal_cdf((t - mean2) / std2)
            }
            Noise::CvarWorst { ref base, .. } | Noise::ChanceWorst { ref base, .. } => {
                match self.solved_map() {
                    Some(m) => base.cdf(m.cdf_argument(t)),
                    None => f64::NAN,
                }
            }
        }
    }

    /// Survival function `P(W > t)`, computed without cancellation in the tail.
    pub fn sf(&self, t: f64) -> f64 {
        match *self {
            Noise::Gaussian { mean, std } => normal_cdf(-(t - mean) / std),
            Noise::Laplace { mean, scale } => {
                let z = (t - mean) / scale;
                if z < 0.0 {
                    1.0 - 0.5 * z.exp()
                } else {
                    0.5 * (-z).exp()
                }
            }
            Noise::StudentT { mean, scale, dof } => student_t_cdf(-(t - mean) / scale, dof),
            Noise::Uniform { lo, hi } => ((hi - t) / (hi - lo)).clamp(0.0, 1.0),
            Noise::Mixture {
                mean1,
                std1,
                mean2,
                std2,
                weight,
            } => {
                (1.0 - weight) * normal_cdf(-(t - mean1) / std1)
                    + weight * normal_cdf(-(t - mean2) / std2)
            }
            Noise::CvarWorst { ref base, .. } | Noise::ChanceWorst { ref base, .. } => {
                match self.solved_map() {
                    Some(m) => base.sf(m.cdf_argument(t)),
                    None => f64::NAN,
                }
            }
        }
    }

    /// Standard deviation of the law (∞ for Student-t with ν ≤ 2).
    pub fn std_dev(&self) -> f64 {
        match *self {
            Noise::Gaussian { std, .. } => std,
            Noise::Laplace { scale, .. } => std::f64::consts::SQRT_2 * scale,
            Noise::StudentT { scale, dof, .. } => {
                if dof > 2.0 {
                    scale * (dof / (dof - 2.0)).sqrt()
                } else {
                    f64::INFINITY
                }
            }
            Noise::Uniform { lo, hi } => (hi - lo) / 12f64.sqrt(),
            Noise::Mixture {
                mean1,
                std1,
                mean2,
                std2,
                weight,
            } => {
                let m = (1.0 - weight) * mean1 + weight * mean2;
                let v = (1.0 - weight) * (std1 * std1 + (mean1 - m).powi(2))
                    + weight * (std2 * std2 + (mean2 - m).powi(2));
                v.sqrt()
            }
            Noise::CvarWorst { ref base, .. } | Noise::ChanceWorst { ref base, .. } => {
                self.adversarial_std_dev(base)
            }
        }
    }

    /// Probability density `f(t)` (the derivative of [`Noise::cdf`]; at the
    /// uniform's end points the one-sided value `1/(hi − lo)` is returned).
    ///
    /// Gaussian `φ(z)/σ`; Laplace `e^{−|z|}/(2b)`; Student-t
    /// `Γ((ν+1)/2) / (√(νπ) Γ(ν/2) s) · (1 + z²/ν)^{−(ν+1)/2}`; uniform
    /// `1/(hi − lo)` on `[lo, hi]`; mixture the weighted sum (`z = (t − μ)/scale`).
    pub fn pdf(&self, t: f64) -> f64 {
        match *self {
            Noise::Gaussian { mean, std } => normal_pdf((t - mean) / std) / std,
            Noise::Laplace { mean, scale } => (-((t - mean) / scale).abs()).exp() / (2.0 * scale),
            Noise::StudentT { mean, scale, dof } => {
                let z = (t - mean) / scale;
                (student_t_ln_norm(dof) - 0.5 * (dof + 1.0) * (z * z / dof).ln_1p()).exp() / scale
            }
            Noise::Uniform { lo, hi } => {
                if (lo..=hi).contains(&t) {
                    1.0 / (hi - lo)
                } else {
                    0.0
                }
            }
            Noise::Mixture {
                mean1,
                std1,
                mean2,
                std2,
                weight,
            } => {
                (1.0 - weight) * normal_pdf((t - mean1) / std1) / std1
                    + weight * normal_pdf((t - mean2) / std2) / std2
            }
            Noise::CvarWorst { ref base, .. } | Noise::ChanceWorst { ref base, .. } => {
                match self.solved_map() {
                    Some(m) => m.pdf_argument(t).map_or(0.0, |s| base.pdf(s)),
                    None => f64::NAN,
                }
            }
        }
    }

    /// Mean of the law (`None` for Student-t with ν ≤ 1, which has none).
    pub fn mean(&self) -> Option<f64> {
        match *self {
            Noise::Gaussian { mean, .. } | Noise::Laplace { mean, .. } => Some(mean),
            Noise::StudentT { mean, dof, .. } => (dof > 1.0).then_some(mean),
            Noise::Uniform { lo, hi } => Some(0.5 * (lo + hi)),
            Noise::Mixture {
                mean1,
                mean2,
                weight,
                ..
            } => Some((1.0 - weight) * mean1 + weight * mean2),
            // The map only moves mass up: E[T(W)] = E[W] + cost.
            Noise::CvarWorst { ref base, .. } | Noise::ChanceWorst { ref base, .. } => {
                let cost = self.solved_map()?.cost();
                base.mean().map(|m| m + cost)
            }
        }
    }

    /// Quantile at the standard-normal score `z`: `F⁻¹(Φ(z))`, solved by bisection
    /// on `F(t) = Φ(z)` for `z ≤ 0` and on `1 − F(t) = Φ(−z)` (the survival
    /// function) for `z > 0`, so both tails keep full relative precision.
    pub(super) fn quantile_at_score(&self, z: f64) -> f64 {
        if let (Some(m), Noise::CvarWorst { base, .. } | Noise::ChanceWorst { base, .. }) =
            (self.solved_map(), self)
        {
            // F_T⁻¹ = T ∘ F⁻¹ (T monotone), up to the boundary levels (measure 0).
            return m.apply(base.quantile_at_score(z));
        }
        let (a, b) = self.central_range();
        if z <= 0.0 {
            let target = normal_cdf(z);
            bisect_increasing(|t| self.cdf(t), target, a, b)
        } else {
            let target = -normal_cdf(-z);
            bisect_increasing(|t| -self.sf(t), target, a, b)
        }
    }

    /// Quantile `F⁻¹(u)` for `u ∈ (0, 1)` (bisection on the CDF, or on the
    /// survival function above the median). `u` outside `(0, 1)` gives ∓∞.
    pub fn quantile(&self, u: f64) -> f64 {
        if u.is_nan() {
            return f64::NAN;
        }
        if u <= 0.0 {
            return f64::NEG_INFINITY;
        }
        if u >= 1.0 {
            return f64::INFINITY;
        }
        match (self.solved_map(), self) {
            (Some(AdversarialMap::CvarWorst(m)), Noise::CvarWorst { base, .. }) => {
                // Levels above `level` are the moved tail: T(F⁻¹(u)).
                return if u <= m.level {
                    base.quantile(u)
                } else {
                    m.apply(base.quantile(u).max(m.q))
                };
            }
            (Some(AdversarialMap::ChanceWorst(m)), Noise::ChanceWorst { base, .. }) => {
                // Levels (F(lo), F(t)] sit on the atom t⁺.
                return if u <= base.cdf(m.lo) || u > base.cdf(m.threshold) {
                    base.quantile(u)
                } else {
                    m.atom
                };
            }
            _ => {}
        }
        let (a, b) = self.central_range();
        if u <= 0.5 {
            bisect_increasing(|t| self.cdf(t), u, a, b)
        } else {
            bisect_increasing(|t| -self.sf(t), -(1.0 - u), a, b)
        }
    }
}
