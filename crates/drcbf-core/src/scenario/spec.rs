//! The serde structs of a scenario: [`Scenario`] and its tables (filter, world, QP,
//! limits, goal, gusts) as the TOML spells them, with their defaults. Each key's
//! type, unit, range and meaning are declared in `keys.rs`; its tests hold the two
//! to each other.

use serde::{Deserialize, Serialize};

use super::{MeasureName, Mismatch, Robot};
use crate::barrier::BarrierSpec;
use crate::control::{CircularReference, PathFollowingSpec, TrackerGains};
use crate::filter::{CbfMeasurement, FilterKind, QpSolver, SampleRefresh, SampleSource};
use crate::noise::Noise;
use crate::risk;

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
    /// δ of `sample-var`: its order statistic bounds the true VaR with probability
    /// ≥ 1 − δ over the draw of the samples (default 0.05; written only when given).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub delta: Option<f64>,
    /// Closed form or program.
    #[serde(default)]
    pub path: risk::EvalPath,
    /// Samples per step.
    pub n_samples: usize,
    /// Sampling mode.
    #[serde(default)]
    pub sampling: SampleRefresh,
    /// Where the samples come from: `nominal` (the controller's model), `world`
    /// (fresh draws from the world's law each step; `true` before, still read) or `window` (the last N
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
pub enum Realise {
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
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldSpec {
    /// `off` (default), `per-step` or `per-episode`. `realize` is the old spelling of
    /// the key, still read.
    #[serde(default, alias = "realize")]
    pub realise: Realise,
    /// An adversary that plays, from `shift_start_secs` on, the worst law in the W1
    /// ball around the controller's own samples of each step (per obstacle) instead
    /// of `true_noise`; `true_noise` is then only what `filter.samples = "world"`
    /// draws its data from. See [`SampleAdversary`](crate::noise::SampleAdversary).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub adversary: Option<crate::noise::SampleAdversary>,
}

/// The Wasserstein radius as a scenario gives it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged, deny_unknown_fields)]
pub enum Epsilon {
    /// ε itself.
    Value(f64),
    /// ε from N and the support's width at confidence `1 − β`
    /// ([`crate::premise::dkw_epsilon`]): for scalar noise, covers any law on the
    /// support with that probability (the DKW inequality is one-dimensional:
    /// refused for an uncertain centre's `w ∈ ℝ²`).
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
    /// δ of `sample-var` (the default when not given).
    pub fn delta_value(&self) -> f64 {
        self.delta.unwrap_or(crate::risk::DEFAULT_DELTA)
    }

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
    /// `clf` (the paper's) or `min-norm` (around the nominal tracker; the default).
    #[serde(default = "default_objective")]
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

fn default_objective() -> QpObjective {
    QpObjective::MinNorm
}

impl Default for QpSpec {
    /// `[qp]` left out: the min-norm objective (the CLF weights at their defaults).
    fn default() -> Self {
        Self {
            objective: default_objective(),
            q_u: Vec::new(),
            q_delta: default_q_delta(),
            clf_rate: default_rate(),
        }
    }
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
    /// Seed of everything random in the episode (default 0; printed with every result).
    #[serde(default)]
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
    /// QP (default: the min-norm objective around the nominal).
    #[serde(default)]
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
    /// The MJCF robot's settings (`robot = "mjcf"`; absent for the built-in robots).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mjcf: Option<MjcfSpec>,
}

/// `[mjcf]`: a robot brought as its MJCF (`robot = "mjcf"`). The controller's
/// control-affine model is derived from MuJoCo (state `(qpos, qvel)`, `nq + nv`
/// entries, input `ctrl`); each obstacle's barrier acts on the position of `site`,
/// `h = ρ² − ‖P p_site(q) − c‖² + w` (a circle: `P` picks world x, y; a sphere:
/// `P = I₃`); the goal is a position (x, y) or (x, y, z) for that site.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MjcfSpec {
    /// The site the barriers and the goal refer to (e.g. the end effector); exactly
    /// one of `site`, `body` and `geom` names the guarded point.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub site: Option<String>,
    /// A body whose frame origin is the guarded point (instead of a site).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub body: Option<String>,
    /// A geom whose centre is the guarded point (instead of a site).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub geom: Option<String>,
    /// The MJCF of the controller's model, when it differs from the simulated
    /// `model` (e.g. nominal masses; the world's are the real ones). Same joints
    /// and actuators, in the same order.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controller_model: Option<String>,
    /// The nominal controller (see [`MjcfNominal`]).
    #[serde(default)]
    pub nominal: MjcfNominal,
    /// Proportional gain of the nominal \[1/s² per m or per rad\].
    #[serde(default = "default_kp")]
    pub kp: f64,
    /// Derivative gain of the nominal \[1/s\].
    #[serde(default = "default_kd")]
    pub kd: f64,
    /// Joint targets of the `joint-pd` nominal (one per joint).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub q_target: Vec<f64>,
    /// The robot's radius about the guarded point, added to every obstacle (default:
    /// a site's `size`, its sphere radius; a geom's bounding radius; the radius about
    /// a body's origin of the sphere holding its own geoms).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub point_radius_m: Option<f64>,
    /// The `quadrotor` nominal's attitude gain \[1/s²\]: `ω̇* = kR e_R − kω ω`.
    #[serde(default = "default_attitude_kp")]
    pub attitude_kp: f64,
    /// The `quadrotor` nominal's angular-rate gain \[1/s\].
    #[serde(default = "default_attitude_kd")]
    pub attitude_kd: f64,
}

/// What kind of element an MJCF robot's guarded point is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MjcfPointKind {
    /// `mjcf.site`.
    Site,
    /// `mjcf.body` (the body frame's origin).
    Body,
    /// `mjcf.geom` (the geom's centre).
    Geom,
}

impl MjcfPointKind {
    /// The key that names it: `site`, `body` or `geom`.
    pub fn label(self) -> &'static str {
        match self {
            Self::Site => "site",
            Self::Body => "body",
            Self::Geom => "geom",
        }
    }
}

impl MjcfSpec {
    /// The guarded point: the one of `site`, `body` and `geom` that is set (`site`
    /// first when several are; validation refuses that).
    pub fn point(&self) -> Option<(MjcfPointKind, &str)> {
        [
            (MjcfPointKind::Site, &self.site),
            (MjcfPointKind::Body, &self.body),
            (MjcfPointKind::Geom, &self.geom),
        ]
        .into_iter()
        .find_map(|(k, n)| n.as_deref().map(|n| (k, n)))
    }
}

/// The nominal controller of an MJCF robot; its generalised forces `τ` are mapped
/// to `ctrl` through the actuators (least squares on `τ = B u`), then clamped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MjcfNominal {
    /// Operational-space PD of the site to the goal, `τ = M Jᵀ(J Jᵀ)⁺ (kp (g − p) − kd ṗ)`
    /// with `p`, `J` the site's planar position and Jacobian (inertia-weighted, so
    /// the gains are rates).
    #[default]
    SitePd,
    /// Joint-space PD to `q_target`, `τ = M (kp (q* − q) − kd q̇)`.
    JointPd,
    /// A linear-quadratic regulator about `x* = (q_target, 0)` of the derived model
    /// linearised there and discretised at the control period, with state weights
    /// `Q = diag(kp on qpos, kd on qvel)` and `R = I`: `u = u* − K (x − x*)`, `u*` the
    /// least-squares input holding `x*` (hinges and slides only). For robots a
    /// joint-space PD cannot hold, such as an inverted pendulum.
    Lqr,
    /// A free-flying body with thrust along its z axis (a quadrotor): the desired
    /// acceleration `a* = kp (goal − p) − kd ṗ + g e₃` gives the desired body z axis
    /// `b₃* = a*/‖a*‖` (yaw held at 0), an attitude PD gives the desired angular
    /// acceleration, and `q̈*` on the free joint's six dofs is `((a*·b₃) b₃ − g e₃, ω̇*)`
    /// (`b₃` the current body z axis: the thrust pushes along it only).
    Quadrotor,
}

fn default_kp() -> f64 {
    4.0
}
fn default_kd() -> f64 {
    4.0
}
fn default_attitude_kp() -> f64 {
    40.0
}
fn default_attitude_kd() -> f64 {
    12.0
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
