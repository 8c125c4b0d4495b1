//! The sensitivity's degenerate cases and API (`docs/derivatives.md`): no step
//! yet, `none` and the input box, a weakly active row, relaxed steps and tied
//! samples, θ's names and checked setter, steps bit for bit unchanged by a
//! sensitivity, and no allocation after the first call (a counting global
//! allocator, `drcbf_testkit::alloc`).

mod sensitivity_common;

use drcbf_core::filter::{
    CbfMeasurement, FilterError, FilterKind, FilterSensitivity, Objective, SafetyFilter,
};
use drcbf_core::risk::Measure;
use drcbf_testkit::alloc::count;
use sensitivity_common::*;

#[global_allocator]
static GLOBAL: drcbf_testkit::alloc::Counting = drcbf_testkit::alloc::Counting;

#[test]
fn a_sensitivity_before_any_step_is_an_error() {
    let mut f = one_obstacle(FilterKind::Cbf, Measure::Worst);
    let e = f.sensitivity().unwrap_err();
    assert!(matches!(e, FilterError::Sensitivity(_)), "{e}");
    // Nor after new parameters, until the next step.
    u_at(&mut f, &[0.8, 1.4, 0.0], &[1.0, 0.0, 0.0], &zeros());
    f.sensitivity().unwrap();
    let theta = f.parameters();
    f.set_parameters(&theta).unwrap();
    assert!(matches!(f.sensitivity(), Err(FilterError::Sensitivity(_))));
}

#[test]
fn unfiltered_and_box_clamped_inputs_have_the_documented_derivative() {
    // kind = none: 1 inside the box, 0 where u_nom is clamped.
    let mut f = one_obstacle(FilterKind::None, Measure::Worst);
    let s = sens_at(&mut f, &[0.0, 0.0, 0.3], &[0.5, 5.0, -0.2], &zeros());
    assert!(s.flags.unfiltered && s.flags.box_active);
    let want = [1.0, 0.0, 1.0];
    for (i, wi) in want.iter().enumerate() {
        for j in 0..3 {
            let w = if i == j { *wi } else { 0.0 };
            assert_eq!(s.du_dunom[(i, j)], w, "({i}, {j})");
        }
    }
    assert!(s.du_dx.iter().all(|v| *v == 0.0) && s.du_dtheta.iter().all(|v| *v == 0.0));
    // A QP filter far from the obstacle with u_nom outside the box: the box row is
    // active and that input does not move.
    let mut f = one_obstacle(FilterKind::Cbf, Measure::Worst);
    let s = sens_at(&mut f, &[-2.0, -2.0, 0.3], &[-5.0, 0.4, 0.1], &zeros());
    assert!(s.flags.box_active && !s.flags.unfiltered);
    assert!(s.du_dunom[(0, 0)].abs() < 1e-14 && (s.du_dunom[(1, 1)] - 1.0).abs() < 1e-14);
    assert!(s.du_dx.row(0).iter().all(|v| v.abs() < 1e-14));
}

#[test]
fn a_weakly_active_row_is_differentiated_as_inactive_and_counted() {
    // cbf at p = (0.8, 1.4), θ = 0: ∇h = (1.4, 0, 0), g = I, b = −κh = 0.24, so
    // the row is 1.4 u_x ≤ 0.24; a nominal on it makes the row tight with dual 0.
    let mut f = one_obstacle(FilterKind::Cbf, Measure::Worst);
    let x = [0.8, 1.4, 0.0];
    let un = [0.24 / 1.4, 0.3, 0.1];
    let s = sens_at(&mut f, &x, &un, &zeros());
    assert!(s.flags.weakly_active_rows >= 1, "{:?}", s.flags);
    // One-sided: the derivative of loosening perturbations (u_nom,x decreasing).
    assert!((s.du_dunom[(0, 0)] - 1.0).abs() < 1e-12, "{}", s.du_dunom);
    let h = 1e-6;
    let u0 = u_at(&mut f, &x, &un, &zeros());
    let um = u_at(&mut f, &x, &[un[0] - h, un[1], un[2]], &zeros());
    let up = u_at(&mut f, &x, &[un[0] + h, un[1], un[2]], &zeros());
    assert!(((u0[0] - um[0]) / h - 1.0).abs() < 1e-6, "loosening side");
    assert!(
        ((up[0] - u0[0]) / h).abs() < 1e-6,
        "tightening side is clamped by the row"
    );
}

#[test]
fn relaxed_steps_and_tied_samples_are_flagged() {
    // Paper case 2 is infeasible almost everywhere: the relaxed QP answers.
    let mut f = filter(
        Robot::Unicycle,
        FilterKind::DrCbf,
        Measure::PaperCase2 {
            alpha: 0.9,
            lambda: 5.0,
            support: support(),
        },
        Objective::MinNorm,
        CbfMeasurement::NoiseFree,
    )
    .unwrap();
    let mut rng = Rng(9);
    let (x, un, s) = draw(Robot::Unicycle, &mut rng, 2);
    let sens = sens_at(&mut f, &x, &un, &s);
    assert!(
        sens.flags.relaxed && !sens.flags.fallback,
        "{:?}",
        sens.flags
    );
    // Tied samples: the CVaR's VaR is not unique.
    let mut f = one_obstacle(FilterKind::DrCbf, Measure::Cvar { alpha: 0.9 });
    let sens = sens_at(&mut f, &[0.8, 1.4, 0.0], &[1.0, 0.0, 0.0], &zeros());
    assert!(sens.flags.nonunique_var, "{:?}", sens.flags);
    assert!(sens.du_dx.iter().all(|v| v.is_finite()));
}

#[test]
fn theta_has_documented_names_and_a_checked_setter() {
    let mut f = filter(
        Robot::Unicycle,
        FilterKind::DrCbf,
        Measure::WassersteinBall {
            alpha: 0.9,
            epsilon: 0.02,
            support: None,
        },
        clf(Robot::Unicycle),
        CbfMeasurement::NoiseFree,
    )
    .unwrap();
    let names = f.parameter_names();
    let want = [
        "epsilon",
        "k1[o]",
        "k1[p]",
        "o.centre.x",
        "o.centre.y",
        "o.radius",
        "p.centre.x",
        "p.centre.y",
        "p.radius",
        "q_u[0]",
        "q_u[1]",
        "q_u[2]",
        "q_delta",
        "rate",
        "slack_penalty",
    ];
    assert_eq!(names, want);
    let theta = f.parameters();
    assert_eq!(theta[0], 0.02);
    assert_eq!(theta[5], 0.5);
    let refused = |f: &mut SafetyFilter, k: usize, v: f64| {
        let mut t = theta.clone();
        t[k] = v;
        match f.set_parameters(&t) {
            Err(FilterError::InvalidParameter { index, name, .. }) => {
                assert_eq!(index, k);
                assert_eq!(name, want[k]);
            }
            other => panic!("θ[{k}] = {v}: {other:?}"),
        }
        assert_eq!(f.parameters(), theta, "all or nothing");
    };
    refused(&mut f, 0, -0.1);
    refused(&mut f, 1, 0.0);
    refused(&mut f, 5, 0.0);
    refused(&mut f, 8, -1.0);
    refused(&mut f, 3, f64::NAN);
    refused(&mut f, 13, f64::INFINITY);
    assert!(matches!(
        f.set_parameters(&theta[..3]),
        Err(FilterError::InvalidParameter { index: 3, .. })
    ));
    let mut t = theta.clone();
    t[5] = 0.6;
    f.set_parameters(&t).unwrap();
    assert_eq!(f.parameters()[5], 0.6);
}

#[test]
fn a_sensitivity_changes_no_bit_of_the_next_steps() {
    let make = || {
        filter(
            Robot::Unicycle,
            FilterKind::DrCbf,
            Measure::Cvar { alpha: 0.9 },
            clf(Robot::Unicycle),
            CbfMeasurement::NoiseFree,
        )
        .unwrap()
    };
    let (mut a, mut b) = (make(), make());
    let mut x = vec![0.6, 0.7, 0.2];
    for k in 0..40 {
        let t = 0.01 * k as f64;
        let ua = a.step(t, &x, None).unwrap();
        let ub = b.step(t, &x, None).unwrap();
        let _ = b.sensitivity().unwrap();
        assert_eq!(
            ua.u.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            ub.u.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            "step {k}"
        );
        assert_eq!(
            format!("{:?}", ua.diagnostics.obstacles),
            format!("{:?}", ub.diagnostics.obstacles)
        );
        let (s, c) = x[2].sin_cos();
        x[0] += 0.05 * (c * ua.u[0] - s * ua.u[1]);
        x[1] += 0.05 * (s * ua.u[0] + c * ua.u[1]);
        x[2] += 0.05 * ua.u[2];
    }
}

#[test]
fn the_sensitivity_does_not_allocate_after_the_first_call() {
    let ball = Measure::WassersteinBall {
        alpha: 0.9,
        epsilon: 0.02,
        support: None,
    };
    for (robot, kind, measure) in [
        (Robot::Unicycle, FilterKind::Cbf, Measure::Worst),
        (Robot::Unicycle, FilterKind::DrCbf, Measure::Worst),
        (Robot::Unicycle, FilterKind::DrCbf, ball),
        (Robot::Unicycle, FilterKind::None, Measure::Worst),
        (
            Robot::Quad,
            FilterKind::HoDrCbfExact,
            Measure::Cvar { alpha: 0.9 },
        ),
        (Robot::Quad, FilterKind::HoDrCbfApprox, Measure::Worst),
    ] {
        for objective in [Objective::MinNorm, clf(robot)] {
            let mut f = filter(
                robot,
                kind,
                measure,
                objective.clone(),
                CbfMeasurement::NoiseFree,
            )
            .unwrap();
            let mut rng = Rng(21);
            let mut sens = FilterSensitivity::default();
            let mut allocs = 0;
            let n_obs = f.barriers().len();
            for k in 0..6 {
                let (x, un, s) = draw(robot, &mut rng, n_obs);
                u_at(&mut f, &x, &un, &s);
                let (r, a) = count(|| f.sensitivity_into(&mut sens));
                r.unwrap();
                if k > 0 {
                    allocs += a;
                }
            }
            assert_eq!(allocs, 0, "{robot:?} {kind:?} {measure:?} {objective:?}");
        }
    }
}

#[test]
fn the_uncertain_centre_ball_is_exact() {
    // The SOCP path (Clarabel). Its ∇²R is exact (`risk_centre_accuracy`: 1.6e-8
    // off a solver-free reference); its R and ∇R carry the interior-point error
    // (∇R up to 8.6e-6 relative), which moves with x, so the derivative of u* as
    // computed differs from the exact one by ~4e-4 at any step h ∈ [1e-5, 1e-3];
    // the differenced columns (h ≈ 6e-6) see that error too, amplified (up to
    // 2.6e-2 off differences of u* on other draws). So the state columns are exact
    // and this check is coarse: central differences of u* at h = 1e-3; the
    // differenced path is printed for comparison.
    use drcbf_core::barrier::{Barrier, UncertainCentreObstacle};
    use drcbf_core::dynamics::{Unicycle, UnicycleParams};
    use drcbf_core::filter::{ColumnSource, FilterConfig, Gains, SampleRefresh};
    for eps in [0.02, 0.05] {
        let cfg = FilterConfig {
            kind: FilterKind::DrCbf,
            measure: Measure::WassersteinBall {
                alpha: 0.9,
                epsilon: eps,
                support: None,
            },
            n_samples: N,
            sampling: SampleRefresh::PerEpisode,
            gains: vec![Gains { k1: 1.0, k2: 1.0 }],
            objective: Objective::MinNorm,
            ..FilterConfig::default()
        };
        let model = Unicycle::new(UnicycleParams::symmetric(2.0, 3.0).unwrap());
        let o: Box<dyn Barrier> = Box::new(UncertainCentreObstacle::new("c", [1.5, 1.4], 0.5));
        let mut f = SafetyFilter::new(cfg, Box::new(model), vec![o]).unwrap();
        let mut rng = Rng(4);
        let (mut worst, mut worst_diffed, mut active) = (0.0_f64, 0.0_f64, 0);
        for _ in 0..10 {
            let (x, un, _) = draw(Robot::Unicycle, &mut rng, 1);
            let s = vec![(0..2 * N)
                .map(|_| 0.05 * rng.normal())
                .collect::<Vec<f64>>()];
            let sens = sens_at(&mut f, &x, &un, &s);
            assert!(
                sens.flags
                    .x_columns
                    .iter()
                    .all(|c| *c == ColumnSource::Exact),
                "{:?}",
                sens.flags.x_columns
            );
            if sens.du_dx.iter().all(|v| v.abs() <= 1e-3) {
                continue; // the row is inactive
            }
            active += 1;
            u_at(&mut f, &x, &un, &s);
            let mut diffed = FilterSensitivity {
                differenced_only: true,
                ..FilterSensitivity::default()
            };
            f.sensitivity_into(&mut diffed).unwrap();
            let h = 1e-3;
            for i in 0..3 {
                let (mut xp, mut xm) = (x.clone(), x.clone());
                xp[i] += h;
                xm[i] -= h;
                let (up, um) = (u_at(&mut f, &xp, &un, &s), u_at(&mut f, &xm, &un, &s));
                for k in 0..3 {
                    let fd = (up[k] - um[k]) / (2.0 * h);
                    let rel = |v: f64| (v - fd).abs() / fd.abs().max(1.0);
                    worst = worst.max(rel(sens.du_dx[(k, i)]));
                    worst_diffed = worst_diffed.max(rel(diffed.du_dx[(k, i)]));
                }
            }
        }
        println!(
            "uncertain centre (SOCP) ε={eps}, {active} active states: vs fd of u* (h = 1e-3): \
             exact x columns {worst:.1e}, differenced {worst_diffed:.1e}"
        );
        assert!(active >= 5, "{active}");
        // Measured 1.5e-4 (ε = 0.02) and 4.2e-4 (ε = 0.05).
        // Measured 7.4e-5 (ε = 0.02) and 4.2e-4 (ε = 0.05): the solver's error in
        // ∇R moves with x. With ∇R computed without the solver (an experiment),
        // both paths met differences of u* to 6e-10 / 6e-9 at h = 1e-5.
        assert!(worst < 2e-3, "{worst:.2e}");
    }
}

#[test]
fn skipping_theta_leaves_the_other_columns_bit_for_bit() {
    // `skip_theta` is a request for the cheaper x and u_nom columns only: they must
    // equal those of the full sensitivity exactly, and du_dtheta has no columns.
    for kind in [FilterKind::None, FilterKind::Cbf, FilterKind::DrCbf] {
        let mut f = one_obstacle(kind, Measure::Cvar { alpha: 0.9 });
        let (x, un) = ([0.9, 1.3, 0.2], [1.0, 0.3, 0.0]);
        let full = sens_at(&mut f, &x, &un, &zeros());
        let mut lean = FilterSensitivity {
            skip_theta: true,
            ..FilterSensitivity::default()
        };
        f.sensitivity_into(&mut lean).unwrap();
        assert_eq!(lean.du_dx, full.du_dx, "{kind:?}");
        assert_eq!(lean.du_dunom, full.du_dunom, "{kind:?}");
        assert_eq!(lean.du_dtheta.shape(), (3, 0), "{kind:?}");
        assert!(full.du_dtheta.ncols() > 0);
    }
}
