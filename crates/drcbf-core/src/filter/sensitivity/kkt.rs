//! The sensitivity's driver: active set, KKT factorisation, one right-hand side
//! per direction, and the nominal-input path of `none` / fallback.

use nalgebra::DMatrix;

use super::{ColumnSource, Dir, FilterSensitivity, LastKind, SensWork};
use crate::filter::config::{FilterError, FilterKind, Objective};
use crate::filter::params::Slot;
use crate::filter::SafetyFilter;

/// Dual threshold of the strongly active set, relative to `max(1, ‖y‖∞)`.
const DUAL_TOL: f64 = 1e-9;
/// A row is tight when `|b − aᵀz| ≤ TIGHT_TOL·(1 + |b| + Σ|a_c z_c|)`.
const TIGHT_TOL: f64 = 1e-9;
/// A pivot below `PIVOT_TOL·max|K|` makes the KKT matrix singular.
const PIVOT_TOL: f64 = 1e-13;
/// The proximal weight on curvature-free variables the active rows leave free,
/// relative to the largest curvature.
const PROX: f64 = 1e-10;

fn reshape(mat: &mut DMatrix<f64>, r: usize, c: usize) {
    if mat.shape() != (r, c) {
        *mat = DMatrix::zeros(r, c);
    } else {
        mat.fill(0.0);
    }
}

/// The whole sensitivity of the last step (the workspace is restored by the
/// caller).
pub(super) fn run(
    f: &mut SafetyFilter,
    w: &mut SensWork,
    sens: &mut FilterSensitivity,
) -> Result<(), FilterError> {
    let l = f.layout;
    let (n, m) = (f.model.state_dim(), l.m);
    w.x0.copy_from_slice(&f.last.x);
    w.un0.copy_from_slice(&f.last.u_nom);
    f.theta_slots(&mut w.slots);
    let p = if sens.skip_theta { 0 } else { w.slots.len() };
    reshape(&mut sens.du_dx, m, n);
    reshape(&mut sens.du_dunom, m, m);
    reshape(&mut sens.du_dtheta, m, p);
    let fl = &mut sens.flags;
    fl.weakly_active_rows = 0;
    fl.free_variables = 0;
    fl.box_active = false;
    fl.nonunique_var = f.last.nonunique;
    fl.relaxed = f.last.kind == LastKind::Relaxed;
    fl.fallback = f.last.kind == LastKind::Fallback;
    fl.unfiltered = f.last.kind == LastKind::Unfiltered;
    fl.x_columns.clear();
    fl.x_columns.resize(n, ColumnSource::Exact);
    fl.theta_columns.clear();
    fl.theta_columns.resize(p, ColumnSource::Exact);
    if matches!(f.last.kind, LastKind::Unfiltered | LastKind::Fallback) {
        return nominal(f, w, sens);
    }
    let relaxed = f.last.kind == LastKind::Relaxed;
    let extra = if relaxed { l.n_obs } else { 0 };
    let (nz, nr) = (l.n_hard() + extra, l.m_hard() + extra);
    if f.ws.z.len() != nz || f.ws.y.len() != nr {
        return Err(FilterError::Sensitivity(format!(
            "the step's QP answer has {} variables and {} duals, the QP {nz} and {nr}",
            f.ws.z.len(),
            f.ws.y.len()
        )));
    }
    w.z[..nz].copy_from_slice(&f.ws.z);
    w.y[..nr].copy_from_slice(&f.ws.y);
    f.data_into(&w.x0, &w.un0, relaxed, &mut w.base, &mut w.diag)?;
    let k = active_set(f, w, sens, nz, nr);
    let dim = nz + k;
    assemble(w, nz, dim);
    if lu_factor(&mut w.kkt[..dim * dim], dim, &mut w.perm[..dim]).is_err() {
        // A direction of the curvature-free variables that no active row fixes:
        // `cvar-cbc`'s η when (1 − α)N samples exactly are in the tail (any η
        // between two order statistics is optimal; `u` is unique). A tiny proximal
        // term on those variables picks the least-change one; `u` moves by
        // O(PROX) relative.
        assemble(w, nz, dim);
        let scale = w.base.pd[..nz].iter().fold(1.0_f64, |a, v| a.max(v.abs()));
        for c in 0..nz {
            if w.base.pd[c] == 0.0 && !w.fixed[c] {
                w.kkt[c * dim + c] = PROX * scale;
            }
        }
        lu_factor(&mut w.kkt[..dim * dim], dim, &mut w.perm[..dim]).map_err(|piv| {
            FilterError::Sensitivity(format!(
                "singular KKT matrix (relative pivot {piv:.1e}): the active rows are linearly dependent at this point"
            ))
        })?;
        sens.flags.nonunique_var = true;
    }
    // Pass 1, the closed forms (they read the workspace at the base point);
    // pass 2, the differenced columns (which move it).
    let x_exact = !sens.differenced_only
        && f.x_exact_possible()
        && match f.base_hessians(w)? {
            Some(nonunique) => {
                sens.flags.nonunique_var |= nonunique;
                true
            }
            None => false,
        };
    for pass in 0..2 {
        for i in 0..n {
            if x_exact != (pass == 0) {
                continue;
            }
            let src = if x_exact {
                f.exact_x_data(w, i)
            } else {
                f.diff_data(w, Dir::X(i), relaxed)?
            };
            sens.flags.x_columns[i] = src;
            solve_into(w, nz, dim, m, &mut sens.du_dx, i);
        }
        for t in 0..p {
            let exact = !sens.differenced_only && exact_theta(f, w, t, relaxed);
            if exact != (pass == 0) {
                continue;
            }
            // `exact_theta` wrote the exact data; the others are differenced.
            let src = if exact {
                ColumnSource::Exact
            } else {
                f.diff_data(w, Dir::Theta(t), relaxed)?
            };
            sens.flags.theta_columns[t] = src;
            solve_into(w, nz, dim, m, &mut sens.du_dtheta, t);
        }
        if pass == 0 {
            if let Objective::MinNorm = f.cfg.objective {
                for i in 0..m {
                    w.d.clear();
                    w.d.q[i] = -2.0;
                    solve_into(w, nz, dim, m, &mut sens.du_dunom, i);
                }
            }
        }
    }
    Ok(())
}

/// The strongly active rows into `w.act` (their count returned); tight rows with
/// dual ≈ 0 counted as weakly active; variables without curvature or an active
/// row marked fixed.
fn active_set(
    f: &SafetyFilter,
    w: &mut SensWork,
    sens: &mut FilterSensitivity,
    nz: usize,
    nr: usize,
) -> usize {
    let l = f.layout;
    let ymax = w.y[..nr].iter().fold(0.0_f64, |a, v| a.max(v.abs()));
    let tol_y = DUAL_TOL * ymax.max(1.0);
    w.act.clear();
    let (box0, box1) = (l.row_box0(), l.row_box0() + 2 * l.m);
    for r in 0..nr {
        let (mut az, mut mag) = (0.0, 0.0);
        for c in 0..nz {
            let t = w.base.a[(r, c)] * w.z[c];
            az += t;
            mag += t.abs();
        }
        if w.y[r] > tol_y {
            w.act.push(r);
            sens.flags.box_active |= (box0..box1).contains(&r);
        } else if (w.base.b[r] - az).abs() <= TIGHT_TOL * (1.0 + w.base.b[r].abs() + mag) {
            sens.flags.weakly_active_rows += 1;
        }
    }
    for c in 0..nz {
        w.fixed[c] = w.base.pd[c] == 0.0 && w.act.iter().all(|&r| w.base.a[(r, c)] == 0.0);
        sens.flags.free_variables += w.fixed[c] as u32;
    }
    w.act.len()
}

/// `K = [P A_Eᵀ; A_E 0]` (row-major, `dim²`), a fixed variable's row the identity.
fn assemble(w: &mut SensWork, nz: usize, dim: usize) {
    let kk = &mut w.kkt[..dim * dim];
    kk.fill(0.0);
    for c in 0..nz {
        kk[c * dim + c] = if w.fixed[c] { 1.0 } else { w.base.pd[c] };
    }
    for (e, &r) in w.act.iter().enumerate() {
        for c in 0..nz {
            let a = w.base.a[(r, c)];
            kk[c * dim + nz + e] = a;
            kk[(nz + e) * dim + c] = a;
        }
    }
}

/// The right-hand side of the data derivative `w.d`, solved; `du` into column
/// `col` of `out`.
fn solve_into(
    w: &mut SensWork,
    nz: usize,
    dim: usize,
    m: usize,
    out: &mut DMatrix<f64>,
    col: usize,
) {
    let d = &w.d;
    for c in 0..nz {
        w.rhs[c] = if w.fixed[c] {
            0.0
        } else {
            let mut s = -d.pd[c] * w.z[c] - d.q[c];
            for &r in &w.act {
                s -= d.a[(r, c)] * w.y[r];
            }
            s
        };
    }
    for (e, &r) in w.act.iter().enumerate() {
        let mut s = d.b[r];
        for c in 0..nz {
            s -= d.a[(r, c)] * w.z[c];
        }
        w.rhs[nz + e] = s;
    }
    lu_solve(&w.kkt[..dim * dim], dim, &w.perm[..dim], &mut w.rhs[..dim]);
    for k in 0..m {
        out[(k, col)] = w.rhs[k];
    }
}

/// Writes the exact data derivative of θ-slot `t` into `w.d` when it has a
/// closed form (gains on rows whose gain multiplies their value, CLF weights,
/// slack penalty); `false` (nothing written) when it is differenced.
fn exact_theta(f: &SafetyFilter, w: &mut SensWork, t: usize, relaxed: bool) -> bool {
    let l = f.layout;
    let slot = w.slots[t];
    let d = &mut w.d;
    let gain_row = |j: usize, d: &mut super::QpData| {
        d.clear();
        d.b[l.row_barrier0() + j] = -f.ws.rows[j].value;
    };
    match slot {
        Slot::K1(j)
            if f.degree == 1 && matches!(f.cfg.kind, FilterKind::Cbf | FilterKind::DrCbf) =>
        {
            gain_row(j, d)
        }
        Slot::K2(j)
            if matches!(
                f.cfg.kind,
                FilterKind::Cbf | FilterKind::HoDrCbfExact | FilterKind::HoDrCbfApprox
            ) =>
        {
            gain_row(j, d)
        }
        Slot::Qu(i) => {
            d.clear();
            d.pd[i] = 2.0;
        }
        Slot::QDelta => {
            d.clear();
            d.pd[l.delta()] = 2.0;
        }
        Slot::Rate => {
            d.clear();
            d.b[l.row_clf()] = -0.5 * f.ws.e.norm_squared();
        }
        Slot::SlackPenalty => {
            d.clear();
            if relaxed {
                for j in 0..l.n_obs {
                    d.pd[l.slack(j)] = 2.0;
                    d.q[l.slack(j)] = 1.0;
                }
            }
        }
        _ => return false,
    }
    true
}

/// `none` and fallback: `u = clamp(u_nom(x, θ), u_lo(x), u_hi(x))`. `∂u/∂u_nom`
/// is 1 on the inputs strictly inside the box (min-norm; 0 for the CLF objective's
/// own nominal); the x and θ columns are central differences of the clamped
/// nominal (exactly 0 for the caller's nominal and a static box).
fn nominal(
    f: &mut SafetyFilter,
    w: &mut SensWork,
    sens: &mut FilterSensitivity,
) -> Result<(), FilterError> {
    let m = f.layout.m;
    let clf = matches!(f.cfg.objective, Objective::Clf { .. });
    f.load_state(&w.x0, Some(&w.un0))?;
    for i in 0..m {
        let (lo, hi, u) = (f.u_lo[i], f.u_hi[i], f.ws.u_nom[i]);
        let inside = lo < u && u < hi;
        sens.flags.box_active |= !inside;
        if !clf && inside {
            sens.du_dunom[(i, i)] = 1.0;
        }
    }
    let n = w.x0.len();
    for i in 0..n {
        let src = nominal_column(f, w, Dir::X(i), w.x0[i], &mut sens.du_dx, i)?;
        sens.flags.x_columns[i] = if clf { ColumnSource::Central } else { src };
    }
    if clf && !sens.skip_theta {
        for t in 0..w.slots.len() {
            if matches!(w.slots[t], Slot::Qu(_) | Slot::QDelta | Slot::Rate) {
                let v0 = f.theta_get(w.slots[t]);
                nominal_column(f, w, Dir::Theta(t), v0, &mut sens.du_dtheta, t)?;
                sens.flags.theta_columns[t] = ColumnSource::Central;
            }
        }
    }
    Ok(())
}

/// One column of the clamped nominal by central differences.
fn nominal_column(
    f: &mut SafetyFilter,
    w: &mut SensWork,
    dir: Dir,
    v0: f64,
    out: &mut DMatrix<f64>,
    col: usize,
) -> Result<ColumnSource, FilterError> {
    let h = super::step_of(v0);
    let m = f.layout.m;
    let mut moved = false;
    for (sign, plus) in [(1.0, true), (-1.0, false)] {
        if f.shift(w, dir, v0, sign * h).is_err() {
            return Err(FilterError::Sensitivity(format!(
                "cannot perturb direction {dir:?} from {v0}"
            )));
        }
        let xs = std::mem::take(&mut w.xs);
        let r = f.load_state(&xs, Some(&w.un0));
        w.xs = xs;
        f.unshift(w, dir, v0);
        r?;
        let buf = if plus { &mut w.u_plus } else { &mut w.u_minus };
        for (i, b) in buf.iter_mut().enumerate().take(m) {
            *b = f.ws.u_nom[i].clamp(f.u_lo[i], f.u_hi[i]);
        }
    }
    for i in 0..m {
        let d = (w.u_plus[i] - w.u_minus[i]) / (2.0 * h);
        moved |= d != 0.0;
        out[(i, col)] = d;
    }
    Ok(if moved {
        ColumnSource::Central
    } else {
        ColumnSource::Exact
    })
}

/// In-place LU with partial pivoting of the row-major `d × d` matrix `k`; the
/// pivot rows into `perm`. `Err(relative pivot)` when singular.
pub(super) fn lu_factor(k: &mut [f64], d: usize, perm: &mut [usize]) -> Result<(), f64> {
    let scale = k
        .iter()
        .fold(0.0_f64, |a, v| a.max(v.abs()))
        .max(f64::MIN_POSITIVE);
    for c in 0..d {
        let (mut p, mut best) = (c, k[c * d + c].abs());
        for r in c + 1..d {
            let v = k[r * d + c].abs();
            if v > best {
                best = v;
                p = r;
            }
        }
        if best.is_nan() || best <= PIVOT_TOL * scale {
            return Err(best / scale);
        }
        perm[c] = p;
        if p != c {
            for j in 0..d {
                k.swap(c * d + j, p * d + j);
            }
        }
        let piv = k[c * d + c];
        for r in c + 1..d {
            let fac = k[r * d + c] / piv;
            k[r * d + c] = fac;
            if fac != 0.0 {
                for j in c + 1..d {
                    k[r * d + j] -= fac * k[c * d + j];
                }
            }
        }
    }
    Ok(())
}

/// Solves with the factors of [`lu_factor`], `b` overwritten by the solution.
pub(super) fn lu_solve(k: &[f64], d: usize, perm: &[usize], b: &mut [f64]) {
    for (c, &p) in perm.iter().enumerate().take(d) {
        b.swap(c, p);
    }
    for r in 0..d {
        let mut s = b[r];
        for j in 0..r {
            s -= k[r * d + j] * b[j];
        }
        b[r] = s;
    }
    for r in (0..d).rev() {
        let mut s = b[r];
        for j in r + 1..d {
            s -= k[r * d + j] * b[j];
        }
        b[r] = s / k[r * d + r];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lu_solves_a_pivoting_system_and_refuses_a_singular_one() {
        // [[0, 2, 1], [1, 1, 0], [3, 0, 1]] x = [5, 3, 6] has x = (1.5, 1.5, 1.5).
        let mut k = vec![0.0, 2.0, 1.0, 1.0, 1.0, 0.0, 3.0, 0.0, 1.0];
        let mut perm = vec![0; 3];
        lu_factor(&mut k, 3, &mut perm).unwrap();
        let mut b = vec![4.5, 3.0, 6.0];
        lu_solve(&k, 3, &perm, &mut b);
        for v in b {
            assert!((v - 1.5).abs() < 1e-14, "{v}");
        }
        let mut s = vec![1.0, 2.0, 2.0, 4.0];
        assert!(lu_factor(&mut s, 2, &mut perm).is_err());
    }
}
