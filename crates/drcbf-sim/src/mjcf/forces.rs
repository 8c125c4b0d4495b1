//! The generalised forces of the derived model, read from one `MjData` after MuJoCo's
//! position and velocity stages, and `M⁻¹` through `mj_solveM`.

use std::os::raw::c_int;
use std::sync::Arc;

use mujoco_rs::mujoco_c::{mjData, mjModel, mj_solveM};
use mujoco_rs::prelude::{MjData, MjModel};

use super::layout::Layout;
use super::limits::Law;

/// Position stage at `q` (kinematics, `M` and its factorisation, transmissions).
pub(super) fn set_position(d: &mut MjData<Arc<MjModel>>, q: &[f64]) {
    d.qpos_mut().copy_from_slice(q);
    d.fwd_position();
}

/// Velocity stage at `v` (actuator velocities, passive and bias forces).
pub(super) fn set_velocity(d: &mut MjData<Arc<MjModel>>, v: &[f64]) {
    d.qvel_mut().copy_from_slice(v);
    d.fwd_velocity();
}

/// The sparse actuator moment row `out`: `(dof, moment)` pairs.
pub(super) fn moment_row(
    d: &MjData<Arc<MjModel>>,
    out: usize,
) -> impl Iterator<Item = (usize, f64)> + '_ {
    let adr = d.moment_rowadr()[out] as usize;
    let nnz = d.moment_rownnz()[out] as usize;
    let cols = &d.moment_colind()[adr..adr + nnz];
    let vals = &d.actuator_moment()[adr..adr + nnz];
    cols.iter().zip(vals).map(|(c, v)| (*c as usize, *v))
}

/// The force law of input `a` at the loaded state: `gain(l, l̇) u + bias(l, l̇)` on its
/// bounds, or the constant force of a saturated actuator (see `limits`).
pub(super) fn input_law(d: &MjData<Arc<MjModel>>, layout: &Layout, a: usize) -> Law {
    let input = &layout.inputs[a];
    let o = input.out;
    let (l, v) = (d.actuator_length()[o], d.actuator_velocity()[o]);
    let gain = input.gain[0] + input.gain[1] * l + input.gain[2] * v;
    let bias = input.bias[0] + input.bias[1] * l + input.bias[2] * v;
    let gravcomp = input
        .clip
        .joint
        .as_ref()
        .map_or(0.0, |j| d.qfrc_gravcomp()[j.dof]);
    input
        .clip
        .law(gain, bias, [layout.lo[a], layout.hi[a]], gravcomp)
}

/// `qfrc_actuator_bias`: `Σ_a momentᵀ_a (b0 + b1 l + b2 l̇)` (a saturated actuator's
/// constant force in place of its bias) plus actuator-level gravity compensation
/// (clipped on a limited joint no actuator drives), into `out` (`nv`, overwritten).
pub(super) fn actuator_bias_force(d: &MjData<Arc<MjModel>>, layout: &Layout, out: &mut [f64]) {
    out.fill(0.0);
    for a in 0..layout.inputs.len() {
        let b = match input_law(d, layout, a) {
            Law::Affine { bias, .. } => bias,
            Law::Saturated { force } => force,
        };
        for (dof, r) in moment_row(d, layout.inputs[a].out) {
            out[dof] += r * b;
        }
    }
    let gravcomp = d.qfrc_gravcomp();
    for &dof in &layout.actgravcomp_dofs {
        out[dof] += gravcomp[dof];
    }
    for u in &layout.undriven {
        out[u.dof] = out[u.dof].clamp(u.range[0], u.range[1]);
    }
}

/// The generalised drift force `qfrc_passive − qfrc_bias + qfrc_actuator_bias` into
/// `out` (`nv`).
pub(super) fn drift_force(d: &MjData<Arc<MjModel>>, layout: &Layout, out: &mut [f64]) {
    actuator_bias_force(d, layout, out);
    for ((o, p), b) in out.iter_mut().zip(d.qfrc_passive()).zip(d.qfrc_bias()) {
        *o += p - b;
    }
}

/// Row `a` of `rows` (`m × nv`, row-major): `gain_a(l, l̇) · moment_a` (zero for a
/// saturated actuator).
pub(super) fn actuation_rows(d: &MjData<Arc<MjModel>>, layout: &Layout, rows: &mut [f64]) {
    let nv = layout.nv;
    rows.fill(0.0);
    for a in 0..layout.inputs.len() {
        let Law::Affine { gain, .. } = input_law(d, layout, a) else {
            continue;
        };
        for (dof, r) in moment_row(d, layout.inputs[a].out) {
            rows[a * nv + dof] += gain * r;
        }
    }
}

/// The input bounds at the loaded state into `lo`, `hi` (`m` each).
pub(super) fn input_bounds(
    d: &MjData<Arc<MjModel>>,
    layout: &Layout,
    lo: &mut [f64],
    hi: &mut [f64],
) {
    for a in 0..layout.inputs.len() {
        (lo[a], hi[a]) = match input_law(d, layout, a) {
            Law::Affine { lo, hi, .. } => (lo, hi),
            Law::Saturated { .. } => (layout.lo[a], layout.hi[a]),
        };
    }
}

/// `x = M⁻¹ y` for `n` row vectors of length `nv`, with the factorisation of the last
/// position stage.
pub(super) fn solve(d: &mut MjData<Arc<MjModel>>, x: &mut [f64], y: &[f64], n: usize) {
    let nv = d.model().ffi().nv as usize;
    assert!(
        x.len() >= n * nv && y.len() >= n * nv,
        "solve buffers too small"
    );
    let m: *const mjModel = d.model().ffi();
    // SAFETY: `m` and the data are live for the call (the data owns an `Arc` of the
    // model); `x` and `y` hold `n · nv` entries (checked above) and do not alias;
    // `qLD` was computed by `mj_fwdPosition` for the loaded positions.
    unsafe {
        let dp: *mut mjData = d.ffi_mut();
        mj_solveM(m, dp, x.as_mut_ptr(), y.as_ptr(), n as c_int);
    }
}
