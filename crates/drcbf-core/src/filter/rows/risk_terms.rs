//! The risk terms of the rows: `R(x)` with `∇R` and `∇²R` (sample, support and
//! radius terms), the approximate high-order `ρ(ψ_m)`, and the `cvar-cbc` rows.

use std::time::Instant;

use super::super::config::{cbc_alpha, invalid, support_of, FilterError};
use super::super::diagnostics::ObstacleDiagnostics;
use super::{eval, psi_into, ObstacleRow, RowCx, Scratch};
use crate::barrier::NoiseEntry;
use crate::risk::{self, Measure, RiskEngine, RiskEstimate};

/// What the filter keeps of a risk estimate (`∇R`, `∇²R` are in the scratch).
pub(in crate::filter) struct RiskOut {
    pub value: f64,
    pub var: Option<f64>,
    pub nonunique: bool,
}

impl RiskOut {
    /// Copies the risk, VaR and uniqueness flag into the step's diagnostics.
    pub(super) fn describe(&self, od: &mut ObstacleDiagnostics) {
        od.risk = self.value;
        od.var = self.var;
        od.nonunique = self.nonunique;
    }
}

/// The measure on the c-scale of noise `s ξ` with `ξ ∈ [lo, hi]`: the support
/// becomes `s·[lo, hi]` and the penalty λ of the penalised forms `λ/|s|`, because
/// the paper penalises the transport of ξ, `λ|ξ − ξ_m| = (λ/|s|)|sξ − sξ_m|` (the
/// ball radius is scaled by the caller through the radius scale `|s|`).
fn scaled_measure(measure: &Measure, s: f64) -> Measure {
    // s = 0: the noise vanishes and any λ' ≥ 1 gives the same value.
    let per_c = |lambda: f64| {
        let l = lambda / s.abs();
        if l.is_finite() {
            l
        } else {
            f64::MAX
        }
    };
    let scale = |sup: &risk::Support| {
        let (a, b) = (s * sup.lo, s * sup.hi);
        risk::Support {
            lo: a.min(b),
            hi: a.max(b),
        }
    };
    match measure {
        Measure::PaperCase2 {
            alpha,
            lambda,
            support,
        } => Measure::PaperCase2 {
            alpha: *alpha,
            lambda: per_c(*lambda),
            support: scale(support),
        },
        Measure::WassersteinPenalty {
            alpha,
            lambda,
            support,
        } => Measure::WassersteinPenalty {
            alpha: *alpha,
            lambda: per_c(*lambda),
            support: scale(support),
        },
        Measure::WassersteinBall {
            alpha,
            epsilon,
            support,
        } => Measure::WassersteinBall {
            alpha: *alpha,
            epsilon: *epsilon,
            support: support.as_ref().map(scale),
        },
        other => *other,
    }
}

/// Evaluates the risk of values `c_m = φ₀ + s ξ_m` into `out`: `noise` holds the
/// additive parts `s ξ_m`, the support becomes `s·[lo, hi]` and the ball radius
/// `|s| ε` (`noise = None` for noise that enters otherwise).
#[allow(clippy::too_many_arguments)]
fn scaled_risk_call(
    engine: &mut RiskEngine,
    measure: &Measure,
    path: risk::EvalPath,
    values: &[f64],
    noise: Option<&[f64]>,
    s: f64,
    out: &mut RiskEstimate,
) -> Result<(), risk::RiskError> {
    let m = scaled_measure(measure, s);
    let mut input = risk::RiskInput::new(values).with_radius_scale(s.abs());
    if let Some(w) = noise {
        input = input.with_noise(w);
    }
    engine.evaluate(&m, &input, path, out)
}

/// The (undisturbed) CVaR_α of `cvar-cbc` values: α from the measure, which the
/// configuration check has made `cvar` or `wasserstein-ball`.
pub(in crate::filter) fn cbc_value(
    engine: &mut RiskEngine,
    measure: &Measure,
    values: &[f64],
    out: &mut RiskEstimate,
) -> f64 {
    match cbc_alpha(measure) {
        Some(alpha) => cvar_value(engine, values, alpha, out),
        None => f64::NAN,
    }
}

/// Empirical CVaR_α of `values` (closed form), NaN if the input is invalid.
fn cvar_value(engine: &mut RiskEngine, values: &[f64], alpha: f64, out: &mut RiskEstimate) -> f64 {
    engine
        .evaluate(
            &Measure::Cvar { alpha },
            &risk::RiskInput::new(values),
            risk::EvalPath::ClosedForm,
            out,
        )
        .map(|_| out.value)
        .unwrap_or(f64::NAN)
}

/// `R(x) = ρ(h(x, w_m))` on the current samples, value only (NaN if the risk layer
/// rejects the input, which the configuration checks make unreachable).
pub(in crate::filter) fn observed_risk(cx: &mut RowCx<'_>) -> f64 {
    risk_of_h(cx, false).map(|e| e.value).unwrap_or(f64::NAN)
}

/// `R(x) = ρ(h(x, w_m))` with `∇R` (and `∇²R` when asked) into the scratch.
pub(in crate::filter) fn risk_of_h(
    cx: &mut RowCx<'_>,
    want_hess: bool,
) -> Result<RiskOut, FilterError> {
    let x = cx.x;
    let entry = cx.barrier.noise_entry(x);
    if let (
        NoiseEntry::UncertainCentre {
            centre,
            radius,
            position,
        },
        Measure::WassersteinBall { alpha, epsilon, .. },
    ) = (entry, cx.cfg.measure)
    {
        return uncertain_centre_risk(cx, want_hess, alpha, epsilon, centre, radius, position);
    }
    let scale = match entry {
        NoiseEntry::Scaled { sigma, .. } => sigma,
        _ => 1.0,
    };
    let has_noise = matches!(entry, NoiseEntry::Additive | NoiseEntry::Scaled { .. });
    // Per-sample values and the additive noise as the risk layer sees it. For
    // additive and scaled noise `h(x, w) = h₀(x) + σ(x) w` by the entry's contract
    // (σ = 1 for additive noise, and `1 · w = w` exactly), so `h₀ = h(x, 0)` is
    // evaluated once: the same sum `h₀ + σ w` the barrier forms, without N dynamic
    // calls.
    sample_values(cx, has_noise, scale);
    {
        let Scratch {
            values, noise, est, ..
        } = &mut *cx.s;
        let noise_arg = has_noise.then_some(&noise[..]);
        if let Err(e) = scaled_risk_call(
            cx.engine,
            &cx.cfg.measure,
            cx.cfg.path,
            values,
            noise_arg,
            scale,
            est,
        ) {
            return Err(cx.risk_error(e));
        }
    }
    // ∇R = Σ π_m ∇h_m + ∂ρ/∂radius · ε ∇σ + ∂ρ/∂c_hi ∇c_hi + ∂ρ/∂c_lo ∇c_lo.
    let t_grad = Instant::now();
    sample_gradients(cx, entry, want_hess);
    add_support_terms(cx, want_hess);
    *cx.gradient_time += t_grad.elapsed();
    let est = &cx.s.est;
    Ok(RiskOut {
        value: est.value,
        var: est.var,
        nonunique: est.nonunique,
    })
}

/// `R(x)` of an uncertain-centre obstacle under the Wasserstein ball: the exact
/// SOCP over the 2-D ball, its gradient and (when asked) Hessian on the position
/// block into the scratch.
fn uncertain_centre_risk(
    cx: &mut RowCx<'_>,
    want_hess: bool,
    alpha: f64,
    epsilon: f64,
    centre: [f64; 2],
    radius: f64,
    [p0, p1]: [usize; 2],
) -> Result<RiskOut, FilterError> {
    let x = cx.x;
    // Uncertain centre: the exact SOCP over the 2-D ball (Clarabel; allocates).
    let dvec = [x[p0] - centre[0], x[p1] - centre[1]];
    let pts: Vec<[f64; 2]> = cx.samples.chunks_exact(2).map(|s| [s[0], s[1]]).collect();
    let est = risk::uncertain_centre_ball(alpha, epsilon, radius, dvec, &pts)
        .map_err(|e| cx.risk_error(e))?;
    let grad = &mut cx.s.risk_grad;
    grad.fill(0.0);
    grad[p0] = est.gradient[0];
    grad[p1] = est.gradient[1];
    // The SOCP's second-order sensitivity (its duals differentiated through the
    // KKT conditions) on the position block. Where it is not defined (a tie at
    // the VaR, a sample on a face of the dual ball) the sample-Hessian sum
    // −2Σπ I stands in, flagged non-unique.
    let degenerate = est.hessian.is_none();
    // The weights, where `SafetyFilter::risk_weights_at` reads every obstacle's.
    cx.s.est.pi.clear();
    cx.s.est.pi.extend_from_slice(&est.pi);
    if want_hess {
        let h = &mut cx.s.risk_hess;
        h.fill(0.0);
        let p = [p0, p1];
        match est.hessian {
            Some(m) => {
                for r in 0..2 {
                    for c in 0..2 {
                        h[(p[r], p[c])] = m[r][c];
                    }
                }
            }
            None => {
                let s: f64 = est.pi.iter().sum();
                h[(p0, p0)] = -2.0 * s;
                h[(p1, p1)] = -2.0 * s;
            }
        }
    }
    Ok(RiskOut {
        value: est.value,
        var: Some(est.var),
        nonunique: want_hess && degenerate,
    })
}

/// The per-sample values `h(x, w_m)` and the additive noise parts `σ w_m` (0 for
/// noise that enters otherwise) into the scratch.
fn sample_values(cx: &mut RowCx<'_>, has_noise: bool, scale: f64) {
    let ns = cx.cfg.n_samples;
    let d = cx.barrier.noise_dim();
    let x = cx.x;
    let Scratch { values, noise, .. } = &mut *cx.s;
    values.clear();
    noise.clear();
    if has_noise && d == 1 {
        let h0 = cx.barrier.value(x, cx.zero_noise);
        noise.extend(cx.samples.iter().map(|&w| scale * w));
        values.extend(noise.iter().map(|&e| h0 + e));
    } else {
        // One call for all samples (a Python barrier's vectorised `value`).
        values.resize(ns, 0.0);
        cx.barrier.values_into(x, &cx.samples[..ns * d], values);
        noise.extend((0..ns).map(|s| {
            if has_noise {
                scale * cx.samples[s * d]
            } else {
                0.0
            }
        }));
    }
}

/// `Σ π_m ∇h_m` (and `Σ π_m ∇²h_m` when asked) into the scratch's `risk_grad`
/// (`risk_hess`), from the risk estimate's weights.
// π, the values and the samples are indexed by the same s.
#[allow(clippy::needless_range_loop)]
fn sample_gradients(cx: &mut RowCx<'_>, entry: NoiseEntry, want_hess: bool) {
    let n = cx.x.len();
    let ns = cx.cfg.n_samples;
    let d = cx.barrier.noise_dim();
    let x = cx.x;
    let Scratch {
        grad_buf,
        hess_buf,
        est,
        risk_grad,
        risk_hess,
        values,
        spread: curvature,
        ..
    } = &mut *cx.s;
    risk_grad.fill(0.0);
    if want_hess {
        risk_hess.fill(0.0);
    }
    // Additive noise: ∇h and ∇²h do not depend on w, so one evaluation serves
    // every sample (the weighted sum itself keeps its per-sample order).
    let constant = matches!(entry, NoiseEntry::Additive);
    if constant {
        cx.barrier.gradient(x, cx.zero_noise, grad_buf);
        if want_hess {
            cx.barrier.hessian(x, cx.zero_noise, hess_buf);
        }
    }
    // The moment baselines are not linear in the values: their Hessian has the
    // term `risk::SpreadCurvature` sums, which vanishes for additive and scaled
    // noise (`h₀ + σ w`, proved in `risk::baselines`), so only general entries
    // pay for it — over every sample, as it weighs all of them.
    let spread = est.spread.filter(|_| {
        want_hess
            && matches!(
                entry,
                NoiseEntry::General | NoiseEntry::UncertainCentre { .. }
            )
    });
    if spread.is_some() {
        curvature.clear();
    }
    // The moment forms weigh every sample: with additive noise all share ∇h and
    // ∇²h, so Σ π_m (= 1) times them once, not N passes over an n × n Hessian.
    if constant && est.spread.is_some() {
        let total: f64 = est.pi.iter().sum();
        for (g, v) in risk_grad.iter_mut().zip(grad_buf.iter()) {
            *g = total * v;
        }
        if want_hess {
            for r in 0..n {
                for c in 0..n {
                    risk_hess[(r, c)] = hess_buf[r * n + c] * total;
                }
            }
        }
        return;
    }
    // A batched barrier gives every sample's gradient in one call.
    let batch = if !constant && cx.barrier.batched() {
        let mut all = vec![0.0; ns * n];
        cx.barrier
            .gradients_into(x, &cx.samples[..ns * d], &mut all);
        Some(all)
    } else {
        None
    };
    for s in 0..ns {
        let p = est.pi[s];
        if p == 0.0 && spread.is_none() {
            continue;
        }
        let w = &cx.samples[s * d..(s + 1) * d];
        if let Some(all) = &batch {
            grad_buf.copy_from_slice(&all[s * n..(s + 1) * n]);
        } else if !constant {
            cx.barrier.gradient(x, w, grad_buf);
        }
        if let Some(sp) = &spread {
            curvature.add(sp, 1.0 / ns as f64, values[s], grad_buf);
        }
        for (g, v) in risk_grad.iter_mut().zip(grad_buf.iter()) {
            *g += p * v;
        }
        if want_hess {
            if !constant {
                cx.barrier.hessian(x, w, hess_buf);
            }
            // hess_buf is row-major, H column-major.
            for r in 0..n {
                for c in 0..n {
                    risk_hess[(r, c)] += hess_buf[r * n + c] * p;
                }
            }
        }
    }
    if let Some(sp) = &spread {
        curvature.add_to(sp, risk_hess);
    }
}

/// Adds the state derivatives of the data terms other than the samples, each
/// weighted by its sensitivity: the support bounds `c_hi = h₀ + σ ξ_hi`,
/// `c_lo = h₀ + σ ξ_lo` and the ball radius `σ ε` (σ = 1 for additive noise):
///
/// ```text
///   ∇R  += (d_hi + d_lo) ∇h₀  + (d_hi ξ_hi + d_lo ξ_lo + d_r ε + c_λ) ∇σ
///   ∇²R += (d_hi + d_lo) ∇²h₀ + (d_hi ξ_hi + d_lo ξ_lo + d_r ε + c_λ) ∇²σ
/// ```
///
/// The duals are locally constant, so the Hessian is the dual-weighted sum of
/// every data term's Hessian (dropping the support terms gives ∇²R = 0 on a capped
/// ball, where R = h₀ + ξ_hi). `c_λ` is the penalised forms' λ term: on the
/// c-scale their penalty is λ/σ(x) (the paper penalises |ξ − ξ_m|), and when
/// λ/σ < 1 every sample is moved to the bound, `ĉ_m = h₀ + σ ξ_hi − λ(ξ_hi − ξ_m)`,
/// so `∇ĉ_m = ∇c_hi`; the risk layer's split `λ'∇c_m + (1 − λ')∇c_hi` misses
/// `c_λ = Σ_m π_m (ξ_hi − ξ_m)` (with `π_m = λ' π̂_m` as it returns them).
fn add_support_terms(cx: &mut RowCx<'_>, want_hess: bool) {
    let x = cx.x;
    let entry = cx.barrier.noise_entry(x);
    let (lo, hi) = support_of(&cx.cfg.measure).unwrap_or((0.0, 0.0));
    let c_lambda = match (entry, cx.cfg.measure) {
        (
            NoiseEntry::Scaled { sigma, .. },
            Measure::WassersteinPenalty { lambda, .. } | Measure::PaperCase2 { lambda, .. },
        ) if lambda < sigma => {
            let d = cx.barrier.noise_dim();
            cx.s.est
                .pi
                .iter()
                .zip(cx.samples.chunks_exact(d))
                .map(|(p, w)| p * (hi - w[0]))
                .sum()
        }
        _ => 0.0,
    };
    let (d_hi, d_lo, d_radius) = (
        cx.s.est.d_support_hi,
        cx.s.est.d_support_lo,
        cx.s.est.d_radius,
    );
    if d_hi == 0.0 && d_lo == 0.0 && d_radius == 0.0 && c_lambda == 0.0 {
        return;
    }
    let eps = match cx.cfg.measure {
        Measure::WassersteinBall { epsilon, .. } => epsilon,
        _ => 0.0,
    };
    let zero = cx.zero_noise;
    if want_hess {
        eval(cx, zero);
    } else {
        // ∇h₀ only: no Hessian is asked for (a Python barrier's call saved).
        cx.barrier.gradient(x, zero, &mut cx.s.grad_buf);
        cx.s.eg.copy_from_slice(&cx.s.grad_buf);
    }
    // The spread σ's derivatives sit at the position's entries (scaled noise
    // only: for the other entries σ is constant, and the state may have one entry).
    let scaled = match entry {
        NoiseEntry::Scaled {
            dsigma,
            d2sigma,
            position,
            ..
        } => Some((dsigma, d2sigma, position)),
        _ => None,
    };
    let w_h0 = d_hi + d_lo;
    let w_sigma = d_hi * hi + d_lo * lo + d_radius * eps + c_lambda;
    let Scratch {
        eg,
        eh,
        risk_grad,
        risk_hess,
        ..
    } = &mut *cx.s;
    risk_grad.axpy(w_h0, eg, 1.0);
    if let Some((ds, _, [p0, p1])) = scaled {
        risk_grad[p0] += w_sigma * ds[0];
        risk_grad[p1] += w_sigma * ds[1];
    }
    if want_hess {
        for (h, e) in risk_hess.iter_mut().zip(eh.iter()) {
            *h += e * w_h0;
        }
        if let Some((_, d2s, [p0, p1])) = scaled {
            risk_hess[(p0, p0)] += w_sigma * d2s[0];
            risk_hess[(p0, p1)] += w_sigma * d2s[1];
            risk_hess[(p1, p0)] += w_sigma * d2s[2];
            risk_hess[(p1, p1)] += w_sigma * d2s[3];
        }
    }
}

/// The paper's approximate high-order risk: `ρ(ψ_1..ψ_N)` with
/// `ψ_m = ∇h_m·f + κ₁ h_m` and `∇ψ_m = ∇²h_m f + J_fᵀ ∇h_m + κ₁ ∇h_m`; `∇ρ` into
/// the scratch's `risk_grad`.
pub(super) fn risk_of_psi(cx: &mut RowCx<'_>) -> Result<RiskOut, FilterError> {
    let ns = cx.cfg.n_samples;
    let d = cx.barrier.noise_dim();
    let k1 = cx.gains.k1;
    let entry = cx.barrier.noise_entry(cx.x);
    let additive = matches!(entry, NoiseEntry::Additive);
    cx.s.values.clear();
    if additive {
        // h(x, w) = h₀(x) + w: every sample shares ∇h and ∇²h, so ψ_m = ψ₀ + κ₁ w_m
        // and ∇ψ_m = ∇ψ₀ — one evaluation instead of N (same numbers).
        let v0 = eval(cx, cx.zero_noise);
        let Scratch {
            eg,
            eh,
            hf,
            jg,
            psi_grads,
            values,
            ..
        } = &mut *cx.s;
        let psi0 = psi_into(v0, eg, eh, cx.f, cx.jft, k1, hf, jg, &mut psi_grads[0]);
        values.extend((0..ns).map(|s| psi0 + k1 * cx.samples[s * d]));
    } else {
        for s in 0..ns {
            let v = eval(cx, &cx.samples[s * d..(s + 1) * d]);
            let Scratch {
                eg,
                eh,
                hf,
                jg,
                psi_grads,
                values,
                ..
            } = &mut *cx.s;
            let psi = psi_into(v, eg, eh, cx.f, cx.jft, k1, hf, jg, &mut psi_grads[s]);
            values.push(psi);
        }
    }
    // ψ_m = ψ₀ + κ₁ w_m (additive): noise κ₁ w_m, support κ₁·[lo, hi], radius κ₁ε.
    // For state-dependent or general noise the support-aware measures are not
    // defined on ψ; those combinations are rejected.
    cx.s.noise.clear();
    if additive {
        let samples = cx.samples;
        cx.s.noise.extend((0..ns).map(|s| k1 * samples[s * d]));
    } else if support_of(&cx.cfg.measure).is_some()
        || matches!(cx.cfg.measure, Measure::WassersteinBall { .. })
    {
        return Err(invalid(
            "measure",
            format!("{:?}", cx.cfg.measure),
            "ho-dr-cbf-approx supports support-aware measures only with additive noise; use ho-dr-cbf (exact)",
        ));
    }
    {
        let Scratch {
            values, noise, est, ..
        } = &mut *cx.s;
        let noise_arg = additive.then_some(&noise[..]);
        if let Err(e) = scaled_risk_call(
            cx.engine,
            &cx.cfg.measure,
            cx.cfg.path,
            values,
            noise_arg,
            k1,
            est,
        ) {
            return Err(cx.risk_error(e));
        }
    }
    let Scratch {
        est,
        risk_grad,
        psi_grads,
        ..
    } = &mut *cx.s;
    risk_grad.fill(0.0);
    if additive {
        // ∇R = (Σ π_m) ∇ψ₀.
        risk_grad.axpy(est.pi.iter().sum::<f64>(), &psi_grads[0], 1.0);
    } else {
        for (s, gr) in psi_grads.iter().enumerate().take(ns) {
            risk_grad.axpy(est.pi[s], gr, 1.0);
        }
    }
    if est.d_support_hi != 0.0 || est.d_support_lo != 0.0 {
        // c_hi = ψ₀ + κ₁ w_hi: ∇c_hi = ∇ψ₀ (additive noise: ∇ψ_m is the same for all m).
        risk_grad.axpy(est.d_support_hi + est.d_support_lo, &psi_grads[0], 1.0);
    }
    Ok(RiskOut {
        value: est.value,
        var: est.var,
        nonunique: est.nonunique,
    })
}

/// The `cvar-cbc` rows of the obstacle: per-sample `φ_m` (`h_m`, or `ψ_m` at
/// relative degree 2) with `∇φ_m`, and the margin that makes them
/// distributionally robust.
///
/// With additive noise `h_m = h₀ + w_m` every `∇φ_m` is the same, so the
/// condition is `cond_m(u) = a(u) + L w_m` with `L = κ` (`L = κ₁κ₂` at relative
/// degree 2): affine in w with a state- and input-independent slope. Its worst
/// CVaR over the W1 ball of radius ε around the samples is then
/// `a(u) + L·ρ_ball(w) = CVaR_α(cond) + L·Δ` with
/// `Δ = ρ_ball(w) − CVaR_α(w) = min(Kε, w_hi − CVaR_α(w))` (`Kε` without a
/// support), independent of u: the DR row is Long et al.'s row with the
/// right-hand side lowered by `L·Δ`. Δ = 0 for `measure = cvar`.
pub(super) fn cbc_rows(cx: &mut RowCx<'_>, row: &mut ObstacleRow) -> Result<(), FilterError> {
    let d = cx.barrier.noise_dim();
    let ns = cx.cfg.n_samples;
    let x = cx.x;
    let gains = cx.gains;
    row.cbc.vals.clear();
    row.cbc.grads.clear();
    if cx.degree == 1 {
        // No Hessian at relative degree 1; every sample's value and gradient, each
        // in one call.
        let n = x.len();
        row.cbc.vals.resize(ns, 0.0);
        row.cbc.grads.resize(ns * n, 0.0);
        cx.barrier
            .values_into(x, &cx.samples[..ns * d], &mut row.cbc.vals);
        cx.barrier
            .gradients_into(x, &cx.samples[..ns * d], &mut row.cbc.grads);
    } else {
        for s in 0..ns {
            let w = &cx.samples[s * d..(s + 1) * d];
            let v = eval(cx, w);
            let Scratch {
                eg,
                eh,
                hf,
                jg,
                psi,
                ..
            } = &mut *cx.s;
            let p = psi_into(v, eg, eh, cx.f, cx.jft, gains.k1, hf, jg, psi);
            row.cbc.vals.push(p);
            row.cbc.grads.extend_from_slice(psi.as_slice());
        }
    }
    let (gain, slope) = if cx.degree == 1 {
        (gains.k1, gains.k1)
    } else {
        (gains.k2, gains.k1 * gains.k2)
    };
    let margin = match cx.cfg.measure {
        Measure::WassersteinBall {
            alpha,
            epsilon,
            support,
        } if epsilon > 0.0 => {
            if !matches!(cx.barrier.noise_entry(x), NoiseEntry::Additive) {
                return Err(invalid(
                    "obstacle",
                    cx.barrier.name(),
                    "the distributionally robust cvar-cbc needs additive noise",
                ));
            }
            let k = 1.0 / (1.0 - alpha);
            let Scratch { aux, est_aux, .. } = &mut *cx.s;
            aux.clear();
            aux.extend(cx.samples.chunks_exact(d).map(|c| c[0]));
            let cvar_w = cvar_value(cx.engine, aux, alpha, est_aux);
            let delta = match support {
                Some(s) => (k * epsilon).min(s.hi - cvar_w).max(0.0),
                None => k * epsilon,
            };
            slope * delta
        }
        _ => 0.0,
    };
    row.gain = gain;
    row.cbc.margin = margin;
    Ok(())
}
