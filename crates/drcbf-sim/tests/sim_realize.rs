//! Realised uncertainty as MuJoCo geometry: non-colliding twins that never change the
//! physics, `mj_geomDistance` against them matching the analytic distance, per-step moves.

use drcbf_testkit::model_path;
use std::time::Instant;

use drcbf_sim::{
    additive_realised_radius, GeomType, ModelLoader, ObstacleSpec, Plant, RealisedObstacle,
    SharedModel, SimError, MIN_TWIN_RADIUS_M,
};

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Full MuJoCo state (time, qpos, qvel, act, warmstart, ctrl, contacts) as bits.
fn snapshot(p: &Plant) -> (Vec<u64>, usize, Vec<u64>) {
    let d = p.data();
    let mut s = vec![d.time()];
    s.extend_from_slice(d.qpos());
    s.extend_from_slice(d.qvel());
    s.extend_from_slice(d.act());
    s.extend_from_slice(d.qacc_warmstart());
    s.extend_from_slice(d.ctrl());
    let mut c = Vec::new();
    for con in d.contact() {
        c.push(con.dist);
        c.extend_from_slice(&con.pos);
        c.extend_from_slice(&con.frame);
        c.push(con.geom[0] as f64);
        c.push(con.geom[1] as f64);
    }
    (bits(&s), d.contact().len(), bits(&c))
}

fn plane_dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

#[test]
fn twins_are_added_last_and_do_not_collide() {
    let plain = SharedModel::from_path(model_path("unicycle.xml")).expect("plain");
    let real = ModelLoader::path(model_path("unicycle.xml"))
        .realised(true)
        .build()
        .expect("realised");
    let (np, nr) = (plain.geoms().len(), real.geoms().len());
    assert_eq!(nr, np + plain.obstacles().len());
    assert_eq!(real.realised_twins(), &[np][..]);
    assert!(!plain.has_realised_twins() && real.has_realised_twins());
    // Every pre-existing geom keeps its id and description.
    for (a, b) in plain.geoms().iter().zip(real.geoms()) {
        assert_eq!(a, b);
    }
    let twin = &real.geoms()[np];
    assert_eq!(twin.name.as_deref(), Some("realised_obstacle_0"));
    assert_eq!(twin.shape, GeomType::Cylinder);
    assert_eq!(twin.realised_of, Some(0));
    assert!(!twin.collides && !twin.is_obstacle && !twin.is_robot);
    assert_eq!(real.obstacles(), plain.obstacles());
    assert_eq!(real.robot_radius_m(), plain.robot_radius_m());

    // A plant of a model without twins refuses, and nothing works before enabling.
    let mut p = plain.spawn().expect("spawn");
    assert!(matches!(
        p.enable_realised_obstacles(),
        Err(SimError::NoRealisedTwins { .. })
    ));
    let mut q = real.spawn().expect("spawn");
    assert!(matches!(
        q.set_realised_obstacle(0, [0.0, 0.0], 1.0),
        Err(SimError::RealisedDisabled)
    ));
    assert!(matches!(
        q.realised_distance(0),
        Err(SimError::RealisedDisabled)
    ));
    q.enable_realised_obstacles().expect("enable");
    q.enable_realised_obstacles().expect("idempotent");
    assert!(matches!(
        q.set_realised_obstacle(1, [0.0, 0.0], 1.0),
        Err(SimError::ObstacleIndex { index: 1, count: 1 })
    ));
    assert!(matches!(
        q.set_realised_obstacle(0, [f64::NAN, 0.0], 1.0),
        Err(SimError::NonFinite { .. })
    ));
    assert!(matches!(
        q.set_realised_obstacle(0, [0.0, 0.0], f64::INFINITY),
        Err(SimError::NonFinite { .. })
    ));
    assert!(matches!(
        q.set_realised_additive(0, f64::NAN),
        Err(SimError::NonFinite { .. })
    ));
    // Failed calls changed nothing.
    let o = &real.obstacles()[0];
    assert_eq!(
        q.realised_obstacle(0).expect("get"),
        RealisedObstacle {
            centre: o.centre,
            radius_m: Some(o.radius_m)
        }
    );
    // The shared model is untouched by a plant's edits.
    q.set_realised_obstacle(0, [0.3, -0.2], 2.5).expect("set");
    assert_eq!(real.model().geom_size()[np], real.geoms()[np].size);
    assert_eq!(q.data().model().geom_size()[np][0], 2.5);
}

/// Drives `plain` and `real` with the same controls; `real` grows / moves its twins over
/// the robot every control step and measures distances. Everything must match bit for bit.
fn assert_bit_identical(
    plain: &SharedModel,
    real: &SharedModel,
    x0: &[f64],
    u: &[Vec<f64>],
    expect_contact: bool,
) {
    let mut a = plain.spawn().expect("spawn");
    let mut b = real.spawn().expect("spawn");
    b.enable_realised_obstacles().expect("enable");
    a.reset(x0).expect("reset");
    b.reset(x0).expect("reset");
    let n_obs = real.obstacles().len();
    let substeps = 5;
    let mut touched_rigid = false;
    let mut inside_twin = 0;
    for (k, uk) in u.iter().enumerate() {
        // Twin: centred on the robot, growing from 0.05 m to 3 m, or off to the side.
        let s = b.state();
        for i in 0..n_obs {
            let r = 0.05 + 3.0 * (k as f64) / (u.len() as f64);
            let c = if k % 7 == 3 {
                [s[0] + 0.5, s[1] - 0.25]
            } else {
                [s[0], s[1]]
            };
            b.set_realised_obstacle(i, c, r).expect("set");
        }
        let d = b.realised_distances().expect("distances");
        inside_twin += d.iter().filter(|&&v| v < 0.0).count();
        let ra = a.advance(uk, substeps).expect("step a").1;
        let rb = b.advance(uk, substeps).expect("step b").1;
        touched_rigid |= ra.collided();
        assert_eq!(ra, rb, "step reports differ at control step {k}");
        assert_eq!(
            snapshot(&a),
            snapshot(&b),
            "state differs at control step {k}"
        );
    }
    assert!(inside_twin > 0, "the twin must overlap the robot");
    assert_eq!(
        touched_rigid, expect_contact,
        "contact with the rigid obstacle"
    );
    println!("{inside_twin} (step, obstacle) pairs with the robot inside a twin; rigid contact: {touched_rigid}");
    // Poses seen by recorders agree too (the twins aside, which `b` has moved).
    let (ga, gb) = (a.geoms(), b.geoms());
    for (x, y) in ga.iter().zip(gb.iter()) {
        assert_eq!(bits(&x.pos), bits(&y.pos));
        assert_eq!(bits(&x.mat), bits(&y.mat));
    }
}

#[test]
fn growing_twin_never_changes_the_unicycle_trajectory() {
    let plain = SharedModel::from_path(model_path("unicycle.xml")).expect("plain");
    let real = ModelLoader::path(model_path("unicycle.xml"))
        .realised(true)
        .build()
        .expect("realised");
    // Rest for a while, then drive into the rigid obstacle at (1.5, 1.5) and push on it.
    let mut u = vec![vec![0.0, 0.0, 0.0]; 20];
    u.extend(std::iter::repeat_n(vec![1.0, 1.0, 0.2], 250));
    assert_bit_identical(&plain, &real, &[0.0, 0.0, 0.0], &u, true);
}

#[test]
fn growing_twins_never_change_the_quadcopter_trajectory() {
    let plain = SharedModel::from_path(model_path("planar_quadcopter.xml")).expect("plain");
    let real = ModelLoader::path(model_path("planar_quadcopter.xml"))
        .realised(true)
        .build()
        .expect("realised");
    assert_eq!(real.realised_twins().len(), 4);
    // Hover, then climb with a slight tilt.
    let hover = 0.5 * 9.81 / 2.0;
    let mut u = vec![vec![hover, hover]; 40];
    u.extend(std::iter::repeat_n(vec![hover + 0.5, hover + 0.52], 200));
    assert_bit_identical(&plain, &real, &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0], &u, false);
}

#[test]
fn geom_distance_matches_the_round_chassis_analytically() {
    let real = ModelLoader::path(model_path("unicycle.xml"))
        .obstacles(&[ObstacleSpec::numbered(0, [1.5, 1.5], 0.5)])
        .realised(true)
        .build()
        .expect("realised");
    let rr = real.robot_radius_m();
    assert_eq!(rr, 0.1);
    let mut p = real.spawn().expect("spawn");
    p.enable_realised_obstacles().expect("enable");
    let mut worst: f64 = 0.0;
    let mut lines = Vec::new();
    // (robot position, twin centre, radius): outside, touching, inside, centre inside,
    // a tiny and a "negative" realised radius.
    let cases: [([f64; 2], [f64; 2], f64); 10] = [
        ([0.0, 0.0], [1.5, 1.5], 0.5),
        ([0.0, 0.0], [1.0, 0.0], 0.4),
        ([0.0, 0.0], [0.9, 0.0], 0.8),  // touching
        ([0.2, -0.1], [0.2, 0.9], 0.9), // touching
        ([0.0, 0.0], [0.5, 0.5], 0.65), // 0.043 deep
        ([0.3, 0.4], [0.0, 0.0], 0.45), // 0.05 deep
        ([0.0, 0.0], [0.2, 0.0], 1.0),  // centre inside, 0.9 deep
        ([0.0, 0.0], [0.3, 0.0], 1e-4), // below MIN_TWIN_RADIUS_M
        ([0.0, 0.0], [0.3, 0.0], -0.05),
        ([0.0, 0.0], [0.03, 0.04], -0.02), // inside the eroded point set
    ];
    for (i, &(pos, c, r)) in cases.iter().enumerate() {
        let theta = 0.3 * i as f64;
        p.reset(&[pos[0], pos[1], theta]).expect("reset");
        p.set_realised_obstacle(0, c, r).expect("set");
        let d = p.realised_distance(0).expect("distance");
        let analytic = plane_dist(pos, c) - r - rr;
        worst = worst.max((d - analytic).abs());
        lines.push(format!(
            "p = {pos:?}, c = {c:?}, r_t = {r:>7.4}: mj_geomDistance {d:+.9}, analytic {analytic:+.9}, err {:.1e}",
            (d - analytic).abs()
        ));
    }
    println!("{}", lines.join("\n"));
    println!("worst |error| = {worst:.2e} m");
    assert!(worst < 1e-6, "worst error {worst}");
    const { assert!(MIN_TWIN_RADIUS_M > 1e-4) };

    // Deep, exactly concentric overlap: the escape direction is degenerate and EPA's
    // polytope around the two circles limits the depth to ~3e-5 relative.
    p.reset(&[1.0, 1.0, 0.0]).expect("reset");
    p.set_realised_obstacle(0, [1.0, 1.0], 2.0).expect("set");
    let d = p.realised_distance(0).expect("distance");
    println!("concentric, 2.1 m deep: mj_geomDistance {d:+.9}, analytic -2.100000000");
    assert!((d + 2.1).abs() < 1e-4, "{d}");

    // Additive noise: sign of the distance = sign of −h for the point-robot barrier.
    let o = real.obstacles()[0].clone();
    let rho = o.radius_m + rr;
    p.reset(&[0.9, 1.0, 0.0]).expect("reset");
    let dist_c = plane_dist([0.9, 1.0], o.centre);
    for w in [-0.35, -0.3, -0.2, -0.05, 0.0, 0.05, 0.2, 0.5] {
        let set = p.set_realised_additive(0, w).expect("additive");
        assert_eq!(set.radius_m, additive_realised_radius(rho, rr, w));
        let d = p.realised_distance(0).expect("distance");
        let h = rho * rho - dist_c * dist_c + w;
        let expect = dist_c - (rho * rho + w).sqrt();
        assert!((d - expect).abs() < 1e-6, "w = {w}: {d} vs {expect}");
        assert_eq!(d < 0.0, h > 0.0, "w = {w}");
    }
    // ρ_b² + w ≤ 0: never unsafe, twin hidden.
    let set = p
        .set_realised_additive(0, -rho * rho - 1e-3)
        .expect("additive");
    assert_eq!(set.radius_m, None);
    assert_eq!(p.realised_distance(0).expect("distance"), f64::INFINITY);
    let twin = real.realised_twins()[0];
    assert_eq!(p.data().model().geom_rgba()[twin][3], 0.0);
    p.set_realised_additive(0, 0.0).expect("additive");
    assert!(p.data().model().geom_rgba()[twin][3] > 0.0);
}

#[test]
fn geom_distance_matches_the_quadcopter_frame_box() {
    let real = ModelLoader::path(model_path("planar_quadcopter.xml"))
        .realised(true)
        .build()
        .expect("realised");
    let mut p = real.spawn().expect("spawn");
    p.enable_realised_obstacles().expect("enable");
    // Frame box half extents in the plane: body x 0.2, body z 0.02.
    let (hx, hz) = (0.2, 0.02);
    let mut worst: f64 = 0.0;
    for (k, &(pos, theta, c, r)) in [
        ([0.0, 0.0], 0.0, [1.0, 0.0], 0.5),
        ([0.0, 0.0], 0.4, [0.0, 1.0], 0.3),
        ([0.5, -0.3], -0.7, [1.2, 0.4], 0.6),
        ([0.0, 0.0], 1.2, [0.1, 0.5], 0.45),
        ([0.0, 0.0], 0.0, [0.0, 0.4], 0.38), // touching the top face
    ]
    .iter()
    .enumerate()
    {
        p.reset(&[pos[0], pos[1], theta, 0.0, 0.0, 0.0])
            .expect("reset");
        let i = k % 4;
        p.set_realised_obstacle(i, c, r).expect("set");
        let d = p.realised_distance(i).expect("distance");
        // Disc centre in body coordinates: body x = (cos θ, −sin θ), body z = (sin θ, cos θ).
        let (da, db) = (c[0] - pos[0], c[1] - pos[1]);
        let (cu, cv) = (
            da * theta.cos() - db * theta.sin(),
            da * theta.sin() + db * theta.cos(),
        );
        let (qu, qv) = (cu.clamp(-hx, hx), cv.clamp(-hz, hz));
        let analytic = (cu - qu).hypot(cv - qv) - r;
        println!(
            "quad θ = {theta:+.2}, c = {c:?}, r = {r}: mj_geomDistance {d:+.9}, analytic {analytic:+.9}"
        );
        worst = worst.max((d - analytic).abs());
    }
    println!("worst |error| = {worst:.2e} m");
    assert!(worst < 1e-6, "worst error {worst}");
}

#[test]
fn twins_move_and_resize_every_step() {
    let real = ModelLoader::path(model_path("unicycle.xml"))
        .realised(true)
        .build()
        .expect("realised");
    let rr = real.robot_radius_m();
    let twin = real.realised_twins()[0];
    let mut p = real.spawn().expect("spawn");
    p.enable_realised_obstacles().expect("enable");
    p.reset(&[0.0, 0.0, 0.0]).expect("reset");
    let z0 = real.model().geom_pos()[real.obstacles()[0].geom_id][2];
    let mut worst: f64 = 0.0;
    let mut signs = [0, 0];
    for k in 0..100 {
        let t = k as f64 * 0.1;
        let c = [1.0 + 0.5 * t.cos(), 0.6 * t.sin()];
        let r = 0.3 + 0.25 * (1.3 * t).sin();
        p.set_realised_obstacle(0, c, r).expect("set");
        // The drawn twin follows at once.
        let g = p
            .geoms()
            .into_iter()
            .find(|g| g.info.id == twin)
            .expect("twin");
        assert_eq!(g.pos, [c[0], c[1], z0]);
        assert_eq!(g.size[0], r);
        assert_eq!(p.realised_obstacle(0).expect("get").centre, c);
        let s = p.state();
        let d = p.realised_distance(0).expect("distance");
        let analytic = plane_dist([s[0], s[1]], c) - r - rr;
        worst = worst.max((d - analytic).abs());
        signs[usize::from(d < 0.0)] += 1;
        p.advance(&[1.0, 0.0, 0.1], 10).expect("step");
        // MuJoCo's own kinematics puts the twin where we said.
        assert_eq!(p.data().geom_xpos()[twin], [c[0], c[1], z0]);
    }
    println!("per-step worst |error| = {worst:.2e} m, outside/inside = {signs:?}");
    assert!(worst < 1e-6);
    assert!(signs[0] > 0 && signs[1] > 0, "{signs:?}");

    // Reset puts the twin back to nominal, keeping the plant's copy.
    p.reset(&[0.0, 0.0, 0.0]).expect("reset");
    let o = &real.obstacles()[0];
    assert_eq!(p.data().model().geom_size()[twin][0], o.radius_m);
    assert_eq!(p.data().geom_xpos()[twin], [o.centre[0], o.centre[1], z0]);
    assert!(p.realised_enabled());

    // Centre-shift noise moves the disc, radius stays nominal.
    let set = p.set_realised_centre_shift(0, [-1.0, -1.2]).expect("shift");
    assert!(plane_dist(set.centre, [0.5, 0.3]) < 1e-12);
    assert_eq!(set.radius_m, Some(o.radius_m));
    let d = p.realised_distance(0).expect("distance");
    let analytic = plane_dist([0.0, 0.0], set.centre) - o.radius_m - rr;
    assert!((d - analytic).abs() < 1e-6, "{d} vs {analytic}");
}

#[test]
fn realisation_cost() {
    let real = ModelLoader::path(model_path("unicycle.xml"))
        .realised(true)
        .build()
        .expect("realised");
    let n = 200;
    let t0 = Instant::now();
    for _ in 0..n {
        let mut p = real.spawn().expect("spawn");
        p.enable_realised_obstacles().expect("enable");
    }
    let spawn_enable = t0.elapsed().as_secs_f64() / n as f64;
    let t0 = Instant::now();
    for _ in 0..n {
        let _p = real.spawn().expect("spawn");
    }
    let spawn = t0.elapsed().as_secs_f64() / n as f64;
    let mut p = real.spawn().expect("spawn");
    p.enable_realised_obstacles().expect("enable");
    // Edits mutate the plant's one copy in place: no clone per call.
    let copy = std::ptr::from_ref(p.data().model());
    assert_ne!(copy, std::ptr::from_ref(&**real.model()));
    let m = 20_000;
    let t0 = Instant::now();
    for k in 0..m {
        p.set_realised_obstacle(0, [1.5, 1.5], 0.5 + 1e-5 * k as f64)
            .expect("set");
    }
    let set = t0.elapsed().as_secs_f64() / m as f64;
    let t0 = Instant::now();
    let mut acc = 0.0;
    for _ in 0..m {
        acc += p.realised_distance(0).expect("distance");
    }
    let dist = t0.elapsed().as_secs_f64() / m as f64;
    let t0 = Instant::now();
    for _ in 0..m / 10 {
        p.step(10).expect("step");
    }
    let step10 = t0.elapsed().as_secs_f64() / (m / 10) as f64;
    assert_eq!(std::ptr::from_ref(p.data().model()), copy);
    println!(
        "spawn {:.1} µs, spawn + enable (mj_copyModel) {:.1} µs, set_realised_obstacle {:.2} µs, realised_distance {:.2} µs, 10 substeps {:.1} µs ({acc:.1})",
        spawn * 1e6,
        spawn_enable * 1e6,
        set * 1e6,
        dist * 1e6,
        step10 * 1e6
    );
}
