//! The risk measures ([`Measure`]) and the noise [`Support`] they may read.

/// Bounds `[lo, hi]` of the additive noise `w` (not of `c`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Support {
    /// Lower bound of the noise.
    pub lo: f64,
    /// Upper bound of the noise.
    pub hi: f64,
}

/// A risk measure of the sampled values `c_1..c_N`. `K = 1/(1−α)` throughout.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Measure {
    /// `Σ_m p_m c_m`. π = p.
    Mean,
    /// `max_m c_m`, the sample worst case. Its program is the paper's "case 1" LP
    /// (eq. 1stcase): `min η + K Σ p_m s_m  s.t.  c_m − η ≤ s_m, c_m − η ≤ 0, s_m ≥ 0`,
    /// whose value is the maximum whatever α (the program path uses
    /// K = 1 since this measure has no α). π = 1 on the argmax.
    Worst,
    /// Empirical CVaR, `min_η η + K Σ_m p_m (c_m − η)₊` (Rockafellar–Uryasev LP).
    /// Closed form: sort descending, hand out mass 1−α: `π_m = p_m/(1−α)` for the
    /// samples fully in the tail, the remainder for the boundary sample, 0 after.
    /// With uniform weights and `k = (1−α)N ≤ 1` it is the maximum.
    Cvar {
        /// Confidence level α ∈ (0, 1).
        alpha: f64,
    },
    /// The paper's eq. (2ndcase) **exactly as written** — degenerate, never a default.
    ///
    /// **Warning.** Its three "≥ 0" rows per sample force
    /// `η ≤ min_m l_m = h + w_lo`, and as the objective coefficient of η is
    /// `1 − 2K < 0` the optimum sits there. Closed form (proved in the module source,
    /// checked against the LP in the tests):
    ///
    /// ```text
    ///   V = (1 − 2K) min_m l_m + K Σ_m p_m (u_m + ĉ_m),   ĉ_m = c_m + (1−λ)₊ (u_m − c_m),
    /// ```
    ///
    /// which for one `h` is ≥ `h + w_hi + α/(1−α)(w_hi − w_lo)`, far above even the
    /// robust worst case `h + w_hi` (≈ +19 at α = 0.95, support ±0.5): a CBF built on it
    /// is infeasible almost everywhere. π_m = K p_m min(λ, 1),
    /// d_support_hi = K(2 − min(λ,1)), d_support_lo = 1 − 2K.
    PaperCase2 {
        /// Confidence level α ∈ (0, 1).
        alpha: f64,
        /// Fixed penalty λ ≥ 0.
        lambda: f64,
        /// Noise support.
        support: Support,
    },
    /// The paper's penalised Wasserstein form with fixed λ and the inner sup exact
    /// (proved in the closed form below): `min_η η + K Σ p_m sup_{w∈[lo,hi]} [(h+w−η)₊ − λ|w − w_m|]`.
    /// The sup is attained at `w_m` or `hi`, so the value is the empirical CVaR of
    /// `ĉ_m = c_m + (1−λ)₊(u_m − c_m)`; with λ ≥ 1 it *is* the empirical CVaR. It
    /// upper-bounds the ball's worst case only after adding `λε/(1−α)`.
    /// π_m = min(λ,1) π̂_m, d_support_hi = 1 − min(λ,1) (π̂ the CVaR weights of ĉ).
    WassersteinPenalty {
        /// Confidence level α ∈ (0, 1).
        alpha: f64,
        /// Fixed penalty λ ≥ 0.
        lambda: f64,
        /// Noise support.
        support: Support,
    },
    /// Worst-case CVaR over the type-1 Wasserstein ball of radius ε (ground metric
    /// |·|) around the empirical distribution, λ optimised (Mohajerin Esfahani & Kuhn
    /// 2018). Unbounded support: `CVaR_emp + K r`; bounded:
    /// `min(c_hi, CVaR_emp + K r)` with `r = σ ε` the effective radius
    /// ([`RiskInput::radius_scale`](super::RiskInput::radius_scale)). `w_lo` never
    /// matters. With per-sample `h_m` the closed form is
    /// `min(CVaR(u), CVaR(c) + K r)`, the program restricted to λ ∈ {0, K}: an
    /// upper bound on the program, equal to it when the `h_m` coincide.
    WassersteinBall {
        /// Confidence level α ∈ (0, 1).
        alpha: f64,
        /// Radius ε ≥ 0 (on the noise ξ; multiplied by the radius scale σ).
        epsilon: f64,
        /// Noise support, or `None` for the whole line.
        support: Option<Support>,
    },
    /// Gaussian chance constraint `m + Φ⁻¹(α) s` (empirical mean and standard
    /// deviation): `VaR_α` exactly when `c` is Gaussian with those moments.
    /// See [`super::baselines`].
    Gaussian {
        /// Confidence level α ∈ (0, 1).
        alpha: f64,
    },
    /// Cantelli's distribution-free moment bound `m + sqrt(α/(1−α)) s`: with the
    /// law's own mean and variance, `ρ ≤ 0` gives `P(c > 0) ≤ 1 − α` for every law.
    Moment {
        /// Confidence level α ∈ (0, 1).
        alpha: f64,
    },
    /// The conformal / scenario quantile: the `⌈(N+1)α⌉`-th smallest sample,
    /// covering a new draw with probability ≥ α over the draw of the samples.
    Conformal {
        /// Coverage level α ∈ (0, 1).
        alpha: f64,
    },
    /// The sample VaR with a binomial confidence correction: the k-th smallest
    /// sample, k the least rank that bounds `VaR_α` from above with probability
    /// ≥ `1 − δ` over the draw of the samples.
    SampleVar {
        /// Level α ∈ (0, 1).
        alpha: f64,
        /// Allowed probability δ ∈ (0, 1) that the bound fails.
        delta: f64,
    },
}

impl Measure {
    /// Whether this is one of the field's baselines ([`super::baselines`]), which
    /// have closed forms only.
    pub fn is_baseline(&self) -> bool {
        matches!(
            self,
            Measure::Gaussian { .. }
                | Measure::Moment { .. }
                | Measure::Conformal { .. }
                | Measure::SampleVar { .. }
        )
    }

    pub(super) fn name(&self) -> &'static str {
        match self {
            Measure::Mean => "Mean",
            Measure::Worst => "Worst",
            Measure::Cvar { .. } => "Cvar",
            Measure::PaperCase2 { .. } => "PaperCase2",
            Measure::WassersteinPenalty { .. } => "WassersteinPenalty",
            Measure::WassersteinBall { .. } => "WassersteinBall",
            Measure::Gaussian { .. } => "Gaussian",
            Measure::Moment { .. } => "Moment",
            Measure::Conformal { .. } => "Conformal",
            Measure::SampleVar { .. } => "SampleVar",
        }
    }
    /// The same measure for data multiplied by `k > 0`: support and radius scale,
    /// α and λ do not.
    pub(super) fn scaled(&self, k: f64) -> Measure {
        let sup = |s: Support| Support {
            lo: s.lo * k,
            hi: s.hi * k,
        };
        match *self {
            Measure::PaperCase2 {
                alpha,
                lambda,
                support,
            } => Measure::PaperCase2 {
                alpha,
                lambda,
                support: sup(support),
            },
            Measure::WassersteinPenalty {
                alpha,
                lambda,
                support,
            } => Measure::WassersteinPenalty {
                alpha,
                lambda,
                support: sup(support),
            },
            Measure::WassersteinBall {
                alpha,
                epsilon,
                support,
            } => Measure::WassersteinBall {
                alpha,
                epsilon: epsilon * k,
                support: support.map(sup),
            },
            m => m,
        }
    }

    pub(super) fn support(&self) -> Option<Support> {
        match *self {
            Measure::PaperCase2 { support, .. } | Measure::WassersteinPenalty { support, .. } => {
                Some(support)
            }
            Measure::WassersteinBall { support, .. } => support,
            _ => None,
        }
    }
}
