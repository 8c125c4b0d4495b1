//! The wheeled differential-drive robot in MuJoCo (`models/diffdrive.xml`): layout,
//! parameters, and the map between MuJoCo's free-joint pose and the controller's
//! look-ahead state (see [`drcbf_core::dynamics::diffdrive`]).
//!
//! The chassis has a free joint `root`; it moves only through the contacts of its two
//! wheels (hinges `wheel_l`, `wheel_r`, velocity actuators of the same names) and a
//! caster with the floor. The controller's input `(v, ω)` is written as wheel speeds.

use mujoco_rs::prelude::{MjModel, MjtJoint, MjtObjBase, MjtTrn};

use super::SimError;
use drcbf_core::dynamics::DiffDriveParams;

/// Joint and actuator names of the wheels, left then right.
pub(crate) use drcbf_core::dynamics::diffdrive::WHEELS;
/// Name of the chassis' free joint.
pub(crate) const ROOT_JOINT: &str = "root";

/// Tolerance for geometric checks (m).
const TOL: f64 = 1e-9;

/// Resolved indices of the diff-drive model.
#[derive(Debug, Clone)]
pub(crate) struct DiffDriveLayout {
    /// The chassis body (owner of the free joint).
    pub(crate) body: usize,
    /// qpos address of the free joint (x, y, z, qw, qx, qy, qz).
    pub(crate) qpos: usize,
    /// dof address of the free joint (vx, vy, vz world; wx, wy, wz body frame).
    pub(crate) dof: usize,
    /// Wheel joints' dof addresses, left then right.
    pub(crate) wheel_dof: [usize; 2],
    /// Controller parameters read from the model.
    pub(crate) params: DiffDriveParams,
}

/// Yaw of a unit quaternion `(w, x, y, z)` (rotation about world z), in `(−π, π]`.
pub(crate) fn yaw_of(q: [f64; 4]) -> f64 {
    let [w, x, y, z] = q;
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

/// `yaw` moved by a multiple of 2π to lie within π of `near` (unwrapping).
pub(crate) fn unwrap_near(yaw: f64, near: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    yaw + tau * ((near - yaw) / tau).round()
}

/// Resolves the joints and reads the parameters: `(layout, qpos_adr, dof_adr)`, the
/// last two in the generic layout's shape (x, y and the yaw-carrying entries).
pub(crate) fn build(
    model: &MjModel,
    source_name: &str,
) -> Result<(DiffDriveLayout, [usize; 3], [usize; 3]), SimError> {
    let kind = "differential-drive robot";
    let missing = |element, name: &str| SimError::Missing {
        source_name: source_name.to_string(),
        element,
        name: name.to_string(),
        kind,
    };
    let invalid = |element, name: &str, problem: String| SimError::Invalid {
        source_name: source_name.to_string(),
        element,
        name: name.to_string(),
        problem,
    };
    let root = model
        .name_to_id(MjtObjBase::mjOBJ_JOINT, ROOT_JOINT)
        .ok_or_else(|| missing("joint", ROOT_JOINT))?;
    if model.jnt_type()[root] != MjtJoint::mjJNT_FREE {
        return Err(invalid(
            "joint",
            ROOT_JOINT,
            "must be a free joint (the chassis moves only through its wheels' contacts)".into(),
        ));
    }
    let body = model.jnt_bodyid()[root] as usize;
    let qpos = model.jnt_qposadr()[root] as usize;
    let dof = model.jnt_dofadr()[root] as usize;

    let mut wheel_dof = [0; 2];
    let mut wheel_y = [0.0; 2];
    let mut radius = [0.0; 2];
    for (i, name) in WHEELS.into_iter().enumerate() {
        (wheel_dof[i], wheel_y[i], radius[i]) = wheel(model, body, name, &missing, &invalid)?;
    }
    if !(wheel_y[0] > 0.0 && (wheel_y[0] + wheel_y[1]).abs() <= TOL) {
        return Err(invalid(
            "body",
            "wheel_l",
            format!(
                "wheels must sit at y = ±b/2, left at +b/2 (found {} and {})",
                wheel_y[0], wheel_y[1]
            ),
        ));
    }
    if (radius[0] - radius[1]).abs() > TOL {
        return Err(invalid(
            "geom",
            "wheel_r",
            format!("radius {} differs from wheel_l's {}", radius[1], radius[0]),
        ));
    }
    let numeric = |name: &str| -> Result<f64, SimError> {
        let id = model
            .name_to_id(MjtObjBase::mjOBJ_NUMERIC, name)
            .ok_or_else(|| missing("custom numeric", name))?;
        let adr = usize::try_from(model.numeric_adr()[id]).ok();
        adr.and_then(|a| model.numeric_data().get(a).copied())
            .ok_or_else(|| invalid("custom numeric", name, "has no data".into()))
    };
    let params = DiffDriveParams::new(
        radius[0],
        wheel_y[0] - wheel_y[1],
        numeric("lookahead_m")?,
        numeric("v_max_mps")?,
        numeric("omega_max_radps")?,
    )?;
    check_wheel_actuators(model, &params, &missing, &invalid)?;
    Ok((
        DiffDriveLayout {
            body,
            qpos,
            dof,
            wheel_dof,
            params,
        },
        [qpos, qpos + 1, qpos + 3],
        [dof, dof + 1, dof + 5],
    ))
}

type Missing<'a> = &'a dyn Fn(&'static str, &str) -> SimError;
type Invalid<'a> = &'a dyn Fn(&'static str, &str, String) -> SimError;

/// The controller's input box must map into the wheels' control range, or MuJoCo
/// would clamp the wheel speeds and the robot would not do what the filter chose.
fn check_wheel_actuators(
    model: &MjModel,
    params: &DiffDriveParams,
    missing: Missing<'_>,
    invalid: Invalid<'_>,
) -> Result<(), SimError> {
    let need = (params.v_max_mps() + 0.5 * params.track_m() * params.omega_max_radps())
        / params.wheel_radius_m();
    for name in WHEELS {
        let act = model
            .name_to_id(MjtObjBase::mjOBJ_ACTUATOR, name)
            .ok_or_else(|| missing("actuator", name))?;
        let range = model.actuator_ctrlrange()[act];
        if !model.actuator_ctrllimited()[act] || range[0] > -need || range[1] < need {
            return Err(invalid(
                "actuator",
                name,
                format!(
                    "ctrlrange {range:?} must contain ±{need} rad/s, the wheel speed of (v_max + ω_max b/2)/r"
                ),
            ));
        }
    }
    Ok(())
}

/// One wheel `name` on the chassis `body`: its hinge (axis 0 1 0, on a child body on
/// the axle), geom and actuator; `(dof address, y on the axle, radius)`.
fn wheel(
    model: &MjModel,
    body: usize,
    name: &str,
    missing: Missing<'_>,
    invalid: Invalid<'_>,
) -> Result<(usize, f64, f64), SimError> {
    let j = model
        .name_to_id(MjtObjBase::mjOBJ_JOINT, name)
        .ok_or_else(|| missing("joint", name))?;
    if model.jnt_type()[j] != MjtJoint::mjJNT_HINGE {
        return Err(invalid("joint", name, "must be a hinge".into()));
    }
    let a = model.jnt_axis()[j];
    if (a[0].abs() + (a[1] - 1.0).abs() + a[2].abs()) > TOL {
        return Err(invalid(
            "joint",
            name,
            format!("axis {a:?} must be 0 1 0 (positive spin rolls forward)"),
        ));
    }
    let wb = model.jnt_bodyid()[j] as usize;
    if model.body_parentid()[wb] as usize != body {
        return Err(invalid(
            "joint",
            name,
            "must be on a child body of the chassis".into(),
        ));
    }
    let pos = model.body_pos()[wb];
    if pos[0].abs() > TOL || pos[2].abs() > TOL {
        return Err(invalid(
            "body",
            name,
            format!("wheel body at {pos:?} must be on the chassis' y axis (the axle)"),
        ));
    }
    let g = model
        .name_to_id(MjtObjBase::mjOBJ_GEOM, name)
        .ok_or_else(|| missing("geom", name))?;
    let act = model
        .name_to_id(MjtObjBase::mjOBJ_ACTUATOR, name)
        .ok_or_else(|| missing("actuator", name))?;
    if model.actuator_trntype()[act] != MjtTrn::mjTRN_JOINT
        || model.actuator_trnid()[act][0] as usize != j
    {
        return Err(invalid(
            "actuator",
            name,
            format!("must drive joint `{name}`"),
        ));
    }

    Ok((
        model.jnt_dofadr()[j] as usize,
        pos[1],
        model.geom_size()[g][0],
    ))
}
