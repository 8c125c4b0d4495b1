//! Wasserstein distances between laws: W1 and W2 in one dimension, bounds on W1
//! of two-dimensional product laws.

use super::*;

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

impl Noise {
    /// The law translated by `d` (`w + d` for `w` of this law, exactly `d` from it
    /// in W1); `None` for a law without a location (the adversarial push-forwards).
    pub fn translated(&self, d: f64) -> Option<Noise> {
        Some(match self.clone() {
            Noise::Gaussian { mean, std } => Noise::Gaussian {
                mean: mean + d,
                std,
            },
            Noise::Laplace { mean, scale } => Noise::Laplace {
                mean: mean + d,
                scale,
            },
            Noise::StudentT { mean, scale, dof } => Noise::StudentT {
                mean: mean + d,
                scale,
                dof,
            },
            Noise::Uniform { lo, hi } => Noise::Uniform {
                lo: lo + d,
                hi: hi + d,
            },
            Noise::Mixture {
                mean1,
                std1,
                mean2,
                std2,
                weight,
            } => Noise::Mixture {
                mean1: mean1 + d,
                std1,
                mean2: mean2 + d,
                std2,
                weight,
            },
            Noise::CvarWorst { .. } | Noise::ChanceWorst { .. } => return None,
        })
    }

    /// A range `[a, b]` holding all but ~1e-12 of the mass (wider for heavy tails).
    pub(super) fn central_range(&self) -> (f64, f64) {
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
