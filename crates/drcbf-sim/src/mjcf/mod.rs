//! Your own robot from its MJCF: a control-affine model and a site barrier derived
//! through MuJoCo, for the filters of `drcbf-core`.
//!
//! - [`MjcfModel`] implements [`ControlAffine`](drcbf_core::dynamics::ControlAffine)
//!   for a model whose joints are hinges, slides, balls or free joints and whose
//!   actuators are affine in their controls: state `x = (qpos, qvel)` (`nq + nv`
//!   entries), input `u = ctrl`,
//!   `f(x) = (d qpos/dt, M⁻¹(qfrc_passive − qfrc_bias + qfrc_actuator_bias))`,
//!   `g(x) = (0, M⁻¹ momentᵀ diag(gain))`, the input box from `ctrlrange` narrowed
//!   at each state by the force limits (`u ∈ [(k_lo − bias)/gain, (k_hi − bias)/gain]`
//!   for a force clipped to `[k_lo, k_hi]`, `gain > 0`).
//! - [`SiteDisc`] implements [`Barrier`](drcbf_core::barrier::Barrier): a named site,
//!   body or geom ([`PointKind`]) kept out of a disc in a plane of two world axes or
//!   out of a ball in 3-D, with the exact `qpos` gradient from the point's Jacobian.
//! - [`GeomDistance`] implements [`Barrier`](drcbf_core::barrier::Barrier) too: robot
//!   geoms ([`RobotGeomSet`]) kept a margin from a static obstacle geom by MuJoCo's
//!   signed distance (`mj_geomDistance`), the gradient from the witness points and
//!   `mj_jac`.
//!
//! What is accepted, and what is refused with a typed [`MjcfError`] naming the element:
//!
//! | element | accepted | refused |
//! |---|---|---|
//! | joints | hinge, slide, ball, free (quaternion rate `½ q ⊗ (0, ω)`) | coordinates that are not a joint's, e.g. a flex's ([`MjcfError::UnsupportedJoint`]) |
//! | actuators | `dyntype` none with `gaintype` fixed or affine and `biastype` none or affine: `motor`, `position`, `velocity`, `damper`, affine `general`; any transmission with one output | activation dynamics (`filter`, `integrator`, `cylinder`, `muscle`, …), muscle / dcmotor / so3 / pid / user gains and biases, delays, plugins, wrapped rotational servo setpoints ([`MjcfError::UnsupportedActuator`] with an [`ActuatorIssue`]) |
//! | force limits | `forcerange`, and the `actuatorfrcrange` of a joint or tendon one actuator drives, as exact state-dependent input bounds ([`ForceLimits::Exact`], default; a saturated actuator's constant force goes into `f`, its column of `g` is zero and its bounds stay `ctrlrange`); with [`ForceLimits::Ignore`]: the unclipped law | a joint / tendon `actuatorfrcrange` shared by several actuators, or on a joint moved through a tendon or site ([`MjcfError::SharedForceLimit`]); every limit with [`ForceLimits::Refuse`] ([`MjcfError::ForceLimited`]) |
//! | `ctrlrange` | `ctrllimited` → the input box; unlimited with [`MjcfOptions::unlimited_ctrl`] = `Some(b)` → `[−b, b]` | unlimited by default ([`MjcfError::UnlimitedControl`]) |
//! | constraints | contacts and limits are left out of `f` (free motion) | active equalities, friction loss unless [`MjcfOptions::ignore_constraints`] ([`MjcfError::Constraint`]) |
//!
//! A servo's bias (`−kp·l` of a position servo, `−kv·l̇` of a velocity servo) depends
//! on the state only, so it goes into `f`; the controller then commands the servo's
//! setpoint, not a force.
//!
//! Derivatives by finite differences use [`fd_step`]: `h_j = ε^{1/3} max(1, |x_j|)`
//! (`ε` the machine epsilon), the step that balances a central difference's `O(h²)`
//! truncation against its `O(ε/h)` rounding error.

mod error;
mod forces;
mod geometry;
mod joints;
mod layout;
mod limits;
mod model;
mod site;
mod tangent;

pub use error::{ActuatorIssue, MjcfError};
pub use geometry::{GeomDistance, RobotGeomSet};
pub use model::{MjcfModel, MjcfTerms};
pub use site::{PointKind, SiteDisc};

/// `ε^{1/3}` for `f64` (`ε = 2⁻⁵²`): the relative step of the central differences.
pub const FD_REL_STEP: f64 = 6.055_454_452_393_343e-6;

/// The central-difference step for a coordinate of value `x`:
/// [`FD_REL_STEP`]` · max(1, |x|)`.
pub fn fd_step(x: f64) -> f64 {
    FD_REL_STEP * x.abs().max(1.0)
}

/// What to do with actuator force limits, which make the force clipped (affine only
/// inside the limit).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ForceLimits {
    /// Exact (default): a clipped force `clip(gain(x)·u + bias(x), k_lo, k_hi)` is the
    /// state-dependent bound `u ∈ [(k_lo − bias)/gain, (k_hi − bias)/gain]` (ends
    /// swapped for `gain < 0`) intersected with `ctrlrange`, inside which the force is
    /// exactly affine ([`ControlAffine::input_bounds_at`](drcbf_core::dynamics::ControlAffine::input_bounds_at)).
    /// `[k_lo, k_hi]` is the intersection of `forcerange` with the `actuatorfrcrange`
    /// of the one tendon or joint the actuator drives (for a joint, less its
    /// actuator-level gravity compensation and over the actuator's moment). If the
    /// intersection has no interior the actuator is saturated over all of `ctrlrange`:
    /// its constant force goes into `f`, its column of `g` is zero and its bounds stay
    /// `ctrlrange`. A joint or tendon limit on the sum of several actuators' forces (or
    /// on one component of a tendon or site actuator's generalised force) is not a
    /// bound on one input and is refused ([`MjcfError::SharedForceLimit`]).
    #[default]
    Exact,
    /// Refuse models with `forcerange` on an actuator or `actuatorfrcrange` on a joint
    /// or driven tendon ([`MjcfError::ForceLimited`]).
    Refuse,
    /// Derive the unclipped model: exact while every limited force stays inside its
    /// range, an overestimate of the control authority outside.
    Ignore,
}

/// Options of [`MjcfModel::from_path_with`] and friends; the default refuses
/// everything that is not exact (and represents force limits exactly).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MjcfOptions {
    /// Force limits: exact state-dependent input bounds (default), refused or ignored.
    pub force_limits: ForceLimits,
    /// The input box `[−b, b]` of actuators without `ctrlrange`; `None` (default)
    /// refuses them.
    pub unlimited_ctrl: Option<f64>,
    /// Accept active equality constraints and friction loss and leave them out of `f`
    /// (default: refuse).
    pub ignore_constraints: bool,
}
