//! Building a [`SafetyFilter`]: the configuration checked against the model and
//! the barriers, the relative degree derived, every buffer and QP sized once.

use std::time::Duration;

use nalgebra::{DMatrix, DVector};

use super::config::invalid;
use super::layout::QpLayout;
use super::rows::{self, ObstacleRow, Scratch};
use super::{
    cbc_exact, degree, FilterConfig, FilterError, FilterKind, Gains, ModelSampler, Objective,
    QpSolver, SafetyFilter, Workspace,
};
use crate::barrier::{Barrier, NoiseEntry};
use crate::dynamics::ControlAffine;
use crate::risk::{self, Measure, RiskEstimate};

impl SafetyFilter {
    /// Builds a filter; checks the configuration against the model and barriers
    /// and derives the barriers' relative degree.
    pub fn new(
        cfg: FilterConfig,
        model: Box<dyn ControlAffine + Send + Sync>,
        barriers: Vec<Box<dyn Barrier>>,
    ) -> Result<Self, FilterError> {
        let m = model.input_dim();
        let n = model.state_dim();
        let n_obs = barriers.len();
        cfg.validate()?;
        check_state_dims(&barriers, n)?;
        let degree = common_degree(model.as_ref(), &barriers)?;
        check_kind(&cfg, degree, &barriers, n)?;
        let gains = per_obstacle_gains(&cfg, n_obs)?;
        let has_delta = objective_has_delta(&cfg, n, m)?;
        let cbc_n = if cfg.kind == FilterKind::CvarCbc {
            cfg.n_samples
        } else {
            0
        };
        let layout = QpLayout {
            m,
            has_delta,
            n_obs,
            cbc_n,
        };
        // The full cvar-cbc QP (zero cost on η, s_m) is outside the active-set
        // method, so its dense copy serves only Clarabel; no NNLS workspace for it.
        let dense_solver = if cbc_n > 0 {
            QpSolver::Clarabel
        } else {
            cfg.qp_solver
        };
        let qp_hard = layout
            .qp(false, cfg.reuse_solver)
            .with_solver(dense_solver)
            .with_tight_tolerances(cbc_n > 0);
        let qp_relaxed = layout
            .qp(true, cfg.reuse_solver)
            .with_solver(dense_solver)
            .with_tight_tolerances(cbc_n > 0);
        let (u_lo, u_hi) = model.input_bounds();
        let ns = cfg.n_samples;
        let samples = barriers
            .iter()
            .map(|b| vec![0.0; ns * b.noise_dim()])
            .collect();
        let zero_noise = barriers.iter().map(|b| vec![0.0; b.noise_dim()]).collect();
        let ws = Workspace::new(&layout, n, ns, cfg.kind);
        let mut f = Self {
            own: ModelSampler::new(cfg.noise.clone(), cfg.seed),
            kind_rows: rows::rows_of(cfg.kind),
            cfg,
            model,
            barriers,
            gains,
            degree,
            engine: risk::RiskEngine::new(),
            samples,
            zero_noise,
            episode_samples_drawn: false,
            qp_hard,
            qp_relaxed,
            layout,
            u_lo,
            u_hi,
            ws,
            relaxed_count: 0,
            fallback_count: 0,
            cbc_solver: cbc_exact::CbcCutSolver::default(),
            cbc_prob: cbc_exact::CbcProblem::default(),
            cbc_handed_over: 0,
            sample_time: Duration::ZERO,
            gradient_time: Duration::ZERO,
            last: super::sensitivity::LastStep::new(n, m),
            sens: None,
        };
        f.init_costs();
        Ok(f)
    }

    pub(super) fn init_costs(&mut self) {
        let l = self.layout;
        for qp in [&mut self.qp_hard, &mut self.qp_relaxed] {
            match &self.cfg.objective {
                Objective::Clf { q_u, q_delta, .. } => {
                    // uᵀQu + qδ² = ½ zᵀ (2 diag(Q, q)) z
                    for (i, qi) in q_u.iter().enumerate() {
                        qp.set_p_diag(i, 2.0 * qi);
                    }
                    qp.set_p_diag(l.delta(), 2.0 * q_delta);
                }
                Objective::MinNorm => {
                    for i in 0..l.m {
                        qp.set_p_diag(i, 2.0);
                    }
                }
            }
        }
        // Relaxed QP: penalty M (σ² + σ) on each slack: exact for small violations.
        let pen = self.cfg.slack_penalty;
        for j in 0..l.n_obs {
            let s = l.slack(j);
            self.qp_relaxed.set_p_diag(s, 2.0 * pen);
            self.qp_relaxed.q_mut()[s] = pen;
        }
    }
}

/// Each barrier's state indices inside the model's state of length `n` (a state
/// bound's `index`, a half-plane's position), refused naming both otherwise.
fn check_state_dims(barriers: &[Box<dyn Barrier>], n: usize) -> Result<(), FilterError> {
    if let Some(b) = barriers.iter().find(|b| b.min_state_dim() > n) {
        return Err(invalid(
            "obstacle",
            b.name(),
            format!(
                "reads state index {} but the model's state has {n} entries (indices 0 ..= {})",
                b.min_state_dim() - 1,
                n.saturating_sub(1)
            ),
        ));
    }
    Ok(())
}

/// The relative degree shared by all barriers (1 with none); `Err` when two differ.
fn common_degree(
    model: &(dyn ControlAffine + Send + Sync),
    barriers: &[Box<dyn Barrier>],
) -> Result<u8, FilterError> {
    let mut degree = 1;
    for (j, b) in barriers.iter().enumerate() {
        let d = degree::relative_degree(model, b.as_ref())?;
        if j > 0 && d != degree {
            return Err(invalid(
                "obstacle",
                b.name(),
                format!(
                    "has relative degree {d}, obstacle `{}` {degree}: one filter needs one degree (a position bound under a force input has degree 2, a velocity bound 1: give them to two filters)",
                    barriers[0].name()
                ),
            ));
        }
        degree = d;
    }
    Ok(degree)
}

/// The filter kind against the barriers' degree, and the distributionally robust
/// `cvar-cbc`'s need of additive noise.
fn check_kind(
    cfg: &FilterConfig,
    degree: u8,
    barriers: &[Box<dyn Barrier>],
    n: usize,
) -> Result<(), FilterError> {
    match cfg.kind {
        FilterKind::DrCbf if degree == 2 => {
            return Err(invalid(
                "filter",
                "dr-cbf",
                "needs relative degree 1, and these barriers have relative degree 2: use ho-dr-cbf or ho-dr-cbf-approx",
            ))
        }
        FilterKind::HoDrCbfApprox | FilterKind::HoDrCbfExact if degree == 1 => {
            return Err(invalid(
                "filter",
                cfg.kind.as_str(),
                "is for relative degree 2; use dr-cbf",
            ))
        }
        _ => {}
    }
    if let (FilterKind::CvarCbc, Measure::WassersteinBall { epsilon, .. }) = (cfg.kind, cfg.measure)
    {
        let x0 = vec![0.0; n];
        if let Some(b) = barriers
            .iter()
            .find(|b| epsilon > 0.0 && !matches!(b.noise_entry(&x0), NoiseEntry::Additive))
        {
            return Err(invalid(
                "obstacle",
                b.name(),
                "the distributionally robust cvar-cbc needs additive noise (h = h₀ + w: the condition is affine in w with a state-independent slope, so its worst case over the ball is exact); use dr-cbf for this obstacle",
            ));
        }
    }
    Ok(())
}

/// One gain pair per obstacle: the configured pairs, or one pair broadcast.
fn per_obstacle_gains(cfg: &FilterConfig, n_obs: usize) -> Result<Vec<Gains>, FilterError> {
    let gains = match cfg.gains.len() {
        1 => vec![cfg.gains[0]; n_obs],
        k if k == n_obs => cfg.gains.clone(),
        k => {
            return Err(invalid(
                "gains",
                k,
                format!("give one pair for all obstacles or one per obstacle ({n_obs})"),
            ))
        }
    };
    Ok(gains)
}

/// Whether the QP has the CLF relaxation δ (the CLF objective, whose goal and
/// weights are checked against the state and input dimensions).
fn objective_has_delta(cfg: &FilterConfig, n: usize, m: usize) -> Result<bool, FilterError> {
    let has_delta = match &cfg.objective {
        Objective::Clf { goal, q_u, .. } => {
            if goal.len() != n {
                return Err(invalid(
                    "goal",
                    goal.len(),
                    format!("needs {n} entries (the state)"),
                ));
            }
            if q_u.len() != m {
                return Err(invalid(
                    "q_u",
                    format!("{q_u:?}"),
                    format!("needs {m} entries > 0"),
                ));
            }
            true
        }
        Objective::MinNorm => false,
    };
    Ok(has_delta)
}

impl Workspace {
    /// The step's buffers for state dimension `n` and `ns` samples per obstacle.
    fn new(layout: &QpLayout, n: usize, ns: usize, kind: FilterKind) -> Self {
        let QpLayout {
            m, n_obs, cbc_n, ..
        } = *layout;
        Self {
            x: DVector::zeros(n),
            f: DVector::zeros(n),
            g: DMatrix::zeros(n, m),
            gt: DMatrix::zeros(m, n),
            jf: DMatrix::zeros(n, n),
            jft: DMatrix::zeros(n, n),
            u_nom: DVector::zeros(m),
            e: DVector::zeros(n),
            clf_a: DVector::zeros(m),
            u: DVector::zeros(m),
            gu: DVector::zeros(n),
            xdot: DVector::zeros(n),
            rows: (0..n_obs)
                .map(|_| ObstacleRow::new(n, m, ns, cbc_n > 0))
                .collect(),
            scratch: Scratch::new(n, ns, kind),
            z: Vec::with_capacity(layout.n_hard() + n_obs),
            y: Vec::with_capacity(layout.m_hard() + n_obs),
            conds: Vec::with_capacity(if cbc_n > 0 { ns } else { 0 }),
            est_aux: RiskEstimate {
                pi: Vec::with_capacity(if cbc_n > 0 { ns } else { 0 }),
                ..RiskEstimate::default()
            },
        }
    }
}
