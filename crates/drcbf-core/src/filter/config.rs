//! The filter's configuration, its validating builder and its errors.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::qp::QpSolver;
use crate::error::Rule;
use crate::noise::Noise;
use crate::risk::{self, Measure, RiskError};

/// Which filter.
///
/// Serde reads and writes the file and command-line spelling: it writes
/// [`FilterKind::as_str`] and reads every spelling [`FilterKind::parse`] takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum FilterKind {
    /// No filter: the nominal input, clamped to the box.
    #[serde(rename = "none", alias = "nominal")]
    None,
    /// Vanilla CBF on the nominal barrier (the paper's baseline).
    #[serde(rename = "cbf")]
    Cbf,
    /// The paper's Algorithm 1: barrier row on the risk `R(x)`.
    #[serde(rename = "dr-cbf")]
    DrCbf,
    /// CVaR over samples of the per-sample barrier condition (Long et al. 2022).
    #[serde(rename = "cvar-cbc")]
    CvarCbc,
    /// High-order DR-CBF, the paper's approximate method (risk of `ψ_m`).
    #[serde(rename = "ho-dr-cbf-approx", alias = "ho-dr-cbf-approximate")]
    HoDrCbfApprox,
    /// High-order DR-CBF, exact (`∇²R = Σ π_m ∇²h_m`).
    #[serde(rename = "ho-dr-cbf", alias = "ho-dr-cbf-exact")]
    HoDrCbfExact,
}

impl FilterKind {
    /// Parses the CLI spelling: `none`, `cbf`, `dr-cbf`, `cvar-cbc`, `ho-dr-cbf`
    /// (= exact), `ho-dr-cbf-exact`, `ho-dr-cbf-approx`.
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "none" | "nominal" => FilterKind::None,
            "cbf" => FilterKind::Cbf,
            "dr-cbf" => FilterKind::DrCbf,
            "cvar-cbc" => FilterKind::CvarCbc,
            "ho-dr-cbf" | "ho-dr-cbf-exact" => FilterKind::HoDrCbfExact,
            "ho-dr-cbf-approx" | "ho-dr-cbf-approximate" => FilterKind::HoDrCbfApprox,
            _ => return None,
        })
    }

    /// The CLI spelling.
    pub fn as_str(&self) -> &'static str {
        match self {
            FilterKind::None => "none",
            FilterKind::Cbf => "cbf",
            FilterKind::DrCbf => "dr-cbf",
            FilterKind::CvarCbc => "cvar-cbc",
            FilterKind::HoDrCbfApprox => "ho-dr-cbf-approx",
            FilterKind::HoDrCbfExact => "ho-dr-cbf",
        }
    }

    /// All spellings, for error messages.
    pub const NAMES: &'static str =
        "none, cbf, dr-cbf, cvar-cbc, ho-dr-cbf (exact), ho-dr-cbf-approx";
}

/// What the vanilla CBF sees of the noise.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CbfMeasurement {
    /// The noise-free barrier `h(x, 0)`.
    #[default]
    NoiseFree,
    /// One noisy measurement `h(x, w)` per step, `w` from the nominal model.
    OneSample,
}

/// How the controller's noise samples are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SampleRefresh {
    /// Fresh samples every control step.
    #[default]
    PerStep,
    /// One fixed sample set for the whole episode (the data-driven setting).
    PerEpisode,
}

/// Where the controller's noise samples come from (the episode loop supplies them
/// through [`SafetyFilter::step_with_samples`](super::SafetyFilter::step_with_samples) for all but `Nominal`).
///
/// Spelled `nominal`, `world`, `window`. `world` was spelled `true` before, which
/// TOML reads as a boolean when unquoted (`--set filter.samples=true`): both the
/// string `"true"` and the boolean `true` are still read as `world`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum SampleSource {
    /// The controller's nominal noise model (`controller_noise`): model mismatch
    /// when the world is shifted, the samples never see it.
    #[default]
    Nominal,
    /// N fresh draws from the world's law at each step: the paper's data-driven
    /// setting, the samples follow a shift at once.
    World,
    /// The last N noise values the robot observed, one per control step (the
    /// world's realised `w_t`). Warm-up: until N are observed the window is topped
    /// up with draws from the nominal model, so a shift reaches the samples at a
    /// rate of one per step, as real data does.
    Window,
}

impl SampleSource {
    /// The spelling in files: `nominal`, `world`, `window`.
    pub fn as_str(&self) -> &'static str {
        match self {
            SampleSource::Nominal => "nominal",
            SampleSource::World => "world",
            SampleSource::Window => "window",
        }
    }
}

impl<'de> Deserialize<'de> for SampleSource {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visitor;
        impl serde::de::Visitor<'_> for Visitor {
            type Value = SampleSource;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("`nominal`, `world` or `window`")
            }
            fn visit_str<E: serde::de::Error>(self, s: &str) -> Result<SampleSource, E> {
                match s {
                    "nominal" => Ok(SampleSource::Nominal),
                    "world" | "true" => Ok(SampleSource::World),
                    "window" => Ok(SampleSource::Window),
                    _ => Err(E::unknown_variant(s, &["nominal", "world", "window"])),
                }
            }
            fn visit_bool<E: serde::de::Error>(self, b: bool) -> Result<SampleSource, E> {
                if b {
                    Ok(SampleSource::World)
                } else {
                    Err(E::invalid_value(serde::de::Unexpected::Bool(b), &self))
                }
            }
        }
        d.deserialize_any(Visitor)
    }
}

/// The QP objective.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Objective {
    /// The paper's CLF-CBF QP: `min uᵀQu + q δ²` with the CLF row
    /// `∇V·(f + g u) + γ V ≤ δ`, `V = ½‖x − x_goal‖²` (full state, as in the paper).
    Clf {
        /// Goal state `x_goal`.
        goal: Vec<f64>,
        /// Diagonal of `Q`.
        q_u: Vec<f64>,
        /// Weight `q` of the CLF relaxation `δ²`.
        q_delta: f64,
        /// CLF rate `γ`.
        rate: f64,
    },
    /// Minimally invasive: `min ‖u − u_nom‖²` for a nominal input supplied each step.
    MinNorm,
}

/// Class-K gains of one obstacle: `κ₁` (first order) and `κ₂` (second order).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Gains {
    /// First-order gain κ₁ (`κ` of a first-order condition).
    pub k1: f64,
    /// Second-order gain κ₂ (only used at relative degree 2).
    pub k2: f64,
}

/// Configuration of a [`SafetyFilter`](super::SafetyFilter).
#[derive(Debug, Clone, PartialEq)]
pub struct FilterConfig {
    /// Which filter.
    pub kind: FilterKind,
    /// What the vanilla CBF sees.
    pub cbf_measurement: CbfMeasurement,
    /// Risk measure of the DR filters (and `α` of `cvar-cbc`).
    pub measure: Measure,
    /// Closed form or Clarabel program.
    pub path: risk::EvalPath,
    /// Number of noise samples `N_s` per step.
    pub n_samples: usize,
    /// Fresh samples per step or one set per episode.
    pub sampling: SampleRefresh,
    /// The controller's nominal noise model (what it samples), per noise dimension.
    pub noise: Noise,
    /// Gains per obstacle (one entry is broadcast to all).
    pub gains: Vec<Gains>,
    /// The QP objective.
    pub objective: Objective,
    /// Penalty on the barrier-row slacks of the relaxed QP.
    pub slack_penalty: f64,
    /// Update Clarabel's data in place instead of rebuilding each step.
    pub reuse_solver: bool,
    /// The QP solver tried first (the exact active-set method by default).
    pub qp_solver: QpSolver,
    /// Seed of the controller's sampling RNG.
    pub seed: u64,
}

impl Default for FilterConfig {
    fn default() -> Self {
        Self {
            kind: FilterKind::DrCbf,
            cbf_measurement: CbfMeasurement::NoiseFree,
            measure: Measure::Worst,
            path: risk::EvalPath::ClosedForm,
            n_samples: 100,
            sampling: SampleRefresh::PerStep,
            noise: Noise::default(),
            gains: vec![Gains { k1: 1.0, k2: 1.0 }],
            objective: Objective::MinNorm,
            slack_penalty: 1e4,
            reuse_solver: true,
            qp_solver: QpSolver::ActiveSet,
            seed: 0,
        }
    }
}

/// Errors of the filter.
#[derive(Debug, Error)]
pub enum FilterError {
    /// A configuration value outside its valid range.
    #[error("invalid filter setting `{name}` = {value}: {reason}")]
    InvalidConfig {
        /// Setting name.
        name: &'static str,
        /// The offending value.
        value: String,
        /// Why.
        reason: String,
    },
    /// The state handed to the filter has a non-finite entry.
    #[error("non-finite state: x[{index}] = {value}")]
    NonFiniteState {
        /// Index.
        index: usize,
        /// Value.
        value: f64,
    },
    /// The model's input bounds at the state are empty (`lo > hi`) or not numbers
    /// ([`ControlAffine::input_bounds_at`](crate::dynamics::ControlAffine::input_bounds_at)).
    #[error("the model's input bounds at the state are empty: u[{index}] ∈ [{lo}, {hi}]")]
    EmptyInputBounds {
        /// Input index.
        index: usize,
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
    /// A parameter vector handed to
    /// [`SafetyFilter::set_parameters`](super::SafetyFilter::set_parameters) has a
    /// bad length or a value outside its domain.
    #[error("filter parameter {index} (`{name}`) = {value}: {reason}")]
    InvalidParameter {
        /// Index into θ (the length, for a bad length).
        index: usize,
        /// Its name ([`SafetyFilter::parameter_names`](super::SafetyFilter::parameter_names)).
        name: String,
        /// The offending value.
        value: f64,
        /// Why.
        reason: String,
    },
    /// The sensitivity of the last step cannot be computed (no step yet, or a
    /// singular KKT system; `docs/derivatives.md`).
    #[error("sensitivity: {0}")]
    Sensitivity(String),
    /// The caller's sampler failed.
    #[error("sampler: {0}")]
    Sampler(#[from] super::sampler::SamplerError),
    /// The risk layer failed (bad input or solver failure).
    #[error("risk layer, obstacle `{obstacle}`: {source}")]
    Risk {
        /// Obstacle name.
        obstacle: String,
        /// Cause.
        #[source]
        source: RiskError,
    },
}

pub(super) fn invalid(
    name: &'static str,
    value: impl std::fmt::Display,
    reason: impl Into<String>,
) -> FilterError {
    FilterError::InvalidConfig {
        name,
        value: value.to_string(),
        reason: reason.into(),
    }
}

/// `v` (shown as `shown`) against `rule`, named `name`.
fn check(
    name: &'static str,
    rule: Rule,
    v: f64,
    shown: impl std::fmt::Display,
) -> Result<(), FilterError> {
    rule.check(v).map_err(|reason| invalid(name, shown, reason))
}

/// `α` of the `cvar-cbc` rows: the measure must be `cvar` (Long et al.'s CVaR of
/// the barrier condition) or `wasserstein-ball` (its distributionally robust
/// variant); [`FilterConfig::validate`] rejects the others, so α is never defaulted.
pub(super) fn cbc_alpha(m: &Measure) -> Option<f64> {
    match *m {
        Measure::Cvar { alpha } | Measure::WassersteinBall { alpha, .. } => Some(alpha),
        _ => None,
    }
}

/// The noise support of a measure, if it has one.
pub(super) fn support_of(m: &Measure) -> Option<(f64, f64)> {
    match m {
        Measure::PaperCase2 { support, .. } | Measure::WassersteinPenalty { support, .. } => {
            Some((support.lo, support.hi))
        }
        Measure::WassersteinBall { support, .. } => support.as_ref().map(|s| (s.lo, s.hi)),
        _ => None,
    }
}

impl FilterConfig {
    /// A builder starting from [`FilterConfig::default`]; [`FilterConfigBuilder::build`]
    /// validates.
    pub fn builder() -> FilterConfigBuilder {
        FilterConfigBuilder {
            cfg: FilterConfig::default(),
        }
    }

    /// The range of `n_samples` (a scenario's `filter.n_samples`).
    pub const N_SAMPLES_RULE: Rule = Rule::AtLeast(1.0);
    /// The range of each class-K gain κ (a scenario's `filter.gains`).
    pub const GAIN_RULE: Rule = Rule::Positive;
    /// The message of an empty gain list (a scenario's `filter.gains = []` too).
    pub const GAINS_NEEDED: &'static str = "give one pair for all obstacles or one per obstacle";
    /// The range of the slack penalty (a scenario's `filter.slack_penalty`).
    pub const SLACK_PENALTY_RULE: Rule = Rule::Positive;
    /// The range of each entry of the CLF objective's `q_u` (a scenario's `qp.q_u`).
    pub const Q_U_RULE: Rule = Rule::Positive;
    /// The range of the CLF objective's `q_delta` (a scenario's `qp.q_delta`).
    pub const Q_DELTA_RULE: Rule = Rule::Positive;
    /// The range of the CLF rate (a scenario's `qp.clf_rate`).
    pub const CLF_RATE_RULE: Rule = Rule::Positive;

    /// Checks every setting that does not depend on the model or the barriers
    /// (those are checked by [`super::SafetyFilter::new`]): the error names the
    /// setting and its value.
    pub fn validate(&self) -> Result<(), FilterError> {
        // The settings a scenario also carries are checked by the rules its key
        // table declares for them (these constants), so both say the same.
        check(
            "n_samples",
            Self::N_SAMPLES_RULE,
            self.n_samples as f64,
            self.n_samples,
        )?;
        self.noise
            .validate()
            .map_err(|e| invalid("noise", format!("{:?}", self.noise), e.to_string()))?;
        if self.kind == FilterKind::CvarCbc && cbc_alpha(&self.measure).is_none() {
            return Err(invalid(
                "measure",
                format!("{:?}", self.measure),
                "cvar-cbc is the CVaR_α of the barrier condition: use measure = cvar (α), or wasserstein-ball (α, ε) for its distributionally robust variant",
            ));
        }
        if self.measure.is_baseline() && self.path == risk::EvalPath::Program {
            return Err(invalid(
                "path",
                "program",
                "the baselines (gaussian, moment, conformal, sample-var) have no convex program: use path = closed-form",
            ));
        }
        if let Some(needed) = risk::baselines::min_samples(&self.measure) {
            if self.n_samples < needed {
                return Err(invalid(
                    "n_samples",
                    self.n_samples,
                    match self.measure {
                        Measure::SampleVar { alpha, delta } => format!(
                            "sample-var at α = {alpha}, δ = {delta} needs N ≥ {needed} (α^N ≤ δ): no order statistic of fewer samples bounds the VaR with probability 1 − δ"
                        ),
                        Measure::Conformal { alpha } => format!(
                            "conformal at α = {alpha} needs N ≥ {needed} (⌈(N + 1)α⌉ ≤ N): no order statistic of fewer samples covers with probability α"
                        ),
                        _ => format!("needs N ≥ {needed}"),
                    },
                ));
            }
        }
        check(
            "slack_penalty",
            Self::SLACK_PENALTY_RULE,
            self.slack_penalty,
            self.slack_penalty,
        )?;
        if self.gains.is_empty() {
            return Err(invalid("gains", 0, Self::GAINS_NEEDED));
        }
        for g in &self.gains {
            if let Err((_, reason)) = Self::GAIN_RULE.check_each(&[g.k1, g.k2]) {
                return Err(invalid("gains", format!("{g:?}"), reason));
            }
        }
        if let Objective::Clf {
            q_u, q_delta, rate, ..
        } = &self.objective
        {
            if let Err((v, reason)) = Self::Q_U_RULE.check_each(q_u) {
                return Err(invalid("q_u", v, reason));
            }
            check("q_delta", Self::Q_DELTA_RULE, *q_delta, q_delta)?;
            check("clf_rate", Self::CLF_RATE_RULE, *rate, rate)?;
        }
        Ok(())
    }
}

/// Builds a [`FilterConfig`] field by field; [`build`](Self::build) validates.
#[derive(Debug, Clone)]
pub struct FilterConfigBuilder {
    cfg: FilterConfig,
}

macro_rules! setters {
    ($($(#[$doc:meta])* $name:ident: $ty:ty;)*) => {
        impl FilterConfigBuilder {
            $(
                $(#[$doc])*
                pub fn $name(mut self, v: $ty) -> Self {
                    self.cfg.$name = v;
                    self
                }
            )*
        }
    };
}

setters! {
    /// Which filter.
    kind: FilterKind;
    /// What the vanilla CBF sees.
    cbf_measurement: CbfMeasurement;
    /// The risk measure.
    measure: Measure;
    /// Closed form or Clarabel program.
    path: risk::EvalPath;
    /// Samples per step.
    n_samples: usize;
    /// Fresh samples per step or one set per episode.
    sampling: SampleRefresh;
    /// The controller's own noise model.
    noise: Noise;
    /// Class-K gains (one pair for all obstacles, or one per obstacle).
    gains: Vec<Gains>;
    /// The QP objective.
    objective: Objective;
    /// Penalty on the relaxed QP's slacks.
    slack_penalty: f64;
    /// Update Clarabel in place.
    reuse_solver: bool;
    /// The QP solver tried first.
    qp_solver: QpSolver;
    /// Seed of the filter's own sampling RNG.
    seed: u64;
}

impl FilterConfigBuilder {
    /// The validated configuration.
    pub fn build(self) -> Result<FilterConfig, FilterError> {
        self.cfg.validate()?;
        Ok(self.cfg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builder_validates_and_names_the_bad_value() {
        let cfg = FilterConfig::builder()
            .kind(FilterKind::CvarCbc)
            .measure(Measure::Cvar { alpha: 0.9 })
            .n_samples(20)
            .build()
            .unwrap();
        assert_eq!((cfg.kind, cfg.n_samples), (FilterKind::CvarCbc, 20));
        let e = FilterConfig::builder().n_samples(0).build().unwrap_err();
        assert!(e.to_string().contains("`n_samples` = 0"), "{e}");
        let e = FilterConfig::builder()
            .slack_penalty(f64::NAN)
            .build()
            .unwrap_err();
        assert!(e.to_string().contains("`slack_penalty` = NaN"), "{e}");
        let e = FilterConfig::builder()
            .gains(vec![Gains { k1: 1.0, k2: -2.0 }])
            .build()
            .unwrap_err();
        assert!(e.to_string().contains("k2: -2.0"), "{e}");
        // cvar-cbc needs α from its measure.
        let e = FilterConfig::builder()
            .kind(FilterKind::CvarCbc)
            .measure(Measure::Worst)
            .build()
            .unwrap_err();
        assert!(e.to_string().contains("`measure` = Worst"), "{e}");
        let e = FilterConfig::builder()
            .objective(Objective::Clf {
                goal: vec![0.0; 3],
                q_u: vec![1.0, 0.0, 1.0],
                q_delta: 1.0,
                rate: 1.0,
            })
            .build()
            .unwrap_err();
        assert!(e.to_string().contains("`q_u` = 0"), "{e}");
    }

    #[test]
    fn serde_spelling_is_the_cli_spelling() {
        use FilterKind::*;
        // A new variant must be added here (the match fails to compile otherwise).
        let all = [None, Cbf, DrCbf, CvarCbc, HoDrCbfApprox, HoDrCbfExact];
        for k in all {
            match k {
                None | Cbf | DrCbf | CvarCbc | HoDrCbfApprox | HoDrCbfExact => {}
            }
            let json = serde_json::to_string(&k).unwrap();
            assert_eq!(json, format!("\"{}\"", k.as_str()), "{k:?}");
            assert_eq!(serde_json::from_str::<FilterKind>(&json).unwrap(), k);
            assert_eq!(FilterKind::parse(k.as_str()), Some(k));
        }
        // Every spelling `parse` takes, aliases included, reads the same via serde.
        let spellings = [
            ("none", None),
            ("nominal", None),
            ("cbf", Cbf),
            ("dr-cbf", DrCbf),
            ("cvar-cbc", CvarCbc),
            ("ho-dr-cbf", HoDrCbfExact),
            ("ho-dr-cbf-exact", HoDrCbfExact),
            ("ho-dr-cbf-approx", HoDrCbfApprox),
            ("ho-dr-cbf-approximate", HoDrCbfApprox),
        ];
        for (s, k) in spellings {
            assert_eq!(FilterKind::parse(s), Some(k), "{s}");
            let got: FilterKind = serde_json::from_str(&format!("\"{s}\"")).unwrap();
            assert_eq!(got, k, "{s}");
        }
        for bad in ["ho-dr-cbf-exact ", "DR-CBF", "drcbf", ""] {
            assert_eq!(FilterKind::parse(bad), Option::None, "{bad}");
            let e = serde_json::from_str::<FilterKind>(&format!("\"{bad}\"")).unwrap_err();
            assert!(e.to_string().contains(&format!("`{bad}`")), "{e}");
        }
    }
}
