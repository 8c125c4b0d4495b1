//! A small dense QP over Clarabel, built once and updated in place.
//!
//! ```text
//! minimise   ½ zᵀ P z + qᵀ z
//! subject to A z + s = b,   s ≥ 0         (every row is an inequality  a_iᵀ z ≤ b_i)
//! ```
//!
//! `P` is diagonal and `A` has a fixed pattern (dense unless a pattern is given), so
//! the sparsity pattern never changes and Clarabel's in-place updates (`update_P`,
//! `update_q`, `update_A`, `update_b`) stay legal from one control step to the next
//! (presolve and zero-dropping are off for that reason).
//!
//! With [`QpSolver::ActiveSet`] (the default of the filters) a strictly convex QP
//! (every diagonal entry of `P` positive) is first solved exactly by the dense
//! active-set method of [`super::active_set`]; Clarabel solves only what that
//! method does not answer with a checked solution or certificate, and every QP
//! whose `P` has zero entries (the `cvar-cbc` rows).

use std::time::{Duration, Instant};

use clarabel::algebra::CscMatrix;
use serde::{Deserialize, Serialize};

use super::active_set::{ActiveSetQp, ActiveSetVerdict};
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

/// What a QP solve produced. The solution is only reachable when there is one.
#[derive(Debug, Clone, PartialEq)]
pub enum QpOutcome {
    /// Solved (or solved to reduced accuracy): primal `z`, duals `y ≥ 0` of the rows.
    Solved {
        /// Primal solution.
        z: Vec<f64>,
        /// Dual multipliers of the rows (≥ 0; > 0 on active rows).
        y: Vec<f64>,
        /// `true` for Clarabel's `AlmostSolved`.
        reduced_accuracy: bool,
    },
    /// The rows admit no point (Clarabel's primal infeasibility certificate).
    Infeasible,
    /// Clarabel stopped without a solution (iterations, numerical error, …).
    Failed(String),
}

/// What [`DenseQp::solve_in_place`] concluded; a solution stays in the QP
/// ([`DenseQp::solution`]).
#[derive(Debug, Clone, PartialEq)]
pub enum QpStatus {
    /// Solved (or, `reduced_accuracy`, Clarabel's `AlmostSolved`).
    Solved {
        /// `true` for Clarabel's `AlmostSolved`.
        reduced_accuracy: bool,
    },
    /// The rows admit no point.
    Infeasible,
    /// Clarabel stopped without a solution (iterations, numerical error, …).
    Failed(String),
}

/// Which solver a [`DenseQp`] tries first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum QpSolver {
    /// The exact dense active-set method for strictly convex QPs, Clarabel for the
    /// rest and for anything it leaves unanswered.
    #[default]
    ActiveSet,
    /// Clarabel's interior-point method for every QP (the reference).
    Clarabel,
}

impl QpSolver {
    /// The name used in files and diagnostics.
    pub fn name(self) -> &'static str {
        match self {
            QpSolver::ActiveSet => "active-set",
            QpSolver::Clarabel => "clarabel",
        }
    }
}

/// Statistics of the last solve.
#[derive(Debug, Clone, Copy, Default)]
pub struct QpStats {
    /// Iterations: active-set NNLS steps, or Clarabel's interior-point iterations.
    pub iterations: u32,
    /// Wall time of setup (if rebuilt) plus solve.
    pub time: Duration,
    /// Which solver produced the answer.
    pub solver: QpSolver,
}

/// A dense QP of fixed size `n` variables × `m` inequality rows.
pub struct DenseQp {
    n: usize,
    m: usize,
    /// Diagonal of P (every cost here is separable; a diagonal P keeps the KKT
    /// system sparse when the `cvar-cbc` rows add hundreds of variables).
    p_upper: Vec<f64>,
    q: Vec<f64>,
    /// A column-major (`m·n` entries).
    a: Vec<f64>,
    b: Vec<f64>,
    p_csc: CscMatrix<f64>,
    a_csc: CscMatrix<f64>,
    /// Dense index (`col·m + row`) of each stored entry of `A`, in CSC order.
    a_gather: Vec<usize>,
    /// Which dense entries are stored.
    a_mask: Vec<bool>,
    solver: Option<DefaultSolver<f64>>,
    /// The active-set workspace when that solver is tried first.
    active: Option<ActiveSetQp>,
    /// Solves the active-set method handed to Clarabel.
    handed_over: u64,
    reuse: bool,
    /// Clarabel at tight tolerances ([`DenseQp::with_tight_tolerances`]).
    tight: bool,
    p_dirty: bool,
    stats: QpStats,
    /// The last solution: primal `z` and row duals `y`.
    z: Vec<f64>,
    y: Vec<f64>,
}

impl std::fmt::Debug for DenseQp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DenseQp")
            .field("n", &self.n)
            .field("m", &self.m)
            .field("reuse", &self.reuse)
            .field("active_set", &self.active.is_some())
            .finish()
    }
}

fn settings(tight: bool) -> DefaultSettings<f64> {
    let mut b = DefaultSettingsBuilder::default();
    b.verbose(false)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .max_iter(100);
    if tight {
        // The reference of an exact solver: Clarabel's default 1e-8 gap leaves
        // 1e-5-size errors in u when a slack penalty of 1e4 dominates the cost.
        b.tol_gap_abs(1e-10)
            .tol_gap_rel(1e-10)
            .tol_feas(1e-10)
            .tol_ktratio(1e-8)
            .max_iter(200);
    }
    b.build().unwrap_or_default()
}

impl DenseQp {
    /// A QP with `n` variables and `m` rows, all data zero. With `reuse`, the
    /// Clarabel solver is built on the first solve and updated in place afterwards.
    pub fn new(n: usize, m: usize, reuse: bool) -> Self {
        Self::with_pattern(n, m, reuse, |_, _| true)
    }

    /// A QP whose `A` stores only the entries where `pattern(row, col)` holds (the
    /// others must stay zero): large structured programs (e.g. the `cvar-cbc` rows)
    /// then factor sparse. The pattern is fixed for the solver's life.
    pub fn with_pattern(
        n: usize,
        m: usize,
        reuse: bool,
        pattern: impl Fn(usize, usize) -> bool,
    ) -> Self {
        let mut colptr = Vec::with_capacity(n + 1);
        let mut rowval = Vec::new();
        let mut a_gather = Vec::new();
        colptr.push(0);
        for col in 0..n {
            for row in 0..m {
                if pattern(row, col) {
                    rowval.push(row);
                    a_gather.push(col * m + row);
                }
            }
            colptr.push(rowval.len());
        }
        let nnz = rowval.len();
        let mut a_mask = vec![false; m * n];
        for &k in &a_gather {
            a_mask[k] = true;
        }
        Self {
            n,
            m,
            p_upper: vec![0.0; n],
            q: vec![0.0; n],
            a: vec![0.0; m * n],
            b: vec![0.0; m],
            p_csc: CscMatrix::new(n, n, (0..=n).collect(), (0..n).collect(), vec![0.0; n]),
            a_csc: CscMatrix::new(m, n, colptr, rowval, vec![0.0; nnz]),
            a_gather,
            a_mask,
            solver: None,
            active: None,
            handed_over: 0,
            reuse,
            tight: false,
            p_dirty: true,
            stats: QpStats::default(),
            z: vec![0.0; n],
            y: vec![0.0; m],
        }
    }

    /// Tries [`QpSolver::ActiveSet`] first (when `P` is positive definite at the
    /// solve) or solves every QP with Clarabel.
    pub fn with_solver(mut self, solver: QpSolver) -> Self {
        self.active = match solver {
            QpSolver::ActiveSet => Some(ActiveSetQp::new(self.n, self.m)),
            QpSolver::Clarabel => None,
        };
        self
    }

    /// Clarabel to a gap and feasibility of 1e-10 instead of its default 1e-8, and
    /// its answer polished on the active rows it identifies (for QPs that serve as
    /// the reference of an exact method; see [`DenseQp::solve`]).
    pub fn with_tight_tolerances(mut self, tight: bool) -> Self {
        self.tight = tight;
        self
    }

    /// Solves that the active-set method left to Clarabel (no checked answer).
    pub fn handed_over(&self) -> u64 {
        self.handed_over
    }

    /// Number of variables.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Number of rows.
    pub fn m(&self) -> usize {
        self.m
    }

    /// Sets the diagonal entry `P[i][i]`.
    pub fn set_p_diag(&mut self, i: usize, v: f64) {
        if self.p_upper[i] != v {
            self.p_upper[i] = v;
            self.p_dirty = true;
        }
    }

    /// Sets the linear cost.
    pub fn q_mut(&mut self) -> &mut [f64] {
        &mut self.q
    }

    /// Sets `A[row][col]`.
    pub fn set_a(&mut self, row: usize, col: usize, v: f64) {
        let k = col * self.m + row;
        debug_assert!(
            self.a_mask[k] || v == 0.0,
            "A[{row}][{col}] is outside the pattern"
        );
        self.a[k] = v;
    }

    /// Clears row `row` of `A`.
    pub fn clear_row(&mut self, row: usize) {
        for col in 0..self.n {
            self.a[col * self.m + row] = 0.0;
        }
    }

    /// Sets `b[row]`.
    pub fn set_b(&mut self, row: usize, v: f64) {
        self.b[row] = v;
    }

    /// Row `row` of `A` times `z`.
    pub fn row_dot(&self, row: usize, z: &[f64]) -> f64 {
        (0..self.n).map(|c| self.a[c * self.m + row] * z[c]).sum()
    }

    /// `b[row]`.
    pub fn b(&self, row: usize) -> f64 {
        self.b[row]
    }

    /// Statistics of the last solve.
    pub fn stats(&self) -> QpStats {
        self.stats
    }

    /// Solves the current data. With tight tolerances a Clarabel answer is
    /// polished: the equality-constrained KKT system on its active rows is solved
    /// exactly and kept when it meets every KKT condition to ~1e-10 relative.
    pub fn solve(&mut self) -> QpOutcome {
        match self.solve_in_place() {
            QpStatus::Solved { reduced_accuracy } => QpOutcome::Solved {
                z: self.z.clone(),
                y: self.y.clone(),
                reduced_accuracy,
            },
            QpStatus::Infeasible => QpOutcome::Infeasible,
            QpStatus::Failed(r) => QpOutcome::Failed(r),
        }
    }

    /// `z` and the row duals `y` of the last [`QpStatus::Solved`].
    pub fn solution(&self) -> (&[f64], &[f64]) {
        (&self.z, &self.y)
    }

    /// [`DenseQp::solve`] with the solution kept in the QP ([`Self::solution`]):
    /// the active-set path does not allocate; Clarabel's does.
    pub fn solve_in_place(&mut self) -> QpStatus {
        let t0 = Instant::now();
        if let Some(status) = self.try_active_set(t0) {
            return status;
        }
        if let Err(failed) = self.prepare_clarabel(t0) {
            return failed;
        }
        self.p_dirty = false;
        let Some(solver) = self.solver.as_mut() else {
            return QpStatus::Failed("no solver".into());
        };
        solver.solve();
        let sol = &solver.solution;
        self.stats = QpStats {
            iterations: sol.iterations,
            time: t0.elapsed(),
            solver: QpSolver::Clarabel,
        };
        let out = match sol.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {
                // A reference run is polished: an interior point stops at a duality
                // gap relative to the cost, which the relaxed QP's slack penalty
                // makes large in absolute terms (up to 2e-3 in u at a 1e-10 gap on
                // the cvar-cbc agreement test).
                let polished = if self.tight {
                    polish(
                        &self.p_upper,
                        &self.q,
                        &self.a,
                        &self.b,
                        &sol.x,
                        &sol.z,
                        &sol.s,
                    )
                } else {
                    None
                };
                match polished {
                    Some((z, y)) => {
                        self.z.copy_from_slice(&z);
                        self.y.copy_from_slice(&y);
                        QpStatus::Solved {
                            reduced_accuracy: false,
                        }
                    }
                    None => {
                        self.z.copy_from_slice(&sol.x);
                        self.y.copy_from_slice(&sol.z);
                        QpStatus::Solved {
                            reduced_accuracy: sol.status == SolverStatus::AlmostSolved,
                        }
                    }
                }
            }
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                QpStatus::Infeasible
            }
            other => QpStatus::Failed(format!("{other:?}")),
        };
        if !self.reuse {
            self.solver = None;
        }
        out
    }

    /// The active-set attempt: its verdict, or `None` when there is no active-set
    /// solver, a diagonal entry of `P` is not positive, or the method handed the QP
    /// over (counted).
    fn try_active_set(&mut self, t0: Instant) -> Option<QpStatus> {
        if let Some(active) = self.active.as_mut() {
            if self.p_upper.iter().all(|v| *v > 0.0) {
                let got = active.solve_in_place(&self.p_upper, &self.q, &self.a, &self.b);
                let iterations = active.iterations();
                let solved = |stats: &mut QpStats| {
                    *stats = QpStats {
                        iterations,
                        time: t0.elapsed(),
                        solver: QpSolver::ActiveSet,
                    }
                };
                match got {
                    Some(ActiveSetVerdict::Solved) => {
                        solved(&mut self.stats);
                        let (z, y) = active.solution();
                        self.z.copy_from_slice(z);
                        self.y.copy_from_slice(y);
                        return Some(QpStatus::Solved {
                            reduced_accuracy: false,
                        });
                    }
                    Some(ActiveSetVerdict::Infeasible) => {
                        solved(&mut self.stats);
                        return Some(QpStatus::Infeasible);
                    }
                    None => self.handed_over += 1,
                }
            }
        }
        None
    }

    /// Loads the current data into Clarabel: updated in place when reusing a
    /// solver of the same structure, else set up afresh (`Err` if that fails).
    fn prepare_clarabel(&mut self, t0: Instant) -> Result<(), QpStatus> {
        self.p_csc.nzval.copy_from_slice(&self.p_upper);
        for (v, &k) in self.a_csc.nzval.iter_mut().zip(&self.a_gather) {
            *v = self.a[k];
        }
        let updated = match (&mut self.solver, self.reuse) {
            (Some(s), true) => {
                let ok_p = if self.p_dirty {
                    s.update_P(&self.p_csc).is_ok()
                } else {
                    true
                };
                ok_p && s.update_q(&self.q).is_ok()
                    && s.update_A(&self.a_csc).is_ok()
                    && s.update_b(&self.b).is_ok()
            }
            _ => false,
        };
        if !updated {
            let cones = [SupportedConeT::NonnegativeConeT(self.m)];
            match DefaultSolver::new(
                &self.p_csc,
                &self.q,
                &self.a_csc,
                &self.b,
                &cones,
                settings(self.tight),
            ) {
                Ok(s) => self.solver = Some(s),
                Err(e) => {
                    self.solver = None;
                    self.stats = QpStats {
                        iterations: 0,
                        time: t0.elapsed(),
                        solver: QpSolver::Clarabel,
                    };
                    return Err(QpStatus::Failed(format!("setup: {e}")));
                }
            }
        }
        Ok(())
    }
}

/// Polishes an interior-point answer of `min ½ zᵀ diag(p) z + qᵀz, A z ≤ b` (`A`
/// column-major), as OSQP's polish: starting from the rows Clarabel treats as
/// active (dual above slack), solves the equality-constrained KKT system on them
/// exactly (a regularised LU with iterative refinement on the unregularised
/// system), adds the rows that point violates and drops those with a negative
/// multiplier, for a few rounds. Returns the point and its multipliers once they
/// satisfy every KKT condition to ~1e-10 relative — else `None` (keep Clarabel's
/// answer).
fn polish(
    p: &[f64],
    q: &[f64],
    a: &[f64],
    b: &[f64],
    x: &[f64],
    z: &[f64],
    s: &[f64],
) -> Option<(Vec<f64>, Vec<f64>)> {
    let (n, m) = (p.len(), b.len());
    if x.len() != n || z.len() != m || s.len() != m || a.len() != n * m {
        return None;
    }
    // Degenerate rows (slack and dual both small: ties, the `s_m ≥ 0` of samples
    // at the VaR) are ambiguous at an interior point's stopping gap: guesses that
    // count more of them as active are tried in turn, the first point that meets
    // every KKT condition wins.
    for thr in [0.0, 1e-6] {
        let mut active: Vec<bool> = (0..m)
            .map(|i| z[i] > s[i] || s[i] <= thr * (1.0 + b[i].abs()))
            .collect();
        for _ in 0..30 {
            let (zp, y) = kkt_solve(p, q, a, b, &active)?;
            if !zp.iter().chain(&y).all(|v| v.is_finite()) {
                break;
            }
            // Scales of the checks: the data and the answer's magnitudes.
            let y_scale = 1.0 + y.iter().fold(0.0f64, |acc, v| acc.max(v.abs()));
            let mut b_scale = 1.0f64;
            let mut violated = false;
            let mut slack = vec![0.0; m];
            for row in 0..m {
                let ax: f64 = (0..n).map(|c| a[c * m + row] * zp[c]).sum();
                slack[row] = b[row] - ax;
                b_scale = b_scale.max(b[row].abs()).max(ax.abs());
            }
            for row in 0..m {
                if !active[row] && slack[row] < -TOL * b_scale {
                    // A violated row joins the guess.
                    active[row] = true;
                    violated = true;
                }
            }
            if violated {
                continue;
            }
            let mut stationarity = 0.0f64;
            let mut g_scale = 1.0f64;
            for c in 0..n {
                let aty: f64 = (0..m).map(|row| a[c * m + row] * y[row]).sum();
                let g = p[c] * zp[c] + q[c];
                stationarity = stationarity.max((g + aty).abs());
                g_scale = g_scale.max(g.abs()).max(aty.abs());
            }
            // Else the most negative multiplier leaves (one at a time, so that
            // the rounds do not cycle between adding and dropping).
            let worst = (0..m)
                .filter(|&r| active[r] && y[r] < -TOL * y_scale)
                .min_by(|&r, &t| y[r].total_cmp(&y[t]));
            match worst {
                Some(r) => active[r] = false,
                None if stationarity <= TOL * g_scale => {
                    return Some((zp, y.into_iter().map(|v| v.max(0.0)).collect()));
                }
                None => break,
            }
        }
    }
    None
}

/// Relative tolerance of the polished KKT conditions.
const TOL: f64 = 1e-10;

/// The KKT point of `min ½ zᵀ diag(p) z + qᵀz` with the `active` rows of `A z ≤ b`
/// held as equalities: `[P Aᵀ; A 0]` regularised by ±1e-9 (rank-deficient rows,
/// ties, stay solvable), refined on the exact system.
fn kkt_solve(
    p: &[f64],
    q: &[f64],
    a: &[f64],
    b: &[f64],
    active: &[bool],
) -> Option<(Vec<f64>, Vec<f64>)> {
    use nalgebra::{DMatrix, DVector};
    const REG: f64 = 1e-9;
    let (n, m) = (p.len(), b.len());
    let rows: Vec<usize> = (0..m).filter(|&i| active[i]).collect();
    let k = rows.len();
    let kkt = |reg: f64| {
        let mut mat = DMatrix::<f64>::zeros(n + k, n + k);
        for i in 0..n {
            mat[(i, i)] = p[i] + reg;
        }
        for (r, &row) in rows.iter().enumerate() {
            for c in 0..n {
                let v = a[c * m + row];
                mat[(n + r, c)] = v;
                mat[(c, n + r)] = v;
            }
            mat[(n + r, n + r)] = -reg;
        }
        mat
    };
    let exact = kkt(0.0);
    let lu = kkt(REG).lu();
    let mut rhs = DVector::<f64>::zeros(n + k);
    for i in 0..n {
        rhs[i] = -q[i];
    }
    for (r, &row) in rows.iter().enumerate() {
        rhs[n + r] = b[row];
    }
    let mut w = lu.solve(&rhs)?;
    for _ in 0..20 {
        let res = &rhs - &exact * &w;
        if res.amax() <= 1e-15 * (1.0 + rhs.amax()) {
            break;
        }
        w += lu.solve(&res)?;
    }
    let zp = w.as_slice()[..n].to_vec();
    let mut y = vec![0.0; m];
    for (r, &row) in rows.iter().enumerate() {
        y[row] = w[n + r];
    }
    Some((zp, y))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// min ½‖z − (2, 1)‖² s.t. z₀ + z₁ ≤ 1, z ≥ 0  →  z = (1, 0), y = (1, 0, 1)
    fn fixture(qp: &mut DenseQp) {
        qp.set_p_diag(0, 1.0);
        qp.set_p_diag(1, 1.0);
        qp.q_mut().copy_from_slice(&[-2.0, -1.0]);
        qp.set_a(0, 0, 1.0);
        qp.set_a(0, 1, 1.0);
        qp.set_b(0, 1.0);
        qp.set_a(1, 0, -1.0);
        qp.set_a(2, 1, -1.0);
    }

    #[test]
    fn solves_small_qp_with_and_without_reuse() {
        for reuse in [false, true] {
            let mut qp = DenseQp::new(2, 3, reuse);
            fixture(&mut qp);
            for _ in 0..3 {
                match qp.solve() {
                    QpOutcome::Solved { z, y, .. } => {
                        assert!((z[0] - 1.0).abs() < 2e-4 && z[1].abs() < 2e-4, "{z:?}");
                        assert!((y[0] - 1.0).abs() < 2e-4, "{y:?}");
                    }
                    other => panic!("{other:?}"),
                }
            }
            // Change the data in place: now z₀ + z₁ ≤ 3 is inactive → z = (2, 1).
            qp.set_b(0, 3.0);
            match qp.solve() {
                QpOutcome::Solved { z, .. } => {
                    assert!(
                        (z[0] - 2.0).abs() < 2e-4 && (z[1] - 1.0).abs() < 2e-4,
                        "{z:?}"
                    )
                }
                other => panic!("{other:?}"),
            }
        }
    }

    #[test]
    fn reports_infeasibility() {
        let mut qp = DenseQp::new(1, 2, true);
        qp.set_p_diag(0, 1.0);
        qp.set_a(0, 0, 1.0);
        qp.set_b(0, -1.0); // z ≤ −1
        qp.set_a(1, 0, -1.0);
        qp.set_b(1, -1.0); // z ≥ 1
        assert_eq!(qp.solve(), QpOutcome::Infeasible);
    }
}
