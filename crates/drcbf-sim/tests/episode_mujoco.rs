//! The closed loop in MuJoCo on the built-in scenarios.

use drcbf_core::filter::FilterKind;
use drcbf_core::scenario::Scenario;
use drcbf_sim::episode::{
    load_model, run_episode, run_episode_budgeted, EpisodeSummary, NoObserver, Outcome, StepBudget,
};

fn run(scn: &Scenario, kind: FilterKind) -> EpisodeSummary {
    let shared = load_model(scn).unwrap();
    run_episode(scn, kind, kind.as_str(), &shared, &mut NoObserver).unwrap()
}

/// Everything but the wall-clock latencies, which depend on the machine.
fn deterministic(s: &EpisodeSummary) -> serde_json::Value {
    let mut v = serde_json::to_value(s).unwrap();
    let o = v.as_object_mut().unwrap();
    o.remove("latency_p50_us");
    o.remove("latency_p99_us");
    v
}

#[test]
fn dubins_dr_cbf_reaches_the_goal_with_more_clearance_than_cbf() {
    let scn = Scenario::builtin("dubins", &[]).unwrap();
    let cbf = run(&scn, FilterKind::Cbf);
    let dr = run(&scn, FilterKind::DrCbf);
    assert_eq!(dr.outcome, Outcome::Goal, "{dr:?}");
    assert_eq!(dr.collision_steps, 0);
    assert!(
        dr.min_clearance_m > cbf.min_clearance_m,
        "DR {} vs CBF {}",
        dr.min_clearance_m,
        cbf.min_clearance_m
    );
    // The vanilla CBF hugs the rim: its true violation probability is near 1/2 there,
    // while the DR-CBF's worst-case margin keeps it below 1 − α.
    assert!(
        cbf.max_p_violation > 0.1 && cbf.steps_violating > 0,
        "{cbf:?}"
    );
    assert_eq!(dr.steps_violating, 0, "{dr:?}");
    assert!(dr.max_p_violation <= 0.05, "{dr:?}");
    // Both arrive; the DR margin's wider berth makes the way longer and later.
    assert_eq!(cbf.outcome, Outcome::Goal, "{cbf:?}");
    let (t_dr, t_cbf) = (
        dr.time_to_goal_secs.expect("dr-cbf reached the goal"),
        cbf.time_to_goal_secs.expect("cbf reached the goal"),
    );
    assert!(t_dr > t_cbf, "DR {t_dr} s vs CBF {t_cbf} s");
    assert!(
        dr.path_length_m > cbf.path_length_m,
        "DR {} m vs CBF {} m",
        dr.path_length_m,
        cbf.path_length_m
    );
}

#[test]
fn quadcopter_high_order_filters_fly_the_lap_without_collision() {
    let scn = Scenario::builtin("quadcopter", &["duration_secs=13.0".into()]).unwrap();
    for kind in [FilterKind::HoDrCbfExact, FilterKind::HoDrCbfApprox] {
        let s = run(&scn, kind);
        assert_eq!(s.outcome, Outcome::Timeout, "{kind:?}: {s:?}");
        assert_eq!(s.collision_steps, 0, "{kind:?}");
        assert!(s.min_clearance_m > 0.0, "{kind:?}: {}", s.min_clearance_m);
        assert!(s.max_p_violation <= 0.05, "{kind:?}: {s:?}");
        assert!(s.tracking_rmse_m.is_some(), "{kind:?}");
    }
    // The vanilla high-order CBF rides the rim: no contact, but the true violation
    // probability there is about 1/2, while the DR filters keep it below 1 − α.
    let cbf = run(&scn, FilterKind::Cbf);
    assert_eq!(cbf.collision_steps, 0, "{cbf:?}");
    assert!(cbf.max_p_violation > 0.3, "{cbf:?}");
    // Unfiltered, the tracker flies into the obstacles: MuJoCo reports the contact.
    let s = run(&scn, FilterKind::None);
    assert_eq!(s.outcome, Outcome::Collision, "{s:?}");
}

#[test]
fn same_seed_gives_identical_summaries() {
    let scn = Scenario::builtin("dubins", &["duration_secs=3.0".into()]).unwrap();
    let a = run(&scn, FilterKind::DrCbf);
    let b = run(&scn, FilterKind::DrCbf);
    assert_eq!(deterministic(&a), deterministic(&b));
    let other =
        Scenario::builtin("dubins", &["duration_secs=3.0".into(), "seed=99".into()]).unwrap();
    let c = run(&other, FilterKind::DrCbf);
    assert_eq!(c.seed, 99);
    // Another seed draws other noise: the filter's samples differ at every step, so
    // its inputs and the closest approach differ too, not just the label.
    assert_ne!(c.control_effort, a.control_effort, "{c:?} vs {a:?}");
    assert_ne!(c.min_clearance_m, a.min_clearance_m, "{c:?} vs {a:?}");
    assert_ne!(c.mean_w1_to_samples, a.mean_w1_to_samples, "{c:?} vs {a:?}");
}

#[test]
fn active_set_and_clarabel_qps_fly_the_same_episode() {
    // The exact active-set QP and Clarabel (1e-8 tolerances) pick the same inputs to
    // within Clarabel's accuracy, so the MuJoCo episodes agree closely.
    for (name, kind) in [
        ("dubins", FilterKind::DrCbf),
        ("quadcopter", FilterKind::HoDrCbfExact),
    ] {
        let fast = Scenario::builtin(name, &["filter.qp_solver=active-set".into()]).unwrap();
        let slow = Scenario::builtin(name, &["filter.qp_solver=clarabel".into()]).unwrap();
        let (a, b) = (run(&fast, kind), run(&slow, kind));
        assert_eq!(a.outcome, b.outcome, "{name}");
        assert_eq!(a.collision_steps, b.collision_steps, "{name}");
        assert!(
            (a.min_clearance_m - b.min_clearance_m).abs() < 1e-3,
            "{name}: {} vs {}",
            a.min_clearance_m,
            b.min_clearance_m
        );
        assert!(
            (a.path_length_m - b.path_length_m).abs() < 1e-2 * b.path_length_m,
            "{name}: {} vs {}",
            a.path_length_m,
            b.path_length_m
        );
    }
}

#[test]
fn gusts_push_the_robot_through_mujoco() {
    // A force gust and a torque-only gust each change the MuJoCo rollout; the DR-CBF
    // still keeps the unicycle off the obstacle.
    let base = Scenario::builtin("dubins", &[]).unwrap();
    let force = Scenario::builtin(
        "dubins",
        &["gusts=[{start_secs = 2.0, duration_secs = 1.0, force = [0.0, -4.0]}]".into()],
    )
    .unwrap();
    let torque = Scenario::builtin(
        "dubins",
        &[
            "gusts=[{start_secs = 2.0, duration_secs = 1.0, force = [0.0, 0.0], torque = 2.0}]"
                .into(),
        ],
    )
    .unwrap();
    let s0 = run(&base, FilterKind::DrCbf);
    for (what, scn) in [("force", &force), ("torque", &torque)] {
        let s = run(scn, FilterKind::DrCbf);
        // Neither gust moves the closest approach (the minimum clearance is the same to
        // the last digit); both show in the way travelled: 2.7 cm longer with the
        // force, 6.1 cm with the torque.
        assert!(
            (s.path_length_m - s0.path_length_m).abs() > 1e-2,
            "{what} gust changed nothing: {s:?}"
        );
        assert_eq!(s.collision_steps, 0, "{what}: {s:?}");
        eprintln!(
            "{what} gust: path {} m (no gust {} m), min clearance {} m (no gust {} m)",
            s.path_length_m, s0.path_length_m, s.min_clearance_m, s0.min_clearance_m
        );
    }
}

#[test]
fn the_active_set_qp_answers_the_closed_loop_steps() {
    // Count who answered each step's QP in full MuJoCo episodes, relaxed steps
    // included (the quadcopter lap needs the relaxed QP at a few steps).
    use drcbf_core::filter::{FilterStatus, QpSolver};
    use drcbf_sim::episode::{Observer, StepView};
    #[derive(Default)]
    struct Count {
        steps: usize,
        active_set: usize,
        relaxed: usize,
    }
    impl Observer for Count {
        fn on_step(&mut self, v: &StepView<'_>) {
            self.steps += 1;
            if v.diag.qp_solver == Some(QpSolver::ActiveSet) {
                self.active_set += 1;
            }
            if matches!(v.diag.status, Some(FilterStatus::Relaxed { .. })) {
                self.relaxed += 1;
            }
        }
    }
    for (name, kind) in [
        ("dubins", FilterKind::DrCbf),
        ("quadcopter", FilterKind::HoDrCbfExact),
    ] {
        let scn = Scenario::builtin(name, &[]).unwrap();
        let shared = load_model(&scn).unwrap();
        let mut c = Count::default();
        run_episode(&scn, kind, kind.as_str(), &shared, &mut c).unwrap();
        eprintln!(
            "{name}: {} steps, {} by the active set, {} relaxed",
            c.steps, c.active_set, c.relaxed
        );
        assert!(c.steps > 100, "{name}");
        assert!(
            c.active_set * 100 >= c.steps * 99,
            "{name}: {} of {}",
            c.active_set,
            c.steps
        );
    }
}

#[test]
fn the_budgeted_episode_is_the_same_episode_and_times_every_step() {
    let scn = Scenario::builtin("dubins", &["duration_secs=3.0".into()]).unwrap();
    let shared = load_model(&scn).unwrap();
    let plain = run(&scn, FilterKind::DrCbf);
    let mut budget = StepBudget::default();
    let timed = run_episode_budgeted(
        &scn,
        FilterKind::DrCbf,
        "dr-cbf",
        &shared,
        &mut NoObserver,
        &mut budget,
    )
    .unwrap();
    assert_eq!(deterministic(&timed), deterministic(&plain));
    assert_eq!(budget.steps as usize, timed.steps, "{budget:?}");
    // Every phase the loop runs was timed (the metrics phase included).
    for (phase, d) in [
        ("physics", budget.physics),
        ("qp", budget.qp),
        ("metrics", budget.metrics),
    ] {
        assert!(d > std::time::Duration::ZERO, "{phase}: {budget:?}");
    }
}

/// The unicycle's episodes have no nominal input: min-norm (the default when `[qp]` is
/// left out) is refused before the first step, with what to set instead — not an
/// episode that fails at step 0 with a missing `u_nom`.
#[test]
fn a_unicycle_episode_with_min_norm_is_refused_saying_what_to_set() {
    let scn = Scenario::builtin("dubins", &["qp.objective=\"min-norm\"".to_string()]).unwrap();
    let shared = load_model(&scn).unwrap();
    for kind in [FilterKind::None, FilterKind::DrCbf] {
        let e = run_episode(&scn, kind, kind.as_str(), &shared, &mut NoObserver)
            .expect_err("min-norm without a nominal")
            .to_string();
        assert!(e.contains("set [qp] objective = \"clf\""), "{e}");
    }
}

#[test]
fn a_box_is_a_box_mujoco_collides_with_and_the_filters_go_around() {
    // `kind = "box"`: a rotated rectangle on the unicycle's way, placed as a MuJoCo
    // box. Unfiltered the car drives into it (a MuJoCo contact); cbf and dr-cbf reach
    // the goal with no contact, the clearance measured to the rectangle itself.
    let scn = Scenario::builtin(
        "dubins",
        &["obstacles=[{kind='box', name='crate', centre=[1.5, 1.5], half_sizes=[0.35, 0.2], yaw=0.5}]".into()],
    )
    .unwrap();
    let none = run(&scn, FilterKind::None);
    assert_eq!(none.outcome, Outcome::Collision, "{none:?}");
    for kind in [FilterKind::Cbf, FilterKind::DrCbf] {
        let s = run(&scn, kind);
        assert_eq!(s.outcome, Outcome::Goal, "{kind:?}: {s:?}");
        assert_eq!(s.collision_steps, 0, "{kind:?}");
        assert!(
            s.min_clearance_m > 0.0 && s.min_clearance_m.is_finite(),
            "{s:?}"
        );
    }
    // Its radius must leave some distance once the robot's is added: a negative one
    // is refused naming it.
    let e = Scenario::builtin(
        "dubins",
        &["obstacles=[{kind='box', name='b', centre=[1.5, 1.5], half_sizes=[0.35, 0.2], radius=-1.0}]".into()],
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("radius"), "{e}");
}
