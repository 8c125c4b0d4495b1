//! Worst-case CVaR under an uncertain obstacle centre (non-additive, 2-D noise).
//!
//! The constraint value is `c(w) = ρ_obs² − ‖d − w‖₂²` with `d = p − p_obs ∈ R²` the
//! robot's offset from the nominal obstacle centre and `w ∈ R²` the centre's
//! displacement, sampled as `ξ_1..ξ_N` (uniform weights). The loss is concave in w.
//! The ambiguity set is the type-1 Wasserstein ball of radius ε around the empirical
//! distribution, ground norm `‖·‖` ([`GroundNorm`]), support all of R².
//!
//! ## Derivation (K = 1/(1−α), e_m = d − ξ_m, ‖·‖_* the dual norm)
//! `sup_Q CVaR_Q(c) = inf_η sup_Q E_Q[max(η, (1−K)η + K c(w))]`, and by Mohajerin
//! Esfahani & Kuhn (2018, Thm 4.2; both pieces concave in w) this equals
//!
//! ```text
//!   inf_{λ≥0, η, t}  λ ε + Σ_m p_m t_m
//!   s.t.  t_m ≥ η,
//!         t_m ≥ sup_w [(1−K)η + K c(w) − λ‖w − ξ_m‖]
//!             = inf_{‖z_m‖_* ≤ λ} (1−K)η + Kρ² + ‖z_m‖₂²/(4K) − z_mᵀ e_m .
//! ```
//!
//! (The inner sup by conjugacy: `sup_w −K‖d−w‖² − zᵀw = ‖z‖²/(4K) − zᵀd`.) For the
//! Euclidean norm the inner value is `K[ρ² − ‖e‖² + ((‖e‖ − λ/(2K))₊)²] + (1−K)η`.
//! Every ground norm here (1, 2, ∞) is **exact** — the formulation only needs the
//! dual-norm ball of z, which is linear (∞ or 1) or a second-order cone (2).
//!
//! As a conic program, with `r_m = t_m − (1−K)η − Kρ² + e_mᵀ z_m` and the rotated
//! cone `‖z_m‖² ≤ 4K r_m` written as `(r_m + K, r_m − K, z_m) ∈ SOC(4)`;
//! x = [η, λ, t_1..t_N, z_1 (2), …, z_N (2)]:
//!
//! ```text
//!   min  ε λ + Σ p_m t_m
//!   rows m (≥0):        η − t_m ≤ 0
//!   row N (≥0):         −λ ≤ 0
//!   dual-norm rows:     L1 ground:  ±z_mi − λ ≤ 0          (4 per m, ≥0)
//!                       L∞ ground:  ±z_m1 ± z_m2 − λ ≤ 0   (4 per m, ≥0)
//!                       L2 ground:  (λ, z_m) ∈ SOC(3)
//!   SOC(4) per m:       (r_m + K, r_m − K, z_m1, z_m2)
//! ```
//!
//! ## Gradient in d
//! d enters only through the coefficients `e_m` of z_m in the SOC rows; by the
//! envelope theorem (`∂V/∂A_ij = y_i x_j`, A holding −e_m)
//! `∇_d V = −Σ_m (y_{m,0} + y_{m,1}) z_m*`, where `y_{m,0} + y_{m,1} = π_m / K` is the
//! multiplier of the m-th "loss" epigraph and π the tail weights (they sum to 1).
//!
//! ## Hessian in d ([`UncertainCentreEstimate::hessian`])
//! Differentiating `g(d) = −Σ_m μ_m z_m*(d)` (μ_m = y_{m,0} + y_{m,1}) gives
//! `∇²V = −Σ_m (z_m ∂μ_mᵀ + μ_m ∂z_m)`. Clarabel's SOC duals are not differentiated
//! through [`crate::diffopt::ConicProgram::jvp`] (that covers LPs/QPs only); instead the
//! KKT system is reduced by hand, which is exact and O(N):
//!
//! * **μ is locally constant.** Stationarity in t_m gives `μ_m + ν_m = p_m` (ν_m the
//!   dual of `η − t_m ≤ 0`) and in η gives `K Σ_m μ_m = 1`. Each μ_m is 0 (loss
//!   below η) or p_m (loss above η) except for samples whose loss equals η; at a
//!   non-degenerate point there is at most one such sample (or several with the same
//!   ξ, which act as one), so `Σ dμ = 0` forces `dμ = 0` and the first term drops.
//!   The primal η may be non-unique (`(1−α)N` an integer): it does not enter.
//! * **z_m = P_λ(a_m)**, the Euclidean projection of `a_m = 2K e_m` onto the dual-norm
//!   ball `{‖z‖_* ≤ λ}` (the SOC(4) row block's minimiser). Its Jacobians
//!   `J_m = ∂z/∂a` and `j_m = ∂z/∂λ` are closed-form on each face of the ball.
//! * **λ moves with d** through the stationarity in λ (rows `−λ ≤ 0` and the
//!   dual-norm rows): `ε − κ = Σ_m μ_m τ_m(λ, a_m)`, with τ_m = ‖a_m − z_m‖/(2K) the
//!   multiplier of the dual-norm ball (ground norm). One has `2K ∂τ/∂a = j_mᵀ` and
//!   `−2K ∂τ/∂λ = c_m ≥ 0` (c = 1 for L2, the number of clipped coordinates for L1,
//!   ½ or 1 on an edge or vertex of the ℓ1 ball for L∞), so with `v = Σ μ_m j_m`,
//!   `C = Σ μ_m c_m`, `∂λ/∂d = 2K v / C` and
//!
//! ```text
//!   ∇²_d V = −2K ( Σ_m μ_m J_m + v vᵀ / C )      (v = 0, C = 0: λ is free and idle)
//! ```
//!
//! λ* = 0 (with κ > 0) exactly when `ε > Φ₀ = min Σ μ_m ‖e_m‖` over tail weightings
//! (every loss ties at λ = 0); then V ≡ ρ² nearby and ∇²V = 0. At ε = 0 every tail
//! sample is inside the ball (J = I, v = 0) and `∇²V = −2 Σ π_m I`; for ε > 0 the
//! tangential curvature is smaller, e.g. for N = 1 `V = ρ² − (‖e‖ − Kε)²`. The
//! solver's μ, λ only pick the pieces: μ is rounded to 0, p or the remainder and λ
//! re-solved by Newton (exact: Σ μ τ(λ) is piecewise linear), so the Hessian does
//! not inherit the interior-point error (~1e-7 in λ). Degenerate points — two
//! distinct samples tied at η, a contributing sample on a face boundary of the ball
//! (`‖a_m‖_* = λ`), `ε = Φ₀` —
//! give `hessian: None` with the reason in `hessian_degenerate`.

use std::time::Instant;

use super::{check_alpha, RiskError};
use crate::diffopt::{csc_from_triplets, Cone, ConicProgram, SolveOptions};

/// Ground norm of the Wasserstein distance on the centre displacement w ∈ R².
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum GroundNorm {
    /// ‖w‖₁ (dual ‖z‖_∞).
    L1,
    /// ‖w‖₂ (self-dual).
    #[default]
    L2,
    /// ‖w‖_∞ (dual ‖z‖₁).
    LInf,
}

/// The worst-case CVaR of `ρ² − ‖d − w‖²` over the ball and its gradient in d.
#[derive(Debug, Clone, serde::Serialize)]
pub struct UncertainCentreEstimate {
    /// The worst-case CVaR.
    pub value: f64,
    /// ∂value/∂d (d = p − p_obs, so also the gradient in the robot position p).
    pub gradient: [f64; 2],
    /// Optimal multiplier λ* of the ball (= ∂value/∂ε).
    pub lambda: f64,
    /// Optimal η (the VaR of the worst-case distribution).
    pub var: f64,
    /// Tail weights π_m = K (y_{m,0} + y_{m,1}) (sum to 1).
    pub pi: Vec<f64>,
    /// ∇²_d value (symmetric 2×2, row-major), by reducing the KKT system (module
    /// docs, "Hessian in d"); O(N) on top of the solve. `None` at a degenerate
    /// point, where V need not be twice differentiable; see `hessian_degenerate`.
    pub hessian: Option<[[f64; 2]; 2]>,
    /// Why `hessian` is `None` (`None` when it is available).
    pub hessian_degenerate: Option<&'static str>,
    /// Clarabel status (serialised as its name).
    #[serde(serialize_with = "crate::diffopt::serialize_status")]
    pub status: clarabel::solver::SolverStatus,
    /// Clarabel iterations.
    pub iterations: u32,
    /// Wall time of build + solve.
    pub solve_time: std::time::Duration,
}

/// [`uncertain_centre_ball_with_norm`] with the Euclidean ground norm and default
/// solver tolerances.
pub fn uncertain_centre_ball(
    alpha: f64,
    epsilon: f64,
    radius_obs: f64,
    d: [f64; 2],
    samples: &[[f64; 2]],
) -> Result<UncertainCentreEstimate, RiskError> {
    uncertain_centre_ball_with_norm(
        alpha,
        epsilon,
        radius_obs,
        d,
        samples,
        GroundNorm::L2,
        &SolveOptions::default(),
    )
}

/// Worst-case CVaR_α of `c(w) = radius_obs² − ‖d − w‖₂²` over the type-1
/// Wasserstein ball of radius `epsilon` (ground norm `norm`) around the samples of
/// the obstacle-centre displacement; solved as the SOCP in the module docs.
pub fn uncertain_centre_ball_with_norm(
    alpha: f64,
    epsilon: f64,
    radius_obs: f64,
    d: [f64; 2],
    samples: &[[f64; 2]],
    norm: GroundNorm,
    opts: &SolveOptions,
) -> Result<UncertainCentreEstimate, RiskError> {
    let start = Instant::now();
    check_alpha(alpha)?;
    for (name, v) in [("epsilon", epsilon), ("radius_obs", radius_obs)] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(RiskError::InvalidParameter {
                name,
                value: v,
                reason: "must be finite and ≥ 0",
            });
        }
    }
    for (i, &v) in d.iter().enumerate() {
        if !v.is_finite() {
            return Err(RiskError::NonFinite {
                name: "d",
                index: i,
                value: v,
            });
        }
    }
    let n = samples.len();
    if n == 0 {
        return Err(RiskError::Empty);
    }
    for (m, s) in samples.iter().enumerate() {
        for &v in s {
            if !v.is_finite() {
                return Err(RiskError::NonFinite {
                    name: "samples",
                    index: m,
                    value: v,
                });
            }
        }
    }
    let k = 1.0 / (1.0 - alpha);
    let p = 1.0 / n as f64;
    let rho2 = radius_obs * radius_obs;
    let (eta, lam) = (0usize, 1usize);
    let t = |m: usize| 2 + m;
    let z = |m: usize, i: usize| 2 + n + 2 * m + i;
    let nvar = 2 + 3 * n;
    let mut trip = Vec::with_capacity(16 * n);
    let mut b = Vec::with_capacity(12 * n);
    let row = |coefs: &[(usize, f64)],
               rhs: f64,
               trip: &mut Vec<(usize, usize, f64)>,
               b: &mut Vec<f64>| {
        let i = b.len();
        for &(j, v) in coefs {
            trip.push((i, j, v));
        }
        b.push(rhs);
    };
    // Nonnegative rows.
    for m in 0..n {
        row(&[(eta, 1.0), (t(m), -1.0)], 0.0, &mut trip, &mut b);
    }
    row(&[(lam, -1.0)], 0.0, &mut trip, &mut b);
    match norm {
        GroundNorm::L1 => {
            for m in 0..n {
                for i in 0..2 {
                    row(&[(z(m, i), 1.0), (lam, -1.0)], 0.0, &mut trip, &mut b);
                    row(&[(z(m, i), -1.0), (lam, -1.0)], 0.0, &mut trip, &mut b);
                }
            }
        }
        GroundNorm::LInf => {
            for m in 0..n {
                for (s1, s2) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
                    row(
                        &[(z(m, 0), s1), (z(m, 1), s2), (lam, -1.0)],
                        0.0,
                        &mut trip,
                        &mut b,
                    );
                }
            }
        }
        GroundNorm::L2 => {}
    }
    let n_nonneg = b.len();
    let mut cones = vec![Cone::Nonnegative(n_nonneg)];
    if norm == GroundNorm::L2 {
        for m in 0..n {
            row(&[(lam, -1.0)], 0.0, &mut trip, &mut b);
            row(&[(z(m, 0), -1.0)], 0.0, &mut trip, &mut b);
            row(&[(z(m, 1), -1.0)], 0.0, &mut trip, &mut b);
            cones.push(Cone::SecondOrder(3));
        }
    }
    let main0 = b.len();
    for (m, xi) in samples.iter().enumerate() {
        let e = [d[0] - xi[0], d[1] - xi[1]];
        let a = [
            (t(m), -1.0),
            (eta, 1.0 - k),
            (z(m, 0), -e[0]),
            (z(m, 1), -e[1]),
        ];
        row(&a, k - k * rho2, &mut trip, &mut b);
        row(&a, -k - k * rho2, &mut trip, &mut b);
        row(&[(z(m, 0), -1.0)], 0.0, &mut trip, &mut b);
        row(&[(z(m, 1), -1.0)], 0.0, &mut trip, &mut b);
        cones.push(Cone::SecondOrder(4));
    }
    let mut q = vec![0.0; nvar];
    q[lam] = epsilon;
    for m in 0..n {
        q[t(m)] = p;
    }
    let a = csc_from_triplets(b.len(), nvar, &trip);
    let prog = ConicProgram::new(None, q, a, b, cones)?;
    let sol = prog.solve(opts)?;
    let mut gradient = [0.0; 2];
    let mut pi = Vec::with_capacity(n);
    for m in 0..n {
        let mu = sol.y[main0 + 4 * m] + sol.y[main0 + 4 * m + 1];
        pi.push(k * mu);
        gradient[0] -= mu * sol.x[z(m, 0)];
        gradient[1] -= mu * sol.x[z(m, 1)];
    }
    let mu: Vec<f64> = pi.iter().map(|v| v / k).collect();
    let (hessian, hessian_degenerate) = match centre_hessian(&HessianInput {
        k,
        p,
        epsilon,
        lambda: sol.x[lam],
        mu: &mu,
        d,
        samples,
        norm,
    }) {
        Ok(h) => (Some(h), None),
        Err(reason) => (None, Some(reason)),
    };
    Ok(UncertainCentreEstimate {
        value: sol.value,
        gradient,
        lambda: sol.x[lam],
        var: sol.x[eta],
        pi,
        hessian,
        hessian_degenerate,
        status: sol.status,
        iterations: sol.iterations,
        solve_time: start.elapsed(),
    })
}

/// What [`centre_hessian`] needs from a solved SOCP.
struct HessianInput<'a> {
    k: f64,
    p: f64,
    epsilon: f64,
    /// λ* from the solver (polished here).
    lambda: f64,
    /// μ_m = y_{m,0} + y_{m,1} from the solver (rounded to 0, p or the remainder).
    mu: &'a [f64],
    d: [f64; 2],
    samples: &'a [[f64; 2]],
    norm: GroundNorm,
}

/// The projection `z = P_λ(a)` onto `{‖z‖_* ≤ λ}` with `J = ∂z/∂a`, `j = ∂z/∂λ`,
/// `c = −2K ∂τ/∂λ` and `2K τ = ‖a − z‖` (ground norm), see the module docs.
struct Projection {
    jac: [[f64; 2]; 2],
    j: [f64; 2],
    c: f64,
    two_k_tau: f64,
}

const KINK: &str = "a contributing sample sits on a face boundary of the dual-norm ball";

/// [`Projection`] of `a` at radius `lam > 0`; `Err` on (within 1e-7 relative of) a
/// face boundary, where z is not differentiable.
#[allow(clippy::needless_range_loop)] // index pairs (i, i) of 2×2 matrices
fn project(a: [f64; 2], lam: f64, norm: GroundNorm) -> Result<Projection, &'static str> {
    let scale = lam.max(a[0].abs()).max(a[1].abs()).max(1e-300);
    let tol = 1e-7 * scale;
    let sgn = |v: f64| if v >= 0.0 { 1.0 } else { -1.0 };
    let inside = Projection {
        jac: [[1.0, 0.0], [0.0, 1.0]],
        j: [0.0, 0.0],
        c: 0.0,
        two_k_tau: 0.0,
    };
    match norm {
        GroundNorm::L2 => {
            let r = a[0].hypot(a[1]);
            if (r - lam).abs() <= tol {
                return Err(KINK);
            }
            if r < lam {
                return Ok(inside);
            }
            let u = [a[0] / r, a[1] / r];
            let f = lam / r;
            Ok(Projection {
                jac: [
                    [f * (1.0 - u[0] * u[0]), -f * u[0] * u[1]],
                    [-f * u[0] * u[1], f * (1.0 - u[1] * u[1])],
                ],
                j: u,
                c: 1.0,
                two_k_tau: r - lam,
            })
        }
        GroundNorm::L1 => {
            // Dual ball: the box [−λ, λ]²; z = clamp(a); ‖a − z‖₁ = Σ (|a_i| − λ)₊.
            let mut out = Projection {
                jac: [[0.0; 2]; 2],
                j: [0.0; 2],
                c: 0.0,
                two_k_tau: 0.0,
            };
            for i in 0..2 {
                if (a[i].abs() - lam).abs() <= tol {
                    return Err(KINK);
                }
                if a[i].abs() < lam {
                    out.jac[i][i] = 1.0;
                } else {
                    out.j[i] = sgn(a[i]);
                    out.c += 1.0;
                    out.two_k_tau += a[i].abs() - lam;
                }
            }
            Ok(out)
        }
        GroundNorm::LInf => {
            // Dual ball: the ℓ1 ball; z = soft-threshold of a by θ, ‖a − z‖_∞ = θ.
            let l1 = a[0].abs() + a[1].abs();
            if (l1 - lam).abs() <= tol {
                return Err(KINK);
            }
            if l1 < lam {
                return Ok(inside);
            }
            let (hi, lo) = if a[0].abs() >= a[1].abs() {
                (0, 1)
            } else {
                (1, 0)
            };
            let theta_edge = (l1 - lam) / 2.0;
            if (a[lo].abs() - theta_edge).abs() <= tol {
                return Err(KINK);
            }
            if a[lo].abs() > theta_edge {
                // Edge of the ℓ1 ball: z = a − θ s, θ = (sᵀa − λ)/2.
                let s = [sgn(a[0]), sgn(a[1])];
                Ok(Projection {
                    jac: [[0.5, -0.5 * s[0] * s[1]], [-0.5 * s[0] * s[1], 0.5]],
                    j: [0.5 * s[0], 0.5 * s[1]],
                    c: 0.5,
                    two_k_tau: theta_edge,
                })
            } else {
                // Vertex: z = λ sign(a_hi) e_hi, θ = |a_hi| − λ.
                let mut j = [0.0; 2];
                j[hi] = sgn(a[hi]);
                Ok(Projection {
                    jac: [[0.0; 2]; 2],
                    j,
                    c: 1.0,
                    two_k_tau: a[hi].abs() - lam,
                })
            }
        }
    }
}

/// `‖e‖` in the ground norm.
fn ground_norm(e: [f64; 2], norm: GroundNorm) -> f64 {
    match norm {
        GroundNorm::L1 => e[0].abs() + e[1].abs(),
        GroundNorm::L2 => e[0].hypot(e[1]),
        GroundNorm::LInf => e[0].abs().max(e[1].abs()),
    }
}

/// `∇²_d V` at a solved SOCP (module docs, "Hessian in d"), or why it is not defined.
///
/// The solver's μ and λ are only used to identify the pieces (tail set, VaR sample,
/// face of each projection); their values are then recomputed exactly — μ rounded
/// to `0`, `p` or the remainder `1/K − Σ_tail p`, λ by Newton on the piecewise-linear
/// stationarity `Σ μ_m τ_m(λ) = ε` — so the Hessian does not inherit the ~1e-7
/// error of the interior-point λ.
#[allow(clippy::needless_range_loop)] // index pairs of 2×2 matrices
fn centre_hessian(h: &HessianInput<'_>) -> Result<[[f64; 2]; 2], &'static str> {
    let (k, p, n) = (h.k, h.p, h.samples.len());
    let e: Vec<[f64; 2]> = h
        .samples
        .iter()
        .map(|xi| [h.d[0] - xi[0], h.d[1] - xi[1]])
        .collect();
    let a_of = |m: usize| [2.0 * k * e[m][0], 2.0 * k * e[m][1]];
    if h.epsilon > 0.0 {
        // λ* = 0 exactly when some tail weighting can pay for moving the whole tail onto
        // d: ε ≥ Φ₀ = min_μ Σ μ_m ‖e_m‖ (μ_m ∈ [0, p], Σ μ = 1/K), the cheapest samples
        // first. Decided from the data, not from the solver's (inexact) λ.
        // (At ε = 0, λ* is not unique and this is skipped.)
        let mut dist: Vec<f64> = e.iter().map(|&em| ground_norm(em, h.norm)).collect();
        dist.sort_by(f64::total_cmp);
        let (mut phi0, mut left) = (0.0, 1.0 / k);
        for &r in &dist {
            let w = left.min(p);
            if w <= 0.0 {
                break;
            }
            phi0 += w * r;
            left -= w;
        }
        let band = 1e-9 * phi0.max(h.epsilon) + 1e-14;
        if h.epsilon > phi0 + band {
            // λ* = 0 with a positive bound multiplier nearby: z ≡ 0 and V ≡ ρ².
            return Ok([[0.0; 2]; 2]);
        }
        if h.epsilon >= phi0 - band {
            return Err("ε is at the threshold where λ* reaches 0");
        }
    }
    // μ is locally constant: round it, allowing one fractional ("VaR") sample, or
    // several with the same ξ (they act as one).
    let frac_tol = 1e-7 * p;
    let mut mu = vec![0.0; n];
    let mut var_set: Vec<usize> = Vec::new();
    let mut n_tail = 0usize;
    for (m, &mu_m) in h.mu.iter().enumerate() {
        if mu_m >= p - frac_tol {
            mu[m] = p;
            n_tail += 1;
        } else if mu_m > frac_tol {
            if let Some(&m0) = var_set.first() {
                let (x0, xi) = (h.samples[m0], h.samples[m]);
                let same = (x0[0] - xi[0]).abs() <= 1e-12 * (1.0 + x0[0].abs())
                    && (x0[1] - xi[1]).abs() <= 1e-12 * (1.0 + x0[1].abs());
                if !same {
                    return Err("two distinct samples tied at the VaR (losses equal to η)");
                }
            }
            var_set.push(m);
        }
    }
    let rem = 1.0 / k - n_tail as f64 * p;
    if var_set.is_empty() {
        if rem.abs() > 1e-6 * p {
            return Err("tail weights inconsistent with K Σ μ = 1 (a weight at 0 or p)");
        }
    } else {
        let share = rem / var_set.len() as f64;
        if !(share > 0.0 && share < p) {
            return Err("tail weights inconsistent with K Σ μ = 1 (a weight at 0 or p)");
        }
        for &m in &var_set {
            mu[m] = share;
        }
    }
    if h.epsilon == 0.0 {
        // λ* is not unique and idle: every tail sample is inside the ball (J = I),
        // so ∇²V = −2K Σ μ I = −2 I.
        let diag = -2.0 * k * mu.iter().sum::<f64>();
        return Ok([[diag, 0.0], [0.0, diag]]);
    }
    let contributing: Vec<usize> = (0..n).filter(|&m| mu[m] > 0.0).collect();
    // λ: Newton on Σ μ_m τ_m(λ) = ε (piecewise linear in λ, slope −C/(2K)): exact in
    // one step once on the right piece.
    let mut lam = h.lambda;
    if !(lam.is_finite() && lam > 0.0) {
        return Err("solver λ* is not positive although ε is below the λ* = 0 threshold");
    }
    // (Σ μ J, Σ μ j, C = Σ μ c, Φ = Σ μ τ) at radius λ.
    type Sums = ([[f64; 2]; 2], [f64; 2], f64, f64);
    let sums = |lam: f64| -> Result<Sums, &'static str> {
        let (mut s, mut v, mut c, mut phi) = ([[0.0; 2]; 2], [0.0; 2], 0.0, 0.0);
        for &m in &contributing {
            let pr = project(a_of(m), lam, h.norm)?;
            for r in 0..2 {
                for col in 0..2 {
                    s[r][col] += mu[m] * pr.jac[r][col];
                }
                v[r] += mu[m] * pr.j[r];
            }
            c += mu[m] * pr.c;
            phi += mu[m] * pr.two_k_tau;
        }
        Ok((s, v, c, phi / (2.0 * k)))
    };
    let (mut s, mut v, mut c_sum, mut phi) = sums(lam)?;
    if c_sum > 0.0 {
        let mut converged = false;
        for _ in 0..8 {
            let step = 2.0 * k * (phi - h.epsilon) / c_sum;
            let next = lam + step;
            if !(next.is_finite() && next > 0.0) {
                return Err("λ polish left λ > 0");
            }
            lam = next;
            (s, v, c_sum, phi) = sums(lam)?;
            if step.abs() <= 1e-13 * (1.0 + lam) {
                converged = true;
                break;
            }
        }
        if !converged || c_sum <= 0.0 {
            return Err("λ polish did not converge (a face change near λ*)");
        }
    }
    // c_m > 0 exactly when j_m ≠ 0, so C = 0 means v = 0: λ is idle (ε = 0).
    let mut out = [[0.0; 2]; 2];
    for r in 0..2 {
        for col in 0..2 {
            let low_rank = if c_sum > 0.0 {
                v[r] * v[col] / c_sum
            } else {
                0.0
            };
            out[r][col] = -2.0 * k * (s[r][col] + low_rank);
        }
    }
    if out.iter().flatten().any(|x| !x.is_finite()) {
        return Err("non-finite Hessian");
    }
    Ok(out)
}
