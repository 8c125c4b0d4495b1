//! Safety filters on the analytic models (RK4 at the control period, no MuJoCo).

use drcbf_core::barrier::{Barrier, BarrierSpec};
use drcbf_core::control::{CircularReference, QuadcopterTracker, TrackerGains};
use drcbf_core::dynamics::{
    rk4_step, PlanarQuadcopter, QuadcopterParams, Unicycle, UnicycleParams,
};
use drcbf_core::filter::{
    FilterConfig, FilterKind, FilterStatus, Gains, Objective, SafetyFilter, SampleRefresh,
};
use drcbf_core::noise::Noise;
use drcbf_core::risk::{Measure, Support};
use nalgebra::DVector;

const DT: f64 = 0.01;

fn unicycle() -> Unicycle {
    Unicycle::new(UnicycleParams::symmetric(2.0, 3.0).unwrap())
}

fn circle(name: &str, c: [f64; 2], r: f64) -> Box<dyn Barrier> {
    BarrierSpec::Circle {
        name: name.into(),
        centre: c,
        radius: r,
    }
    .build()
    .unwrap()
}

fn dubins_cfg(kind: FilterKind, measure: Measure) -> FilterConfig {
    FilterConfig {
        kind,
        measure,
        n_samples: 100,
        gains: vec![Gains { k1: 1.0, k2: 1.0 }],
        objective: Objective::Clf {
            goal: vec![3.0, 3.0, 0.0],
            q_u: vec![1.0, 1.0, 1.0],
            q_delta: 1000.0,
            rate: 1.0,
        },
        seed: 7,
        ..FilterConfig::default()
    }
}

struct Run {
    h_max: f64,
    risk_max: f64,
    min_clearance: f64,
    final_dist: f64,
    statuses: Vec<FilterStatus>,
}

fn run_dubins(
    kind: FilterKind,
    measure: Measure,
    barriers: Vec<Box<dyn Barrier>>,
    steps: usize,
) -> Run {
    let model = unicycle();
    let mut f =
        SafetyFilter::new(dubins_cfg(kind, measure), Box::new(model.clone()), barriers).unwrap();
    let mut x = DVector::from_vec(vec![0.0, 0.0, 0.0]);
    let mut run = Run {
        h_max: f64::NEG_INFINITY,
        risk_max: f64::NEG_INFINITY,
        min_clearance: f64::INFINITY,
        final_dist: 0.0,
        statuses: vec![],
    };
    for k in 0..steps {
        let xs: Vec<f64> = x.iter().copied().collect();
        let out = f.step(k as f64 * DT, &xs, None).unwrap();
        for (j, o) in out.diagnostics.obstacles.iter().enumerate() {
            run.h_max = run.h_max.max(o.h);
            run.risk_max = run.risk_max.max(o.risk);
            run.min_clearance = run
                .min_clearance
                .min(f.barriers()[j].shape().unwrap().clearance(&xs));
        }
        run.statuses.push(out.diagnostics.status.clone().unwrap());
        x = rk4_step(&model, &x, &DVector::from_vec(out.u), DT);
    }
    run.final_dist = ((x[0] - 3.0).powi(2) + (x[1] - 3.0).powi(2)).sqrt();
    run
}

/// Discrete-time tolerance: with a zero-order hold over DT the barrier may overshoot
/// by O(DT²·|ḧ|); for speeds ≤ 2√2 m/s around a 0.5 m disc that is below 1e-3.
const DT_TOL: f64 = 1e-3;

#[test]
fn noise_free_cbf_keeps_h_nonpositive_and_reaches_the_goal() {
    let r = run_dubins(
        FilterKind::Cbf,
        Measure::Worst,
        vec![circle("o", [1.55, 1.45], 0.5)],
        1000,
    );
    assert!(r.h_max <= DT_TOL, "h_max = {}", r.h_max);
    assert!(
        r.final_dist < 0.1,
        "final distance to goal {}",
        r.final_dist
    );
    assert!(r.statuses.iter().all(|s| *s == FilterStatus::Optimal));
}

#[test]
fn dr_cbf_keeps_the_risk_nonpositive_and_more_clearance_than_cbf() {
    for measure in [
        Measure::Worst,
        Measure::Cvar { alpha: 0.95 },
        Measure::WassersteinBall {
            alpha: 0.95,
            epsilon: 0.01,
            support: Some(Support { lo: -0.5, hi: 0.5 }),
        },
    ] {
        let dr = run_dubins(
            FilterKind::DrCbf,
            measure,
            vec![circle("o", [1.55, 1.45], 0.5)],
            1000,
        );
        let cbf = run_dubins(
            FilterKind::Cbf,
            measure,
            vec![circle("o", [1.55, 1.45], 0.5)],
            1000,
        );
        // R is re-estimated from fresh samples each step, so it jitters by the
        // sampling noise of the measure; the row holds it at ≤ 0 up to that.
        assert!(dr.risk_max <= 0.05, "{measure:?}: R_max = {}", dr.risk_max);
        assert!(
            dr.min_clearance >= cbf.min_clearance,
            "{measure:?}: DR clearance {} < CBF {}",
            dr.min_clearance,
            cbf.min_clearance
        );
        assert!(
            dr.min_clearance > 0.1,
            "{measure:?}: DR clearance {}",
            dr.min_clearance
        );
        assert!(
            dr.final_dist < 0.15,
            "{measure:?}: final distance {}",
            dr.final_dist
        );
    }
}

fn fd_check(barrier: Box<dyn Barrier>, measure: Measure, x: &[f64]) {
    let cfg = FilterConfig {
        sampling: SampleRefresh::PerEpisode,
        noise: Noise::Gaussian {
            mean: 0.0,
            std: 0.3,
        },
        ..dubins_cfg(FilterKind::DrCbf, measure)
    };
    let mut f = SafetyFilter::new(cfg, Box::new(unicycle()), vec![barrier]).unwrap();
    let (_, g, _) = f.risk_at(0, x).unwrap();
    let eps = 1e-6;
    for i in 0..x.len() {
        let mut xp = x.to_vec();
        let mut xm = x.to_vec();
        xp[i] += eps;
        xm[i] -= eps;
        let (rp, _, _) = f.risk_at(0, &xp).unwrap();
        let (rm, _, _) = f.risk_at(0, &xm).unwrap();
        let fd = (rp - rm) / (2.0 * eps);
        assert!(
            (fd - g[i]).abs() < 1e-5 * (1.0 + fd.abs()),
            "{measure:?} ∂R/∂x{i}: fd {fd} vs {}",
            g[i]
        );
    }
}

#[test]
fn risk_gradient_inside_the_filter_matches_finite_differences() {
    let x = [0.9, 0.7, 0.3];
    let measures = [
        Measure::Worst,
        Measure::Mean,
        Measure::Cvar { alpha: 0.9 },
        Measure::WassersteinBall {
            alpha: 0.9,
            epsilon: 0.02,
            support: None,
        },
        Measure::WassersteinBall {
            alpha: 0.9,
            epsilon: 0.02,
            support: Some(Support { lo: -2.0, hi: 2.0 }),
        },
        Measure::WassersteinPenalty {
            alpha: 0.9,
            lambda: 0.5,
            support: Support { lo: -2.0, hi: 2.0 },
        },
    ];
    for m in measures {
        fd_check(circle("o", [1.55, 1.45], 0.5), m, &x);
        // State-dependent noise: σ(x) varies with the distance to the rim.
        let rim = BarrierSpec::NoisyRim {
            name: "rim".into(),
            centre: [1.55, 1.45],
            radius: 0.5,
            sigma0: 0.05,
            sigma1: 0.3,
            band: 0.4,
        }
        .build()
        .unwrap();
        fd_check(rim, m, &x);
    }
    // Uncertain centre with the exact SOCP of the ball.
    let cen = BarrierSpec::UncertainCentre {
        name: "c".into(),
        centre: [1.55, 1.45],
        radius: 0.5,
    }
    .build()
    .unwrap();
    fd_check(
        cen,
        Measure::WassersteinBall {
            alpha: 0.9,
            epsilon: 0.02,
            support: None,
        },
        &x,
    );
}

fn quad_model() -> PlanarQuadcopter {
    PlanarQuadcopter::new(QuadcopterParams::new(0.5, 0.004, 0.15, 9.81, 6.0).unwrap())
}

fn quad_obstacles() -> Vec<Box<dyn Barrier>> {
    (0..4)
        .map(|i| {
            let a = std::f64::consts::FRAC_PI_4 + i as f64 * std::f64::consts::FRAC_PI_2;
            circle(
                &format!("obstacle_{i}"),
                [1.6 * a.cos(), 2.0 + 1.6 * a.sin()],
                0.3,
            )
        })
        .collect()
}

fn run_quad(kind: FilterKind, measure: Measure) -> (f64, usize) {
    let model = quad_model();
    let cfg = FilterConfig {
        kind,
        measure,
        n_samples: 50,
        gains: vec![
            Gains { k1: 6.0, k2: 2.0 },
            Gains { k1: 12.0, k2: 4.0 },
            Gains { k1: 15.0, k2: 5.0 },
            Gains { k1: 8.0, k2: 5.0 },
        ],
        objective: Objective::MinNorm,
        seed: 3,
        ..FilterConfig::default()
    };
    let mut f = SafetyFilter::new(cfg, Box::new(model.clone()), quad_obstacles()).unwrap();
    let p = model.params();
    let tracker = QuadcopterTracker {
        reference: CircularReference {
            centre: [0.0, 2.0],
            radius: 1.5,
            omega: 0.5,
            phase: 0.0,
        },
        gains: TrackerGains::default(),
        params: *p,
    };
    let mut x = DVector::from_vec(vec![1.5, 2.0, 0.0, 0.0, 0.75, 0.0]);
    let mut min_clear = f64::INFINITY;
    let mut per = [f64::INFINITY; 4];
    // One full lap: 2π/ω ≈ 12.6 s.
    for k in 0..1300 {
        let t = k as f64 * DT;
        let xs: Vec<f64> = x.iter().copied().collect();
        let u_nom = tracker.control(t, &xs);
        let out = f.step(t, &xs, Some(&u_nom)).unwrap();
        for (j, b) in f.barriers().iter().enumerate() {
            let c = b.shape().unwrap().clearance(&xs);
            min_clear = min_clear.min(c);
            per[j] = per[j].min(c);
        }
        if k % 50 == 0 && std::env::var("DRCBF_DEBUG").is_ok() {
            let (r, _, _) = tracker.reference.at(t);
            eprintln!(
                "t={t:.1} x=({:.2},{:.2}) th={:.2} ref=({:.2},{:.2}) u={:?} st={:?}",
                xs[0], xs[1], xs[2], r[0], r[1], out.u, out.diagnostics.status
            );
        }
        x = rk4_step(&model, &x, &DVector::from_vec(out.u), DT);
    }
    eprintln!("{kind:?}: per-obstacle min clearance {per:?}");
    // Obstacles the run came within 0.3 m of (unfiltered: the ones it went through).
    (min_clear, per.iter().filter(|c| **c < 0.3).count())
}

#[test]
fn high_order_filters_keep_the_quadcopter_safe_through_four_obstacles() {
    // Without a filter the tracker flies through all four: they lie on its path.
    let (clear, hit) = run_quad(FilterKind::None, Measure::Worst);
    assert!(clear < 0.0, "unfiltered clearance {clear}");
    assert_eq!(hit, 4, "the reference must cross all four obstacles");
    // With either high-order filter the lap keeps clear of every one. (The thrust
    // acts along the body axis only, so the filter can mostly brake or lift; the
    // craft may wait beside an obstacle and cut a corner afterwards.)
    for kind in [FilterKind::HoDrCbfExact, FilterKind::HoDrCbfApprox] {
        let (clear, near) = run_quad(kind, Measure::Worst);
        assert!(clear > 0.0, "{kind:?}: min clearance {clear}");
        assert!(
            near >= 2,
            "{kind:?}: the lap should still pass near the obstacles"
        );
    }
}

#[test]
fn impossible_layout_falls_back_without_panicking() {
    // The robot starts inside an obstacle and two more hem it in: no input in the
    // box satisfies all rows.
    let barriers = vec![
        circle("a", [0.0, 0.0], 0.5),
        circle("b", [0.6, 0.0], 0.5),
        circle("c", [-0.6, 0.0], 0.5),
    ];
    let r = run_dubins(FilterKind::Cbf, Measure::Worst, barriers, 20);
    assert!(
        r.statuses.iter().any(|s| matches!(
            s,
            FilterStatus::Relaxed { .. } | FilterStatus::Fallback { .. }
        )),
        "{:?}",
        &r.statuses[..3]
    );
}

#[test]
fn non_finite_state_is_an_error_not_a_panic() {
    let mut f = SafetyFilter::new(
        dubins_cfg(FilterKind::DrCbf, Measure::Worst),
        Box::new(unicycle()),
        vec![circle("o", [1.0, 1.0], 0.5)],
    )
    .unwrap();
    let e = f.step(0.0, &[f64::NAN, 0.0, 0.0], None).unwrap_err();
    assert!(e.to_string().contains("x[0]"), "{e}");
}

#[test]
fn wrong_relative_degree_is_rejected() {
    let e = SafetyFilter::new(
        FilterConfig {
            objective: Objective::MinNorm,
            ..dubins_cfg(FilterKind::DrCbf, Measure::Worst)
        },
        Box::new(quad_model()),
        quad_obstacles(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("ho-dr-cbf"), "{e}");
    // And the other way round: the unicycle's barriers have degree 1.
    let e = SafetyFilter::new(
        dubins_cfg(FilterKind::HoDrCbfExact, Measure::Worst),
        Box::new(unicycle()),
        vec![circle("o", [1.55, 1.45], 0.5)],
    )
    .unwrap_err();
    assert!(
        e.to_string().contains("relative degree 2; use dr-cbf"),
        "{e}"
    );
}

/// The relative degree comes from the Lie derivatives of the model and barrier, not
/// from a setting: 1 for the unicycle (the input moves the position), 2 for the
/// quadcopter (thrust moves the velocity); a barrier on the quadcopter's velocity
/// has degree 1 there.
#[test]
fn relative_degree_is_derived_from_the_model_and_barrier() {
    let cfg = |kind| FilterConfig {
        objective: Objective::MinNorm,
        ..dubins_cfg(kind, Measure::Worst)
    };
    let f = SafetyFilter::new(
        cfg(FilterKind::DrCbf),
        Box::new(unicycle()),
        vec![circle("o", [1.55, 1.45], 0.5)],
    )
    .unwrap();
    assert_eq!(f.relative_degree(), 1);
    let f = SafetyFilter::new(
        cfg(FilterKind::HoDrCbfExact),
        Box::new(quad_model()),
        quad_obstacles(),
    )
    .unwrap();
    assert_eq!(f.relative_degree(), 2);
    let on_velocity: Vec<Box<dyn Barrier>> = vec![Box::new(
        drcbf_core::barrier::CircularObstacle::new("v", [0.0, 0.0], 1.0).with_position(3, 4),
    )];
    let f = SafetyFilter::new(cfg(FilterKind::DrCbf), Box::new(quad_model()), on_velocity).unwrap();
    assert_eq!(f.relative_degree(), 1);
    // One filter, one degree: a position and a velocity barrier together are refused.
    let mut mixed = quad_obstacles();
    mixed.push(Box::new(
        drcbf_core::barrier::CircularObstacle::new("v", [0.0, 0.0], 1.0).with_position(3, 4),
    ));
    let e = SafetyFilter::new(cfg(FilterKind::HoDrCbfExact), Box::new(quad_model()), mixed)
        .unwrap_err();
    assert!(
        e.to_string().contains("= v") && e.to_string().contains("relative degree 1"),
        "{e}"
    );
}

#[test]
fn cvar_cbc_keeps_the_cvar_of_the_condition_nonpositive() {
    let model = unicycle();
    let cfg = FilterConfig {
        n_samples: 30,
        ..dubins_cfg(FilterKind::CvarCbc, Measure::Cvar { alpha: 0.9 })
    };
    let mut f = SafetyFilter::new(
        cfg,
        Box::new(model.clone()),
        vec![circle("o", [1.55, 1.45], 0.5)],
    )
    .unwrap();
    let mut x = DVector::from_vec(vec![0.0, 0.0, 0.0]);
    let mut min_clear = f64::INFINITY;
    for k in 0..800 {
        let xs: Vec<f64> = x.iter().copied().collect();
        let out = f.step(k as f64 * DT, &xs, None).unwrap();
        let d = &out.diagnostics;
        assert_eq!(d.status, Some(FilterStatus::Optimal), "step {k}");
        // CVaR_α over samples of ∇h_m·ẋ + κ h_m at the applied input.
        assert!(
            d.obstacles[0].condition <= 1e-5,
            "step {k}: {}",
            d.obstacles[0].condition
        );
        min_clear = min_clear.min(f.barriers()[0].shape().unwrap().clearance(&xs));
        x = rk4_step(&model, &x, &DVector::from_vec(out.u), DT);
    }
    assert!(min_clear > 0.0, "{min_clear}");
}

#[test]
fn exact_and_approximate_high_order_filters_agree_under_additive_noise() {
    // With h(x, w) = h₀(x) + w every measure is translation equivariant, so
    // ρ(ψ_m) = ∇h·f + κ₁ ρ(h_m): both high-order filters build the same rows and
    // must choose the same input (`docs/math.md`, modelling notes). At α = 0.95, ε = 0.05
    // the ball is capped by its support (R = h + w_hi, every π = 0): the exact
    // filter's ∇²R must then come from the support term, ∇²h.
    let sup = Some(Support { lo: -0.5, hi: 0.5 });
    let measures = [
        Measure::Worst,
        Measure::Cvar { alpha: 0.9 },
        Measure::WassersteinBall {
            alpha: 0.9,
            epsilon: 0.02,
            support: sup,
        },
        Measure::WassersteinBall {
            alpha: 0.95,
            epsilon: 0.05,
            support: sup,
        },
        Measure::WassersteinBall {
            alpha: 0.95,
            epsilon: 0.05,
            support: None,
        },
    ];
    let cfg = |kind, measure| FilterConfig {
        kind,
        measure,
        n_samples: 40,
        gains: vec![Gains { k1: 6.0, k2: 2.0 }],
        objective: Objective::MinNorm,
        seed: 9,
        ..FilterConfig::default()
    };
    let states = [
        [1.0, 3.0, 0.05, -0.4, 0.6, 0.0],
        [1.3, 2.9, -0.1, 0.2, 0.3, 0.4],
        [-1.0, 1.2, 0.2, 0.5, -0.2, -0.3],
    ];
    let mut active = 0;
    for m in measures {
        let mut exact = SafetyFilter::new(
            cfg(FilterKind::HoDrCbfExact, m),
            Box::new(quad_model()),
            quad_obstacles(),
        )
        .unwrap();
        let mut approx = SafetyFilter::new(
            cfg(FilterKind::HoDrCbfApprox, m),
            Box::new(quad_model()),
            quad_obstacles(),
        )
        .unwrap();
        for x in &states {
            let u_nom = [2.5, 2.4];
            let a = exact.step(0.0, x, Some(&u_nom)).unwrap();
            let b = approx.step(0.0, x, Some(&u_nom)).unwrap();
            for i in 0..2 {
                assert!(
                    (a.u[i] - b.u[i]).abs() < 1e-7,
                    "{m:?} at {x:?}: exact {:?} vs approx {:?}",
                    a.u,
                    b.u
                );
            }
            if a.u.iter().zip(&u_nom).any(|(u, n)| (u - n).abs() > 1e-3) {
                active += 1;
            }
            // `risk` is R(x) for both (same seed, same samples); the approximate
            // filter's ρ(ψ_m) is its row value, equal to the exact filter's ψ.
            for (oa, ob) in a.diagnostics.obstacles.iter().zip(&b.diagnostics.obstacles) {
                assert!(
                    (oa.risk - ob.risk).abs() < 1e-9,
                    "{m:?}: R {} vs {}",
                    oa.risk,
                    ob.risk
                );
                let (pa, pb) = (oa.row_value.unwrap(), ob.row_value.unwrap());
                assert!((pa - pb).abs() < 1e-7, "{m:?}: ψ {pa} vs ρ(ψ) {pb}");
            }
        }
    }
    // The comparison means something only if the filters did change the input.
    assert!(
        active >= 5,
        "filters modified the input at {active} of 15 points"
    );
}

/// A caller's `Sampler` and plain slices are the same step: an `EmpiricalSampler` source
/// over a data set gives exactly the input and risk of `step_with_samples` on that
/// data; a sampler of the wrong dimension is a typed error naming it, and a
/// non-finite sample is refused by index.
#[test]
fn a_sampler_feeds_the_filter_like_slices() {
    use drcbf_core::filter::{EmpiricalSampler, FilterError};
    let cfg = FilterConfig {
        objective: Objective::MinNorm,
        n_samples: 40,
        ..dubins_cfg(FilterKind::DrCbf, Measure::Cvar { alpha: 0.9 })
    };
    let mk = || {
        SafetyFilter::new(
            cfg.clone(),
            Box::new(unicycle()),
            vec![circle("o", [1.0, 0.9], 0.5)],
        )
        .unwrap()
    };
    let data: Vec<f64> = (0..40)
        .map(|k| 0.02 * ((k * 7 % 40) as f64 - 20.0) / 20.0)
        .collect();
    let mut source = EmpiricalSampler::from_data(1, &data).unwrap();
    let (mut a, mut b) = (mk(), mk());
    let x = [0.4, 0.3, 0.1];
    let u_nom = [1.0, 1.0, 0.0];
    let by_sampler = a
        .step_with_sampler(0.0, &x, Some(&u_nom), &mut source)
        .unwrap();
    let by_slices = b
        .step_with_samples(0.0, &x, Some(&u_nom), &[&data])
        .unwrap();
    assert_eq!(by_sampler.u, by_slices.u);
    assert_eq!(
        by_sampler.diagnostics.obstacles[0].risk,
        by_slices.diagnostics.obstacles[0].risk
    );
    assert!(
        by_sampler.diagnostics.obstacles[0].active,
        "the row should bind here"
    );
    let mut wrong = EmpiricalSampler::window(2, 10).unwrap();
    wrong.observe(&[0.0, 0.0]).unwrap();
    let e = a
        .step_with_sampler(0.0, &x, Some(&u_nom), &mut wrong)
        .unwrap_err();
    assert!(matches!(e, FilterError::Sampler(_)), "{e}");
    let mut bad = data.clone();
    bad[7] = f64::NAN;
    let e = b
        .step_with_samples(0.0, &x, Some(&u_nom), &[&bad])
        .unwrap_err();
    assert!(e.to_string().contains("index 7"), "{e}");
}
