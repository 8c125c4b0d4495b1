//! Scalar noise distributions: sampling (seeded), CDFs for exact violation
//! probabilities, and the type-1 Wasserstein distance between two of them.
//!
//! The controller samples from a *nominal* model; the world may draw from a
//! *shifted* one (mean shift, inflated scale, heavier tails, a mixture). For 1-D
//! laws `W1(P, Q) = ∫ |F_P(t) − F_Q(t)| dt`, which [`Noise::w1_distance`] integrates
//! numerically over the union of both laws' central ranges.

use rand::Rng;
use rand_distr::{Distribution, Normal, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::error::Error;

/// A scalar noise law. `mean` is a location, `std`/`scale` a spread (standard
/// deviation for the Gaussian; the Laplace `b` and Student-t scale otherwise).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Noise {
    /// Gaussian `N(mean, std²)`.
    Gaussian {
        /// Mean.
        mean: f64,
        /// Standard deviation (not the variance).
        std: f64,
    },
    /// Laplace with location `mean` and scale `b` (std = √2·b).
    Laplace {
        /// Location.
        mean: f64,
        /// Scale b.
        scale: f64,
    },
    /// Student-t with `dof` degrees of freedom, location and scale.
    StudentT {
        /// Location.
        mean: f64,
        /// Scale.
        scale: f64,
        /// Degrees of freedom ν > 0.
        dof: f64,
    },
    /// Uniform on `[lo, hi]`.
    Uniform {
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
    /// Two-component Gaussian mixture: with probability `weight` the second one.
    Mixture {
        /// First component mean.
        mean1: f64,
        /// First component standard deviation.
        std1: f64,
        /// Second component mean.
        mean2: f64,
        /// Second component standard deviation.
        std2: f64,
        /// Probability of the second component, in [0, 1].
        weight: f64,
    },
}

impl Default for Noise {
    /// The paper's noise: mean 0, standard deviation 0.1 (the paper says
    /// "variance 0.1"; we read it as the standard deviation, see README).
    fn default() -> Self {
        Noise::Gaussian {
            mean: 0.0,
            std: 0.1,
        }
    }
}

fn positive(name: &'static str, v: f64) -> Result<(), Error> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidParameter {
            name,
            value: format!("{v}"),
            reason: "must be finite and > 0",
        })
    }
}

fn finite(name: &'static str, v: f64) -> Result<(), Error> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(Error::InvalidParameter {
            name,
            value: format!("{v}"),
            reason: "must be finite",
        })
    }
}

impl Noise {
    /// Checks the parameters; every constructor path should call this.
    pub fn validate(&self) -> Result<(), Error> {
        match *self {
            Noise::Gaussian { mean, std } => {
                finite("noise.mean", mean)?;
                positive("noise.std", std)
            }
            Noise::Laplace { mean, scale } => {
                finite("noise.mean", mean)?;
                positive("noise.scale", scale)
            }
            Noise::StudentT { mean, scale, dof } => {
                finite("noise.mean", mean)?;
                positive("noise.scale", scale)?;
                positive("noise.dof", dof)
            }
            Noise::Uniform { lo, hi } => {
                finite("noise.lo", lo)?;
                finite("noise.hi", hi)?;
                if hi > lo {
                    Ok(())
                } else {
                    Err(Error::InvalidParameter {
                        name: "noise.hi",
                        value: format!("{hi}"),
                        reason: "must exceed noise.lo",
                    })
                }
            }
            Noise::Mixture {
                mean1,
                std1,
                mean2,
                std2,
                weight,
            } => {
                finite("noise.mean1", mean1)?;
                finite("noise.mean2", mean2)?;
                positive("noise.std1", std1)?;
                positive("noise.std2", std2)?;
                if (0.0..=1.0).contains(&weight) {
                    Ok(())
                } else {
                    Err(Error::InvalidParameter {
                        name: "noise.weight",
                        value: format!("{weight}"),
                        reason: "must be in [0, 1]",
                    })
                }
            }
        }
    }

    /// Draws one sample.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> f64 {
        match *self {
            Noise::Gaussian { mean, std } => {
                let z: f64 = StandardNormal.sample(rng);
                mean + std * z
            }
            Noise::Laplace { mean, scale } => {
                // Inverse CDF on a symmetric uniform.
                let u: f64 = rng.random::<f64>() - 0.5;
                mean - scale * u.signum() * (1.0 - 2.0 * u.abs()).max(f64::MIN_POSITIVE).ln()
            }
            Noise::StudentT { mean, scale, dof } => {
                let z: f64 = StandardNormal.sample(rng);
                let chi2 = rand_distr::ChiSquared::new(dof)
                    .map(|d| d.sample(rng))
                    .unwrap_or(dof);
                mean + scale * z / (chi2 / dof).sqrt()
            }
            Noise::Uniform { lo, hi } => lo + (hi - lo) * rng.random::<f64>(),
            Noise::Mixture {
                mean1,
                std1,
                mean2,
                std2,
                weight,
            } => {
                let second = rng.random::<f64>() < weight;
                let (m, s) = if second { (mean2, std2) } else { (mean1, std1) };
                Normal::new(m, s).map(|d| d.sample(rng)).unwrap_or(m)
            }
        }
    }

    /// Fills `out` with independent samples.
    pub fn fill<R: Rng + ?Sized>(&self, rng: &mut R, out: &mut [f64]) {
        for v in out.iter_mut() {
            *v = self.sample(rng);
        }
    }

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
        }
    }

    /// A range `[a, b]` holding all but ~1e-12 of the mass (wider for heavy tails).
    fn central_range(&self) -> (f64, f64) {
        match *self {
            Noise::Gaussian { mean, std } => (mean - 8.0 * std, mean + 8.0 * std),
            Noise::Laplace { mean, scale } => (mean - 30.0 * scale, mean + 30.0 * scale),
            Noise::StudentT { mean, scale, dof } => {
                // The t tail decays like |t|^-ν: go far enough that F − G is negligible.
                let k = (1e6_f64).powf(1.0 / dof.max(1.0)).clamp(10.0, 1e4);
                (mean - k * scale, mean + k * scale)
            }
            Noise::Uniform { lo, hi } => (lo, hi),
            Noise::Mixture {
                mean1,
                std1,
                mean2,
                std2,
                ..
            } => (
                (mean1 - 8.0 * std1).min(mean2 - 8.0 * std2),
                (mean1 + 8.0 * std1).max(mean2 + 8.0 * std2),
            ),
        }
    }

    /// Type-1 Wasserstein distance `W1(self, other) = ∫ |F − G| dt` (1-D), by
    /// composite Simpson quadrature on a fine grid over both central ranges.
    pub fn w1_distance(&self, other: &Noise) -> f64 {
        let (a1, b1) = self.central_range();
        let (a2, b2) = other.central_range();
        let (a, b) = (a1.min(a2), b1.max(b2));
        let n = 40_000usize; // even
        let h = (b - a) / n as f64;
        let f = |t: f64| (self.cdf(t) - other.cdf(t)).abs();
        let mut s = f(a) + f(b);
        for i in 1..n {
            let t = a + h * i as f64;
            s += if i % 2 == 1 { 4.0 } else { 2.0 } * f(t);
        }
        s * h / 3.0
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
        }
    }
}

/// Standard normal CDF Φ(z) via `erfc`.
pub fn normal_cdf(z: f64) -> f64 {
    0.5 * erfc(-z / std::f64::consts::SQRT_2)
}

/// Complementary error function (libm's, accurate to about 1 ulp).
pub fn erfc(x: f64) -> f64 {
    libm::erfc(x)
}

/// Student-t CDF with ν degrees of freedom, through the regularised incomplete beta.
pub fn student_t_cdf(t: f64, dof: f64) -> f64 {
    let x = dof / (dof + t * t);
    let tail = 0.5 * reg_inc_beta(0.5 * dof, 0.5, x);
    if t > 0.0 {
        1.0 - tail
    } else {
        tail
    }
}

fn ln_gamma(x: f64) -> f64 {
    // Lanczos approximation (g = 7, n = 9), accurate to ~1e-15.
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + 7.5;
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// Regularised incomplete beta `I_x(a, b)` by Lentz's continued fraction.
fn reg_inc_beta(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let ln_front = ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln();
    if x > (a + 1.0) / (a + b + 2.0) {
        return 1.0 - reg_inc_beta(b, a, 1.0 - x);
    }
    let tiny = 1e-300;
    let mut c = 1.0;
    let mut d = 1.0 - (a + b) * x / (a + 1.0);
    if d.abs() < tiny {
        d = tiny;
    }
    d = 1.0 / d;
    let mut f = d;
    for m in 1..300 {
        let m = m as f64;
        let num = m * (b - m) * x / ((a + 2.0 * m - 1.0) * (a + 2.0 * m));
        d = 1.0 + num * d;
        d = if d.abs() < tiny { tiny } else { d };
        c = 1.0 + num / c;
        c = if c.abs() < tiny { tiny } else { c };
        d = 1.0 / d;
        f *= d * c;
        let num = -(a + m) * (a + b + m) * x / ((a + 2.0 * m) * (a + 2.0 * m + 1.0));
        d = 1.0 + num * d;
        d = if d.abs() < tiny { tiny } else { d };
        c = 1.0 + num / c;
        c = if c.abs() < tiny { tiny } else { c };
        d = 1.0 / d;
        let delta = d * c;
        f *= delta;
        if (delta - 1.0).abs() < 1e-15 {
            break;
        }
    }
    ln_front.exp() * f / a
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn normal_cdf_matches_known_values() {
        assert!((normal_cdf(0.0) - 0.5).abs() < 1e-9);
        assert!((normal_cdf(1.644_853_626_951_472) - 0.95).abs() < 2e-7);
        assert!((normal_cdf(-2.326_347_874) - 0.01).abs() < 1e-8);
    }

    #[test]
    fn student_t_cdf_matches_known_values() {
        // t_{0.975, 5} = 2.570581836
        assert!((student_t_cdf(2.570_581_836, 5.0) - 0.975).abs() < 1e-8);
        // ν = 1 is Cauchy: F(1) = 3/4
        assert!((student_t_cdf(1.0, 1.0) - 0.75).abs() < 1e-10);
        assert!((student_t_cdf(0.0, 3.0) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn w1_of_mean_shift_is_the_shift() {
        let p = Noise::Gaussian {
            mean: 0.0,
            std: 0.1,
        };
        let q = Noise::Gaussian {
            mean: 0.07,
            std: 0.1,
        };
        assert!((p.w1_distance(&q) - 0.07).abs() < 1e-6);
    }

    #[test]
    fn w1_of_scale_inflation_matches_closed_form() {
        // W1(N(0,s1), N(0,s2)) = |s1 − s2|·E|Z| = |s1 − s2|·√(2/π)
        let p = Noise::Gaussian {
            mean: 0.0,
            std: 0.1,
        };
        let q = Noise::Gaussian {
            mean: 0.0,
            std: 0.25,
        };
        let expect = 0.15 * (2.0 / std::f64::consts::PI).sqrt();
        assert!((p.w1_distance(&q) - expect).abs() < 1e-6);
    }

    #[test]
    fn sampling_matches_cdf() {
        let laws = [
            Noise::Gaussian {
                mean: 0.1,
                std: 0.2,
            },
            Noise::Laplace {
                mean: 0.0,
                scale: 0.1,
            },
            Noise::StudentT {
                mean: 0.0,
                scale: 0.1,
                dof: 4.0,
            },
            Noise::Uniform { lo: -0.3, hi: 0.2 },
            Noise::Mixture {
                mean1: 0.0,
                std1: 0.1,
                mean2: 0.3,
                std2: 0.05,
                weight: 0.2,
            },
        ];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for law in laws {
            law.validate().unwrap();
            let n = 40_000;
            let t = 0.05;
            let hits = (0..n).filter(|_| law.sample(&mut rng) <= t).count();
            let emp = hits as f64 / n as f64;
            // 5 binomial standard errors.
            assert!(
                (emp - law.cdf(t)).abs() < 5.0 * (0.25 / n as f64).sqrt(),
                "{law:?}"
            );
            assert!((law.cdf(t) + law.sf(t) - 1.0).abs() < 1e-9);
        }
    }

    #[test]
    fn bad_parameters_are_named() {
        let e = Noise::Gaussian {
            mean: 0.0,
            std: -1.0,
        }
        .validate()
        .unwrap_err();
        assert!(e.to_string().contains("noise.std"));
        let e = Noise::Mixture {
            mean1: 0.0,
            std1: 1.0,
            mean2: 0.0,
            std2: 1.0,
            weight: 2.0,
        }
        .validate()
        .unwrap_err();
        assert!(e.to_string().contains("noise.weight"));
    }
}
