//! The control QP's variables and rows, and the one writer that produces both its
//! sparsity pattern (at construction) and its values (every step).
//!
//! Variables `z = [u (m) | δ (1 if CLF) | per cvar-cbc obstacle: η, s_1..s_N | slacks σ_j (relaxed only)]`.
//! Rows, each `aᵀz ≤ b`:
//! ```text
//!   CLF        ∇V·g u − δ            ≤ −∇V·f − γV                     (if CLF)
//!   barrier j  ∇φ_j·g u  [− σ_j]     ≤ −∇φ_j·f − κ_j φ_j              (not cvar-cbc)
//!   cvar-cbc j η_j + Σ_m p_m s_jm/(1−α) ≤ 0  [− σ_j]
//!              ∇φ_jm·g u − η_j − s_jm ≤ −∇φ_jm·f − κ_j φ_jm,  −s_jm ≤ 0
//!   box        u ≤ u_hi,  −u ≤ −u_lo
//!   slacks     −σ_j ≤ 0                                              (relaxed only)
//! ```

use nalgebra::{DMatrix, DVector};

use super::qp::DenseQp;
use super::rows::ObstacleRow;

/// Sizes of the QP and the index of every variable and row.
#[derive(Debug, Clone, Copy)]
pub(super) struct QpLayout {
    pub m: usize,
    pub has_delta: bool,
    pub n_obs: usize,
    /// Samples per obstacle in cvar-cbc (0 otherwise).
    pub cbc_n: usize,
}

impl QpLayout {
    pub fn delta(&self) -> usize {
        self.m
    }
    pub fn cbc_base(&self, j: usize) -> usize {
        self.m + self.has_delta as usize + j * (1 + self.cbc_n)
    }
    pub fn n_hard(&self) -> usize {
        self.m
            + self.has_delta as usize
            + if self.cbc_n > 0 {
                self.n_obs * (1 + self.cbc_n)
            } else {
                0
            }
    }
    pub fn slack(&self, j: usize) -> usize {
        self.n_hard() + j
    }
    fn rows_barrier(&self) -> usize {
        if self.cbc_n > 0 {
            self.n_obs * (1 + 2 * self.cbc_n)
        } else {
            self.n_obs
        }
    }
    pub fn row_clf(&self) -> usize {
        0
    }
    pub fn row_barrier0(&self) -> usize {
        self.has_delta as usize
    }
    pub fn row_box0(&self) -> usize {
        self.row_barrier0() + self.rows_barrier()
    }
    pub fn m_hard(&self) -> usize {
        self.row_box0() + 2 * self.m
    }
    /// The first (for cvar-cbc: the CVaR) row of obstacle `j`.
    pub fn first_row_of_obstacle(&self, j: usize) -> usize {
        if self.cbc_n > 0 {
            self.row_barrier0() + j * (1 + 2 * self.cbc_n)
        } else {
            self.row_barrier0() + j
        }
    }

    /// The hard (`relaxed = false`) or relaxed QP with this layout and the sparsity
    /// pattern [`QpLayout::write`] produces.
    pub fn qp(&self, relaxed: bool, reuse: bool) -> DenseQp {
        let n = self.n_hard() + if relaxed { self.n_obs } else { 0 };
        let m = self.m_hard() + if relaxed { self.n_obs } else { 0 };
        let mut pattern = Pattern {
            n,
            stored: vec![false; n * m],
        };
        self.write(relaxed, None, &mut pattern);
        DenseQp::with_pattern(n, m, reuse, |r, c| pattern.stored[r * n + c])
    }

    /// Writes every structural entry of `A` and every `b` of the rows above into
    /// `sink`: the values of `data`, or zeros with `None` (the pattern).
    pub fn write(&self, relaxed: bool, data: Option<&RowData<'_>>, sink: &mut impl Sink) {
        let m = self.m;
        let val = |f: &dyn Fn(&RowData<'_>) -> f64| data.map_or(0.0, f);
        if self.has_delta {
            let r = self.row_clf();
            for i in 0..m {
                sink.a(r, i, val(&|d| d.clf.map_or(0.0, |(a, _)| a[i])));
            }
            sink.a(r, self.delta(), -1.0);
            sink.b(r, val(&|d| d.clf.map_or(0.0, |(_, b)| b)));
        }
        if self.cbc_n == 0 {
            for j in 0..self.n_obs {
                let r = self.row_barrier0() + j;
                for i in 0..m {
                    sink.a(r, i, val(&|d| d.rows[j].lg[i]));
                }
                sink.b(
                    r,
                    val(&|d| {
                        let row = &d.rows[j];
                        -row.grad.dot(d.f) - row.gain * row.value
                    }),
                );
                if relaxed {
                    sink.a(r, self.slack(j), -1.0);
                }
            }
        } else {
            let ns = self.cbc_n;
            let p = 1.0 / ns as f64;
            for j in 0..self.n_obs {
                let r0 = self.first_row_of_obstacle(j);
                let base = self.cbc_base(j);
                // η + Σ p s_m/(1−α) ≤ 0
                sink.a(r0, base, 1.0);
                for s in 0..ns {
                    sink.a(r0, base + 1 + s, val(&|d| p / (1.0 - d.alpha)));
                }
                sink.b(r0, val(&|d| -d.rows[j].cbc.margin));
                if relaxed {
                    sink.a(r0, self.slack(j), -1.0);
                }
                for s in 0..ns {
                    let r = r0 + 1 + s;
                    let n = data.map_or(0, |d| d.f.len());
                    let rg = s * n..(s + 1) * n;
                    for i in 0..m {
                        sink.a(
                            r,
                            i,
                            val(&|d| {
                                dot(d.g.column(i).as_slice(), &d.rows[j].cbc.grads[rg.clone()])
                            }),
                        );
                    }
                    sink.a(r, base, -1.0);
                    sink.a(r, base + 1 + s, -1.0);
                    sink.b(
                        r,
                        val(&|d| {
                            let c = &d.rows[j].cbc;
                            -dot(&c.grads[rg.clone()], d.f.as_slice()) - d.rows[j].gain * c.vals[s]
                        }),
                    );
                    let r2 = r0 + 1 + ns + s;
                    sink.a(r2, base + 1 + s, -1.0);
                    sink.b(r2, 0.0);
                }
            }
        }
        let rb = self.row_box0();
        for i in 0..m {
            sink.a(rb + 2 * i, i, 1.0);
            sink.b(rb + 2 * i, val(&|d| d.u_hi[i]));
            sink.a(rb + 2 * i + 1, i, -1.0);
            sink.b(rb + 2 * i + 1, val(&|d| -d.u_lo[i]));
        }
        if relaxed {
            let rs = self.m_hard();
            for j in 0..self.n_obs {
                sink.a(rs + j, self.slack(j), -1.0);
                sink.b(rs + j, 0.0);
            }
        }
    }
}

/// The step's data the rows are written from.
pub(super) struct RowData<'a> {
    pub f: &'a DVector<f64>,
    pub g: &'a DMatrix<f64>,
    /// The CLF row `(∇V·g, −∇V·f − γV)`, if the objective has one.
    pub clf: Option<(&'a [f64], f64)>,
    pub rows: &'a [ObstacleRow],
    pub u_lo: &'a DVector<f64>,
    pub u_hi: &'a DVector<f64>,
    /// `α` of the cvar-cbc rows.
    pub alpha: f64,
}

/// Where [`QpLayout::write`] puts the entries.
pub(super) trait Sink {
    fn a(&mut self, row: usize, col: usize, v: f64);
    fn b(&mut self, row: usize, v: f64);
}

impl Sink for DenseQp {
    fn a(&mut self, row: usize, col: usize, v: f64) {
        self.set_a(row, col, v);
    }
    fn b(&mut self, row: usize, v: f64) {
        self.set_b(row, v);
    }
}

/// Records which entries are written: the sparsity pattern.
struct Pattern {
    n: usize,
    stored: Vec<bool>,
}

impl Sink for Pattern {
    fn a(&mut self, row: usize, col: usize, _v: f64) {
        self.stored[row * self.n + col] = true;
    }
    fn b(&mut self, _row: usize, _v: f64) {}
}

pub(super) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
