//! The risk measure names scenario files, batch records and the CLI use, and
//! building a [`Measure`] from one.

use serde::{Deserialize, Serialize};

use crate::risk::{self, Measure};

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
}

impl std::str::FromStr for MeasureName {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::parse(s).ok_or_else(|| format!("unknown measure `{s}`"))
    }
}

impl MeasureName {
    /// Every measure, in the order the command line lists them.
    pub const ALL: [MeasureName; 6] = [
        Self::Mean,
        Self::Worst,
        Self::Cvar,
        Self::PaperCase2,
        Self::WassersteinPenalty,
        Self::WassersteinBall,
    ];

    /// The first parameter this measure does not read that is out of the range it
    /// would have if read, as `(name, value, range)` (`support` as its width):
    /// a mistake either way, so callers refuse it (`--measure mean --alpha 1.5`).
    /// The parameters it reads are checked by the risk layer.
    pub fn unused_out_of_range(
        self,
        alpha: f64,
        lambda: f64,
        epsilon: f64,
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
        if let (Some([lo, hi]), true) = (
            support,
            matches!(self, Self::Mean | Self::Worst | Self::Cvar),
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
        }
    }

    /// Builds the measure; `support` is required by the penalty and case-2 forms.
    pub fn build(
        &self,
        alpha: f64,
        lambda: f64,
        epsilon: f64,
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
        })
    }
}
