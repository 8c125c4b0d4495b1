//! Safety filters: the paper's CLF-CBF QP with a (distributionally robust) barrier
//! row per obstacle, and its baselines, behind one [`SafetyFilter`].
//!
//! Per obstacle `j`, each step, the filter forms a scalar function `φ_j(x)` and its
//! gradient, then one row `∇φ_j·(f + g u) + κ φ_j ≤ 0` of the QP:
//!
//! | kind | `φ` | relative degree |
//! |---|---|---|
//! | `cbf` | `h(x, 0)` or `h(x, w₁)` (one noisy measurement) | 1 (2: `ψ = ḣ + κ₁h`) |
//! | `dr-cbf` | `R(x) = ρ(h(x, w₁..w_N))`, `∇R = Σ π_m ∇h(x, w_m)` | 1 |
//! | `cvar-cbc` | — the row is `CVaR_α` over samples of the per-sample barrier condition (Long et al. 2022), or its worst case over the W1 ball (`measure = wasserstein-ball`, additive noise) | 1 or 2 |
//! | `ho-dr-cbf` approximate | `ρ(ψ₁..ψ_N)`, `ψ_m = ∇h_m·f + κ₁ h_m` (paper Sec. III.C) | 2 |
//! | `ho-dr-cbf` exact | `ψ = ∇R·f + κ₁R` with `∇ψ = ∇²R f + J_fᵀ∇R + κ₁∇R` | 2 |
//!
//! The exact high-order method is the paper's future work 3. For the LP measures
//! the optimal dual weights are locally constant, so almost everywhere ∇²R is the
//! dual-weighted sum of the Hessians of *every* data term that depends on x:
//! `∇²R = Σ π_m ∇²h_m + d_hi ∇²c_hi + d_lo ∇²c_lo + d_r ε ∇²σ` (support bounds
//! `c_hi = h₀ + σ ξ_hi`, `c_lo = h₀ + σ ξ_lo`, ball radius `σε`; see
//! `add_support_terms`). Dropping the support terms is wrong exactly where the ball
//! is capped (`R = h + w_hi`, every π = 0).
//!
//! The relative degree of the barriers (1 or 2) is derived at construction from
//! the Lie derivatives `L_g h` and `L_g L_f h` at probe states, not configured.
//! Samples come from the filter's own noise model ([`SafetyFilter::step`]), from
//! the caller ([`SafetyFilter::step_with_samples`]) or from any [`Sampler`]
//! ([`SafetyFilter::step_with_sampler`], e.g. [`EmpiricalSampler`] over observed data).
//!
//! The step reads as its data flow: samples (the filter's own [`ModelSampler`],
//! the caller's slices or [`Sampler`]) → risk → rows (one `BarrierRows`
//! implementation per kind, `rows`) → QP (`layout`'s one row writer, `solve`) →
//! input. Configuration and its validating builder are in `config`
//! ([`FilterConfig::builder`]), the filter's construction in `build`, what a step
//! reports in `diagnostics`, the relative-degree test in `degree`; the QP solvers
//! are `qp` ([`DenseQp`]), [`active_set`] and `cbc_exact`.
//!
//! The input box `u_lo(x) ≤ u ≤ u_hi(x)` is the model's at the step's state
//! ([`ControlAffine::input_bounds_at`]): static for the built-in robots, narrowed by
//! the actuator force limits of an MJCF robot.
//!
//! When the barrier rows and the input box conflict, the filter re-solves with a
//! nonnegative slack on every barrier row at a large penalty and reports
//! [`FilterStatus::Relaxed`]; if the relaxed QP fails too (whichever solver ran)
//! it returns the nominal input clamped to the box, flagged
//! [`FilterStatus::Fallback`]. Neither panics.

pub mod active_set;
mod build;
mod cbc_exact;
mod config;
mod degree;
mod diagnostics;
mod layout;
mod params;
mod qp;
mod rows;
mod sampler;
mod sensitivity;
mod solve;

pub use config::{
    CbfMeasurement, FilterConfig, FilterConfigBuilder, FilterError, FilterKind, Gains, Objective,
    SampleRefresh, SampleSource,
};
pub use diagnostics::{FilterOutput, FilterStatus, ObstacleDiagnostics, StepDiagnostics};
pub use qp::{DenseQp, QpOutcome, QpSolver, QpStats, QpStatus};
pub use sampler::{EmpiricalSampler, ModelSampler, Sampler, SamplerError};
pub use sensitivity::{ColumnSource, FilterSensitivity, SensitivityFlags};

use std::time::{Duration, Instant};

use nalgebra::{DMatrix, DVector};

use crate::barrier::Barrier;
use crate::dynamics::ControlAffine;
use crate::risk::{self, RiskEstimate};
use config::{invalid, support_of};
use layout::QpLayout;
use rows::{BarrierRows, ObstacleRow, RowCx, Scratch};

/// A filter over a model and a set of barriers. Holds its sampler, sample
/// buffers, QP solvers and every scratch buffer of a step (built once, updated in
/// place).
pub struct SafetyFilter {
    cfg: FilterConfig,
    model: Box<dyn ControlAffine + Send + Sync>,
    barriers: Vec<Box<dyn Barrier>>,
    gains: Vec<Gains>,
    /// Relative degree of the barriers, derived at construction.
    degree: u8,
    /// The rows of the configured kind (`None` for `kind = none`).
    kind_rows: Option<Box<dyn BarrierRows>>,
    own: ModelSampler,
    engine: risk::RiskEngine,
    /// Samples per obstacle: `N × noise_dim`, row-major.
    samples: Vec<Vec<f64>>,
    /// `noise_dim` zeros per obstacle.
    zero_noise: Vec<Vec<f64>>,
    episode_samples_drawn: bool,
    qp_hard: DenseQp,
    qp_relaxed: DenseQp,
    layout: QpLayout,
    /// The input box at the current state ([`ControlAffine::input_bounds_at`],
    /// refreshed every step).
    u_lo: DVector<f64>,
    u_hi: DVector<f64>,
    ws: Workspace,
    relaxed_count: u64,
    fallback_count: u64,
    /// The exact `cvar-cbc` QP (cutting planes over the active-set method) and its
    /// data, rebuilt in place each step.
    cbc_solver: cbc_exact::CbcCutSolver,
    cbc_prob: cbc_exact::CbcProblem,
    /// `cvar-cbc` solves the cutting-plane loop left to Clarabel.
    cbc_handed_over: u64,
    /// Phase times of the current step (see [`StepDiagnostics::sample_time`]).
    sample_time: Duration,
    gradient_time: Duration,
    /// What the sensitivity needs of the last step (recorded, never read by a step).
    last: sensitivity::LastStep,
    /// The sensitivity's buffers, built by its first call.
    sens: Option<Box<sensitivity::SensWork>>,
}

/// The step's model data and scratch, sized at construction.
struct Workspace {
    x: DVector<f64>,
    f: DVector<f64>,
    g: DMatrix<f64>,
    gt: DMatrix<f64>,
    jf: DMatrix<f64>,
    jft: DMatrix<f64>,
    u_nom: DVector<f64>,
    /// `x − x_goal`, `∇V·g` of the CLF row.
    e: DVector<f64>,
    clf_a: DVector<f64>,
    u: DVector<f64>,
    gu: DVector<f64>,
    xdot: DVector<f64>,
    rows: Vec<ObstacleRow>,
    scratch: Scratch,
    /// The answer of the step's QP: `z`, `y`.
    z: Vec<f64>,
    y: Vec<f64>,
    conds: Vec<f64>,
    est_aux: RiskEstimate,
}

impl std::fmt::Debug for SafetyFilter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SafetyFilter")
            .field("cfg", &self.cfg)
            .field("barriers", &self.barriers)
            .finish()
    }
}

impl SafetyFilter {
    /// The configuration.
    pub fn config(&self) -> &FilterConfig {
        &self.cfg
    }

    /// The relative degree of the barriers (1 or 2), derived from the model and
    /// the barriers at construction.
    pub fn relative_degree(&self) -> u8 {
        self.degree
    }

    /// The barriers.
    pub fn barriers(&self) -> &[Box<dyn Barrier>] {
        &self.barriers
    }

    /// The model.
    pub fn model(&self) -> &(dyn ControlAffine + Send + Sync) {
        self.model.as_ref()
    }

    /// Steps that needed the relaxed QP, and steps that fell back, so far.
    pub fn counts(&self) -> (u64, u64) {
        (self.relaxed_count, self.fallback_count)
    }

    /// QP solves the active-set method left to Clarabel, so far (0 with
    /// [`QpSolver::Clarabel`]).
    pub fn qp_handed_over(&self) -> u64 {
        self.qp_hard.handed_over() + self.qp_relaxed.handed_over() + self.cbc_handed_over
    }

    /// Reseeds the sampling RNG and forgets per-episode samples (a new episode).
    pub fn reset(&mut self, seed: u64) {
        self.own.reseed(seed);
        self.episode_samples_drawn = false;
    }

    /// The current noise samples of obstacle `j` (`N × noise_dim`, row-major).
    pub fn samples(&self, j: usize) -> &[f64] {
        &self.samples[j]
    }

    /// Draws the step's samples from the filter's own noise model (every step, or
    /// once per episode).
    fn draw_own_samples(&mut self) {
        let fresh = match self.cfg.sampling {
            SampleRefresh::PerStep => true,
            SampleRefresh::PerEpisode => !self.episode_samples_drawn,
        };
        if !fresh {
            return;
        }
        let support = support_of(&self.cfg.measure);
        for (j, buf) in self.samples.iter_mut().enumerate() {
            // The model sampler cannot fail.
            let _ = self.own.fill(j, self.barriers[j].noise_dim(), buf);
            if let Some((lo, hi)) = support {
                // The controller's samples live in the declared support.
                buf.iter_mut().for_each(|w| *w = w.clamp(lo, hi));
            }
        }
        self.episode_samples_drawn = true;
    }

    /// One filter step at state `x` and time `t` on samples the filter draws from
    /// its own noise model (`FilterConfig::noise`, per step or per episode); `u_nom`
    /// is required for the min-norm objective (ignored by the CLF objective, which
    /// has its own nominal).
    pub fn step(
        &mut self,
        t: f64,
        x: &[f64],
        u_nom: Option<&[f64]>,
    ) -> Result<FilterOutput, FilterError> {
        let mut out = FilterOutput::default();
        self.step_into(t, x, u_nom, &mut out)?;
        Ok(out)
    }

    /// [`SafetyFilter::step`] into `out`, reusing its buffers: after the first
    /// step, no allocation on the closed-form risk path with the active-set QP
    /// (the uncertain-centre ball's cone program, `path = program` and Clarabel
    /// allocate inside their solvers).
    pub fn step_into(
        &mut self,
        t: f64,
        x: &[f64],
        u_nom: Option<&[f64]>,
        out: &mut FilterOutput,
    ) -> Result<(), FilterError> {
        let t0 = Instant::now();
        self.draw_own_samples();
        self.sample_time = t0.elapsed();
        self.filter(t, x, u_nom, out)
    }

    /// One filter step on the caller's samples: `samples[j]` holds obstacle `j`'s
    /// `N × noise_dim` values, row-major (`N = FilterConfig::n_samples`) — data the
    /// robot observed, draws from another simulator, or the world's own law. With a
    /// declared support, samples outside it are clamped into it, as the filter's own
    /// draws are: the ball is a set of laws on the support.
    pub fn step_with_samples(
        &mut self,
        t: f64,
        x: &[f64],
        u_nom: Option<&[f64]>,
        samples: &[&[f64]],
    ) -> Result<FilterOutput, FilterError> {
        if samples.len() != self.barriers.len() {
            return Err(invalid(
                "samples",
                samples.len(),
                format!(
                    "needs one sample set per obstacle ({})",
                    self.barriers.len()
                ),
            ));
        }
        let t0 = Instant::now();
        for (j, given) in samples.iter().enumerate() {
            let want = self.samples[j].len();
            if given.len() != want {
                return Err(invalid(
                    "samples",
                    given.len(),
                    format!(
                        "obstacle `{}` needs N × noise_dim = {want} values",
                        self.barriers[j].name()
                    ),
                ));
            }
            check_finite(given, self.barriers[j].name())?;
        }
        for (buf, given) in self.samples.iter_mut().zip(samples) {
            buf.copy_from_slice(given);
        }
        self.accept_given_samples();
        self.sample_time = t0.elapsed();
        let mut out = FilterOutput::default();
        self.filter(t, x, u_nom, &mut out)?;
        Ok(out)
    }

    /// One filter step on samples from `sampler` (asked for each obstacle's
    /// `N × noise_dim` values), clamped into a declared support as in
    /// [`SafetyFilter::step_with_samples`].
    pub fn step_with_sampler(
        &mut self,
        t: f64,
        x: &[f64],
        u_nom: Option<&[f64]>,
        sampler: &mut dyn Sampler,
    ) -> Result<FilterOutput, FilterError> {
        let mut out = FilterOutput::default();
        self.step_with_sampler_into(t, x, u_nom, sampler, &mut out)?;
        Ok(out)
    }

    /// [`SafetyFilter::step_with_sampler`] into `out`, reusing its buffers (no
    /// allocation by the filter after the first step, as [`SafetyFilter::step_into`]).
    pub fn step_with_sampler_into(
        &mut self,
        t: f64,
        x: &[f64],
        u_nom: Option<&[f64]>,
        sampler: &mut dyn Sampler,
        out: &mut FilterOutput,
    ) -> Result<(), FilterError> {
        let t0 = Instant::now();
        for (j, buf) in self.samples.iter_mut().enumerate() {
            let filled = sampler
                .fill(j, self.barriers[j].noise_dim(), buf)
                .map_err(FilterError::from)
                .and_then(|()| check_finite(buf, self.barriers[j].name()));
            if let Err(e) = filled {
                // The buffers hold a partial set: the filter's own next step redraws.
                self.episode_samples_drawn = false;
                return Err(e);
            }
        }
        self.accept_given_samples();
        self.sample_time = t0.elapsed();
        self.filter(t, x, u_nom, out)
    }

    /// Clamps the caller's (checked) samples into the declared support.
    fn accept_given_samples(&mut self) {
        if let Some((lo, hi)) = support_of(&self.cfg.measure) {
            for buf in self.samples.iter_mut() {
                buf.iter_mut().for_each(|w| *w = w.clamp(lo, hi));
            }
        }
        self.episode_samples_drawn = true;
    }

    /// The step on the current samples: state → risk → rows → QP → input.
    fn filter(
        &mut self,
        _t: f64,
        x: &[f64],
        u_nom: Option<&[f64]>,
        out: &mut FilterOutput,
    ) -> Result<(), FilterError> {
        self.last.taken = false;
        self.load_state(x, u_nom)?;
        let diag = &mut out.diagnostics;
        diag.u_nom.clear();
        diag.u_nom.extend(self.ws.u_nom.iter());
        diag.sample_time = std::mem::take(&mut self.sample_time);
        diag.risk_time = Duration::ZERO;
        diag.qp_time = Duration::ZERO;
        diag.delta = 0.0;
        diag.qp_iterations = 0;
        diag.qp_solver = None;
        diag.obstacles
            .resize_with(self.barriers.len(), Default::default);
        for (od, b) in diag.obstacles.iter_mut().zip(&self.barriers) {
            // Reset every field but keep the name's buffer (no allocation).
            let mut name = std::mem::take(&mut od.name);
            name.clear();
            name.push_str(b.name());
            *od = ObstacleDiagnostics {
                name,
                ..Default::default()
            };
        }
        self.gradient_time = Duration::ZERO;
        if self.kind_rows.is_none() {
            self.unfiltered(x, out);
            self.record_last(&out.diagnostics);
            return Ok(());
        }
        let t_risk = Instant::now();
        self.rows(x, &mut out.diagnostics)?;
        out.diagnostics.risk_time = t_risk.elapsed();
        out.diagnostics.gradient_time = self.gradient_time;
        self.observe_risk(x, &mut out.diagnostics);
        let status = self.solve_qp(&mut out.diagnostics);
        self.apply(status, out);
        self.record_last(&out.diagnostics);
        Ok(())
    }

    /// `f`, `g`, `J_f` at `x` and the nominal input, into the workspace.
    fn load_state(&mut self, x: &[f64], u_nom: Option<&[f64]>) -> Result<(), FilterError> {
        let n = self.model.state_dim();
        if x.len() != n {
            return Err(invalid("state", x.len(), format!("needs {n} entries")));
        }
        if let Some((index, &value)) = x.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(FilterError::NonFiniteState { index, value });
        }
        let m = self.layout.m;
        let ws = &mut self.ws;
        ws.x.copy_from_slice(x);
        self.model
            .eval_into(&ws.x, &mut ws.f, &mut ws.g, &mut ws.jf);
        // The input box at x (static for most models; narrowed by force limits).
        self.model
            .input_bounds_at(&ws.x, &mut self.u_lo, &mut self.u_hi);
        let empty = |i: usize| {
            matches!(
                self.u_lo[i].partial_cmp(&self.u_hi[i]),
                None | Some(std::cmp::Ordering::Greater)
            )
        };
        if let Some(index) = (0..m).find(|&i| empty(i)) {
            return Err(FilterError::EmptyInputBounds {
                index,
                lo: self.u_lo[index],
                hi: self.u_hi[index],
            });
        }
        ws.g.transpose_to(&mut ws.gt);
        ws.jf.transpose_to(&mut ws.jft);
        match (&self.cfg.objective, u_nom) {
            (Objective::MinNorm, Some(u)) if u.len() == m => ws.u_nom.copy_from_slice(u),
            (Objective::MinNorm, _) => {
                return Err(invalid(
                    "u_nom",
                    "missing",
                    format!("min-norm needs {m} entries"),
                ))
            }
            (Objective::Clf { .. }, _) => self.clf_nominal(),
        }
        Ok(())
    }

    /// `kind = none`: the nominal input clamped, `h` and `R` observed.
    fn unfiltered(&mut self, x: &[f64], out: &mut FilterOutput) {
        let m = self.layout.m;
        out.u.clear();
        out.u
            .extend((0..m).map(|i| self.ws.u_nom[i].clamp(self.u_lo[i], self.u_hi[i])));
        let diag = &mut out.diagnostics;
        diag.u.clear();
        diag.u.extend_from_slice(&out.u);
        diag.status = Some(FilterStatus::Unfiltered);
        for j in 0..self.barriers.len() {
            diag.obstacles[j].h = self.barriers[j].value(x, &self.zero_noise[j]);
            diag.obstacles[j].risk = self.observed_risk(j, x);
        }
    }

    /// The context a row builder sees for obstacle `j`.
    fn cx<'a>(
        &'a mut self,
        j: usize,
        x: &'a [f64],
    ) -> (RowCx<'a>, &'a mut ObstacleRow, Option<&'a dyn BarrierRows>) {
        let ws = &mut self.ws;
        (
            RowCx {
                cfg: &self.cfg,
                degree: self.degree,
                barrier: self.barriers[j].as_ref(),
                samples: &self.samples[j],
                zero_noise: &self.zero_noise[j],
                x,
                f: &ws.f,
                jft: &ws.jft,
                gains: self.gains[j],
                engine: &mut self.engine,
                s: &mut ws.scratch,
                gradient_time: &mut self.gradient_time,
            },
            &mut ws.rows[j],
            self.kind_rows.as_deref(),
        )
    }

    /// Risk → rows: each obstacle's row by the kind's [`BarrierRows`], then its
    /// input coefficients `gᵀ∇φ`.
    fn rows(&mut self, x: &[f64], diag: &mut StepDiagnostics) -> Result<(), FilterError> {
        for j in 0..self.barriers.len() {
            let od = &mut diag.obstacles[j];
            od.h = self.barriers[j].value(x, &self.zero_noise[j]);
            let (mut cx, row, kind) = self.cx(j, x);
            if let Some(kind) = kind {
                kind.write(&mut cx, row, od)?;
            }
            let ObstacleRow { grad, lg, .. } = &mut self.ws.rows[j];
            self.ws.gt.mul_to(grad, lg);
        }
        Ok(())
    }

    /// `R(x)` of the filters whose rows do not compute it, observed outside the
    /// timed part so that latencies stay comparable.
    fn observe_risk(&mut self, x: &[f64], diag: &mut StepDiagnostics) {
        if self.kind_rows.as_ref().is_some_and(|k| k.observes_risk()) {
            for j in 0..self.barriers.len() {
                diag.obstacles[j].risk = self.observed_risk(j, x);
            }
        }
    }

    fn observed_risk(&mut self, j: usize, x: &[f64]) -> f64 {
        let (mut cx, _, _) = self.cx(j, x);
        rows::observed_risk(&mut cx)
    }

    /// The risk `R(x)` of obstacle `j` with `∇R` and `∇²R` (`Σ π_m ∇²h_m`), on the
    /// current samples (drawn if none are yet; never redrawn here) — what the
    /// `dr-cbf` row uses. Lets callers check gradients by finite differences.
    pub fn risk_at(
        &mut self,
        j: usize,
        x: &[f64],
    ) -> Result<(f64, DVector<f64>, DMatrix<f64>), FilterError> {
        let value = self.risk_eval(j, x, true)?;
        let s = &self.ws.scratch;
        Ok((value, s.risk_grad.clone(), s.risk_hess.clone()))
    }

    /// The risk weights `π_m = ∂R/∂h(x, w_m)` of obstacle `j` at `x`, on the current
    /// samples as [`SafetyFilter::risk_at`] (no Hessian is evaluated).
    pub fn risk_weights_at(&mut self, j: usize, x: &[f64]) -> Result<Vec<f64>, FilterError> {
        self.risk_eval(j, x, false)?;
        Ok(self.ws.scratch.last_weights().to_vec())
    }

    /// `R` of obstacle `j` at `x` on the current samples (drawn if none are yet),
    /// its sensitivities left in the scratch; checks `j` and the state's length.
    fn risk_eval(&mut self, j: usize, x: &[f64], want_hess: bool) -> Result<f64, FilterError> {
        if j >= self.barriers.len() {
            return Err(invalid(
                "obstacle",
                j,
                format!("only {} obstacles", self.barriers.len()),
            ));
        }
        let n = self.model.state_dim();
        if x.len() != n {
            return Err(invalid("state", x.len(), format!("needs {n} entries")));
        }
        if !self.episode_samples_drawn {
            self.draw_own_samples();
        }
        let (mut cx, _, _) = self.cx(j, x);
        Ok(rows::risk_of_h(&mut cx, want_hess)?.value)
    }

    /// The CLF-QP's own nominal: `min uᵀQu + qδ²` s.t. the CLF row, without
    /// barriers, in closed form (the row is the only constraint), then clamped.
    fn clf_nominal(&mut self) {
        let ws = &mut self.ws;
        ws.u_nom.fill(0.0);
        let Objective::Clf {
            goal,
            q_u,
            q_delta,
            rate,
        } = &self.cfg.objective
        else {
            return;
        };
        for ((e, x), g) in ws.e.iter_mut().zip(ws.x.iter()).zip(goal) {
            *e = x - g;
        }
        let v = 0.5 * ws.e.norm_squared();
        ws.gt.mul_to(&ws.e, &mut ws.clf_a); // ∇V·g
        let a = &ws.clf_a;
        let b = -ws.e.dot(&ws.f) - rate * v;
        if b < 0.0 {
            // Active: u = −μ Q⁻¹a/2, δ = μ/(2q), μ = −2b/(aᵀQ⁻¹a + 1/q).
            let aqa: f64 = (0..a.len()).map(|i| a[i] * a[i] / q_u[i]).sum();
            let mu = -2.0 * b / (aqa + 1.0 / q_delta);
            for i in 0..a.len() {
                ws.u_nom[i] = (-mu * a[i] / (2.0 * q_u[i])).clamp(self.u_lo[i], self.u_hi[i]);
            }
        }
    }
}

/// The first non-finite sample of obstacle `name`, as an error.
fn check_finite(samples: &[f64], name: &str) -> Result<(), FilterError> {
    match samples.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        Some((index, v)) => Err(invalid(
            "samples",
            v,
            format!("non-finite at index {index} of obstacle `{name}`"),
        )),
        None => Ok(()),
    }
}

fn copy_into(dst: &mut Vec<f64>, src: &[f64]) {
    dst.clear();
    dst.extend_from_slice(src);
}

pub use sampler::{RngState, SamplerState};

/// The state of the filter's own sampling, and what a caller replaying a
/// sequence of steps elsewhere needs (a batch of states solved in parallel, a
/// filter restored from a snapshot).
impl SafetyFilter {
    /// The own sampler's stream position, the current samples and whether they
    /// are drawn (see [`SamplerState`]).
    pub fn sampler_state(&self) -> SamplerState {
        SamplerState {
            rng: self.own.rng_state(),
            samples: self.samples.clone(),
            drawn: self.episode_samples_drawn,
        }
    }

    /// The own sampler's stream position alone (what [`SafetyFilter::sampler_state`]
    /// holds, without copying the samples).
    pub fn sampler_rng_state(&self) -> RngState {
        self.own.rng_state()
    }

    /// Restores [`SafetyFilter::sampler_state`]: the next steps draw (or, per
    /// episode, reuse) exactly what they would have from there. Refuses samples
    /// of another shape than this filter's.
    pub fn set_sampler_state(&mut self, state: &SamplerState) -> Result<(), FilterError> {
        let shapes_match = state.samples.len() == self.samples.len()
            && state
                .samples
                .iter()
                .zip(&self.samples)
                .all(|(a, b)| a.len() == b.len());
        if !shapes_match {
            return Err(invalid(
                "sampler state",
                state.samples.len(),
                format!(
                    "needs one set per obstacle ({}) of N × noise_dim values each",
                    self.samples.len()
                ),
            ));
        }
        self.own.set_rng_state(&state.rng);
        for (buf, given) in self.samples.iter_mut().zip(&state.samples) {
            buf.copy_from_slice(given);
        }
        self.episode_samples_drawn = state.drawn;
        Ok(())
    }

    /// Draws the samples the next [`SafetyFilter::step`] would use (fresh every
    /// step, or once per episode) without stepping, and returns them per
    /// obstacle: a step on them with [`SafetyFilter::step_with_samples`] equals
    /// that `step`.
    pub fn draw_step_samples(&mut self) -> &[Vec<f64>] {
        self.draw_own_samples();
        &self.samples
    }

    /// Adds steps solved elsewhere to [`SafetyFilter::counts`].
    pub fn add_counts(&mut self, relaxed: u64, fallback: u64) {
        self.relaxed_count += relaxed;
        self.fallback_count += fallback;
    }
}
