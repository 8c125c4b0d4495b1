//! Robots brought as their MJCF (`robot = "mjcf"`), in the closed loop: the shipped
//! scenario files `scenarios/point-mass.toml` and `scenarios/arm.toml`, whose
//! controller models are derived from MuJoCo and whose barriers act on a site.

use drcbf_core::filter::FilterKind;
use drcbf_core::scenario::Scenario;
use drcbf_sim::episode::{load_model, run_episode, EpisodeSummary, NoObserver, Outcome};

/// The shipped scenario file `name`, its model path made absolute (the files name
/// it relative to the repository's root), with `extra` overrides.
fn scenario(name: &str, model: &str, extra: &[&str]) -> Scenario {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../drcbf-core/scenarios")
        .join(name);
    let mut set = vec![format!("model=\"{}\"", drcbf_testkit::model_path(model))];
    set.extend(extra.iter().map(|s| s.to_string()));
    Scenario::from_file(&path, &set).unwrap()
}

fn run(scn: &Scenario, kind: FilterKind) -> EpisodeSummary {
    let shared = load_model(scn).unwrap();
    run_episode(scn, kind, kind.as_str(), &shared, &mut NoObserver).unwrap()
}

/// The unfiltered robot hits the obstacle; the vanilla CBF passes it at its rim
/// (its true violation probability above 1 − α on many steps); the high-order
/// DR-CBF reaches the goal with no step above 1 − α and a wider berth.
fn compare(scn: &Scenario) -> (EpisodeSummary, EpisodeSummary) {
    let none = run(scn, FilterKind::None);
    assert_eq!(none.outcome, Outcome::Collision, "{none:?}");
    let cbf = run(scn, FilterKind::Cbf);
    let dr = run(scn, FilterKind::HoDrCbfExact);
    for s in [&cbf, &dr] {
        assert_eq!(s.outcome, Outcome::Goal, "{s:?}");
        assert_eq!(s.collision_steps, 0, "{s:?}");
    }
    assert!(cbf.steps_violating > 0, "{cbf:?}");
    assert_eq!(dr.steps_violating, 0, "{dr:?}");
    assert!(dr.max_p_violation <= 0.05, "{dr:?}");
    assert!(
        dr.min_clearance_m > cbf.min_clearance_m + 0.05,
        "DR {} vs CBF {}",
        dr.min_clearance_m,
        cbf.min_clearance_m
    );
    (cbf, dr)
}

#[test]
fn point_mass_from_its_mjcf_passes_the_obstacle_with_the_dr_filter() {
    let scn = scenario("point-mass.toml", "point_mass.xml", &[]);
    let (cbf, dr) = compare(&scn);
    eprintln!(
        "point mass: cbf clearance {:.4} m, {} steps > 1 − α; ho-dr-cbf clearance {:.4} m, goal at {:?} s",
        cbf.min_clearance_m, cbf.steps_violating, dr.min_clearance_m, dr.time_to_goal_secs
    );
}

#[test]
fn two_link_arm_from_its_mjcf_reaches_past_the_obstacle_with_the_dr_filter() {
    let scn = scenario("arm.toml", "two_link_arm.xml", &[]);
    let (cbf, dr) = compare(&scn);
    eprintln!(
        "arm: cbf clearance {:.4} m, {} steps > 1 − α; ho-dr-cbf clearance {:.4} m, goal at {:?} s",
        cbf.min_clearance_m, cbf.steps_violating, dr.min_clearance_m, dr.time_to_goal_secs
    );
}

#[test]
fn the_joint_pd_nominal_drives_the_arm_to_its_joint_targets() {
    // No obstacle in the way: the joint-space PD alone, through the derived model.
    let scn = scenario(
        "arm.toml",
        "two_link_arm.xml",
        &[
            "mjcf.nominal=\"joint-pd\"",
            "mjcf.q_target=[0.5, 0.8]",
            "obstacles=[{kind=\"circle\", name=\"obstacle_0\", centre=[-1.5, -1.5], radius=0.1}]",
            // A goal the site never reaches: the episode runs its full duration.
            "goal.state=[5.0, 5.0]",
            "duration_secs=6.0",
        ],
    );
    let shared = load_model(&scn).unwrap();
    struct Last(Vec<f64>);
    impl drcbf_sim::episode::Observer for Last {
        fn on_step(&mut self, v: &drcbf_sim::episode::StepView<'_>) {
            self.0 = v.state.to_vec();
        }
    }
    let mut last = Last(Vec::new());
    let s = run_episode(&scn, FilterKind::Cbf, "cbf", &shared, &mut last).unwrap();
    assert_eq!(s.outcome, Outcome::Timeout, "{s:?}");
    let q = &last.0;
    assert!(
        (q[0] - 0.5).abs() < 1e-3 && (q[1] - 0.8).abs() < 1e-3,
        "joints at {q:?}"
    );
}

#[test]
fn mjcf_scenarios_refuse_what_they_do_not_support_in_one_line() {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../drcbf-core/scenarios/arm.toml");
    let err = |set: &[&str]| {
        let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
        Scenario::from_file(&path, &set).unwrap_err().to_string()
    };
    let e = err(&["qp.objective=\"clf\""]);
    assert!(e.contains("min-norm objective"), "{e}");
    let e = err(&[
        "obstacles=[{kind=\"uncertain-centre\", name=\"o\", centre=[1.0, 1.0], radius=0.2}]",
    ]);
    assert!(
        e.contains("spheres (x, y, z) or half-planes on its guarded point"),
        "{e}"
    );
    let e = err(&["goal.state=[1.0, 2.0, 3.0, 4.0]"]);
    assert!(
        e.contains("(x, y) or (x, y, z) of its guarded point"),
        "{e}"
    );
    let e = err(&["initial_state=[0.0]"]);
    assert!(e.contains("(qpos, qvel)"), "{e}");
    // A sphere is for a robot with a 3-D point.
    let dubins = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../drcbf-core/scenarios/dubins.toml");
    let e = Scenario::from_file(
        &dubins,
        &[
            "obstacles=[{kind=\"sphere\", name=\"o\", centre=[1.0, 1.0, 0.5], radius=0.2}]"
                .to_string(),
        ],
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("3-D position"), "{e}");
    let e = err(&["robot=\"unicycle\""]);
    assert!(e.contains("needs robot = \"mjcf\""), "{e}");
    // The physics layer: a site the model does not have, a model of another size.
    let scn = scenario("arm.toml", "two_link_arm.xml", &["mjcf.site=\"wrist\""]);
    let shared = load_model(&scn).unwrap();
    let e = run_episode(&scn, FilterKind::Cbf, "cbf", &shared, &mut NoObserver)
        .unwrap_err()
        .to_string();
    // The error names what there is to choose from.
    assert!(
        e.contains("no site `wrist`") && e.contains("its sites: ee"),
        "{e}"
    );
    let scn = scenario(
        "arm.toml",
        "two_link_arm.xml",
        &["initial_state=[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]"],
    );
    let e = match load_model(&scn) {
        Ok(shared) => run_episode(&scn, FilterKind::Cbf, "cbf", &shared, &mut NoObserver)
            .unwrap_err()
            .to_string(),
        Err(e) => e.to_string(),
    };
    assert!(e.contains("state"), "{e}");
}

#[test]
fn a_robot_of_another_state_length_is_refused_naming_it() {
    // The quadrotor's MJCF has a free joint: (qpos, qvel) has 7 + 6 entries, not the
    // point mass's 4.
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../drcbf-core/scenarios/point-mass.toml");
    let set = vec![
        format!("model=\"{}\"", drcbf_testkit::model_path("quadrotor.xml")),
        "mjcf.site=\"centre\"".to_string(),
    ];
    let scn = Scenario::from_file(&path, &set).unwrap();
    let e = match load_model(&scn) {
        Ok(shared) => run_episode(&scn, FilterKind::Cbf, "cbf", &shared, &mut NoObserver)
            .unwrap_err()
            .to_string(),
        Err(e) => e.to_string(),
    };
    assert!(e.contains("state") && e.contains("13"), "{e}");
}

#[test]
fn the_controller_can_model_the_arm_with_its_own_mjcf() {
    // The world's arm as shipped; the controller's file with a heavier link 1: the
    // derived models differ, so do the inputs, and the episode still ends at the goal.
    let world = std::fs::read_to_string(drcbf_testkit::model_path("two_link_arm.xml")).unwrap();
    let heavier = world.replace(
        r#"<inertial pos="0.5 0 0" mass="1.0""#,
        r#"<inertial pos="0.5 0 0" mass="1.3""#,
    );
    assert_ne!(heavier, world, "the edit applied");
    let dir = drcbf_testkit::scratch!("mjcf-controller-model");
    let ctrl = dir.join("arm_controller.xml");
    std::fs::write(&ctrl, heavier).unwrap();
    let base = scenario("arm.toml", "two_link_arm.xml", &[]);
    let own = scenario(
        "arm.toml",
        "two_link_arm.xml",
        &[&format!("mjcf.controller_model=\"{}\"", ctrl.display())],
    );
    let a = run(&base, FilterKind::HoDrCbfExact);
    let b = run(&own, FilterKind::HoDrCbfExact);
    assert_eq!(b.outcome, Outcome::Goal, "{b:?}");
    assert_eq!(b.collision_steps, 0);
    assert_ne!(
        a.control_effort, b.control_effort,
        "the controller's model is used"
    );
    // A controller model of another size is refused, naming both files.
    let one_joint = dir.join("one_joint.xml");
    std::fs::write(
        &one_joint,
        r#"<mujoco><worldbody><body><joint name="q" type="hinge" axis="0 0 1"/>
           <geom type="sphere" size="0.1" mass="1"/><site name="ee"/></body></worldbody>
           <actuator><motor joint="q" ctrlrange="-1 1"/></actuator></mujoco>"#,
    )
    .unwrap();
    let bad = scenario(
        "arm.toml",
        "two_link_arm.xml",
        &[&format!(
            "mjcf.controller_model=\"{}\"",
            one_joint.display()
        )],
    );
    let shared = load_model(&bad).unwrap();
    let e = run_episode(&bad, FilterKind::Cbf, "cbf", &shared, &mut NoObserver)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("one_joint.xml") && e.contains("has state 2"),
        "{e}"
    );
}

#[test]
fn a_scenario_file_finds_its_models_beside_it() {
    // The shipped files name `../models/…`: not there from this crate's folder (the
    // tests' working folder), so it is read beside the scenario file.
    for name in ["point-mass.toml", "arm.toml"] {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../drcbf-core/scenarios")
            .join(name);
        let scn = Scenario::from_file(&path, &[]).unwrap();
        assert!(std::path::Path::new(&scn.model).is_file(), "{}", scn.model);
        load_model(&scn).unwrap();
    }
}

/// The shipped 3-D quadrotor at `seed`.
fn quadrotor(seed: u64) -> Scenario {
    scenario(
        "quadrotor.toml",
        "quadrotor.xml",
        &[&format!("seed={seed}")],
    )
}

/// The summary's per-row counts: one per obstacle, a slack on some row at every
/// relaxed step, and the filter's rows active somewhere along a run that had to steer.
fn rows_account_for_the_relaxed_steps(s: &EpisodeSummary) {
    let names: Vec<&str> = s.rows.iter().map(|r| r.name.as_str()).collect();
    assert_eq!(names, ["obstacle_0", "obstacle_1"], "{:?}", s.rows);
    let relaxed: usize = s.rows.iter().map(|r| r.relaxed_steps).sum();
    assert!(
        relaxed >= s.relaxed_steps as usize,
        "{:?} vs {}",
        s.rows,
        s.relaxed_steps
    );
    for r in &s.rows {
        assert!(
            r.relaxed_steps <= s.steps && r.active_steps <= s.steps,
            "{r:?}"
        );
        assert_eq!(r.relaxed_steps > 0, r.max_slack > 0.0, "{r:?}");
    }
    assert!(s.rows.iter().any(|r| r.active_steps > 0), "{:?}", s.rows);
}

#[test]
fn the_quadrotor_flies_past_the_spheres_with_the_dr_filter() {
    // The unfiltered quadrotor flies into the first sphere; the vanilla CBF passes
    // under it at its rim, with steps whose true violation probability exceeds
    // 1 − α; the high-order DR-CBF reaches the goal with none, on every seed.
    let none = run(&quadrotor(1), FilterKind::None);
    assert_eq!(none.outcome, Outcome::Collision, "{none:?}");
    assert!(
        none.rows
            .iter()
            .all(|r| r.active_steps == 0 && r.relaxed_steps == 0),
        "{:?}",
        none.rows
    );
    for seed in 1..=5 {
        let scn = quadrotor(seed);
        let cbf = run(&scn, FilterKind::Cbf);
        let dr = run(&scn, FilterKind::HoDrCbfExact);
        for s in [&cbf, &dr] {
            assert_eq!(s.outcome, Outcome::Goal, "seed {seed}: {s:?}");
            assert_eq!(s.collision_steps, 0, "seed {seed}: {s:?}");
            rows_account_for_the_relaxed_steps(s);
        }
        assert!(cbf.steps_violating > 0, "seed {seed}: {cbf:?}");
        assert_eq!(dr.steps_violating, 0, "seed {seed}: {dr:?}");
        assert!(dr.max_p_violation <= 0.05, "seed {seed}: {dr:?}");
        assert!(
            dr.min_clearance_m > cbf.min_clearance_m + 0.03,
            "seed {seed}: DR {} vs CBF {}",
            dr.min_clearance_m,
            cbf.min_clearance_m
        );
        eprintln!(
            "quadrotor seed {seed}: cbf clearance {:.4} m, {} steps > 1 − α (max P_true {:.4}); ho-dr-cbf clearance {:.4} m, max P_true {:.4}, goal at {:?} s",
            cbf.min_clearance_m,
            cbf.steps_violating,
            cbf.max_p_violation,
            dr.min_clearance_m,
            dr.max_p_violation,
            dr.time_to_goal_secs
        );
    }
}

#[test]
fn a_filtered_quadrotor_episode_replays_bit_for_bit_through_mujoco() {
    // The states the episode read and the inputs its filter chose, replayed on a fresh
    // data of the simulated model with mj_step alone: the same states, bit for bit.
    let scn = quadrotor(1);
    let shared = load_model(&scn).unwrap();
    #[derive(Default)]
    struct Trace(Vec<(Vec<f64>, Vec<f64>)>);
    impl drcbf_sim::episode::Observer for Trace {
        fn on_step(&mut self, v: &drcbf_sim::episode::StepView<'_>) {
            self.0.push((v.state.to_vec(), v.diag.u.clone()));
        }
    }
    let mut trace = Trace::default();
    let s = run_episode(
        &scn,
        FilterKind::HoDrCbfExact,
        "ho-dr-cbf",
        &shared,
        &mut trace,
    )
    .unwrap();
    assert_eq!(s.outcome, Outcome::Goal, "{s:?}");
    let substeps = shared.substeps_for(scn.control_dt_secs).unwrap();
    let model = std::sync::Arc::clone(shared.model());
    let (nq, nu) = (model.nq() as usize, model.nu() as usize);
    let range = model.actuator_ctrlrange().to_vec();
    let mut d = mujoco_rs::prelude::MjData::new(model);
    d.qpos_mut().copy_from_slice(&scn.initial_state[..nq]);
    d.qvel_mut().copy_from_slice(&scn.initial_state[nq..]);
    d.forward();
    let mut replayed = 0;
    for (k, (state, u)) in trace.0.iter().enumerate() {
        let now: Vec<f64> = d.qpos().iter().chain(d.qvel()).copied().collect();
        assert!(
            now.iter()
                .zip(state)
                .all(|(a, b)| a.to_bits() == b.to_bits()),
            "step {k}: replayed {now:?}, episode {state:?}"
        );
        for a in 0..nu {
            d.ctrl_mut()[a] = u[a].clamp(range[a][0], range[a][1]);
        }
        for _ in 0..substeps {
            d.step();
        }
        replayed += 1;
    }
    eprintln!("quadrotor: {replayed} steps replayed bit for bit ({substeps} substeps each)");
    assert!(replayed > 100);
}

/// The shipped quadrotor with its guarded point `[mjcf] site = "centre"` replaced by
/// `line` (written beside a scratch copy of the file).
fn quadrotor_with_point(line: &str, extra: &[&str]) -> Scenario {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../drcbf-core/scenarios/quadrotor.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let edited = text.replace("site = \"centre\"", line);
    assert_ne!(edited, text, "the edit applied");
    let dir = drcbf_testkit::scratch!("quadrotor-point");
    let file = dir.join(format!("{}.toml", line.len()));
    std::fs::write(&file, edited).unwrap();
    let mut set = vec![format!(
        "model=\"{}\"",
        drcbf_testkit::model_path("quadrotor.xml")
    )];
    set.extend(extra.iter().map(|s| s.to_string()));
    Scenario::from_file(&file, &set).unwrap()
}

#[test]
fn the_guarded_point_can_be_a_body_or_a_geom() {
    // The site `centre`, the body's origin and the hub geom's centre are one point:
    // the same episode, to the bit; an unknown body is refused listing the bodies.
    let site = run(&quadrotor(1), FilterKind::Cbf);
    for line in ["body = \"quadrotor\"", "geom = \"hub\""] {
        let scn = quadrotor_with_point(line, &["mjcf.point_radius_m=0.22"]);
        let s = run(&scn, FilterKind::Cbf);
        assert_eq!(s.outcome, site.outcome, "{line}");
        assert_eq!(
            s.min_clearance_m.to_bits(),
            site.min_clearance_m.to_bits(),
            "{line}"
        );
        assert_eq!(s.steps_violating, site.steps_violating, "{line}");
        assert_eq!(
            s.control_effort.to_bits(),
            site.control_effort.to_bits(),
            "{line}"
        );
    }
    let scn = quadrotor_with_point("body = \"frame\"", &[]);
    let shared = load_model(&scn).unwrap();
    let e = run_episode(&scn, FilterKind::Cbf, "cbf", &shared, &mut NoObserver)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("no body `frame`") && e.contains("quadrotor"),
        "{e}"
    );
}
