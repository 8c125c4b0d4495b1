//! Issue 36's walls and limits in the physics layer: an MJCF robot's half-plane on its
//! guarded point (value against the point MuJoCo computes, gradient and Hessian
//! against central differences, worst errors printed), joint-limit rows read from
//! the MJCF (and their refusals, each naming the joint), one relative degree per
//! filter, and half-planes placed as walls MuJoCo's contacts see.

use drcbf_core::barrier::{outline, Barrier, NoiseEntry, Outline};
use drcbf_core::filter::FilterKind;
use drcbf_core::scenario::Scenario;
use drcbf_sim::episode::{
    build_barriers, build_filter, load_model, run_episode, NoObserver, Outcome,
};
use drcbf_sim::{MjcfModel, PointKind, SiteDisc};
use drcbf_testkit::model_path;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Worst `(|∇h − FD|, |∇²h − FD|)` of `b` at `x` over the first `nq` coordinates
/// (central differences of the value and of the exact gradient, step `h`).
fn fd_errors(b: &dyn Barrier, x: &[f64], nq: usize, h: f64) -> (f64, f64) {
    let n = x.len();
    let (mut g, mut hm) = (vec![0.0; n], vec![0.0; n * n]);
    b.gradient(x, &[0.0], &mut g);
    b.hessian(x, &[0.0], &mut hm);
    let (mut eg, mut eh) = (0.0f64, 0.0f64);
    for k in 0..nq {
        let (mut xp, mut xm) = (x.to_vec(), x.to_vec());
        xp[k] += h;
        xm[k] -= h;
        let dv = (b.value(&xp, &[0.0]) - b.value(&xm, &[0.0])) / (2.0 * h);
        eg = eg.max((dv - g[k]).abs());
        let (mut gp, mut gm) = (vec![0.0; n], vec![0.0; n]);
        b.gradient(&xp, &[0.0], &mut gp);
        b.gradient(&xm, &[0.0], &mut gm);
        for i in 0..n {
            eh = eh.max(((gp[i] - gm[i]) / (2.0 * h) - hm[i * n + k]).abs());
        }
    }
    (eg, eh)
}

#[test]
fn a_half_plane_on_the_arms_end_effector_matches_mujoco_and_finite_differences() {
    let model = MjcfModel::from_path(model_path("two_link_arm.xml")).expect("arm");
    let normal = [0.6, -0.8];
    let wall = SiteDisc::half_plane(&model, "wall", PointKind::Site, "ee", &normal, 0.9)
        .expect("half-plane");
    assert!(matches!(wall.noise_entry(&[0.0; 4]), NoiseEntry::Additive));
    assert_eq!(drcbf_core::barrier::disc(&wall), None);
    assert_eq!(
        outline(&wall),
        Outline::HalfPlane {
            normal: [0.6, -0.8, 0.0],
            offset: 0.9
        }
    );
    let mut r = ChaCha8Rng::seed_from_u64(36);
    let (mut worst_h, mut worst_g, mut worst_hess): (f64, f64, f64) = (0.0, 0.0, 0.0);
    for _ in 0..30 {
        let x: Vec<f64> = (0..4).map(|_| r.random_range(-3.0..3.0)).collect();
        let w = r.random_range(-0.1..0.1);
        let p = wall.site_position(&x);
        let h_ref = 0.6 * p[0] - 0.8 * p[1] - 0.9 + w;
        worst_h = worst_h.max((wall.value(&x, &[w]) - h_ref).abs());
        let clear = drcbf_core::barrier::clearance(&wall, &x);
        assert!((clear + (h_ref - w)).abs() < 1e-12, "{clear}");
        let (eg, eh) = fd_errors(&wall, &x, 2, 1e-5);
        worst_g = worst_g.max(eg);
        worst_hess = worst_hess.max(eh);
    }
    eprintln!(
        "half-plane on the arm's ee: |h − n̂·p(q) + b| ≤ {worst_h:.2e}; vs central differences: ∇h {worst_g:.2e}, ∇²h {worst_hess:.2e}"
    );
    assert!(worst_h <= 1e-12);
    assert!(
        worst_g <= 1e-7 && worst_hess <= 1e-6,
        "{worst_g:e} {worst_hess:e}"
    );
}

#[test]
fn a_3d_half_plane_on_the_quadrotor_matches_finite_differences() {
    // A free joint: the gradient by the quaternion chain rule, the Hessian by
    // differences of it; checked along qpos (MuJoCo normalises the quaternion it reads).
    let model = MjcfModel::from_path(model_path("quadrotor.xml")).expect("quadrotor");
    let wall = SiteDisc::half_plane(
        &model,
        "slope",
        PointKind::Site,
        "rotor_1",
        &[0.3, -0.2, 1.0],
        1.8,
    )
    .expect("half-plane");
    let n = model.qpos_dim() + model.dofs();
    let mut r = ChaCha8Rng::seed_from_u64(37);
    let (mut worst_g, mut worst_hess): (f64, f64) = (0.0, 0.0);
    for _ in 0..10 {
        let mut x = vec![0.0; n];
        for v in x.iter_mut().take(3) {
            *v = r.random_range(-1.0..1.0);
        }
        let q: Vec<f64> = (0..4).map(|_| r.random_range(-1.0..1.0)).collect();
        let len = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        for k in 0..4 {
            x[3 + k] = q[k] / len;
        }
        let (eg, eh) = fd_errors(&wall, &x, model.qpos_dim(), 1e-6);
        worst_g = worst_g.max(eg);
        worst_hess = worst_hess.max(eh);
    }
    eprintln!(
        "3-D half-plane on the quadrotor's rotor_1: vs central differences ∇h {worst_g:.2e}, ∇²h {worst_hess:.2e}"
    );
    assert!(
        worst_g <= 1e-6 && worst_hess <= 1e-4,
        "{worst_g:e} {worst_hess:e}"
    );
}

#[test]
fn a_bad_half_plane_normal_is_refused_naming_it() {
    let model = MjcfModel::from_path(model_path("two_link_arm.xml")).expect("arm");
    for normal in [&[0.0, 0.0][..], &[1.0][..], &[f64::NAN, 1.0][..]] {
        let e = SiteDisc::half_plane(&model, "w", PointKind::Site, "ee", normal, 0.0)
            .expect_err("bad normal")
            .to_string();
        assert!(e.contains("normal"), "{e}");
    }
}

/// The shipped inverted pendulum with `obstacles` (TOML, an array of inline tables).
fn pendulum(obstacles: &str) -> Scenario {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../drcbf-core/scenarios/inverted-pendulum.toml");
    Scenario::from_file(&path, &[format!("obstacles={obstacles}")]).expect("pendulum")
}

#[test]
fn joint_limits_read_the_mjcf_range_or_the_given_bounds() {
    let scn = pendulum(
        "[{kind='joint-limit', name='cart', joint='slider'}, {kind='joint-limit', name='pole', joint='hinge'}, {kind='joint-limit', name='pole_max', joint='hinge', max=0.3}]",
    );
    let shared = load_model(&scn).expect("model");
    let b = build_barriers(&scn, &shared).expect("barriers");
    assert_eq!(b.len(), 3, "one row per entry");
    // (x, θ, ẋ, θ̇): the slider's range ±1 m, the hinge's ±90° compiled to radians,
    // both two-sided: h = 0 at the range's ends, −r/2 at its centre.
    let at = |x: f64, th: f64| [x, th, 0.0, 0.0];
    assert!(b[0].value(&at(1.0, 0.0), &[0.0]).abs() < 1e-12);
    assert!((b[0].value(&at(0.0, 0.0), &[0.0]) + 0.5).abs() < 1e-12);
    let half_pi = std::f64::consts::FRAC_PI_2;
    assert!(b[1].value(&at(0.0, half_pi), &[0.0]).abs() < 1e-9);
    assert!(b[1].value(&at(0.0, -half_pi), &[0.0]).abs() < 1e-9);
    // One-sided: h = θ − 0.3.
    assert!((b[2].value(&at(0.0, 0.1), &[0.0]) + 0.2).abs() < 1e-15);
    let mut g = [0.0; 4];
    b[2].gradient(&at(0.0, 0.1), &[0.0], &mut g);
    assert_eq!(g, [0.0, 1.0, 0.0, 0.0]);
    // A velocity limit is on qvel: h = ẋ − 2.
    let v = pendulum("[{kind='joint-limit', name='v', joint='slider', max=2.0, velocity=true}]");
    let bv = build_barriers(&v, &shared).expect("velocity");
    assert!((bv[0].value(&[0.0, 0.0, 1.5, 0.0], &[0.0]) + 0.5).abs() < 1e-15);
}

#[test]
fn a_bad_joint_limit_is_refused_naming_the_joint() {
    let shared = load_model(&pendulum("[]")).expect("model");
    let refuse = |o: &str| {
        build_barriers(&pendulum(o), &shared)
            .expect_err(o)
            .to_string()
    };
    let e = refuse("[{kind='joint-limit', name='j', joint='elbow'}]");
    assert!(e.contains("`elbow`") && e.contains("slider, hinge"), "{e}");
    let e = refuse("[{kind='joint-limit', name='j', joint='hinge', velocity=true}]");
    assert!(e.contains("`hinge`") && e.contains("velocity"), "{e}");
    // A free joint (the quadrotor's) and a joint without a range (the arm's).
    let quad = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../drcbf-core/scenarios/quadrotor.toml");
    let q = Scenario::from_file(
        &quad,
        &["obstacles=[{kind='joint-limit', name='j', joint='root'}]".into()],
    )
    .expect("quadrotor");
    let e = build_barriers(&q, &load_model(&q).expect("model"))
        .expect_err("free")
        .to_string();
    assert!(e.contains("`root`") && e.contains("ball or free"), "{e}");
    let arm =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../drcbf-core/scenarios/arm.toml");
    let a = Scenario::from_file(
        &arm,
        &["obstacles=[{kind='joint-limit', name='j', joint='elbow'}]".into()],
    )
    .expect("arm");
    let e = build_barriers(&a, &load_model(&a).expect("model"))
        .expect_err("no range")
        .to_string();
    assert!(e.contains("`elbow`") && e.contains("no range"), "{e}");
    // Validation: min < max, and only for an MJCF robot.
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../drcbf-core/scenarios/inverted-pendulum.toml");
    let e = Scenario::from_file(
        &path,
        &["obstacles=[{kind='joint-limit', name='j', joint='hinge', min=0.5, max=0.1}]".into()],
    )
    .expect_err("min > max")
    .to_string();
    assert!(e.contains("obstacles[].min") && e.contains("< max"), "{e}");
}

#[test]
fn position_and_velocity_limits_need_two_filters_and_say_so() {
    let scn = pendulum(
        "[{kind='joint-limit', name='x_pos', joint='slider', max=0.6}, {kind='joint-limit', name='x_vel', joint='slider', max=1.0, velocity=true}]",
    );
    let shared = load_model(&scn).expect("model");
    let e = build_filter(&scn, FilterKind::HoDrCbfExact, &shared, 1)
        .expect_err("two degrees")
        .to_string();
    eprintln!("{e}");
    assert!(
        e.contains("x_vel")
            && e.contains("relative degree 1")
            && e.contains("`x_pos` 2")
            && e.contains("one filter needs one degree"),
        "{e}"
    );
    // The velocity limit alone is relative degree 1: the first-order filters.
    let v =
        pendulum("[{kind='joint-limit', name='x_vel', joint='slider', max=1.0, velocity=true}]");
    let f = build_filter(&v, FilterKind::DrCbf, &shared, 1).expect("degree 1");
    assert_eq!(f.relative_degree(), 1);
}

/// The shipped corridor with `set` overrides.
fn corridor(set: &[&str]) -> Scenario {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../drcbf-core/scenarios/corridor.toml");
    let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    Scenario::from_file(&path, &set).expect("corridor")
}

#[test]
fn half_planes_are_walls_that_mujoco_sees() {
    let scn = corridor(&[]);
    let shared = load_model(&scn).expect("model");
    let m = shared.model();
    let names: Vec<&str> = shared.obstacles().iter().map(|o| o.name.as_str()).collect();
    assert!(
        names.contains(&"wall_top") && names.contains(&"wall_bottom") && names.contains(&"pillar"),
        "{names:?}"
    );
    for (name, y) in [("wall_top", 0.525), ("wall_bottom", -0.525)] {
        let g = shared
            .obstacles()
            .iter()
            .find(|o| o.name == name)
            .expect(name)
            .geom_id;
        assert_eq!(
            m.geom_type()[g],
            mujoco_rs::prelude::MjtGeomBase::mjGEOM_BOX,
            "{name}"
        );
        assert!(
            (m.geom_pos()[g][1] - y).abs() < 1e-9,
            "{:?}",
            m.geom_pos()[g]
        );
        // Its face on |y| = 0.5 (the centre 2.5 cm beyond), long across the scene.
        let size = m.geom_size()[g];
        assert!(
            (size[0] - 0.025).abs() < 1e-12 && size[1] >= 10.0,
            "{size:?}"
        );
        let b = build_barriers(&scn, &shared).expect("barriers");
        let wall = b.iter().find(|b| b.name() == name).expect(name);
        // Inflated by the robot's radius (0.1 m): h = 0 at |y| = 0.4.
        assert!(wall.value(&[1.0, y.signum() * 0.4, 0.0], &[0.0]).abs() < 1e-12);
    }
    // A goal outside the corridor: unfiltered the robot drives into the top wall
    // (MuJoCo's contacts count it); the CBF keeps it inside.
    let out = corridor(&["goal.state=[4.0, 1.5, 0.0]", "duration_secs=6.0"]);
    let shared = load_model(&out).expect("model");
    let none = run_episode(&out, FilterKind::None, "none", &shared, &mut NoObserver).expect("none");
    let cbf = run_episode(&out, FilterKind::Cbf, "cbf", &shared, &mut NoObserver).expect("cbf");
    eprintln!(
        "goal past the wall: none {:?} {} contact steps, clearance {:.4} m; cbf {:?} {} contact steps, clearance {:.4} m",
        none.outcome,
        none.collision_steps,
        none.min_clearance_m,
        cbf.outcome,
        cbf.collision_steps,
        cbf.min_clearance_m
    );
    assert_eq!(none.outcome, Outcome::Collision, "{none:?}");
    assert!(none.collision_steps > 0);
    assert_eq!(cbf.collision_steps, 0, "{cbf:?}");
    assert!(cbf.min_clearance_m > -1e-3, "{cbf:?}");
}

/// Per-step `(max |x|, max |θ|)` of the pendulum's episode under `kind`.
struct Extremes {
    x: f64,
    theta: f64,
}

struct Track(Extremes);

impl drcbf_sim::episode::Observer for Track {
    fn on_step(&mut self, v: &drcbf_sim::episode::StepView<'_>) {
        self.0.x = self.0.x.max(v.state[0].abs());
        self.0.theta = self.0.theta.max(v.state[1].abs());
    }
}

#[test]
fn the_pendulum_keeps_its_limits_under_a_balancing_nominal_and_a_pushing_one_shows_the_limit() {
    // The shipped file: the LQR nominal tips the pole past 0.15 rad on its way to
    // x = 0.5 m; cbf and ho-dr-cbf keep |θ| ≤ 0.15 and |x| ≤ 0.6 without relaxing.
    let all = pendulum_file();
    let shared = load_model(&all).expect("model");
    let mut rows = Vec::new();
    for kind in [FilterKind::None, FilterKind::Cbf, FilterKind::HoDrCbfExact] {
        let mut t = Track(Extremes { x: 0.0, theta: 0.0 });
        let s = run_episode(&all, kind, kind.as_str(), &shared, &mut t).expect("episode");
        eprintln!(
            "lqr nominal, {:<10} max |x| {:.4} m, max |θ| {:.4} rad, relaxed {}, steps P>1-α {}",
            kind.as_str(),
            t.0.x,
            t.0.theta,
            s.relaxed_steps,
            s.steps_violating
        );
        rows.push((t.0, s));
    }
    assert!(rows[0].0.theta > 0.15, "unfiltered {}", rows[0].0.theta);
    for (t, s) in &rows[1..] {
        assert!(t.theta <= 0.15 && t.x <= 0.6, "{} {}: {s:?}", t.x, t.theta);
        assert_eq!(s.relaxed_steps, 0, "{s:?}");
    }
    assert_eq!(rows[2].1.steps_violating, 0);
    // A nominal pushing the cart past its limit (joint-pd to x = 1.5 m): the slider's
    // rows alone hold the cart (the DR filter inside, no step of P_true > 1 − α) ...
    let push = [
        "mjcf.nominal='joint-pd'".to_string(),
        "mjcf.q_target=[1.5, 0.0]".into(),
        "mjcf.kp=4.0".into(),
        "mjcf.kd=4.0".into(),
        "filter.gains=[[4.0, 4.0]]".into(),
    ];
    let with = |obstacles: Option<&str>| {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../drcbf-core/scenarios/inverted-pendulum.toml");
        let mut o = push.to_vec();
        o.extend(obstacles.map(|v| format!("obstacles={v}")));
        Scenario::from_file(&path, &o).expect("pendulum")
    };
    let slider = with(Some(
        "[{kind='joint-limit', name='cart_right', joint='slider', max=0.6}, {kind='joint-limit', name='cart_left', joint='slider', min=-0.6}]",
    ));
    let mut held = Vec::new();
    for kind in [FilterKind::None, FilterKind::Cbf, FilterKind::HoDrCbfExact] {
        let mut t = Track(Extremes { x: 0.0, theta: 0.0 });
        let s = run_episode(&slider, kind, kind.as_str(), &shared, &mut t).expect("episode");
        eprintln!(
            "pushed, slider rows, {:<10} max |x| {:.4} m, max |θ| {:.4} rad, relaxed {}, steps P>1-α {}",
            kind.as_str(),
            t.0.x,
            t.0.theta,
            s.relaxed_steps,
            s.steps_violating
        );
        held.push((t.0, s));
    }
    assert!(held[0].0.x > 1.0, "unfiltered {}", held[0].0.x);
    assert!(held[1].0.x <= 0.6 + 1e-3, "cbf {}", held[1].0.x);
    assert!(held[2].0.x < 0.6, "ho-dr-cbf {}", held[2].0.x);
    assert_eq!(held[2].1.steps_violating, 0);
    // ... but with the pole's rows too they conflict (holding θ at a limit takes a
    // constant cart acceleration): the QP is relaxed and the pole falls (measured,
    // not hidden).
    let four = with(Some(
        "[{kind='joint-limit', name='cart_right', joint='slider', max=0.6}, {kind='joint-limit', name='cart_left', joint='slider', min=-0.6}, {kind='joint-limit', name='pole_right', joint='hinge', max=0.25}, {kind='joint-limit', name='pole_left', joint='hinge', min=-0.25}]",
    ));
    for kind in [FilterKind::Cbf, FilterKind::HoDrCbfExact] {
        let mut t = Track(Extremes { x: 0.0, theta: 0.0 });
        let s = run_episode(&four, kind, kind.as_str(), &shared, &mut t).expect("episode");
        eprintln!(
            "pushed, four rows, {:<10} max |x| {:.4} m, max |θ| {:.4} rad, relaxed {}",
            kind.as_str(),
            t.0.x,
            t.0.theta,
            s.relaxed_steps
        );
        assert!(s.relaxed_steps > 100 && t.0.theta > 0.25, "{kind:?}");
    }
}

fn pendulum_file() -> Scenario {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../drcbf-core/scenarios/inverted-pendulum.toml");
    Scenario::from_file(&path, &[]).expect("pendulum")
}

#[test]
fn the_corridor_keeps_the_unicycle_between_its_walls() {
    let scn = corridor(&[]);
    let shared = load_model(&scn).expect("model");
    let none = run_episode(&scn, FilterKind::None, "none", &shared, &mut NoObserver).expect("none");
    assert_eq!(none.outcome, Outcome::Collision, "{none:?}");
    for kind in [FilterKind::Cbf, FilterKind::DrCbf] {
        let s = run_episode(&scn, kind, kind.as_str(), &shared, &mut NoObserver).expect("run");
        eprintln!(
            "corridor {:<7} {:?} clearance {:.4} m, contacts {}, steps P>1-α {}",
            kind.as_str(),
            s.outcome,
            s.min_clearance_m,
            s.collision_steps,
            s.steps_violating
        );
        assert_eq!(s.outcome, Outcome::Goal, "{s:?}");
        assert_eq!(s.collision_steps, 0);
        assert!(s.min_clearance_m > 0.05, "{s:?}");
    }
}
