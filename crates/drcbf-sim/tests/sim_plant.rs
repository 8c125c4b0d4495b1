//! The MuJoCo plant: loading and validation errors, parameters read from the MJCF,
//! clamping, contacts, external forces, obstacle injection, scene geoms, threads.

use drcbf_core::dynamics::QuadcopterParams;
use drcbf_sim::{
    place_obstacles, GeomType, ModelLoader, ObstacleSpec, Plant, Robot, SharedModel, SimError,
};
use drcbf_testkit::model_path;
use mujoco_rs::prelude::MjSpec;

fn unicycle() -> SharedModel {
    SharedModel::from_path(model_path("unicycle.xml")).expect("unicycle model loads")
}

fn quadcopter() -> SharedModel {
    SharedModel::from_path(model_path("planar_quadcopter.xml")).expect("quadcopter model loads")
}

/// A minimal quadcopter MJCF; `joints`, `sites` and `actuators` are spliced in.
fn tiny_quad(joints: &str, sites: &str, actuators: &str) -> String {
    format!(
        r#"<mujoco><option timestep="0.001" integrator="RK4"/>
  <worldbody><body name="robot">{joints}
    <inertial pos="0 0 0" mass="1" diaginertia="0.01 0.02 0.01"/>
    <geom type="box" size="0.2 0.02 0.02"/>{sites}</body></worldbody>
  <actuator>{actuators}</actuator></mujoco>"#
    )
}

const QUAD_JOINTS: &str = r#"<joint name="x" type="slide" axis="1 0 0"/>
    <joint name="y" type="slide" axis="0 0 1"/><joint name="theta" axis="0 1 0"/>"#;
const QUAD_SITES: &str =
    r#"<site name="rotor_r" pos="-0.25 0 0"/><site name="rotor_l" pos="0.25 0 0"/>"#;
const QUAD_ACTUATORS: &str = r#"<motor name="thrust_r" site="rotor_r" gear="0 0 1 0 0 0" ctrlrange="0 8"/>
    <motor name="thrust_l" site="rotor_l" gear="0 0 1 0 0 0" ctrlrange="0 8"/>"#;

#[test]
fn shipped_models_load_with_their_parameters() {
    let q = quadcopter();
    assert_eq!(q.kind(), Robot::PlanarQuadcopter);
    let p = q.quadcopter_params().expect("params");
    assert_eq!(
        (
            p.mass_kg(),
            p.inertia_kgm2(),
            p.arm_length_m(),
            p.thrust_max_n()
        ),
        (0.5, 0.005, 0.2, 10.0)
    );
    assert!((p.gravity_mps2() - 9.81).abs() < 1e-12);
    assert_eq!(q.obstacles().len(), 4);
    assert!(matches!(
        q.unicycle_params(),
        Err(SimError::WrongKind { .. })
    ));

    let u = unicycle();
    assert_eq!(u.kind(), Robot::Unicycle);
    let up = u.unicycle_params().expect("params");
    assert_eq!(up.input_lo(), [-2.0, -2.0, -3.0]);
    assert_eq!(up.input_hi(), [2.0, 2.0, 3.0]);
    let lag = u.unicycle_servo_lag().expect("servo lag");
    assert!((lag.translation_secs - 0.05).abs() < 1e-12 && (lag.yaw_secs - 0.05).abs() < 1e-12);
    let o = &u.obstacles()[0];
    assert_eq!(o.name, "obstacle_0");
    assert_eq!((o.centre, o.radius_m), ([1.5, 1.5], 0.5));
    assert!(matches!(
        u.quadcopter_params(),
        Err(SimError::WrongKind { .. })
    ));
}

#[test]
fn quadcopter_obstacles_are_circles_in_the_x_z_plane() {
    let q = quadcopter();
    let centres: Vec<[f64; 2]> = q.obstacles().iter().map(|o| o.centre).collect();
    let r = std::f64::consts::SQRT_2;
    let expect = [[r, r], [-r, r], [-r, -r], [r, -r]];
    for (c, e) in centres.iter().zip(expect) {
        assert!(
            (c[0] - e[0]).abs() < 1e-9 && (c[1] - e[1]).abs() < 1e-9,
            "{c:?} vs {e:?}"
        );
    }
    let plant = q.spawn().expect("plant");
    let views = plant.geoms();
    let ob = views
        .iter()
        .find(|g| g.info.name.as_deref() == Some("obstacle_1"))
        .expect("obstacle_1");
    // World position (−√2, 0, √2); the cylinder axis (third column of xmat) along ±y.
    assert!((ob.pos[0] + r).abs() < 1e-9 && ob.pos[1].abs() < 1e-9 && (ob.pos[2] - r).abs() < 1e-9);
    assert!(
        (ob.mat[5].abs() - 1.0).abs() < 1e-9,
        "axis column {:?}",
        [ob.mat[2], ob.mat[5], ob.mat[8]]
    );
    assert_eq!(ob.info.shape, GeomType::Cylinder);
    assert_eq!(
        ob.info.size[1], 0.25,
        "half-height from the obstacle default class"
    );
}

#[test]
fn missing_joint_actuator_or_site_is_named() {
    let no_theta = tiny_quad(
        r#"<joint name="x" type="slide" axis="1 0 0"/><joint name="y" type="slide" axis="0 0 1"/>"#,
        QUAD_SITES,
        QUAD_ACTUATORS,
    );
    let e = ModelLoader::xml(&no_theta, "no_theta.xml")
        .build()
        .expect_err("no theta");
    assert!(
        matches!(&e, SimError::Missing { element: "joint", name, .. } if name == "theta"),
        "{e}"
    );
    assert!(
        e.to_string().contains("`theta`") && e.to_string().contains("no_theta.xml"),
        "{e}"
    );

    let no_l = tiny_quad(
        QUAD_JOINTS,
        QUAD_SITES,
        r#"<motor name="thrust_r" site="rotor_r" gear="0 0 1 0 0 0" ctrlrange="0 8"/>"#,
    );
    let e = ModelLoader::xml(&no_l, "m")
        .build()
        .expect_err("no thrust_l");
    assert!(e.to_string().contains("actuator `thrust_l`"), "{e}");

    let e = ModelLoader::xml("<mujoco><worldbody><body><joint name=\"x\" type=\"slide\"/><geom size=\"0.1\"/></body></worldbody></mujoco>", "plain").build()
    .expect_err("unknown robot");
    assert!(matches!(e, SimError::UnknownRobot { .. }), "{e}");

    // Explicit kind: a unicycle model without site `base`.
    let e = ModelLoader::xml(r#"<mujoco><worldbody><body><joint name="x" type="slide" axis="1 0 0"/>
          <joint name="y" type="slide" axis="0 1 0"/><joint name="theta" axis="0 0 1"/>
          <geom type="box" size="0.1 0.1 0.1"/></body></worldbody>
          <actuator><motor name="vx" joint="x" ctrlrange="-1 1"/><motor name="vy" joint="y" ctrlrange="-1 1"/>
          <motor name="omega" joint="theta" ctrlrange="-1 1"/></actuator></mujoco>"#, "nobase").kind(Robot::Unicycle).build()
    .expect_err("no base site");
    assert!(e.to_string().contains("site `base`"), "{e}");
}

#[test]
fn wrong_joint_axis_or_rotor_side_is_rejected() {
    let bad_axis = tiny_quad(
        r#"<joint name="x" type="slide" axis="1 0 0"/><joint name="y" type="slide" axis="0 0 1"/>
        <joint name="theta" axis="0 0 1"/>"#,
        QUAD_SITES,
        QUAD_ACTUATORS,
    );
    let e = ModelLoader::xml(&bad_axis, "m").build().expect_err("axis");
    assert!(
        e.to_string().contains("joint `theta`") && e.to_string().contains("axis"),
        "{e}"
    );

    // rotor_r at +L would flip the sign of θ̈ relative to eq. Quadkinematics.
    let swapped = tiny_quad(
        QUAD_JOINTS,
        r#"<site name="rotor_r" pos="0.25 0 0"/><site name="rotor_l" pos="-0.25 0 0"/>"#,
        QUAD_ACTUATORS,
    );
    let e = ModelLoader::xml(&swapped, "m")
        .build()
        .expect_err("swapped rotors");
    assert!(e.to_string().contains("site `rotor_r`"), "{e}");

    let ok = tiny_quad(QUAD_JOINTS, QUAD_SITES, QUAD_ACTUATORS);
    let p = ModelLoader::xml(&ok, "m")
        .build()
        .expect("valid")
        .quadcopter_params()
        .expect("params");
    assert_eq!(
        (
            p.mass_kg(),
            p.inertia_kgm2(),
            p.arm_length_m(),
            p.thrust_max_n()
        ),
        (1.0, 0.02, 0.25, 8.0)
    );
}

#[test]
fn malformed_mjcf_reports_path_and_mujocos_message() {
    let dir = std::env::temp_dir().join(format!("drcbf-sim-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("broken.xml");
    std::fs::write(&path, "<mujoco><worldbody><body></worldbody></mujoco>").expect("write");
    let e = SharedModel::from_path(&path).expect_err("malformed");
    let msg = e.to_string();
    match &e {
        SimError::Load {
            source_name,
            message,
        } => {
            assert!(source_name.contains("broken.xml"));
            assert!(!message.is_empty());
        }
        other => panic!("expected Load, got {other:?}"),
    }
    assert!(
        msg.contains("broken.xml") && msg.to_lowercase().contains("xml"),
        "{msg}"
    );

    let missing = dir.join("does_not_exist.xml");
    let e = SharedModel::from_path(&missing).expect_err("missing file");
    assert!(e.to_string().contains("does_not_exist.xml"), "{e}");
    let e = ModelLoader::path(&missing)
        .obstacles(&[])
        .build()
        .expect_err("missing file");
    assert!(matches!(e, SimError::Io { .. }), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn controls_are_clamped_to_ctrlrange_and_reported() {
    let mut plant = quadcopter().spawn().expect("plant");
    let r = plant.set_control(&[12.0, 3.0]).expect("finite");
    assert_eq!(r.applied, vec![10.0, 3.0]);
    assert_eq!(r.clamped, vec![true, false]);
    assert!(r.saturated);
    let r = plant.set_control(&[-1.0, 2.0]).expect("finite");
    assert_eq!((r.applied[0], r.clamped[0], r.saturated), (0.0, true, true));
    let r = plant.set_control(&[2.0, 2.0]).expect("finite");
    assert!(!r.saturated);
    assert_eq!(plant.data().ctrl(), &[2.0, 2.0]);
    assert!(matches!(
        plant.set_control(&[f64::NAN, 1.0]),
        Err(SimError::NonFinite { index: 0, .. })
    ));
    assert!(matches!(
        plant.set_control(&[1.0]),
        Err(SimError::Length {
            expected: 2,
            got: 1,
            ..
        })
    ));

    let mut u = unicycle().spawn().expect("plant");
    let r = u.set_control(&[5.0, -5.0, 1.0]).expect("finite");
    assert_eq!(r.applied, vec![2.0, -2.0, 1.0]);
    assert_eq!(r.clamped, vec![true, true, false]);
}

#[test]
fn reset_and_state_round_trip() {
    let mut q = quadcopter().spawn().expect("plant");
    let s = [0.3, -0.2, 0.1, 0.5, -0.4, 0.2];
    q.reset(&s).expect("reset");
    assert_eq!(q.state().as_slice(), &s);
    assert_eq!(q.time_secs(), 0.0);
    assert!(matches!(
        q.reset(&[0.0; 3]),
        Err(SimError::Length { expected: 6, .. })
    ));
    assert!(matches!(
        q.reset(&[0.0, 0.0, f64::INFINITY, 0.0, 0.0, 0.0]),
        Err(SimError::NonFinite { index: 2, .. })
    ));

    let mut u = unicycle().spawn().expect("plant");
    u.reset(&[1.0, 2.0, 0.5]).expect("reset");
    assert_eq!(u.state().as_slice(), &[1.0, 2.0, 0.5]);
    let p = u.robot_position_world();
    assert!((p[0] - 1.0).abs() < 1e-12 && (p[1] - 2.0).abs() < 1e-12);
}

/// Site transmission: `vx` commands the body-frame forward velocity. Facing +y (θ = π/2),
/// a forward command moves the car along world +y, and `vy` (body left) along world −x.
#[test]
fn unicycle_servos_track_body_frame_velocities() {
    let mut u = unicycle().spawn().expect("plant");
    u.reset(&[0.0, 0.0, std::f64::consts::FRAC_PI_2])
        .expect("reset");
    u.set_control(&[1.0, 0.5, 0.0]).expect("control");
    u.step(500).expect("1 s"); // 20 lag time constants
    let v = u.joint_velocity();
    assert!(
        (v[0] + 0.5).abs() < 1e-3 && (v[1] - 1.0).abs() < 1e-3 && v[2].abs() < 1e-6,
        "{v:?}"
    );
}

#[test]
fn driving_into_an_obstacle_is_reported_as_contact() {
    let shared = ModelLoader::path(model_path("unicycle.xml"))
        .obstacles(&[
            ObstacleSpec::numbered(0, [1.0, 0.0], 0.3),
            ObstacleSpec::numbered(1, [-3.0, 3.0], 0.3),
        ])
        .build()
        .expect("loads with obstacles");
    assert_eq!(shared.obstacles().len(), 2);
    assert_eq!(shared.obstacles()[0].centre, [1.0, 0.0]);
    let mut plant = shared.spawn().expect("plant");
    plant.reset(&[0.0, 0.0, 0.0]).expect("reset");
    let mut first_contact = None;
    for k in 0..100 {
        let (_, step) = plant.advance(&[1.0, 0.0, 0.0], 10).expect("step");
        if step.collided() && first_contact.is_none() {
            first_contact = Some((k, step.contacts.clone()));
        }
    }
    let (k, contacts) = first_contact.expect("the car hits obstacle_0");
    assert_eq!(contacts.len(), 1);
    assert_eq!(contacts[0].obstacle_name, "obstacle_0");
    // The chassis front (x + 0.15) meets the cylinder (x = 0.7) after ≈ 0.55 s + lag 0.05 s.
    let t = (k + 1) as f64 * 0.02;
    assert!((0.5..0.75).contains(&t), "first contact at {t} s");
    let robot_geom = &shared.geoms()[contacts[0].robot_geom];
    assert_eq!(robot_geom.name.as_deref(), Some("chassis"));
    // The car is stopped by the obstacle, not passing through it.
    assert!(plant.state()[0] < 0.7, "x = {}", plant.state()[0]);
    assert!(!plant.contacts().is_empty() && plant.contacts()[0].penetration_m >= 0.0);
}

/// The quadcopter at rest at the origin with both rotors at hover thrust.
fn hovering_quadcopter() -> (QuadcopterParams, Plant) {
    let q = quadcopter();
    let p = q.quadcopter_params().expect("params");
    let mut plant = q.spawn().expect("plant");
    plant.reset(&[0.0; 6]).expect("reset");
    let hover = p.hover_thrust_n();
    plant.set_control(&[hover, hover]).expect("control");
    (p, plant)
}

#[test]
fn external_force_pushes_the_quadcopter() {
    let (_, mut plant) = hovering_quadcopter();
    plant.set_planar_force([1.0, 0.0]).expect("force");
    assert_eq!(plant.external_wrench().0, [1.0, 0.0, 0.0]);
    plant.step(1000).expect("1 s");
    // x = F t² / (2 m) = 1 / (2 · 0.5) = 1 m; hover keeps y at 0.
    let s = plant.state();
    assert!(
        (s[0] - 1.0).abs() < 1e-6 && s[1].abs() < 1e-6 && s[2].abs() < 1e-9,
        "{s}"
    );
    plant.clear_external_wrench();
    plant.step(100).expect("0.1 s");
    assert!((plant.state()[3] - 2.0).abs() < 1e-6, "coasts at 2 m/s");
    assert!(plant
        .set_external_wrench([f64::NAN, 0.0, 0.0], [0.0; 3])
        .is_err());
}

#[test]
fn scene_geoms_are_exposed_with_poses() {
    let shared = unicycle();
    let mut plant = shared.spawn().expect("plant");
    plant.reset(&[0.5, -0.5, 0.3]).expect("reset");
    let geoms = plant.geoms();
    assert_eq!(geoms.len(), shared.model().ngeom() as usize);
    let floor = geoms
        .iter()
        .find(|g| g.info.name.as_deref() == Some("floor"))
        .expect("floor");
    assert_eq!(floor.info.shape, GeomType::Plane);
    assert!(!floor.info.collides && !floor.info.is_robot && !floor.info.is_obstacle);
    let chassis = geoms
        .iter()
        .find(|g| g.info.name.as_deref() == Some("chassis"))
        .expect("chassis");
    assert!(chassis.info.is_robot && chassis.info.collides);
    assert_eq!(chassis.info.shape, GeomType::Cylinder);
    assert!(
        (shared.robot_radius_m() - 0.1).abs() < 1e-12,
        "round chassis of radius 0.1"
    );
    assert!((chassis.pos[0] - 0.5).abs() < 1e-12 && (chassis.pos[1] + 0.5).abs() < 1e-12);
    // xmat row-major: R[0][0] = cos θ, R[1][0] = sin θ.
    assert!(
        (chassis.mat[0] - 0.3f64.cos()).abs() < 1e-12
            && (chassis.mat[3] - 0.3f64.sin()).abs() < 1e-12
    );
    assert!(geoms.iter().filter(|g| g.info.is_obstacle).count() == 1);
}

#[test]
fn obstacle_injection_validates_its_input() {
    let xml = std::fs::read_to_string(model_path("unicycle.xml")).expect("read");
    let spec = || MjSpec::from_xml_string(&xml).expect("parses");
    let place = |obstacles: &[ObstacleSpec]| {
        let mut s = spec();
        place_obstacles(&mut s, obstacles, "u").map(|()| s)
    };
    let bad = |o: ObstacleSpec| place(&[o]).expect_err("bad obstacle");
    assert!(matches!(
        bad(ObstacleSpec::numbered(0, [0.0, 0.0], 0.0)),
        SimError::BadObstacle { .. }
    ));
    assert!(matches!(
        bad(ObstacleSpec::numbered(0, [f64::NAN, 0.0], 1.0)),
        SimError::BadObstacle { .. }
    ));
    let named = |n: &str| ObstacleSpec {
        name: n.into(),
        centre: [0.0, 0.0],
        radius_m: 1.0,
    };
    assert!(bad(named("obstacle\"/><geom"))
        .to_string()
        .contains("[A-Za-z0-9_.-]"));
    // Any name is an obstacle's name (the loader is told which geoms it placed).
    let rock = place(&[named("rock")]).expect("a free name");
    let shared = ModelLoader::spec(rock, "u")
        .obstacle_names(&["rock".to_string()])
        .build()
        .expect("loads");
    assert_eq!(shared.obstacles().len(), 1);
    assert_eq!(shared.obstacles()[0].name, "rock");
    let dup = place(&[named("obstacle_a"), named("obstacle_a")]);
    assert!(dup
        .expect_err("duplicate")
        .to_string()
        .contains("duplicate"));
    // A model with neither the frame nor the class: a pillar about world z, every
    // contact bit set, at world (x, y, 0).
    let mut plain =
        MjSpec::from_xml_string("<mujoco><default><geom contype=\"0\"/></default></mujoco>")
            .expect("parses");
    place_obstacles(
        &mut plain,
        &[ObstacleSpec::numbered(0, [0.3, -0.2], 0.1)],
        "plain.xml",
    )
    .expect("placed without frame or class");
    let m = plain.compile().expect("compiles");
    assert_eq!(m.ngeom(), 1);
    assert_eq!(
        m.geom_type()[0],
        mujoco_rs::prelude::MjtGeomBase::mjGEOM_CYLINDER
    );
    assert_eq!(m.geom_contype()[0], drcbf_sim::OBSTACLE_CONTACT_BITS);
    assert_eq!(m.geom_conaffinity()[0], drcbf_sim::OBSTACLE_CONTACT_BITS);
    assert_eq!(m.geom_pos()[0], [0.3, -0.2, 0.0]);
    assert_eq!(m.geom_size()[0][0], 0.1);
    // No obstacles at all is a valid scene: the file's placeholder is gone.
    let empty = place(&[]).expect("empty");
    let shared = ModelLoader::spec(empty, "u").build().expect("loads");
    assert!(shared.obstacles().is_empty());
    // Placed obstacles are what the equivalent MJCF text gives, bit for bit.
    let obstacles = [
        ObstacleSpec::numbered(0, [0.1, -2.0 / 3.0], 0.35),
        ObstacleSpec::numbered(1, [1.0 / 7.0, 2.5], 0.2),
    ];
    let placed = ModelLoader::spec(place(&obstacles).expect("places"), "u")
        .build()
        .expect("loads");
    let geoms: String = obstacles
        .iter()
        .map(|o| {
            format!(
                r#"<geom name="{}" class="obstacle" pos="{:?} {:?} 0" size="{:?}"/>"#,
                o.name, o.centre[0], o.centre[1], o.radius_m
            )
        })
        .collect();
    // The frame's contents replaced by the geoms, as text.
    let frame = xml.find(r#"<frame name="obstacle_plane""#).expect("frame");
    let open = frame + xml[frame..].find('>').expect("frame tag") + 1;
    let close = open + xml[open..].find("</frame>").expect("frame end");
    let text = format!("{}{geoms}{}", &xml[..open], &xml[close..]);
    assert_ne!(text, xml);
    let typed = ModelLoader::xml(&text, "u").build().expect("loads");
    let (p, t) = (placed.model(), typed.model());
    assert_eq!(p.ngeom(), t.ngeom());
    assert_eq!(p.geom_pos(), t.geom_pos());
    assert_eq!(p.geom_size(), t.geom_size());
    assert_eq!(p.geom_quat(), t.geom_quat());
    assert_eq!(p.geom_rgba(), t.geom_rgba());
    assert_eq!(p.geom_contype(), t.geom_contype());
    assert_eq!(p.geom_rbound(), t.geom_rbound());
    assert_eq!(placed.obstacles(), typed.obstacles());
}

#[test]
fn substeps_for_control_period() {
    let q = quadcopter();
    assert_eq!(q.substeps_for(0.01).expect("10 steps"), 10);
    assert!(matches!(
        q.substeps_for(0.0105),
        Err(SimError::Period { .. })
    ));
    assert!(matches!(q.substeps_for(0.0), Err(SimError::Period { .. })));
    assert_eq!(unicycle().substeps_for(0.02).expect("10 steps"), 10);
}

/// One shared model, one plant per thread: identical inputs give identical trajectories.
#[test]
fn plants_run_in_parallel_threads_deterministically() {
    fn assert_send<T: Send>() {}
    fn assert_send_sync<T: Send + Sync>() {}
    assert_send::<Plant>();
    assert_send_sync::<SharedModel>();
    let shared = quadcopter();
    let run = |shared: SharedModel| {
        std::thread::spawn(move || -> Vec<f64> {
            let mut p = shared.spawn().expect("plant");
            p.reset(&[0.0; 6]).expect("reset");
            for k in 0..200 {
                let d = 0.2 * (k as f64 * 0.05).sin();
                p.advance(&[2.5 + d, 2.5 - d], 5).expect("step");
            }
            p.state().as_slice().to_vec()
        })
    };
    let a = run(shared.clone());
    let b = run(shared.clone());
    let (a, b) = (a.join().expect("thread a"), b.join().expect("thread b"));
    assert_eq!(a, b);
    assert!(a.iter().all(|v| v.is_finite()));
}

#[test]
fn plant_from_path_is_a_shortcut() {
    let p = Plant::from_path(model_path("unicycle.xml")).expect("plant");
    assert_eq!(p.kind(), Robot::Unicycle);
    assert_eq!(p.state().len(), 3);
    let e = p.shared().analytic_model().expect("analytic");
    assert_eq!(drcbf_core::dynamics::ControlAffine::input_dim(&e), 3);
}

#[test]
fn robot_constants_are_read_from_custom_numerics_and_scenario_facts_are_not_there() {
    let d = ModelLoader::path(model_path("diffdrive.xml"))
        .kind(Robot::DiffDrive)
        .build()
        .expect("diffdrive");
    assert_eq!(d.numeric("lookahead_m"), Some(&[0.2][..]));
    let u = unicycle();
    // Start, goal and reference live in the scenario only (one source of truth).
    for m in [&u, &d] {
        assert_eq!(m.numeric("start"), None);
        assert_eq!(m.numeric("goal"), None);
    }
    assert_eq!(u.numeric("nope"), None);
    assert_eq!(u.numeric("bad\0name"), None);
    assert_eq!(u.numeric_or("nope", &[1.0]), &[1.0]);
    let q = quadcopter();
    assert_eq!(q.numeric("reference_radius_m"), None);
    let mut plant = q.spawn().expect("plant");
    plant
        .reset(&[2.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        .expect("a state on the placeholder circle is valid");
    // The obstacles lie on the reference circle.
    for o in q.obstacles() {
        assert!(
            (o.centre[0].hypot(o.centre[1]) - 2.0).abs() < 1e-12,
            "{o:?}"
        );
    }
    let k = ModelLoader::path(model_path("unicycle.xml"))
        .kind(Robot::PlanarQuadcopter)
        .build()
        .expect_err("a unicycle is not a quadcopter");
    // The first layout check that fails: the unicycle's `y` slide runs along world y,
    // the quadcopter's vertical one along world z.
    assert!(
        matches!(&k, SimError::Invalid { element: "joint", name, .. } if name == "y"),
        "{k:?}"
    );
    assert!(k.to_string().contains("joint `y`"), "{k}");
}

/// A wrench so large that the velocity overflows: the plant reports it instead of
/// silently continuing from MuJoCo's auto-reset.
#[test]
fn divergence_is_reported() {
    // MuJoCo's default handler appends its warning to MUJOCO_LOG.TXT in the working
    // directory; keep it out of the source tree (every path in this file is absolute).
    let scratch = std::env::temp_dir().join("drcbf-sim-mujoco-log");
    std::fs::create_dir_all(&scratch).expect("scratch dir");
    std::env::set_current_dir(&scratch).expect("chdir");
    let mut plant = quadcopter().spawn().expect("plant");
    plant.reset(&[0.0; 6]).expect("reset");
    plant
        .set_external_wrench([1e300, 0.0, 0.0], [0.0; 3])
        .expect("finite");
    let mut err = None;
    for _ in 0..100 {
        if let Err(e) = plant.step(10) {
            err = Some(e);
            break;
        }
    }
    let e = err.expect("divergence detected");
    assert!(
        matches!(e, SimError::Unstable { .. } | SimError::NonFinite { .. }),
        "{e}"
    );
    // Recoverable after a reset; a second divergence is detected too.
    plant.reset(&[0.0; 6]).expect("reset");
    plant.step(10).expect("healthy again");
    plant
        .set_external_wrench([1e300, 0.0, 0.0], [0.0; 3])
        .expect("finite");
    assert!((0..100).any(|_| plant.step(10).is_err()));
}

#[test]
fn planar_torque_turns_theta_up() {
    // Quadcopter at hover: equal rotor thrusts give no torque, so θ'' = τ / J exactly.
    let (p, mut plant) = hovering_quadcopter();
    let tau = 1e-3;
    plant.set_planar_wrench([0.0, 0.0], tau).expect("wrench");
    assert_eq!(plant.external_wrench().1, [0.0, tau, 0.0]);
    plant.step(100).expect("0.1 s");
    let want = tau / p.inertia_kgm2() * 0.1 * 0.1 / 2.0;
    let theta = plant.state()[2];
    assert!(
        (theta - want).abs() < 1e-3 * want,
        "θ = {theta}, τt²/2J = {want}"
    );
    // Unicycle: a torque about +z turns the heading up against the yaw servo.
    let u = unicycle();
    let mut plant = u.spawn().expect("plant");
    plant.reset(&[0.0; 3]).expect("reset");
    plant.set_control(&[0.0, 0.0, 0.0]).expect("control");
    plant.set_planar_wrench([0.0, 0.0], 0.1).expect("wrench");
    plant.step(250).expect("0.5 s");
    assert!(plant.state()[2] > 0.05, "heading {}", plant.state()[2]);
}
