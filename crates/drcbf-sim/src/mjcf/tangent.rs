//! The chain rule from MuJoCo's tangent coordinates (`qvel`, in which the point
//! Jacobians are) to `qpos`, for the exact `∂h/∂qpos` of a point barrier.

use super::joints::{JointAdr, JointKind};

/// `∂h/∂qpos` from `∂h/∂δ` (`grad_v`, `nv`), `δ` MuJoCo's tangent displacement
/// (`qpos' = mj_integratePos(qpos, δ)`), into `grad_q` (`nq`).
///
/// Hinges, slides and a free joint's position: `∂δ/∂qpos = I`. A quaternion `q`: the
/// tangent of `q'` near `q` is the local rotation vector `δ = 2 log(q̂* ⊗ q̂')`
/// (`q̂ = q/‖q‖`, as MuJoCo's kinematics normalise), whose derivative at `q' = q` is
/// `∂δ/∂q' = (2/‖q‖) Im(q̂* ⊗ ·)`, i.e. the columns `−2 q̂_v/‖q‖` (for `w`) and
/// `2 (q̂_w e_k − q̂_v × e_k)/‖q‖` (for `x, y, z`); the radial direction `q` maps to 0.
pub(super) fn tangent_to_qpos(
    joints: &[JointAdr],
    qpos: &[f64],
    grad_v: &[f64],
    grad_q: &mut [f64],
) {
    for j in joints {
        let (qa, da) = match j.kind {
            JointKind::Scalar => {
                grad_q[j.qpos] = grad_v[j.dof];
                continue;
            }
            JointKind::Free => {
                grad_q[j.qpos..j.qpos + 3].copy_from_slice(&grad_v[j.dof..j.dof + 3]);
                (j.qpos + 3, j.dof + 3)
            }
            JointKind::Ball => (j.qpos, j.dof),
        };
        let e = quat_tangent_map(&qpos[qa..qa + 4]);
        for i in 0..4 {
            grad_q[qa + i] = (0..3).map(|k| grad_v[da + k] * e[k][i]).sum();
        }
    }
}

/// `∂δ/∂q` (3 × 4) at the quaternion `q` (see [`tangent_to_qpos`]).
pub(super) fn quat_tangent_map(q: &[f64]) -> [[f64; 4]; 3] {
    let norm = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let s = 2.0 / norm;
    let (w, v) = (q[0] / norm, [q[1] / norm, q[2] / norm, q[3] / norm]);
    // Column for x_k: 2 (w e_k − v × e_k)/‖q‖; v × e_k has components
    // (v × e_0) = (0, v2, −v1), (v × e_1) = (−v2, 0, v0), (v × e_2) = (v1, −v0, 0).
    [
        [-s * v[0], s * w, s * v[2], -s * v[1]],
        [-s * v[1], -s * v[2], s * w, s * v[0]],
        [-s * v[2], s * v[1], -s * v[0], s * w],
    ]
}
