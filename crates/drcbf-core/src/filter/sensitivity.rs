//! Exact derivatives of the last step's filtered input `u*` with respect to the
//! state `x`, the nominal input `u_nom` and the parameters θ
//! ([`SafetyFilter::sensitivity_into`]; the math, θ and every degenerate case:
//! `docs/derivatives.md`).
//!
//! At the solved QP `min ½zᵀPz + qᵀz s.t. Az ≤ b` with strongly active set `E`
//! (rows with dual `y > tol`, input-box rows included) the KKT system
//! `[P A_Eᵀ; A_E 0][dz; dy_E] = [−dP z − dq − dA_Eᵀ y_E; db_E − dA_E z]` is
//! factored once (dense LU, partial pivoting, buffers reused) and solved for one
//! right-hand side per direction. The QP data derivatives `(dP, dq, dA, db)` are
//! exact in closed form where the rows give them (`u_nom`, gains, CLF weights,
//! slack penalty, and `x` on relative-degree-1 `cbf` / `dr-cbf` rows with `∇²φ`
//! and an exact `∂g/∂x`), else central differences of the QP data, re-running the
//! filter's own rows at the perturbed point on the same samples, flagged per
//! column ([`ColumnSource`]). The QP data are built into the sensitivity's own
//! buffers: the step's QPs and solvers are never touched, so a step after a
//! sensitivity is bit for bit the step without it.

use nalgebra::{DMatrix, DVector};

use super::config::{FilterError, FilterKind, Objective};
use super::diagnostics::{FilterStatus, StepDiagnostics};
use super::layout::{RowData, Sink};
use super::params::Slot;
use super::solve::CLF_MAX_ERROR;
use super::{config::cbc_alpha, rows, SafetyFilter};
use crate::risk::EvalPath;

/// How a column's QP data derivative was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ColumnSource {
    /// Closed form (the derivative is exact up to rounding).
    #[default]
    Exact,
    /// Central differences of the QP data (or of the nominal input), step
    /// `h = cbrt(ε_mach)·max(1, |v|)`: error `O(h²)`, about `1e-10` relative.
    Central,
    /// Forward differences (the central point `v − h` is outside the domain, e.g.
    /// `epsilon = 0`), step `h = sqrt(ε_mach)·max(1, |v|)`: error `O(h)`.
    Forward,
}

/// What is degenerate about the last step's derivative, and how each column was
/// obtained (`docs/derivatives.md#degenerate-cases`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SensitivityFlags {
    /// Tight rows with dual ≈ 0: treated as inactive, so the derivative is
    /// one-sided (valid for perturbations that loosen those rows).
    pub weakly_active_rows: u32,
    /// The relaxed QP answered: its slacks are variables of the differentiated QP.
    pub relaxed: bool,
    /// Both QPs failed: `u = clamp(u_nom)`, differentiated as such.
    pub fallback: bool,
    /// An input-box row is active: those inputs have zero derivative (in the
    /// directions that keep it active).
    pub box_active: bool,
    /// A risk program reported a non-unique VaR / tied samples: the derivative is
    /// one generalised gradient (the one of the weights the rows used).
    pub nonunique_var: bool,
    /// `kind = none`: `u = clamp(u_nom)`.
    pub unfiltered: bool,
    /// QP variables with no curvature and no active row (`cvar-cbc`'s `η`, `s` of
    /// an obstacle whose CVaR row is inactive): held fixed, they do not move `u`.
    pub free_variables: u32,
    /// Per column of `du_dx`: exact or differenced.
    pub x_columns: Vec<ColumnSource>,
    /// Per column of `du_dtheta`: exact or differenced.
    pub theta_columns: Vec<ColumnSource>,
}

/// `∂u*/∂x`, `∂u*/∂u_nom`, `∂u*/∂θ` of the last step's filtered input.
#[derive(Debug, Clone, PartialEq)]
pub struct FilterSensitivity {
    /// `m × n`.
    pub du_dx: DMatrix<f64>,
    /// `m × m` (zero for the CLF objective, which makes its own nominal).
    pub du_dunom: DMatrix<f64>,
    /// `m × p`, θ in the order of [`SafetyFilter::parameter_names`].
    pub du_dtheta: DMatrix<f64>,
    /// Degenerate cases and per-column sources.
    pub flags: SensitivityFlags,
    /// A request, not a result: difference the QP data of every `x` and θ column
    /// even where a closed form exists (to check the exact path against the
    /// differenced one). `false` by default.
    pub differenced_only: bool,
    /// A request: skip the θ columns (`du_dtheta` is then `m × 0`), for callers
    /// that differentiate in `x` and `u_nom` only (the θ columns without a closed
    /// form cost two row evaluations each). `false` by default.
    pub skip_theta: bool,
}

impl Default for FilterSensitivity {
    fn default() -> Self {
        Self {
            du_dx: DMatrix::zeros(0, 0),
            du_dunom: DMatrix::zeros(0, 0),
            du_dtheta: DMatrix::zeros(0, 0),
            flags: SensitivityFlags::default(),
            differenced_only: false,
            skip_theta: false,
        }
    }
}

/// How the last step ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum LastKind {
    Optimal,
    Relaxed,
    Fallback,
    Unfiltered,
}

/// What the sensitivity needs of the last step.
#[derive(Debug)]
pub(super) struct LastStep {
    pub taken: bool,
    x: Vec<f64>,
    u_nom: Vec<f64>,
    kind: LastKind,
    nonunique: bool,
}

impl LastStep {
    pub fn new(n: usize, m: usize) -> Self {
        Self {
            taken: false,
            x: vec![0.0; n],
            u_nom: vec![0.0; m],
            kind: LastKind::Unfiltered,
            nonunique: false,
        }
    }
}

/// One QP's data: `A`, `b`, `diag P`, `q`.
#[derive(Debug)]
struct QpData {
    a: DMatrix<f64>,
    b: DVector<f64>,
    pd: Vec<f64>,
    q: Vec<f64>,
}

impl QpData {
    fn new(rows: usize, cols: usize) -> Self {
        Self {
            a: DMatrix::zeros(rows, cols),
            b: DVector::zeros(rows),
            pd: vec![0.0; cols],
            q: vec![0.0; cols],
        }
    }
    fn clear(&mut self) {
        self.a.fill(0.0);
        self.b.fill(0.0);
        self.pd.fill(0.0);
        self.q.fill(0.0);
    }
    /// `self = (p − m) / s`.
    fn diff(&mut self, p: &QpData, m: &QpData, s: f64) {
        for (d, (x, y)) in self.a.iter_mut().zip(p.a.iter().zip(m.a.iter())) {
            *d = (x - y) / s;
        }
        for (d, (x, y)) in self.b.iter_mut().zip(p.b.iter().zip(m.b.iter())) {
            *d = (x - y) / s;
        }
        for (d, (x, y)) in self.pd.iter_mut().zip(p.pd.iter().zip(&m.pd)) {
            *d = (x - y) / s;
        }
        for (d, (x, y)) in self.q.iter_mut().zip(p.q.iter().zip(&m.q)) {
            *d = (x - y) / s;
        }
    }
}

impl Sink for QpData {
    fn a(&mut self, row: usize, col: usize, v: f64) {
        self.a[(row, col)] = v;
    }
    fn b(&mut self, row: usize, v: f64) {
        self.b[row] = v;
    }
}

/// The sensitivity's buffers (built by the first call, reused after).
#[derive(Debug)]
pub(super) struct SensWork {
    base: QpData,
    plus: QpData,
    minus: QpData,
    d: QpData,
    z: Vec<f64>,
    y: Vec<f64>,
    act: Vec<usize>,
    fixed: Vec<bool>,
    kkt: Vec<f64>,
    perm: Vec<usize>,
    rhs: Vec<f64>,
    x0: Vec<f64>,
    un0: Vec<f64>,
    xs: Vec<f64>,
    xv: DVector<f64>,
    dg: DMatrix<f64>,
    hess: Vec<DMatrix<f64>>,
    slots: Vec<Slot>,
    diag: StepDiagnostics,
    u_plus: Vec<f64>,
    u_minus: Vec<f64>,
    lo: DVector<f64>,
    hi: DVector<f64>,
}

/// The differencing step of a value `v`: `cbrt(ε)·max(1, |v|)` (central).
fn step_of(v: f64) -> f64 {
    f64::EPSILON.cbrt() * v.abs().max(1.0)
}

/// A direction of differentiation.
#[derive(Debug, Clone, Copy)]
enum Dir {
    X(usize),
    Theta(usize),
}

impl SafetyFilter {
    /// Records what [`SafetyFilter::sensitivity_into`] needs of the step just
    /// taken (copies only; no arithmetic of the step changes).
    pub(super) fn record_last(&mut self, diag: &StepDiagnostics) {
        let last = &mut self.last;
        last.x.copy_from_slice(self.ws.x.as_slice());
        last.u_nom.copy_from_slice(self.ws.u_nom.as_slice());
        last.kind = match diag.status {
            Some(FilterStatus::Relaxed { .. }) => LastKind::Relaxed,
            Some(FilterStatus::Fallback { .. }) => LastKind::Fallback,
            Some(FilterStatus::Unfiltered) | None => LastKind::Unfiltered,
            Some(FilterStatus::Optimal) => LastKind::Optimal,
        };
        last.nonunique = diag.obstacles.iter().any(|o| o.nonunique);
        last.taken = true;
    }

    /// The sensitivity of the last step's filtered input (same `x`, `u_nom` and
    /// samples) into `sens`, reusing its buffers: after the first call, no
    /// allocation on the closed-form risk path (as [`SafetyFilter::step_into`]).
    ///
    /// `Err` when no step has been taken since construction or since
    /// [`SafetyFilter::set_parameters`] (or the last step failed), when a row builder fails at a perturbed point, or when the KKT
    /// matrix is singular (never a NaN). See `docs/derivatives.md`.
    pub fn sensitivity_into(&mut self, sens: &mut FilterSensitivity) -> Result<(), FilterError> {
        if !self.last.taken {
            return Err(FilterError::Sensitivity(
                "no step has been taken (or the last one failed)".into(),
            ));
        }
        let mut w = match self.sens.take() {
            Some(w) => w,
            None => Box::new(self.sens_work()),
        };
        let r = self.sensitivity_with(&mut w, sens);
        // Leave the workspace at the step's state whatever happened.
        let restore = self.restore_base(&mut w);
        self.sens = Some(w);
        r.and(restore)
    }

    /// [`SafetyFilter::sensitivity_into`] into a new [`FilterSensitivity`].
    pub fn sensitivity(&mut self) -> Result<FilterSensitivity, FilterError> {
        let mut s = FilterSensitivity::default();
        self.sensitivity_into(&mut s)?;
        Ok(s)
    }

    fn sens_work(&self) -> SensWork {
        let l = self.layout;
        let (n, m, n_obs) = (self.model.state_dim(), l.m, l.n_obs);
        let (nz, nr) = (l.n_hard() + n_obs, l.m_hard() + n_obs);
        let dim = nz + nr;
        let mut diag = StepDiagnostics::default();
        diag.obstacles.resize_with(n_obs, Default::default);
        let mut slots = Vec::new();
        self.theta_slots(&mut slots);
        SensWork {
            base: QpData::new(nr, nz),
            plus: QpData::new(nr, nz),
            minus: QpData::new(nr, nz),
            d: QpData::new(nr, nz),
            z: vec![0.0; nz],
            y: vec![0.0; nr],
            act: Vec::with_capacity(nr),
            fixed: vec![false; nz],
            kkt: vec![0.0; dim * dim],
            perm: vec![0; dim],
            rhs: vec![0.0; dim],
            x0: vec![0.0; n],
            un0: vec![0.0; m],
            xs: vec![0.0; n],
            xv: DVector::zeros(n),
            dg: DMatrix::zeros(n, m),
            hess: (0..n_obs).map(|_| DMatrix::zeros(n, n)).collect(),
            slots,
            diag,
            u_plus: vec![0.0; m],
            u_minus: vec![0.0; m],
            lo: DVector::zeros(m),
            hi: DVector::zeros(m),
        }
    }

    /// The workspace back at the last step's state and rows.
    fn restore_base(&mut self, w: &mut SensWork) -> Result<(), FilterError> {
        let x0 = &w.x0;
        self.load_state(x0, Some(&w.un0))?;
        if self.kind_rows.is_some() {
            self.rows(x0, &mut w.diag)?;
            self.clf_row();
        }
        Ok(())
    }

    /// The QP data of the step's (hard or relaxed) QP at `x` and the current θ,
    /// on the current samples, into `d`: the filter's own state, rows and row
    /// writer ([`super::layout::QpLayout::write`]), costs as `init_costs`.
    fn data_into(
        &mut self,
        x: &[f64],
        u_nom: &[f64],
        relaxed: bool,
        d: &mut QpData,
        diag: &mut StepDiagnostics,
    ) -> Result<(), FilterError> {
        self.load_state(x, Some(u_nom))?;
        self.rows(x, diag)?;
        let clf_b = self.clf_row();
        let l = self.layout;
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
        d.clear();
        l.write(relaxed, Some(&data), d);
        match &self.cfg.objective {
            Objective::Clf { q_u, q_delta, .. } => {
                for (i, qi) in q_u.iter().enumerate() {
                    d.pd[i] = 2.0 * qi;
                }
                d.pd[l.delta()] = 2.0 * q_delta;
            }
            Objective::MinNorm => {
                for i in 0..l.m {
                    d.pd[i] = 2.0;
                    d.q[i] = -2.0 * ws.u_nom[i];
                }
            }
        }
        if relaxed {
            let pen = self.cfg.slack_penalty;
            for j in 0..l.n_obs {
                d.pd[l.slack(j)] = 2.0 * pen;
                d.q[l.slack(j)] = pen;
            }
        }
        Ok(())
    }

    /// Moves direction `dir` to `base + delta` (`Err` with a θ outside its domain).
    fn shift(&mut self, w: &mut SensWork, dir: Dir, v0: f64, delta: f64) -> Result<(), ()> {
        match dir {
            Dir::X(i) => {
                w.xs.copy_from_slice(&w.x0);
                w.xs[i] = v0 + delta;
                Ok(())
            }
            Dir::Theta(k) => {
                let slot = w.slots[k];
                let v = v0 + delta;
                super::params::domain(slot, v).map_err(|_| ())?;
                w.xs.copy_from_slice(&w.x0);
                self.theta_set_raw(slot, v).map_err(|_| ())
            }
        }
    }

    fn unshift(&mut self, w: &SensWork, dir: Dir, v0: f64) {
        if let Dir::Theta(k) = dir {
            // The same value back: the same bits.
            let _ = self.theta_set_raw(w.slots[k], v0);
        }
    }

    /// The differenced QP data derivative of `dir` into `w.d`.
    fn diff_data(
        &mut self,
        w: &mut SensWork,
        dir: Dir,
        relaxed: bool,
    ) -> Result<ColumnSource, FilterError> {
        let v0 = match dir {
            Dir::X(i) => w.x0[i],
            Dir::Theta(k) => self.theta_get(w.slots[k]),
        };
        let h = step_of(v0);
        let central = self.shift(w, dir, v0, -h).is_ok();
        let source = if central {
            let xs = std::mem::take(&mut w.xs);
            let r = self.data_into(&xs, &w.un0, relaxed, &mut w.minus, &mut w.diag);
            w.xs = xs;
            self.unshift(w, dir, v0);
            r?;
            ColumnSource::Central
        } else {
            ColumnSource::Forward
        };
        let h = if central {
            h
        } else {
            f64::EPSILON.sqrt() * v0.abs().max(1.0)
        };
        if self.shift(w, dir, v0, h).is_err() {
            return Err(FilterError::Sensitivity(format!(
                "cannot perturb direction {dir:?} from {v0}"
            )));
        }
        let xs = std::mem::take(&mut w.xs);
        let r = self.data_into(&xs, &w.un0, relaxed, &mut w.plus, &mut w.diag);
        w.xs = xs;
        self.unshift(w, dir, v0);
        r?;
        if central {
            w.d.diff(&w.plus, &w.minus, 2.0 * h);
        } else {
            w.d.diff(&w.plus, &w.base, h);
        }
        Ok(source)
    }
}

mod kkt;

impl SafetyFilter {
    fn sensitivity_with(
        &mut self,
        w: &mut SensWork,
        sens: &mut FilterSensitivity,
    ) -> Result<(), FilterError> {
        kkt::run(self, w, sens)
    }

    /// Whether the x columns can be exact: `cbf` (degree 1) or `dr-cbf` on the
    /// closed-form path, a model with exact `∂g/∂x`, an uncapped CLF error.
    fn x_exact_possible(&self) -> bool {
        let kind_ok = match self.cfg.kind {
            FilterKind::Cbf => self.degree == 1,
            FilterKind::DrCbf => self.cfg.path == EvalPath::ClosedForm,
            _ => false,
        };
        let clf_ok = match &self.cfg.objective {
            Objective::Clf { goal, .. } => {
                let e2: f64 = self
                    .ws
                    .x
                    .iter()
                    .zip(goal)
                    .map(|(x, g)| (x - g) * (x - g))
                    .sum();
                e2.sqrt() <= CLF_MAX_ERROR
            }
            Objective::MinNorm => true,
        };
        kind_ok && clf_ok && self.model.dg_dx_exact()
    }

    /// `∇²φ_j` of every obstacle at the base state into `w.hess`: `None` if a
    /// row kind has none, else whether any is non-unique.
    fn base_hessians(&mut self, w: &mut SensWork) -> Result<Option<bool>, FilterError> {
        let kind = self.cfg.kind;
        let mut nonunique = false;
        for j in 0..self.barriers.len() {
            let (mut cx, _, _) = self.cx(j, &w.x0);
            match rows::row_hessian(kind, &mut cx, &mut w.hess[j])? {
                Some(nu) => nonunique |= nu,
                None => return Ok(None),
            }
        }
        Ok(Some(nonunique))
    }

    /// Exact `∂(QP data)/∂x_i` of the degree-1 `cbf` / `dr-cbf` rows and the CLF
    /// row at the base state (the workspace holds its `f`, `g`, `J_f`, rows) into
    /// `w.d`; the box's x-dependence by central differences of
    /// [`ControlAffine::input_bounds_at`](crate::dynamics::ControlAffine::input_bounds_at)
    /// (`Central` if it moves).
    fn exact_x_data(&mut self, w: &mut SensWork, i: usize) -> ColumnSource {
        let l = self.layout;
        let (n, m) = (w.x0.len(), l.m);
        let ws = &self.ws;
        w.d.clear();
        w.xv.copy_from_slice(&w.x0);
        self.model.dg_dx_into(&w.xv, i, &mut w.dg);
        for (j, row) in ws.rows.iter().enumerate() {
            let r = l.row_barrier0() + j;
            let hs = &w.hess[j];
            for k in 0..m {
                let mut s = 0.0;
                for p in 0..n {
                    s += w.dg[(p, k)] * row.grad[p] + ws.g[(p, k)] * hs[(p, i)];
                }
                w.d.a[(r, k)] = s;
            }
            let mut s = 0.0;
            for p in 0..n {
                s += hs[(p, i)] * ws.f[p] + ws.jf[(p, i)] * row.grad[p];
            }
            w.d.b[r] = -s - row.gain * row.grad[i];
        }
        if let Objective::Clf { rate, .. } = &self.cfg.objective {
            let r = l.row_clf();
            for k in 0..m {
                let mut s = ws.g[(i, k)];
                for p in 0..n {
                    s += w.dg[(p, k)] * ws.e[p];
                }
                w.d.a[(r, k)] = s;
            }
            let mut s = ws.f[i];
            for p in 0..n {
                s += ws.e[p] * ws.jf[(p, i)];
            }
            w.d.b[r] = -s - rate * ws.e[i];
        }
        // The input box.
        let h = step_of(w.x0[i]);
        w.xv[i] = w.x0[i] + h;
        self.model.input_bounds_at(&w.xv, &mut w.lo, &mut w.hi);
        w.u_plus.copy_from_slice(w.hi.as_slice());
        w.u_minus.copy_from_slice(w.lo.as_slice());
        w.xv[i] = w.x0[i] - h;
        self.model.input_bounds_at(&w.xv, &mut w.lo, &mut w.hi);
        let rb = l.row_box0();
        let mut moved = false;
        for k in 0..m {
            let dhi = (w.u_plus[k] - w.hi[k]) / (2.0 * h);
            let dlo = (w.u_minus[k] - w.lo[k]) / (2.0 * h);
            moved |= dhi != 0.0 || dlo != 0.0;
            w.d.b[rb + 2 * k] = dhi;
            w.d.b[rb + 2 * k + 1] = -dlo;
        }
        if moved {
            ColumnSource::Central
        } else {
            ColumnSource::Exact
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::barrier::{Barrier, CircularObstacle};
    use crate::dynamics::{Unicycle, UnicycleParams};
    use crate::filter::FilterConfig;

    /// A fallback step (both QPs failed) is hard to provoke with a sound QP, so
    /// the recorded outcome is set by hand: the derivative is that of
    /// `clamp(u_nom)`, flagged.
    #[test]
    fn a_fallback_step_is_differentiated_as_the_clamped_nominal() {
        let cfg = FilterConfig {
            kind: FilterKind::Cbf,
            n_samples: 5,
            ..FilterConfig::default()
        };
        let model = Unicycle::new(UnicycleParams::symmetric(2.0, 3.0).unwrap());
        let o: Box<dyn Barrier> = Box::new(CircularObstacle::new("o", [1.5, 1.4], 0.5));
        let mut f = SafetyFilter::new(cfg, Box::new(model), vec![o]).unwrap();
        f.step(0.0, &[0.8, 1.4, 0.0], Some(&[1.0, 3.0, 0.2]))
            .unwrap();
        f.last.kind = LastKind::Fallback;
        let s = f.sensitivity().unwrap();
        assert!(s.flags.fallback && s.flags.box_active && !s.flags.unfiltered);
        let want = [1.0, 0.0, 1.0];
        for (i, wi) in want.iter().enumerate() {
            for j in 0..3 {
                assert_eq!(s.du_dunom[(i, j)], if i == j { *wi } else { 0.0 });
            }
        }
        assert!(s.du_dx.iter().chain(s.du_dtheta.iter()).all(|v| *v == 0.0));
    }
}
