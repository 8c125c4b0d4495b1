//! Every error path of the risk layer returns its own variant, naming the value.

use drcbf_core::risk::{chain_rule, estimate, EvalPath, Measure, RiskError, RiskInput, Support};
use nalgebra::{DMatrix, DVector};

const S: Support = Support { lo: -0.5, hi: 0.5 };

fn err(m: Measure, input: RiskInput<'_>) -> RiskError {
    let a = estimate(&m, &input, EvalPath::ClosedForm).unwrap_err();
    let b = estimate(&m, &input, EvalPath::Program).unwrap_err();
    assert_eq!(a.to_string(), b.to_string(), "both paths validate alike");
    a
}

#[test]
fn parameter_errors() {
    let c = [0.1, 0.2];
    let w = [0.0, 0.1];
    let inp = RiskInput::new(&c).with_noise(&w);
    for alpha in [0.0, 1.0, -0.1, 1.5, f64::NAN] {
        let e = err(Measure::Cvar { alpha }, inp);
        assert!(
            matches!(e, RiskError::InvalidParameter { name: "alpha", .. }),
            "{e}"
        );
    }
    let e = err(
        Measure::WassersteinBall {
            alpha: 0.9,
            epsilon: -0.1,
            support: None,
        },
        inp,
    );
    assert_eq!(
        e,
        RiskError::InvalidParameter {
            name: "epsilon",
            value: -0.1,
            reason: "must lie in [0, 1e150]"
        }
    );
    // Past the 1e150 bound of the data: before, ε = 1e151 passed and 1e308 ended
    // in "non-finite `value (overflow)`".
    for epsilon in [1e151, 1e308] {
        let e = err(
            Measure::WassersteinBall {
                alpha: 0.9,
                epsilon,
                support: None,
            },
            inp,
        );
        assert!(
            matches!(
                e,
                RiskError::InvalidParameter {
                    name: "epsilon",
                    ..
                }
            ),
            "{e}"
        );
    }
    let e = err(
        Measure::WassersteinPenalty {
            alpha: 0.9,
            lambda: -1.0,
            support: S,
        },
        inp,
    );
    assert!(matches!(
        e,
        RiskError::InvalidParameter {
            name: "lambda",
            value: -1.0,
            ..
        }
    ));
    let e = err(
        Measure::PaperCase2 {
            alpha: 0.9,
            lambda: f64::INFINITY,
            support: S,
        },
        inp,
    );
    assert!(matches!(
        e,
        RiskError::InvalidParameter { name: "lambda", .. }
    ));
    let e = err(Measure::Mean, inp.with_radius_scale(-2.0));
    assert!(matches!(
        e,
        RiskError::InvalidParameter {
            name: "radius_scale",
            value: -2.0,
            ..
        }
    ));
}

#[test]
fn data_errors() {
    let c = [0.1, 0.2, 0.3];
    let w = [0.0, 0.1, 0.2];
    assert_eq!(err(Measure::Mean, RiskInput::new(&[])), RiskError::Empty);
    let bad = [0.1, f64::NAN, 0.3];
    assert!(matches!(
        err(Measure::Worst, RiskInput::new(&bad)),
        RiskError::NonFinite {
            name: "values",
            index: 1,
            ..
        }
    ));
    assert_eq!(
        err(Measure::Worst, RiskInput::new(&c).with_weights(&[0.5, 0.5])),
        RiskError::LengthMismatch {
            name: "weights",
            expected: 3,
            got: 2
        }
    );
    assert_eq!(
        err(
            Measure::Worst,
            RiskInput::new(&c).with_weights(&[0.5, -0.1, 0.6])
        ),
        RiskError::NegativeWeight {
            index: 1,
            value: -0.1
        }
    );
    assert!(matches!(
        err(
            Measure::Worst,
            RiskInput::new(&c).with_weights(&[0.5, 0.1, 0.6])
        ),
        RiskError::InvalidParameter {
            name: "weights",
            ..
        }
    ));
    let pen = Measure::WassersteinPenalty {
        alpha: 0.9,
        lambda: 1.0,
        support: S,
    };
    assert_eq!(
        err(pen, RiskInput::new(&c)),
        RiskError::MissingNoise {
            measure: "WassersteinPenalty"
        }
    );
    assert_eq!(
        err(pen, RiskInput::new(&c).with_noise(&w[..2])),
        RiskError::LengthMismatch {
            name: "noise",
            expected: 3,
            got: 2
        }
    );
    let out = [0.0, 0.7, 0.1];
    assert_eq!(
        err(pen, RiskInput::new(&c).with_noise(&out)),
        RiskError::OutsideSupport {
            index: 1,
            value: 0.7,
            lo: -0.5,
            hi: 0.5
        }
    );
    let inv = Measure::PaperCase2 {
        alpha: 0.9,
        lambda: 1.0,
        support: Support { lo: 0.5, hi: -0.5 },
    };
    assert_eq!(
        err(inv, RiskInput::new(&c).with_noise(&w)),
        RiskError::SupportInverted { lo: 0.5, hi: -0.5 }
    );
    let nan = Measure::WassersteinBall {
        alpha: 0.9,
        epsilon: 0.1,
        support: Some(Support {
            lo: f64::NAN,
            hi: 0.5,
        }),
    };
    assert!(matches!(
        err(nan, RiskInput::new(&c).with_noise(&w)),
        RiskError::NonFinite {
            name: "support.lo",
            ..
        }
    ));
    let nanw = [0.0, f64::NAN, 0.1];
    assert!(matches!(
        err(pen, RiskInput::new(&c).with_noise(&nanw)),
        RiskError::NonFinite {
            name: "noise",
            index: 1,
            ..
        }
    ));
}

#[test]
fn solver_failure_is_typed() {
    // An iteration limit of 1 cannot solve the LP: Clarabel's status comes back.
    let c: Vec<f64> = (0..50).map(|i| (i as f64 * 0.37).sin()).collect();
    let opts = drcbf_core::diffopt::SolveOptions {
        max_iter: 1,
        ..Default::default()
    };
    let mut engine = drcbf_core::risk::RiskEngine::with_solve_options(opts);
    let e = engine
        .estimate(
            &Measure::Cvar { alpha: 0.9 },
            &RiskInput::new(&c),
            EvalPath::Program,
        )
        .unwrap_err();
    match e {
        RiskError::Solver { status, iterations } => {
            assert_eq!(status, clarabel::solver::SolverStatus::MaxIterations);
            assert_eq!(status.to_string(), "MaxIterations", "displayed by name");
            assert!(iterations <= 1);
        }
        other => panic!("expected a solver error, got {other:?}"),
    }
}

#[test]
fn chain_rule_sums_and_checks_shapes() {
    let pi = [0.25, 0.75];
    let g = [
        DVector::from_vec(vec![1.0, 0.0]),
        DVector::from_vec(vec![0.0, 2.0]),
    ];
    let h = [DMatrix::identity(2, 2), DMatrix::from_element(2, 2, 1.0)];
    let (grad, hess) = chain_rule(&pi, &g, Some(&h)).unwrap();
    assert_eq!(grad, DVector::from_vec(vec![0.25, 1.5]));
    let hess = hess.unwrap();
    assert_eq!(hess[(0, 0)], 1.0);
    assert_eq!(hess[(0, 1)], 0.75);
    assert!(matches!(
        chain_rule(&pi, &g[..1], None),
        Err(RiskError::LengthMismatch { name: "grads", .. })
    ));
    let bad = [
        DVector::from_vec(vec![1.0, 0.0]),
        DVector::from_vec(vec![0.0]),
    ];
    assert!(matches!(
        chain_rule(&pi, &bad, None),
        Err(RiskError::LengthMismatch {
            name: "gradient dimension",
            ..
        })
    ));
    assert_eq!(chain_rule(&[], &[], None).unwrap_err(), RiskError::Empty);
}
