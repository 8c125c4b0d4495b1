//! The barrier rows of each filter kind behind one small trait, [`BarrierRows`],
//! and the risk terms they share.
//!
//! Per obstacle and step a kind turns the barrier and the step's samples into one
//! first-order row `∇φ·(f + g u) + κ φ ≤ 0` (for `cvar-cbc`, its per-sample rows):
//! `cbf` on `h(x, 0)` (or one noisy `h(x, w₁)`), `dr-cbf` on `R(x)`, `ho-dr-cbf` on
//! `ψ = ∇R·f + κ₁R`, `ho-dr-cbf-approx` on `ρ(ψ_1..ψ_N)`, `cvar-cbc` on the
//! per-sample conditions. The high-order layer `ψ` and the choice of gain are
//! shared ([`high_order`], [`row_gain`]). Everything is written into buffers the
//! filter owns, so a step allocates nothing on the closed-form risk path.
//!
//! The conditions and gains, worked: `docs/math.md#barrier-conditions`.

use std::time::Duration;

use nalgebra::{DMatrix, DVector};

mod risk_terms;

use risk_terms::{cbc_rows, risk_of_psi};
pub(in crate::filter) use risk_terms::{cbc_value, observed_risk, risk_of_h};

use super::config::{CbfMeasurement, FilterConfig, FilterError, FilterKind, Gains};
use super::diagnostics::ObstacleDiagnostics;
use crate::barrier::Barrier;
use crate::risk::{self, RiskEngine, RiskEstimate};

/// One obstacle's row, in buffers reused every step.
#[derive(Debug, Clone)]
pub(super) struct ObstacleRow {
    /// `φ(x)` (for `cvar-cbc`: the row's reported value).
    pub value: f64,
    /// `∇φ(x)` (zero for `cvar-cbc`, whose rows are per sample).
    pub grad: DVector<f64>,
    /// The row's class-K gain.
    pub gain: f64,
    /// `gᵀ∇φ`, the row's input coefficients.
    pub lg: DVector<f64>,
    /// The per-sample rows of `cvar-cbc`.
    pub cbc: CbcRows,
}

impl ObstacleRow {
    pub fn new(n: usize, m: usize, ns: usize, cbc: bool) -> Self {
        let cap = if cbc { ns } else { 0 };
        Self {
            value: 0.0,
            grad: DVector::zeros(n),
            gain: 0.0,
            lg: DVector::zeros(m),
            cbc: CbcRows {
                vals: Vec::with_capacity(cap),
                grads: Vec::with_capacity(cap * n),
                margin: 0.0,
            },
        }
    }
}

/// Per-sample `φ_m`, `∇φ_m` and the distributionally robust margin of one
/// `cvar-cbc` obstacle (its row reads `CVaR_α(cond_m) + margin ≤ 0`).
#[derive(Debug, Clone)]
pub(super) struct CbcRows {
    pub vals: Vec<f64>,
    /// `∇φ_m` row-major, `N × n`.
    pub grads: Vec<f64>,
    pub margin: f64,
}

/// Scratch of the row builders, sized at construction.
#[derive(Debug)]
pub(super) struct Scratch {
    grad_buf: Vec<f64>,
    hess_buf: Vec<f64>,
    /// `h`, `∇h`, `∇²h` of the last [`eval`].
    eg: DVector<f64>,
    eh: DMatrix<f64>,
    values: Vec<f64>,
    noise: Vec<f64>,
    est: RiskEstimate,
    /// The closed-form CVaR of `cvar-cbc`'s values and noise.
    est_aux: RiskEstimate,
    aux: Vec<f64>,
    /// `∇R`, `∇²R` of the last [`risk_of_h`] / [`risk_of_psi`].
    pub risk_grad: DVector<f64>,
    pub risk_hess: DMatrix<f64>,
    /// `∇²φ f` and `J_fᵀ∇φ` of [`high_order`].
    hf: DVector<f64>,
    jg: DVector<f64>,
    /// `∇ψ_m` of `ho-dr-cbf-approx` (one per sample; one with additive noise).
    psi_grads: Vec<DVector<f64>>,
    psi: DVector<f64>,
    /// The moment baselines' extra Hessian term for general noise entries.
    spread: crate::risk::SpreadCurvature,
}

impl Scratch {
    /// The weights π of the last risk evaluated into this scratch.
    pub(super) fn last_weights(&self) -> &[f64] {
        &self.est.pi
    }
}

impl Scratch {
    pub fn new(n: usize, ns: usize, kind: FilterKind) -> Self {
        let n_psi = if kind == FilterKind::HoDrCbfApprox {
            ns
        } else {
            1
        };
        Self {
            grad_buf: vec![0.0; n],
            hess_buf: vec![0.0; n * n],
            eg: DVector::zeros(n),
            eh: DMatrix::zeros(n, n),
            values: Vec::with_capacity(ns),
            noise: Vec::with_capacity(ns),
            est: RiskEstimate {
                pi: Vec::with_capacity(ns),
                ..RiskEstimate::default()
            },
            est_aux: RiskEstimate {
                pi: Vec::with_capacity(ns),
                ..RiskEstimate::default()
            },
            aux: Vec::with_capacity(ns),
            risk_grad: DVector::zeros(n),
            risk_hess: DMatrix::zeros(n, n),
            hf: DVector::zeros(n),
            jg: DVector::zeros(n),
            psi_grads: (0..n_psi).map(|_| DVector::zeros(n)).collect(),
            psi: DVector::zeros(n),
            spread: crate::risk::SpreadCurvature::new(n),
        }
    }
}

/// What a row builder sees of one obstacle at one step.
pub(super) struct RowCx<'a> {
    pub cfg: &'a FilterConfig,
    /// Relative degree of the barriers (1 or 2), derived at construction.
    pub degree: u8,
    pub barrier: &'a dyn Barrier,
    /// `N × noise_dim`, row-major.
    pub samples: &'a [f64],
    /// `noise_dim` zeros: the noise-free barrier is `h(x, 0)`.
    pub zero_noise: &'a [f64],
    pub x: &'a [f64],
    pub f: &'a DVector<f64>,
    /// `J_fᵀ`, transposed once per step.
    pub jft: &'a DMatrix<f64>,
    pub gains: Gains,
    pub engine: &'a mut RiskEngine,
    pub s: &'a mut Scratch,
    pub gradient_time: &'a mut Duration,
}

impl RowCx<'_> {
    fn risk_error(&self, source: risk::RiskError) -> FilterError {
        FilterError::Risk {
            obstacle: self.barrier.name().to_owned(),
            source,
        }
    }
}

/// The barrier rows of one filter kind.
pub(super) trait BarrierRows: Send + Sync {
    /// Writes the obstacle's row and what it reports at the current state and
    /// samples.
    fn write(
        &self,
        cx: &mut RowCx<'_>,
        row: &mut ObstacleRow,
        od: &mut ObstacleDiagnostics,
    ) -> Result<(), FilterError>;
    /// Whether `R(x)` is observed separately for the diagnostics (the row does not
    /// compute it).
    fn observes_risk(&self) -> bool {
        true
    }
}

/// The rows of `kind` (`None` for `kind = none`, which has no QP).
pub(super) fn rows_of(kind: FilterKind) -> Option<Box<dyn BarrierRows>> {
    Some(match kind {
        FilterKind::None => return None,
        FilterKind::Cbf => Box::new(Cbf),
        FilterKind::DrCbf => Box::new(DrCbf),
        FilterKind::HoDrCbfExact => Box::new(HoDrCbfExact),
        FilterKind::HoDrCbfApprox => Box::new(HoDrCbfApprox),
        FilterKind::CvarCbc => Box::new(CvarCbc),
    })
}

/// The gain of a first-order row on `φ`: κ₁ at relative degree 1, κ₂ on the
/// high-order layer `ψ`.
pub(super) fn row_gain(degree: u8, gains: Gains) -> f64 {
    if degree == 1 {
        gains.k1
    } else {
        gains.k2
    }
}

/// The row on `φ` (value `v`, gradient `grad`, Hessian `hess`): `φ` itself at
/// relative degree 1, else the first high-order layer
/// `ψ = ∇φ·f + κ₁φ`, `∇ψ = ∇²φ f + J_fᵀ∇φ + κ₁∇φ`.
#[allow(clippy::too_many_arguments)]
fn high_order(
    degree: u8,
    gains: Gains,
    f: &DVector<f64>,
    jft: &DMatrix<f64>,
    v: f64,
    grad: &DVector<f64>,
    hess: &DMatrix<f64>,
    hf: &mut DVector<f64>,
    jg: &mut DVector<f64>,
    row: &mut ObstacleRow,
) {
    row.gain = row_gain(degree, gains);
    if degree == 1 {
        row.value = v;
        row.grad.copy_from(grad);
    } else {
        row.value = psi_into(v, grad, hess, f, jft, gains.k1, hf, jg, &mut row.grad);
    }
}

/// `ψ = ∇φ·f + κ₁ φ` with `∇ψ = ∇²φ f + J_fᵀ∇φ + κ₁∇φ` into `dpsi` (valid when
/// `∇φ·g = 0`, i.e. `φ` has relative degree 2); the same operations as
/// `hess * f + jf.transpose() * grad + grad * k1`, so the same bits.
#[allow(clippy::too_many_arguments)]
fn psi_into(
    v: f64,
    grad: &DVector<f64>,
    hess: &DMatrix<f64>,
    f: &DVector<f64>,
    jft: &DMatrix<f64>,
    k1: f64,
    hf: &mut DVector<f64>,
    jg: &mut DVector<f64>,
    dpsi: &mut DVector<f64>,
) -> f64 {
    let psi = grad.dot(f) + k1 * v;
    hess.mul_to(f, hf);
    jft.mul_to(grad, jg);
    for i in 0..dpsi.len() {
        dpsi[i] = (hf[i] + jg[i]) + grad[i] * k1;
    }
    psi
}

/// `h`, `∇h`, `∇²h` of the obstacle at `(x, w)` (gradient and Hessian into the
/// scratch `eg`, `eh`).
fn eval(cx: &mut RowCx<'_>, w: &[f64]) -> f64 {
    let n = cx.x.len();
    let b = cx.barrier;
    let v = b.value(cx.x, w);
    b.gradient(cx.x, w, &mut cx.s.grad_buf);
    b.hessian(cx.x, w, &mut cx.s.hess_buf);
    cx.s.eg.copy_from_slice(&cx.s.grad_buf);
    for r in 0..n {
        for c in 0..n {
            cx.s.eh[(r, c)] = cx.s.hess_buf[r * n + c];
        }
    }
    v
}

/// `∇²φ` of a relative-degree-1 `cbf` or `dr-cbf` row at the current state and
/// samples into `out` (`∇²h` of the measured barrier, or `∇²R`), for the exact
/// state derivative of the row ([`super::sensitivity`]): `Some(nonunique)`
/// (whether the Hessian is one of several, e.g. the uncertain-centre SOCP at a
/// tie), `None` for the other kinds (no Hessian of their `φ` at hand).
pub(super) fn row_hessian(
    kind: FilterKind,
    cx: &mut RowCx<'_>,
    out: &mut DMatrix<f64>,
) -> Result<Option<bool>, FilterError> {
    match kind {
        FilterKind::Cbf if cx.degree == 1 => {
            let d = cx.barrier.noise_dim();
            let w = match cx.cfg.cbf_measurement {
                CbfMeasurement::NoiseFree => cx.zero_noise,
                CbfMeasurement::OneSample => &cx.samples[..d],
            };
            eval(cx, w);
            out.copy_from(&cx.s.eh);
            Ok(Some(false))
        }
        FilterKind::DrCbf => {
            let est = risk_of_h(cx, true)?;
            out.copy_from(&cx.s.risk_hess);
            Ok(Some(est.nonunique))
        }
        _ => Ok(None),
    }
}

struct Cbf;
struct DrCbf;
struct HoDrCbfExact;
struct HoDrCbfApprox;
struct CvarCbc;

impl BarrierRows for Cbf {
    fn write(
        &self,
        cx: &mut RowCx<'_>,
        row: &mut ObstacleRow,
        od: &mut ObstacleDiagnostics,
    ) -> Result<(), FilterError> {
        let d = cx.barrier.noise_dim();
        let w = match cx.cfg.cbf_measurement {
            CbfMeasurement::NoiseFree => cx.zero_noise,
            CbfMeasurement::OneSample => &cx.samples[..d],
        };
        let v = eval(cx, w);
        let Scratch { eg, eh, hf, jg, .. } = &mut *cx.s;
        high_order(cx.degree, cx.gains, cx.f, cx.jft, v, eg, eh, hf, jg, row);
        od.row_value = Some(row.value);
        Ok(())
    }
}

impl BarrierRows for DrCbf {
    fn write(
        &self,
        cx: &mut RowCx<'_>,
        row: &mut ObstacleRow,
        od: &mut ObstacleDiagnostics,
    ) -> Result<(), FilterError> {
        let est = risk_of_h(cx, false)?;
        est.describe(od);
        row.value = est.value;
        row.grad.copy_from(&cx.s.risk_grad);
        row.gain = cx.gains.k1;
        Ok(())
    }
    fn observes_risk(&self) -> bool {
        false
    }
}

impl BarrierRows for HoDrCbfExact {
    fn write(
        &self,
        cx: &mut RowCx<'_>,
        row: &mut ObstacleRow,
        od: &mut ObstacleDiagnostics,
    ) -> Result<(), FilterError> {
        let est = risk_of_h(cx, true)?;
        est.describe(od);
        let Scratch {
            risk_grad,
            risk_hess,
            hf,
            jg,
            ..
        } = &mut *cx.s;
        high_order(
            cx.degree, cx.gains, cx.f, cx.jft, est.value, risk_grad, risk_hess, hf, jg, row,
        );
        od.row_value = Some(row.value);
        Ok(())
    }
    fn observes_risk(&self) -> bool {
        false
    }
}

impl BarrierRows for HoDrCbfApprox {
    fn write(
        &self,
        cx: &mut RowCx<'_>,
        row: &mut ObstacleRow,
        od: &mut ObstacleDiagnostics,
    ) -> Result<(), FilterError> {
        let est = risk_of_psi(cx)?;
        // ρ(ψ_m) is the row's value, not R(x) (observed separately).
        od.var = est.var;
        od.nonunique = est.nonunique;
        od.row_value = Some(est.value);
        row.value = est.value;
        row.grad.copy_from(&cx.s.risk_grad);
        row.gain = cx.gains.k2;
        Ok(())
    }
}

impl BarrierRows for CvarCbc {
    fn write(
        &self,
        cx: &mut RowCx<'_>,
        row: &mut ObstacleRow,
        od: &mut ObstacleDiagnostics,
    ) -> Result<(), FilterError> {
        cbc_rows(cx, row)?;
        // The margin L·Δ is on the condition's scale; on φ's it is Δ (κ₁Δ at
        // relative degree 2), i.e. margin / gain.
        let v = cbc_value(cx.engine, &cx.cfg.measure, &row.cbc.vals, &mut cx.s.est_aux)
            + row.cbc.margin / row.gain;
        od.row_value = Some(v);
        row.value = v;
        row.grad.fill(0.0);
        Ok(())
    }
}
