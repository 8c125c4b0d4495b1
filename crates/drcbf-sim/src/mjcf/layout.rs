//! Checking an MJCF against what the derived model can represent, and resolving the
//! actuators' affine force laws once.

use mujoco_rs::prelude::{MjModel, MjtBias, MjtDisableBit, MjtDyn, MjtGain, MjtObjBase, MjtTrn};

use super::joints::{self, JointAdr};
use super::limits::{self, ForceClip, UndrivenClip};
use super::{ActuatorIssue, ForceLimits, MjcfError, MjcfOptions};

/// One input `u_i`: actuator `actuator` writing `ctrl[ctrl]`, force output `out`, with
/// `force = (g0 + g1 l + g2 l̇) u + (b0 + b1 l + b2 l̇)` in the actuator length `l` and
/// velocity `l̇` (MuJoCo's `actuator_length`, `actuator_velocity`).
#[derive(Debug, Clone)]
pub(super) struct Input {
    pub(super) ctrl: usize,
    pub(super) out: usize,
    pub(super) gain: [f64; 3],
    pub(super) bias: [f64; 3],
    /// The force limits on `force` (none with [`ForceLimits::Ignore`]).
    pub(super) clip: ForceClip,
}

/// What the derived model reads from its MuJoCo model on each evaluation.
#[derive(Debug, Clone)]
pub(super) struct Layout {
    /// `qpos` entries (`nq = nv` for hinges and slides; 7 per free and 4 per ball
    /// joint against 6 and 3 `qvel`).
    pub(super) nq: usize,
    pub(super) nv: usize,
    /// Every joint's kind and addresses, in model order.
    pub(super) joints: Vec<JointAdr>,
    pub(super) inputs: Vec<Input>,
    pub(super) lo: Vec<f64>,
    pub(super) hi: Vec<f64>,
    /// Dofs whose gravity compensation MuJoCo adds to `qfrc_actuator` (joints with
    /// `actuatorgravcomp`), not to `qfrc_passive`: part of the drift.
    pub(super) actgravcomp_dofs: Vec<usize>,
    /// Limited joints no actuator drives: their generalised actuator force is clipped.
    pub(super) undriven: Vec<UndrivenClip>,
    /// Whether any input has a force limit (else the bounds are the static box).
    pub(super) limited: bool,
    pub(super) joint_names: Vec<String>,
    pub(super) actuator_names: Vec<String>,
}

/// The element's name, or `#<id>` when it has none.
pub(super) fn name_of(model: &MjModel, kind: MjtObjBase, id: usize) -> String {
    match model.id_to_name(kind, id) {
        Some(n) if !n.is_empty() => n.to_string(),
        _ => format!("#{id}"),
    }
}

fn dyn_name(t: MjtDyn) -> &'static str {
    match t {
        MjtDyn::mjDYN_NONE => "none",
        MjtDyn::mjDYN_INTEGRATOR => "integrator",
        MjtDyn::mjDYN_FILTER => "filter",
        MjtDyn::mjDYN_FILTEREXACT => "filterexact",
        MjtDyn::mjDYN_MUSCLE => "muscle",
        MjtDyn::mjDYN_DCMOTOR => "dcmotor",
        MjtDyn::mjDYN_PID => "pid",
        _ => "user",
    }
}

fn gain_name(t: MjtGain) -> &'static str {
    match t {
        MjtGain::mjGAIN_FIXED => "fixed",
        MjtGain::mjGAIN_AFFINE => "affine",
        MjtGain::mjGAIN_MUSCLE => "muscle",
        MjtGain::mjGAIN_DCMOTOR => "dcmotor",
        MjtGain::mjGAIN_SO3 => "so3",
        MjtGain::mjGAIN_PID => "pid",
        _ => "user",
    }
}

fn bias_name(t: MjtBias) -> &'static str {
    match t {
        MjtBias::mjBIAS_NONE => "none",
        MjtBias::mjBIAS_AFFINE => "affine",
        MjtBias::mjBIAS_MUSCLE => "muscle",
        MjtBias::mjBIAS_DCMOTOR => "dcmotor",
        MjtBias::mjBIAS_SO3 => "so3",
        _ => "user",
    }
}

/// Checks `model` and resolves its inputs; `source_name` labels errors.
pub(super) fn build(
    model: &MjModel,
    source_name: &str,
    options: &MjcfOptions,
) -> Result<Layout, MjcfError> {
    let src = || source_name.to_string();
    let nv = model.nv() as usize;
    if nv == 0 {
        return Err(MjcfError::Empty {
            source_name: src(),
            what: "degrees of freedom",
        });
    }
    let (joint_adr, joint_names) = joints::resolve(model, source_name)?;
    let opt = model.opt();
    if opt.disableflags & MjtDisableBit::mjDSBL_ACTUATION as i32 != 0 {
        return Err(MjcfError::ActuationDisabled { source_name: src() });
    }
    if !options.ignore_constraints {
        constraints(model, source_name)?;
    }
    let nact = model.nactuator() as usize;
    if nact == 0 {
        return Err(MjcfError::Empty {
            source_name: src(),
            what: "actuators",
        });
    }
    let mut inputs = Vec::with_capacity(nact);
    let mut lo = Vec::with_capacity(nact);
    let mut hi = Vec::with_capacity(nact);
    let mut actuator_names = Vec::with_capacity(nact);
    for a in 0..nact {
        let name = name_of(model, MjtObjBase::mjOBJ_ACTUATOR, a);
        let input = actuator(model, a).map_err(|issue| MjcfError::UnsupportedActuator {
            source_name: src(),
            actuator: name.clone(),
            issue,
        })?;
        if options.force_limits == ForceLimits::Refuse && model.actuator_forcelimited()[a] {
            let [l, h] = model.actuator_forcerange()[a];
            return Err(MjcfError::ForceLimited {
                source_name: src(),
                element: "actuator",
                name,
                lo: l,
                hi: h,
            });
        }
        let c = input.ctrl;
        let (l, h) = if model.actuator_ctrllimited()[c] {
            let [l, h] = model.actuator_ctrlrange()[c];
            (l, h)
        } else if let Some(b) = options.unlimited_ctrl {
            (-b, b)
        } else {
            return Err(MjcfError::UnlimitedControl {
                source_name: src(),
                actuator: name,
            });
        };
        lo.push(l);
        hi.push(h);
        inputs.push(input);
        actuator_names.push(name);
    }
    if options.force_limits == ForceLimits::Refuse {
        joint_and_tendon_limits(model, source_name)?;
    }
    let gravity_on = model.flg_gravcomp()
        && opt.disableflags & MjtDisableBit::mjDSBL_GRAVITY as i32 == 0
        && opt.gravity.iter().any(|g| *g != 0.0);
    let undriven = if options.force_limits == ForceLimits::Exact {
        limits::attach(model, source_name, &mut inputs, gravity_on)?
    } else {
        Vec::new()
    };
    let limited = inputs.iter().any(|i| i.clip.any());
    let actgravcomp_dofs = if gravity_on {
        (0..model.njnt() as usize)
            .filter(|&j| model.jnt_actgravcomp()[j])
            .map(|j| model.jnt_dofadr()[j] as usize)
            .collect()
    } else {
        Vec::new()
    };
    Ok(Layout {
        nq: model.nq() as usize,
        nv,
        joints: joint_adr,
        inputs,
        lo,
        hi,
        actgravcomp_dofs,
        undriven,
        limited,
        joint_names,
        actuator_names,
    })
}

/// Active equality constraints and dry friction act in free motion through the
/// constraint solver, which `f` leaves out.
fn constraints(model: &MjModel, source_name: &str) -> Result<(), MjcfError> {
    let refuse = |element, kind, id, problem| MjcfError::Constraint {
        source_name: source_name.to_string(),
        element,
        name: name_of(model, kind, id),
        problem,
    };
    if let Some(e) = model.eq_active0().iter().position(|a| *a) {
        return Err(refuse(
            "equality",
            MjtObjBase::mjOBJ_EQUALITY,
            e,
            "is active",
        ));
    }
    if let Some(d) = model.dof_frictionloss().iter().position(|f| *f > 0.0) {
        let j = model.dof_jntid()[d] as usize;
        return Err(refuse(
            "joint",
            MjtObjBase::mjOBJ_JOINT,
            j,
            "has frictionloss",
        ));
    }
    if let Some(t) = model.tendon_frictionloss().iter().position(|f| *f > 0.0) {
        return Err(refuse(
            "tendon",
            MjtObjBase::mjOBJ_TENDON,
            t,
            "has frictionloss",
        ));
    }
    Ok(())
}

/// Joint-level and tendon-level actuator force limits clip the summed actuator force.
fn joint_and_tendon_limits(model: &MjModel, source_name: &str) -> Result<(), MjcfError> {
    let limited = |element, kind, id, [lo, hi]: [f64; 2]| MjcfError::ForceLimited {
        source_name: source_name.to_string(),
        element,
        name: name_of(model, kind, id),
        lo,
        hi,
    };
    if let Some(j) = model.jnt_actfrclimited().iter().position(|l| *l) {
        let range = model.jnt_actfrcrange()[j];
        return Err(limited("joint", MjtObjBase::mjOBJ_JOINT, j, range));
    }
    for a in 0..model.nactuator() as usize {
        if model.actuator_trntype()[a] == MjtTrn::mjTRN_TENDON {
            let t = model.actuator_trnid()[a][0] as usize;
            if model.tendon_actfrclimited()[t] {
                let range = model.tendon_actfrcrange()[t];
                return Err(limited("tendon", MjtObjBase::mjOBJ_TENDON, t, range));
            }
        }
    }
    Ok(())
}

/// The affine force law of actuator `a`, or why it has none.
fn actuator(model: &MjModel, a: usize) -> Result<Input, ActuatorIssue> {
    if model.actuator_plugin()[a] >= 0 {
        return Err(ActuatorIssue::Plugin);
    }
    let dyntype = model.actuator_dyntype()[a];
    if dyntype != MjtDyn::mjDYN_NONE {
        return Err(ActuatorIssue::Dynamics(dyn_name(dyntype)));
    }
    let gaintype = model.actuator_gaintype()[a];
    let gp = model.actuator_gainprm()[a];
    let gain = match gaintype {
        MjtGain::mjGAIN_FIXED => [gp[0], 0.0, 0.0],
        MjtGain::mjGAIN_AFFINE => [gp[0], gp[1], gp[2]],
        other => return Err(ActuatorIssue::Gain(gain_name(other))),
    };
    let biastype = model.actuator_biastype()[a];
    let bp = model.actuator_biasprm()[a];
    let bias = match biastype {
        MjtBias::mjBIAS_NONE => [0.0; 3],
        MjtBias::mjBIAS_AFFINE => [bp[0], bp[1], bp[2]],
        other => return Err(ActuatorIssue::Bias(bias_name(other))),
    };
    let delay = model.actuator_delay()[a];
    if delay != 0.0 {
        return Err(ActuatorIssue::Delay(delay));
    }
    let ctrlnum = model.actuator_ctrlnum()[a];
    if ctrlnum != 1 {
        return Err(ActuatorIssue::Controls(ctrlnum.max(0) as usize));
    }
    let outnum = model.actuator_outnum()[a];
    if outnum != 1 {
        return Err(ActuatorIssue::Outputs(outnum.max(0) as usize));
    }
    let actnum = model.actuator_actnum()[a];
    if actnum != 0 {
        return Err(ActuatorIssue::Activation(actnum.max(0) as usize));
    }
    let out = model.actuator_outadr()[a] as usize;
    // MuJoCo wraps the setpoint of a servo (fixed gain kp, affine bias −kp·l) on a
    // rotational site transmission with a reference site to the nearest turn.
    let servo =
        gaintype == MjtGain::mjGAIN_FIXED && biastype == MjtBias::mjBIAS_AFFINE && gp[0] == -bp[1];
    let gear = model.actuator_gear()[out];
    let rotational_site = model.actuator_trntype()[a] == MjtTrn::mjTRN_SITE
        && model.actuator_trnid()[a][1] >= 0
        && gear[..3].iter().all(|g| *g == 0.0);
    if servo && rotational_site {
        return Err(ActuatorIssue::WrappedSetpoint);
    }
    let group = model.actuator_group()[a];
    if (0..31).contains(&group) && model.opt().disableactuator & (1 << group) != 0 {
        return Err(ActuatorIssue::DisabledGroup(group));
    }
    Ok(Input {
        ctrl: model.actuator_ctrladr()[a] as usize,
        out,
        gain,
        bias,
        clip: ForceClip::default(),
    })
}
