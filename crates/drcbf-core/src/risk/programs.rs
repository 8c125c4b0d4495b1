//! The measures' convex programs, solved by Clarabel, with π read off the duals.
//!
//! Every program is written as `min qᵀx  s.t.  A x + s = b, s ∈ K` (rows `aᵀx ≤ b`
//! unless said otherwise). With Clarabel's dual `y` the envelope theorem gives
//! `∂V/∂b_i = −y_i` and `∂V/∂A_ij = y_i x_j`, so for data `c_m` entering row `i` as
//! `b_i(c)` and `A_ij(c)`: `π_m = Σ_i (−y_i ∂b_i/∂c_m + y_i x_j ∂A_ij/∂c_m)`.
//! `u_m`, `l_m` are the per-sample support bounds on c (module docs of `risk`).

// Loops run over the sample index m because each m addresses several rows and
// variables at computed offsets; iterator chains would hide that layout.
#![allow(clippy::needless_range_loop)]

use super::{Measure, RiskError, RiskEstimate, RiskInput, Support};
use crate::diffopt::{
    csc_from_triplets, Cone, ConicProgram, ConicSolution, ReusableSolver, SolveOptions,
};

/// How a built program is solved: afresh each time, or in a kept solver updated in
/// place when the structure (measure, N, support) is unchanged.
pub(crate) struct Runner<'a> {
    pub opts: &'a SolveOptions,
    pub cache: Option<&'a mut Option<ReusableSolver>>,
}

impl Runner<'_> {
    fn solve(&mut self, prog: &ConicProgram) -> Result<ConicSolution, RiskError> {
        match &mut self.cache {
            None => Ok(prog.solve(self.opts)?),
            Some(slot) => {
                if let Some(s) = slot.as_mut() {
                    if s.fits(prog, self.opts) {
                        return Ok(s.solve(prog)?);
                    }
                }
                let sol = prog.solve(self.opts)?;
                **slot = ReusableSolver::new(prog, self.opts).ok();
                Ok(sol)
            }
        }
    }
}

struct Builder {
    trip: Vec<(usize, usize, f64)>,
    b: Vec<f64>,
}

impl Builder {
    fn new() -> Self {
        Self {
            trip: Vec::new(),
            b: Vec::new(),
        }
    }
    /// Push the row `Σ coef_j x_j ≤ rhs`; returns its index.
    fn row(&mut self, coefs: &[(usize, f64)], rhs: f64) -> usize {
        let i = self.b.len();
        for &(j, v) in coefs {
            self.trip.push((i, j, v));
        }
        self.b.push(rhs);
        i
    }
    fn solve(
        self,
        q: Vec<f64>,
        cones: Vec<Cone>,
        run: &mut Runner<'_>,
    ) -> Result<ConicSolution, RiskError> {
        let a = csc_from_triplets(self.b.len(), q.len(), &self.trip);
        let prog = ConicProgram::new(None, q, a, self.b, cones)?;
        run.solve(&prog)
    }
}

/// Solve the program of `measure` and overwrite `out`'s numbers.
pub(crate) fn solve(
    measure: &Measure,
    input: &RiskInput<'_>,
    upper: &[f64],
    lower: &[f64],
    run: &mut Runner<'_>,
    out: &mut RiskEstimate,
) -> Result<ConicSolution, RiskError> {
    match *measure {
        Measure::Mean => solve_mean(input, run, out),
        Measure::Worst => solve_worst(input, run, out),
        Measure::Cvar { alpha } => solve_cvar(alpha, input, run, out),
        Measure::PaperCase2 { alpha, lambda, .. } => {
            solve_paper_case2(alpha, lambda, input, upper, lower, run, out)
        }
        Measure::WassersteinPenalty { alpha, lambda, .. } => {
            solve_penalty(alpha, lambda, input, upper, lower, run, out)
        }
        Measure::WassersteinBall {
            alpha,
            epsilon,
            support,
        } => solve_ball(alpha, epsilon, support, input, upper, run, out),
        Measure::Gaussian { .. }
        | Measure::Moment { .. }
        | Measure::Conformal { .. }
        | Measure::SampleVar { .. } => Err(RiskError::NoProgram {
            measure: measure.name(),
        }),
    }
}

/// The weight `p_m` of sample `m` (uniform `1/N` without weights).
fn weight_of<'a>(input: &'a RiskInput<'_>) -> impl Fn(usize) -> f64 + 'a {
    let n = input.values.len();
    move |m: usize| input.weights.map_or(1.0 / n as f64, |w| w[m])
}

/// The mean as a one-row program.
fn solve_mean(
    input: &RiskInput<'_>,
    run: &mut Runner<'_>,
    out: &mut RiskEstimate,
) -> Result<ConicSolution, RiskError> {
    let c = input.values;
    let n = c.len();
    let p = weight_of(input);
    let mut bld = Builder::new();
    let pi = &mut out.pi;
    // x = [η].  Row (zero cone): η = Σ p_m c_m.  π_m = −y p_m.
    let rhs: f64 = (0..n).map(|m| p(m) * c[m]).sum();
    bld.row(&[(0, 1.0)], rhs);
    let sol = bld.solve(vec![1.0], vec![Cone::Zero(1)], run)?;
    for m in 0..n {
        pi[m] = -sol.y[0] * p(m);
    }
    out.value = sol.x[0];
    out.var = None;
    Ok(sol)
}

/// The sample maximum, by the paper's "case 1" LP.
fn solve_worst(
    input: &RiskInput<'_>,
    run: &mut Runner<'_>,
    out: &mut RiskEstimate,
) -> Result<ConicSolution, RiskError> {
    let c = input.values;
    let n = c.len();
    let p = weight_of(input);
    let mut bld = Builder::new();
    let pi = &mut out.pi;
    // The paper's "case 1" LP (eq. 1stcase); x = [η, s_1..s_N]. Its s_m are 0
    // at the optimum whatever the factor K = 1/(1−α), so the
    // program of the α-free measure uses K = 1:
    //   min η + Σ p_m s_m
    //   rows m:      −η − s_m ≤ −c_m        (c_m − η ≤ s_m)
    //   rows N+m:    −η ≤ −c_m              (c_m − η ≤ 0)
    //   rows 2N+m:   −s_m ≤ 0
    // π_m = y_m + y_{N+m}.
    let k = 1.0;
    for m in 0..n {
        bld.row(&[(0, -1.0), (1 + m, -1.0)], -c[m]);
    }
    for m in 0..n {
        bld.row(&[(0, -1.0)], -c[m]);
    }
    for m in 0..n {
        bld.row(&[(1 + m, -1.0)], 0.0);
    }
    let mut q = vec![1.0];
    q.extend((0..n).map(|m| k * p(m)));
    let sol = bld.solve(q, vec![Cone::Nonnegative(3 * n)], run)?;
    for m in 0..n {
        pi[m] = sol.y[m] + sol.y[n + m];
    }
    out.value = sol.value;
    out.var = Some(sol.x[0]);
    Ok(sol)
}

/// The empirical CVaR, by the Rockafellar–Uryasev LP.
fn solve_cvar(
    alpha: f64,
    input: &RiskInput<'_>,
    run: &mut Runner<'_>,
    out: &mut RiskEstimate,
) -> Result<ConicSolution, RiskError> {
    let c = input.values;
    let n = c.len();
    let p = weight_of(input);
    let mut bld = Builder::new();
    let pi = &mut out.pi;
    // Rockafellar–Uryasev; x = [η, s_1..s_N]:
    //   min η + K Σ p_m s_m
    //   rows m:    −η − s_m ≤ −c_m
    //   rows N+m:  −s_m ≤ 0
    // π_m = y_m.
    let k = 1.0 / (1.0 - alpha);
    for m in 0..n {
        bld.row(&[(0, -1.0), (1 + m, -1.0)], -c[m]);
    }
    for m in 0..n {
        bld.row(&[(1 + m, -1.0)], 0.0);
    }
    let mut q = vec![1.0];
    q.extend((0..n).map(|m| k * p(m)));
    let sol = bld.solve(q, vec![Cone::Nonnegative(2 * n)], run)?;
    pi[..n].copy_from_slice(&sol.y[..n]);
    out.value = sol.value;
    out.var = Some(sol.x[0]);
    Ok(sol)
}

/// The paper's case-2 LP as written.
fn solve_paper_case2(
    alpha: f64,
    lambda: f64,
    input: &RiskInput<'_>,
    upper: &[f64],
    lower: &[f64],
    run: &mut Runner<'_>,
    out: &mut RiskEstimate,
) -> Result<ConicSolution, RiskError> {
    let c = input.values;
    let n = c.len();
    let p = weight_of(input);
    let mut bld = Builder::new();
    let pi = &mut out.pi;
    // The paper's eq. (2ndcase) as written; x = [η, s_1..s_N, L_1..L_N]:
    //   min η + K Σ p_m (s_m + L_m), nine rows per sample m (9m + r):
    //   r=0: u − η ≤ s            → −η − s ≤ −u
    //   r=1: u − η − λ(u − c) ≤ L → −η − L ≤ −((1−λ)u + λc)
    //   r=2: u − η ≥ 0            →  η ≤ u
    //   r=3: l − η ≤ s            → −η − s ≤ −l
    //   r=4: l − η − λ(c − l) ≤ L → −η − L ≤ −((1+λ)l − λc)
    //   r=5: l − η ≥ 0            →  η ≤ l
    //   r=6: c − η ≤ s            → −η − s ≤ −c
    //   r=7: c − η ≤ L            → −η − L ≤ −c
    //   r=8: c − η ≥ 0            →  η ≤ c
    // (no s ≥ 0 rows: the paper removes them). With h + w̄ = u, h + w = c,
    // h + w_lo = l. π_m = λy1 − λy4 + y6 + y7 − y8,
    // d_hi = Σ y0 + (1−λ)y1 − y2, d_lo = Σ y3 + (1+λ)y4 − y5.
    let k = 1.0 / (1.0 - alpha);
    let lam = lambda;
    for m in 0..n {
        let (s, l) = (1 + m, 1 + n + m);
        let (u, lo, cm) = (upper[m], lower[m], c[m]);
        bld.row(&[(0, -1.0), (s, -1.0)], -u);
        bld.row(&[(0, -1.0), (l, -1.0)], -((1.0 - lam) * u + lam * cm));
        bld.row(&[(0, 1.0)], u);
        bld.row(&[(0, -1.0), (s, -1.0)], -lo);
        bld.row(&[(0, -1.0), (l, -1.0)], -((1.0 + lam) * lo - lam * cm));
        bld.row(&[(0, 1.0)], lo);
        bld.row(&[(0, -1.0), (s, -1.0)], -cm);
        bld.row(&[(0, -1.0), (l, -1.0)], -cm);
        bld.row(&[(0, 1.0)], cm);
    }
    let mut q = vec![1.0];
    q.extend((0..n).map(|m| k * p(m)));
    q.extend((0..n).map(|m| k * p(m)));
    let sol = bld.solve(q, vec![Cone::Nonnegative(9 * n)], run)?;
    let (mut dh, mut dl) = (0.0, 0.0);
    for m in 0..n {
        let y = &sol.y[9 * m..9 * m + 9];
        pi[m] = lam * y[1] - lam * y[4] + y[6] + y[7] - y[8];
        dh += y[0] + (1.0 - lam) * y[1] - y[2];
        dl += y[3] + (1.0 + lam) * y[4] - y[5];
    }
    out.value = sol.value;
    out.var = Some(sol.x[0]);
    out.d_support_hi = dh;
    out.d_support_lo = dl;
    Ok(sol)
}

/// The penalised Wasserstein form with fixed λ.
fn solve_penalty(
    alpha: f64,
    lambda: f64,
    input: &RiskInput<'_>,
    upper: &[f64],
    lower: &[f64],
    run: &mut Runner<'_>,
    out: &mut RiskEstimate,
) -> Result<ConicSolution, RiskError> {
    let c = input.values;
    let n = c.len();
    let p = weight_of(input);
    let mut bld = Builder::new();
    let pi = &mut out.pi;
    // Penalised form, inner sup over the vertices {w_m, hi, lo}; x = [η, t_1..t_N]:
    //   min η + K Σ p_m t_m
    //   rows 4m+0: c − η ≤ t                     → −η − t ≤ −c
    //   rows 4m+1: u − η − λ(u − c) ≤ t  (w = hi) → −η − t ≤ −((1−λ)u + λc)
    //   rows 4m+2: l − η − λ(c − l) ≤ t  (w = lo) → −η − t ≤ −((1+λ)l − λc)
    //   rows 4m+3: 0 ≤ t                          → −t ≤ 0
    // π_m = y0 + λy1 − λy2, d_hi = Σ (1−λ)y1, d_lo = Σ (1+λ)y2.
    let k = 1.0 / (1.0 - alpha);
    let lam = lambda;
    for m in 0..n {
        let t = 1 + m;
        let (u, lo, cm) = (upper[m], lower[m], c[m]);
        bld.row(&[(0, -1.0), (t, -1.0)], -cm);
        bld.row(&[(0, -1.0), (t, -1.0)], -((1.0 - lam) * u + lam * cm));
        bld.row(&[(0, -1.0), (t, -1.0)], -((1.0 + lam) * lo - lam * cm));
        bld.row(&[(t, -1.0)], 0.0);
    }
    let mut q = vec![1.0];
    q.extend((0..n).map(|m| k * p(m)));
    let sol = bld.solve(q, vec![Cone::Nonnegative(4 * n)], run)?;
    let (mut dh, mut dl) = (0.0, 0.0);
    for m in 0..n {
        let y = &sol.y[4 * m..4 * m + 4];
        pi[m] = y[0] + lam * y[1] - lam * y[2];
        dh += (1.0 - lam) * y[1];
        dl += (1.0 + lam) * y[2];
    }
    out.value = sol.value;
    out.var = Some(sol.x[0]);
    out.d_support_hi = dh;
    out.d_support_lo = dl;
    Ok(sol)
}

/// The worst-case CVaR over the Wasserstein ball, λ optimised.
fn solve_ball(
    alpha: f64,
    epsilon: f64,
    support: Option<Support>,
    input: &RiskInput<'_>,
    upper: &[f64],
    run: &mut Runner<'_>,
    out: &mut RiskEstimate,
) -> Result<ConicSolution, RiskError> {
    let c = input.values;
    let n = c.len();
    let p = weight_of(input);
    let mut bld = Builder::new();
    let pi = &mut out.pi;
    // Mohajerin Esfahani & Kuhn (2018), Thm 4.2 / Cor 5.1, for the loss
    // ℓ(c) = max(η, η + K(c − η)) on the support c ≤ u_m (the lower bound
    // never binds), dual variable γ of the upper bound shared by all samples
    // (its optimum (K − λ)₊ is the same for every m). The epigraph of sample
    // m is written t_m = η + s_m, so one row per sample is a bare bound
    // (fewer nonzeros, less fill in the KKT factor than t_m ≥ η rows);
    // x = [η, λ, s_1..s_N, γ]  (γ only with a support), r = σε:
    //   min λ r + (Σ p_m) η + Σ p_m s_m
    //   rows m:    −s_m ≤ 0                                     (piece η)
    //   rows N+m:  −K η + (u_m − c_m)γ − s_m ≤ −K c_m           (piece K(c−η)+η)
    //   row 2N:    −λ − γ ≤ −K                                  (|Cᵀγ − K| ≤ λ)
    //   row 2N+1:  −λ ≤ 0,   row 2N+2: −γ ≤ 0
    // Without a support γ ≡ 0 and row 2N is −λ ≤ −K.
    // π_m = y_{N+m}(K − γ), d_hi = Σ y_{N+m} γ, d_radius = λ*.
    let k = 1.0 / (1.0 - alpha);
    let radius = epsilon * input.radius_scale;
    let bounded = support.is_some();
    let g = 2 + n;
    for m in 0..n {
        bld.row(&[(2 + m, -1.0)], 0.0);
    }
    for m in 0..n {
        if bounded {
            bld.row(&[(0, -k), (g, upper[m] - c[m]), (2 + m, -1.0)], -k * c[m]);
        } else {
            bld.row(&[(0, -k), (2 + m, -1.0)], -k * c[m]);
        }
    }
    let mut nvar = 2 + n;
    if bounded {
        bld.row(&[(1, -1.0), (g, -1.0)], -k);
        bld.row(&[(1, -1.0)], 0.0);
        bld.row(&[(g, -1.0)], 0.0);
        nvar += 1;
    } else {
        bld.row(&[(1, -1.0)], -k);
    }
    let mut q = vec![0.0; nvar];
    q[1] = radius;
    for m in 0..n {
        q[0] += p(m);
        q[2 + m] = p(m);
    }
    let rows = bld.b.len();
    let sol = bld.solve(q, vec![Cone::Nonnegative(rows)], run)?;
    let gamma = if bounded { sol.x[g] } else { 0.0 };
    let mut dh = 0.0;
    for m in 0..n {
        let y = sol.y[n + m];
        pi[m] = y * (k - gamma);
        dh += y * gamma;
    }
    out.value = sol.value;
    out.var = Some(sol.x[0]);
    out.d_radius = sol.x[1];
    out.d_support_hi = dh;
    out.d_support_lo = 0.0;
    Ok(sol)
}
