//! A filter step allocates nothing after warm-up: `dr-cbf` on the unicycle and
//! `ho-dr-cbf` on the planar quadcopter, closed-form risk, active-set QP, through
//! `SafetyFilter::step_into` (which reuses the caller's output; `step` allocates
//! only the output it returns). A counting global allocator
//! (`drcbf_testkit::alloc`) sees every heap allocation of the test's thread.
//!
//! Not covered (they allocate inside their solvers): `path = program` and the
//! uncertain-centre ball (Clarabel cone programs), the Clarabel QP fallback, and
//! `cvar-cbc`'s cutting-plane loop.

use drcbf_core::barrier::{Barrier, CircularObstacle, NoisyRimObstacle};
use drcbf_core::dynamics::{
    rk4_step, PlanarQuadcopter, QuadcopterParams, Unicycle, UnicycleParams,
};
use drcbf_core::filter::{FilterConfig, FilterKind, FilterOutput, Gains, Objective, SafetyFilter};
use drcbf_core::noise::Noise;
use drcbf_core::risk::Measure;
use nalgebra::DVector;

use drcbf_testkit::alloc::count;

// Every allocation of a counting thread is counted (drcbf_testkit::alloc).
#[global_allocator]
static GLOBAL: drcbf_testkit::alloc::Counting = drcbf_testkit::alloc::Counting;

fn cfg(kind: FilterKind, measure: Measure, objective: Objective) -> FilterConfig {
    FilterConfig {
        kind,
        measure,
        n_samples: 50,
        noise: Noise::Gaussian {
            mean: 0.0,
            std: 0.05,
        },
        gains: vec![Gains { k1: 1.0, k2: 1.0 }],
        objective,
        seed: 3,
        ..FilterConfig::default()
    }
}

/// Runs `steps` closed-loop steps and returns the allocations of the steps after
/// the first `warm` ones, and how many steps were constrained (a row active).
fn run(
    mut filter: SafetyFilter,
    model: &dyn drcbf_core::dynamics::ControlAffine,
    x0: Vec<f64>,
    u_nom: impl Fn(&[f64]) -> Vec<f64>,
    dt: f64,
    steps: usize,
) -> (usize, usize) {
    let warm = 5;
    let mut x = DVector::from_vec(x0);
    let mut out = FilterOutput::default();
    let (mut allocs, mut active) = (0, 0);
    let mut u = DVector::zeros(model.input_dim());
    for k in 0..steps {
        let un = u_nom(x.as_slice());
        let t = k as f64 * dt;
        let ((), a) = count(|| {
            filter
                .step_into(t, x.as_slice(), Some(&un), &mut out)
                .expect("step");
        });
        if k >= warm {
            allocs += a;
        }
        active += out.diagnostics.obstacles.iter().any(|o| o.active) as usize;
        u.copy_from_slice(&out.u);
        x = rk4_step(model, &x, &u, dt);
    }
    (allocs, active)
}

#[test]
fn filter_steps_do_not_allocate_after_warm_up() {
    let ball = Measure::WassersteinBall {
        alpha: 0.95,
        epsilon: 0.01,
        support: None,
    };
    // dr-cbf on the unicycle, min-norm and CLF objectives, additive and
    // state-dependent noise, worst case and W1 ball.
    let params = UnicycleParams::new([-1.0, -1.0, -2.0], [1.0, 1.0, 2.0]).unwrap();
    let uni = Unicycle::new(params);
    let gaussian = Measure::Gaussian { alpha: 0.95 };
    let sample_var = Measure::SampleVar {
        alpha: 0.9,
        delta: 0.1,
    };
    for (measure, rim) in [
        (Measure::Worst, false),
        (ball, false),
        (ball, true),
        (gaussian, false),
        (gaussian, true),
        (sample_var, true),
    ] {
        for objective in [
            Objective::MinNorm,
            Objective::Clf {
                goal: vec![3.0, 3.0, 0.0],
                q_u: vec![1.0; 3],
                q_delta: 10.0,
                rate: 1.0,
            },
        ] {
            let obstacle: Box<dyn Barrier> = if rim {
                Box::new(NoisyRimObstacle::new("o", [1.5, 1.4], 0.5, 0.02, 0.1, 0.2))
            } else {
                Box::new(CircularObstacle::new("o", [1.5, 1.4], 0.5))
            };
            let f = SafetyFilter::new(
                cfg(FilterKind::DrCbf, measure, objective.clone()),
                Box::new(uni.clone()),
                vec![
                    obstacle,
                    Box::new(CircularObstacle::new("p", [0.5, 2.0], 0.3)),
                ],
            )
            .unwrap();
            let (allocs, active) = run(
                f,
                &uni,
                vec![0.0, 0.0, 0.0],
                |x| vec![3.0 - x[0], 3.0 - x[1], 0.0],
                0.01,
                300,
            );
            assert_eq!(allocs, 0, "dr-cbf {measure:?} rim={rim} {objective:?}");
            assert!(
                active > 10,
                "the obstacle was never in the way ({active} steps)"
            );
        }
    }
    // ho-dr-cbf on the planar quadcopter, hovering into an obstacle.
    let qp = QuadcopterParams::new(0.5, 0.004, 0.15, 9.81, 6.0).unwrap();
    let quad = PlanarQuadcopter::new(qp);
    let hover = 0.5 * 9.81 / 2.0;
    for measure in [Measure::Worst, ball] {
        let f = SafetyFilter::new(
            cfg(FilterKind::HoDrCbfExact, measure, Objective::MinNorm),
            Box::new(quad.clone()),
            vec![Box::new(CircularObstacle::new("o", [-0.8, 0.0], 0.4))],
        )
        .unwrap();
        assert_eq!(f.relative_degree(), 2);
        // Tilted (θ = −0.2 rad) the thrust pushes towards −x, into the obstacle.
        let (allocs, active) = run(
            f,
            &quad,
            vec![0.0, 0.0, -0.2, 0.0, 0.0, 0.0],
            move |x| {
                let t = hover - 0.5 * x[4];
                let m = -0.3 * (x[2] + 0.2) - 0.2 * x[5];
                vec![t + m, t - m]
            },
            0.01,
            300,
        );
        assert_eq!(allocs, 0, "ho-dr-cbf {measure:?}");
        assert!(active > 0, "the obstacle was never in the way");
    }
}
