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

/// The solved map of a [`Noise::CvarWorst`] law: `T(w) = w` for `w < q` or
/// `w > hi`; `w + delta` for `q ≤ w < cut`; `hi` for `cut ≤ w ≤ hi`.
///
/// Without a cap `cut = hi = +∞` (a rigid shift of the tail). With a cap that
/// does not bind, `cut = hi − delta ∈ [q, hi]` and `level = alpha`. When it binds,
/// `q = cut` is the lowered tail start `q'`, `level = F(q') < alpha`, and
/// `delta = hi − q'` (all of `[q', hi]` collapses onto `hi`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CvarWorstMap {
    /// Quantile level of the moved tail's start: `alpha`, or `F(q') < alpha`
    /// when the cap binds.
    pub level: f64,
    /// Start of the moved tail, `F⁻¹(level)`.
    pub q: f64,
    /// Rigid shift of `[q, cut)`.
    pub delta: f64,
    /// Start of the part collapsed onto `hi` (+∞ without a cap).
    pub cut: f64,
    /// The cap (+∞ without one).
    pub hi: f64,
    /// Mass of the atom at `hi`, `P(cut ≤ W ≤ hi)` (0 without a cap).
    pub atom_mass: f64,
    /// Whether the cap bound (the tail start was lowered below `F⁻¹(alpha)`).
    pub cap_binds: bool,
    /// Transport cost `E[T(W) − W] = W1(P, T#P)` (the radius when feasible).
    pub cost: f64,
}

impl CvarWorstMap {
    /// The map `T(w)`.
    pub fn apply(&self, w: f64) -> f64 {
        if w < self.q || w > self.hi {
            w
        } else if w < self.cut {
            w + self.delta
        } else {
            self.hi
        }
    }
}

/// The solved map of a [`Noise::ChanceWorst`] law: `T(w) = atom` for
/// `lo ≤ w ≤ threshold`, else `w`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChanceWorstMap {
    /// The threshold t.
    pub threshold: f64,
    /// Lower end `t − d` of the moved mass.
    pub lo: f64,
    /// Where it goes: `t⁺ = threshold.next_up()`.
    pub atom: f64,
    /// Moved mass `m = P(lo ≤ W ≤ t)`.
    pub mass: f64,
    /// Transport cost `∫_{lo}^{t} (t⁺ − w) dP = W1(P, T#P)` (the radius when
    /// feasible).
    pub cost: f64,
}

impl ChanceWorstMap {
    /// The map `T(w)`.
    pub fn apply(&self, w: f64) -> f64 {
        if w >= self.lo && w <= self.threshold {
            self.atom
        } else {
            w
        }
    }
}

/// The solved push-forward map of an adversarial law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AdversarialMap {
    /// Of a [`Noise::CvarWorst`].
    CvarWorst(CvarWorstMap),
    /// Of a [`Noise::ChanceWorst`].
    ChanceWorst(ChanceWorstMap),
}

impl AdversarialMap {
    /// The map `T(w)`.
    pub fn apply(&self, w: f64) -> f64 {
        match self {
            AdversarialMap::CvarWorst(m) => m.apply(w),
            AdversarialMap::ChanceWorst(m) => m.apply(w),
        }
    }

    /// Transport cost `E[T(W) − W] = W1(P, T#P)`.
    pub fn cost(&self) -> f64 {
        match self {
            AdversarialMap::CvarWorst(m) => m.cost,
            AdversarialMap::ChanceWorst(m) => m.cost,
        }
    }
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

fn non_negative(name: &'static str, v: f64) -> Result<(), Error> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidParameter {
            name,
            value: format!("{v}"),
            reason: "must be finite and ≥ 0",
        })
    }
}

/// The base of an adversarial law: valid and continuous (no atoms), so the
/// push-forward formulas (values, not quantile levels) are exact.
fn continuous_base(base: &Noise) -> Result<(), Error> {
    if base.is_adversarial() {
        return Err(Error::InvalidParameter {
            name: "noise.base",
            value: format!("{base:?}"),
            reason: "must be a continuous law (not cvar-worst / chance-worst)",
        });
    }
    base.validate()
}

/// The solvers go through the base's integrated CDF `G(t) = E[(t − W)₊]`,
/// finite only when the base has a mean.
fn base_with_mean(base: &Noise) -> Result<(), Error> {
    if base.mean().is_some() {
        Ok(())
    } else {
        Err(Error::InvalidParameter {
            name: "noise.base",
            value: format!("{base:?}"),
            reason: "needs a finite mean here (Student-t: ν > 1)",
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
                // ν ≤ 1 has no mean: W1 to any other law, and the premise's W1 to
                // the samples, are infinite.
                if dof.is_finite() && dof > 1.0 {
                    Ok(())
                } else {
                    Err(Error::InvalidParameter {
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
            Noise::CvarWorst {
                ref base,
                alpha,
                radius,
                hi,
            } => {
                continuous_base(base)?;
                if !(alpha > 0.0 && alpha < 1.0) {
                    return Err(Error::InvalidParameter {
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
                    let most = crate::premise::integrated_cdf(base, h);
                    if radius > most {
                        return Err(Error::InvalidParameter {
                            name: "noise.radius",
                            value: format!("{radius}"),
                            reason: "exceeds E[(hi − W)₊], the cost of moving all mass below noise.hi onto it",
                        });
                    }
                }
                Ok(())
            }
            Noise::ChanceWorst {
                ref base,
                threshold,
                radius,
            } => {
                continuous_base(base)?;
                finite("noise.threshold", threshold)?;
                non_negative("noise.radius", radius)?;
                base_with_mean(base)?;
                let most = crate::premise::integrated_cdf(base, threshold.next_up());
                if radius > most {
                    return Err(Error::InvalidParameter {
                        name: "noise.radius",
                        value: format!("{radius}"),
                        reason: "exceeds E[(t − W)₊], the cost of moving all mass below noise.threshold above it",
                    });
                }
                Ok(())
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
            // rand_distr's Student-t (a normal over the root of a scaled χ²);
            // `validate` keeps dof > 1, so construction cannot fail on a checked law.
            Noise::StudentT { mean, scale, dof } => rand_distr::StudentT::new(dof)
                .map(|d| mean + scale * d.sample(rng))
                .unwrap_or(mean),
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
            // A base draw pushed through the map (exact: the base is continuous,
            // so the map's boundary points carry no mass). The same seed gives the
            // base's draw moved, so nominal and adversarial worlds are coupled.
            Noise::CvarWorst { ref base, .. } | Noise::ChanceWorst { ref base, .. } => {
                let w = base.sample(rng);
                self.solved_map().map_or(w, |m| m.apply(w))
            }
        }
    }

    /// Fills `out` with independent samples.
    pub fn fill<R: Rng + ?Sized>(&self, rng: &mut R, out: &mut [f64]) {
        if let (Some(map), Noise::CvarWorst { base, .. } | Noise::ChanceWorst { base, .. }) =
            (self.solved_map(), self)
        {
            for v in out.iter_mut() {
                *v = map.apply(base.sample(rng));
            }
            return;
        }
        // The law's match is hoisted out of the loop for the common laws (the
        // filter fills up to 10⁴ values a step); the draws are `sample`'s, in order.
        match *self {
            Noise::Gaussian { mean, std } => {
                for v in out.iter_mut() {
                    let z: f64 = StandardNormal.sample(rng);
                    *v = mean + std * z;
                }
            }
            Noise::Uniform { lo, hi } => {
                for v in out.iter_mut() {
                    *v = lo + (hi - lo) * rng.random::<f64>();
                }
            }
            _ => {
                for v in out.iter_mut() {
                    *v = self.sample(rng);
                }
            }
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
            Noise::CvarWorst { ref base, .. } | Noise::ChanceWorst { ref base, .. } => {
                let (a, b) = base.central_range();
                match self.solved_map() {
                    Some(AdversarialMap::CvarWorst(m)) => (
                        a,
                        if m.hi.is_finite() {
                            b.max(m.hi)
                        } else {
                            b + m.delta
                        },
                    ),
                    Some(AdversarialMap::ChanceWorst(m)) => (a, b.max(m.atom)),
                    None => (a, b),
                }
            }
        }
    }

    /// Type-1 Wasserstein distance `W1(self, other) = ∫ |F − G| dt` (1-D), by
    /// composite Simpson quadrature on a fine grid over both central ranges.
    ///
    /// When either law is adversarial ([`Noise::CvarWorst`], [`Noise::ChanceWorst`]:
    /// atoms and gaps make `|F − G|` jump) the integral is instead adaptive
    /// 10-point Gauss–Legendre over the pieces between every kink, jump and bump
    /// marker of both laws, to an absolute 1e-13.
    pub fn w1_distance(&self, other: &Noise) -> f64 {
        let (a1, b1) = self.central_range();
        let (a2, b2) = other.central_range();
        let (a, b) = (a1.min(a2), b1.max(b2));
        if self.is_adversarial() || other.is_adversarial() {
            let mut cuts = vec![a, b];
            for law in [self, other] {
                cuts.extend(law.kinks());
                for (loc, scale) in law.bumps() {
                    for k in [-4.0, -1.0, 0.0, 1.0, 4.0] {
                        cuts.push(loc + k * scale);
                    }
                }
            }
            cuts.retain(|c| c.is_finite() && *c >= a && *c <= b);
            cuts.sort_by(f64::total_cmp);
            cuts.dedup();
            let f = |t: f64| (self.cdf(t) - other.cdf(t)).abs();
            return adaptive_gauss_legendre(&f, &cuts, 1e-13).value;
        }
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
            Noise::CvarWorst { ref base, .. } | Noise::ChanceWorst { ref base, .. } => {
                self.adversarial_std_dev(base)
            }
        }
    }
}

/// How a reported Wasserstein distance relates to the true one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum W1Kind {
    /// The distance itself (closed form, or a converged quadrature of the exact
    /// formula).
    Exact,
    /// An upper bound on the distance (see [`Noise::w1_distance_iid2`]).
    UpperBound,
}

/// Bounds on the 2-D type-1 Wasserstein distance between two product laws
/// `P⊗P` and `Q⊗Q` on ℝ² with the Euclidean ground metric.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct W1Iid2d {
    /// A lower bound, `max(W1₁(P, Q), √2·|E_P − E_Q|)`.
    pub lower: f64,
    /// The reported value: the exact distance when `kind` is [`W1Kind::Exact`],
    /// else the upper bound `min(√2·W2₁(P, Q), 2·W1₁(P, Q))`.
    pub upper: f64,
    /// Whether `upper` is the distance itself or only a bound.
    pub kind: W1Kind,
}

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
const GAUSSIAN_SERIES_MAX_HALF_LAMBDA: f64 = 1.0e4;

impl Noise {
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

    /// `P(a < W ≤ b)`, from the survival function when `a` is right of the law's
    /// centre (no cancellation of `1 − 1` in the upper tail). Both forms are the
    /// same number; the centre only picks the better-conditioned one.
    fn interval_mass(&self, a: f64, b: f64) -> f64 {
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
    fn centre(&self) -> f64 {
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
    fn density(&self) -> impl Fn(f64) -> f64 + '_ {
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
    fn bumps(&self) -> Vec<(f64, f64)> {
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
    fn kinks(&self) -> Vec<f64> {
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

    /// Quantile at the standard-normal score `z`: `F⁻¹(Φ(z))`, solved by bisection
    /// on `F(t) = Φ(z)` for `z ≤ 0` and on `1 − F(t) = Φ(−z)` (the survival
    /// function) for `z > 0`, so both tails keep full relative precision.
    fn quantile_at_score(&self, z: f64) -> f64 {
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

    /// Type-2 Wasserstein distance in 1-D,
    /// `W2(P, Q) = (∫₀¹ (F⁻¹(u) − G⁻¹(u))² du)^{1/2}`.
    ///
    /// Two Gaussians: the closed form `√((μ₁ − μ₂)² + (σ₁ − σ₂)²)`. Otherwise the
    /// integral is taken in the normal score `u = Φ(z)`,
    /// `∫ (F⁻¹(Φ(z)) − G⁻¹(Φ(z)))² φ(z) dz` over `|z| ≤ 37` (`Φ(−37) < 1e-299`),
    /// quantiles by bisection, adaptive Gauss–Legendre to a relative 1e-10.
    /// ∞ when either law has infinite variance (Student-t with ν ≤ 2).
    pub fn w2_distance(&self, other: &Noise) -> f64 {
        if let (Noise::Gaussian { mean: m1, std: s1 }, Noise::Gaussian { mean: m2, std: s2 }) =
            (self, other)
        {
            return ((m1 - m2).powi(2) + (s1 - s2).powi(2)).sqrt();
        }
        if !(self.std_dev().is_finite() && other.std_dev().is_finite()) {
            return f64::INFINITY;
        }
        let g = |z: f64| {
            let diff = self.quantile_at_score(z) - other.quantile_at_score(z);
            diff * diff * normal_pdf(z)
        };
        let cuts = [
            -37.0, -20.0, -10.0, -6.0, -3.0, -1.0, 0.0, 1.0, 3.0, 6.0, 10.0, 20.0, 37.0,
        ];
        let rough: f64 = cuts
            .windows(2)
            .map(|w| gauss_legendre(&g, w[0], w[1]))
            .sum();
        let tol = 1e-10 * rough.abs();
        adaptive_gauss_legendre(&g, &cuts, tol)
            .value
            .max(0.0)
            .sqrt()
    }

    /// If `other` is `self` translated by `δ` (same shape, location moved by δ),
    /// returns δ (a relative 1e-12 tolerance on the shape parameters).
    pub fn translation_to(&self, other: &Noise) -> Option<f64> {
        let same = |a: f64, b: f64| (a - b).abs() <= 1e-12 * a.abs().max(b.abs());
        match (self, other) {
            (&Noise::Gaussian { mean: m1, std: s1 }, &Noise::Gaussian { mean: m2, std: s2 })
                if same(s1, s2) =>
            {
                Some(m2 - m1)
            }
            (
                &Noise::Laplace {
                    mean: m1,
                    scale: s1,
                },
                &Noise::Laplace {
                    mean: m2,
                    scale: s2,
                },
            ) if same(s1, s2) => Some(m2 - m1),
            (
                &Noise::StudentT {
                    mean: m1,
                    scale: s1,
                    dof: n1,
                },
                &Noise::StudentT {
                    mean: m2,
                    scale: s2,
                    dof: n2,
                },
            ) if same(s1, s2) && same(n1, n2) => Some(m2 - m1),
            (&Noise::Uniform { lo: l1, hi: h1 }, &Noise::Uniform { lo: l2, hi: h2 })
                if same(h1 - l1, h2 - l2) =>
            {
                Some(0.5 * ((l2 - l1) + (h2 - h1)))
            }
            (
                &Noise::Mixture {
                    mean1: a1,
                    std1: s1,
                    mean2: b1,
                    std2: t1,
                    weight: p1,
                },
                &Noise::Mixture {
                    mean1: a2,
                    std1: s2,
                    mean2: b2,
                    std2: t2,
                    weight: p2,
                },
            ) if same(s1, s2) && same(t1, t2) && same(p1, p2) => {
                let (da, db) = (a2 - a1, b2 - b1);
                let tol = 1e-12 * (s1.max(t1) + a1.abs().max(b1.abs()));
                ((da - db).abs() <= tol).then_some(0.5 * (da + db))
            }
            _ => None,
        }
    }

    /// Type-1 Wasserstein distance on ℝ² (Euclidean ground metric) between the
    /// product laws `self⊗self` and `other⊗other` — the 2-D noise of the
    /// uncertain-centre barrier, whose two components are i.i.d.
    ///
    /// * Pure translation (`other` = `self` moved by δ, [`Noise::translation_to`]):
    ///   the law moves by the vector `(δ, δ)`, so `W1 = √2·|δ|` exactly (the
    ///   translation coupling attains the mean-difference lower bound).
    /// * Otherwise an upper bound from the product of the two 1-D comonotone
    ///   (quantile) couplings, `D = (F⁻¹(U₁) − G⁻¹(U₁), F⁻¹(U₂) − G⁻¹(U₂))`:
    ///   `E‖D‖ ≤ √(E D₁² + E D₂²) = √2·W2₁` (Jensen) and
    ///   `E‖D‖ ≤ E|D₁| + E|D₂| = 2·W1₁`; the smaller is reported.
    ///
    /// The lower bound is `max(W1₁, √2·|E_P − E_Q|)`: projecting onto a coordinate
    /// is 1-Lipschitz, and `‖E X − E Y‖ ≤ E‖X − Y‖` for every coupling. For an
    /// isotropic Gaussian scale change `σ → kσ` the truth is
    /// `(k − 1)σ·√(π/2) ≈ 1.253 (k−1)σ`, between the lower bound `0.798 (k−1)σ` and
    /// the upper bound `√2 (k−1)σ`.
    pub fn w1_distance_iid2(&self, other: &Noise) -> W1Iid2d {
        let sqrt2 = std::f64::consts::SQRT_2;
        if let Some(delta) = self.translation_to(other) {
            let w = sqrt2 * delta.abs();
            return W1Iid2d {
                lower: w,
                upper: w,
                kind: W1Kind::Exact,
            };
        }
        let w1 = self.w1_distance(other);
        let w2 = self.w2_distance(other);
        let upper = (sqrt2 * w2).min(2.0 * w1);
        let mean_gap = match (self.mean(), other.mean()) {
            (Some(a), Some(b)) => sqrt2 * (a - b).abs(),
            _ => 0.0,
        };
        W1Iid2d {
            lower: w1.max(mean_gap).min(upper),
            upper,
            kind: W1Kind::UpperBound,
        }
    }
}

impl AdversarialMap {
    /// The point `s` with `F_T(t) = F(s)` (`F` the base CDF), so the pushed law's
    /// CDF and survival function are the base's at `s` — no cancellation.
    ///
    /// CVaR-worst: `t ≥ hi` → `t`; else `t − δ` if that is in the shifted tail
    /// (`≥ q`), else `min(t, q)` (the gap `[q, q + δ)` is flat). Chance-worst:
    /// `min(t, lo)` up to the threshold, `t` above it.
    fn cdf_argument(&self, t: f64) -> f64 {
        match self {
            AdversarialMap::CvarWorst(m) => {
                if t >= m.hi {
                    t
                } else {
                    let s = t - m.delta;
                    if m.cut > m.q && s >= m.q {
                        s
                    } else {
                        t.min(m.q)
                    }
                }
            }
            AdversarialMap::ChanceWorst(m) => {
                if t <= m.threshold {
                    t.min(m.lo)
                } else {
                    t
                }
            }
        }
    }

    /// Where the base density is read for the pushed law's continuous part at
    /// `t` (`None`: inside the emptied gap, density 0).
    fn pdf_argument(&self, t: f64) -> Option<f64> {
        match self {
            AdversarialMap::CvarWorst(m) => {
                if t >= m.hi {
                    return Some(t);
                }
                let s = t - m.delta;
                if m.cut > m.q && s >= m.q {
                    Some(s)
                } else if t < m.q {
                    Some(t)
                } else {
                    None
                }
            }
            AdversarialMap::ChanceWorst(m) => (t < m.lo || t > m.threshold).then_some(t),
        }
    }
}

thread_local! {
    /// Solved maps of the adversarial laws seen last on this thread (a pure
    /// memo: the map is a function of the law's parameters; a law with a NaN
    /// parameter never compares equal and is simply re-solved).
    static SOLVED_MAPS: std::cell::RefCell<Vec<(Noise, AdversarialMap)>> =
        const { std::cell::RefCell::new(Vec::new()) };
}

/// How many solved maps [`SOLVED_MAPS`] keeps per thread.
const SOLVED_MAPS_CAP: usize = 16;

/// A point `c ∈ [lo, hi]` with `g(c) = 0` for a non-decreasing `g` with
/// `g(lo) ≤ 0 ≤ g(hi)`, by bisection down to adjacent floats.
fn bisect_root<G: Fn(f64) -> f64>(g: G, mut lo: f64, mut hi: f64) -> f64 {
    for _ in 0..2_200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        let v = g(mid);
        if v == 0.0 {
            return mid;
        }
        if v < 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    if g(hi).abs() < g(lo).abs() {
        hi
    } else {
        lo
    }
}

/// The largest `c ≤ top` (found by doubling steps down from `top`) with
/// `spend(c) ≥ target`, for `spend` non-increasing; `None` if none within 2000
/// doublings (the target is more than the total).
fn bracket_below<S: Fn(f64) -> f64>(spend: S, target: f64, top: f64, step: f64) -> Option<f64> {
    let mut w = step.abs().max(1e-300);
    let mut c = top - w;
    for _ in 0..2_000 {
        if spend(c) >= target {
            return Some(c);
        }
        w *= 2.0;
        c = top - w;
        if !c.is_finite() {
            return None;
        }
    }
    None
}

/// The CVaR-worst map (see [`Noise::CvarWorst`]) for a continuous base, with
/// `G` the base's integrated CDF:
///
/// * no cap: `q = F⁻¹(α)`, `δ = r / P(W ≥ q)`;
/// * cap `h`, `r ≤ H_max = ∫_q^h (h − w) dF = G(h) − G(q) − F(q)(h − q)`:
///   `cut ∈ [q, h]` with `H(cut) = H_max − r`, `H(c) = G(c) − G(q) − F(q)(c − q)`
///   (the cost is then `δ·P(q ≤ W < cut) + ∫_cut^h (h − w) dF = H_max − H(cut)`),
///   `δ = h − cut`;
/// * cap binding (`r > H_max`): `q' ≤ min(q, h)` with
///   `J(q') = G(h) − G(q') − F(q')(h − q') = r`, everything in `[q', h]` to `h`.
///
/// `H` is increasing on `[q, h]`, `J` decreasing: both solved by bisection to
/// adjacent floats. Infeasible radii (more than `G(h)`) saturate (`cost < r`).
/// The cut point `c ≤ top` where moving the mass of `[c, top)` costs `spend(c) =
/// radius` (`spend` decreasing in c): bracketed below `top`, then bisected. When
/// even everything below `top` costs less than `radius`, a point far below the
/// base's central range (all its mass).
fn cut_spending<S: Fn(f64) -> f64>(base: &Noise, spend: S, radius: f64, top: f64) -> f64 {
    let (a, b) = base.central_range();
    let lo = match bracket_below(&spend, radius, top, 0.0625 * (b - a)) {
        Some(lo) => lo,
        None => a - 1e3 * (b - a),
    };
    if spend(lo) >= radius {
        bisect_root(|c| radius - spend(c), lo, top)
    } else {
        lo
    }
}

fn solve_cvar_worst(base: &Noise, alpha: f64, radius: f64, hi: Option<f64>) -> CvarWorstMap {
    let q = base.quantile(alpha);
    let identity = CvarWorstMap {
        level: alpha,
        q,
        delta: 0.0,
        cut: f64::INFINITY,
        hi: f64::INFINITY,
        atom_mass: 0.0,
        cap_binds: false,
        cost: 0.0,
    };
    if radius.is_nan() || radius <= 0.0 {
        return identity;
    }
    let g = |x: f64| crate::premise::integrated_cdf(base, x);
    let Some(h) = hi else {
        let tail = base.sf(q);
        let delta = radius / tail;
        return CvarWorstMap {
            delta,
            cost: delta * tail,
            ..identity
        };
    };
    let (gq, fq, gh) = (g(q), base.cdf(q), g(h));
    let h_of = |c: f64| g(c) - gq - fq * (c - q);
    let h_max = if h > q { h_of(h).max(0.0) } else { 0.0 };
    if radius <= h_max {
        let target = h_max - radius;
        let cut = bisect_root(|c| h_of(c) - target, q, h);
        return CvarWorstMap {
            delta: h - cut,
            cut,
            hi: h,
            atom_mass: base.interval_mass(cut, h),
            cost: h_max - h_of(cut),
            ..identity
        };
    }
    let j_of = |c: f64| gh - g(c) - base.cdf(c) * (h - c);
    let c = cut_spending(base, j_of, radius, q.min(h));
    CvarWorstMap {
        level: base.cdf(c),
        q: c,
        delta: h - c,
        cut: c,
        hi: h,
        atom_mass: base.interval_mass(c, h),
        cap_binds: true,
        cost: j_of(c).max(0.0),
    }
}

/// The chance-worst map (see [`Noise::ChanceWorst`]) for a continuous base:
/// `lo ≤ t` with `K(lo) = G(t⁺) − G(lo) − F(lo)(t⁺ − lo) = ∫_lo^t (t⁺ − w) dF = r`
/// (`K` decreasing), by bisection to adjacent floats. Infeasible radii (more than
/// `G(t⁺)`) saturate (`cost < r`).
fn solve_chance_worst(base: &Noise, threshold: f64, radius: f64) -> ChanceWorstMap {
    let t = threshold;
    let atom = t.next_up();
    let identity = ChanceWorstMap {
        threshold: t,
        lo: t,
        atom,
        mass: 0.0,
        cost: 0.0,
    };
    if radius.is_nan() || radius <= 0.0 {
        return identity;
    }
    let g = |x: f64| crate::premise::integrated_cdf(base, x);
    let gt = g(atom);
    let k_of = |c: f64| gt - g(c) - base.cdf(c) * (atom - c);
    let c = cut_spending(base, k_of, radius, t);
    ChanceWorstMap {
        threshold: t,
        lo: c,
        atom,
        mass: base.interval_mass(c, t),
        cost: k_of(c).max(0.0),
    }
}

impl Noise {
    /// Whether this is an adversarial push-forward law ([`Noise::CvarWorst`],
    /// [`Noise::ChanceWorst`]).
    pub fn is_adversarial(&self) -> bool {
        matches!(self, Noise::CvarWorst { .. } | Noise::ChanceWorst { .. })
    }

    /// The solved monotone map of an adversarial law (`None` for the others).
    ///
    /// Solving costs a quantile and a bisection through the base's integrated
    /// CDF; the result is memoised per thread (the last 16 laws), so repeated
    /// `cdf`/`sample` calls on the same law are cheap.
    pub fn adversarial_map(&self) -> Option<AdversarialMap> {
        self.solved_map()
    }

    fn solved_map(&self) -> Option<AdversarialMap> {
        if !self.is_adversarial() {
            return None;
        }
        let hit = SOLVED_MAPS.with(|c| c.borrow().iter().find(|(k, _)| k == self).map(|(_, m)| *m));
        if hit.is_some() {
            return hit;
        }
        let map = match self {
            Noise::CvarWorst {
                base,
                alpha,
                radius,
                hi,
            } => AdversarialMap::CvarWorst(solve_cvar_worst(base, *alpha, *radius, *hi)),
            Noise::ChanceWorst {
                base,
                threshold,
                radius,
            } => AdversarialMap::ChanceWorst(solve_chance_worst(base, *threshold, *radius)),
            _ => return None,
        };
        SOLVED_MAPS.with(|c| {
            let mut c = c.borrow_mut();
            if c.len() >= SOLVED_MAPS_CAP {
                c.remove(0);
            }
            c.push((self.clone(), map));
        });
        Some(map)
    }

    /// The atoms of the law as `(location, mass)`: the cap `hi` of a capped
    /// [`Noise::CvarWorst`], `t⁺` of a [`Noise::ChanceWorst`] (when their mass is
    /// positive); none for the continuous laws. [`Noise::pdf`] is the density of
    /// the remaining, absolutely continuous part.
    pub fn atoms(&self) -> Vec<(f64, f64)> {
        match self.solved_map() {
            Some(AdversarialMap::CvarWorst(m)) if m.atom_mass > 0.0 => vec![(m.hi, m.atom_mass)],
            Some(AdversarialMap::ChanceWorst(m)) if m.mass > 0.0 => vec![(m.atom, m.mass)],
            _ => Vec::new(),
        }
    }

    /// Standard deviation of an adversarial law `T#P`, `D = T(W) − W`:
    /// `Var(T(W)) = Var(W) + E[D·(2(W − μ) + D)] − (E D)²`. Where `T` shifts by δ
    /// the term is `2δ E[(W − μ); ·] + δ² P(·)` (closed form through `G`:
    /// `E[(W − μ) 1{W ≤ x}] = (x − μ)F(x) − G(x)`); where it collapses onto a point
    /// `K` it is `∫ ((K − μ)² − (w − μ)²) f(w) dw` (adaptive Gauss–Legendre).
    fn adversarial_std_dev(&self, base: &Noise) -> f64 {
        let sd = base.std_dev();
        let (Some(map), Some(mu)) = (self.solved_map(), base.mean()) else {
            return f64::NAN;
        };
        if !sd.is_finite() {
            return sd;
        }
        let g = |x: f64| crate::premise::integrated_cdf(base, x);
        let below = |x: f64| (x - mu) * base.cdf(x) - g(x);
        let density = base.density();
        let kinks = base.kinks();
        let collapse = |a: f64, b: f64, k: f64| {
            if b <= a {
                return 0.0;
            }
            let mut cuts = vec![a, b];
            cuts.extend(kinks.iter().copied().filter(|x| *x > a && *x < b));
            cuts.sort_by(f64::total_cmp);
            let f = |w: f64| ((k - mu).powi(2) - (w - mu).powi(2)) * density(w);
            adaptive_gauss_legendre(&f, &cuts, 1e-15).value
        };
        let extra = match map {
            AdversarialMap::CvarWorst(m) => {
                let mut e = 0.0;
                if m.cut > m.q {
                    let (first, mass) = if m.cut.is_finite() {
                        (below(m.cut) - below(m.q), base.interval_mass(m.q, m.cut))
                    } else {
                        (-below(m.q), base.sf(m.q))
                    };
                    e += 2.0 * m.delta * first + m.delta * m.delta * mass;
                }
                if m.hi.is_finite() {
                    e += collapse(m.cut, m.hi, m.hi);
                }
                e
            }
            AdversarialMap::ChanceWorst(m) => collapse(m.lo, m.threshold, m.atom),
        };
        let cost = map.cost();
        (sd * sd + extra - cost * cost).max(0.0).sqrt()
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
fn ln_reg_lower_gamma(s: f64, y: f64) -> f64 {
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

/// `ln[Γ((ν+1)/2) / (√(νπ) Γ(ν/2))]`, the log normalising constant of Student-t.
fn student_t_ln_norm(dof: f64) -> f64 {
    ln_gamma(0.5 * (dof + 1.0)) - ln_gamma(0.5 * dof) - 0.5 * (dof * std::f64::consts::PI).ln()
}

/// Standard normal density φ(z).
pub fn normal_pdf(z: f64) -> f64 {
    (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt()
}

/// Smallest `t` (to the last few ulps) with `g(t) ≥ target`, `g`
/// non-decreasing; `[a, b]` is the starting bracket, widened by doubling.
fn bisect_increasing<G: Fn(f64) -> f64>(g: G, target: f64, a: f64, b: f64) -> f64 {
    let (mut lo, mut hi) = (a, b);
    let mut w = (b - a).abs().max(1e-300);
    for _ in 0..2_000 {
        if g(lo) < target {
            break;
        }
        lo -= w;
        w *= 2.0;
    }
    let mut w = (b - a).abs().max(1e-300);
    for _ in 0..2_000 {
        if g(hi) >= target {
            break;
        }
        hi += w;
        w *= 2.0;
    }
    for _ in 0..2_200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if g(mid) >= target {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    0.5 * (lo + hi)
}

/// 10-point Gauss–Legendre nodes (positive half) and weights on [−1, 1].
const GL10_X: [f64; 5] = [
    0.148_874_338_981_631_2,
    0.433_395_394_129_247_2,
    0.679_409_568_299_024_4,
    0.865_063_366_688_984_5,
    0.973_906_528_517_171_7,
];
const GL10_W: [f64; 5] = [
    0.295_524_224_714_752_9,
    0.269_266_719_309_996_4,
    0.219_086_362_515_982,
    0.149_451_349_150_580_6,
    0.066_671_344_308_688_1,
];

/// 10-point Gauss–Legendre rule on `[a, b]` (exact for degree ≤ 19).
fn gauss_legendre<F: Fn(f64) -> f64>(f: &F, a: f64, b: f64) -> f64 {
    let (m, h) = (0.5 * (a + b), 0.5 * (b - a));
    let mut s = 0.0;
    for (x, w) in GL10_X.iter().zip(GL10_W.iter()) {
        s += w * (f(m - h * x) + f(m + h * x));
    }
    s * h
}

/// Adaptive bisection with 10-point Gauss–Legendre over the pieces between
/// consecutive `cuts`: a panel is accepted when its one-rule and two-half-rule
/// values agree to its share of `tol` (halved at each bisection; the initial
/// pieces share `tol` by length) or to 1e-14 relative.
fn adaptive_gauss_legendre<F: Fn(f64) -> f64>(f: &F, cuts: &[f64], tol: f64) -> Quadrature {
    const MAX_DEPTH: u32 = 48;
    const MAX_PANELS: usize = 20_000;
    let total = match (cuts.first(), cuts.last()) {
        (Some(a), Some(b)) if b > a => b - a,
        _ => {
            return Quadrature {
                value: 0.0,
                error: 0.0,
                converged: true,
            }
        }
    };
    let mut out = Quadrature {
        value: 0.0,
        error: 0.0,
        converged: true,
    };
    let mut stack: Vec<(f64, f64, f64, f64, u32)> = cuts
        .windows(2)
        .filter(|w| w[1] > w[0])
        .map(|w| {
            (
                w[0],
                w[1],
                gauss_legendre(f, w[0], w[1]),
                tol * (w[1] - w[0]) / total,
                0,
            )
        })
        .collect();
    let mut panels = 0usize;
    while let Some((a, b, coarse, t, depth)) = stack.pop() {
        let m = 0.5 * (a + b);
        let (l, r) = (gauss_legendre(f, a, m), gauss_legendre(f, m, b));
        let fine = l + r;
        let diff = (fine - coarse).abs();
        panels += 1;
        let capped = depth >= MAX_DEPTH || panels >= MAX_PANELS || m <= a || m >= b;
        if diff <= t || diff <= 1e-14 * fine.abs() || capped {
            if capped && diff > t && diff > 1e-14 * fine.abs() {
                out.converged = false;
            }
            out.value += fine;
            out.error += diff;
        } else {
            stack.push((a, m, l, 0.5 * t, depth + 1));
            stack.push((m, b, r, 0.5 * t, depth + 1));
        }
    }
    out
}

/// Standard normal CDF Φ(z) via `erfc`.
pub fn normal_cdf(z: f64) -> f64 {
    0.5 * erfc(-z / std::f64::consts::SQRT_2)
}

/// Complementary error function (libm's, accurate to about 1 ulp).
pub fn erfc(x: f64) -> f64 {
    libm::erfc(x)
}

/// Student-t CDF with ν degrees of freedom, through the regularised incomplete beta
/// (statrs'); NaN for a NaN `t` or a `dof` that is not > 0.
pub fn student_t_cdf(t: f64, dof: f64) -> f64 {
    let x = dof / (dof + t * t);
    let tail = 0.5 * reg_inc_beta(0.5 * dof, 0.5, x);
    if t > 0.0 {
        1.0 - tail
    } else {
        tail
    }
}

/// ln Γ(x) (statrs' Lanczos approximation, about 1e-15 relative).
fn ln_gamma(x: f64) -> f64 {
    statrs::function::gamma::ln_gamma(x)
}

/// Regularised incomplete beta `I_x(a, b)` (statrs'), NaN outside its domain
/// rather than statrs' panic.
fn reg_inc_beta(a: f64, b: f64, x: f64) -> f64 {
    statrs::function::beta::checked_beta_reg(a, b, x).unwrap_or(f64::NAN)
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

    fn all_laws() -> Vec<Noise> {
        vec![
            Noise::Gaussian {
                mean: 0.1,
                std: 0.2,
            },
            Noise::Laplace {
                mean: 0.05,
                scale: 0.1,
            },
            Noise::StudentT {
                mean: -0.02,
                scale: 0.1,
                dof: 4.0,
            },
            Noise::StudentT {
                mean: 0.0,
                scale: 0.1,
                dof: 1.5,
            },
            Noise::Uniform { lo: -0.3, hi: 0.2 },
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
    fn gauss_legendre_is_exact_to_degree_19() {
        let q = gauss_legendre(&|x: f64| x.powi(18) + x.powi(19), -1.0, 1.0);
        assert!((q - 2.0 / 19.0).abs() < 1e-14, "{q}");
        let q = gauss_legendre(&|_| 1.0, 0.0, 3.0);
        assert!((q - 3.0).abs() < 1e-14);
    }

    #[test]
    fn pdf_is_the_derivative_of_the_cdf() {
        for law in all_laws() {
            let kinks = law.kinks();
            let h = 1e-6;
            for i in 0..=120 {
                let t = -0.6 + 0.01 * i as f64 + 1.3e-3;
                if kinks.iter().any(|k| (t - k).abs() < 10.0 * h) {
                    continue;
                }
                let fd = (law.cdf(t + h) - law.cdf(t - h)) / (2.0 * h);
                let p = law.pdf(t);
                assert!(
                    (fd - p).abs() < 1e-6 * (1.0 + p),
                    "{law:?} at {t}: fd {fd} vs pdf {p}"
                );
            }
        }
    }

    #[test]
    fn quantile_inverts_the_cdf() {
        for law in all_laws() {
            for u in [1e-12, 1e-4, 0.1, 0.5, 0.77, 0.999, 1.0 - 1e-10] {
                let t = law.quantile(u);
                // Compare in the tail that was solved (sf above the median).
                let (got, want) = if u > 0.5 {
                    (law.sf(t), 1.0 - u)
                } else {
                    (law.cdf(t), u)
                };
                assert!(
                    (got - want).abs() < 1e-10 * want + 1e-15,
                    "{law:?} u={u}: {got} vs {want}"
                );
            }
        }
    }

    #[test]
    fn gaussian_disc_closed_forms() {
        // Centred: P(‖σz‖ < ρ) = 1 − exp(−ρ²/(2σ²)).
        let p = gaussian_disc_probability(0.3, 0.2, [0.3, 0.3], 0.25);
        let e = -(-(0.25f64 * 0.25) / (2.0 * 0.04)).exp_m1();
        assert!((p - e).abs() < 1e-15, "{p} vs {e}");
        // Degenerate σ = 0: the indicator; far away: 0; deep inside: 1.
        assert_eq!(gaussian_disc_probability(0.0, 0.0, [0.1, 0.0], 0.2), 1.0);
        assert_eq!(gaussian_disc_probability(0.0, 0.0, [0.3, 0.0], 0.2), 0.0);
        assert_eq!(gaussian_disc_probability(0.0, 0.1, [10.0, 0.0], 0.2), 0.0);
        assert_eq!(gaussian_disc_probability(0.0, 0.01, [0.0, 0.0], 1.0), 1.0);
    }

    #[test]
    fn gaussian_series_matches_quadrature() {
        let law = Noise::Gaussian {
            mean: 0.05,
            std: 0.1,
        };
        for d in [
            [0.0, 0.0],
            [0.3, -0.2],
            [0.5, 0.05],
            [0.9, 0.7],
            [-1.5, 0.3],
            [3.0, 3.0],
        ] {
            for rho in [0.05, 0.3, 0.6, 2.0] {
                let s = gaussian_disc_probability(0.05, 0.1, d, rho);
                let q = law.disc_probability_quadrature(d, rho);
                assert!(q.converged && q.error < 1e-10, "{d:?} {rho}: {q:?}");
                assert!((s - q.value).abs() < 1e-12, "{d:?} {rho}: {s} vs {q:?}");
            }
        }
    }

    #[test]
    fn disc_quadrature_converges_for_every_law() {
        for law in all_laws() {
            for d in [[0.0, 0.0], [0.4, -0.1], [0.55, 0.05], [1.0, 1.0]] {
                let q = law.disc_probability_quadrature(d, 0.5);
                assert!(q.converged && q.error < 1e-10, "{law:?} {d:?}: {q:?}");
                assert!((0.0..=1.0).contains(&q.value));
            }
        }
    }

    #[test]
    fn w2_closed_form_and_numeric_agree() {
        let p = Noise::Gaussian {
            mean: 0.0,
            std: 0.1,
        };
        let q = Noise::Gaussian {
            mean: 0.05,
            std: 0.2,
        };
        let exact = p.w2_distance(&q);
        assert!((exact - (0.05f64 * 0.05 + 0.01).sqrt()).abs() < 1e-15);
        // The same pair as one-component mixtures goes through the quadrature.
        let pm = Noise::Mixture {
            mean1: 0.0,
            std1: 0.1,
            mean2: 0.0,
            std2: 0.1,
            weight: 0.0,
        };
        let qm = Noise::Mixture {
            mean1: 0.05,
            std1: 0.2,
            mean2: 0.05,
            std2: 0.2,
            weight: 0.5,
        };
        let num = pm.w2_distance(&qm);
        assert!((num - exact).abs() < 1e-9 * exact, "{num} vs {exact}");
        // Uniform pair: W2 of a translation is the shift.
        let u1 = Noise::Uniform { lo: 0.0, hi: 1.0 };
        let u2 = Noise::Uniform { lo: 0.0, hi: 2.0 };
        // F⁻¹(u) = u vs 2u: W2² = ∫ u² du = 1/3.
        assert!((u1.w2_distance(&u2) - (1.0f64 / 3.0).sqrt()).abs() < 1e-9);
        let t = Noise::StudentT {
            mean: 0.0,
            scale: 1.0,
            dof: 2.0,
        };
        assert!(t.w2_distance(&p).is_infinite());
    }

    #[test]
    fn w1_iid2_translation_is_exact() {
        for (a, b) in [
            (
                Noise::Laplace {
                    mean: 0.0,
                    scale: 0.1,
                },
                Noise::Laplace {
                    mean: -0.04,
                    scale: 0.1,
                },
            ),
            (
                Noise::Uniform { lo: -0.3, hi: 0.2 },
                Noise::Uniform { lo: -0.2, hi: 0.3 },
            ),
        ] {
            let w = a.w1_distance_iid2(&b);
            let delta = (a.mean().unwrap() - b.mean().unwrap()).abs();
            assert_eq!(w.kind, W1Kind::Exact);
            assert!((w.upper - std::f64::consts::SQRT_2 * delta).abs() < 1e-12);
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
