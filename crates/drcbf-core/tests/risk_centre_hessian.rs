//! The Hessian in d of the uncertain-centre SOCP value (`UncertainCentreEstimate::
//! hessian`, by the reduced KKT system) against central finite differences of the
//! solver's own (envelope-theorem) gradient, over seeded random cases; and a check
//! that the old surrogate `−2 Σπ I` fails the same test once ε > 0.

use drcbf_core::diffopt::SolveOptions;
use drcbf_core::risk::{uncertain_centre_ball, uncertain_centre_ball_with_norm, GroundNorm};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Tolerance of |H − H_fd| ≤ REL ‖H_fd‖_max + ABS, entrywise.
///
/// The reference is a central difference of the solver's own gradient. Even at the
/// tightest tolerances Clarabel reaches (1e-14, iterative refinement) that gradient
/// is only good to ~1e-8 (worst seen 5e-8, measured against the exact ε = 0
/// gradient), so a step h carries a noise of ~5e-8/h = 5e-5 at h = 1e-3, plus a
/// truncation error h²/6 · |∂³V| ≈ 2e-7 |∂³V|. A smaller h is worse (noise), a
/// larger one crosses more piece boundaries (changes of the tail set or of a face of
/// the dual ball, where ∇²V jumps). Entries of H are O(1)–O(10): hence 1e-3
/// relative + 2e-4 absolute, about 4× the noise floor and still ≥ 100× below the
/// error of the old surrogate −2Σπ I when ε > 0 (printed per class).
const REL: f64 = 1e-3;
const ABS: f64 = 2e-4;
const H: f64 = 1e-3;

fn tight() -> SolveOptions {
    SolveOptions {
        tol_gap_abs: 1e-14,
        tol_gap_rel: 1e-14,
        tol_feas: 1e-14,
        max_iter: 400,
        iterative_refinement: true,
        ..SolveOptions::default()
    }
}

struct Case {
    alpha: f64,
    eps: f64,
    rho: f64,
    d: [f64; 2],
    xs: Vec<[f64; 2]>,
}

fn grad(c: &Case, d: [f64; 2], norm: GroundNorm) -> Option<[f64; 2]> {
    uncertain_centre_ball_with_norm(c.alpha, c.eps, c.rho, d, &c.xs, norm, &tight())
        .ok()
        .map(|e| e.gradient)
}

/// Central differences of the gradient with step h (column j = ∂g/∂d_j), symmetrised.
fn fd_hessian(c: &Case, norm: GroundNorm, h: f64) -> Option<[[f64; 2]; 2]> {
    let mut cols = [[0.0; 2]; 2];
    for j in 0..2 {
        let (mut a, mut b) = (c.d, c.d);
        a[j] += h;
        b[j] -= h;
        let (ga, gb) = (grad(c, a, norm)?, grad(c, b, norm)?);
        for i in 0..2 {
            cols[j][i] = (ga[i] - gb[i]) / (2.0 * h);
        }
    }
    let mut out = [[0.0; 2]; 2];
    for i in 0..2 {
        for j in 0..2 {
            out[i][j] = 0.5 * (cols[j][i] + cols[i][j]);
        }
    }
    Some(out)
}

/// A finite-difference Hessian confirmed by a second step size (see the caller).
fn reliable_fd(c: &Case, norm: GroundNorm) -> Option<[[f64; 2]; 2]> {
    let mid = fd_hessian(c, norm, H)?;
    if fd_hessian(c, norm, 2.0 * H).is_some_and(|wide| score(&mid, &wide) <= 0.25) {
        return Some(mid);
    }
    let fine = fd_hessian(c, norm, H / 2.0)?;
    (score(&fine, &mid) <= 0.25).then_some(fine)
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

/// Worst relative error is printed as |H − H_fd| / max(‖H_fd‖_max, 1).
/// Error normalised by the tolerance: ≤ 1 passes.
fn score(h: &[[f64; 2]; 2], fd: &[[f64; 2]; 2]) -> f64 {
    diff(h, fd) / (REL * max_abs(fd) + ABS)
}

fn random_case(rng: &mut ChaCha8Rng, n: usize, alpha: f64, eps: f64, ring: usize) -> Case {
    let rho = rng.random_range(0.5..1.2);
    let xs: Vec<[f64; 2]> = (0..n)
        .map(|_| [rng.random_range(-0.3..0.3), rng.random_range(-0.3..0.3)])
        .collect();
    // Distance of d from the nominal centre, relative to ρ: inside, at the rim,
    // just outside, far.
    let rel = [0.3, 0.95, 1.05, 2.5][ring] * rng.random_range(0.9..1.1);
    let ang = rng.random_range(0.0..std::f64::consts::TAU);
    Case {
        alpha,
        eps,
        rho,
        d: [rel * rho * ang.cos(), rel * rho * ang.sin()],
        xs,
    }
}

#[derive(Default)]
struct Stats {
    cases: usize,
    checked: usize,
    degenerate: usize,
    fd_unreliable: usize,
    /// Checked cases with λ* = 0 (V ≡ ρ², H = 0).
    zero: usize,
    worst_abs: f64,
    worst_rel: f64,
    worst_score: f64,
    /// Cases with ε > 0 where −2Σπ I fails the same test.
    surrogate_fails: usize,
    surrogate_worst: f64,
}

#[test]
fn hessian_matches_finite_differences_of_the_gradient() {
    let t0 = std::time::Instant::now();
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    // A trimmed grid (the full one, N up to 50 and α ∈ {0.8, 0.9, 0.95}, took
    // 150 s in a debug build and found the same worst errors).
    let ns = [5, 13, 25];
    let ns_short = [7, 13];
    let alphas = [0.8, 0.95];
    let epss = [0.0, 0.01, 0.05, 0.2];
    let norms = [GroundNorm::L2, GroundNorm::L1, GroundNorm::LInf];
    let mut total_checked = 0;
    let mut total_surrogate_fails = 0;
    for norm in norms {
        let mut norm_fails = 0;
        for &eps in &epss {
            for &alpha in &alphas {
                let mut st = Stats::default();
                let ns: &[usize] = if norm == GroundNorm::L2 {
                    &ns
                } else {
                    &ns_short
                };
                for &n in ns {
                    for ring in 0..4 {
                        let c = random_case(&mut rng, n, alpha, eps, ring);
                        st.cases += 1;
                        let est = uncertain_centre_ball_with_norm(
                            c.alpha,
                            c.eps,
                            c.rho,
                            c.d,
                            &c.xs,
                            norm,
                            &tight(),
                        )
                        .expect("solve");
                        let Some(hess) = est.hessian else {
                            assert!(est.hessian_degenerate.is_some());
                            st.degenerate += 1;
                            continue;
                        };
                        assert!(est.hessian_degenerate.is_none());
                        assert!((hess[0][1] - hess[1][0]).abs() < 1e-12, "asymmetric");
                        // A piece boundary within the stencil, or one inaccurate
                        // solve among its four, makes a difference meaningless; that
                        // shows as two step sizes disagreeing. Take the first pair of
                        // (h, 2h), (h/2, h) that agrees, and its smaller step. (The
                        // criterion does not look at the Hessian under test.)
                        let Some(fd) = reliable_fd(&c, norm) else {
                            st.fd_unreliable += 1;
                            continue;
                        };
                        st.checked += 1;
                        let e = diff(&hess, &fd);
                        st.worst_abs = st.worst_abs.max(e);
                        st.worst_rel = st.worst_rel.max(e / max_abs(&fd).max(1.0));
                        if max_abs(&hess) == 0.0 {
                            st.zero += 1;
                        }
                        let sc = score(&hess, &fd);
                        st.worst_score = st.worst_score.max(sc);
                        assert!(
                            sc <= 1.0,
                            "{norm:?} α={alpha} ε={eps} N={n} ring={ring} d={:?}: \
                             hessian {hess:?} vs fd {fd:?}",
                            c.d
                        );
                        let s: f64 = est.pi.iter().sum();
                        let old = [[-2.0 * s, 0.0], [0.0, -2.0 * s]];
                        let old_score = score(&old, &fd);
                        if eps > 0.0 && old_score > 1.0 {
                            st.surrogate_fails += 1;
                            st.surrogate_worst = st.surrogate_worst.max(diff(&old, &fd));
                        }
                        if eps == 0.0 {
                            // At ε = 0 the tail samples are inside the ball:
                            // the old surrogate is exact.
                            assert!(diff(&old, &hess) < 1e-6, "ε = 0: {hess:?} vs {old:?}");
                        }
                    }
                }
                println!(
                    "{:<4} ε={:<4} α={:<4}: {:>2} cases, {:>2} checked, {} degenerate, \
                     {} fd-unreliable, {} with λ*=0 | worst |H−fd| {:.2e}, rel {:.2e}, score {:.3} \
                     | −2Σπ I fails {}/{} (worst |err| {:.2e})",
                    format!("{norm:?}"),
                    eps,
                    alpha,
                    st.cases,
                    st.checked,
                    st.degenerate,
                    st.fd_unreliable,
                    st.zero,
                    st.worst_abs,
                    st.worst_rel,
                    st.worst_score,
                    st.surrogate_fails,
                    st.checked,
                    st.surrogate_worst
                );
                // Most random cases must actually be checked. Clarabel's gradient
                // is occasionally off by ~1e-5 at one stencil point (most often at
                // ε = 0, where the optimal λ is not unique, and at α = 0.95), and a
                // few stencils straddle a piece boundary; those are skipped.
                let need = 6;
                assert!(
                    st.checked * 10 >= st.cases * need,
                    "too few checked cases: {}/{}",
                    st.checked,
                    st.cases
                );
                total_checked += st.checked;
                if eps >= 0.05 && norm == GroundNorm::L2 {
                    // With a real ball the surrogate is wrong in most cases. (For
                    // the L1 ground norm the box projection often has J = I, v = 0
                    // for every tail sample and then ∇²V = −2 I is exact.)
                    assert!(
                        st.surrogate_fails * 2 >= st.checked,
                        "{norm:?} ε={eps} α={alpha}: −2Σπ I failed only {}/{}",
                        st.surrogate_fails,
                        st.checked
                    );
                }
                total_surrogate_fails += st.surrogate_fails;
                norm_fails += st.surrogate_fails;
            }
        }
        assert!(norm_fails > 0, "{norm:?}: −2Σπ I never failed");
    }
    assert!(total_surrogate_fails > 0);
    println!(
        "{total_checked} cases checked, −2Σπ I failed {total_surrogate_fails}; {:.2?}",
        t0.elapsed()
    );
}

#[test]
fn single_sample_closed_form() {
    // N = 1: V = ρ² − (‖e‖ − Kε)², so ∇²V = −2 uuᵀ − 2 (r − Kε)/r (I − uuᵀ).
    let (alpha, eps, rho) = (0.9, 0.02, 1.0);
    let k = 1.0 / (1.0 - alpha);
    let xi: [f64; 2] = [0.1, -0.05];
    let d: [f64; 2] = [0.8, 0.6];
    let e = [d[0] - xi[0], d[1] - xi[1]];
    let r = e[0].hypot(e[1]);
    let u = [e[0] / r, e[1] / r];
    let f = (r - k * eps) / r;
    let est = uncertain_centre_ball(alpha, eps, rho, d, &[xi]).unwrap();
    let h = est.hessian.expect("non-degenerate");
    for i in 0..2 {
        for j in 0..2 {
            let id = if i == j { 1.0 } else { 0.0 };
            let want = -2.0 * u[i] * u[j] - 2.0 * f * (id - u[i] * u[j]);
            assert!(
                (h[i][j] - want).abs() < 1e-7,
                "({i},{j}): {} vs {want}",
                h[i][j]
            );
        }
    }
    assert!((est.value - (rho * rho - (r - k * eps).powi(2))).abs() < 1e-8);
}

#[test]
fn integer_tail_count_is_not_degenerate() {
    // (1 − α) N = 1: η is not unique, the Hessian still is.
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let xs: Vec<[f64; 2]> = (0..10)
        .map(|_| [rng.random_range(-0.3..0.3), rng.random_range(-0.3..0.3)])
        .collect();
    let c = Case {
        alpha: 0.9,
        eps: 0.05,
        rho: 1.0,
        d: [1.1, 0.6],
        xs,
    };
    let est = uncertain_centre_ball_with_norm(
        c.alpha,
        c.eps,
        c.rho,
        c.d,
        &c.xs,
        GroundNorm::L2,
        &tight(),
    )
    .unwrap();
    let h = est.hessian.expect("non-degenerate");
    let fd = fd_hessian(&c, GroundNorm::L2, H).unwrap();
    assert!(score(&h, &fd) <= 1.0, "{h:?} vs {fd:?}");
}

#[test]
fn degenerate_points_are_reported() {
    // Two distinct samples tied at the VaR: V has a kink in d_y.
    let xs = [[0.2, 0.1], [0.2, -0.1], [-0.2, 0.0]];
    for eps in [0.0, 0.05] {
        let est = uncertain_centre_ball(0.5, eps, 1.0, [1.0, 0.0], &xs).unwrap();
        assert!(est.hessian.is_none(), "ε={eps}: {:?}", est.hessian);
        let why = est.hessian_degenerate.expect("a reason");
        assert!(why.contains("tied"), "{why}");
        // The value and gradient are still there.
        assert!(est.value.is_finite() && est.gradient.iter().all(|g| g.is_finite()));
    }
    // Duplicated samples tie for every d and act as one: not degenerate.
    let dup = [[0.2, 0.1], [0.2, 0.1], [-0.2, 0.0]];
    let est = uncertain_centre_ball(0.5, 0.05, 1.0, [1.0, 0.0], &dup).unwrap();
    assert!(est.hessian.is_some(), "{:?}", est.hessian_degenerate);
}

#[test]
fn huge_radius_gives_zero_hessian() {
    // ε large: λ* = 0, the worst case puts the centre on the robot, V ≡ ρ².
    let xs = [[0.1, 0.0], [-0.1, 0.05], [0.0, -0.2], [0.05, 0.1]];
    let est = uncertain_centre_ball(0.9, 50.0, 1.0, [1.5, 0.3], &xs).unwrap();
    assert!((est.value - 1.0).abs() < 1e-6, "{}", est.value);
    let h = est.hessian.expect("non-degenerate");
    assert!(h.iter().flatten().all(|v| v.abs() < 1e-12), "{h:?}");
}
