//! The exact `cvar-cbc` QP (cutting planes over the CVaR's tail-weight vertices on
//! the active-set solver) against the full Rockafellar–Uryasev QP on Clarabel, the
//! reference: 3 000 seeded random filter steps on the unicycle (relative degree 1,
//! CLF and min-norm objectives) and the planar quadcopter (relative degree 2),
//! plain CVaR and its distributionally robust variant (with and without a
//! support), fractional and integral tail mass βN, samples with ties, and states
//! inside obstacles where the hard QP is infeasible and the relaxed QP answers.
//! Both filters get the same samples; their status must match and their inputs
//! (and relaxation slacks) agree to 1e-6 in every case. The reference runs Clarabel
//! at 1e-10 tolerances and polishes its answer (`DenseQp`'s reference mode): an
//! interior point alone stops at a gap relative to the cost, and the relaxed QP's
//! slack penalty (1e4) makes that cost large, which left u off by up to 2e-3.

use drcbf_core::barrier::{Barrier, BarrierSpec};
use drcbf_core::dynamics::{PlanarQuadcopter, QuadcopterParams, Unicycle, UnicycleParams};
use drcbf_core::filter::{
    FilterConfig, FilterKind, FilterStatus, Gains, Objective, QpSolver, SafetyFilter,
};
use drcbf_core::risk::{Measure, Support};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const CASES: usize = 3000;
const TOL: f64 = 1e-6;

struct Case {
    exact: SafetyFilter,
    reference: SafetyFilter,
    x: Vec<f64>,
    u_nom: Option<Vec<f64>>,
    samples: Vec<Vec<f64>>,
}

fn circles(rng: &mut ChaCha8Rng, k: usize, radius: (f64, f64)) -> Vec<BarrierSpec> {
    (0..k)
        .map(|i| BarrierSpec::Circle {
            name: format!("o{i}"),
            centre: [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)],
            radius: rng.random_range(radius.0..radius.1),
        })
        .collect()
}

/// A point at `frac` radii from the centre of one of the circles (inside for
/// `frac < 1`).
fn near(rng: &mut ChaCha8Rng, specs: &[BarrierSpec]) -> [f64; 2] {
    let BarrierSpec::Circle { centre, radius, .. } = &specs[rng.random_range(0..specs.len())]
    else {
        unreachable!()
    };
    let frac = rng.random_range(0.6..1.8);
    let a = rng.random_range(0.0..std::f64::consts::TAU);
    [
        centre[0] + frac * radius * a.cos(),
        centre[1] + frac * radius * a.sin(),
    ]
}

fn measure(rng: &mut ChaCha8Rng, n: usize) -> Measure {
    // Every fourth case an α with integral βN (a tie of the Rockafellar–Uryasev η).
    let alpha = if rng.random_range(0..4) == 0 {
        let k = rng.random_range(1..=n);
        1.0 - k as f64 / n as f64
    } else {
        rng.random_range(0.5..0.99)
    }
    .clamp(0.01, 0.99);
    match rng.random_range(0..3) {
        0 => Measure::Cvar { alpha },
        1 => Measure::WassersteinBall {
            alpha,
            epsilon: rng.random_range(0.001..0.05),
            support: None,
        },
        _ => Measure::WassersteinBall {
            alpha,
            epsilon: rng.random_range(0.001..0.05),
            support: Some(Support { lo: -0.3, hi: 0.3 }),
        },
    }
}

/// `N` samples per obstacle; in a third of the cases on a coarse grid (ties).
fn samples(rng: &mut ChaCha8Rng, n_obs: usize, n: usize) -> Vec<Vec<f64>> {
    let std = rng.random_range(0.02..0.2);
    let grid = rng.random_range(0..3) == 0;
    (0..n_obs)
        .map(|_| {
            (0..n)
                .map(|_| {
                    let w: f64 = std * rng.random_range(-2.0f64..2.0);
                    if grid {
                        (w / 0.05).round() * 0.05
                    } else {
                        w
                    }
                })
                .collect()
        })
        .collect()
}

fn pair(
    rng: &mut ChaCha8Rng,
    specs: &[BarrierSpec],
    cfg: FilterConfig,
    model: impl Fn() -> Box<dyn drcbf_core::dynamics::ControlAffine + Send + Sync>,
) -> (SafetyFilter, SafetyFilter) {
    let _ = rng;
    let build = |solver: QpSolver| {
        let barriers: Vec<Box<dyn Barrier>> =
            specs.iter().map(|s| s.build().expect("barrier")).collect();
        let cfg = FilterConfig {
            qp_solver: solver,
            ..cfg.clone()
        };
        SafetyFilter::new(cfg, model(), barriers).expect("filter")
    };
    (build(QpSolver::ActiveSet), build(QpSolver::Clarabel))
}

fn unicycle_case(rng: &mut ChaCha8Rng) -> Case {
    let n_obs = rng.random_range(1..=3);
    let specs = circles(rng, n_obs, (0.2, 0.6));
    let n = rng.random_range(1..=16);
    let clf = rng.random_bool(0.5);
    let objective = if clf {
        Objective::Clf {
            goal: vec![
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
                0.0,
            ],
            q_u: (0..3).map(|_| rng.random_range(0.5..2.0)).collect(),
            q_delta: 10f64.powf(rng.random_range(1.0..3.0)),
            rate: rng.random_range(0.5..2.0),
        }
    } else {
        Objective::MinNorm
    };
    let cfg = FilterConfig {
        kind: FilterKind::CvarCbc,
        measure: measure(rng, n),
        n_samples: n,
        gains: vec![Gains {
            k1: rng.random_range(0.5..3.0),
            k2: 1.0,
        }],
        objective,
        ..FilterConfig::default()
    };
    let (vmax, wmax) = (rng.random_range(0.3..2.0), rng.random_range(1.0..3.0));
    let (exact, reference) = pair(rng, &specs, cfg, || {
        Box::new(Unicycle::new(
            UnicycleParams::symmetric(vmax, wmax).expect("params"),
        ))
    });
    let p = near(rng, &specs);
    let x = vec![p[0], p[1], rng.random_range(-3.0..3.0)];
    let u_nom = (!clf).then(|| (0..3).map(|_| rng.random_range(-3.0..3.0)).collect());
    Case {
        exact,
        reference,
        x,
        u_nom,
        samples: samples(rng, n_obs, n),
    }
}

fn quadcopter_case(rng: &mut ChaCha8Rng) -> Case {
    let n_obs = rng.random_range(1..=4);
    let specs: Vec<BarrierSpec> = circles(rng, n_obs, (0.2, 0.4))
        .into_iter()
        .map(|s| match s {
            BarrierSpec::Circle {
                name,
                centre,
                radius,
            } => BarrierSpec::Circle {
                name,
                centre: [centre[0], centre[1] + 2.0],
                radius,
            },
            other => other,
        })
        .collect();
    let n = rng.random_range(1..=16);
    let cfg = FilterConfig {
        kind: FilterKind::CvarCbc,
        measure: measure(rng, n),
        n_samples: n,
        gains: vec![Gains {
            k1: rng.random_range(2.0..8.0),
            k2: rng.random_range(1.0..4.0),
        }],
        objective: Objective::MinNorm,
        ..FilterConfig::default()
    };
    let (exact, reference) = pair(rng, &specs, cfg, || {
        Box::new(PlanarQuadcopter::new(
            QuadcopterParams::new(0.5, 0.004, 0.15, 9.81, 6.0).expect("params"),
        ))
    });
    let p = near(rng, &specs);
    let x = vec![
        p[0],
        p[1],
        rng.random_range(-0.3..0.3),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-0.5..0.5),
    ];
    let u_nom = Some(vec![rng.random_range(0.0..6.0), rng.random_range(0.0..6.0)]);
    Case {
        exact,
        reference,
        x,
        u_nom,
        samples: samples(rng, n_obs, n),
    }
}

fn kind(s: &Option<FilterStatus>) -> &'static str {
    match s {
        Some(FilterStatus::Optimal) => "optimal",
        Some(FilterStatus::Relaxed { .. }) => "relaxed",
        Some(FilterStatus::Fallback { .. }) => "fallback",
        _ => "other",
    }
}

fn slack(s: &Option<FilterStatus>) -> f64 {
    match s {
        Some(FilterStatus::Relaxed { max_slack }) => *max_slack,
        _ => 0.0,
    }
}

#[test]
fn exact_cvar_cbc_matches_clarabel() {
    let mut rng = ChaCha8Rng::seed_from_u64(16);
    // Per status of the reference: (worst error, case).
    let mut worst = std::collections::BTreeMap::<&str, (f64, usize)>::new();
    let mut counts = std::collections::BTreeMap::new();
    let mut exact_answers = 0;
    for i in 0..CASES {
        let mut c = if i % 3 == 2 {
            quadcopter_case(&mut rng)
        } else {
            unicycle_case(&mut rng)
        };
        let views: Vec<&[f64]> = c.samples.iter().map(|s| &s[..]).collect();
        let a = c
            .exact
            .step_with_samples(0.0, &c.x, c.u_nom.as_deref(), &views)
            .expect("exact step");
        let b = c
            .reference
            .step_with_samples(0.0, &c.x, c.u_nom.as_deref(), &views)
            .expect("reference step");
        let (da, db) = (&a.diagnostics, &b.diagnostics);
        assert_eq!(
            kind(&da.status),
            kind(&db.status),
            "case {i}: {:?} vs Clarabel {:?} at x = {:?}",
            da.status,
            db.status,
            c.x
        );
        *counts.entry(kind(&db.status)).or_insert(0) += 1;
        if da.qp_solver == Some(QpSolver::ActiveSet) {
            exact_answers += 1;
        }
        let err =
            a.u.iter()
                .zip(&b.u)
                .map(|(p, q)| (p - q).abs())
                .fold(0.0, f64::max)
                .max((slack(&da.status) - slack(&db.status)).abs());
        assert!(
            err <= TOL,
            "case {i}: |Δu| = {err:.3e}: {:?} vs Clarabel {:?} ({:?}) at x = {:?}",
            a.u,
            b.u,
            db.status,
            c.x
        );
        let w = worst.entry(kind(&db.status)).or_insert((0.0, 0));
        if err > w.0 {
            *w = (err, i);
        }
    }
    println!(
        "{CASES} cases {counts:?}; exact solver answered {exact_answers}; worst |Δu| (and slack) vs Clarabel per status: {worst:?}"
    );
    // The cutting-plane loop must answer (nearly) every case itself, not hand
    // them to Clarabel.
    assert!(
        exact_answers >= CASES * 99 / 100,
        "only {exact_answers} of {CASES} answered by the exact solver"
    );
    for k in ["optimal", "relaxed"] {
        assert!(
            counts.get(k).copied().unwrap_or(0) >= CASES / 20,
            "too few {k} cases: {counts:?}"
        );
    }
}
