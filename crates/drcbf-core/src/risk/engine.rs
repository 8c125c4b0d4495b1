//! [`RiskEngine`]: reusable buffers and the dispatch of an evaluation to the
//! closed forms or the programs; the one-shot [`estimate`].

use std::time::Instant;

use super::{
    baselines, cvar, programs, validate, EvalPath, Measure, RiskError, RiskEstimate, RiskInput,
    SolveStatus,
};
use crate::diffopt::{ReusableSolver, SolveOptions};

/// Reusable buffers (and solver settings) for evaluating measures every control
/// step. On the closed-form path, once the buffers have grown to N,
/// [`RiskEngine::evaluate`] does not allocate.
#[derive(Debug, Default)]
pub struct RiskEngine {
    pairs: Vec<(f64, u32)>,
    upper: Vec<f64>,
    lower: Vec<f64>,
    shifted: Vec<f64>,
    scratch_pi: Vec<f64>,
    /// The last order-statistic rank: `(N, α, δ, k)` (the binomial search costs
    /// a few incomplete-beta evaluations, too many for every step).
    rank_cache: Option<(usize, u64, u64, usize)>,
    solver: Option<ReusableSolver>,
    /// Clarabel tolerances for the program path.
    pub solve_options: SolveOptions,
    /// Keep the Clarabel solver between program-path calls of the same structure
    /// (measure, N, support) and update its data in place. Off by default: on this
    /// machine (2 cores) it saved 10–40 % at N ≤ 100 for most measures (CVaR N = 10:
    /// 53 → 33 µs) but was within noise or slower in a few cells (ball N = 10:
    /// 62 → 75 µs); see `benches/risk.rs`, `program_reuse`.
    pub reuse_solver: bool,
}

impl RiskEngine {
    /// An engine with default (tight, 1e-10) solver tolerances.
    pub fn new() -> Self {
        Self::default()
    }

    /// An engine with the given solver tolerances.
    pub fn with_solve_options(solve_options: SolveOptions) -> Self {
        Self {
            solve_options,
            ..Self::default()
        }
    }

    /// Evaluate and return a fresh estimate (allocates `pi`).
    pub fn estimate(
        &mut self,
        measure: &Measure,
        input: &RiskInput<'_>,
        path: EvalPath,
    ) -> Result<RiskEstimate, RiskError> {
        let mut out = RiskEstimate::default();
        self.evaluate(measure, input, path, &mut out)?;
        Ok(out)
    }

    /// Evaluate into `out`, reusing its `pi` buffer.
    pub fn evaluate(
        &mut self,
        measure: &Measure,
        input: &RiskInput<'_>,
        path: EvalPath,
        out: &mut RiskEstimate,
    ) -> Result<(), RiskError> {
        let start = Instant::now();
        validate(measure, input)?;
        let n = input.values.len();
        out.pi.clear();
        out.pi.resize(n, 0.0);
        out.d_radius = 0.0;
        out.d_support_hi = 0.0;
        out.d_support_lo = 0.0;
        out.var = None;
        out.spread = None;
        out.nonunique = false;
        out.path = path;
        out.status = SolveStatus::ClosedForm;
        self.support_bounds(measure, input, path);
        if measure.is_baseline() {
            if path == EvalPath::Program {
                return Err(RiskError::NoProgram {
                    measure: measure.name(),
                });
            }
            self.baseline(measure, input, out)?;
            out.solve_time = start.elapsed();
            return Ok(());
        }
        self.closed_form(measure, input, out);
        if path == EvalPath::Program {
            self.solve_program(measure, input, out)?;
        } else {
            out.solve_time = start.elapsed();
        }
        // Inputs within MAX_MAGNITUDE keep every sum finite; a radius near f64::MAX
        // can still overflow K·r, which is reported rather than returned as ∞.
        if !out.value.is_finite() {
            return Err(RiskError::NonFinite {
                name: "value (overflow)",
                index: 0,
                value: out.value,
            });
        }
        Ok(())
    }

    /// The per-sample support bounds `u_m` (and `l_m` where the measure or the
    /// program reads them) into `self.upper` and `self.lower`.
    fn support_bounds(&mut self, measure: &Measure, input: &RiskInput<'_>, path: EvalPath) {
        if let (Some(s), Some(w)) = (measure.support(), input.noise) {
            self.upper.clear();
            self.lower.clear();
            // u_m − c_m = hi − w_m ≥ 0 exactly in floating point.
            self.upper
                .extend(input.values.iter().zip(w).map(|(&c, &wm)| c + (s.hi - wm)));
            // The ball's closed form reads only the upper bounds.
            let needs_lower = path == EvalPath::Program
                || matches!(
                    measure,
                    Measure::PaperCase2 { .. } | Measure::WassersteinPenalty { .. }
                );
            if needs_lower {
                self.lower
                    .extend(input.values.iter().zip(w).map(|(&c, &wm)| c - (wm - s.lo)));
            }
        }
    }

    /// The measure's program, solved by Clarabel into `out` and checked against the
    /// closed form `out` holds.
    fn solve_program(
        &mut self,
        measure: &Measure,
        input: &RiskInput<'_>,
        out: &mut RiskEstimate,
    ) -> Result<(), RiskError> {
        let (closed_form, closed_var) = (out.value, out.var);
        // The closed form has set the uniqueness flag; the program overwrites the numbers.
        let nonunique = out.nonunique;
        let mut run = programs::Runner {
            opts: &self.solve_options,
            cache: if self.reuse_solver {
                Some(&mut self.solver)
            } else {
                None
            },
        };
        // Clarabel's tolerances are partly absolute, so data of order 1e9 came
        // back "Solved" but percents off. Every measure here is positively
        // homogeneous when c, w, the support and ε scale together (λ, π and
        // the sensitivities are invariant), so the program solves a copy
        // scaled by a power of two (exact in floating point) and the value is
        // scaled back. Data of ordinary size is solved as it is.
        let scale = program_scale(measure, input, &self.upper, &self.lower);
        let sol = if scale == 1.0 {
            programs::solve(measure, input, &self.upper, &self.lower, &mut run, out)?
        } else {
            let inv = 1.0 / scale;
            let sc = |v: &[f64]| -> Vec<f64> { v.iter().map(|x| x * inv).collect() };
            let values = sc(input.values);
            let noise = input.noise.map(sc);
            let (upper, lower) = (sc(&self.upper), sc(&self.lower));
            let scaled = RiskInput {
                values: &values,
                weights: input.weights,
                noise: noise.as_deref(),
                radius_scale: input.radius_scale,
            };
            let sol =
                programs::solve(&measure.scaled(inv), &scaled, &upper, &lower, &mut run, out)?;
            out.value *= scale;
            out.var = out.var.map(|v| v * scale);
            sol
        };
        out.nonunique = nonunique;
        // Every measure here has a closed form: the program's "Solved" is checked
        // against it rather than trusted.
        // The VaR too, where it is unique: a radius of 1e12 leaves the value
        // right to 15 digits while the VaR came back 131 for 0.3.
        let data = input
            .values
            .iter()
            .chain(&self.upper)
            .chain(&self.lower)
            .fold(1.0f64, |m, v| m.max(v.abs()));
        let checks = [
            Some(("value", out.value, closed_form, data.max(closed_form.abs()))),
            match (nonunique, out.var, closed_var) {
                (false, Some(p), Some(c)) => Some(("VaR", p, c, data)),
                _ => None,
            },
        ];
        for (what, program, closed, magnitude) in checks.into_iter().flatten() {
            let tolerance = PROGRAM_TOLERANCE * magnitude;
            // NaN is inaccurate too.
            let close = (program - closed).abs() <= tolerance;
            if !close {
                return Err(RiskError::Inaccurate {
                    what,
                    program,
                    closed_form: closed,
                    tolerance,
                    status: sol.status,
                    iterations: sol.iterations,
                });
            }
        }
        out.status = SolveStatus::Clarabel {
            status: sol.status,
            iterations: sol.iterations,
        };
        out.solve_time = sol.solve_time;
        Ok(())
    }

    /// The baselines' closed forms ([`baselines`]).
    fn baseline(
        &mut self,
        measure: &Measure,
        input: &RiskInput<'_>,
        out: &mut RiskEstimate,
    ) -> Result<(), RiskError> {
        let c = input.values;
        let n = c.len();
        let score = match *measure {
            Measure::Gaussian { alpha } => Some(baselines::gaussian_score(alpha)),
            Measure::Moment { alpha } => Some(baselines::cantelli_score(alpha)),
            _ => None,
        };
        if let Some(z) = score {
            let (value, spread, flat) = baselines::moment_form(c, input.weights, z, &mut out.pi);
            out.value = value;
            out.spread = Some(spread);
            out.nonunique = flat;
            return Ok(());
        }
        if input.weights.is_some() {
            return Err(RiskError::UniformOnly {
                measure: measure.name(),
            });
        }
        let (alpha, delta) = match *measure {
            Measure::SampleVar { alpha, delta } => (alpha, delta),
            Measure::Conformal { alpha } => (alpha, f64::NAN),
            _ => unreachable!("only the order statistics are left"),
        };
        let key = (n, alpha.to_bits(), delta.to_bits());
        let k = match self.rank_cache {
            Some((kn, ka, kd, k)) if (kn, ka, kd) == key => k,
            _ => {
                let k = match *measure {
                    Measure::Conformal { alpha } => baselines::rank_or_error(
                        measure.name(),
                        n,
                        baselines::conformal_rank(n, alpha),
                        || baselines::conformal_min_samples(alpha),
                    )?,
                    _ => baselines::rank_or_error(
                        measure.name(),
                        n,
                        baselines::sample_var_rank(n, alpha, delta),
                        || baselines::sample_var_min_samples(alpha, delta),
                    )?,
                };
                self.rank_cache = Some((key.0, key.1, key.2, k));
                k
            }
        };
        let (value, ties) = baselines::order_statistic(c, k, &mut self.pairs, &mut out.pi);
        out.value = value;
        out.var = Some(value);
        out.nonunique = ties;
        Ok(())
    }

    // The closed forms index c, u, l and π by the same m; keep the loops explicit.
    #[allow(clippy::needless_range_loop)]
    fn closed_form(&mut self, measure: &Measure, input: &RiskInput<'_>, out: &mut RiskEstimate) {
        let c = input.values;
        let n = c.len();
        let p = input.weights;
        let weight = |m: usize| p.map_or(1.0 / n as f64, |w| w[m]);
        match *measure {
            Measure::Mean => {
                let total: f64 = (0..n).map(weight).sum();
                let mut v = 0.0;
                for m in 0..n {
                    out.pi[m] = weight(m) / total;
                    v += out.pi[m] * c[m];
                }
                out.value = v;
            }
            Measure::Worst => {
                let (mut best, mut arg, mut ties) = (f64::NEG_INFINITY, 0, false);
                for (m, &v) in c.iter().enumerate() {
                    if v > best {
                        (best, arg, ties) = (v, m, false);
                    } else if v == best {
                        ties = true;
                    }
                }
                out.pi[arg] = 1.0;
                out.value = best;
                out.var = Some(best);
                out.nonunique = ties;
            }
            Measure::Cvar { alpha } => {
                let r = cvar::cvar_kernel(c, p, 1.0 - alpha, &mut self.pairs, &mut out.pi);
                out.value = r.value;
                out.var = Some(r.var);
                out.nonunique = r.nonunique;
            }
            Measure::PaperCase2 { alpha, lambda, .. } => {
                self.paper_case2(input, alpha, lambda, out)
            }
            Measure::WassersteinPenalty { alpha, lambda, .. } => {
                let lam = lambda.min(1.0);
                self.shifted.clear();
                self.shifted.extend(
                    c.iter()
                        .zip(&self.upper)
                        .map(|(&cm, &u)| cm + (1.0 - lam) * (u - cm)),
                );
                let r =
                    cvar::cvar_kernel(&self.shifted, p, 1.0 - alpha, &mut self.pairs, &mut out.pi);
                out.value = r.value;
                out.var = Some(r.var);
                out.d_support_hi = 1.0 - lam;
                out.pi.iter_mut().for_each(|q| *q *= lam);
                // A sample on a support bound makes two candidate rows coincide: ĉ has
                // a kink in (c_m, u_m) there, and the duals can split.
                out.nonunique = r.nonunique || on_a_bound(c, &self.upper, &self.lower);
            }
            Measure::WassersteinBall {
                alpha,
                epsilon,
                support,
            } => self.ball(input, alpha, epsilon, support.is_some(), out),
            Measure::Gaussian { .. }
            | Measure::Moment { .. }
            | Measure::Conformal { .. }
            | Measure::SampleVar { .. } => {
                unreachable!("the baselines are evaluated by `baseline`")
            }
        }
    }

    /// The closed form of `paper-case2` (support `[l, u]` per sample).
    // The closed forms index c, u, l and π by the same m; keep the loops explicit.
    #[allow(clippy::needless_range_loop)]
    fn paper_case2(&self, input: &RiskInput<'_>, alpha: f64, lambda: f64, out: &mut RiskEstimate) {
        let c = input.values;
        let n = c.len();
        let p = input.weights;
        let weight = |m: usize| p.map_or(1.0 / n as f64, |w| w[m]);
        // Proof of the closed form. Per sample the rows give
        //   s_m ≥ max(u, l, c) − η = u_m − η,
        //   L_m ≥ max(c + (1−λ)(u−c), c − (1+λ)(c−l), c) − η = ĉ_m − η,
        //   η ≤ min(u, l, c) = l_m;
        // so V = min_{η ≤ min l} η(1 − 2K) + K Σ p (u + ĉ), and 1 − 2K < 0
        // puts η at min_m l_m.
        let k = 1.0 / (1.0 - alpha);
        let lam = lambda.min(1.0);
        let lmin = self.lower.iter().fold(f64::INFINITY, |a, &l| a.min(l));
        let mut v = (1.0 - 2.0 * k) * lmin;
        for m in 0..n {
            let chat = c[m] + (1.0 - lam) * (self.upper[m] - c[m]);
            v += k * weight(m) * (self.upper[m] + chat);
            out.pi[m] = k * weight(m) * lam;
        }
        out.value = v;
        out.var = Some(lmin);
        out.d_support_hi = k * (2.0 - lam);
        out.d_support_lo = 1.0 - 2.0 * k;
        // A sample on a support bound makes two rows of the LP coincide; their
        // duals can split between π and d_support.
        out.nonunique = on_a_bound(c, &self.upper, &self.lower);
    }

    /// The closed form of the Wasserstein ball, capped by the support's upper
    /// bounds when one is declared (`supported`).
    fn ball(
        &mut self,
        input: &RiskInput<'_>,
        alpha: f64,
        epsilon: f64,
        supported: bool,
        out: &mut RiskEstimate,
    ) {
        let c = input.values;
        let n = c.len();
        let p = input.weights;
        let k = 1.0 / (1.0 - alpha);
        let radius = epsilon * input.radius_scale;
        let r = cvar::cvar_kernel(c, p, 1.0 - alpha, &mut self.pairs, &mut out.pi);
        let ball = r.value + k * radius;
        out.value = ball;
        out.var = Some(r.var);
        out.d_radius = k;
        out.nonunique = r.nonunique;
        if supported && !cap_surely_above(&out.pi, &self.upper, ball) {
            self.scratch_pi.clear();
            self.scratch_pi.resize(n, 0.0);
            let cap = cvar::cvar_kernel(
                &self.upper,
                p,
                1.0 - alpha,
                &mut self.pairs,
                &mut self.scratch_pi,
            );
            let scale = 1.0 + cap.value.abs().max(ball.abs());
            if (cap.value - ball).abs() <= 1e-12 * scale {
                out.nonunique = true;
            }
            if cap.value < ball {
                // λ* = 0: the worst case moves every atom to its upper bound.
                out.value = cap.value;
                out.var = Some(cap.var);
                out.d_radius = 0.0;
                out.d_support_hi = 1.0;
                out.pi.iter_mut().for_each(|q| *q = 0.0);
                out.nonunique |= cap.nonunique && self.upper.iter().any(|&u| u != self.upper[0]);
            }
        }
    }
}

/// Whether `CVaR(upper) > ball` by far more than rounding, without computing it:
/// CVaR is the largest `q·u` over its dual set, which holds the π just found for
/// c, so `CVaR(upper) ≥ π·upper`. Then the capped branch is not taken and the
/// near-tie flag stays off, exactly as the full evaluation decides (the margin,
/// 1e-9 relative plus N roundings, is far above both sums' rounding error and
/// the 1e-12 tie tolerance), and the second kernel call can be skipped.
fn cap_surely_above(pi: &[f64], upper: &[f64], ball: f64) -> bool {
    if pi.len() != upper.len() || upper.is_empty() {
        return false;
    }
    let (mut lb, mut big) = (0.0, ball.abs());
    for (&p, &u) in pi.iter().zip(upper) {
        lb += p * u;
        big = big.max(u.abs());
    }
    let tol = (1e-9 + 4.0 * upper.len() as f64 * f64::EPSILON) * (1.0 + big + lb.abs());
    lb.is_finite() && lb - ball > tol
}

fn on_a_bound(c: &[f64], upper: &[f64], lower: &[f64]) -> bool {
    c.iter()
        .zip(upper.iter().zip(lower))
        .any(|(&cm, (&u, &l))| cm == u || cm == l)
}

/// One-shot evaluation (allocates an engine; use [`RiskEngine`] in a loop).
pub fn estimate(
    measure: &Measure,
    input: &RiskInput<'_>,
    path: EvalPath,
) -> Result<RiskEstimate, RiskError> {
    RiskEngine::new().estimate(measure, input, path)
}

/// How far the program's value may lie from the closed form, relative to the
/// largest magnitude of the data (values, support-shifted values) and of the
/// closed form's value; Clarabel's answers at its default tolerances agree to
/// about 1e-8 of it.
pub const PROGRAM_TOLERANCE: f64 = 1e-5;

/// The power of two the program's data is divided by: 1 while the largest
/// magnitude (values, support-shifted values, radius) is within [2⁻¹⁰, 2¹⁰].
fn program_scale(measure: &Measure, input: &RiskInput<'_>, upper: &[f64], lower: &[f64]) -> f64 {
    let radius = match *measure {
        Measure::WassersteinBall { epsilon, .. } => epsilon * input.radius_scale,
        _ => 0.0,
    };
    let big = input
        .values
        .iter()
        .chain(upper)
        .chain(lower)
        .fold(radius.abs(), |m, v| m.max(v.abs()));
    const LO: f64 = 1.0 / 1024.0;
    const HI: f64 = 1024.0;
    if !(big.is_finite() && big > 0.0) || (LO..=HI).contains(&big) {
        1.0
    } else {
        2f64.powi(big.log2().round() as i32)
    }
}
