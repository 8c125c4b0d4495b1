//! The geometry barrier in the closed loop: `scenarios/arm-link.toml`, a two-link arm
//! whose end effector's path to the goal is clear while its forearm sweeps through a
//! small sphere. Unfiltered, and with the site-only circle barrier of
//! `scenarios/arm-link-site.toml`, a link hits the obstacle (the end effector stays
//! clear); the high-order DR filter on the geometry barrier keeps every link clear.

use drcbf_core::filter::FilterKind;
use drcbf_core::scenario::Scenario;
use drcbf_sim::episode::{
    build_barriers, load_model, run_episode, EpisodeSummary, NoObserver, Outcome,
};

fn scenario(name: &str, extra: &[&str]) -> Scenario {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../drcbf-core/scenarios")
        .join(name);
    let mut set = vec![format!(
        "model=\"{}\"",
        drcbf_testkit::model_path("arm_links.xml")
    )];
    set.extend(extra.iter().map(|s| s.to_string()));
    Scenario::from_file(&path, &set).unwrap()
}

fn run(scn: &Scenario, kind: FilterKind) -> EpisodeSummary {
    let shared = load_model(scn).unwrap();
    run_episode(scn, kind, kind.as_str(), &shared, &mut NoObserver).unwrap()
}

#[test]
fn a_link_hits_unless_the_geometry_barrier_guards_it() {
    let scn = scenario("arm-link.toml", &[]);
    let none = run(&scn, FilterKind::None);
    assert_eq!(none.outcome, Outcome::Collision, "{none:?}");
    // The hand alone never comes near: the same run measured on the hand only.
    let hand = scenario(
        "arm-link.toml",
        &["obstacles=[{kind='geometry', name='post', shape='sphere', centre=[1.0, 0.56, 0.0], radius=0.06, robot_geoms=['hand']}]"],
    );
    let hand_none = run(&hand, FilterKind::None);
    assert_eq!(hand_none.outcome, Outcome::Collision);
    assert!(
        // Measured: 0.041 m at its nearest (the run ends with the forearm's contact).
        hand_none.min_clearance_m > 0.03,
        "the hand came within {} m: the collision is not a link's",
        hand_none.min_clearance_m
    );
    // The site-only filters keep the end effector clear and let the forearm hit.
    let site = scenario("arm-link-site.toml", &[]);
    for kind in [FilterKind::None, FilterKind::Cbf, FilterKind::HoDrCbfExact] {
        let s = run(&site, kind);
        assert_eq!(s.outcome, Outcome::Collision, "site-only {kind:?}: {s:?}");
        assert!(
            s.min_clearance_m > 0.0,
            "site-only {kind:?}: the end effector itself hit"
        );
    }
    // The geometry barrier's DR filter: no contact, no step above 1 − α.
    let dr = run(&scn, FilterKind::HoDrCbfExact);
    eprintln!(
        "arm-link: none collides at {:.3} s; ho-dr-cbf {:?}, clearance {:.4} m, max P_true {:.2e}, {} steps > 1 − α, {} relaxed",
        none.sim_time_secs, dr.outcome, dr.min_clearance_m, dr.max_p_violation, dr.steps_violating, dr.relaxed_steps
    );
    assert_eq!(dr.collision_steps, 0, "{dr:?}");
    assert_ne!(dr.outcome, Outcome::Collision, "{dr:?}");
    assert_eq!(dr.steps_violating, 0, "{dr:?}");
    assert!(dr.max_p_violation <= 0.05, "{dr:?}");
    assert!(dr.min_clearance_m > 0.02, "{dr:?}");
}

#[test]
fn the_geometry_obstacles_are_the_worlds_obstacles_and_the_barriers_rows() {
    let scn = scenario(
        "arm-link.toml",
        &["obstacles=[{kind='geometry', name='ball', shape='sphere', centre=[1.0, 0.56, 0.0], radius=0.06, robot_geoms='all'}, {kind='geometry', name='rod', shape='capsule', from=[-0.5, 0.8, -0.1], to=[-0.4, 0.9, 0.1], radius=0.04, robot_geoms=['forearm']}, {kind='geometry', name='crate', shape='box', centre=[0.2, -1.2, 0.0], half_sizes=[0.1, 0.2, 0.1], yaw=0.5, robot_geoms='all', margin=0.05}, {kind='circle', name='pillar', centre=[-1.2, -0.4], radius=0.1}]"],
    );
    let shared = load_model(&scn).unwrap();
    // Every placed geom is one of the world's obstacles (in the model's geom order:
    // pillars first), so its contacts count as collisions.
    let mut names: Vec<&str> = shared.obstacles().iter().map(|o| o.name.as_str()).collect();
    names.sort_unstable();
    assert_eq!(names, ["ball", "crate", "pillar", "rod"]);
    let barriers = build_barriers(&scn, &shared).unwrap();
    let rows: Vec<&str> = barriers.iter().map(|b| b.name()).collect();
    assert_eq!(rows, ["ball", "rod", "crate", "pillar"]);
    // At the initial state, h = margin − d of MuJoCo's world model.
    let x = &scn.initial_state;
    let h_crate = barriers[2].value(x, &[0.0]);
    assert!(h_crate < 0.0 && h_crate > -3.0, "{h_crate}");
    // Refused elsewhere, naming the obstacle.
    let e = Scenario::builtin(
        "dubins",
        &["obstacles=[{kind='geometry', name='wall', shape='sphere', centre=[1.0, 0.5, 0.0], radius=0.1, robot_geoms='all'}]".to_owned()],
    )
    .expect_err("refused");
    assert!(
        e.to_string().contains("wall") && e.to_string().contains("robot = \"mjcf\""),
        "{e}"
    );
    let e = Scenario::from_file(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../drcbf-core/scenarios/arm-link.toml"),
        &["obstacles=[{kind='geometry', name='both', shape='sphere', obstacle_geom='base', centre=[1.0, 0.5, 0.0], radius=0.1, robot_geoms='all'}]".to_owned()],
    )
    .expect_err("refused");
    assert!(
        e.to_string().contains("both") && e.to_string().contains("not both"),
        "{e}"
    );
    // An MJCF's own world geom as the obstacle; a placeholder name refused.
    let own = scenario(
        "arm-link.toml",
        &["obstacles=[{kind='geometry', name='base_guard', obstacle_geom='base', robot_geoms=['forearm'], margin=0.01}]"],
    );
    let shared = load_model(&own).unwrap();
    assert_eq!(shared.obstacles()[0].name, "base");
    let b = build_barriers(&own, &shared).unwrap();
    assert_eq!(b[0].name(), "base_guard");
    // With the controller's own MJCF (`mjcf.controller_model`) the obstacles are
    // placed in it too: the same rows, the same values.
    let model = drcbf_testkit::model_path("arm_links.xml");
    let own_ctrl = scenario(
        "arm-link.toml",
        &[&format!("mjcf.controller_model=\"{model}\"")],
    );
    let shared = load_model(&own_ctrl).unwrap();
    let rows = build_barriers(&own_ctrl, &shared).unwrap();
    let plain = scenario("arm-link.toml", &[]);
    let plain_rows = build_barriers(&plain, &load_model(&plain).unwrap()).unwrap();
    let x = [0.1, 0.9, 0.0, 0.0];
    assert_eq!(rows[0].value(&x, &[0.0]), plain_rows[0].value(&x, &[0.0]));
    // One row per link on one obstacle: a later entry names the placed shape.
    let per_link = scenario(
        "arm-link.toml",
        &["obstacles=[{kind='geometry', name='post_upper', shape='sphere', centre=[1.0, 0.56, 0.0], radius=0.06, robot_geoms=['upper_arm']}, {kind='geometry', name='post_fore', obstacle_geom='post_upper', robot_geoms=['forearm']}]"],
    );
    let shared = load_model(&per_link).unwrap();
    assert_eq!(shared.obstacles().len(), 1);
    let rows = build_barriers(&per_link, &shared).unwrap();
    let names: Vec<&str> = rows.iter().map(|b| b.name()).collect();
    assert_eq!(names, ["post_upper", "post_fore"]);
    assert_ne!(rows[0].value(&x, &[0.0]), rows[1].value(&x, &[0.0]));
    let bad = scenario(
        "arm-link.toml",
        &["obstacles=[{kind='geometry', name='x', obstacle_geom='obstacle_7', robot_geoms='all'}]"],
    );
    let e = load_model(&bad).expect_err("refused").to_string();
    assert!(e.contains("obstacle_7") && e.contains("placeholder"), "{e}");
}
