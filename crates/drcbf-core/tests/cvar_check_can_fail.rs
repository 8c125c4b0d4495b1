//! The evidence that the CVaR check can fail: a DR-CBF whose R is weakened on
//! purpose (the Wasserstein radius term dropped, or scaled down) while the premise
//! is checked against the ε it claims. Under the CVaR-worst adversary at r = ε
//! (the world's law on the boundary of the ambiguity set), with the world's own
//! samples, the CVaR check reports violations on the held steps while the P_true
//! check (the theorem check) reports none; the correct R passes both.
//!
//! The loop is the metrics' own (`EpisodeMetrics::on_step`) over the analytic
//! unicycle (RK4), so the filter can be built with another ε than the scenario
//! states: the episode runner in `drcbf-sim` builds both from one scenario.

use drcbf_core::barrier::{Barrier, BarrierSpec};
use drcbf_core::dynamics::{rk4_step, Unicycle, UnicycleParams};
use drcbf_core::filter::{FilterConfig, FilterKind, Gains, Objective, SafetyFilter};
use drcbf_core::metrics::{
    play_adversary, EpisodeEnd, EpisodeMetrics, EpisodeSummary, MetricsStep,
};
use drcbf_core::noise::{Noise, SampleAdversary};
use drcbf_core::outcome::Outcome;
use drcbf_core::risk::Measure;
use drcbf_core::scenario::Scenario;
use nalgebra::DVector;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const EPS: f64 = 0.05;

/// One episode on dubins whose scenario claims the ball of radius `EPS` under the
/// CVaR-worst law at r = `EPS` (around the nominal, or — `answer_samples` — around
/// the controller's own samples of each step), the filter's R using radius
/// `eps_filter`.
fn episode(eps_filter: f64, seed: u64, answer_samples: bool) -> EpisodeSummary {
    let world = Noise::CvarWorst {
        base: Box::new(Noise::default()),
        alpha: 0.95,
        radius: EPS,
        hi: None,
    };
    let world_toml = serde_json::to_string(&world).expect("law");
    let mut sets = vec![
        "filter.measure=wasserstein-ball".into(),
        format!("filter.epsilon={EPS}"),
        "filter.samples=world".into(),
    ];
    let adversary = SampleAdversary::SampleWorst { radius: EPS };
    let world = if answer_samples {
        // The world's samples (the data) are nominal draws; the law it plays is
        // the worst one around them.
        sets.push(format!(
            "world.adversary={{kind='sample-worst', radius={EPS}}}"
        ));
        Noise::default()
    } else {
        sets.push(format!("true_noise={}", json_to_toml_inline(&world_toml)));
        world
    };
    let scn = Scenario::builtin("dubins", &sets).expect("scenario");
    assert_eq!(scn.true_noise, world);
    assert_eq!(scn.world.adversary.is_some(), answer_samples);
    let mut played = Vec::new();
    let mut scratch = Vec::new();
    let barriers = || -> Vec<Box<dyn Barrier>> {
        vec![BarrierSpec::Circle {
            name: "obstacle_0".into(),
            centre: [1.6, 1.4],
            radius: 0.5,
        }
        .build()
        .expect("barrier")]
    };
    let model = Unicycle::new(UnicycleParams::symmetric(2.0, 3.0).expect("params"));
    let cfg = FilterConfig {
        kind: FilterKind::DrCbf,
        measure: Measure::WassersteinBall {
            alpha: 0.95,
            epsilon: eps_filter,
            support: None,
        },
        n_samples: 100,
        gains: vec![Gains { k1: 4.0, k2: 1.0 }],
        objective: Objective::Clf {
            goal: vec![3.0, 3.0, 0.0],
            q_u: vec![1.0, 1.0, 1.0],
            q_delta: 1000.0,
            rate: 1.0,
        },
        seed,
        ..FilterConfig::default()
    };
    let mut filter = SafetyFilter::new(cfg, Box::new(model.clone()), barriers()).expect("filter");
    let mut metrics = EpisodeMetrics::new(&scn, FilterKind::DrCbf, &barriers(), [0.0, 0.0]);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut x = DVector::from_vec(vec![0.0, 0.0, 0.0]);
    let mut w = vec![0.0; 100];
    let dt = scn.control_dt_secs;
    let steps = 700;
    for step in 0..steps {
        let t = step as f64 * dt;
        metrics.on_state([x[0], x[1]]);
        world.fill(&mut rng, &mut w);
        let out = filter
            .step_with_samples(t, x.as_slice(), None, &[&w])
            .expect("step");
        if answer_samples {
            play_adversary(
                adversary,
                &filter,
                x.as_slice(),
                (0.95, None),
                &mut played,
                &mut scratch,
            );
        }
        metrics.on_step(&MetricsStep {
            step,
            time_secs: t,
            state: x.as_slice(),
            observed: x.as_slice(),
            position: [x[0], x[1]],
            speed_mps: 0.0,
            world: &world,
            adversary: answer_samples.then_some(&played[..]),
            filter: &filter,
            output: &out,
            realised_distance: &[None],
            saturated: false,
            in_contact: false,
        });
        let u = DVector::from_vec(out.u.clone());
        x = rk4_step(&model, &x, &u, dt);
    }
    metrics.finish(
        &scn,
        "dr-cbf",
        EpisodeEnd {
            outcome: Outcome::Timeout,
            reason: "test".into(),
            steps,
            sim_time_secs: steps as f64 * dt,
            time_to_goal_secs: None,
            relaxed_steps: 0,
            fallback_steps: 0,
        },
    )
}

/// `{"kind":"cvar-worst",...}` as a TOML inline table for `--set`.
fn json_to_toml_inline(json: &str) -> String {
    let v: serde_json::Value = serde_json::from_str(json).expect("json");
    fn toml(v: &serde_json::Value) -> String {
        match v {
            serde_json::Value::Object(m) => format!(
                "{{{}}}",
                m.iter()
                    .map(|(k, v)| format!("{k} = {}", toml(v)))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            serde_json::Value::String(s) => format!("\"{s}\""),
            other => other.to_string(),
        }
    }
    toml(&v)
}

#[test]
fn a_weakened_r_is_caught_by_the_cvar_check_and_not_by_the_p_true_check() {
    let mut totals = Vec::new();
    for (label, eps_filter) in [
        ("correct", EPS),
        ("radius dropped", 0.0),
        ("radius / 4", EPS / 4.0),
    ] {
        let (mut held, mut checked, mut cvar_viol, mut theorem) = (0, 0, 0, 0);
        for seed in 1..=3 {
            let s = episode(eps_filter, seed, false);
            held += s.premise_held;
            checked += s.cvar_checked_steps;
            cvar_viol += s.cvar_check_violations;
            theorem += s.theorem_violations;
        }
        println!("{label}: premise held {held}, CVaR-checked {checked}, CVaR violations {cvar_viol}, theorem violations {theorem}");
        totals.push((label, held, checked, cvar_viol, theorem));
    }
    let (_, held, checked, cvar_viol, theorem) = totals[0];
    assert!(held > 100 && checked == held, "{totals:?}");
    assert_eq!(
        (cvar_viol, theorem),
        (0, 0),
        "the correct R passes both: {totals:?}"
    );
    for &(label, held, checked, cvar_viol, theorem) in &totals[1..] {
        assert!(held > 100 && checked > 100, "{label}: {totals:?}");
        assert!(
            cvar_viol > 0,
            "{label}: the CVaR check must catch it: {totals:?}"
        );
        assert_eq!(
            theorem, 0,
            "{label}: the P_true check alone does not: {totals:?}"
        );
    }
}

/// Against the world that attains the bound (the sample-worst law at r = ε), the
/// CVaR check is tight: the correct R equals the world's CVaR on every held step,
/// and an R understated by as little as a millionth of its radius term fails the
/// check on every held step — while the P_true check still reports nothing.
#[test]
fn against_the_sample_worst_world_any_understatement_fails_every_held_step() {
    for (label, eps_filter) in [
        ("correct", EPS),
        ("radius × (1 − 1e-6)", EPS * (1.0 - 1e-6)),
        ("radius / 4", EPS / 4.0),
    ] {
        let (mut held, mut checked, mut cvar_viol, mut theorem) = (0, 0, 0, 0);
        let mut slack = f64::INFINITY;
        for seed in 1..=2 {
            let s = episode(eps_filter, seed, true);
            held += s.premise_held;
            checked += s.cvar_checked_steps;
            cvar_viol += s.cvar_check_violations;
            theorem += s.theorem_violations;
            slack = slack.min(s.min_cvar_slack);
        }
        println!("{label}: premise held {held}, CVaR-checked {checked}, CVaR violations {cvar_viol}, theorem violations {theorem}, min R − CVaR_world {slack:e}");
        assert!(held > 100 && checked == held, "{label}");
        assert_eq!(theorem, 0, "{label}: the P_true check reports nothing");
        if label == "correct" {
            assert_eq!(cvar_viol, 0);
            assert!(slack.abs() < 1e-9, "tight: {slack:e}");
        } else {
            assert_eq!(cvar_viol, held, "{label}: every held step fails");
        }
    }
}
