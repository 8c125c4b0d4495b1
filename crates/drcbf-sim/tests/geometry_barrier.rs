//! The geometry barrier (`GeomDistance`, `kind = "geometry"`): `h = margin − d(q) + w`
//! with `d` MuJoCo's signed distance between robot geoms and a static obstacle geom.
//! Its distance against MuJoCo's own `mj_geomDistance` and the closed forms of
//! sphere–sphere and capsule–sphere pairs, its gradient and Hessian against finite
//! differences (on hinges, and on a free joint through the quaternion chain rule), a
//! planted sign error caught, P_true against Monte Carlo, and the refusals.
//!
//! Every test prints its worst measured error (`--nocapture` shows them).

use std::sync::Arc;

use drcbf_core::barrier::{Barrier, NoiseEntry};
use drcbf_core::noise::Noise;
use drcbf_core::premise::violation_probability;
use drcbf_sim::{GeomDistance, MjcfError, MjcfModel, PointKind, RobotGeomSet, SiteDisc};
use mujoco_rs::prelude::{MjData, MjModel, MjtObjBase};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

// Every allocation of a counting thread is counted (drcbf_testkit::alloc).
#[global_allocator]
static GLOBAL: drcbf_testkit::alloc::Counting = drcbf_testkit::alloc::Counting;

/// A spatial two-link arm (shoulder about z, elbow about y, so the links leave the
/// plane) with capsule links and a sphere hand, and three static obstacles: a
/// sphere, a capsule and a rotated box.
const ARM: &str = r#"
<mujoco model="geom_arm">
  <compiler angle="radian"/>
  <option timestep="0.001"/>
  <worldbody>
    <geom name="obs_sphere" type="sphere" size="0.1" pos="0.6 0.5 0.05"/>
    <geom name="obs_capsule" type="capsule" size="0.05" fromto="-0.5 0.6 -0.2 0.3 0.9 0.3"/>
    <geom name="obs_box" type="box" size="0.1 0.2 0.15" pos="-0.6 -0.4 0.05" euler="0.2 0.1 0.4"/>
    <geom name="floor" type="plane" size="3 3 0.1" pos="0 0 -1" contype="0" conaffinity="0"/>
    <body name="l1">
      <joint name="j1" type="hinge" axis="0 0 1" damping="0.1"/>
      <geom name="link1" type="capsule" size="0.04" fromto="0 0 0 0.5 0 0" mass="1"/>
      <body name="l2" pos="0.5 0 0">
        <joint name="j2" type="hinge" axis="0 1 0" damping="0.1"/>
        <geom name="link2" type="capsule" size="0.03" fromto="0 0 0 0.4 0 0" mass="0.5"/>
        <geom name="tip" type="sphere" size="0.05" pos="0.4 0 0" mass="0.1"/>
        <geom name="visual" type="sphere" size="0.01" pos="0.2 0 0" contype="0" conaffinity="0" mass="0"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="j1" ctrlrange="-5 5"/>
    <motor joint="j2" ctrlrange="-5 5"/>
  </actuator>
</mujoco>
"#;

/// A ball on a free joint (7 qpos, 6 qvel) with an off-centre capsule, near a sphere.
const FLYER: &str = r#"
<mujoco model="geom_flyer">
  <option timestep="0.002"/>
  <worldbody>
    <geom name="obs" type="sphere" size="0.2" pos="0.8 0.1 0.2"/>
    <body name="b" pos="0 0 0">
      <freejoint/>
      <geom name="arm" type="capsule" size="0.05" fromto="0.1 0 0 0.4 0.1 0.05" mass="0.5"/>
      <geom name="core" type="sphere" size="0.1" mass="1"/>
    </body>
  </worldbody>
  <actuator>
    <motor site="thrust" gear="0 0 1 0 0 0" ctrlrange="0 20"/>
  </actuator>
</mujoco>
"#;

fn arm() -> MjcfModel {
    MjcfModel::from_xml(ARM, "geom_arm").expect("the arm derives")
}

fn flyer() -> MjcfModel {
    let xml = FLYER.replace(
        r#"<geom name="core" type="sphere" size="0.1" mass="1"/>"#,
        r#"<geom name="core" type="sphere" size="0.1" mass="1"/><site name="thrust"/>"#,
    );
    MjcfModel::from_xml(&xml, "geom_flyer").expect("the flyer derives")
}

fn named(names: &[&str]) -> RobotGeomSet {
    RobotGeomSet::Named(names.iter().map(|s| s.to_string()).collect())
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// Distance from `p` to the segment `a`–`b`.
fn segment_distance(p: [f64; 3], a: [f64; 3], b: [f64; 3]) -> f64 {
    let (ab, ap) = (sub(b, a), sub(p, a));
    let t = ((ap[0] * ab[0] + ap[1] * ab[1] + ap[2] * ab[2])
        / (ab[0] * ab[0] + ab[1] * ab[1] + ab[2] * ab[2]))
        .clamp(0.0, 1.0);
    norm(sub(
        p,
        [a[0] + t * ab[0], a[1] + t * ab[1], a[2] + t * ab[2]],
    ))
}

/// Random arm states `(q1, q2, q̇1, q̇2)`.
fn arm_states(seed: u64, n: usize) -> Vec<[f64; 4]> {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            [
                r.random_range(-3.0..3.0),
                r.random_range(-1.5..1.5),
                r.random_range(-1.0..1.0),
                r.random_range(-1.0..1.0),
            ]
        })
        .collect()
}

#[test]
fn the_distance_is_mujocos_own_and_the_closed_forms() {
    let model = arm();
    let raw = Arc::new(MjModel::from_xml_string(ARM).expect("raw model"));
    let mut data = MjData::new(Arc::clone(&raw));
    let id = |n: &str| raw.name_to_id(MjtObjBase::mjOBJ_GEOM, n).expect(n);
    let tip_sphere =
        GeomDistance::new(&model, "t", &named(&["tip"]), "obs_sphere", 0.0).expect("tip vs sphere");
    let link_sphere = GeomDistance::new(&model, "l", &named(&["link2"]), "obs_sphere", 0.0)
        .expect("link2 vs sphere");
    let all_box =
        GeomDistance::new(&model, "b", &RobotGeomSet::All, "obs_box", 0.05).expect("all vs box");
    // "all" is every colliding geom on a moving body: not the contact-free `visual`,
    // not the world's geoms.
    assert_eq!(all_box.robot_geoms(), ["link1", "link2", "tip"]);
    let tip_pos =
        SiteDisc::sphere(&model, "p", PointKind::Geom, "tip", [0.0; 3], 1.0).expect("tip reader");
    let elbow_pos =
        SiteDisc::sphere(&model, "p", PointKind::Body, "l2", [0.0; 3], 1.0).expect("elbow reader");
    let (c_obs, r_obs) = ([0.6, 0.5, 0.05], 0.1);
    let (mut worst_mj, mut worst_ss, mut worst_cs, mut worst_min) =
        (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for x in arm_states(7, 200) {
        // MuJoCo's own call on a fresh data of the MJCF as written.
        data.qpos_mut().copy_from_slice(&x[..2]);
        data.kinematics();
        let mj = |d: &mut MjData<Arc<MjModel>>, a: &str, b: &str| {
            d.geom_distance(id(a), id(b), 10.0, None)
        };
        let (d_ts, _, _) = tip_sphere.distance(&x);
        worst_mj = worst_mj.max((d_ts - mj(&mut data, "tip", "obs_sphere")).abs());
        let (d_ls, _, _) = link_sphere.distance(&x);
        worst_mj = worst_mj.max((d_ls - mj(&mut data, "link2", "obs_sphere")).abs());
        // h = margin − d + w.
        let h = all_box.value(&x, &[0.01]);
        let d_min = ["link1", "link2", "tip"]
            .map(|g| mj(&mut data, g, "obs_box"))
            .into_iter()
            .fold(f64::INFINITY, f64::min);
        worst_min = worst_min.max((h - (0.05 - d_min + 0.01)).abs());
        // Closed forms: ‖c_a − c_b‖ − r_a − r_b, and the centre's distance to the
        // segment less both radii.
        let c_tip = tip_pos.site_position(&x);
        worst_ss = worst_ss.max((d_ts - (norm(sub(c_tip, c_obs)) - 0.05 - r_obs)).abs());
        let elbow = elbow_pos.site_position(&x);
        let cs = segment_distance(c_obs, elbow, c_tip) - 0.03 - r_obs;
        worst_cs = worst_cs.max((d_ls - cs).abs());
    }
    println!(
        "geometry distance: vs mj_geomDistance {worst_mj:.1e}, nearest of all {worst_min:.1e}, sphere–sphere closed form {worst_ss:.1e}, capsule–sphere {worst_cs:.1e}"
    );
    assert!(
        worst_mj == 0.0,
        "the barrier's d is not MuJoCo's: {worst_mj:e}"
    );
    assert!(
        worst_min == 0.0,
        "h is not margin − min d + w: {worst_min:e}"
    );
    assert!(worst_ss < 1e-12, "sphere–sphere: {worst_ss:e}");
    assert!(worst_cs < 1e-12, "capsule–sphere: {worst_cs:e}");
}

/// Worst gradient and Hessian errors of `b` against central differences of its value
/// (gradient) and of its gradient and value (Hessian) at the states `xs`, over the
/// coordinates `coords` (the others held). Returns
/// `(grad vs FD value, hess vs FD gradient, hess vs second differences of value,
/// largest |∂h/∂q̇|)`.
fn fd_errors(b: &dyn Barrier, xs: &[Vec<f64>], coords: usize) -> (f64, f64, f64, f64) {
    let n = xs[0].len();
    let w = [0.0];
    let (mut eg, mut eh, mut eh2, mut qd) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for x in xs {
        let mut grad = vec![0.0; n];
        b.gradient(x, &w, &mut grad);
        let mut hess = vec![0.0; n * n];
        b.hessian(x, &w, &mut hess);
        for v in &grad[coords..] {
            qd = qd.max(v.abs());
        }
        for k in 0..coords {
            let step = 1e-6;
            let (mut xp, mut xm) = (x.clone(), x.clone());
            xp[k] += step;
            xm[k] -= step;
            let dv = (b.value(&xp, &w) - b.value(&xm, &w)) / (2.0 * step);
            eg = eg.max((dv - grad[k]).abs());
            let (mut gp, mut gm) = (vec![0.0; n], vec![0.0; n]);
            let hstep = 1e-5;
            let (mut yp, mut ym) = (x.clone(), x.clone());
            yp[k] += hstep;
            ym[k] -= hstep;
            b.gradient(&yp, &w, &mut gp);
            b.gradient(&ym, &w, &mut gm);
            for i in 0..coords {
                let fd = (gp[i] - gm[i]) / (2.0 * hstep);
                eh = eh.max((fd - hess[i * n + k]).abs());
            }
            // Second differences of the value (step 1e-4: the truncation ~h², the
            // rounding ~ε/h²).
            let s = 1e-4;
            for i in 0..coords {
                let at = |di: f64, dk: f64| {
                    let mut y = x.clone();
                    y[i] += di;
                    y[k] += dk;
                    b.value(&y, &w)
                };
                let fd2 = (at(s, s) - at(s, -s) - at(-s, s) + at(-s, -s)) / (4.0 * s * s);
                eh2 = eh2.max((fd2 - hess[i * n + k]).abs());
            }
        }
    }
    (eg, eh, eh2, qd)
}

/// Arm states where the nearest of the measured geoms is the same over the finite
/// differences' stencil (the nearest-of-several is not differentiable where it
/// switches) and the pair is apart or overlapping by more than the stencil.
fn smooth_states(b: &GeomDistance, seed: u64, n: usize) -> Vec<Vec<f64>> {
    arm_states(seed, 20 * n)
        .into_iter()
        .filter(|x| {
            let (d, g, _) = b.distance(x);
            d.abs() > 1e-3
                && [[1e-3, 0.0], [-1e-3, 0.0], [0.0, 1e-3], [0.0, -1e-3]]
                    .iter()
                    .all(|dq| {
                        let y = [x[0] + dq[0], x[1] + dq[1], x[2], x[3]];
                        b.distance(&y).1 == g
                    })
        })
        .take(n)
        .map(|x| x.to_vec())
        .collect()
}

#[test]
fn gradient_and_hessian_match_finite_differences_on_hinges() {
    let model = arm();
    let cases = [
        ("tip", "obs_sphere", named(&["tip"])),
        ("link2", "obs_sphere", named(&["link2"])),
        ("link2", "obs_capsule", named(&["link2"])),
        ("all", "obs_capsule", RobotGeomSet::All),
        ("all", "obs_box", RobotGeomSet::All),
    ];
    for (robot, obstacle, set) in cases {
        let b = GeomDistance::new(&model, "g", &set, obstacle, 0.02).expect(obstacle);
        let mut xs = smooth_states(&b, 11, 40);
        if obstacle == "obs_box" {
            // MuJoCo's box–capsule penetration depth (its contact points, not a signed
            // distance field) is not differentiable along its own normal: measured in
            // penetration, −nᵀJ misses the differences of d by up to 0.11 (2 of 40
            // states). Apart (d > 0), where the filter acts, it is exact.
            let (inside, apart): (Vec<_>, Vec<_>) =
                xs.into_iter().partition(|x| b.distance(x).0 < 0.0);
            let (eg_in, _, _, _) = fd_errors(&b, &inside, 2);
            println!(
                "{robot}–{obstacle}: in penetration ({} states) gradient vs FD {eg_in:.1e} (not asserted)",
                inside.len()
            );
            xs = apart;
        }
        assert!(
            xs.len() >= 20,
            "{robot}–{obstacle}: {} smooth states",
            xs.len()
        );
        // Some of them in penetration (d < 0), where the normal's sign flips.
        let inside = xs.iter().filter(|x| b.distance(x).0 < 0.0).count();
        let (eg, eh, eh2, qd) = fd_errors(&b, &xs, 2);
        println!(
            "{robot}–{obstacle}: {} states ({inside} in penetration): gradient vs FD {eg:.1e}, Hessian vs FD of the gradient {eh:.1e}, vs second differences of the value {eh2:.1e}",
            xs.len()
        );
        assert_eq!(qd, 0.0, "∂h/∂q̇ must be 0");
        // Measured (seed 11, 40 states each): gradient vs FD of the value ≤ 2.1e-10
        // on the analytic pairs (sphere, capsule), Hessian vs FD of the gradient
        // ≤ 2.5e-9 and vs second differences of the value ≤ 6.7e-7 (the second
        // differences' own error); the box apart (38 states): 1.6e-10, 1.8e-8, 1.6e-6.
        let (tg, th) = if obstacle == "obs_box" {
            (1e-5, 1e-2)
        } else {
            (1e-7, 1e-4)
        };
        assert!(eg < tg, "{robot}–{obstacle}: gradient vs FD {eg:e}");
        assert!(
            eh < th,
            "{robot}–{obstacle}: Hessian vs FD of the gradient {eh:e}"
        );
        assert!(
            eh2 < 10.0 * th,
            "{robot}–{obstacle}: Hessian vs second differences {eh2:e}"
        );
    }
}

/// A planted error: the gradient with its sign flipped (what `n = (p_a − p_b)/d`
/// would give) fails the finite-difference check by the gradient's own size.
#[derive(Debug)]
struct Flipped(GeomDistance);

impl Barrier for Flipped {
    fn name(&self) -> &str {
        self.0.name()
    }
    fn noise_dim(&self) -> usize {
        1
    }
    fn value(&self, x: &[f64], w: &[f64]) -> f64 {
        self.0.value(x, w)
    }
    fn gradient(&self, x: &[f64], w: &[f64], grad: &mut [f64]) {
        self.0.gradient(x, w, grad);
        grad.iter_mut().for_each(|g| *g = -*g);
    }
    fn hessian(&self, x: &[f64], w: &[f64], hess: &mut [f64]) {
        self.0.hessian(x, w, hess);
    }
    fn noise_entry(&self, x: &[f64]) -> NoiseEntry {
        self.0.noise_entry(x)
    }
}

#[test]
fn a_flipped_gradient_fails_the_finite_difference_check() {
    let model = arm();
    let b = GeomDistance::new(&model, "g", &named(&["link2"]), "obs_sphere", 0.0).expect("b");
    let xs = smooth_states(&b, 13, 20);
    let flipped =
        Flipped(GeomDistance::new(&model, "g", &named(&["link2"]), "obs_sphere", 0.0).expect("b"));
    let (eg, _, _, _) = fd_errors(&flipped, &xs, 2);
    let (ok, _, _, _) = fd_errors(&b, &xs, 2);
    println!("flipped gradient vs FD: {eg:.2e} (the true one {ok:.1e})");
    assert!(
        eg > 0.1,
        "a sign-flipped gradient passed the FD check ({eg:e})"
    );
    assert!(ok < 1e-7);
}

#[test]
fn the_free_joint_gradient_goes_through_the_quaternion_chain_rule() {
    let model = flyer();
    let b = GeomDistance::new(&model, "g", &RobotGeomSet::All, "obs", 0.0).expect("flyer");
    assert_eq!(b.robot_geoms(), ["arm", "core"]);
    let mut r = ChaCha8Rng::seed_from_u64(5);
    let mut xs = Vec::new();
    while xs.len() < 30 {
        // Positions near the obstacle, a random (non-unit) quaternion, any velocity.
        let mut x = vec![0.0; 13];
        for (k, v) in x.iter_mut().enumerate() {
            *v = if k < 3 {
                r.random_range(-0.2..0.6)
            } else {
                r.random_range(-1.0..1.0)
            };
        }
        let (d, g, _) = b.distance(&x);
        let stable = (0..7).all(|k| {
            let mut y = x.clone();
            y[k] += 1e-3;
            b.distance(&y).1 == g
        });
        if d.abs() > 1e-3 && stable {
            xs.push(x);
        }
    }
    let (eg, eh, eh2, qd) = fd_errors(&b, &xs, 7);
    // The radial direction of the quaternion changes nothing: ∂h/∂q · q = 0.
    let mut radial = 0.0f64;
    for x in &xs {
        let mut g = vec![0.0; 13];
        b.gradient(x, &[0.0], &mut g);
        radial = radial.max((3..7).map(|k| g[k] * x[k]).sum::<f64>().abs());
    }
    println!(
        "free joint: gradient vs FD {eg:.1e}, Hessian vs FD of the gradient {eh:.1e}, vs second differences {eh2:.1e}, ∂h/∂q·q {radial:.1e}"
    );
    assert_eq!(qd, 0.0);
    assert!(eg < 1e-7, "free-joint gradient vs FD {eg:e}");
    assert!(eh < 1e-4, "free-joint Hessian vs FD {eh:e}");
    assert!(
        eh2 < 1e-3,
        "free-joint Hessian vs second differences {eh2:e}"
    );
    assert!(radial < 1e-12, "∂h/∂q · q = {radial:e}");
}

#[test]
fn p_true_is_the_closed_form_and_matches_monte_carlo() {
    let model = arm();
    let b = GeomDistance::new(&model, "g", &RobotGeomSet::All, "obs_sphere", 0.05).expect("b");
    assert!(matches!(b.noise_entry(&[0.0; 4]), NoiseEntry::Additive));
    let truth = Noise::Gaussian {
        mean: 0.0,
        std: 0.03,
    };
    let mut r = ChaCha8Rng::seed_from_u64(99);
    let n = 200_000;
    let mc: Vec<f64> = (0..n).map(|_| truth.sample(&mut r)).collect();
    let mut worst_z = 0.0f64;
    // States with h(x, 0) from well inside to well outside the band the noise reaches.
    let mut checked = 0;
    for x in arm_states(3, 400) {
        let h0 = b.value(&x, &[0.0]);
        if h0.abs() > 0.08 {
            continue;
        }
        let p = violation_probability(&b, &x, &truth, &mc);
        let hits = mc.iter().filter(|w| b.value(&x, &[**w]) > 0.0).count() as f64 / n as f64;
        let se = (p * (1.0 - p) / n as f64).sqrt().max(1.0 / n as f64);
        worst_z = worst_z.max((hits - p).abs() / se);
        checked += 1;
        if checked == 12 {
            break;
        }
    }
    println!(
        "P_true vs Monte Carlo ({n} draws) at {checked} states: worst |MC − P|/se = {worst_z:.2}"
    );
    assert!(checked >= 6, "only {checked} states near the boundary");
    assert!(
        worst_z < 4.0,
        "P_true misses Monte Carlo by {worst_z:.1} standard errors"
    );
}

#[test]
fn bad_geometry_barriers_are_refused_naming_what_is_wrong() {
    let model = arm();
    let err = |r: Result<GeomDistance, MjcfError>| r.expect_err("refused").to_string();
    let e = err(GeomDistance::new(
        &model,
        "g",
        &named(&["nope"]),
        "obs_sphere",
        0.0,
    ));
    assert!(e.contains("no geom `nope`") && e.contains("link1"), "{e}");
    let e = err(GeomDistance::new(
        &model,
        "g",
        &named(&["tip"]),
        "link1",
        0.0,
    ));
    assert!(e.contains("`link1`") && e.contains("world body"), "{e}");
    let e = err(GeomDistance::new(
        &model,
        "g",
        &named(&["obs_box"]),
        "obs_sphere",
        0.0,
    ));
    assert!(e.contains("`obs_box`") && e.contains("moving body"), "{e}");
    let e = err(GeomDistance::new(
        &model,
        "g",
        &named(&["tip"]),
        "obs_sphere",
        -0.1,
    ));
    assert!(e.contains("margin") && e.contains("-0.1"), "{e}");
    let no_colliders = ARM
        .replace(
            r#"type="capsule" size="0.04""#,
            r#"type="capsule" size="0.04" contype="0" conaffinity="0""#,
        )
        .replace(
            r#"type="capsule" size="0.03""#,
            r#"type="capsule" size="0.03" contype="0" conaffinity="0""#,
        )
        .replace(
            r#"type="sphere" size="0.05" pos="0.4 0 0""#,
            r#"type="sphere" size="0.05" pos="0.4 0 0" contype="0" conaffinity="0""#,
        );
    let m = MjcfModel::from_xml(&no_colliders, "quiet").expect("derives");
    let e = err(GeomDistance::new(
        &m,
        "g",
        &RobotGeomSet::All,
        "obs_sphere",
        0.0,
    ));
    assert!(
        e.contains("\"all\"") && e.contains("no collision geom"),
        "{e}"
    );
}

#[test]
fn value_gradient_and_hessian_allocate_nothing() {
    let model = arm();
    let b = GeomDistance::new(&model, "g", &RobotGeomSet::All, "obs_box", 0.02).expect("b");
    let x = [0.4, -0.6, 0.2, 0.1];
    let (mut grad, mut hess) = ([0.0; 4], [0.0; 16]);
    // Warm up (first locks, lazily initialised statics).
    b.hessian(&x, &[0.0], &mut hess);
    let (h, allocations) = drcbf_testkit::alloc::count(|| {
        b.gradient(&x, &[0.0], &mut grad);
        b.hessian(&x, &[0.0], &mut hess);
        b.value(&x, &[0.0])
    });
    eprintln!("geometry barrier value, gradient, Hessian: {allocations} allocations (h = {h:.3})");
    assert_eq!(allocations, 0);
}
