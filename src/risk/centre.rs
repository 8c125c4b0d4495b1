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
//! The Hessian in d is **not provided**: λ* and z* move continuously with d (this
//! is an SOCP, not an LP), so `Σ π_m ∇²c_m` would be wrong; use finite differences
//! of the gradient if needed.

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
    /// Clarabel status name.
    pub status: String,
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
    Ok(UncertainCentreEstimate {
        value: sol.value,
        gradient,
        lambda: sol.x[lam],
        var: sol.x[eta],
        pi,
        status: sol.status,
        iterations: sol.iterations,
        solve_time: start.elapsed(),
    })
}
