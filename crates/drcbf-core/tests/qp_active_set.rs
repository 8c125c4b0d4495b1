//! The filters' exact active-set QP solver against Clarabel (tight tolerances) on
//! random strictly convex QPs shaped like the filter's: a few variables, box rows,
//! barrier rows, repeated and empty rows, feasible and infeasible layouts.

use clarabel::algebra::CscMatrix;
use clarabel::solver::SolverStatus;
use drcbf_core::diffopt::{csc_from_triplets, Cone, ConicProgram, DiffOptError, SolveOptions};
use drcbf_core::filter::active_set::{ActiveSetOutcome, ActiveSetQp};
use drcbf_core::filter::{DenseQp, QpOutcome, QpSolver};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

struct Case {
    n: usize,
    m: usize,
    d: Vec<f64>,
    q: Vec<f64>,
    /// Column-major m × n.
    a: Vec<f64>,
    b: Vec<f64>,
}

fn random_case(rng: &mut ChaCha8Rng) -> Case {
    let n = rng.random_range(1..=5);
    let extra = rng.random_range(0..=6);
    let m = 2 * n + extra;
    let d: Vec<f64> = (0..n)
        .map(|_| 10f64.powf(rng.random_range(-1.0..2.0)))
        .collect();
    let q: Vec<f64> = (0..n).map(|_| rng.random_range(-20.0..20.0)).collect();
    let mut a = vec![0.0; m * n];
    let mut b = vec![0.0; m];
    // Box rows −u_lo ≤ ... like the filter's input box.
    for j in 0..n {
        let hi = rng.random_range(0.5..5.0);
        let lo = -rng.random_range(0.5..5.0);
        a[j * m + 2 * j] = 1.0;
        b[2 * j] = hi;
        a[j * m + 2 * j + 1] = -1.0;
        b[2 * j + 1] = -lo;
    }
    for i in 2 * n..m {
        match rng.random_range(0..10) {
            // An empty row 0 ≤ b (sometimes violated).
            0 => b[i] = rng.random_range(-0.2..1.0),
            // A copy of the previous row (degenerate vertices).
            1 if i > 2 * n => {
                for j in 0..n {
                    a[j * m + i] = 2.0 * a[j * m + i - 1];
                }
                b[i] = 2.0 * b[i - 1];
            }
            _ => {
                let scale = 10f64.powf(rng.random_range(-1.0..2.0));
                for j in 0..n {
                    a[j * m + i] = scale * rng.random_range(-1.0..1.0);
                }
                b[i] = scale * rng.random_range(-3.0..3.0);
            }
        }
    }
    Case { n, m, d, q, a, b }
}

/// Clarabel with tight tolerances: `Some((z, y))`, or `None` when infeasible.
fn reference(c: &Case) -> Option<(Vec<f64>, Vec<f64>)> {
    let p = CscMatrix::new(
        c.n,
        c.n,
        (0..=c.n).collect(),
        (0..c.n).collect(),
        c.d.clone(),
    );
    let trip: Vec<(usize, usize, f64)> = (0..c.n)
        .flat_map(|j| (0..c.m).map(move |i| (i, j)))
        .map(|(i, j)| (i, j, c.a[j * c.m + i]))
        .collect();
    let a = csc_from_triplets(c.m, c.n, &trip);
    let prog = ConicProgram::new(
        Some(p),
        c.q.clone(),
        a,
        c.b.clone(),
        vec![Cone::Nonnegative(c.m)],
    )
    .expect("well-formed program");
    match prog.solve(&SolveOptions::default()) {
        Ok(sol) => Some((sol.x, sol.y)),
        Err(DiffOptError::Solver {
            status:
                SolverStatus::PrimalInfeasible
                | SolverStatus::AlmostPrimalInfeasible
                | SolverStatus::DualInfeasible
                | SolverStatus::AlmostDualInfeasible,
            ..
        }) => None,
        Err(e) => panic!("reference failed: {e}"),
    }
}

#[test]
fn agrees_with_clarabel_on_random_qps() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let cases = 3000;
    let (mut solved, mut infeasible, mut unanswered) = (0, 0, 0);
    for k in 0..cases {
        let c = random_case(&mut rng);
        let mut qp = ActiveSetQp::new(c.n, c.m);
        let got = qp.solve(&c.d, &c.q, &c.a, &c.b);
        let want = reference(&c);
        match (got, want) {
            (Some(ActiveSetOutcome::Solved { z, y }), Some((zr, yr))) => {
                solved += 1;
                let zs = zr.iter().fold(1.0f64, |s, v| s.max(v.abs()));
                for j in 0..c.n {
                    assert!(
                        (z[j] - zr[j]).abs() <= 1e-6 * zs,
                        "case {k}: z {z:?} vs Clarabel {zr:?}"
                    );
                }
                // Multipliers are unique only at non-degenerate points: compare the
                // dual objective term Aᵀy instead, which is unique (= −(Dz + q)).
                for j in 0..c.n {
                    let aty: f64 = (0..c.m).map(|i| c.a[j * c.m + i] * y[i]).sum();
                    let atyr: f64 = (0..c.m).map(|i| c.a[j * c.m + i] * yr[i]).sum();
                    let s = 1.0 + aty.abs().max(atyr.abs());
                    assert!(
                        (aty - atyr).abs() <= 1e-5 * s,
                        "case {k}: Aᵀy {aty} vs {atyr}"
                    );
                }
            }
            (Some(ActiveSetOutcome::Infeasible), None) => infeasible += 1,
            (None, _) => unanswered += 1,
            (got, want) => panic!("case {k}: active set {got:?}, Clarabel {want:?}"),
        }
    }
    eprintln!("solved {solved}, infeasible {infeasible}, unanswered {unanswered}");
    // Both kinds of answer occur, and the method leaves (almost) nothing to Clarabel.
    assert!(solved > cases / 3, "solved {solved}");
    assert!(infeasible > 50, "infeasible {infeasible}");
    assert!(
        unanswered * 200 <= cases,
        "unanswered {unanswered} of {cases}"
    );
}

#[test]
fn dense_qp_answers_with_the_active_set_and_agrees_with_clarabel() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for _ in 0..300 {
        let c = random_case(&mut rng);
        let mut fast = DenseQp::new(c.n, c.m, true).with_solver(QpSolver::ActiveSet);
        let mut slow = DenseQp::new(c.n, c.m, true).with_solver(QpSolver::Clarabel);
        for qp in [&mut fast, &mut slow] {
            for j in 0..c.n {
                qp.set_p_diag(j, c.d[j]);
                for i in 0..c.m {
                    qp.set_a(i, j, c.a[j * c.m + i]);
                }
            }
            qp.q_mut().copy_from_slice(&c.q);
            for i in 0..c.m {
                qp.set_b(i, c.b[i]);
            }
        }
        let (f, s) = (fast.solve(), slow.solve());
        assert_eq!(slow.stats().solver, QpSolver::Clarabel);
        match (&f, &s) {
            (QpOutcome::Solved { z, .. }, QpOutcome::Solved { z: zs, .. }) => {
                let scale = zs.iter().fold(1.0f64, |a, v| a.max(v.abs()));
                for j in 0..c.n {
                    // DenseQp's Clarabel runs at its default 1e-8 tolerances.
                    assert!((z[j] - zs[j]).abs() <= 1e-4 * scale, "{z:?} vs {zs:?}");
                }
            }
            (QpOutcome::Infeasible, QpOutcome::Infeasible) => {}
            other => panic!("{other:?}"),
        }
        if fast.handed_over() == 0 {
            assert_eq!(fast.stats().solver, QpSolver::ActiveSet);
        }
    }
}

#[test]
fn a_singular_p_goes_to_clarabel() {
    // min z₀ s.t. −1 ≤ z₀ ≤ 1 with P = 0: an LP, outside the active-set method.
    let mut qp = DenseQp::new(1, 2, true).with_solver(QpSolver::ActiveSet);
    qp.q_mut()[0] = 1.0;
    qp.set_a(0, 0, 1.0);
    qp.set_b(0, 1.0);
    qp.set_a(1, 0, -1.0);
    qp.set_b(1, 1.0);
    match qp.solve() {
        QpOutcome::Solved { z, .. } => assert!((z[0] + 1.0).abs() < 1e-6, "{z:?}"),
        other => panic!("{other:?}"),
    }
    assert_eq!(qp.stats().solver, QpSolver::Clarabel);
    assert_eq!(qp.handed_over(), 0, "not handed over: never tried");
}
