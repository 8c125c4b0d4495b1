//! The exact `cvar-cbc` QP by cutting planes over the CVaR's tail-weight vertices.
//!
//! The `cvar-cbc` row of obstacle `j` reads `CVaR_α(c_m(u)) + margin_j ≤ σ_j` with
//! `c_m(u) = ℓ_mᵀu + d_m` affine in the input (σ_j is the slack of the relaxed QP,
//! absent from the hard one). With β = 1 − α and uniform weights,
//!
//! ```text
//!   CVaR_α(c) = max { Σ_m π_m c_m : Σ π_m = 1, 0 ≤ π_m ≤ 1/(βN) },
//! ```
//!
//! the maximum of finitely many linear functions — one per vertex of the weight
//! polytope (⌊βN⌋ samples at 1/(βN), one more at the remainder). So the row is the
//! set of linear cuts `Σ π_m ℓ_mᵀu − σ_j ≤ −margin_j − Σ π_m d_m` over the vertices,
//! and the QP without the Rockafellar–Uryasev variables `η, s_m` (which have no
//! cost) is strictly convex in `(u, δ, σ)`. Kelley's loop on it: solve the QP over
//! the cuts found so far with the exact active-set method, evaluate the CVaR at
//! the solution (the maximising vertex is the kernel's `π`, found by selection),
//! and stop when no row is violated, else add that vertex as a cut. Every cut is
//! valid, so the current QP relaxes the true one: a solution that satisfies every
//! row is the optimum, and an infeasible relaxation (a checked Farkas certificate)
//! proves the true QP infeasible. Vertices are finitely many and a vertex once cut
//! is never violated again, so the loop terminates.
//!
//! Anything the loop cannot finish — an unchecked active-set answer, a repeated
//! cut (rounding), the iteration budget — returns `None`, and the filter solves the
//! full Rockafellar–Uryasev QP with Clarabel instead.
//!
//! The row and its robust margin: `docs/math.md#cvar-of-the-barrier-condition`.

use super::active_set::{ActiveSetOutcome, ActiveSetQp};
use crate::risk::cvar::cvar_kernel;

/// Iterations of the cutting-plane loop before giving up (to Clarabel).
const MAX_ITER: usize = 60;

/// Relative tolerance of "the row holds" at a candidate solution.
const FEAS_TOL: f64 = 1e-11;

/// One `cvar-cbc` obstacle: `c_m(u) = ℓ_mᵀu + d_m`.
#[derive(Debug, Clone, Default)]
pub(crate) struct CbcObstacle {
    /// `ℓ_m` row-major, `N × m`.
    pub lg: Vec<f64>,
    /// `d_m`, `N`.
    pub d: Vec<f64>,
    /// The distributionally robust margin `L·Δ` (0 for plain CVaR).
    pub margin: f64,
}

/// The reduced QP: variables `v = [u (m) | δ (0 or 1) | σ (n_obs, relaxed only)]`,
/// cost `½ vᵀ diag(p) v + qᵀv`, fixed rows (CLF, box, `σ ≥ 0`) and the cuts.
#[derive(Debug, Clone, Default)]
pub(crate) struct CbcProblem {
    /// Inputs.
    pub m: usize,
    /// Whether `δ` (the CLF relaxation) is a variable.
    pub has_delta: bool,
    /// Whether the slacks σ are variables (the relaxed QP).
    pub relaxed: bool,
    /// Cost diagonal and linear term over `v`.
    pub p: Vec<f64>,
    /// See `p`.
    pub q: Vec<f64>,
    /// Fixed rows over `v`, row-major (`rows × nv`), and their right-hand sides.
    pub fixed_a: Vec<f64>,
    /// See `fixed_a`.
    pub fixed_b: Vec<f64>,
    /// Tail mass β = 1 − α.
    pub beta: f64,
    /// Per obstacle.
    pub obstacles: Vec<CbcObstacle>,
}

impl CbcProblem {
    /// Number of reduced variables.
    pub fn nv(&self) -> usize {
        self.m
            + self.has_delta as usize
            + if self.relaxed {
                self.obstacles.len()
            } else {
                0
            }
    }
}

/// A cut of one obstacle: the vertex `π` (nonzero entries), its row over `v`
/// and right-hand side.
#[derive(Debug, Clone)]
struct Cut {
    obstacle: usize,
    support: Vec<(u32, f64)>,
    row: Vec<f64>,
    rhs: f64,
}

/// The per-obstacle answer besides `v`: the Rockafellar–Uryasev variables at the
/// solution and the multipliers of the original rows.
#[derive(Debug, Clone, Default)]
pub(crate) struct CbcDuals {
    /// `η` (the VaR of the `c_m` at the solution).
    pub eta: f64,
    /// `s_m = (c_m − η)₊`.
    pub s: Vec<f64>,
    /// Multiplier of the CVaR row (the sum of the cuts' multipliers).
    pub lambda: f64,
    /// Multipliers of the per-sample rows `c_m − η − s_m ≤ 0` (`Σ_cuts y π_m`).
    pub mu: Vec<f64>,
}

/// What the loop concluded.
#[derive(Debug, Clone)]
pub(crate) enum CbcOutcome {
    /// The optimum `v`, the multipliers of the fixed rows, and per obstacle the
    /// rest of the original QP's primal and dual.
    Solved {
        /// Reduced primal.
        v: Vec<f64>,
        /// Multipliers of the fixed rows.
        y_fixed: Vec<f64>,
        /// Per obstacle.
        obstacles: Vec<CbcDuals>,
    },
    /// A relaxation over valid cuts is infeasible (checked certificate).
    Infeasible,
}

/// Workspace of the cutting-plane solver (buffers grow to the largest problem
/// seen and are reused).
#[derive(Debug, Clone)]
pub(crate) struct CbcCutSolver {
    qp: ActiveSetQp,
    cuts: Vec<Cut>,
    a: Vec<f64>,
    b: Vec<f64>,
    c: Vec<f64>,
    pi: Vec<f64>,
    pairs: Vec<(f64, u32)>,
    iterations: u32,
}

impl Default for CbcCutSolver {
    fn default() -> Self {
        Self {
            qp: ActiveSetQp::new(0, 0),
            cuts: Vec::new(),
            a: Vec::new(),
            b: Vec::new(),
            c: Vec::new(),
            pi: Vec::new(),
            pairs: Vec::new(),
            iterations: 0,
        }
    }
}

impl CbcCutSolver {
    /// Active-set iterations summed over the loop's QPs, last solve.
    pub fn iterations(&self) -> u32 {
        self.iterations
    }

    /// `c_m(u)` of obstacle `o` into `self.c`.
    fn values(&mut self, o: &CbcObstacle, m: usize, u: &[f64]) {
        let n = o.d.len();
        self.c.clear();
        self.c.extend((0..n).map(|k| {
            let l = &o.lg[k * m..(k + 1) * m];
            l.iter().zip(u).map(|(a, b)| a * b).sum::<f64>() + o.d[k]
        }));
    }

    /// Solves the reduced QP; `None` when the loop cannot certify an answer.
    pub fn solve(&mut self, prob: &CbcProblem) -> Option<CbcOutcome> {
        let nv = prob.nv();
        let n_fixed = prob.fixed_b.len();
        self.cuts.clear();
        self.iterations = 0;
        if prob.p.len() != nv || prob.q.len() != nv || prob.fixed_a.len() != n_fixed * nv {
            return None;
        }
        for _ in 0..MAX_ITER {
            let rows = self.assemble(prob);
            self.qp.reshape(nv, rows);
            let got = self.qp.solve(&prob.p, &prob.q, &self.a, &self.b);
            self.iterations += self.qp.iterations();
            let (v, y) = match got? {
                ActiveSetOutcome::Infeasible => return Some(CbcOutcome::Infeasible),
                ActiveSetOutcome::Solved { z, y } => (z, y),
            };
            // The most violated vertex of each obstacle at v.
            let mut added = false;
            for (j, o) in prob.obstacles.iter().enumerate() {
                if let Some(cut) = self.deepest_cut(prob, j, o, &v)? {
                    self.cuts.push(cut);
                    added = true;
                }
            }
            if !added {
                return Some(self.finish(prob, v, &y));
            }
        }
        None
    }

    /// The QP's rows, the fixed ones then the cuts, into `self.a` (column-major, for
    /// the active-set solver) and `self.b`; their count.
    fn assemble(&mut self, prob: &CbcProblem) -> usize {
        let nv = prob.nv();
        let n_fixed = prob.fixed_b.len();
        let rows = n_fixed + self.cuts.len();
        self.a.clear();
        self.a.resize(rows * nv, 0.0);
        self.b.clear();
        for r in 0..n_fixed {
            for col in 0..nv {
                self.a[col * rows + r] = prob.fixed_a[r * nv + col];
            }
            self.b.push(prob.fixed_b[r]);
        }
        for (k, cut) in self.cuts.iter().enumerate() {
            let r = n_fixed + k;
            for col in 0..nv {
                self.a[col * rows + r] = cut.row[col];
            }
            self.b.push(cut.rhs);
        }
        rows
    }

    /// The cut of obstacle `j` (`o`) at the QP's solution `v`: the most violated
    /// vertex of its CVaR condition; `Some(None)` when `v` keeps it, `None` when the
    /// loop cannot go on (a non-finite violation, or a cut already in the QP
    /// violated again: rounding, not progress).
    fn deepest_cut(
        &mut self,
        prob: &CbcProblem,
        j: usize,
        o: &CbcObstacle,
        v: &[f64],
    ) -> Option<Option<Cut>> {
        let (nv, m) = (prob.nv(), prob.m);
        let sigma0 = m + prob.has_delta as usize;
        let n = o.d.len();
        self.values(o, m, &v[..m]);
        self.pi.clear();
        self.pi.resize(n, 0.0);
        let out = cvar_kernel(&self.c, None, prob.beta, &mut self.pairs, &mut self.pi);
        let sigma = if prob.relaxed { v[sigma0 + j] } else { 0.0 };
        let scale: f64 = 1.0
            + self
                .pi
                .iter()
                .zip(&self.c)
                .map(|(p, c)| (p * c).abs())
                .sum::<f64>()
            + o.margin.abs()
            + sigma.abs();
        let viol = out.value + o.margin - sigma;
        if !viol.is_finite() {
            return None;
        }
        if viol <= FEAS_TOL * scale {
            return Some(None);
        }
        let support: Vec<(u32, f64)> = self
            .pi
            .iter()
            .enumerate()
            .filter(|(_, p)| **p != 0.0)
            .map(|(k, p)| (k as u32, *p))
            .collect();
        if self
            .cuts
            .iter()
            .any(|c| c.obstacle == j && c.support == support)
        {
            // A cut already in the QP is violated: rounding, not progress.
            return None;
        }
        let mut row = vec![0.0; nv];
        let mut rhs = -o.margin;
        for &(k, p) in &support {
            let k = k as usize;
            for (i, r) in row[..m].iter_mut().enumerate() {
                *r += p * o.lg[k * m + i];
            }
            rhs -= p * o.d[k];
        }
        if prob.relaxed {
            row[sigma0 + j] = -1.0;
        }
        Some(Some(Cut {
            obstacle: j,
            support,
            row,
            rhs,
        }))
    }

    /// The original QP's remaining primal and dual from the loop's last solve.
    fn finish(&mut self, prob: &CbcProblem, v: Vec<f64>, y: &[f64]) -> CbcOutcome {
        let m = prob.m;
        let n_fixed = prob.fixed_b.len();
        let mut obstacles = Vec::with_capacity(prob.obstacles.len());
        for (j, o) in prob.obstacles.iter().enumerate() {
            let n = o.d.len();
            self.values(o, m, &v[..m]);
            self.pi.clear();
            self.pi.resize(n, 0.0);
            let out = cvar_kernel(&self.c, None, prob.beta, &mut self.pairs, &mut self.pi);
            let eta = out.var;
            let s = self.c.iter().map(|c| (c - eta).max(0.0)).collect();
            let mut lambda = 0.0;
            let mut mu = vec![0.0; n];
            for (k, cut) in self.cuts.iter().enumerate() {
                if cut.obstacle != j {
                    continue;
                }
                let yc = y[n_fixed + k];
                lambda += yc;
                for &(i, p) in &cut.support {
                    mu[i as usize] += yc * p;
                }
            }
            obstacles.push(CbcDuals { eta, s, lambda, mu });
        }
        CbcOutcome::Solved {
            v,
            y_fixed: y[..n_fixed].to_vec(),
            obstacles,
        }
    }
}
