//! The Hessian in d of the uncertain-centre ball (module docs of `centre`,
//! "Hessian in d"): the KKT system reduced by hand at a solved SOCP.

use super::GroundNorm;

/// What [`centre_hessian`] needs from a solved SOCP.
pub(super) struct HessianInput<'a> {
    pub(super) k: f64,
    pub(super) p: f64,
    pub(super) epsilon: f64,
    /// λ* from the solver (polished here).
    pub(super) lambda: f64,
    /// μ_m = y_{m,0} + y_{m,1} from the solver (rounded to 0, p or the remainder).
    pub(super) mu: &'a [f64],
    pub(super) d: [f64; 2],
    pub(super) samples: &'a [[f64; 2]],
    pub(super) norm: GroundNorm,
}

/// The projection `z = P_λ(a)` onto `{‖z‖_* ≤ λ}` with `J = ∂z/∂a`, `j = ∂z/∂λ`,
/// `c = −2K ∂τ/∂λ` and `2K τ = ‖a − z‖` (ground norm), see the `centre` module
/// docs.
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

/// `∇²_d V` at a solved SOCP (`centre` module docs, "Hessian in d"), or why it is
/// not defined.
///
/// The solver's μ and λ are only used to identify the pieces (tail set, VaR sample,
/// face of each projection); their values are then recomputed exactly — μ rounded
/// to `0`, `p` or the remainder `1/K − Σ_tail p`, λ by Newton on the piecewise-linear
/// stationarity `Σ μ_m τ_m(λ) = ε` — so the Hessian does not inherit the ~1e-7
/// error of the interior-point λ.
#[allow(clippy::needless_range_loop)] // index pairs of 2×2 matrices
pub(super) fn centre_hessian(h: &HessianInput<'_>) -> Result<[[f64; 2]; 2], &'static str> {
    let (k, p, n) = (h.k, h.p, h.samples.len());
    let e: Vec<[f64; 2]> = h
        .samples
        .iter()
        .map(|xi| [h.d[0] - xi[0], h.d[1] - xi[1]])
        .collect();
    let a_of = |m: usize| [2.0 * k * e[m][0], 2.0 * k * e[m][1]];
    if h.epsilon > 0.0 && lambda_star_is_zero(h, &e, k, p)? {
        // λ* = 0 with a positive bound multiplier nearby: z ≡ 0 and V ≡ ρ².
        return Ok([[0.0; 2]; 2]);
    }
    // μ is locally constant: round it, allowing one fractional ("VaR") sample, or
    // several with the same ξ (they act as one).
    let mu = rounded_tail_weights(h, k, p)?;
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

/// Whether λ* = 0 (for ε > 0), decided from the data; `Err` at the threshold.
fn lambda_star_is_zero(
    h: &HessianInput<'_>,
    e: &[[f64; 2]],
    k: f64,
    p: f64,
) -> Result<bool, &'static str> {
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
        return Ok(true);
    }
    if h.epsilon >= phi0 - band {
        return Err("ε is at the threshold where λ* reaches 0");
    }
    Ok(false)
}

/// The tail weights μ rounded to `0`, `p` or the shared remainder of the VaR
/// sample(s); `Err` where they are not locally constant.
fn rounded_tail_weights(h: &HessianInput<'_>, k: f64, p: f64) -> Result<Vec<f64>, &'static str> {
    let n = h.samples.len();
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
    Ok(mu)
}
