//! The uncertain-obstacle-centre SOCP against an independent check: the value as a
//! 1-D convex minimisation over λ (η eliminated as an empirical CVaR, the inner
//! minimum over the dual-norm ball solved in closed form), by golden section; its
//! gradient in d against central finite differences of that independent value.

use drcbf_core::diffopt::SolveOptions;
use drcbf_core::risk::{
    uncertain_centre_ball, uncertain_centre_ball_with_norm, GroundNorm, RiskError,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Empirical CVaR (uniform weights), by sorting.
fn cvar(vals: &[f64], alpha: f64) -> f64 {
    let mut v = vals.to_vec();
    v.sort_by(|a, b| b.total_cmp(a));
    let mut rem = (1.0 - alpha) * v.len() as f64;
    let mut acc = 0.0;
    let k = rem;
    for x in v {
        let take = rem.min(1.0);
        if take <= 0.0 {
            break;
        }
        acc += take * x;
        rem -= take;
    }
    acc / k
}

/// min over the dual-norm ball of radius λ of ‖z‖²/(4K) − zᵀe.
fn inner(e: [f64; 2], lam: f64, k: f64, norm: GroundNorm) -> f64 {
    let target = [2.0 * k * e[0], 2.0 * k * e[1]];
    // The minimiser is the projection of 2Ke onto the dual ball.
    let z = match norm {
        GroundNorm::L2 => {
            let r = target[0].hypot(target[1]);
            if r <= lam {
                target
            } else {
                [target[0] * lam / r, target[1] * lam / r]
            }
        }
        GroundNorm::L1 => [target[0].clamp(-lam, lam), target[1].clamp(-lam, lam)],
        GroundNorm::LInf => {
            // Projection onto the ℓ1 ball: soft-threshold by θ.
            let (a0, a1) = (target[0].abs(), target[1].abs());
            if a0 + a1 <= lam {
                target
            } else {
                let (hi, lo) = if a0 >= a1 { (a0, a1) } else { (a1, a0) };
                let mut theta = (hi + lo - lam) / 2.0;
                if lo - theta <= 0.0 {
                    theta = hi - lam;
                }
                let st = |t: f64| t.signum() * (t.abs() - theta).max(0.0);
                [st(target[0]), st(target[1])]
            }
        }
    };
    (z[0] * z[0] + z[1] * z[1]) / (4.0 * k) - z[0] * e[0] - z[1] * e[1]
}

fn brute(alpha: f64, eps: f64, rho: f64, d: [f64; 2], xs: &[[f64; 2]], norm: GroundNorm) -> f64 {
    let k = 1.0 / (1.0 - alpha);
    let f = |lam: f64| {
        let a: Vec<f64> = xs
            .iter()
            .map(|x| rho * rho + inner([d[0] - x[0], d[1] - x[1]], lam, k, norm) / k)
            .collect();
        lam * eps + cvar(&a, alpha)
    };
    let emax = xs
        .iter()
        .map(|x| (d[0] - x[0]).abs() + (d[1] - x[1]).abs())
        .fold(0.0, f64::max);
    let (mut a, mut b) = (0.0, 2.0 * k * emax + 1.0);
    let g = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..200 {
        let (x1, x2) = (b - g * (b - a), a + g * (b - a));
        if f(x1) <= f(x2) {
            b = x2;
        } else {
            a = x1;
        }
    }
    f(0.5 * (a + b)).min(f(0.0))
}

fn random_problem(rng: &mut ChaCha8Rng, n: usize) -> (f64, f64, f64, [f64; 2], Vec<[f64; 2]>) {
    let alpha = [0.9, 0.95, 0.8, 0.5][rng.random_range(0..4)];
    let eps = rng.random_range(0.0..0.2);
    let rho = rng.random_range(0.3..1.5);
    let d = [rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0)];
    let xs = (0..n)
        .map(|_| [rng.random_range(-0.3..0.3), rng.random_range(-0.3..0.3)])
        .collect();
    (alpha, eps, rho, d, xs)
}

#[test]
fn socp_matches_independent_minimisation() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let opts = SolveOptions::default();
    for i in 0..60 {
        let n = [1, 3, 10, 25][i % 4];
        let (alpha, eps, rho, d, xs) = random_problem(&mut rng, n);
        for norm in [GroundNorm::L2, GroundNorm::L1, GroundNorm::LInf] {
            let est =
                uncertain_centre_ball_with_norm(alpha, eps, rho, d, &xs, norm, &opts).unwrap();
            let reference = brute(alpha, eps, rho, d, &xs, norm);
            assert!(
                (est.value - reference).abs() < 1e-7 * (1.0 + reference.abs()),
                "case {i} {norm:?}: socp {} vs brute {}",
                est.value,
                reference
            );
            let s: f64 = est.pi.iter().sum();
            assert!((s - 1.0).abs() < 1e-6, "tail weights sum {s}");
        }
    }
}

#[test]
fn gradient_in_d_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let opts = SolveOptions::default();
    let h = 1e-5;
    for i in 0..40 {
        let n = [2, 5, 10, 20][i % 4];
        let (alpha, eps, rho, d, xs) = random_problem(&mut rng, n);
        for norm in [GroundNorm::L2, GroundNorm::L1, GroundNorm::LInf] {
            let est =
                uncertain_centre_ball_with_norm(alpha, eps, rho, d, &xs, norm, &opts).unwrap();
            for j in 0..2 {
                let (mut a, mut b) = (d, d);
                a[j] += h;
                b[j] -= h;
                let fd = (brute(alpha, eps, rho, a, &xs, norm)
                    - brute(alpha, eps, rho, b, &xs, norm))
                    / (2.0 * h);
                assert!(
                    (fd - est.gradient[j]).abs() < 1e-5 * (1.0 + fd.abs()),
                    "case {i} {norm:?} ∂/∂d_{j}: fd {fd} vs {}",
                    est.gradient[j]
                );
            }
        }
    }
}

#[test]
fn zero_radius_is_the_empirical_cvar_and_large_radius_is_worse() {
    let xs = [[0.1, 0.0], [-0.1, 0.05], [0.0, -0.2], [0.05, 0.1]];
    let (alpha, rho, d) = (0.5, 1.0, [1.2, 0.3]);
    let e0 = uncertain_centre_ball(alpha, 0.0, rho, d, &xs).unwrap();
    let vals: Vec<f64> = xs
        .iter()
        .map(|x| rho * rho - ((d[0] - x[0]).powi(2) + (d[1] - x[1]).powi(2)))
        .collect();
    assert!((e0.value - cvar(&vals, alpha)).abs() < 1e-7);
    let e1 = uncertain_centre_ball(alpha, 0.1, rho, d, &xs).unwrap();
    assert!(e1.value > e0.value);
}

#[test]
fn centre_errors() {
    let xs = [[0.0, 0.0]];
    assert!(matches!(
        uncertain_centre_ball(1.0, 0.1, 1.0, [1.0, 0.0], &xs),
        Err(RiskError::InvalidParameter { name: "alpha", .. })
    ));
    assert!(matches!(
        uncertain_centre_ball(0.9, -0.1, 1.0, [1.0, 0.0], &xs),
        Err(RiskError::InvalidParameter {
            name: "epsilon",
            ..
        })
    ));
    assert!(matches!(
        uncertain_centre_ball(0.9, 0.1, 1.0, [1.0, 0.0], &[]),
        Err(RiskError::Empty)
    ));
    assert!(matches!(
        uncertain_centre_ball(0.9, 0.1, 1.0, [f64::NAN, 0.0], &xs),
        Err(RiskError::NonFinite {
            name: "d",
            index: 0,
            ..
        })
    ));
    assert!(matches!(
        uncertain_centre_ball(
            0.9,
            0.1,
            1.0,
            [0.0, 0.0],
            &[[0.0, 0.0], [f64::INFINITY, 0.0]]
        ),
        Err(RiskError::NonFinite {
            name: "samples",
            index: 1,
            ..
        })
    ));
}
