//! The declaration of every scenario key, once: its dotted name, TOML type, unit,
//! [`Rule`], what else it must satisfy, where its default comes from and what it
//! means. [`Scenario::validate`](super::Scenario::validate) checks the values by these
//! rules, [`schema`](super::schema) prints them (`drcbf scenarios --schema`,
//! docs/scenario-keys.md), and the schema's tests hold the declarations to the serde
//! structs of `spec.rs` (every serialised key declared, every default as serde fills
//! it, every rule as enforced).
//!
//! A new key is a field in `spec.rs` and a line here (a probe in the schema's
//! tests when it has a rule); the tests name whatever else is missing, and
//! `DRCBF_UPDATE_DOCS=1 cargo test -p drcbf-core schema` regenerates the docs page.

use crate::error::Rule;
use crate::filter::FilterConfig;

/// Where a key's default comes from.
#[derive(Debug, Clone, Copy)]
pub enum KeyDefault {
    /// None: the key must be given (within its table, when the table is optional).
    Required,
    /// What serde fills in: read by serialising a scenario that omits the key.
    Serde,
    /// What an absent key means, in words (an optional table or value).
    Absent(&'static str),
    /// A value applied after deserialisation (serde keeps the key absent).
    Applied(fn() -> String),
}

/// One key of a scenario file.
#[derive(Debug, Clone, Copy)]
pub struct Key {
    /// Dotted key (`filter.alpha`, `obstacles[].radius`); relative for the law keys
    /// ([`LAW`]), which every noise table repeats.
    pub key: &'static str,
    /// TOML type and the values it takes (`float`, `"a" | "b"`, `[float, float]`).
    pub ty: &'static str,
    /// Unit (`-` for none).
    pub unit: &'static str,
    /// The range of the value (of each entry, for an array of numbers).
    pub rule: Rule,
    /// What else it must satisfy (lengths, other keys), in words; checked by hand.
    pub also: &'static str,
    /// Its default.
    pub default: KeyDefault,
    /// What it means.
    pub doc: &'static str,
}

impl Key {
    /// The range column: the rule, then the other conditions.
    pub fn range(&self) -> String {
        match (self.rule, self.also) {
            (Rule::Any, "") => "-".to_owned(),
            (Rule::Any, also) => also.to_owned(),
            (rule, "") => rule.to_string(),
            (rule, also) => format!("{rule}; {also}"),
        }
    }
}

/// Declares each key as a `pub const` and lists them in file order.
macro_rules! keys {
    ($(#[$list_doc:meta])* $list:ident: $($id:ident = $key:literal, $ty:literal, $unit:literal, $rule:expr, $also:literal, $default:expr, $doc:literal;)*) => {
        $(
            #[doc = concat!("`", $key, "`: ", $doc, ".")]
            pub const $id: Key = Key { key: $key, ty: $ty, unit: $unit, rule: $rule, also: $also, default: $default, doc: $doc };
        )*
        $(#[$list_doc])*
        pub const $list: &[Key] = &[$($id),*];
    };
}

use KeyDefault::{Absent, Applied, Required, Serde};

keys! {
    /// The top-level keys.
    EPISODE:
    NAME = "name", "string", "-", Rule::Any, "", Required, "scenario name (in tables, records and recordings)";
    ROBOT = "robot", "\"unicycle\" | \"planar-quadcopter\" | \"diff-drive\" | \"mjcf\"", "-", Rule::Any, "", Required, "the controller's model (mjcf: derived from the model's MJCF)";
    MODEL = "model", "string", "-", Rule::Any, "\"builtin:NAME\" or an MJCF path", Required, "the MJCF MuJoCo simulates (a relative path is also looked up beside the scenario file)";
    INITIAL_STATE = "initial_state", "[float, …]", "m, rad, m/s, rad/s", Rule::Finite, "the robot's state length", Required, "start state";
    DURATION_SECS = "duration_secs", "float", "s", Rule::Positive, "steps ≤ limits.max_steps", Required, "episode length";
    CONTROL_DT_SECS = "control_dt_secs", "float", "s", Rule::Positive, "≤ duration_secs", Required, "control period";
    SEED = "seed", "integer", "-", Rule::Any, "0 ..= 2⁶³ − 1", Serde, "seed of every draw (noise, samples, jitter); `drcbf run --seed` and a batch's seeds set it";
    OBSTACLES = "obstacles", "array of tables", "-", Rule::Any, "", Required, "the barriers, one table per obstacle (`[]` for none)";
    SHIFT_START_SECS = "shift_start_secs", "float", "s", Rule::NonNegative, "", Serde, "time from which the world's noise is `true_noise` (before: `controller_noise`)";
    GUSTS = "gusts", "array of tables", "-", Rule::Any, "", Serde, "external force/torque pulses (quadcopter)";
    INITIAL_JITTER = "initial_jitter", "[float, …]", "as initial_state", Rule::InRange(0.0, 1e6), "one per state entry, or none", Serde, "half-widths of a seeded uniform jitter of the start state";
    MISMATCH = "mismatch", "table", "-", Rule::Any, "", Absent("none"), "physics that departs from the controller's model";
}

keys! {
    /// The goal, the reference, the tracker, path following, the world and the caps.
    GOAL_AND_PATH:
    GOAL_STATE = "goal.state", "[float, …]", "m, rad", Rule::Finite, "≥ 2 entries", Absent("no goal"), "goal state (the position first)";
    GOAL_TOLERANCE_M = "goal.tolerance_m", "float", "m", Rule::Positive, "", Required, "distance counted as reached";
    REFERENCE_CENTRE = "reference.centre", "[float, float]", "m", Rule::Finite, "", Absent("no reference"), "centre of the reference circle (tracking scenarios)";
    REFERENCE_RADIUS = "reference.radius", "float", "m", Rule::Positive, "", Required, "its radius";
    REFERENCE_OMEGA = "reference.omega", "float", "rad/s", Rule::Finite, "", Required, "angular speed along it";
    REFERENCE_PHASE = "reference.phase", "float", "rad", Rule::Finite, "", Required, "phase at t = 0";
    TRACKER_KP = "tracker.kp", "float", "1/s²", Rule::Positive, "", Required, "position gain of the tracking nominal";
    TRACKER_KD = "tracker.kd", "float", "1/s", Rule::Positive, "", Required, "velocity gain";
    TRACKER_K_THETA = "tracker.k_theta", "float", "1/s²", Rule::Positive, "", Required, "attitude gain";
    TRACKER_K_OMEGA = "tracker.k_omega", "float", "1/s", Rule::Positive, "", Required, "attitude-rate gain";
    PF_MAX_LEAD_RAD = "path_following.max_lead_rad", "float", "rad", Rule::InRange(0.0, 1e3), "", Serde, "how far the reference may lead the robot along the circle";
    PF_MAX_ERROR_M = "path_following.max_error_m", "float", "m", Rule::InRange(0.0, 1e3), "", Serde, "cross-track error beyond which the reference waits";
    PF_STUCK_SPEED_MPS = "path_following.stuck_speed_mps", "float", "m/s", Rule::InRange(0.0, 1e3), "", Serde, "speed under which the robot counts as stopped";
    PF_STUCK_SECS = "path_following.stuck_secs", "float", "s", Rule::InRange(0.0, 1e3), "", Serde, "how long stopped counts as stuck";
    PF_STUCK_WINDOW_SECS = "path_following.stuck_window_secs", "float", "s", Rule::InRange(0.0, 1e3), "", Serde, "window of the progress test";
    PF_STUCK_PROGRESS_M = "path_following.stuck_progress_m", "float", "m", Rule::InRange(0.0, 1e3), "", Serde, "progress along the path under which the window counts as stuck";
    WORLD_REALISE = "world.realise", "\"off\" | \"per-step\" | \"per-episode\"", "-", Rule::Any, "", Serde, "whether MuJoCo realises the world's noise as obstacle geometry (`realize` also read)";
    WORLD_ADVERSARY_KIND = "world.adversary.kind", "\"sample-worst\" | \"sample-chance-worst\"", "-", Rule::Any, "", Absent("none"), "the world plays, each step and obstacle, the worst law in the W1 ball around the controller's own samples: for CVaR_α (the upper 1 − α tail moved up by radius/(1 − α), never above filter.support), or for P(h > 0) (the samples nearest below h = 0 moved just above it); replaces true_noise from shift_start_secs on";
    WORLD_ADVERSARY_RADIUS = "world.adversary.radius", "float", "as h", Rule::NonNegative, "", Required, "the ball's W1 radius around the samples (at filter.epsilon the sample-worst law attains R)";
    LIMITS_MAX_STEPS = "limits.max_steps", "integer", "steps", Rule::Any, "≥ 1; checked against memory", Serde, "most control steps of an episode";
    LIMITS_MAX_SAMPLES = "limits.max_samples", "integer", "samples", Rule::Any, "≥ 1; checked against memory", Serde, "most samples per step";
}

keys! {
    /// The keys of a noise law (`controller_noise`, `true_noise`), relative to the
    /// table; the noise module enforces their rules.
    LAW:
    LAW_KIND = "kind", "\"gaussian\" | \"laplace\" | \"student-t\" | \"uniform\" | \"mixture\" | \"cvar-worst\" | \"chance-worst\"", "-", Rule::Any, "", Required, "the law; its other keys follow (a change of kind by --set drops the keys the new kind lacks)";
    LAW_MEAN = "mean", "float", "as h", Rule::InRange(-1e100, 1e100), "", Required, "location (gaussian, laplace, student-t)";
    LAW_STD = "std", "float", "as h", Rule::InRange(1e-100, 1e100), "", Required, "standard deviation (gaussian; not the variance)";
    LAW_SCALE = "scale", "float", "as h", Rule::InRange(1e-100, 1e100), "", Required, "scale b (laplace, std = √2·b) or scale (student-t)";
    LAW_DOF = "dof", "float", "-", Rule::Positive, "", Required, "degrees of freedom ν (student-t)";
    LAW_LO = "lo", "float", "as h", Rule::InRange(-1e100, 1e100), "< hi", Required, "lower end (uniform)";
    LAW_HI = "hi", "float", "as h", Rule::InRange(-1e100, 1e100), "> lo", Absent("required (uniform); none (cvar-worst)"), "upper end (uniform); support bound nothing is moved above (cvar-worst)";
    LAW_MEAN1 = "mean1", "float", "as h", Rule::InRange(-1e100, 1e100), "", Required, "first component's mean (mixture)";
    LAW_STD1 = "std1", "float", "as h", Rule::InRange(1e-100, 1e100), "", Required, "first component's standard deviation (mixture)";
    LAW_MEAN2 = "mean2", "float", "as h", Rule::InRange(-1e100, 1e100), "", Required, "second component's mean (mixture)";
    LAW_STD2 = "std2", "float", "as h", Rule::InRange(1e-100, 1e100), "", Required, "second component's standard deviation (mixture)";
    LAW_WEIGHT = "weight", "float", "-", Rule::InRange(0.0, 1.0), "", Required, "probability of the second component (mixture)";
    LAW_BASE = "base", "law table", "-", Rule::Any, "a continuous law", Required, "the nominal law the adversarial law pushes forward (cvar-worst, chance-worst)";
    LAW_ALPHA = "alpha", "float", "-", Rule::OpenUnit, "", Required, "CVaR level whose upper tail moves (cvar-worst)";
    LAW_RADIUS = "radius", "float", "as h", Rule::InRange(0.0, 1e100), "", Required, "W1 radius spent exactly (cvar-worst, chance-worst)";
    LAW_THRESHOLD = "threshold", "float", "as h", Rule::InRange(-1e100, 1e100), "", Required, "threshold t of P(w > t) (chance-worst)";
}

keys! {
    /// The obstacles' and the gusts' keys (the barrier module enforces the
    /// obstacles' rules).
    OBSTACLES_AND_GUSTS:
    OBSTACLE_KIND = "obstacles[].kind", "\"circle\" | \"noisy-rim\" | \"uncertain-centre\" | \"sphere\" | \"half-plane\" | \"state-bound\" | \"joint-limit\" | \"geometry\" | \"box\"", "-", Rule::Any, "", Required, "h = ρ² − ‖r − c‖² + w (circle); + σ(r) ξ with a rim peak (noisy-rim); c + w, w ∈ ℝ² (uncertain-centre); r, c ∈ ℝ³ (sphere, MJCF robots); n̂·r − b + w (half-plane); x_i − max + w, min − x_i + w or ((x_i − m)² − r²)/(2r) + w (state-bound); a state-bound on an MJCF joint's qpos or qvel (joint-limit, MJCF robots); margin − d(q) + w, d MuJoCo's signed distance between robot geoms and an obstacle geom (geometry, MJCF robots); ρ² − d(r, rectangle)² + w (box, built-in and Python robots)";
    OBSTACLE_NAME = "obstacles[].name", "string", "-", Rule::Any, "unique", Required, "name in tables and recordings";
    OBSTACLE_CENTRE = "obstacles[].centre", "[float, float]", "m", Rule::Finite, "[x, y, z] for a sphere and a geometry sphere or box", Required, "centre c";
    OBSTACLE_RADIUS = "obstacles[].radius", "float", "m", Rule::Positive, "", Required, "physical radius ρ (the barrier adds the robot's radius; not for a geometry sphere or capsule, whose distance is to the robot's own geoms); for a box the distance kept from it, ≥ 0, default 0";
    OBSTACLE_SIGMA0 = "obstacles[].sigma0", "float", "-", Rule::NonNegative, "", Required, "base noise scale σ₀ (noisy-rim)";
    OBSTACLE_SIGMA1 = "obstacles[].sigma1", "float", "-", Rule::NonNegative, "", Required, "rim noise scale σ₁ (noisy-rim)";
    OBSTACLE_BAND = "obstacles[].band", "float", "m", Rule::Positive, "", Required, "rim band width (noisy-rim)";
    OBSTACLE_ROBOT_GEOMS = "obstacles[].robot_geoms", "\"all\" | [string, …]", "-", Rule::Any, "geometry; geoms of the robot's moving bodies", Required, "the robot geoms measured: a list, or every collision geom of the robot (the row is the nearest of them)";
    OBSTACLE_MARGIN = "obstacles[].margin", "float", "m", Rule::NonNegative, "geometry", Absent("0"), "the distance to keep (h = margin − d + w)";
    OBSTACLE_GEOM = "obstacles[].obstacle_geom", "string", "-", Rule::Any, "geometry; a geom of the MJCF's world body; or shape", Absent("shape"), "an obstacle the MJCF already has";
    OBSTACLE_SHAPE = "obstacles[].shape", "\"sphere\" | \"capsule\" | \"box\"", "-", Rule::Any, "geometry; or obstacle_geom", Absent("obstacle_geom"), "the obstacle drcbf places (world coordinates): sphere (centre, radius), capsule (from, to, radius), box (centre, half_sizes, yaw or quat)";
    OBSTACLE_FROM = "obstacles[].from", "[float, float, float]", "m", Rule::Finite, "capsule", Absent("required (capsule)"), "a capsule's segment start";
    OBSTACLE_TO = "obstacles[].to", "[float, float, float]", "m", Rule::Finite, "capsule; ≠ from", Absent("required (capsule)"), "a capsule's segment end";
    OBSTACLE_HALF_SIZES = "obstacles[].half_sizes", "[float, float, float]", "m", Rule::Positive, "box; [a, b] for kind = box", Absent("required (box)"), "a box's half sizes (a geometry box's x, y, z; a planar box's along its own axes)";
    OBSTACLE_YAW = "obstacles[].yaw", "float", "rad", Rule::Finite, "box; not with quat", Absent("0"), "a box's rotation about world z (a planar box's in its plane of motion)";
    OBSTACLE_QUAT = "obstacles[].quat", "[float, float, float, float]", "-", Rule::Any, "box; nonzero; not with yaw", Absent("no rotation"), "a box's orientation (w, x, y, z), normalised";
    OBSTACLE_NORMAL = "obstacles[].normal", "[float, float]", "-", Rule::Finite, "not zero; [x, y, z] for an MJCF robot's 3-D point", Required, "normal n into the unsafe side, normalised (half-plane)";
    OBSTACLE_OFFSET = "obstacles[].offset", "float", "m", Rule::Finite, "", Required, "offset b along the unit normal: unsafe where n̂·r > b (half-plane; the barrier moves it inward by the robot's radius)";
    OBSTACLE_INDEX = "obstacles[].index", "integer", "-", Rule::Any, "< the state's length", Required, "the bounded state coordinate x_i (state-bound)";
    OBSTACLE_MIN = "obstacles[].min", "float", "as x_i", Rule::Finite, "< max; min or max needed (state-bound)", Absent("none (state-bound); the joint's range (joint-limit)"), "lower bound (state-bound, joint-limit; not inflated by the robot's radius)";
    OBSTACLE_MAX = "obstacles[].max", "float", "as x_i", Rule::Finite, "> min", Absent("none (state-bound); the joint's range (joint-limit)"), "upper bound (state-bound, joint-limit)";
    OBSTACLE_JOINT = "obstacles[].joint", "string", "-", Rule::Any, "a hinge or slide of the model", Required, "the MJCF joint whose position (or velocity) is bounded (joint-limit)";
    OBSTACLE_VELOCITY = "obstacles[].velocity", "bool", "-", Rule::Any, "", Absent("false"), "bound the joint's velocity (qvel, relative degree 1) instead of its position (qpos, degree 2) (joint-limit)";
    GUST_START_SECS = "gusts[].start_secs", "float", "s", Rule::Finite, "", Required, "start of the pulse";
    GUST_DURATION_SECS = "gusts[].duration_secs", "float", "s", Rule::NonNegative, "", Required, "its length";
    GUST_FORCE = "gusts[].force", "[float, float]", "N", Rule::Finite, "", Required, "force in the plane of motion";
    GUST_TORQUE = "gusts[].torque", "float", "N m", Rule::Finite, "", Serde, "torque";
}

keys! {
    /// The filter's and the QP's keys.
    FILTER_AND_QP:
    FILTER_KIND = "filter.kind", "\"none\" | \"cbf\" | \"dr-cbf\" | \"cvar-cbc\" | \"ho-dr-cbf\" | \"ho-dr-cbf-approx\"", "-", Rule::Any, "", Required, "the filter (`nominal` = `none`; `ho-dr-cbf-exact` = `ho-dr-cbf`)";
    FILTER_CBF_MEASUREMENT = "filter.cbf_measurement", "\"noise-free\" | \"one-sample\"", "-", Rule::Any, "", Serde, "what the vanilla CBF sees: h(x, 0) or h(x, w) of one sample";
    FILTER_MEASURE = "filter.measure", "\"mean\" | \"worst\" | \"cvar\" | \"paper-case2\" | \"wasserstein-penalty\" | \"wasserstein-ball\" | \"gaussian\" | \"moment\" | \"conformal\" | \"sample-var\"", "-", Rule::Any, "", Required, "the risk R of the samples (worst: their maximum; wasserstein-ball: the worst CVaR within ε; the baselines: mean + Φ⁻¹(α)·std, Cantelli's mean + sqrt(α/(1−α))·std, the ⌈(N+1)α⌉-th sample, the binomial 1 − δ order statistic; `cantelli` = `moment`)";
    FILTER_ALPHA = "filter.alpha", "float", "-", Rule::OpenUnit, "", Serde, "CVaR level α: R ≤ 0 promises P(h > 0) ≤ 1 − α under the premise";
    FILTER_LAMBDA = "filter.lambda", "float", "-", Rule::NonNegative, "≤ 1e150 where the measure reads it", Serde, "penalty λ of the penalised Wasserstein forms";
    FILTER_EPSILON = "filter.epsilon", "float | { confidence = float }", "as h", Rule::NonNegative, "≤ 1e150 where the measure reads it", Serde, "ball radius ε (wasserstein-ball only), or the DKW radius of the support's width and N at a confidence";
    FILTER_EPSILON_CONFIDENCE = "filter.epsilon.confidence", "float", "-", Rule::OpenUnit, "needs filter.support and scalar noise", Absent("none"), "confidence 1 − β of the DKW radius `D·sqrt(ln(2/β)/(2N))` (D the support's width)";
    FILTER_SUPPORT = "filter.support", "[float, float]", "as h", Rule::Finite, "lo ≤ hi", Absent("none"), "declared noise support [lo, hi] (required by the penalised forms, optional for the ball)";
    FILTER_DELTA = "filter.delta", "float", "-", Rule::OpenUnit, "", Applied(|| super::DEFAULT_DELTA.to_string()), "sample-var only: its order statistic bounds the world's VaR_α with probability ≥ 1 − δ over the samples";
    FILTER_PATH = "filter.path", "\"closed-form\" | \"program\"", "-", Rule::Any, "", Serde, "how R is evaluated (program: Clarabel, checked against the closed form)";
    FILTER_N_SAMPLES = "filter.n_samples", "integer", "samples", FilterConfig::N_SAMPLES_RULE, "≤ limits.max_samples", Required, "samples N per step";
    FILTER_SAMPLING = "filter.sampling", "\"per-step\" | \"per-episode\"", "-", Rule::Any, "", Serde, "fresh samples every step, or one set per episode";
    FILTER_SAMPLES = "filter.samples", "\"nominal\" | \"world\" | \"window\"", "-", Rule::Any, "", Serde, "where the samples come from: the controller's law, the world's, or the last N realised values (`true` = `world`, still read)";
    FILTER_GAINS = "filter.gains", "[[float, float], …]", "1/s, 1/s", FilterConfig::GAIN_RULE, "at least one pair", Required, "(κ₁, κ₂) per obstacle (one pair broadcasts)";
    FILTER_SLACK_PENALTY = "filter.slack_penalty", "float", "-", FilterConfig::SLACK_PENALTY_RULE, "", Serde, "penalty M of the relaxed QP's slack";
    FILTER_REUSE_SOLVER = "filter.reuse_solver", "bool", "-", Rule::Any, "", Serde, "update Clarabel in place between steps";
    FILTER_QP_SOLVER = "filter.qp_solver", "\"active-set\" | \"clarabel\"", "-", Rule::Any, "", Serde, "the QP solver tried first";
    QP_OBJECTIVE = "qp.objective", "\"clf\" | \"min-norm\"", "-", Rule::Any, "an episode of the unicycle needs clf (it has no nominal); a filter stepped with u_nom takes min-norm", Serde, "the paper's CLF-CBF QP, or the minimally invasive ‖u − u_nom‖²";
    QP_Q_U = "qp.q_u", "[float, …]", "-", FilterConfig::Q_U_RULE, "one per input, or none (ones)", Serde, "diagonal of Q (CLF)";
    QP_Q_DELTA = "qp.q_delta", "float", "-", FilterConfig::Q_DELTA_RULE, "", Serde, "weight of δ² (CLF)";
    QP_CLF_RATE = "qp.clf_rate", "float", "1/s", FilterConfig::CLF_RATE_RULE, "", Serde, "CLF rate γ";
}

keys! {
    /// The model mismatch's and the MJCF robot's keys.
    MISMATCH_AND_MJCF:
    MISMATCH_MASS_SCALE = "mismatch.mass_scale", "float", "-", Rule::AboveUpTo(0.0, 1e3), "", Serde, "robot masses × this";
    MISMATCH_INERTIA_SCALE = "mismatch.inertia_scale", "float", "-", Rule::AboveUpTo(0.0, 1e3), "", Serde, "robot inertias × this";
    MISMATCH_SERVO_GAIN_SCALE = "mismatch.servo_gain_scale", "float", "-", Rule::AboveUpTo(0.0, 1e3), "not the quadcopter", Serde, "velocity-servo gains × this";
    MISMATCH_ROTOR_TIME_CONSTANT_SECS = "mismatch.rotor_time_constant_secs", "float", "s", Rule::InRange(0.0, 10.0), "0 but for the quadcopter", Serde, "quadcopter rotor spin-up lag";
    MISMATCH_WHEEL_FRICTION = "mismatch.wheel_friction", "float", "-", Rule::InRange(0.0, 10.0), "the diff-drive only", Absent("the model's"), "diff-drive wheel friction";
    MISMATCH_LINEAR_DRAG_NSPM = "mismatch.linear_drag_nspm", "float", "N s/m", Rule::InRange(0.0, 1e4), "", Serde, "linear drag on the robot's translation";
    MISMATCH_CONTROL_DELAY_STEPS = "mismatch.control_delay_steps", "integer", "steps", Rule::InRange(0.0, 1e3), "", Serde, "control delay";
    MISMATCH_STATE_NOISE_STD = "mismatch.state_noise_std", "[float, …]", "as the state", Rule::InRange(0.0, 1e3), "one per state entry, or none", Serde, "Gaussian noise on the state the controller reads";
    MJCF_SITE = "mjcf.site", "string", "-", Rule::Any, "a site of the model; one of site, body, geom", Absent("body or geom"), "the site the barriers and the goal refer to";
    MJCF_BODY = "mjcf.body", "string", "-", Rule::Any, "a body of the model; one of site, body, geom", Absent("site or geom"), "a body whose frame origin is the guarded point";
    MJCF_GEOM = "mjcf.geom", "string", "-", Rule::Any, "a geom of the model; one of site, body, geom", Absent("site or body"), "a geom whose centre is the guarded point";
    MJCF_CONTROLLER_MODEL = "mjcf.controller_model", "string", "-", Rule::Any, "an MJCF path", Absent("the simulated model"), "the controller's own MJCF (same joints and actuators)";
    MJCF_NOMINAL = "mjcf.nominal", "\"site-pd\" | \"joint-pd\" | \"quadrotor\" | \"lqr\"", "-", Rule::Any, "", Serde, "nominal controller (lqr: a linear-quadratic regulator about (q_target, 0))";
    MJCF_KP = "mjcf.kp", "float", "1/s²", Rule::InRange(0.0, 1e6), "", Serde, "its proportional gain (lqr: the weight of qpos in Q)";
    MJCF_KD = "mjcf.kd", "float", "1/s", Rule::InRange(0.0, 1e6), "", Serde, "its derivative gain (lqr: the weight of qvel in Q)";
    MJCF_Q_TARGET = "mjcf.q_target", "[float, …]", "m, rad", Rule::Finite, "one per qpos entry", Absent("required (joint-pd, lqr)"), "joint targets (lqr: the equilibrium's qpos)";
    MJCF_POINT_RADIUS_M = "mjcf.point_radius_m", "float", "m", Rule::NonNegative, "", Absent("a site's size, a geom's bounding radius, a body's geoms' bounding sphere"), "the robot's radius about the guarded point, added to every obstacle";
    MJCF_ATTITUDE_KP = "mjcf.attitude_kp", "float", "1/s²", Rule::InRange(0.0, 1e6), "quadrotor", Serde, "the quadrotor nominal's attitude gain";
    MJCF_ATTITUDE_KD = "mjcf.attitude_kd", "float", "1/s", Rule::InRange(0.0, 1e6), "quadrotor", Serde, "the quadrotor nominal's angular-rate gain";
}

/// The tables whose keys are a noise law's ([`LAW`]).
pub const LAW_TABLES: [&str; 2] = ["controller_noise", "true_noise"];
