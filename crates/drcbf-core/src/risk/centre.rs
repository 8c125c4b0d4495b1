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

mod hessian;

use std::time::Instant;

use super::checks::check_alpha;
use super::RiskError;
use crate::diffopt::{csc_from_triplets, Cone, ConicProgram, SolveOptions};
use hessian::{centre_hessian, HessianInput};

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
    check_centre_inputs(alpha, epsilon, radius_obs, d, samples)?;
    let n = samples.len();
    let k = 1.0 / (1.0 - alpha);
    let p = 1.0 / n as f64;
    let rho2 = radius_obs * radius_obs;
    let (prog, main0) = centre_program(k, p, rho2, epsilon, d, samples, norm)?;
    let sol = prog.solve(opts)?;
    let vars = SocpVars { n };
    let (eta, lam) = (SocpVars::ETA, SocpVars::LAM);
    let z = |m: usize, i: usize| vars.z(m, i);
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

/// The checks of [`uncertain_centre_ball_with_norm`]'s arguments, in order.
fn check_centre_inputs(
    alpha: f64,
    epsilon: f64,
    radius_obs: f64,
    d: [f64; 2],
    samples: &[[f64; 2]],
) -> Result<(), RiskError> {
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
    Ok(())
}

/// Where the SOCP's variables sit: `x = [η, λ, t_1..t_N, z_1..z_N]`, each
/// `z_m ∈ R²` (module docs).
#[derive(Clone, Copy)]
struct SocpVars {
    n: usize,
}

impl SocpVars {
    const ETA: usize = 0;
    const LAM: usize = 1;
    fn t(self, m: usize) -> usize {
        2 + m
    }
    fn z(self, m: usize, i: usize) -> usize {
        2 + self.n + 2 * m + i
    }
    fn count(self) -> usize {
        2 + 3 * self.n
    }
}

/// The SOCP of the module docs for the displacements `d − ξ_m`, and the index of
/// its first per-sample cone row (whose duals give the tail weights).
fn centre_program(
    k: f64,
    p: f64,
    rho2: f64,
    epsilon: f64,
    d: [f64; 2],
    samples: &[[f64; 2]],
    norm: GroundNorm,
) -> Result<(ConicProgram, usize), RiskError> {
    let n = samples.len();
    let vars = SocpVars { n };
    let (eta, lam) = (SocpVars::ETA, SocpVars::LAM);
    let t = |m: usize| vars.t(m);
    let z = |m: usize, i: usize| vars.z(m, i);
    let nvar = vars.count();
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
    Ok((prog, main0))
}
