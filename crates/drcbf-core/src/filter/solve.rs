//! Rows → QP → input: the step's QP (hard, then relaxed), the exact cutting-plane
//! loop of `cvar-cbc`, and the input with its barrier conditions.

use std::time::Instant;

use nalgebra::DVector;

use super::config::{cbc_alpha, FilterKind, Objective};
use super::diagnostics::{FilterOutput, FilterStatus, StepDiagnostics};
use super::layout::{dot, RowData};
use super::qp::{QpSolver, QpStatus};
use super::{cbc_exact, copy_into, rows, SafetyFilter};

/// The largest CLF error norm the QP sees (state units: metres and radians for the
/// built-in robots, 2.4 times the Dubins car's start-to-goal distance).
pub const CLF_MAX_ERROR: f64 = 10.0;

impl SafetyFilter {
    /// Rows → QP: the hard QP, and the relaxed one if the hard one has no
    /// solution; the answer in `ws.z`, `ws.y`. Returns the status and whether the
    /// relaxed QP answered.
    pub(super) fn solve_qp(&mut self, diag: &mut StepDiagnostics) -> (FilterStatus, bool, bool) {
        let l = self.layout;
        let t_qp = Instant::now();
        // cvar-cbc on the active-set solver: the exact cutting-plane loop first; the
        // full Rockafellar–Uryasev QP goes to Clarabel only when the loop gives up.
        let exact_cbc =
            self.cfg.kind == FilterKind::CvarCbc && self.cfg.qp_solver == QpSolver::ActiveSet;
        let mut filled = false;
        let hard = match exact_cbc.then(|| self.solve_cbc_exact(false)).flatten() {
            Some(o) => {
                diag.qp_iterations = self.cbc_solver.iterations();
                diag.qp_solver = Some(QpSolver::ActiveSet);
                o
            }
            None => {
                self.fill_qp();
                filled = true;
                let o = self.qp_hard.solve_in_place();
                diag.qp_iterations = self.qp_hard.stats().iterations;
                diag.qp_solver = Some(self.qp_hard.stats().solver);
                if let QpStatus::Solved { .. } = o {
                    let (z, y) = self.qp_hard.solution();
                    copy_into(&mut self.ws.z, z);
                    copy_into(&mut self.ws.y, y);
                }
                o
            }
        };
        let result = match hard {
            QpStatus::Solved { .. } => (FilterStatus::Optimal, true, false),
            QpStatus::Infeasible | QpStatus::Failed(_) => {
                let exact = exact_cbc.then(|| self.solve_cbc_exact(true)).flatten();
                let relaxed = match exact {
                    Some(o) => {
                        diag.qp_iterations += self.cbc_solver.iterations();
                        diag.qp_solver = Some(QpSolver::ActiveSet);
                        o
                    }
                    None => {
                        if !filled {
                            self.fill_qp();
                        }
                        let o = self.qp_relaxed.solve_in_place();
                        diag.qp_iterations += self.qp_relaxed.stats().iterations;
                        diag.qp_solver = Some(self.qp_relaxed.stats().solver);
                        if let QpStatus::Solved { .. } = o {
                            let (z, y) = self.qp_relaxed.solution();
                            copy_into(&mut self.ws.z, z);
                            copy_into(&mut self.ws.y, y);
                        }
                        o
                    }
                };
                match relaxed {
                    QpStatus::Solved { .. } => {
                        let z = &self.ws.z;
                        let max_slack = (0..l.n_obs)
                            .map(|j| z[l.slack(j)].max(0.0))
                            .fold(0.0, f64::max);
                        self.relaxed_count += 1;
                        (FilterStatus::Relaxed { max_slack }, true, true)
                    }
                    other => {
                        let reason = |o: &QpStatus| match o {
                            QpStatus::Failed(r) => r.clone(),
                            _ => "infeasible".to_owned(),
                        };
                        self.fallback_count += 1;
                        self.ws.y.clear();
                        (
                            FilterStatus::Fallback {
                                reason: format!(
                                    "hard QP {}; relaxed QP {}",
                                    reason(&hard),
                                    reason(&other)
                                ),
                            },
                            false,
                            false,
                        )
                    }
                }
            }
        };
        diag.qp_time = t_qp.elapsed();
        result
    }

    /// QP → input: the solution (or the nominal input) clamped to the box, and the
    /// barrier conditions, slacks and activity at the applied input.
    pub(super) fn apply(
        &mut self,
        (status, solved, relaxed): (FilterStatus, bool, bool),
        out: &mut FilterOutput,
    ) {
        let l = self.layout;
        let n = self.model.state_dim();
        let ws = &mut self.ws;
        for i in 0..l.m {
            let v = if solved { ws.z[i] } else { ws.u_nom[i] };
            ws.u[i] = v.clamp(self.u_lo[i], self.u_hi[i]);
        }
        out.u.clear();
        out.u.extend(ws.u.iter());
        let diag = &mut out.diagnostics;
        if solved && l.has_delta {
            diag.delta = ws.z[l.delta()];
        }
        // xdot = f + g u
        ws.g.mul_to(&ws.u, &mut ws.gu);
        for i in 0..n {
            ws.xdot[i] = ws.f[i] + ws.gu[i];
        }
        for (j, row) in ws.rows.iter().enumerate() {
            let od = &mut diag.obstacles[j];
            od.condition = if self.cfg.kind == FilterKind::CvarCbc {
                let cbc = &row.cbc;
                ws.conds.clear();
                ws.conds.extend(
                    cbc.vals
                        .iter()
                        .zip(cbc.grads.chunks_exact(n))
                        .map(|(v, gr)| dot(gr, ws.xdot.as_slice()) + row.gain * v),
                );
                rows::cbc_value(
                    &mut self.engine,
                    &self.cfg.measure,
                    &ws.conds,
                    &mut ws.est_aux,
                ) + cbc.margin
            } else {
                row.grad.dot(&ws.xdot) + row.gain * row.value
            };
            if solved && relaxed {
                od.slack = ws.z[l.slack(j)].max(0.0);
            }
            let r = l.first_row_of_obstacle(j);
            od.active = ws.y.get(r).is_some_and(|v| *v > 1e-6);
        }
        diag.u.clear();
        diag.u.extend_from_slice(&out.u);
        diag.status = Some(status);
    }

    /// The CLF row `(∇V·g, −∇V·f − γV)` at the current state, into `ws.clf_a`.
    ///
    /// The error `e = x − x_goal` is capped at [`CLF_MAX_ERROR`] in norm (a goal
    /// farther away is replaced by the point that far towards it, each step): with
    /// `V = ½‖e‖²` of a goal 400 away, `γV ≈ 8·10⁴` made both QPs numerically
    /// infeasible to Clarabel and every step fell back to the clamped nominal input,
    /// straight into the obstacle. Within the cap nothing changes.
    pub(super) fn clf_row(&mut self) -> Option<f64> {
        let Objective::Clf { goal, rate, .. } = &self.cfg.objective else {
            return None;
        };
        let ws = &mut self.ws;
        for ((e, x), g) in ws.e.iter_mut().zip(ws.x.iter()).zip(goal) {
            *e = x - g;
        }
        let norm = ws.e.norm();
        if norm > CLF_MAX_ERROR {
            ws.e.scale_mut(CLF_MAX_ERROR / norm);
        }
        ws.gt.mul_to(&ws.e, &mut ws.clf_a);
        Some(-ws.e.dot(&ws.f) - rate * 0.5 * ws.e.norm_squared())
    }

    /// Writes the step's costs and rows into both QPs.
    fn fill_qp(&mut self) {
        let l = self.layout;
        let clf_b = self.clf_row();
        let ws = &self.ws;
        let data = RowData {
            f: &ws.f,
            g: &ws.g,
            clf: clf_b.map(|b| (ws.clf_a.as_slice(), b)),
            rows: &ws.rows,
            u_lo: &self.u_lo,
            u_hi: &self.u_hi,
            alpha: cbc_alpha(&self.cfg.measure).unwrap_or(0.5),
        };
        for (qi, qp) in [&mut self.qp_hard, &mut self.qp_relaxed]
            .into_iter()
            .enumerate()
        {
            // Cost: −2 u_nom for min-norm; the CLF objective has no linear term.
            if let Objective::MinNorm = self.cfg.objective {
                for i in 0..l.m {
                    qp.q_mut()[i] = -2.0 * ws.u_nom[i];
                }
            }
            l.write(qi == 1, Some(&data), qp);
        }
    }
    /// The hard (`relaxed = false`) or relaxed `cvar-cbc` QP by the exact
    /// cutting-plane loop ([`cbc_exact`]), its answer in the full QP's layout
    /// (`η`, `s_m` and every row's multiplier recovered); `None` (counted as handed
    /// over) when the loop cannot certify one.
    fn solve_cbc_exact(&mut self, relaxed: bool) -> Option<QpStatus> {
        let alpha = cbc_alpha(&self.cfg.measure)?;
        self.fill_cbc_problem(relaxed, alpha);
        let Some(out) = self.cbc_solver.solve(&self.cbc_prob) else {
            self.cbc_handed_over += 1;
            return None;
        };
        let (v, y_fixed, obstacles) = match out {
            cbc_exact::CbcOutcome::Infeasible => return Some(QpStatus::Infeasible),
            cbc_exact::CbcOutcome::Solved {
                v,
                y_fixed,
                obstacles,
            } => (v, y_fixed, obstacles),
        };
        self.write_cbc_answer(relaxed, alpha, &v, &y_fixed, &obstacles);
        Some(QpStatus::Solved {
            reduced_accuracy: false,
        })
    }

    /// The reduced problem of the cutting-plane loop: costs, the fixed rows (CLF,
    /// box, slacks ≥ 0) and each obstacle's per-sample conditions `c_m(u)`.
    fn fill_cbc_problem(&mut self, relaxed: bool, alpha: f64) {
        let l = self.layout;
        let ws = &self.ws;
        let (x, f, g, u_nom) = (&ws.x, &ws.f, &ws.g, &ws.u_nom);
        let m = l.m;
        let nd = l.has_delta as usize;
        let prob = &mut self.cbc_prob;
        prob.m = m;
        prob.has_delta = l.has_delta;
        prob.relaxed = relaxed;
        prob.beta = 1.0 - alpha;
        let n_obs = ws.rows.len();
        let nv = m + nd + if relaxed { n_obs } else { 0 };
        prob.p.clear();
        prob.p.resize(nv, 0.0);
        prob.q.clear();
        prob.q.resize(nv, 0.0);
        match &self.cfg.objective {
            Objective::Clf { q_u, q_delta, .. } => {
                for (i, qi) in q_u.iter().enumerate() {
                    prob.p[i] = 2.0 * qi;
                }
                prob.p[m] = 2.0 * q_delta;
            }
            Objective::MinNorm => {
                for i in 0..m {
                    prob.p[i] = 2.0;
                    prob.q[i] = -2.0 * u_nom[i];
                }
            }
        }
        if relaxed {
            for j in 0..n_obs {
                prob.p[m + nd + j] = 2.0 * self.cfg.slack_penalty;
                prob.q[m + nd + j] = self.cfg.slack_penalty;
            }
        }
        // Fixed rows: CLF, box, σ ≥ 0 — in the order the multipliers map back.
        prob.fixed_a.clear();
        prob.fixed_b.clear();
        if let Objective::Clf { goal, rate, .. } = &self.cfg.objective {
            let e = x - DVector::from_column_slice(goal);
            let a = g.transpose() * &e;
            let start = prob.fixed_a.len();
            prob.fixed_a.resize(start + nv, 0.0);
            prob.fixed_a[start..start + m].copy_from_slice(a.as_slice());
            prob.fixed_a[start + m] = -1.0;
            prob.fixed_b.push(-e.dot(f) - rate * 0.5 * e.norm_squared());
        }
        for i in 0..m {
            for (sign, bound) in [(1.0, self.u_hi[i]), (-1.0, -self.u_lo[i])] {
                let start = prob.fixed_a.len();
                prob.fixed_a.resize(start + nv, 0.0);
                prob.fixed_a[start + i] = sign;
                prob.fixed_b.push(bound);
            }
        }
        if relaxed {
            for j in 0..n_obs {
                let start = prob.fixed_a.len();
                prob.fixed_a.resize(start + nv, 0.0);
                prob.fixed_a[start + m + nd + j] = -1.0;
                prob.fixed_b.push(0.0);
            }
        }
        // c_m(u) = (gᵀ∇φ_m)·u + ∇φ_m·f + κ φ_m.
        prob.obstacles.resize_with(n_obs, Default::default);
        for (o, row) in prob.obstacles.iter_mut().zip(&ws.rows) {
            o.lg.clear();
            o.d.clear();
            let n = f.len();
            let rows = &row.cbc;
            for (v, gr) in rows.vals.iter().zip(rows.grads.chunks_exact(n)) {
                for i in 0..m {
                    o.lg.push(dot(g.column(i).as_slice(), gr));
                }
                o.d.push(dot(gr, f.as_slice()) + row.gain * v);
            }
            o.margin = rows.margin;
        }
    }

    /// The loop's answer in the full QP's layout: `z` (with `η`, `s_m`) and every
    /// row's multiplier in `ws.z`, `ws.y`.
    fn write_cbc_answer(
        &mut self,
        relaxed: bool,
        alpha: f64,
        v: &[f64],
        y_fixed: &[f64],
        obstacles: &[cbc_exact::CbcDuals],
    ) {
        let l = self.layout;
        let m = l.m;
        let nd = l.has_delta as usize;
        let ws = &mut self.ws;
        let n_obs = ws.rows.len();
        let extra = if relaxed { n_obs } else { 0 };
        let (z, y) = (&mut ws.z, &mut ws.y);
        z.clear();
        z.resize(l.n_hard() + extra, 0.0);
        z[..m + nd].copy_from_slice(&v[..m + nd]);
        y.clear();
        y.resize(l.m_hard() + extra, 0.0);
        let mut k = 0;
        if l.has_delta {
            y[l.row_clf()] = y_fixed[0];
            k = 1;
        }
        for r in 0..2 * m {
            y[l.row_box0() + r] = y_fixed[k + r];
        }
        let ns = l.cbc_n;
        let w = 1.0 / (ns as f64 * (1.0 - alpha));
        for (j, od) in obstacles.iter().enumerate() {
            let base = l.cbc_base(j);
            z[base] = od.eta;
            z[base + 1..base + 1 + ns].copy_from_slice(&od.s);
            let r0 = l.first_row_of_obstacle(j);
            y[r0] = od.lambda;
            for s in 0..ns {
                y[r0 + 1 + s] = od.mu[s];
                // Stationarity in s_m: λ/(βN) = μ_m + ν_m.
                y[r0 + 1 + ns + s] = (od.lambda * w - od.mu[s]).max(0.0);
            }
            if relaxed {
                z[l.slack(j)] = v[m + nd + j];
                y[l.m_hard() + j] = y_fixed[k + 2 * m + j];
            }
        }
    }
}
