//! Scalar noise distributions: sampling (seeded), CDFs for exact violation
//! probabilities, and the type-1 Wasserstein distance between two of them.
//!
//! The controller samples from a *nominal* model; the world may draw from a
//! *shifted* one (mean shift, inflated scale, heavier tails, a mixture). For 1-D
//! laws `W1(P, Q) = ∫ |F_P(t) − F_Q(t)| dt`, which [`Noise::w1_distance`] integrates
//! numerically over the union of both laws' central ranges.

mod adversarial;
pub use adversarial::*;
mod disc;
pub use disc::*;
mod distances;
pub use distances::*;
mod distribution;
mod integrated;
mod sampling;
mod special;
pub use special::*;
mod sample_worst;
pub use sample_worst::{DiscreteLaw, SampleAdversary};

use rand::Rng;
use rand_distr::{Distribution, Normal, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::error::ParamError;

/// A scalar noise law. `mean` is a location, `std`/`scale` a spread (standard
/// deviation for the Gaussian; the Laplace `b` and Student-t scale otherwise).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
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
    /// The worst law for the upper CVaR at level `alpha` inside the type-1
    /// Wasserstein ball of radius `radius` around `base` (transport cost = mass ×
    /// distance), optionally kept below a support bound `hi`.
    ///
    /// It is the push-forward `T#P` of the base law `P` by the monotone map
    /// (see [`CvarWorstMap`], solved by [`Noise::adversarial_map`])
    ///
    /// ```text
    ///   T(w) = w                 for w < q  or  w > hi,
    ///   T(w) = min(w + δ, hi)    for q ≤ w ≤ hi,        q = F⁻¹(alpha),
    /// ```
    ///
    /// with `δ` solving `E[(T(W) − W)] = radius`: `δ = radius / P(W ≥ q)` without a
    /// cap, by bisection through the base's integrated CDF with one. Mass above `hi`
    /// (a base law not on the support) is left where it is. If even `δ → ∞` cannot
    /// spend the radius (the cap binds), the tail start is lowered to `q' < q` with
    /// `E[(hi − W)·1{q' ≤ W ≤ hi}] = radius` and all of `[q', hi]` goes to `hi`.
    /// Either way `W1(P, T#P) = E|T(W) − W| = radius` (a monotone coupling is
    /// optimal in 1-D). With a cap the law has an atom at `hi` ([`Noise::atoms`]).
    ///
    /// The base must be continuous (not itself an adversarial law); a
    /// [`Noise::Uniform`] base with `hi` its upper end keeps the law on the support.
    CvarWorst {
        /// The nominal law P (continuous).
        base: Box<Noise>,
        /// CVaR level α ∈ (0, 1): the upper `1 − α` tail moves.
        alpha: f64,
        /// Ball radius r ≥ 0 (the transport budget spent exactly).
        radius: f64,
        /// Optional upper support bound: nothing is moved above it.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        hi: Option<f64>,
    },
    /// The worst law for the chance `P(W > threshold)` inside the type-1
    /// Wasserstein ball of radius `radius` around `base`: the mass just below the
    /// threshold is moved just above it.
    ///
    /// Push-forward of the base by `T(w) = t⁺` for `w ∈ [t − d, t]`, else `w`,
    /// where `t⁺ = t.next_up()` is the smallest `f64` above `t` (so the moved mass
    /// is *strictly* above the threshold: `cdf(t)` excludes it, `sf(t)` and samples
    /// `w > t` include it) and `d` solves `∫_{t−d}^{t} (t⁺ − w) dP(w) = radius`
    /// (bisection through the base's integrated CDF). `W1(P, T#P) = radius`
    /// exactly; the cost `∫ (t − w) dP = r` of moving to `t` itself differs by the
    /// moved mass times one ulp of `t` (≈ 1e-17).
    /// `P_T(W > t) = P(W > t) + P(t − d ≤ W ≤ t)`. The law has an atom at `t⁺`
    /// ([`Noise::atoms`]); see [`ChanceWorstMap`].
    ChanceWorst {
        /// The nominal law P (continuous).
        base: Box<Noise>,
        /// The threshold t of the chance `P(W > t)`.
        threshold: f64,
        /// Ball radius r ≥ 0 (the transport budget spent exactly).
        radius: f64,
    },
}

impl Default for Noise {
    /// The paper's noise: mean 0, standard deviation 0.1 (the paper says
    /// "variance 0.1"; we read it as the standard deviation, see `docs/math.md`, modelling notes).
    fn default() -> Self {
        Noise::Gaussian {
            mean: 0.0,
            std: 0.1,
        }
    }
}

/// The largest magnitude of a law's location or spread (and the inverse of the
/// smallest spread): W1, the CDFs and the premise's quadratures square and
/// subtract these, and past about 1e154 they overflow (a mean of 1e308 gave W1 = 0,
/// a "held" premise and false theorem violations).
pub const MAX_NOISE_PARAMETER: f64 = 1e100;

/// `v` as a user wrote it, huge and tiny ones in scientific notation (1e308 was
/// printed in 309 digits).
fn shown(v: f64) -> String {
    if v != 0.0 && !(1e-4..1e6).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

fn positive(name: &'static str, v: f64) -> Result<(), ParamError> {
    if v.is_finite() && (1.0 / MAX_NOISE_PARAMETER..=MAX_NOISE_PARAMETER).contains(&v) {
        Ok(())
    } else {
        Err(ParamError {
            name,
            value: shown(v),
            reason: "must be finite and in [1e-100, 1e100]",
        })
    }
}

fn finite(name: &'static str, v: f64) -> Result<(), ParamError> {
    if v.is_finite() && v.abs() <= MAX_NOISE_PARAMETER {
        Ok(())
    } else {
        Err(ParamError {
            name,
            value: shown(v),
            reason: "must be finite and in [-1e100, 1e100]",
        })
    }
}

fn non_negative(name: &'static str, v: f64) -> Result<(), ParamError> {
    if v.is_finite() && (0.0..=MAX_NOISE_PARAMETER).contains(&v) {
        Ok(())
    } else {
        Err(ParamError {
            name,
            value: shown(v),
            reason: "must be finite and in [0, 1e100]",
        })
    }
}

/// The base of an adversarial law: valid and continuous (no atoms), so the
/// push-forward formulas (values, not quantile levels) are exact.
fn continuous_base(base: &Noise) -> Result<(), ParamError> {
    if base.is_adversarial() {
        return Err(ParamError {
            name: "noise.base",
            value: format!("{base:?}"),
            reason: "must be a continuous law (not cvar-worst / chance-worst)",
        });
    }
    base.validate()
}

/// The solvers go through the base's integrated CDF `G(t) = E[(t − W)₊]`,
/// finite only when the base has a mean.
fn base_with_mean(base: &Noise) -> Result<(), ParamError> {
    if base.mean().is_some() {
        Ok(())
    } else {
        Err(ParamError {
            name: "noise.base",
            value: format!("{base:?}"),
            reason: "needs a finite mean here (Student-t: ν > 1)",
        })
    }
}

/// The parameters of [`Noise::CvarWorst`].
fn validate_cvar_worst(
    base: &Noise,
    alpha: f64,
    radius: f64,
    hi: Option<f64>,
) -> Result<(), ParamError> {
    continuous_base(base)?;
    if !(alpha > 0.0 && alpha < 1.0) {
        return Err(ParamError {
            name: "noise.alpha",
            value: format!("{alpha}"),
            reason: "must be in (0, 1)",
        });
    }
    non_negative("noise.radius", radius)?;
    if let Some(h) = hi {
        finite("noise.hi", h)?;
        base_with_mean(base)?;
        // Moving every bit of mass below hi up to hi is the most a
        // cap allows: E[(hi − W)₊].
        let most = base.integrated_cdf(h);
        if radius > most {
            return Err(ParamError {
                name: "noise.radius",
                value: format!("{radius}"),
                reason: "exceeds E[(hi − W)₊], the cost of moving all mass below noise.hi onto it",
            });
        }
    }
    Ok(())
}

/// The parameters of [`Noise::ChanceWorst`].
fn validate_chance_worst(base: &Noise, threshold: f64, radius: f64) -> Result<(), ParamError> {
    continuous_base(base)?;
    finite("noise.threshold", threshold)?;
    non_negative("noise.radius", radius)?;
    base_with_mean(base)?;
    let most = base.integrated_cdf(threshold.next_up());
    if radius > most {
        return Err(ParamError {
            name: "noise.radius",
            value: format!("{radius}"),
            reason:
                "exceeds E[(t − W)₊], the cost of moving all mass below noise.threshold above it",
        });
    }
    Ok(())
}

impl Noise {
    /// Checks the parameters; every constructor path should call this.
    pub fn validate(&self) -> Result<(), ParamError> {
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
                // ν ≤ 1 has no mean: W1 to any other law, and the premise's W1 to
                // the samples, are infinite.
                if dof.is_finite() && dof > 1.0 {
                    Ok(())
                } else {
                    Err(ParamError {
                        name: "noise.dof",
                        value: format!("{dof}"),
                        reason: "must exceed 1 (a finite mean, so W1 is finite)",
                    })
                }
            }
            Noise::Uniform { lo, hi } => {
                finite("noise.lo", lo)?;
                finite("noise.hi", hi)?;
                if hi > lo {
                    Ok(())
                } else {
                    Err(ParamError {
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
                    Err(ParamError {
                        name: "noise.weight",
                        value: format!("{weight}"),
                        reason: "must be in [0, 1]",
                    })
                }
            }
            Noise::CvarWorst {
                ref base,
                alpha,
                radius,
                hi,
            } => validate_cvar_worst(base, alpha, radius, hi),
            Noise::ChanceWorst {
                ref base,
                threshold,
                radius,
            } => validate_chance_worst(base, threshold, radius),
        }
    }
}

#[cfg(test)]
mod tests;

impl Noise {
    /// The law as a scenario file spells it, in one line: `gaussian mean=0 std=0.1`,
    /// `cvar-worst radius=0.05 alpha=0.9 of (gaussian mean=0 std=0.1)`.
    pub fn label(&self) -> String {
        match self {
            Noise::Gaussian { mean, std } => format!("gaussian mean={mean} std={std}"),
            Noise::Laplace { mean, scale } => format!("laplace mean={mean} scale={scale}"),
            // A huge ν in scientific notation (1e300 was printed in 301 digits).
            Noise::StudentT { mean, scale, dof } if dof.abs() >= 1e6 => {
                format!("student-t mean={mean} scale={scale} dof={dof:e}")
            }
            Noise::StudentT { mean, scale, dof } => {
                format!("student-t mean={mean} scale={scale} dof={dof}")
            }
            Noise::Uniform { lo, hi } => format!("uniform lo={lo} hi={hi}"),
            Noise::Mixture {
                mean1,
                std1,
                mean2,
                std2,
                weight,
            } => format!(
                "mixture mean1={mean1} std1={std1} mean2={mean2} std2={std2} weight={weight}"
            ),
            Noise::CvarWorst {
                base,
                alpha,
                radius,
                hi,
            } => {
                let cap = hi.map(|h| format!(" hi={h}")).unwrap_or_default();
                format!(
                    "cvar-worst radius={radius} alpha={alpha}{cap} of ({})",
                    base.label()
                )
            }
            Noise::ChanceWorst {
                base,
                threshold,
                radius,
            } => format!(
                "chance-worst radius={radius} threshold={threshold} of ({})",
                base.label()
            ),
        }
    }
}
