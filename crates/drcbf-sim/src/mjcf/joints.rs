//! The state layout `x = (qpos, qvel)` of hinge, slide, ball and free joints, and the
//! time derivative of `qpos` (the kinematic block of `f`).
//!
//! A hinge or slide has one `qpos` and one `qvel` entry with `q̇ = v`. A ball joint
//! has a unit quaternion `q = (w, x, y, z)` (4 `qpos`) and an angular velocity `ω`
//! (3 `qvel`) in the joint's local frame (the child body's), so
//! `q̇ = ½ q ⊗ (0, ω)`. A free joint has a world position `p` and a quaternion
//! (7 `qpos`), and `(v, ω)` (6 `qvel`): `ṗ = v` in world axes, `q̇ = ½ q ⊗ (0, ω)`
//! with `ω` in the body frame. This is the derivative at `dt = 0` of MuJoCo's
//! `mj_integratePos`, `q ← q ⊗ exp(ω dt / 2)`, which also renormalises; `½ q ⊗ (0, ω)`
//! is orthogonal to `q`, so it keeps `‖q‖` whatever its value (MuJoCo's kinematics
//! normalise the quaternion they read, so nothing else depends on `‖q‖`).

use mujoco_rs::prelude::{MjModel, MjtJoint, MjtObjBase};

use super::layout::name_of;
use super::MjcfError;

/// What a joint contributes to the state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum JointKind {
    /// Hinge or slide: one `qpos`, one `qvel`.
    Scalar,
    /// Ball: a quaternion (4 `qpos`), a local angular velocity (3 `qvel`).
    Ball,
    /// Free: world position and quaternion (7 `qpos`), world linear and local angular
    /// velocity (6 `qvel`).
    Free,
}

/// One joint's addresses in `qpos` and `qvel`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct JointAdr {
    pub(super) kind: JointKind,
    pub(super) qpos: usize,
    pub(super) dof: usize,
}

impl JointAdr {
    /// The quaternion's `qpos` address and the angular velocity's `qvel` address.
    fn quaternion(&self) -> Option<(usize, usize)> {
        match self.kind {
            JointKind::Scalar => None,
            JointKind::Ball => Some((self.qpos, self.dof)),
            JointKind::Free => Some((self.qpos + 3, self.dof + 3)),
        }
    }
}

/// The joints of `model` in model order with their names, checked to cover `qpos` and
/// `qvel` exactly (`nq` and `nv` entries); `source_name` labels errors.
pub(super) fn resolve(
    model: &MjModel,
    source_name: &str,
) -> Result<(Vec<JointAdr>, Vec<String>), MjcfError> {
    let (nq, nv) = (model.nq() as usize, model.nv() as usize);
    let mut joints = Vec::with_capacity(model.njnt() as usize);
    let mut names = Vec::with_capacity(model.njnt() as usize);
    let (mut q_next, mut v_next) = (0, 0);
    for (j, t) in model.jnt_type().iter().enumerate() {
        let (kind, dq, dv) = match t {
            MjtJoint::mjJNT_FREE => (JointKind::Free, 7, 6),
            MjtJoint::mjJNT_BALL => (JointKind::Ball, 4, 3),
            _ => (JointKind::Scalar, 1, 1),
        };
        let adr = JointAdr {
            kind,
            qpos: model.jnt_qposadr()[j] as usize,
            dof: model.jnt_dofadr()[j] as usize,
        };
        // Joints fill qpos and qvel in model order; anything else (a flex's own
        // coordinates, say) breaks the state layout.
        if adr.qpos != q_next || adr.dof != v_next {
            break;
        }
        q_next += dq;
        v_next += dv;
        joints.push(adr);
        names.push(name_of(model, MjtObjBase::mjOBJ_JOINT, j));
    }
    if q_next != nq || v_next != nv || joints.len() != model.njnt() as usize {
        return Err(MjcfError::UnsupportedJoint {
            source_name: source_name.to_string(),
            joint: format!("(nq = {nq}, nv = {nv}, {} joints)", model.njnt()),
            kind: "non-joint",
        });
    }
    Ok((joints, names))
}

/// `½ q ⊗ (0, ω)` for `q = (w, x, y, z)`.
pub(super) fn quat_rate(q: &[f64], w: &[f64]) -> [f64; 4] {
    [
        -0.5 * (q[1] * w[0] + q[2] * w[1] + q[3] * w[2]),
        0.5 * (q[0] * w[0] + q[2] * w[2] - q[3] * w[1]),
        0.5 * (q[0] * w[1] + q[3] * w[0] - q[1] * w[2]),
        0.5 * (q[0] * w[2] + q[1] * w[1] - q[2] * w[0]),
    ]
}

/// `d qpos / dt` at `(qpos, qvel)` into `out` (`nq`).
pub(super) fn qpos_rate(joints: &[JointAdr], qpos: &[f64], qvel: &[f64], out: &mut [f64]) {
    for j in joints {
        match j.kind {
            JointKind::Scalar => out[j.qpos] = qvel[j.dof],
            JointKind::Free => out[j.qpos..j.qpos + 3].copy_from_slice(&qvel[j.dof..j.dof + 3]),
            JointKind::Ball => {}
        }
        if let Some((qa, da)) = j.quaternion() {
            let r = quat_rate(&qpos[qa..qa + 4], &qvel[da..da + 3]);
            out[qa..qa + 4].copy_from_slice(&r);
        }
    }
}

/// The exact Jacobian of [`qpos_rate`] into the first `nq` rows of `jf` (`n × n`,
/// `n = nq + nv`, column `j` of the state): `∂q̇/∂v` and, for quaternions,
/// `∂(½ q ⊗ (0, ω))/∂q` (the rate is bilinear in `q` and `ω`, so both are rates at
/// basis vectors). Other entries of those rows are left alone.
pub(super) fn qpos_rate_jacobian(
    joints: &[JointAdr],
    nq: usize,
    x: &[f64],
    mut set: impl FnMut(usize, usize, f64),
) {
    let (qpos, qvel) = x.split_at(nq);
    for j in joints {
        match j.kind {
            JointKind::Scalar => set(j.qpos, nq + j.dof, 1.0),
            JointKind::Free => (0..3).for_each(|k| set(j.qpos + k, nq + j.dof + k, 1.0)),
            JointKind::Ball => {}
        }
        if let Some((qa, da)) = j.quaternion() {
            let (q, w) = (&qpos[qa..qa + 4], &qvel[da..da + 3]);
            for k in 0..3 {
                let mut e = [0.0; 3];
                e[k] = 1.0;
                let col = quat_rate(q, &e);
                (0..4).for_each(|r| set(qa + r, nq + da + k, col[r]));
            }
            for k in 0..4 {
                let mut e = [0.0; 4];
                e[k] = 1.0;
                let col = quat_rate(&e, w);
                (0..4).for_each(|r| set(qa + r, qa + k, col[r]));
            }
        }
    }
}

/// Whether the model has a ball or free joint (then `nq > nv`).
pub(super) fn has_quaternions(joints: &[JointAdr]) -> bool {
    joints.iter().any(|j| j.kind != JointKind::Scalar)
}
