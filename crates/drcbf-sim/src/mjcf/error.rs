//! What deriving a control-affine model (or a site barrier) from an MJCF can refuse.

use thiserror::Error;

/// Why an actuator does not fit `force = gain(q, q̇) · u + bias(q, q̇)` with one scalar
/// control per actuator.
#[derive(Debug, Clone, PartialEq)]
pub enum ActuatorIssue {
    /// Activation dynamics (`dyntype` other than `none`: `integrator`, `filter`,
    /// `filterexact`, `muscle`, `dcmotor`, `pid`, `user`): the force depends on an
    /// activation state the controller's state does not hold.
    Dynamics(&'static str),
    /// A gain that is not affine in the state (`muscle`, `dcmotor`, `so3`, `pid`, `user`).
    Gain(&'static str),
    /// A bias that is not affine in the actuator length and velocity (`muscle`,
    /// `dcmotor`, `so3`, `user`).
    Bias(&'static str),
    /// A control delay (s): the force depends on past controls.
    Delay(f64),
    /// More or fewer than one control (`ctrlnum`).
    Controls(usize),
    /// More or fewer than one force output (`outnum`, e.g. an `so3` transmission).
    Outputs(usize),
    /// An actuator plugin (its force law is not known to the derived model).
    Plugin,
    /// An activation state (`actnum > 0`) despite `dyntype` `none`.
    Activation(usize),
    /// A position servo on a rotational site transmission with a reference site: MuJoCo
    /// wraps its setpoint to the nearest turn, which is not affine in the control.
    WrappedSetpoint,
    /// Its actuator group is disabled (`option/disableactuator`): it applies no force.
    DisabledGroup(i32),
}

impl std::fmt::Display for ActuatorIssue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ActuatorIssue::Dynamics(t) => write!(
                f,
                "has activation dynamics (dyntype `{t}`): its force depends on an activation state outside (qpos, qvel)"
            ),
            ActuatorIssue::Gain(t) => write!(f, "has gaintype `{t}`, which is not affine in the state"),
            ActuatorIssue::Bias(t) => write!(f, "has biastype `{t}`, which is not affine in the state"),
            ActuatorIssue::Delay(d) => write!(f, "delays its control by {d} s"),
            ActuatorIssue::Controls(n) => write!(f, "takes {n} controls, not 1"),
            ActuatorIssue::Outputs(n) => write!(f, "has {n} force outputs, not 1"),
            ActuatorIssue::Plugin => write!(f, "is an actuator plugin"),
            ActuatorIssue::Activation(n) => write!(f, "has {n} activation states"),
            ActuatorIssue::WrappedSetpoint => write!(
                f,
                "is a servo on a rotational site transmission whose setpoint MuJoCo wraps (not affine in the control)"
            ),
            ActuatorIssue::DisabledGroup(g) => write!(f, "is in the disabled actuator group {g}"),
        }
    }
}

/// Everything [`MjcfModel`](super::MjcfModel) and [`SiteDisc`](super::SiteDisc)
/// refuse. Each names the element concerned (unnamed elements as `#<id>`).
#[derive(Debug, Error)]
pub enum MjcfError {
    /// MuJoCo rejected the MJCF; `message` is MuJoCo's own.
    #[error("MuJoCo failed to load {source_name}: {message}")]
    Load {
        /// The file path or the label of the XML text.
        source_name: String,
        /// MuJoCo's error message.
        message: String,
    },
    /// MuJoCo could not allocate its data.
    #[error("MuJoCo could not allocate data for {source_name}")]
    Allocation {
        /// The file path or label.
        source_name: String,
    },
    /// The model has no degree of freedom or no actuator.
    #[error("model {source_name} has no {what}")]
    Empty {
        /// The file path or label.
        source_name: String,
        /// `degrees of freedom` or `actuators`.
        what: &'static str,
    },
    /// Position or velocity coordinates that are not a joint's (e.g. a flex's): the
    /// state `(qpos, qvel)` is the joints' coordinates in model order.
    #[error("model {source_name}: {joint} is a {kind} coordinate layout; the derived model takes hinge, slide, ball and free joints only (state (qpos, qvel) laid out joint by joint)")]
    UnsupportedJoint {
        /// The file path or label.
        source_name: String,
        /// The joint's name.
        joint: String,
        /// What was found (`non-joint`).
        kind: &'static str,
    },
    /// An actuator whose force is not affine in its control (or not a function of
    /// `(q, q̇, u)` alone).
    #[error("model {source_name}: actuator `{actuator}` {issue}")]
    UnsupportedActuator {
        /// The file path or label.
        source_name: String,
        /// The actuator's name.
        actuator: String,
        /// What does not fit.
        issue: ActuatorIssue,
    },
    /// A force limit (`forcerange` of an actuator, `actuatorfrcrange` of a joint or a
    /// driven tendon) under [`ForceLimits::Refuse`](super::ForceLimits::Refuse):
    /// MuJoCo clips the force, so it is affine only inside the limit.
    #[error("model {source_name}: {element} `{name}` clips the actuator force to [{lo}, {hi}], which is not affine in the control (refused by MjcfOptions::force_limits = ForceLimits::Refuse; ForceLimits::Exact bounds the controls instead)")]
    ForceLimited {
        /// The file path or label.
        source_name: String,
        /// `actuator`, `joint` or `tendon`.
        element: &'static str,
        /// The element's name.
        name: String,
        /// Lower force limit.
        lo: f64,
        /// Upper force limit.
        hi: f64,
    },
    /// A joint's or tendon's `actuatorfrcrange` that is no bound on one input: it
    /// clips the sum of several actuators' forces, one component of the generalised
    /// force of an actuator that moves the joint through a tendon or site, each dof
    /// of a free or ball joint apart, or (a tendon's range without 0) a zero force
    /// MuJoCo leaves unclipped.
    #[error(
        "model {source_name}: {element} `{name}` {reason}{}: not a bound on one control",
        actuator_list(actuators)
    )]
    SharedForceLimit {
        /// The file path or label.
        source_name: String,
        /// `joint` or `tendon`.
        element: &'static str,
        /// The element's name.
        name: String,
        /// The actuators that drive it.
        actuators: Vec<String>,
        /// Why it is no per-input bound.
        reason: &'static str,
    },
    /// An actuator without `ctrlrange`: the input box would be unbounded.
    #[error("model {source_name}: actuator `{actuator}` has no ctrlrange (MjcfOptions::unlimited_ctrl gives a bound)")]
    UnlimitedControl {
        /// The file path or label.
        source_name: String,
        /// The actuator's name.
        actuator: String,
    },
    /// A constraint that acts in free motion (an active equality, dry friction): its
    /// force is the constraint solver's, not part of `f`.
    #[error("model {source_name}: {element} `{name}` {problem}: a constraint force outside f (MjcfOptions::ignore_constraints leaves it out)")]
    Constraint {
        /// The file path or label.
        source_name: String,
        /// `equality`, `joint` or `tendon`.
        element: &'static str,
        /// The element's name.
        name: String,
        /// What it has.
        problem: &'static str,
    },
    /// `option/flag actuation="disable"`: no actuator applies force.
    #[error("model {source_name}: actuation is disabled (option/flag actuation)")]
    ActuationDisabled {
        /// The file path or label.
        source_name: String,
    },
    /// No site (body, geom) of that name; `available` lists the names the model has
    /// of that kind.
    #[error(
        "model {source_name}: no {kind} `{site}` (its {}: {})",
        plural(kind),
        list_names(available)
    )]
    UnknownSite {
        /// The file path or label.
        source_name: String,
        /// `site`, `body` or `geom`.
        kind: &'static str,
        /// The name asked for.
        site: String,
        /// The named elements of that kind in the model.
        available: Vec<String>,
    },
    /// A parameter outside its valid range, named with its value.
    #[error("invalid {name} = {value}: {reason}")]
    InvalidParameter {
        /// The parameter.
        name: &'static str,
        /// Its value, formatted.
        value: String,
        /// What the valid range is.
        reason: &'static str,
    },
    /// A geometry barrier ([`GeomDistance`](super::GeomDistance)) that cannot be posed
    /// on this model: a robot geom that is not on a moving body, an obstacle that is
    /// not static, no collision geom for `"all"`, a geometry model whose joints differ.
    #[error("model {source_name}: geometry barrier `{barrier}`: {problem}")]
    Geometry {
        /// The file path or label.
        source_name: String,
        /// The barrier's name.
        barrier: String,
        /// What is wrong, naming the element.
        problem: String,
    },
}

/// `sites`, `bodies`, `geoms`.
fn plural(kind: &str) -> String {
    match kind {
        "body" => "bodies".to_string(),
        k => format!("{k}s"),
    }
}

/// `a, b, c` (the first 30, then how many more), or `none` for an empty list.
pub(crate) fn list_names(names: &[String]) -> String {
    const SHOWN: usize = 30;
    if names.is_empty() {
        return "none".to_string();
    }
    let mut out = names
        .iter()
        .take(SHOWN)
        .cloned()
        .collect::<Vec<_>>()
        .join(", ");
    if names.len() > SHOWN {
        out.push_str(&format!(" and {} more", names.len() - SHOWN));
    }
    out
}

/// ` (actuators `a`, `b`)`, or nothing for no actuators.
fn actuator_list(actuators: &[String]) -> String {
    if actuators.is_empty() {
        return String::new();
    }
    let names: Vec<String> = actuators.iter().map(|a| format!("`{a}`")).collect();
    format!(" (actuators {})", names.join(", "))
}
