//! Mismatch between the simulated robot and the controller's model, as MuJoCo effects
//! (see [`drcbf_core::scenario::Mismatch`]): the MuJoCo model is altered, the controller keeps
//! the nominal parameters.
//!
//! | knob | MuJoCo effect |
//! |---|---|
//! | `mass_scale` | `body_mass` of every robot body × s |
//! | `inertia_scale` | `body_inertia` of every robot body × s |
//! | `servo_gain_scale` | velocity actuators' `kv` (gain and velocity bias) × s |
//! | `rotor_time_constant_secs` | thrust motors become `general` actuators with `dyntype="filterexact"`, `dynprm = τ` (set on the `MjSpec` before compiling: [`filter_rotors`]) |
//! | `wheel_friction` | sliding friction of the diff-drive's wheel geoms |
//! | `linear_drag_nspm` | `dof_damping` of the translational degrees of freedom (a force `−c v` in world axes) |
//!
//! Control delay and state-estimate noise act on what the plant receives and what the
//! controller reads ([`super::Plant::set_control_delay`], the episode loop).

use mujoco_rs::prelude::{MjData, MjModel, MjSpec, MjtDyn, MjtJoint, MjtObjBase};
use mujoco_rs::wrappers::mj_editing::MjtActuator;

use super::model::{Robot, SharedModel};
use super::SimError;
use drcbf_core::scenario::Mismatch;

/// Turns every thrust motor (an actuator written as `<motor>`) of `spec` into a
/// first-order-filtered `general` actuator of time constant `tau_secs` (MuJoCo's exact
/// discretisation, `filterexact`, `dynprm[0] = τ`), so a thrust command `u` produces
/// the force `T` with `τ Ṫ = u − T`. The motor's gain 1 and no bias are kept, so the
/// nominal analytic model is unchanged. Call it on the parsed spec before compiling.
///
/// # Errors
/// [`SimError::Invalid`] if the spec has no motor actuator.
pub fn filter_rotors(spec: &mut MjSpec, tau_secs: f64, source_name: &str) -> Result<(), SimError> {
    let mut any = false;
    for a in spec.actuator_iter_mut() {
        if a.type_() != MjtActuator::mjACTUATOR_MOTOR {
            continue;
        }
        // As `<general dyntype="filterexact" dynprm="τ">` would write it: the other
        // dynamics parameters keep their defaults, gain and bias stay the motor's.
        let mut dynprm = *a.dynprm();
        dynprm[0] = tau_secs;
        a.set_type(MjtActuator::mjACTUATOR_GENERAL);
        a.set_dyntype(MjtDyn::mjDYN_FILTEREXACT);
        a.with_dynprm(dynprm);
        any = true;
    }
    if !any {
        return Err(SimError::Invalid {
            source_name: source_name.to_string(),
            element: "actuator",
            name: "thrust_r".into(),
            problem: "mismatch.rotor_time_constant_secs needs <motor> thrust actuators".into(),
        });
    }
    Ok(())
}

impl SharedModel {
    /// This model with the numeric mismatch knobs applied to a copy of its MuJoCo
    /// model; the controller's parameters stay `nominal`'s. (Rotor lag changes the
    /// actuators' dynamics, which needs [`filter_rotors`] on the spec before compiling:
    /// compile that spec, then call this on it.)
    ///
    /// # Errors
    /// [`SimError::Invalid`] when a knob has nothing to act on (no wheels, no velocity
    /// servo), and the layout errors of loading.
    pub fn with_mismatch(&self, nominal: &SharedModel, m: &Mismatch) -> Result<Self, SimError> {
        let mut model = MjModel::clone(self.model());
        let robot_root = self.index().robot_body;
        let nbody = model.nbody() as usize;
        let on_robot = |model: &MjModel, mut b: usize| {
            while b != 0 {
                if b == robot_root {
                    return true;
                }
                b = model.body_parentid()[b] as usize;
            }
            false
        };
        let robot_bodies: Vec<usize> = (1..nbody).filter(|&b| on_robot(&model, b)).collect();
        for &b in &robot_bodies {
            model.body_mass_mut()[b] *= m.mass_scale;
            for v in model.body_inertia_mut()[b].iter_mut() {
                *v *= m.inertia_scale;
            }
        }
        let invalid = |element: &'static str, name: &str, problem: &str| SimError::Invalid {
            source_name: self.source_name().to_string(),
            element,
            name: name.to_string(),
            problem: problem.to_string(),
        };
        if m.servo_gain_scale != 1.0 {
            let mut any = false;
            for &a in &self.index().actuators {
                // A velocity servo: gain kv, bias −kv·q̇ (biasprm[2] = −kv).
                let kv = model.actuator_gainprm()[a][0];
                if model.actuator_biasprm()[a][2] == -kv && kv > 0.0 {
                    // SAFETY: only a gain value changes, no index or size, so MuJoCo's
                    // invariants on the model's arrays hold.
                    unsafe { model.actuator_gainprm_mut()[a][0] = kv * m.servo_gain_scale };
                    model.actuator_biasprm_mut()[a][2] = -kv * m.servo_gain_scale;
                    any = true;
                }
            }
            if !any {
                return Err(invalid(
                    "actuator",
                    self.kind().actuators()[0],
                    "mismatch.servo_gain_scale needs velocity servos",
                ));
            }
        }
        if let Some(mu) = m.wheel_friction {
            if self.kind() != Robot::DiffDrive {
                return Err(invalid(
                    "geom",
                    "wheel_l",
                    "mismatch.wheel_friction needs wheels",
                ));
            }
            for name in super::diffdrive::WHEELS {
                let g = model
                    .name_to_id(MjtObjBase::mjOBJ_GEOM, name)
                    .ok_or_else(|| invalid("geom", name, "is missing"))?;
                model.geom_friction_mut()[g][0] = mu;
            }
        }
        if m.linear_drag_nspm != 0.0 {
            for &b in &robot_bodies {
                let jnt0 = model.body_jntadr()[b];
                let njnt = model.body_jntnum()[b];
                for j in (jnt0.max(0)..jnt0.max(0) + njnt).map(|j| j as usize) {
                    let dof = model.jnt_dofadr()[j] as usize;
                    let translational = match model.jnt_type()[j] {
                        MjtJoint::mjJNT_FREE => 0..3,
                        MjtJoint::mjJNT_SLIDE => 0..1,
                        _ => 0..0,
                    };
                    for k in translational {
                        model.dof_damping_mut()[dof + k] += m.linear_drag_nspm;
                    }
                }
            }
        }
        // MuJoCo caches quantities derived from masses and inertias at compile time
        // (e.g. the simple-body mass matrix, subtree masses): recompute them, or the
        // edits above would only partly take effect.
        {
            let mut data = MjData::try_new(&mut model).map_err(|_| SimError::Allocation {
                source_name: self.source_name().to_string(),
            })?;
            data.set_const();
        }
        SharedModel::from_model_with_nominal(model, nominal)
    }
}
