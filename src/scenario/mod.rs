//! Scenarios as TOML: what runs, in which world, with which filter.
//!
//! The built-ins `dubins` and `quadcopter` reproduce the paper (Sec. IV.A and
//! IV.B); `quadcopter-path` (the quadcopter with a path-following nominal) and
//! `diffdrive` (a wheeled robot) go beyond it. All are embedded in the binary. A
//! user file is read with
//! [`Scenario::from_toml_str`]; `--set key=value` overrides any dotted key
//! ([`apply_override`]) before validation. Unknown keys are errors.

mod mismatch;

pub use mismatch::Mismatch;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::barrier::BarrierSpec;
use crate::control::{CircularReference, PathFollowingSpec, TrackerGains};
use crate::filter::{CbfMeasurement, FilterKind, Gains, QpSolver, SampleSource, Sampling};
use crate::noise::Noise;
use crate::risk::{self, Measure};

/// The built-in scenarios: `(name, TOML text)`.
pub const BUILTINS: &[(&str, &str)] = &[
    ("dubins", include_str!("../../scenarios/dubins.toml")),
    (
        "quadcopter",
        include_str!("../../scenarios/quadcopter.toml"),
    ),
    ("diffdrive", include_str!("../../scenarios/diffdrive.toml")),
    (
        "quadcopter-path",
        include_str!("../../scenarios/quadcopter-path.toml"),
    ),
];

/// The built-in MJCF models: `(name, XML text)` for `model = "builtin:<name>"`.
pub const BUILTIN_MODELS: &[(&str, &str)] = &[
    ("unicycle", include_str!("../../models/unicycle.xml")),
    (
        "planar_quadcopter",
        include_str!("../../models/planar_quadcopter.xml"),
    ),
    ("diffdrive", include_str!("../../models/diffdrive.xml")),
];

/// Errors reading a scenario.
#[derive(Debug, Error)]
pub enum ScenarioError {
    /// Not a built-in and not a file.
    #[error(
        "unknown scenario `{0}` (built-ins: dubins, quadcopter, quadcopter-path, diffdrive; or give --config FILE)"
    )]
    Unknown(String),
    /// The TOML does not parse or does not match the schema (message carries the line).
    #[error("{source_name}: {message}")]
    Toml {
        /// File or built-in name.
        source_name: String,
        /// The parser's message, with line and column.
        message: String,
    },
    /// An override is not `key=value` or names no key.
    #[error("bad --set `{0}`: {1}")]
    Override(String, String),
    /// A value outside its range.
    #[error("scenario `{scenario}`: `{key}` = {value}: {reason}")]
    Invalid {
        /// Scenario name.
        scenario: String,
        /// Dotted key.
        key: String,
        /// Value.
        value: String,
        /// Why.
        reason: String,
    },
    /// A file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// Path.
        path: String,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
}

/// Which robot: the scenario's `robot` key, and the kind of MuJoCo model the
/// simulation loads for it (`crate::sim` adds what each model must hold).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Robot {
    /// Dubins car / unicycle, state (x, y, θ).
    Unicycle,
    /// Planar quadcopter, state (x, y, θ, ẋ, ẏ, θ̇).
    PlanarQuadcopter,
    /// Wheeled differential-drive robot (`diff-drive`), look-ahead state (q_x, q_y, θ),
    /// input (v, ω).
    DiffDrive,
}

/// Goal of a go-to-goal scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalSpec {
    /// Goal state `r_f`.
    pub state: Vec<f64>,
    /// The episode succeeds when the position is within this distance \[m\].
    pub tolerance_m: f64,
}

/// A wind gust: a force (and torque) on the robot body over a time window.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gust {
    /// Start \[s\].
    pub start_secs: f64,
    /// Duration \[s\].
    pub duration_secs: f64,
    /// Force in the plane `(f_x, f_y)` \[N\].
    pub force: [f64; 2],
    /// Torque about the plane normal [N m].
    #[serde(default)]
    pub torque: f64,
}

/// Risk measure name as scenario files, batch records and the CLI spell it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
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

impl MeasureName {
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

/// Filter settings of a scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FilterSpec {
    /// Filter kind (`cbf`, `dr-cbf`, `cvar-cbc`, `ho-dr-cbf`, `ho-dr-cbf-approx`, `none`).
    pub kind: FilterKind,
    /// What the vanilla CBF sees.
    #[serde(default)]
    pub cbf_measurement: CbfMeasurement,
    /// Risk measure.
    pub measure: MeasureName,
    /// CVaR level α.
    #[serde(default = "default_alpha")]
    pub alpha: f64,
    /// Penalty λ of the penalised Wasserstein form.
    #[serde(default = "default_lambda")]
    pub lambda: f64,
    /// Wasserstein radius ε: a number, or `{ confidence = 1 − β }` to take the DKW
    /// radius `D·sqrt(ln(2/β)/(2N))` of the declared support's width D and N.
    #[serde(default)]
    pub epsilon: Epsilon,
    /// Noise support `[lo, hi]` (optional for the ball).
    #[serde(default)]
    pub support: Option<[f64; 2]>,
    /// Closed form or program.
    #[serde(default)]
    pub path: risk::Path,
    /// Samples per step.
    pub n_samples: usize,
    /// Sampling mode.
    #[serde(default)]
    pub sampling: Sampling,
    /// Where the samples come from: `nominal` (the controller's model), `true`
    /// (fresh draws from the world's law each step) or `window` (the last N
    /// observed noise values).
    #[serde(default)]
    pub samples: SampleSource,
    /// `(κ₁, κ₂)` per obstacle (one pair broadcasts).
    pub gains: Vec<[f64; 2]>,
    /// Penalty of the relaxed QP's slacks.
    #[serde(default = "default_slack_penalty")]
    pub slack_penalty: f64,
    /// Update Clarabel in place.
    #[serde(default = "default_true")]
    pub reuse_solver: bool,
    /// QP solver tried first: `active-set` (exact, for strictly convex QPs; Clarabel
    /// for the rest) or `clarabel` (every QP).
    #[serde(default)]
    pub qp_solver: QpSolver,
}

/// Whether the world's realised noise `w_t` becomes MuJoCo geometry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Realize {
    /// The noise lives in the metrics only (P_true); obstacles are their nominal
    /// geometry.
    #[default]
    Off,
    /// A fresh `w_t` from the world's law every control step: the obstacle's true
    /// extent `{h(x, w_t) > 0}` is a non-colliding twin geom, and physical
    /// violations are MuJoCo distance queries against it.
    PerStep,
    /// One `w` per episode, drawn at the start.
    PerEpisode,
}

/// The `[world]` table of a scenario.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldSpec {
    /// `off` (default), `per-step` or `per-episode`.
    #[serde(default)]
    pub realize: Realize,
}

/// The Wasserstein radius as a scenario gives it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged, deny_unknown_fields)]
pub enum Epsilon {
    /// ε itself.
    Value(f64),
    /// ε from N and the support's width at confidence `1 − β`
    /// ([`crate::premise::dkw_epsilon`]): covers any law on the support with that
    /// probability.
    Confidence {
        /// `1 − β` ∈ (0, 1).
        confidence: f64,
    },
}

impl Default for Epsilon {
    fn default() -> Self {
        Epsilon::Value(0.0)
    }
}

impl std::fmt::Display for Epsilon {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Epsilon::Value(v) => write!(f, "{v}"),
            Epsilon::Confidence { confidence } => write!(f, "{{ confidence = {confidence} }}"),
        }
    }
}

impl FilterSpec {
    /// The radius ε the filter uses: the value, or the DKW radius for the declared
    /// support and `n_samples` (NaN when a confidence is given without a support).
    pub fn epsilon_value(&self) -> f64 {
        match self.epsilon {
            Epsilon::Value(v) => v,
            Epsilon::Confidence { confidence } => match self.support {
                Some([lo, hi]) => {
                    crate::premise::dkw_epsilon(hi - lo, self.n_samples, 1.0 - confidence)
                }
                None => f64::NAN,
            },
        }
    }
}

fn default_alpha() -> f64 {
    0.95
}
fn default_lambda() -> f64 {
    1.0
}
fn default_slack_penalty() -> f64 {
    1e4
}
fn default_true() -> bool {
    true
}

/// QP settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QpSpec {
    /// `clf` (the paper's) or `min-norm` (around the nominal tracker).
    pub objective: QpObjective,
    /// Diagonal of Q (CLF).
    #[serde(default)]
    pub q_u: Vec<f64>,
    /// Weight of δ² (CLF).
    #[serde(default = "default_q_delta")]
    pub q_delta: f64,
    /// CLF rate γ.
    #[serde(default = "default_rate")]
    pub clf_rate: f64,
}

/// The QP objective a scenario names (its weights are the other [`QpSpec`] keys).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum QpObjective {
    /// The paper's CLF objective toward the goal, `‖u‖²_Q + q_δ δ²` with the CLF row.
    Clf,
    /// The least change `‖u − u_nom‖²` of the nominal controller's input.
    MinNorm,
}

fn default_q_delta() -> f64 {
    10.0
}
fn default_rate() -> f64 {
    1.0
}

/// A scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name.
    pub name: String,
    /// Robot.
    pub robot: Robot,
    /// MJCF path, or `builtin:<name>`.
    pub model: String,
    /// Initial controller state.
    pub initial_state: Vec<f64>,
    /// Episode length \[s\].
    pub duration_secs: f64,
    /// Control period \[s\].
    pub control_dt_secs: f64,
    /// Seed of everything random in the episode.
    pub seed: u64,
    /// Goal (go-to-goal scenarios).
    #[serde(default)]
    pub goal: Option<GoalSpec>,
    /// Reference (tracking scenarios).
    #[serde(default)]
    pub reference: Option<CircularReference>,
    /// Tracker gains (quadcopter).
    #[serde(default)]
    pub tracker: Option<TrackerGains>,
    /// The quadcopter's nominal follows the reference circle by a progress variable
    /// (not by time) and a stuck detector runs (see [`PathFollowingSpec`]).
    #[serde(default)]
    pub path_following: Option<PathFollowingSpec>,
    /// Obstacles.
    pub obstacles: Vec<BarrierSpec>,
    /// What the controller samples.
    pub controller_noise: Noise,
    /// What the world does.
    pub true_noise: Noise,
    /// When the world switches from the controller's nominal law to `true_noise`
    /// \[s\]; 0 (the default) means from the start.
    #[serde(default)]
    pub shift_start_secs: f64,
    /// How the world's noise becomes physical.
    #[serde(default)]
    pub world: WorldSpec,
    /// How the simulated robot differs from the controller's model (default: not).
    #[serde(default)]
    pub mismatch: Mismatch,
    /// Filter.
    pub filter: FilterSpec,
    /// QP.
    pub qp: QpSpec,
    /// Wind gusts.
    #[serde(default)]
    pub gusts: Vec<Gust>,
    /// Half-widths of a uniform, seeded perturbation of the initial state (one per
    /// state entry, or empty for none): Monte-Carlo batches vary the start with it.
    #[serde(default)]
    pub initial_jitter: Vec<f64>,
    /// Size caps checked before any work (see [`Limits`]).
    #[serde(default)]
    pub limits: Limits,
}

/// Size caps of one episode, checked by [`Scenario::validate`] before anything is
/// allocated: an episode keeps a few hundred bytes per control step (trajectory,
/// latencies, premise log) and the filter draws `n_samples` per step, so a typo such
/// as `duration_secs = 1e9` would otherwise ask for hundreds of gigabytes. Raise a
/// cap in the scenario (`--set limits.max_steps=5000000`) to go past it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    /// Most control steps of an episode (`duration_secs / control_dt_secs`).
    #[serde(default = "default_max_steps")]
    pub max_steps: u64,
    /// Most samples per step (`filter.n_samples`).
    #[serde(default = "default_max_samples")]
    pub max_samples: u64,
}

/// 10⁶ control steps: 1 000 times the built-in episodes, about 1 GB of records.
pub const DEFAULT_MAX_STEPS: u64 = 1_000_000;
/// 10⁶ samples per step: 1 000 times the built-ins.
pub const DEFAULT_MAX_SAMPLES: u64 = 1_000_000;
/// Bytes an episode keeps per control step (an estimate for the limit's message).
const BYTES_PER_STEP: u64 = 1_000;

fn default_max_steps() -> u64 {
    DEFAULT_MAX_STEPS
}
fn default_max_samples() -> u64 {
    DEFAULT_MAX_SAMPLES
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_steps: DEFAULT_MAX_STEPS,
            max_samples: DEFAULT_MAX_SAMPLES,
        }
    }
}

/// Sets `key` (dotted, e.g. `filter.alpha`) in a TOML table to `value`, parsed as a
/// TOML value when it parses (numbers, booleans, arrays), else as a string.
pub fn apply_override(table: &mut toml::Table, assignment: &str) -> Result<(), ScenarioError> {
    let bad = |why: &str| ScenarioError::Override(assignment.to_owned(), why.to_owned());
    let (key, raw) = assignment
        .split_once('=')
        .ok_or_else(|| bad("expected key=value"))?;
    let key = key.trim();
    let raw = raw.trim();
    let value: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(raw.to_owned())),
        Err(_) => toml::Value::String(raw.to_owned()),
    };
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(bad("empty key"));
    }
    let mut cur = table;
    for (i, p) in parts.iter().enumerate() {
        if i + 1 == parts.len() {
            cur.insert((*p).to_owned(), value);
            return Ok(());
        }
        let entry = cur
            .entry((*p).to_owned())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        cur = match entry {
            toml::Value::Table(t) => t,
            _ => return Err(bad(&format!("`{p}` is not a table"))),
        };
    }
    Err(bad("empty key"))
}

impl Scenario {
    /// A built-in by name.
    pub fn builtin(name: &str, overrides: &[String]) -> Result<Self, ScenarioError> {
        let text = BUILTINS
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, t)| *t)
            .ok_or_else(|| ScenarioError::Unknown(name.to_owned()))?;
        Self::from_toml_str(text, name, overrides)
    }

    /// Reads a scenario file.
    pub fn from_file(path: &std::path::Path, overrides: &[String]) -> Result<Self, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml_str(&text, &path.display().to_string(), overrides)
    }

    /// Parses TOML text, applies overrides, validates.
    pub fn from_toml_str(
        text: &str,
        source_name: &str,
        overrides: &[String],
    ) -> Result<Self, ScenarioError> {
        let toml_err = |e: toml::de::Error| ScenarioError::Toml {
            source_name: source_name.to_owned(),
            message: e.to_string().trim().replace('\n', " "),
        };
        let mut table: toml::Table = toml::from_str(text).map_err(toml_err)?;
        for o in overrides {
            apply_override(&mut table, o)?;
        }
        let s: Scenario = toml::Value::Table(table).try_into().map_err(toml_err)?;
        s.validate()?;
        Ok(s)
    }

    fn invalid(&self, key: &str, value: impl std::fmt::Debug, reason: &str) -> ScenarioError {
        ScenarioError::Invalid {
            scenario: self.name.clone(),
            key: key.to_owned(),
            value: format!("{value:?}"),
            reason: reason.to_owned(),
        }
    }

    /// Checks ranges and consistency.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        let n = match self.robot {
            Robot::Unicycle | Robot::DiffDrive => 3,
            Robot::PlanarQuadcopter => 6,
        };
        if self.initial_state.len() != n || self.initial_state.iter().any(|v| !v.is_finite()) {
            return Err(self.invalid(
                "initial_state",
                &self.initial_state,
                &format!("needs {n} finite entries"),
            ));
        }
        if !(self.duration_secs.is_finite() && self.duration_secs > 0.0) {
            return Err(self.invalid("duration_secs", self.duration_secs, "must be > 0"));
        }
        if !(self.shift_start_secs.is_finite() && self.shift_start_secs >= 0.0) {
            return Err(self.invalid(
                "shift_start_secs",
                self.shift_start_secs,
                "must be finite and ≥ 0",
            ));
        }
        if !(self.control_dt_secs.is_finite()
            && self.control_dt_secs > 0.0
            && self.control_dt_secs <= self.duration_secs)
        {
            return Err(self.invalid(
                "control_dt_secs",
                self.control_dt_secs,
                "must be > 0 and ≤ duration_secs",
            ));
        }
        let steps = self.duration_secs / self.control_dt_secs;
        if steps.round() > self.limits.max_steps as f64 {
            return Err(self.invalid(
                "duration_secs",
                self.duration_secs,
                &format!(
                    "{steps:.3e} control steps at control_dt_secs = {} exceed limits.max_steps = {} (about {} MB of episode records); raise limits.max_steps to allow it",
                    self.control_dt_secs,
                    self.limits.max_steps,
                    self.limits.max_steps.saturating_mul(BYTES_PER_STEP) / 1_000_000
                ),
            ));
        }
        if self.filter.n_samples as u64 > self.limits.max_samples {
            return Err(self.invalid(
                "filter.n_samples",
                self.filter.n_samples,
                &format!(
                    "exceeds limits.max_samples = {}; raise limits.max_samples to allow it",
                    self.limits.max_samples
                ),
            ));
        }
        let a = self.filter.alpha;
        if !(a > 0.0 && a < 1.0) {
            return Err(self.invalid("filter.alpha", a, "must be in (0, 1)"));
        }
        match self.filter.epsilon {
            Epsilon::Value(e) => {
                if !(e.is_finite() && e >= 0.0) {
                    return Err(self.invalid("filter.epsilon", e, "must be ≥ 0"));
                }
            }
            Epsilon::Confidence { confidence } => {
                if !(confidence > 0.0 && confidence < 1.0) {
                    return Err(self.invalid(
                        "filter.epsilon.confidence",
                        confidence,
                        "must be in (0, 1)",
                    ));
                }
                if self.filter.support.is_none() {
                    return Err(self.invalid(
                        "filter.epsilon",
                        self.filter.epsilon,
                        "a confidence needs filter.support (the DKW radius scales with its width)",
                    ));
                }
            }
        }
        if !(self.filter.lambda.is_finite() && self.filter.lambda >= 0.0) {
            return Err(self.invalid("filter.lambda", self.filter.lambda, "must be ≥ 0"));
        }
        if let Some([lo, hi]) = self.filter.support {
            if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                return Err(self.invalid("filter.support", [lo, hi], "needs lo ≤ hi, finite"));
            }
        }
        if self.filter.n_samples == 0 {
            return Err(self.invalid("filter.n_samples", 0, "must be ≥ 1"));
        }
        if let Some([k1, k2]) = self
            .filter
            .gains
            .iter()
            .find(|g| !g.iter().all(|k| k.is_finite() && *k > 0.0))
        {
            return Err(self.invalid("filter.gains", [k1, k2], "gains must be finite and > 0"));
        }
        if !(self.filter.slack_penalty.is_finite() && self.filter.slack_penalty > 0.0) {
            return Err(self.invalid(
                "filter.slack_penalty",
                self.filter.slack_penalty,
                "must be finite and > 0",
            ));
        }
        for (key, v) in [
            ("qp.q_delta", self.qp.q_delta),
            ("qp.clf_rate", self.qp.clf_rate),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(self.invalid(key, v, "must be finite and > 0"));
            }
        }
        if let Some(q) = self.qp.q_u.iter().find(|q| !(q.is_finite() && **q > 0.0)) {
            return Err(self.invalid("qp.q_u", q, "entries must be finite and > 0"));
        }
        if let Some(g) = &self.goal {
            if g.state.iter().any(|v| !v.is_finite()) {
                return Err(self.invalid("goal.state", &g.state, "entries must be finite"));
            }
            if !(g.tolerance_m.is_finite() && g.tolerance_m > 0.0) {
                return Err(self.invalid(
                    "goal.tolerance_m",
                    g.tolerance_m,
                    "must be finite and > 0",
                ));
            }
        }
        if let Some(r) = &self.reference {
            if !(r.radius.is_finite() && r.radius > 0.0) {
                return Err(self.invalid("reference.radius", r.radius, "must be finite and > 0"));
            }
            for (key, v) in [
                ("reference.centre", r.centre[0]),
                ("reference.centre", r.centre[1]),
                ("reference.omega", r.omega),
                ("reference.phase", r.phase),
            ] {
                if !v.is_finite() {
                    return Err(self.invalid(key, v, "must be finite"));
                }
            }
        }
        if let Some(t) = &self.tracker {
            for (key, v) in [
                ("tracker.kp", t.kp),
                ("tracker.kd", t.kd),
                ("tracker.k_theta", t.k_theta),
                ("tracker.k_omega", t.k_omega),
            ] {
                if !(v.is_finite() && v > 0.0) {
                    return Err(self.invalid(key, v, "must be finite and > 0"));
                }
            }
        }
        if self.filter.gains.is_empty() {
            return Err(self.invalid(
                "filter.gains",
                &self.filter.gains,
                "needs at least one [κ₁, κ₂]",
            ));
        }
        self.filter
            .measure
            .build(
                a,
                self.filter.lambda,
                self.filter.epsilon_value(),
                self.filter.support,
            )
            .map_err(|e| self.invalid("filter.measure", self.filter.measure.as_str(), &e))?;
        self.controller_noise.validate().map_err(|e| {
            self.invalid("controller_noise", &self.controller_noise, &e.to_string())
        })?;
        self.true_noise
            .validate()
            .map_err(|e| self.invalid("true_noise", &self.true_noise, &e.to_string()))?;
        for o in &self.obstacles {
            o.build()
                .map_err(|e| self.invalid("obstacles", o.name(), &e.to_string()))?;
        }
        match self.qp.objective {
            QpObjective::Clf => {
                let goal = self.goal.as_ref().ok_or_else(|| {
                    self.invalid("goal", "missing", "the clf objective needs a goal")
                })?;
                if goal.state.len() != n {
                    return Err(self.invalid(
                        "goal.state",
                        &goal.state,
                        &format!("needs {n} entries"),
                    ));
                }
            }
            QpObjective::MinNorm => {
                if self.robot == Robot::PlanarQuadcopter && self.reference.is_none() {
                    return Err(self.invalid(
                        "reference",
                        "missing",
                        "the quadcopter tracker needs a reference",
                    ));
                }
                if self.robot != Robot::PlanarQuadcopter && self.goal.is_none() {
                    return Err(self.invalid("goal", "missing", "the unicycle needs a goal"));
                }
            }
        }
        if let Some(pf) = &self.path_following {
            if self.reference.is_none() {
                return Err(self.invalid("path_following", "set", "needs a [reference] circle"));
            }
            for (key, v) in [
                ("path_following.max_lead_rad", pf.max_lead_rad),
                ("path_following.max_error_m", pf.max_error_m),
                ("path_following.stuck_speed_mps", pf.stuck_speed_mps),
                ("path_following.stuck_secs", pf.stuck_secs),
                ("path_following.stuck_window_secs", pf.stuck_window_secs),
                ("path_following.stuck_progress_m", pf.stuck_progress_m),
            ] {
                if !(v.is_finite() && (0.0..=1e3).contains(&v)) {
                    return Err(self.invalid(key, v, "must be in [0, 1000]"));
                }
            }
        }
        self.mismatch
            .check(n)
            .map_err(|(key, value, reason)| self.invalid(key, value, &reason))?;
        if self.mismatch.rotor_time_constant_secs > 0.0 && self.robot != Robot::PlanarQuadcopter {
            return Err(self.invalid(
                "mismatch.rotor_time_constant_secs",
                self.mismatch.rotor_time_constant_secs,
                "only the quadcopter has rotors",
            ));
        }
        if self.mismatch.wheel_friction.is_some() && self.robot != Robot::DiffDrive {
            return Err(self.invalid(
                "mismatch.wheel_friction",
                self.mismatch.wheel_friction.unwrap_or(0.0),
                "only the diff-drive has wheels",
            ));
        }
        if self.mismatch.servo_gain_scale != 1.0 && self.robot == Robot::PlanarQuadcopter {
            return Err(self.invalid(
                "mismatch.servo_gain_scale",
                self.mismatch.servo_gain_scale,
                "the quadcopter has no velocity servos (use rotor_time_constant_secs)",
            ));
        }
        if self.robot == Robot::DiffDrive && self.world.realize != Realize::Off {
            // The twin would be the look-ahead point's inflated disc measured from the
            // chassis: a different quantity from the one the barrier guards.
            return Err(self.invalid(
                "world.realize",
                if self.world.realize == Realize::PerStep {
                    "per-step"
                } else {
                    "per-episode"
                },
                "is not available for the diff-drive (its barrier is on the look-ahead point, not the chassis)",
            ));
        }
        if !self.initial_jitter.is_empty()
            && (self.initial_jitter.len() != n
                || self
                    .initial_jitter
                    .iter()
                    .any(|v| !(v.is_finite() && *v >= 0.0)))
        {
            return Err(self.invalid(
                "initial_jitter",
                &self.initial_jitter,
                &format!("needs {n} entries ≥ 0 (or none)"),
            ));
        }
        for g in &self.gusts {
            if !(g.start_secs.is_finite() && g.duration_secs.is_finite() && g.duration_secs >= 0.0)
                || g.force.iter().any(|f| !f.is_finite())
                || !g.torque.is_finite()
            {
                return Err(self.invalid(
                    "gusts",
                    g,
                    "needs finite start, duration ≥ 0, finite force and torque",
                ));
            }
        }
        Ok(())
    }

    /// The risk measure of the filter.
    pub fn measure(&self) -> Measure {
        self.filter
            .measure
            .build(
                self.filter.alpha,
                self.filter.lambda,
                self.filter.epsilon_value(),
                self.filter.support,
            )
            .unwrap_or(Measure::Worst)
    }

    /// Gains as the filter wants them.
    pub fn gains(&self) -> Vec<Gains> {
        self.filter
            .gains
            .iter()
            .map(|[k1, k2]| Gains { k1: *k1, k2: *k2 })
            .collect()
    }

    /// The initial state of an episode: `initial_state` plus the seeded jitter.
    pub fn start_state(&self) -> Vec<f64> {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(self.seed ^ 0x1417_5747);
        self.initial_state
            .iter()
            .enumerate()
            .map(|(i, x)| match self.initial_jitter.get(i) {
                Some(&j) if j > 0.0 => x + rng.random_range(-j..=j),
                _ => *x,
            })
            .collect()
    }

    /// The world's noise law at time `t`: the controller's nominal law before
    /// `shift_start_secs`, `true_noise` from then on.
    pub fn world_noise_at(&self, t: f64) -> &Noise {
        if t < self.shift_start_secs {
            &self.controller_noise
        } else {
            &self.true_noise
        }
    }

    /// Number of control steps.
    pub fn n_steps(&self) -> usize {
        // Validation caps the ratio at `limits.max_steps`, so the cast is exact.
        (self.duration_secs / self.control_dt_secs).round() as usize
    }

    /// W1 distance of the true noise to the controller's nominal noise, in the
    /// noise space the obstacles see.
    ///
    /// * All obstacles with scalar noise: the 1-D `W1 = ∫ |F − G| dt`
    ///   ([`Noise::w1_distance`]), exact up to quadrature.
    /// * Any uncertain-centre obstacle (`w ∈ ℝ²`, two i.i.d. components): the 2-D
    ///   distance with the Euclidean ground metric between the product laws
    ///   ([`Noise::w1_distance_iid2`]) — exactly `√2·|δ|` for a pure translation by
    ///   δ per component, otherwise the upper bound `min(√2·W2₁, 2·W1₁)` of the
    ///   comonotone per-component coupling (true value ≥ `max(W1₁, √2·|Δmean|)`).
    ///   [`Scenario::shift_w1_kind`] says which.
    ///
    /// The distance depends on the two laws only, so it is computed once per pair
    /// and thread (a batch cell's episodes share it) and remembered.
    pub fn shift_w1(&self) -> f64 {
        let centre = self.has_centre_noise();
        let key = (centre, &self.controller_noise, &self.true_noise);
        if let Some(v) = SHIFT_W1.with(|c| {
            c.borrow()
                .iter()
                .find(|(k, a, b, _)| (*k, a, b) == key)
                .map(|e| e.3)
        }) {
            return v;
        }
        let v = if centre {
            self.controller_noise
                .w1_distance_iid2(&self.true_noise)
                .upper
        } else {
            self.controller_noise.w1_distance(&self.true_noise)
        };
        SHIFT_W1.with(|c| {
            let mut c = c.borrow_mut();
            if c.len() >= 16 {
                c.remove(0);
            }
            c.push((
                centre,
                self.controller_noise.clone(),
                self.true_noise.clone(),
                v,
            ));
        });
        v
    }

    /// Whether [`Scenario::shift_w1`] is the distance itself
    /// ([`crate::noise::W1Kind::Exact`]) or an upper bound
    /// ([`crate::noise::W1Kind::UpperBound`]: 2-D noise, not a translation).
    pub fn shift_w1_kind(&self) -> crate::noise::W1Kind {
        if self.has_centre_noise()
            && self
                .controller_noise
                .translation_to(&self.true_noise)
                .is_none()
        {
            crate::noise::W1Kind::UpperBound
        } else {
            crate::noise::W1Kind::Exact
        }
    }

    /// Some obstacle has an uncertain centre (2-D noise).
    fn has_centre_noise(&self) -> bool {
        self.obstacles
            .iter()
            .any(|o| matches!(o, BarrierSpec::UncertainCentre { .. }))
    }
}

thread_local! {
    /// [`Scenario::shift_w1`] of the last few (2-D?, nominal, true) law pairs.
    static SHIFT_W1: std::cell::RefCell<Vec<(bool, Noise, Noise, f64)>> =
        const { std::cell::RefCell::new(Vec::new()) };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtins_parse_and_validate() {
        for (name, _) in BUILTINS {
            let s = Scenario::builtin(name, &[]).unwrap();
            assert_eq!(&s.name, name);
        }
    }

    #[test]
    fn overrides_apply_and_unknown_keys_fail() {
        let s = Scenario::builtin(
            "dubins",
            &["filter.alpha=0.9".into(), "filter.kind=cbf".into()],
        )
        .unwrap();
        assert_eq!(s.filter.alpha, 0.9);
        assert_eq!(s.filter.kind, FilterKind::Cbf);
        let e = Scenario::builtin("dubins", &["filter.alpah=0.9".into()]).unwrap_err();
        assert!(e.to_string().contains("alpah"), "{e}");
        let e = Scenario::builtin("dubins", &["filter.alpha=1.5".into()]).unwrap_err();
        assert!(e.to_string().contains("filter.alpha"), "{e}");
        let e = Scenario::builtin("dubins", &["nonsense".into()]).unwrap_err();
        assert!(matches!(e, ScenarioError::Override(..)), "{e}");
    }

    #[test]
    fn bad_toml_reports_the_line() {
        let e =
            Scenario::from_toml_str("name = \"x\"\nrobot = = 3\n", "bad.toml", &[]).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("bad.toml") && msg.contains("line 2"), "{msg}");
    }

    /// Each of these was accepted (or panicked, or aborted on an allocation) before
    /// the nested tables denied unknown keys and every number was range-checked.
    #[test]
    fn hostile_overrides_fail_naming_the_key() {
        let cases: &[(&str, &[&str], &str)] = &[
            ("dubins", &["controller_noise.stdd=1"], "stdd"),
            ("dubins", &["true_noise.sigma=1"], "sigma"),
            (
                "dubins",
                &["obstacles=[{kind='circle', name='o', centre=[1,1], radiuss=0.2}]"],
                "radiuss",
            ),
            ("quadcopter", &["tracker.kq=1"], "kq"),
            ("quadcopter", &["reference.radiuss=1"], "radiuss"),
            (
                "dubins",
                &[
                    "filter.epsilon={confidence=0.9, extra=1}",
                    "filter.support=[-1,1]",
                ],
                "epsilon",
            ),
            ("dubins", &["goal.state=[nan, 0, 0]"], "goal.state"),
            ("dubins", &["goal.tolerance_m=0"], "goal.tolerance_m"),
            ("dubins", &["goal.tolerance_m=-1"], "goal.tolerance_m"),
            ("dubins", &["goal.tolerance_m=nan"], "goal.tolerance_m"),
            ("quadcopter", &["reference.radius=0"], "reference.radius"),
            ("quadcopter", &["reference.radius=-1.5"], "reference.radius"),
            ("quadcopter", &["tracker.kp=nan"], "tracker.kp"),
            ("quadcopter", &["tracker.kd=-3"], "tracker.kd"),
            (
                "quadcopter",
                &["gusts=[{start_secs=1, duration_secs=1, force=[0,0], torque=nan}]"],
                "gusts",
            ),
            (
                "quadcopter",
                &["gusts=[{start_secs=1, duration_secs=1, force=[0,0], torque=inf}]"],
                "gusts",
            ),
            (
                "dubins",
                &["true_noise={kind='student-t', mean=0, scale=0.1, dof=1}"],
                "dof",
            ),
            (
                "dubins",
                &["true_noise={kind='student-t', mean=0, scale=0.1, dof=0.5}"],
                "dof",
            ),
            ("dubins", &["duration_secs=1e20"], "limits.max_steps"),
            ("dubins", &["duration_secs=1e9"], "limits.max_steps"),
            (
                "dubins",
                &["filter.n_samples=1000000000000000000"],
                "limits.max_samples",
            ),
            ("dubins", &["filter.gains=[[nan, 1]]"], "filter.gains"),
            (
                "dubins",
                &["filter.slack_penalty=-1"],
                "filter.slack_penalty",
            ),
            ("dubins", &["qp.clf_rate=nan"], "qp.clf_rate"),
            (
                "dubins",
                &["obstacles=[{kind='circle', name='o', centre=[nan,1], radius=0.2}]"],
                "centre",
            ),
            ("dubins", &["limits.max_stepz=1"], "max_stepz"),
            ("dubins", &["mismatch.masss_scale=2"], "masss_scale"),
            ("dubins", &["mismatch.mass_scale=0"], "mismatch.mass_scale"),
            (
                "dubins",
                &["mismatch.inertia_scale=nan"],
                "mismatch.inertia_scale",
            ),
            ("dubins", &["mismatch.linear_drag_nspm=-1"], "linear_drag"),
            (
                "dubins",
                &["mismatch.state_noise_std=[0.1]"],
                "state_noise_std",
            ),
            ("dubins", &["mismatch.wheel_friction=0.1"], "wheel_friction"),
            (
                "dubins",
                &["mismatch.rotor_time_constant_secs=0.1"],
                "rotor_time_constant",
            ),
            ("quadcopter", &["mismatch.servo_gain_scale=2"], "servo_gain"),
            ("diffdrive", &["world.realize='per-step'"], "world.realize"),
            (
                "quadcopter-path",
                &["path_following.max_lead_rad=-1"],
                "max_lead_rad",
            ),
            ("quadcopter-path", &["path_following.leed=1"], "leed"),
        ];
        for (name, overrides, needle) in cases {
            let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
            let e = Scenario::builtin(name, &o).expect_err(&format!("{overrides:?} accepted"));
            let msg = e.to_string();
            assert!(
                msg.contains(needle),
                "{overrides:?}: `{msg}` does not name {needle}"
            );
        }
        // A raised cap lets a long episode through.
        let o = [
            "duration_secs=20000".to_owned(),
            "limits.max_steps=3000000".to_owned(),
        ];
        let long = Scenario::builtin("dubins", &o).expect("a raised cap lets it through");
        assert_eq!(long.n_steps(), 2_000_000);
    }

    #[test]
    fn unknown_scenario_is_named() {
        let e = Scenario::builtin("dubbins", &[]).unwrap_err();
        assert!(e.to_string().contains("dubbins"));
    }
}
