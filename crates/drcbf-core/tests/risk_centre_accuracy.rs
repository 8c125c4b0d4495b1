//! The uncertain-centre ball (Clarabel SOCP) against a solver-free reference: its
//! value, gradient and Hessian in d, at the default and the tightest tolerances.
//! The reference minimises `λε + CVaR_α(ρ² − ‖e‖² + ((‖e‖ − λ/2K)₊)²)` over λ ≥ 0
//! by bisection (L2 ground norm; `risk::centre` module docs) to machine precision.

use drcbf_core::diffopt::SolveOptions;
use drcbf_core::risk::{uncertain_centre_ball_with_norm, GroundNorm};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

struct Case {
    alpha: f64,
    eps: f64,
    rho: f64,
    d: [f64; 2],
    xs: Vec<[f64; 2]>,
}

/// Tail weights μ (0, p or the remainder; Σ μ = 1/K) of the losses, largest first.
fn tail_weights(loss: &[f64], k: f64) -> Vec<f64> {
    let n = loss.len();
    let p = 1.0 / n as f64;
    let mut idx: Vec<usize> = (0..n).collect();
    idx.sort_by(|&a, &b| loss[b].total_cmp(&loss[a]));
    let mut mu = vec![0.0; n];
    let mut left = 1.0 / k;
    for &m in &idx {
        let w = left.min(p);
        if w <= 0.0 {
            break;
        }
        mu[m] = w;
        left -= w;
    }
    mu
}

/// `V(d) = min_{λ≥0} λε + CVaR_α(ρ² − ‖e‖² + ((‖e‖ − λ/2K)₊)²)` (L2 ground norm) by
/// bisection on the monotone `F'(λ) = ε − Σ μ (‖e‖ − λ/2K)₊`: value, gradient, λ*.
fn reference(c: &Case, d: [f64; 2]) -> (f64, [f64; 2], f64) {
    let k = 1.0 / (1.0 - c.alpha);
    let e: Vec<[f64; 2]> = c.xs.iter().map(|x| [d[0] - x[0], d[1] - x[1]]).collect();
    let r: Vec<f64> = e.iter().map(|v| v[0].hypot(v[1])).collect();
    let losses = |lam: f64| -> Vec<f64> {
        r.iter()
            .map(|&ri| {
                let t = (ri - lam / (2.0 * k)).max(0.0);
                c.rho * c.rho - ri * ri + t * t
            })
            .collect()
    };
    let slope = |lam: f64| -> f64 {
        let mu = tail_weights(&losses(lam), k);
        c.eps
            - mu.iter()
                .zip(&r)
                .map(|(m, ri)| m * (ri - lam / (2.0 * k)).max(0.0))
                .sum::<f64>()
    };
    let (mut lo, mut hi) = (
        0.0,
        2.0 * k * r.iter().fold(0.0_f64, |a, &b| a.max(b)) + 1.0,
    );
    let lam = if slope(0.0) >= 0.0 {
        0.0
    } else {
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if slope(mid) < 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    };
    let l = losses(lam);
    let mu = tail_weights(&l, k);
    let value = lam * c.eps + k * mu.iter().zip(&l).map(|(m, v)| m * v).sum::<f64>();
    let mut g = [0.0; 2];
    for m in 0..e.len() {
        // z = P_λ(2K e): 2K e inside the disc of radius λ, λ e/‖e‖ outside.
        let f = if 2.0 * k * r[m] <= lam {
            2.0 * k
        } else {
            lam / r[m]
        };
        g[0] -= mu[m] * f * e[m][0];
        g[1] -= mu[m] * f * e[m][1];
    }
    (value, g, lam)
}

fn fd_ref_hessian(c: &Case, h: f64) -> [[f64; 2]; 2] {
    let mut out = [[0.0; 2]; 2];
    for j in 0..2 {
        let (mut a, mut b) = (c.d, c.d);
        a[j] += h;
        b[j] -= h;
        let (ga, gb) = (reference(c, a).1, reference(c, b).1);
        for i in 0..2 {
            out[i][j] = (ga[i] - gb[i]) / (2.0 * h);
        }
    }
    out
}

/// Default tolerances (what the filter uses) or, with `tight`, the tightest ones
/// Clarabel reaches.
fn opts(tight: bool) -> SolveOptions {
    if tight {
        SolveOptions {
            tol_gap_abs: 1e-14,
            tol_gap_rel: 1e-14,
            tol_feas: 1e-14,
            max_iter: 400,
            iterative_refinement: true,
            ..SolveOptions::default()
        }
    } else {
        SolveOptions::default()
    }
}

/// Central differences of the solver's gradient with step h.
fn fd_solver_hessian(c: &Case, h: f64, o: &SolveOptions) -> [[f64; 2]; 2] {
    let mut out = [[0.0; 2]; 2];
    for j in 0..2 {
        let (mut a, mut b) = (c.d, c.d);
        a[j] += h;
        b[j] -= h;
        let g = |d| {
            uncertain_centre_ball_with_norm(c.alpha, c.eps, c.rho, d, &c.xs, GroundNorm::L2, o)
                .expect("solve")
                .gradient
        };
        let (ga, gb) = (g(a), g(b));
        for i in 0..2 {
            out[i][j] = (ga[i] - gb[i]) / (2.0 * h);
        }
    }
    out
}

fn max_abs(m: &[[f64; 2]; 2]) -> f64 {
    m.iter().flatten().fold(0.0, |a, v| a.max(v.abs()))
}
fn diff(a: &[[f64; 2]; 2], b: &[[f64; 2]; 2]) -> f64 {
    let mut e = 0.0_f64;
    for i in 0..2 {
        for j in 0..2 {
            e = e.max((a[i][j] - b[i][j]).abs());
        }
    }
    e
}

fn random_case(rng: &mut ChaCha8Rng) -> Case {
    let n = [5, 13, 25, 37][rng.random_range(0..4)];
    let alpha = [0.8, 0.9, 0.95][rng.random_range(0..3)];
    let eps = [0.005, 0.02, 0.05, 0.2][rng.random_range(0..4)];
    let rho = rng.random_range(0.3..1.2);
    let sd = [0.05, 0.3][rng.random_range(0..2)];
    let xs: Vec<[f64; 2]> = (0..n)
        .map(|_| [rng.random_range(-sd..sd), rng.random_range(-sd..sd)])
        .collect();
    let rel = [0.3, 0.95, 1.05, 2.5][rng.random_range(0..4)] * rng.random_range(0.9..1.1);
    let ang = rng.random_range(0.0..std::f64::consts::TAU);
    Case {
        alpha,
        eps,
        rho,
        d: [rel * rho * ang.cos(), rel * rho * ang.sin()],
        xs,
    }
}

/// Worst errors of one class of cases (λ* > 0 or λ* = 0), per tolerance setting.
#[derive(Default)]
struct Worst {
    cases: usize,
    value: [f64; 2],
    grad: [f64; 2],
    hess: [f64; 2],
    /// `fd(solver gradient)` at h = 1e-5, 1e-4, 1e-3 against the reference Hessian
    /// (printed only; a 1e-3 stencil may cross a piece boundary).
    fd_solver: [[f64; 3]; 2],
}

#[test]
fn the_socp_hessian_is_exact_and_its_gradient_is_good_to_the_solver_tolerance() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut w = [Worst::default(), Worst::default()];
    let (mut fd_self, mut boundary, mut degenerate) = (0.0_f64, 0, 0);
    for _ in 0..160 {
        let c = random_case(&mut rng);
        let (v, g, lam) = reference(&c, c.d);
        // The reference Hessian: central differences of the reference gradient
        // (error ~1e-9), confirmed by a second step (else a piece boundary is
        // within the stencil).
        let fd = fd_ref_hessian(&c, 1e-5);
        let fd2 = fd_ref_hessian(&c, 2e-5);
        let scale = max_abs(&fd).max(1.0);
        if diff(&fd, &fd2) > 1e-7 * scale {
            boundary += 1;
            continue;
        }
        fd_self = fd_self.max(diff(&fd, &fd2) / scale);
        let class = &mut w[usize::from(lam == 0.0)];
        let mut counted = false;
        for (ti, tight) in [false, true].into_iter().enumerate() {
            let o = opts(tight);
            let est = uncertain_centre_ball_with_norm(
                c.alpha,
                c.eps,
                c.rho,
                c.d,
                &c.xs,
                GroundNorm::L2,
                &o,
            )
            .expect("solve");
            let Some(h) = est.hessian else {
                degenerate += usize::from(ti == 0);
                break;
            };
            if !counted {
                class.cases += 1;
                counted = true;
            }
            let gscale = g[0].abs().max(g[1].abs()).max(1.0);
            let ge = (est.gradient[0] - g[0])
                .abs()
                .max((est.gradient[1] - g[1]).abs());
            class.value[ti] = class.value[ti].max((est.value - v).abs() / v.abs().max(1.0));
            class.grad[ti] = class.grad[ti].max(ge / gscale);
            class.hess[ti] = class.hess[ti].max(diff(&h, &fd) / scale);
            for (hi, &hs) in [1e-5, 1e-4, 1e-3].iter().enumerate() {
                let fs = fd_solver_hessian(&c, hs, &o);
                let e = diff(&fs, &fd) / scale;
                class.fd_solver[ti][hi] = class.fd_solver[ti][hi].max(e);
            }
        }
    }
    println!(
        "reference fd Hessian self-consistency (h vs 2h) {fd_self:.1e}; \
         {boundary} stencils on a piece boundary, {degenerate} degenerate points skipped"
    );
    for (name, c) in ["λ* > 0", "λ* = 0"].iter().zip(&w) {
        for (ti, tol) in ["default", "tightest"].iter().enumerate() {
            println!(
                "{name} ({} cases), {tol} tolerances: |value − ref| {:.1e}, \
                 |∇V − ref| {:.1e}, |∇²V − fd(ref)| {:.1e} | fd of the solver's ∇V \
                 vs fd(ref): h=1e-5 {:.1e}, h=1e-4 {:.1e}, h=1e-3 {:.1e}",
                c.cases,
                c.value[ti],
                c.grad[ti],
                c.hess[ti],
                c.fd_solver[ti][0],
                c.fd_solver[ti][1],
                c.fd_solver[ti][2]
            );
        }
    }
    assert!(
        w[0].cases >= 60 && w[1].cases >= 10,
        "too few cases checked"
    );
    for c in &w {
        // The Hessian is exact: it matches the reference to the reference's own
        // accuracy (measured 1.6e-8; the reference's h vs 2h agree to 4.7e-8), at
        // either tolerance. Planted by hand, each failed: v vᵀ/C dropped (1.0 off),
        // its sign flipped (2.0), the λ/‖a‖ of J dropped (1.2), λ* not re-solved
        // (9.8e-6).
        assert!(
            c.hess[0] <= 1e-7 && c.hess[1] <= 1e-7,
            "Hessian {:?}",
            c.hess
        );
        // The SOCP's value and gradient carry the interior-point error, which
        // tightening does not remove (Clarabel stalls at AlmostSolved): value
        // 2.6e-8 / 3.5e-8, gradient 8.6e-6 / 8.6e-6 (default / tightest; the
        // gradient is λ* u, and λ* is only fixed to ~√(value error)). Pinned at ~3×.
        assert!(
            c.value[0] <= 1e-7 && c.value[1] <= 1e-7,
            "value {:?}",
            c.value
        );
        assert!(
            c.grad[0] <= 3e-5 && c.grad[1] <= 3e-5,
            "gradient {:?}",
            c.grad
        );
    }
}
