//! The risk measure names scenario files, batch records and the CLI use, and
//! building a [`Measure`] from one.

use serde::{Deserialize, Serialize};

use super::{self as risk, Measure};

/// The default δ of `sample-var`: the bound on the true VaR fails on at most 5 %
/// of sample draws.
pub const DEFAULT_DELTA: f64 = 0.05;

/// Risk measure name as scenario files, batch records and the CLI spell it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MeasureName {
    /// Mean.
    Mean,
    /// Sample maximum (the paper's "case 1").
    Worst,
    /// Empirical CVaR.
    Cvar,
    /// The paper's case-2 LP as written (degenerate).
    PaperCase2,
    /// Penalised Wasserstein form, fixed λ.
    WassersteinPenalty,
    /// Exact Wasserstein-ball worst-case CVaR.
    WassersteinBall,
    /// Gaussian chance constraint, `mean + Φ⁻¹(α)·std` of the samples.
    Gaussian,
    /// Cantelli's moment bound, `mean + sqrt(α/(1−α))·std` (`cantelli` too).
    #[serde(alias = "cantelli")]
    Moment,
    /// The conformal / scenario quantile, the `⌈(N+1)α⌉`-th smallest sample.
    Conformal,
    /// The sample VaR with a binomial (1 − δ) confidence correction.
    SampleVar,
}

impl std::str::FromStr for MeasureName {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::parse(s).ok_or_else(|| format!("unknown measure `{s}`"))
    }
}

impl MeasureName {
    /// Every measure, in the order the command line lists them.
    pub const ALL: [MeasureName; 10] = [
        Self::Mean,
        Self::Worst,
        Self::Cvar,
        Self::PaperCase2,
        Self::WassersteinPenalty,
        Self::WassersteinBall,
        Self::Gaussian,
        Self::Moment,
        Self::Conformal,
        Self::SampleVar,
    ];

    /// Whether this is one of the field's baselines (closed forms only, each with
    /// its own premise: `crate::metrics::baselines`).
    pub fn is_baseline(self) -> bool {
        matches!(
            self,
            Self::Gaussian | Self::Moment | Self::Conformal | Self::SampleVar
        )
    }

    /// The first parameter this measure does not read that is out of the range it
    /// would have if read, as `(name, value, range)` (`support` as its width):
    /// a mistake either way, so callers refuse it (`--measure mean --alpha 1.5`).
    /// The parameters it reads are checked by the risk layer.
    pub fn unused_out_of_range(
        self,
        alpha: f64,
        lambda: f64,
        epsilon: f64,
        delta: f64,
        support: Option<[f64; 2]>,
    ) -> Option<(&'static str, f64, &'static str)> {
        use crate::risk::MAX_MAGNITUDE;
        let penalised = matches!(self, Self::PaperCase2 | Self::WassersteinPenalty);
        let in_range = |v: f64| (0.0..=MAX_MAGNITUDE).contains(&v);
        if matches!(self, Self::Mean | Self::Worst) && !(alpha > 0.0 && alpha < 1.0) {
            return Some(("alpha", alpha, "(0, 1)"));
        }
        if !penalised && !in_range(lambda) {
            return Some(("lambda", lambda, "[0, 1e150]"));
        }
        if self != Self::WassersteinBall && !in_range(epsilon) {
            return Some(("epsilon", epsilon, "[0, 1e150]"));
        }
        if self != Self::SampleVar && !(delta > 0.0 && delta < 1.0) {
            return Some(("delta", delta, "(0, 1)"));
        }
        if let (Some([lo, hi]), true) = (
            support,
            matches!(self, Self::Mean | Self::Worst | Self::Cvar) || self.is_baseline(),
        ) {
            let ok = |x: f64| x.abs() <= MAX_MAGNITUDE;
            if !(ok(lo) && ok(hi) && lo <= hi) {
                return Some(("support", hi - lo, "finite with lo ≤ hi, within ±1e150"));
            }
        }
        None
    }

    /// Parses the CLI spelling.
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "mean" => Self::Mean,
            "worst" => Self::Worst,
            "cvar" => Self::Cvar,
            "paper-case2" => Self::PaperCase2,
            "wasserstein-penalty" => Self::WassersteinPenalty,
            "wasserstein-ball" => Self::WassersteinBall,
            "gaussian" => Self::Gaussian,
            "moment" | "cantelli" => Self::Moment,
            "conformal" => Self::Conformal,
            "sample-var" => Self::SampleVar,
            _ => return None,
        })
    }

    /// The spelling.
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::Mean => "mean",
            Self::Worst => "worst",
            Self::Cvar => "cvar",
            Self::PaperCase2 => "paper-case2",
            Self::WassersteinPenalty => "wasserstein-penalty",
            Self::WassersteinBall => "wasserstein-ball",
            Self::Gaussian => "gaussian",
            Self::Moment => "moment",
            Self::Conformal => "conformal",
            Self::SampleVar => "sample-var",
        }
    }

    /// Builds the measure; `support` is required by the penalty and case-2 forms,
    /// `delta` read by `sample-var` only.
    pub fn build(
        &self,
        alpha: f64,
        lambda: f64,
        epsilon: f64,
        delta: f64,
        support: Option<[f64; 2]>,
    ) -> Result<Measure, String> {
        let sup = support.map(|[lo, hi]| risk::Support { lo, hi });
        let need = |s: Option<risk::Support>| {
            s.ok_or_else(|| format!("measure {} needs a support [lo, hi]", self.as_str()))
        };
        Ok(match self {
            Self::Mean => Measure::Mean,
            Self::Worst => Measure::Worst,
            Self::Cvar => Measure::Cvar { alpha },
            Self::PaperCase2 => Measure::PaperCase2 {
                alpha,
                lambda,
                support: need(sup)?,
            },
            Self::WassersteinPenalty => Measure::WassersteinPenalty {
                alpha,
                lambda,
                support: need(sup)?,
            },
            Self::WassersteinBall => Measure::WassersteinBall {
                alpha,
                epsilon,
                support: sup,
            },
            Self::Gaussian => Measure::Gaussian { alpha },
            Self::Moment => Measure::Moment { alpha },
            Self::Conformal => Measure::Conformal { alpha },
            Self::SampleVar => Measure::SampleVar { alpha, delta },
        })
    }
}
