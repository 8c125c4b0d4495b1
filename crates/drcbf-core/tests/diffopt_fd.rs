//! The differentiable conic layer against central finite differences, at random
//! non-degenerate LPs and QPs built with a known optimum (x0, y0) and strict
//! complementarity, and at random SOCPs for the value gradient.

use drcbf_core::diffopt::{
    csc_from_triplets, Cone, ConicProgram, DiffOptError, Perturbation, SolveOptions,
};
use nalgebra::DMatrix;
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

struct Dense {
    p: DMatrix<f64>,
    q: Vec<f64>,
    a: DMatrix<f64>,
    b: Vec<f64>,
    cones: Vec<Cone>,
    /// The planted active rows have smallest singular value > 0.3: far from a
    /// degenerate vertex, so finite differences converge at moderate steps.
    well_conditioned: bool,
}

impl Dense {
    fn program(&self) -> ConicProgram {
        let n = self.q.len();
        let mut pt = Vec::new();
        for j in 0..n {
            for i in 0..=j {
                if self.p[(i, j)] != 0.0 || i == j {
                    pt.push((i, j, self.p[(i, j)]));
                }
            }
        }
        let p = if self.p.iter().all(|v| *v == 0.0) {
            None
        } else {
            Some(csc_from_triplets(n, n, &pt))
        };
        let mut at = Vec::new();
        for i in 0..self.a.nrows() {
            for j in 0..n {
                at.push((i, j, self.a[(i, j)]));
            }
        }
        let a = csc_from_triplets(self.a.nrows(), n, &at);
        ConicProgram::new(p, self.q.clone(), a, self.b.clone(), self.cones.clone()).unwrap()
    }
    fn solve(&self) -> drcbf_core::diffopt::ConicSolution {
        self.program().solve(&SolveOptions::default()).unwrap()
    }
}

/// A random LP (`qp = false`) or QP with one equality row and a planted optimum.
fn planted(seed: u64, qp: bool) -> Dense {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = rng.random_range(2..5usize);
    let n_eq = 1;
    // LP: n − 1 active inequalities plus the equality make a vertex; QP: fewer.
    let n_act = if qp { rng.random_range(0..n) } else { n - n_eq };
    let n_inact = rng.random_range(1..4usize);
    let m = n_eq + n_act + n_inact;
    let a = DMatrix::from_fn(m, n, |_, _| rng.random_range(-1.0..1.0));
    let p = if qp {
        let mm = DMatrix::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0));
        mm.transpose() * mm + DMatrix::identity(n, n) * 0.5
    } else {
        DMatrix::zeros(n, n)
    };
    let x0: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mut y0 = vec![0.0; m];
    let mut s0 = vec![0.0; m];
    y0[0] = rng.random_range(-1.0..1.0);
    for y in y0.iter_mut().skip(n_eq).take(n_act) {
        *y = rng.random_range(0.5..2.0);
    }
    for s in s0.iter_mut().skip(n_eq + n_act) {
        *s = rng.random_range(0.5..2.0);
    }
    let x = nalgebra::DVector::from_vec(x0);
    let ax = &a * &x;
    let b: Vec<f64> = (0..m).map(|i| ax[i] + s0[i]).collect();
    let y = nalgebra::DVector::from_vec(y0);
    let qv = -(&p * &x) - a.transpose() * &y;
    let active = a.rows(0, n_eq + n_act).into_owned();
    let well_conditioned = active.singular_values().min() > 0.3;
    Dense {
        p,
        q: qv.iter().copied().collect(),
        a,
        b,
        cones: vec![Cone::Zero(n_eq), Cone::Nonnegative(n_act + n_inact)],
        well_conditioned,
    }
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

/// Richardson-extrapolated central difference of a scalar function at 0.
fn richardson(f: impl Fn(f64) -> f64, h: f64) -> f64 {
    let central = |h: f64| (f(h) - f(-h)) / (2.0 * h);
    (4.0 * central(h / 2.0) - central(h)) / 3.0
}

fn check_value_gradient(d: &Dense, h: f64, tol: f64) -> Result<(), TestCaseError> {
    let prog = d.program();
    let sol = prog.solve(&SolveOptions::default()).unwrap();
    let g = prog.value_gradient(&sol);
    let n = d.q.len();
    let m = d.b.len();
    for j in 0..n {
        let fd = richardson(
            |t| {
                let mut e = d.clone_data();
                e.q[j] += t;
                e.solve().value
            },
            h,
        );
        prop_assert!(
            close(fd, g.dq[j], tol),
            "dV/dq_{}: fd {} vs {}",
            j,
            fd,
            g.dq[j]
        );
    }
    for i in 0..m {
        let fd = richardson(
            |t| {
                let mut e = d.clone_data();
                e.b[i] += t;
                e.solve().value
            },
            h,
        );
        prop_assert!(
            close(fd, g.db[i], tol),
            "dV/db_{}: fd {} vs {}",
            i,
            fd,
            g.db[i]
        );
    }
    // A: every entry (the matrix is stored dense, column-major, like nzval).
    for j in 0..n {
        for i in 0..m {
            let fd = richardson(
                |t| {
                    let mut e = d.clone_data();
                    e.a[(i, j)] += t;
                    e.solve().value
                },
                h,
            );
            let k = j * m + i;
            prop_assert!(
                close(fd, g.da[k], tol),
                "dV/dA_{}{}: fd {} vs {}",
                i,
                j,
                fd,
                g.da[k]
            );
        }
    }
    // P: every stored upper-triangular entry (a symmetric perturbation).
    if d.p.iter().any(|v| *v != 0.0) {
        let stored = prog.p.clone();
        let mut k = 0;
        for col in 0..n {
            for idx in stored.colptr[col]..stored.colptr[col + 1] {
                let row = stored.rowval[idx];
                let fd = richardson(
                    |t| {
                        let mut e = d.clone_data();
                        e.p[(row, col)] += t;
                        if row != col {
                            e.p[(col, row)] += t;
                        }
                        e.solve().value
                    },
                    h,
                );
                prop_assert!(
                    close(fd, g.dp[k], tol),
                    "dV/dP_{}{}: fd {} vs {}",
                    row,
                    col,
                    fd,
                    g.dp[k]
                );
                k += 1;
            }
        }
    }
    Ok(())
}

impl Dense {
    fn clone_data(&self) -> Dense {
        Dense {
            p: self.p.clone(),
            q: self.q.clone(),
            a: self.a.clone(),
            b: self.b.clone(),
            cones: self.cones.clone(),
            well_conditioned: self.well_conditioned,
        }
    }
}

fn check_jacobian(d: &Dense, seed: u64, h: f64) -> Result<(), TestCaseError> {
    let prog = d.program();
    let sol = prog.solve(&SolveOptions::default()).unwrap();
    let jac = prog.solution_jacobian(&sol).unwrap();
    let n = d.q.len();
    let m = d.b.len();
    for j in 0..n {
        let (mut a, mut b) = (d.q.clone(), d.q.clone());
        a[j] += h;
        b[j] -= h;
        let (xa, xb) = (
            Dense {
                q: a,
                ..d.clone_data()
            }
            .solve()
            .x,
            Dense {
                q: b,
                ..d.clone_data()
            }
            .solve()
            .x,
        );
        for i in 0..n {
            let fd = (xa[i] - xb[i]) / (2.0 * h);
            prop_assert!(
                close(fd, jac.dx_dq[(i, j)], 1e-4),
                "dx_{}/dq_{}: fd {} vs {}",
                i,
                j,
                fd,
                jac.dx_dq[(i, j)]
            );
        }
    }
    for r in 0..m {
        let (mut a, mut b) = (d.b.clone(), d.b.clone());
        a[r] += h;
        b[r] -= h;
        let (xa, xb) = (
            Dense {
                b: a,
                ..d.clone_data()
            }
            .solve()
            .x,
            Dense {
                b,
                ..d.clone_data()
            }
            .solve()
            .x,
        );
        for i in 0..n {
            let fd = (xa[i] - xb[i]) / (2.0 * h);
            prop_assert!(
                close(fd, jac.dx_db[(i, r)], 1e-4),
                "dx_{}/db_{}: fd {} vs {}",
                i,
                r,
                fd,
                jac.dx_db[(i, r)]
            );
        }
    }
    // A JVP along a random direction in all of (P, q, A, b) at once.
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    let dq: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    let db: Vec<f64> = (0..m).map(|_| rng.random_range(-1.0..1.0)).collect();
    let da = DMatrix::from_fn(m, n, |_, _| rng.random_range(-1.0..1.0));
    let dp = if d.p.iter().any(|v| *v != 0.0) {
        let r = DMatrix::from_fn(n, n, |_, _| rng.random_range(-0.3..0.3));
        &r + r.transpose()
    } else {
        DMatrix::zeros(n, n)
    };
    let jvp = prog
        .jvp(
            &sol,
            &Perturbation {
                dp: Some(&dp),
                dq: Some(&dq),
                da: Some(&da),
                db: Some(&db),
            },
        )
        .unwrap();
    let shifted = |t: f64| Dense {
        p: &d.p + &dp * t,
        q: d.q.iter().zip(&dq).map(|(a, b)| a + t * b).collect(),
        a: &d.a + &da * t,
        b: d.b.iter().zip(&db).map(|(a, b)| a + t * b).collect(),
        cones: d.cones.clone(),
        well_conditioned: true,
    };
    // Richardson-extrapolated central difference: the solution is nonlinear in A, P.
    let central = |h: f64| {
        let (xa, xb) = (shifted(h).solve().x, shifted(-h).solve().x);
        (0..n)
            .map(|i| (xa[i] - xb[i]) / (2.0 * h))
            .collect::<Vec<f64>>()
    };
    let (d1, d2) = (central(h), central(h / 2.0));
    for i in 0..n {
        let fd = (4.0 * d2[i] - d1[i]) / 3.0;
        prop_assert!(
            close(fd, jvp[i], 1e-4),
            "jvp_{}: fd {} vs {}",
            i,
            fd,
            jvp[i]
        );
    }
    Ok(())
}

/// A random SOCP: min qᵀx s.t. ‖x − x_c‖₂ ≤ r, plus one linear row.
fn socp(seed: u64) -> Dense {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = rng.random_range(2..4usize);
    let xc: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    let r = rng.random_range(0.5..1.5);
    // Rows: one slack-y linear row far from active, then (r, x − x_c) ∈ SOC(n+1):
    // s_0 = r (b = r, A = 0), s_i = x_i − xc_i → b = −xc_i, A = −I.
    let m = 1 + n + 1;
    let mut a = DMatrix::zeros(m, n);
    let mut b = vec![0.0; m];
    for j in 0..n {
        a[(0, j)] = rng.random_range(-1.0..1.0);
    }
    b[0] = 10.0;
    b[1] = r;
    for i in 0..n {
        a[(2 + i, i)] = -1.0;
        b[2 + i] = -xc[i];
    }
    let q = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    Dense {
        p: DMatrix::zeros(n, n),
        q,
        a,
        b,
        cones: vec![Cone::Nonnegative(1), Cone::SecondOrder(n + 1)],
        well_conditioned: true,
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    #[test]
    fn lp_value_gradient(seed in any::<u64>()) {
        let d = planted(seed, false);
        prop_assume!(d.well_conditioned);
        check_value_gradient(&d, 1e-3, 1e-5)?;
    }

    #[test]
    fn qp_value_gradient(seed in any::<u64>()) {
        let d = planted(seed, true);
        prop_assume!(d.well_conditioned);
        check_value_gradient(&d, 1e-3, 1e-5)?;
    }

    #[test]
    fn socp_value_gradient(seed in any::<u64>()) {
        // On a second-order cone with a linear objective the primal point is only
        // accurate to ~sqrt(gap tolerance) (the optimum is a tangency), so the
        // envelope gradient z is checked to 2e-4 here (the value itself to 1e-10).
        check_value_gradient(&socp(seed), 1e-3, 2e-4)?;
    }

    #[test]
    fn lp_solution_jacobian(seed in any::<u64>()) {
        let d = planted(seed, false);
        prop_assume!(d.well_conditioned);
        check_jacobian(&d, seed, 1e-3)?;
    }

    #[test]
    fn qp_solution_jacobian(seed in any::<u64>()) {
        let d = planted(seed, true);
        prop_assume!(d.well_conditioned);
        check_jacobian(&d, seed, 1e-3)?;
    }
}

#[test]
fn degenerate_and_unsupported_points_are_errors() {
    // min x s.t. −x ≤ 0 twice: both rows active, the KKT matrix singular.
    let a = csc_from_triplets(2, 1, &[(0, 0, -1.0), (1, 0, -1.0)]);
    let prog = ConicProgram::new(
        None,
        vec![1.0],
        a,
        vec![0.0, 0.0],
        vec![Cone::Nonnegative(2)],
    )
    .unwrap();
    let sol = prog.solve(&SolveOptions::default()).unwrap();
    assert!(matches!(
        prog.solution_jacobian(&sol),
        Err(DiffOptError::Degenerate { .. })
    ));
    let d = socp(1);
    let prog = d.program();
    let sol = prog.solve(&SolveOptions::default()).unwrap();
    assert_eq!(
        prog.solution_jacobian(&sol).unwrap_err(),
        DiffOptError::Unsupported { cone: 1 }
    );
}

#[test]
fn infeasible_program_is_a_typed_error() {
    // x ≤ −1 and −x ≤ −1 (x ≥ 1).
    let a = csc_from_triplets(2, 1, &[(0, 0, 1.0), (1, 0, -1.0)]);
    let prog = ConicProgram::new(
        None,
        vec![1.0],
        a,
        vec![-1.0, -1.0],
        vec![Cone::Nonnegative(2)],
    )
    .unwrap();
    match prog.solve(&SolveOptions::default()) {
        Err(DiffOptError::Solver { status, .. }) => {
            assert_eq!(status, clarabel::solver::SolverStatus::PrimalInfeasible)
        }
        other => panic!("expected a solver error, got {other:?}"),
    }
}

#[test]
fn malformed_csc_is_an_error_not_a_panic() {
    // Built field by field: CscMatrix::new would itself assert.
    let bad = clarabel::algebra::CscMatrix {
        m: 1,
        n: 2,
        colptr: vec![0, 1],
        rowval: vec![0],
        nzval: vec![1.0],
    };
    assert!(matches!(
        ConicProgram::new(
            None,
            vec![1.0, 0.0],
            bad,
            vec![0.0],
            vec![Cone::Nonnegative(1)]
        ),
        Err(DiffOptError::Dimension { name: "A", .. })
    ));
    let row_out = clarabel::algebra::CscMatrix {
        m: 1,
        n: 1,
        colptr: vec![0, 1],
        rowval: vec![3],
        nzval: vec![1.0],
    };
    assert!(matches!(
        ConicProgram::new(
            None,
            vec![1.0],
            row_out,
            vec![0.0],
            vec![Cone::Nonnegative(1)]
        ),
        Err(DiffOptError::Dimension { name: "A", .. })
    ));
}

#[test]
fn construction_errors() {
    let a = csc_from_triplets(1, 2, &[(0, 0, 1.0)]);
    assert!(matches!(
        ConicProgram::new(
            None,
            vec![1.0, 0.0],
            a.clone(),
            vec![0.0, 1.0],
            vec![Cone::Nonnegative(2)]
        ),
        Err(DiffOptError::Dimension { name: "b", .. })
    ));
    let lower = csc_from_triplets(2, 2, &[(1, 0, 1.0)]);
    assert_eq!(
        ConicProgram::new(
            Some(lower),
            vec![1.0, 0.0],
            a.clone(),
            vec![0.0],
            vec![Cone::Nonnegative(1)]
        )
        .unwrap_err(),
        DiffOptError::LowerTriangularEntry { row: 1, col: 0 }
    );
    assert!(matches!(
        ConicProgram::new(
            None,
            vec![f64::NAN, 0.0],
            a,
            vec![0.0],
            vec![Cone::Nonnegative(1)]
        ),
        Err(DiffOptError::NonFinite {
            name: "q",
            index: 0,
            ..
        })
    ));
}

#[test]
fn equilibration_cycle_is_retried() {
    // A planted strongly convex QP on which Clarabel 0.11.1 with equilibration cycles
    // to MaxIterations; the layer retries once without equilibration.
    let d = planted(9147929865541721462, true);
    let sol = d.solve();
    assert!(
        sol.retried,
        "expected the retry to be needed (and recorded)"
    );
    let no_retry = SolveOptions {
        retry_unequilibrated: false,
        ..SolveOptions::default()
    };
    assert!(matches!(
        d.program().solve(&no_retry),
        Err(DiffOptError::Solver { .. })
    ));
}
