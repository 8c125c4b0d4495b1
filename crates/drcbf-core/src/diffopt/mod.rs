//! A differentiable conic-program layer over Clarabel.
//!
//! The program is Clarabel's standard form
//!
//! ```text
//!   minimise   ½ zᵀ P z + qᵀ z
//!   subject to A z + s = b,   s ∈ K = K_1 × … × K_p,
//! ```
//!
//! with each `K_i` a zero cone (equalities), a nonnegative orthant (inequalities
//! `a_iᵀ z ≤ b_i`) or a second-order cone `{(t, v) : ‖v‖₂ ≤ t}`. Clarabel returns the
//! primal `z`, slack `s` and dual `y ∈ K*` with the stationarity condition
//! `P z + q + Aᵀ y = 0`; the Lagrangian is `L = ½zᵀPz + qᵀz + yᵀ(Az − b)`.
//!
//! Two kinds of derivative are offered:
//!
//! 1. [`ConicProgram::value_gradient`]: the gradient of the optimal value `V` in the
//!    data, by the envelope theorem (∂V/∂θ = ∂L/∂θ at the saddle point):
//!    `∂V/∂q = z`, `∂V/∂b = −y`, `∂V/∂A_ij = y_i z_j`, `∂V/∂P_ij = ½ z_i z_j`
//!    (for a stored upper-triangular off-diagonal entry, which stands for both
//!    `P_ij` and `P_ji`, the derivative is `z_i z_j`). Valid for every cone type
//!    wherever the primal and dual optima are unique.
//! 2. [`ConicProgram::solution_jacobian`] / [`ConicProgram::jvp`]: the Jacobian of the
//!    primal solution `z*` for LPs and QPs (zero and nonnegative cones only), by
//!    implicit differentiation of the KKT conditions on the active set (OptNet):
//!    with `E` the equality rows and the active inequality rows,
//!
//!    ```text
//!    [ P   A_Eᵀ ] [ dz   ]   [ −dP z − dq − dA_Eᵀ y_E ]
//!    [ A_E  0   ] [ dy_E ] = [  db_E − dA_E z         ]
//!    ```
//!
//!    valid at non-degenerate points (strict complementarity, `A_E` of full row
//!    rank, the KKT matrix nonsingular). A degenerate point is reported as
//!    [`DiffOptError::Degenerate`], never answered with a wrong number.
//!
//! A solve whose Clarabel status is neither `Solved` nor `AlmostSolved` (after one
//! retry without equilibration, see [`SolveOptions::retry_unequilibrated`]) is a
//! [`DiffOptError::Solver`] carrying the status and the iteration count.
//!
//! How the risk layer uses it: `docs/math.md#differentiating-through-a-convex-program`.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::{DMatrix, DVector};
use thiserror::Error;

type DenseLu = nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>;

/// Errors of the differentiable conic layer.
#[derive(Debug, Clone, Error, PartialEq)]
pub enum DiffOptError {
    /// Array sizes do not fit together.
    #[error("dimension mismatch in `{name}`: expected {expected}, got {got}")]
    Dimension {
        /// Which piece of data.
        name: &'static str,
        /// Expected size.
        expected: usize,
        /// Actual size.
        got: usize,
    },
    /// `P` must be given as its upper triangle.
    #[error("P has an entry below the diagonal at ({row}, {col}); pass the upper triangle")]
    LowerTriangularEntry {
        /// Row of the offending entry.
        row: usize,
        /// Column of the offending entry.
        col: usize,
    },
    /// A non-finite number in the data.
    #[error("non-finite value in `{name}` at index {index}: {value}")]
    NonFinite {
        /// Which piece of data.
        name: &'static str,
        /// Index (into the vector, or into the nonzeros of a matrix).
        index: usize,
        /// The value.
        value: f64,
    },
    /// Clarabel refused to build the problem.
    #[error("Clarabel setup failed: {0}")]
    Setup(String),
    /// Clarabel did not reach `Solved` or `AlmostSolved`.
    #[error("Clarabel status {status} after {iterations} iterations")]
    Solver {
        /// Clarabel's status (displayed as its name, e.g. `PrimalInfeasible`).
        status: SolverStatus,
        /// Iterations taken.
        iterations: u32,
    },
    /// The solution Jacobian is only offered for zero and nonnegative cones.
    #[error("solution Jacobian needs an LP or QP; cone #{cone} is a second-order cone")]
    Unsupported {
        /// Index of the offending cone.
        cone: usize,
    },
    /// The point is degenerate (weak complementarity or a singular KKT matrix): the
    /// solution map is not differentiable there, or not from the active set alone.
    #[error("degenerate point: {reason} (row {row:?})")]
    Degenerate {
        /// What failed.
        reason: &'static str,
        /// Row involved, when one is.
        row: Option<usize>,
    },
}

/// One block of the cone `K`, in row order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum Cone {
    /// `s = 0` over this many rows (equalities).
    Zero(usize),
    /// `s ≥ 0` over this many rows (inequalities `aᵀz ≤ b`).
    Nonnegative(usize),
    /// `s_0 ≥ ‖s_{1..}‖₂` over this many rows (dimension ≥ 1).
    SecondOrder(usize),
}

impl Cone {
    /// Number of rows of the block.
    pub fn dim(&self) -> usize {
        match *self {
            Cone::Zero(d) | Cone::Nonnegative(d) | Cone::SecondOrder(d) => d,
        }
    }
    fn to_clarabel(self) -> SupportedConeT<f64> {
        match self {
            Cone::Zero(d) => SupportedConeT::ZeroConeT(d),
            Cone::Nonnegative(d) => SupportedConeT::NonnegativeConeT(d),
            Cone::SecondOrder(d) => SupportedConeT::SecondOrderConeT(d),
        }
    }
}

/// Solver tolerances. The defaults are tighter than Clarabel's (1e-8) so that
/// values agree with closed forms to ~1e-9 and finite differences are meaningful.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SolveOptions {
    /// Absolute duality-gap tolerance.
    pub tol_gap_abs: f64,
    /// Relative duality-gap tolerance.
    pub tol_gap_rel: f64,
    /// Feasibility tolerance.
    pub tol_feas: f64,
    /// Iteration limit.
    pub max_iter: u32,
    /// Clarabel's iterative refinement of each KKT solve. Off by default: on the
    /// risk LPs it changed no digit that the tests or the closed forms see (errors
    /// ~1e-13 either way) and it costs a residual product per solve, about 30% of the
    /// solve time at N = 100 (measured with `scripts/bench-risk`). The retry below
    /// turns it on.
    pub iterative_refinement: bool,
    /// On a failed solve (not `Solved`/`AlmostSolved`) retry once with Ruiz
    /// equilibration off and iterative refinement on. Clarabel 0.11.1 was seen to cycle to `MaxIterations` on a
    /// well-posed, strongly convex 4-variable QP with equilibration on and to solve
    /// it in 7 iterations with it off (test `equilibration_cycle_is_retried`).
    pub retry_unequilibrated: bool,
}

impl Default for SolveOptions {
    fn default() -> Self {
        Self {
            tol_gap_abs: 1e-10,
            tol_gap_rel: 1e-10,
            tol_feas: 1e-10,
            max_iter: 200,
            iterative_refinement: false,
            retry_unequilibrated: true,
        }
    }
}

/// Build a CSC matrix from triplets `(row, col, value)`; repeated entries are
/// added, explicit zeros are kept (so a later in-place update stays legal).
pub fn csc_from_triplets(
    nrows: usize,
    ncols: usize,
    triplets: &[(usize, usize, f64)],
) -> CscMatrix<f64> {
    let (mut i, mut j, mut v) = (
        Vec::with_capacity(triplets.len()),
        Vec::with_capacity(triplets.len()),
        Vec::with_capacity(triplets.len()),
    );
    for &(r, c, x) in triplets {
        i.push(r);
        j.push(c);
        v.push(x);
    }
    CscMatrix::new_from_triplets(nrows, ncols, i, j, v)
}

/// A conic program in Clarabel's standard form (see the module docs).
#[derive(Debug, Clone)]
pub struct ConicProgram {
    /// Upper triangle of `P` (n × n); an empty matrix for an LP.
    pub p: CscMatrix<f64>,
    /// Linear cost (length n).
    pub q: Vec<f64>,
    /// Constraint matrix (m × n).
    pub a: CscMatrix<f64>,
    /// Right-hand side (length m).
    pub b: Vec<f64>,
    /// Cone blocks in row order; dimensions sum to m.
    pub cones: Vec<Cone>,
}

/// Clarabel's answer at an optimum.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ConicSolution {
    /// Primal solution z (length n).
    pub x: Vec<f64>,
    /// Dual solution y ∈ K* (Clarabel's `z`), length m.
    pub y: Vec<f64>,
    /// Slack s = b − A z ∈ K, length m.
    pub s: Vec<f64>,
    /// Primal objective value.
    pub value: f64,
    /// Clarabel status (`Solved` or `AlmostSolved`).
    #[serde(serialize_with = "serialize_status")]
    pub status: SolverStatus,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Clarabel's solve time (of the last attempt).
    pub solve_time: std::time::Duration,
    /// The first attempt failed and this is the retry without equilibration.
    pub retried: bool,
}

/// Gradient of the optimal value in the data.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ValueGradient {
    /// ∂V/∂q = z.
    pub dq: Vec<f64>,
    /// ∂V/∂b = −y.
    pub db: Vec<f64>,
    /// ∂V/∂A at each stored nonzero of A, aligned with `a.nzval`: y_i z_j.
    pub da: Vec<f64>,
    /// ∂V/∂P at each stored nonzero of the upper triangle of P, aligned with
    /// `p.nzval`: ½ z_i² on the diagonal, z_i z_j off it (it stands for two entries).
    pub dp: Vec<f64>,
}

/// Jacobian of the primal solution of an LP/QP in q and b.
#[derive(Debug, Clone)]
pub struct SolutionJacobian {
    /// dz*/dq (n × n).
    pub dx_dq: DMatrix<f64>,
    /// dz*/db (n × m); columns of inactive inequality rows are zero.
    pub dx_db: DMatrix<f64>,
    /// Rows treated as active (equalities and active inequalities), ascending.
    pub active: Vec<usize>,
}

/// A data perturbation for [`ConicProgram::jvp`]; `None` means zero.
#[derive(Debug, Clone, Default)]
pub struct Perturbation<'a> {
    /// dP, dense symmetric n × n (the full matrix, not the triangle).
    pub dp: Option<&'a DMatrix<f64>>,
    /// dq (length n).
    pub dq: Option<&'a [f64]>,
    /// dA, dense m × n.
    pub da: Option<&'a DMatrix<f64>>,
    /// db (length m).
    pub db: Option<&'a [f64]>,
}

fn check_finite(name: &'static str, v: &[f64]) -> Result<(), DiffOptError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(DiffOptError::NonFinite {
            name,
            index,
            value: v[index],
        }),
        None => Ok(()),
    }
}

/// A malformed CSC matrix would make index arithmetic panic: reject it first.
fn check_csc(name: &'static str, m: &CscMatrix<f64>) -> Result<(), DiffOptError> {
    let bad = |expected, got| {
        Err(DiffOptError::Dimension {
            name,
            expected,
            got,
        })
    };
    if m.colptr.len() != m.n + 1 {
        return bad(m.n + 1, m.colptr.len());
    }
    if m.rowval.len() != m.nzval.len() {
        return bad(m.rowval.len(), m.nzval.len());
    }
    if m.colptr[0] != 0
        || m.colptr[m.n] != m.nzval.len()
        || m.colptr.windows(2).any(|w| w[0] > w[1])
    {
        return bad(m.nzval.len(), m.colptr[m.n]);
    }
    if let Some(&r) = m.rowval.iter().find(|&&r| r >= m.m) {
        return bad(m.m, r + 1);
    }
    Ok(())
}

/// Column index of each stored nonzero of a CSC matrix.
fn nz_cols(m: &CscMatrix<f64>) -> Vec<usize> {
    let mut cols = Vec::with_capacity(m.nzval.len());
    for c in 0..m.n {
        for _ in m.colptr[c]..m.colptr[c + 1] {
            cols.push(c);
        }
    }
    cols
}

fn to_dense(m: &CscMatrix<f64>) -> DMatrix<f64> {
    let mut d = DMatrix::zeros(m.m, m.n);
    for c in 0..m.n {
        for k in m.colptr[c]..m.colptr[c + 1] {
            d[(m.rowval[k], c)] += m.nzval[k];
        }
    }
    d
}

impl ConicProgram {
    /// A validated program. `p` may be `None` for an LP.
    pub fn new(
        p: Option<CscMatrix<f64>>,
        q: Vec<f64>,
        a: CscMatrix<f64>,
        b: Vec<f64>,
        cones: Vec<Cone>,
    ) -> Result<Self, DiffOptError> {
        let n = q.len();
        let p = p.unwrap_or_else(|| CscMatrix::zeros((n, n)));
        check_csc("P", &p)?;
        check_csc("A", &a)?;
        let dim = |name, expected, got| {
            if expected == got {
                Ok(())
            } else {
                Err(DiffOptError::Dimension {
                    name,
                    expected,
                    got,
                })
            }
        };
        dim("P rows", n, p.m)?;
        dim("P columns", n, p.n)?;
        dim("A columns", n, a.n)?;
        dim("b", a.m, b.len())?;
        dim("cone dimensions", a.m, cones.iter().map(Cone::dim).sum())?;
        for (c, col) in nz_cols(&p).into_iter().enumerate() {
            if p.rowval[c] > col {
                return Err(DiffOptError::LowerTriangularEntry {
                    row: p.rowval[c],
                    col,
                });
            }
        }
        check_finite("q", &q)?;
        check_finite("b", &b)?;
        check_finite("A", &a.nzval)?;
        check_finite("P", &p.nzval)?;
        Ok(Self { p, q, a, b, cones })
    }

    /// Number of variables.
    pub fn n(&self) -> usize {
        self.q.len()
    }

    /// Number of constraint rows.
    pub fn m(&self) -> usize {
        self.b.len()
    }

    /// Solve with Clarabel. A status other than `Solved`/`AlmostSolved` is an error.
    pub fn solve(&self, opts: &SolveOptions) -> Result<ConicSolution, DiffOptError> {
        match self.solve_once(opts, true) {
            Err(DiffOptError::Solver { .. }) if opts.retry_unequilibrated => {
                let careful = SolveOptions {
                    iterative_refinement: true,
                    ..*opts
                };
                let mut sol = self.solve_once(&careful, false)?;
                sol.retried = true;
                Ok(sol)
            }
            other => other,
        }
    }

    fn solve_once(
        &self,
        opts: &SolveOptions,
        equilibrate: bool,
    ) -> Result<ConicSolution, DiffOptError> {
        let mut solver = self.build_solver(opts, equilibrate)?;
        solver.solve();
        solution_of(&solver)
    }

    /// A Clarabel solver for this program with in-place updates allowed
    /// (presolve and zero-dropping off).
    fn build_solver(
        &self,
        opts: &SolveOptions,
        equilibrate: bool,
    ) -> Result<DefaultSolver<f64>, DiffOptError> {
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .input_sparse_dropzeros(false)
            .equilibrate_enable(equilibrate)
            .tol_gap_abs(opts.tol_gap_abs)
            .tol_gap_rel(opts.tol_gap_rel)
            .tol_feas(opts.tol_feas)
            .max_iter(opts.max_iter)
            .iterative_refinement_enable(opts.iterative_refinement)
            .build()
            .map_err(|e| DiffOptError::Setup(format!("{e:?}")))?;
        let cones: Vec<SupportedConeT<f64>> = self.cones.iter().map(|c| c.to_clarabel()).collect();
        DefaultSolver::new(&self.p, &self.q, &self.a, &self.b, &cones, settings)
            .map_err(|e| DiffOptError::Setup(format!("{e:?}")))
    }

    /// Gradient of the optimal value in (q, b, A, P) at `sol` (envelope theorem).
    pub fn value_gradient(&self, sol: &ConicSolution) -> ValueGradient {
        let x = &sol.x;
        let y = &sol.y;
        let da = nz_cols(&self.a)
            .into_iter()
            .enumerate()
            .map(|(k, col)| y[self.a.rowval[k]] * x[col])
            .collect();
        let dp = nz_cols(&self.p)
            .into_iter()
            .enumerate()
            .map(|(k, col)| {
                let row = self.p.rowval[k];
                if row == col {
                    0.5 * x[row] * x[row]
                } else {
                    x[row] * x[col]
                }
            })
            .collect();
        ValueGradient {
            dq: x.clone(),
            db: y.iter().map(|v| -v).collect(),
            da,
            dp,
        }
    }

    /// Active rows at `sol` and the factorised KKT matrix of the active set.
    fn active_kkt(&self, sol: &ConicSolution) -> Result<(Vec<usize>, DenseLu), DiffOptError> {
        let mut active = Vec::new();
        let mut row = 0;
        for (ci, cone) in self.cones.iter().enumerate() {
            match *cone {
                Cone::Zero(d) => active.extend(row..row + d),
                Cone::Nonnegative(d) => {
                    for r in row..row + d {
                        let (s, y) = (sol.s[r].abs(), sol.y[r].abs());
                        // Strict complementarity: one of s, y is O(1), the other ~0.
                        let big = s.max(y);
                        if big < 1e-9 || s.min(y) > 1e-4 * big {
                            return Err(DiffOptError::Degenerate {
                                reason:
                                    "weak complementarity (s and y both near zero, or both large)",
                                row: Some(r),
                            });
                        }
                        if y > s {
                            active.push(r);
                        }
                    }
                }
                Cone::SecondOrder(_) => return Err(DiffOptError::Unsupported { cone: ci }),
            }
            row += cone.dim();
        }
        let n = self.n();
        let k = active.len();
        let mut kkt = DMatrix::zeros(n + k, n + k);
        let pd = to_dense(&self.p);
        for i in 0..n {
            for j in 0..n {
                // P is stored as its upper triangle: mirror it.
                kkt[(i, j)] = if i <= j { pd[(i, j)] } else { pd[(j, i)] };
            }
        }
        let ad = to_dense(&self.a);
        for (e, &r) in active.iter().enumerate() {
            for j in 0..n {
                kkt[(n + e, j)] = ad[(r, j)];
                kkt[(j, n + e)] = ad[(r, j)];
            }
        }
        let lu = kkt.lu();
        // Singularity check relative to the matrix scale.
        let (_, u) = (lu.l(), lu.u());
        let scale = u
            .diagonal()
            .iter()
            .fold(0.0_f64, |m, v| m.max(v.abs()))
            .max(1e-300);
        if u.diagonal().iter().any(|v| v.abs() <= 1e-12 * scale) {
            return Err(DiffOptError::Degenerate {
                reason: "singular active-set KKT matrix",
                row: None,
            });
        }
        Ok((active, lu))
    }

    /// dz*/dq and dz*/db of an LP/QP at a non-degenerate optimum `sol`.
    pub fn solution_jacobian(&self, sol: &ConicSolution) -> Result<SolutionJacobian, DiffOptError> {
        let (active, lu) = self.active_kkt(sol)?;
        let n = self.n();
        let k = active.len();
        let inv = lu.try_inverse().ok_or(DiffOptError::Degenerate {
            reason: "singular active-set KKT matrix",
            row: None,
        })?;
        // dz = −K⁻¹[:, :n] dq  and  dz = K⁻¹[:, n+e] db_r for active row r.
        let dx_dq = -inv.view((0, 0), (n, n)).into_owned();
        let mut dx_db = DMatrix::zeros(n, self.m());
        for (e, &r) in active.iter().enumerate() {
            for i in 0..n {
                dx_db[(i, r)] = inv[(i, n + e)];
            }
        }
        let _ = k;
        Ok(SolutionJacobian {
            dx_dq,
            dx_db,
            active,
        })
    }

    /// Directional derivative dz* of the solution of an LP/QP for a data
    /// perturbation (dP, dq, dA, db), at a non-degenerate optimum `sol`.
    pub fn jvp(
        &self,
        sol: &ConicSolution,
        dir: &Perturbation<'_>,
    ) -> Result<DVector<f64>, DiffOptError> {
        let n = self.n();
        let m = self.m();
        if let Some(dq) = dir.dq {
            if dq.len() != n {
                return Err(DiffOptError::Dimension {
                    name: "dq",
                    expected: n,
                    got: dq.len(),
                });
            }
        }
        if let Some(db) = dir.db {
            if db.len() != m {
                return Err(DiffOptError::Dimension {
                    name: "db",
                    expected: m,
                    got: db.len(),
                });
            }
        }
        if let Some(dp) = dir.dp {
            if dp.shape() != (n, n) {
                return Err(DiffOptError::Dimension {
                    name: "dP",
                    expected: n * n,
                    got: dp.len(),
                });
            }
        }
        if let Some(da) = dir.da {
            if da.shape() != (m, n) {
                return Err(DiffOptError::Dimension {
                    name: "dA",
                    expected: m * n,
                    got: da.len(),
                });
            }
        }
        let (active, lu) = self.active_kkt(sol)?;
        let k = active.len();
        let x = DVector::from_column_slice(&sol.x);
        let mut rhs = DVector::zeros(n + k);
        if let Some(dp) = dir.dp {
            let t = dp * &x;
            for i in 0..n {
                rhs[i] -= t[i];
            }
        }
        if let Some(dq) = dir.dq {
            for i in 0..n {
                rhs[i] -= dq[i];
            }
        }
        for (e, &r) in active.iter().enumerate() {
            if let Some(da) = dir.da {
                for j in 0..n {
                    rhs[j] -= da[(r, j)] * sol.y[r];
                    rhs[n + e] -= da[(r, j)] * x[j];
                }
            }
            if let Some(db) = dir.db {
                rhs[n + e] += db[r];
            }
        }
        let sol_vec = lu.solve(&rhs).ok_or(DiffOptError::Degenerate {
            reason: "singular active-set KKT matrix",
            row: None,
        })?;
        Ok(sol_vec.rows(0, n).into_owned())
    }
}

/// Serialises a Clarabel status as its name (`Solved`, `PrimalInfeasible`, ...);
/// Clarabel's own type has no serde.
pub fn serialize_status<S: serde::Serializer>(st: &SolverStatus, s: S) -> Result<S::Ok, S::Error> {
    s.collect_str(st)
}

/// Read a finished Clarabel solver into a [`ConicSolution`], or the typed error.
pub fn solution_of(solver: &DefaultSolver<f64>) -> Result<ConicSolution, DiffOptError> {
    let sol = &solver.solution;
    match sol.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => Ok(ConicSolution {
            x: sol.x.clone(),
            y: sol.z.clone(),
            s: sol.s.clone(),
            value: sol.obj_val,
            status: sol.status,
            iterations: sol.iterations,
            solve_time: std::time::Duration::from_secs_f64(sol.solve_time.max(0.0)),
            retried: false,
        }),
        other => Err(DiffOptError::Solver {
            status: other,
            iterations: sol.iterations,
        }),
    }
}

/// A Clarabel solver kept across solves of programs that share one structure
/// (cones, sparsity patterns of P and A, tolerances): each new program's numbers
/// are written in place (`update_P/q/A/b`), skipping setup and the symbolic
/// factorisation. A failed in-place solve falls back to a fresh
/// [`ConicProgram::solve`] (with its retry), so the answer is the same either way.
pub struct ReusableSolver {
    solver: DefaultSolver<f64>,
    cones: Vec<Cone>,
    a_pattern: (Vec<usize>, Vec<usize>),
    p_pattern: (Vec<usize>, Vec<usize>),
    opts: SolveOptions,
}

impl std::fmt::Debug for ReusableSolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ReusableSolver")
            .field("cones", &self.cones)
            .field("a_nnz", &self.a_pattern.1.len())
            .field("opts", &self.opts)
            .finish_non_exhaustive()
    }
}

impl ReusableSolver {
    /// Set up a solver for `prog`'s structure.
    pub fn new(prog: &ConicProgram, opts: &SolveOptions) -> Result<Self, DiffOptError> {
        Ok(Self {
            solver: prog.build_solver(opts, true)?,
            cones: prog.cones.clone(),
            a_pattern: (prog.a.colptr.clone(), prog.a.rowval.clone()),
            p_pattern: (prog.p.colptr.clone(), prog.p.rowval.clone()),
            opts: *opts,
        })
    }

    /// Whether `prog` has this solver's structure and tolerances.
    pub fn fits(&self, prog: &ConicProgram, opts: &SolveOptions) -> bool {
        self.opts == *opts
            && self.cones == prog.cones
            && self.a_pattern.0 == prog.a.colptr
            && self.a_pattern.1 == prog.a.rowval
            && self.p_pattern.0 == prog.p.colptr
            && self.p_pattern.1 == prog.p.rowval
    }

    /// Solve `prog` (which must [`fit`](Self::fits)) with the kept solver.
    pub fn solve(&mut self, prog: &ConicProgram) -> Result<ConicSolution, DiffOptError> {
        let updated = self.solver.update_P(&prog.p.nzval).is_ok()
            && self.solver.update_q(&prog.q).is_ok()
            && self.solver.update_A(&prog.a.nzval).is_ok()
            && self.solver.update_b(&prog.b).is_ok();
        if updated {
            self.solver.solve();
            if let Ok(sol) = solution_of(&self.solver) {
                return Ok(sol);
            }
        }
        let sol = prog.solve(&self.opts)?;
        // The kept solver may hold a half-updated problem: rebuild it.
        self.solver = prog.build_solver(&self.opts, true)?;
        Ok(sol)
    }
}
