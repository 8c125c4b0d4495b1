//! Free joints: the shipped 3-D quadrotor (`models/quadrotor.xml`) derived from its
//! MJCF, against MuJoCo's own integration and accelerations, the rigid-body
//! equations, and finite differences; the point barrier (site, body, geom) on it.

use drcbf_sim::PointKind;
use mujoco_rs::mujoco_c::mj_integratePos;
use mujoco_rs::prelude::MjtObjBase;

use super::*;

fn quadrotor() -> MjcfModel {
    MjcfModel::from_path(model_path("quadrotor.xml")).expect("the quadrotor derives")
}

/// A random state: position in a 4 m box, a random unit quaternion scaled by `norm`,
/// velocities in ±2 m/s, body rates in ±`w_half` rad/s.
fn random_state(r: &mut ChaCha8Rng, norm: f64, w_half: f64) -> DVector<f64> {
    let mut x = DVector::zeros(13);
    for k in 0..3 {
        x[k] = r.random_range(-2.0..2.0);
    }
    let q: Vec<f64> = (0..4).map(|_| r.random_range(-1.0..1.0)).collect();
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    for k in 0..4 {
        x[3 + k] = norm * q[k] / n;
    }
    for k in 0..3 {
        x[7 + k] = r.random_range(-2.0..2.0);
        x[10 + k] = r.random_range(-w_half..w_half);
    }
    x
}

fn random_input(r: &mut ChaCha8Rng, model: &MjcfModel) -> DVector<f64> {
    let (lo, hi) = model.input_bounds();
    DVector::from_fn(lo.len(), |i, _| r.random_range(lo[i]..hi[i]))
}

/// `(mj_integratePos(q, v, +dt) − mj_integratePos(q, v, −dt)) / 2dt`: MuJoCo's own
/// time derivative of `qpos` along `qvel`.
fn integrate_rate(model: &MjcfModel, x: &DVector<f64>, dt: f64) -> Vec<f64> {
    let (nq, m) = (model.qpos_dim(), model.model());
    let step = |sign: f64| {
        let mut q = x.as_slice()[..nq].to_vec();
        let v = &x.as_slice()[nq..];
        // SAFETY: the model is live; `q` holds nq and `v` nv entries.
        unsafe { mj_integratePos(m.ffi(), q.as_mut_ptr(), v.as_ptr(), sign * dt) };
        q
    };
    let (p, n) = (step(1.0), step(-1.0));
    p.iter()
        .zip(&n)
        .map(|(a, b)| (a - b) / (2.0 * dt))
        .collect()
}

#[test]
fn the_quadrotor_has_the_embedded_state_of_its_free_joint() {
    let model = quadrotor();
    assert_eq!((model.qpos_dim(), model.dofs()), (7, 6));
    assert_eq!((model.state_dim(), model.input_dim()), (13, 4));
    assert_eq!(model.free_joint(), Some((0, 0)));
    let (lo, hi) = model.input_bounds();
    assert_eq!(
        (lo.as_slice(), hi.as_slice()),
        (&[0.0; 4][..], &[4.0; 4][..])
    );
    // Thrust-to-weight about 2.
    let m = model.model().body_mass()[1];
    let tw = hi.sum() / (m * 9.81);
    assert!((1.9..2.2).contains(&tw), "thrust-to-weight {tw}");
}

#[test]
fn the_qpos_rate_is_mujocos_integration_with_the_body_frame_rate() {
    let model = quadrotor();
    let mut r = rng(71);
    let (mut worst, mut world_frame_gap): (f64, f64) = (0.0, f64::INFINITY);
    for _ in 0..50 {
        let x = random_state(&mut r, 1.0, 4.0);
        let f = model.f(&x);
        let mj = integrate_rate(&model, &x, 1e-6);
        worst = worst.max(max_diff(&f.as_slice()[..7], &mj));
        // The planted error: ω read in world axes, q̇ = ½ (0, ω) ⊗ q.
        let (q, w) = (&x.as_slice()[3..7], &x.as_slice()[10..13]);
        let world = [
            -0.5 * (w[0] * q[1] + w[1] * q[2] + w[2] * q[3]),
            0.5 * (w[0] * q[0] + w[1] * q[3] - w[2] * q[2]),
            0.5 * (w[1] * q[0] + w[2] * q[1] - w[0] * q[3]),
            0.5 * (w[2] * q[0] + w[0] * q[2] - w[1] * q[1]),
        ];
        world_frame_gap = world_frame_gap.min(max_diff(&world, &mj[3..7]));
    }
    eprintln!(
        "quadrotor qpos rate vs mj_integratePos: worst {worst:.2e}; world-frame ω would miss by ≥ {world_frame_gap:.2e}"
    );
    assert!(worst < 1e-8, "{worst}");
    assert!(world_frame_gap > 1e-3, "{world_frame_gap}");
}

#[test]
fn the_quadrotor_f_and_g_are_mujocos_accelerations() {
    let model = quadrotor();
    let mut r = rng(72);
    let (mut worst, mut worst_f, mut worst_g): (f64, f64, f64) = (0.0, 0.0, 0.0);
    for _ in 0..50 {
        let x = random_state(&mut r, 1.0, 6.0);
        let u = random_input(&mut r, &model);
        let xdot = model.xdot(&x, &u);
        let qacc = mujoco_qacc(&model, &x, &u);
        worst = worst.max(max_diff(&xdot.as_slice()[7..], &qacc));
        // f is MuJoCo's qacc at u = 0; each column of g a difference of qacc over ctrl.
        let zero = DVector::zeros(4);
        let f = model.f(&x);
        worst_f = worst_f.max(max_diff(
            &f.as_slice()[7..],
            &mujoco_qacc(&model, &x, &zero),
        ));
        let g = model.g(&x);
        // Inside the box (MuJoCo clamps ctrl to ctrlrange): about u = 2 ± 0.5.
        for a in 0..4 {
            let (mut up, mut um) = (DVector::from_element(4, 2.0), DVector::from_element(4, 2.0));
            up[a] += 0.5;
            um[a] -= 0.5;
            let (ap, am) = (mujoco_qacc(&model, &x, &up), mujoco_qacc(&model, &x, &um));
            let col: Vec<f64> = ap.iter().zip(&am).map(|(p, m)| p - m).collect();
            worst_g = worst_g.max(max_diff(&g.column(a).as_slice()[7..], &col));
        }
        // g's qpos block is zero.
        assert!(g.rows(0, 7).iter().all(|v| *v == 0.0));
    }
    eprintln!(
        "quadrotor vs MuJoCo's qacc: f + g u {worst:.2e}, f (u = 0) {worst_f:.2e}, g by differences over ctrl {worst_g:.2e}"
    );
    assert!(worst < 1e-10, "{worst}");
    assert!(worst_f < 1e-10 && worst_g < 1e-10, "{worst_f} {worst_g}");
}

/// The rigid-body quadrotor read from the compiled model: mass, diagonal inertia,
/// rotor positions and reaction coefficients. `gyro_sign` = 1 is the right equation
/// (`J ω̇ = τ − ω × J ω`); −1 is a planted error.
fn rigid_body_acc(
    model: &MjcfModel,
    x: &DVector<f64>,
    u: &DVector<f64>,
    gyro_sign: f64,
) -> Vec<f64> {
    let m = model.model();
    let body = m.name_to_id(MjtObjBase::mjOBJ_BODY, "quadrotor").unwrap();
    let mass = m.body_mass()[body];
    let inertia = m.body_inertia()[body];
    // The explicit inertial is diagonal at the origin: no rotation of the principal axes.
    assert_eq!(m.body_iquat()[body], [1.0, 0.0, 0.0, 0.0]);
    assert_eq!(m.body_ipos()[body], [0.0, 0.0, 0.0]);
    let q: Vec<f64> = x.as_slice()[3..7].to_vec();
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    let (w, a, b, c) = (q[0] / n, q[1] / n, q[2] / n, q[3] / n);
    let r_e3 = [
        2.0 * (a * c + w * b),
        2.0 * (b * c - w * a),
        1.0 - 2.0 * (a * a + b * b),
    ];
    let omega = &x.as_slice()[10..13];
    let thrust: f64 = u.iter().sum();
    let mut acc = vec![0.0; 6];
    for k in 0..3 {
        acc[k] = r_e3[k] * thrust / mass + m.opt().gravity[k];
    }
    let mut tau = [0.0; 3];
    for i in 0..4 {
        let site = m
            .name_to_id(MjtObjBase::mjOBJ_SITE, &format!("rotor_{}", i + 1))
            .unwrap();
        let p = m.site_pos()[site];
        let gear = m.actuator_gear()[i];
        // r × (0, 0, T) = (r_y T, −r_x T, 0), plus the reaction torque c T about z.
        tau[0] += p[1] * u[i];
        tau[1] -= p[0] * u[i];
        tau[2] += gear[5] * u[i];
    }
    let jw = [
        inertia[0] * omega[0],
        inertia[1] * omega[1],
        inertia[2] * omega[2],
    ];
    let gyro = [
        omega[1] * jw[2] - omega[2] * jw[1],
        omega[2] * jw[0] - omega[0] * jw[2],
        omega[0] * jw[1] - omega[1] * jw[0],
    ];
    for k in 0..3 {
        acc[3 + k] = (tau[k] - gyro_sign * gyro[k]) / inertia[k];
    }
    acc
}

#[test]
fn the_quadrotor_is_the_rigid_body_equations() {
    let model = quadrotor();
    let mut r = rng(73);
    let (mut worst, mut planted): (f64, f64) = (0.0, f64::INFINITY);
    for _ in 0..50 {
        let x = random_state(&mut r, 1.0, 6.0);
        let u = random_input(&mut r, &model);
        let xdot = model.xdot(&x, &u);
        let acc = rigid_body_acc(&model, &x, &u, 1.0);
        let scale = max_abs(acc.iter().copied()).max(1.0);
        worst = worst.max(max_diff(&xdot.as_slice()[7..], &acc) / scale);
        let wrong = rigid_body_acc(&model, &x, &u, -1.0);
        planted = planted.min(max_diff(&xdot.as_slice()[7..], &wrong) / scale);
    }
    eprintln!(
        "quadrotor vs m v̇ = R e3 ΣT − m g e3, J ω̇ = τ − ω × Jω: worst {worst:.2e} (relative); a flipped gyroscopic term misses by ≥ {planted:.2e}"
    );
    assert!(worst < 1e-12, "{worst}");
    assert!(planted > 1e-3, "{planted}");
}

#[test]
fn the_quadrotor_jacobian_matches_differences_and_ignores_the_quaternion_norm() {
    let model = quadrotor();
    let mut r = rng(74);
    let (mut worst, mut radial): (f64, f64) = (0.0, 0.0);
    for norm in [1.0, 0.7, 1.3] {
        for _ in 0..10 {
            let x = random_state(&mut r, norm, 4.0);
            let jf = model.jac_f(&x);
            let fd = fd_jacobian(&model, &x, 1e-5);
            worst = worst.max(rel_err(&jf, &fd));
            // MuJoCo normalises the quaternion: the accelerations do not change along q.
            let mut dir = DVector::zeros(13);
            dir.rows_mut(3, 4).copy_from(&x.rows(3, 4));
            let along = &jf * &dir;
            radial = radial.max(max_abs(along.rows(7, 6).iter().copied()));
            // The qpos block is exact and ½ q ⊗ (0, ω) is linear in q.
            let f = model.f(&x);
            let expect = f.rows(3, 4);
            assert!(max_diff(along.rows(3, 4).as_slice(), expect.as_slice()) < 1e-12);
        }
    }
    eprintln!(
        "quadrotor ∂f/∂x vs differences (step 1e-5): {worst:.2e} (relative); acceleration along q: {radial:.2e}"
    );
    assert!(worst < 1e-6, "{worst}");
    assert!(radial < 1e-6, "{radial}");
}

/// `∂h/∂qpos` by central differences of the value (step 1e-6), `qvel` entries zero.
fn fd_gradient(b: &SiteDisc, x: &[f64], nq: usize) -> Vec<f64> {
    (0..x.len())
        .map(|j| {
            if j >= nq {
                return 0.0;
            }
            let h = 1e-6;
            let (mut xp, mut xm) = (x.to_vec(), x.to_vec());
            xp[j] += h;
            xm[j] -= h;
            (b.value(&xp, &[0.0]) - b.value(&xm, &[0.0])) / (xp[j] - xm[j])
        })
        .collect()
}

#[test]
fn the_point_barrier_on_a_free_body_has_the_exact_qpos_gradient() {
    let model = quadrotor();
    let cases = [
        (PointKind::Site, "rotor_3"),
        (PointKind::Body, "quadrotor"),
        (PointKind::Geom, "prop_2"),
    ];
    let mut r = rng(75);
    for (kind, name) in cases {
        let b = SiteDisc::sphere(&model, "s", kind, name, [0.4, -0.3, 1.1], 0.5).unwrap();
        assert_eq!(
            (b.point_kind(), b.site(), b.axes()),
            (kind, name, &[0, 1, 2][..])
        );
        let (mut worst_g, mut worst_h, mut worst_radial): (f64, f64, f64) = (0.0, 0.0, 0.0);
        for norm in [1.0, 0.8, 1.25] {
            for _ in 0..8 {
                let x = random_state(&mut r, norm, 3.0);
                let x = x.as_slice();
                let mut g = vec![0.0; 13];
                b.gradient(x, &[0.0], &mut g);
                let fd = fd_gradient(&b, x, 7);
                let scale = max_abs(fd.iter().copied()).max(1.0);
                worst_g = worst_g.max(max_diff(&g, &fd) / scale);
                // Along the quaternion itself h does not change.
                let radial: f64 = (0..4).map(|k| g[3 + k] * x[3 + k]).sum();
                worst_radial = worst_radial.max(radial.abs());
                // The Hessian against differences of the exact gradient (step 1e-5).
                let mut hess = vec![0.0; 169];
                b.hessian(x, &[0.0], &mut hess);
                for j in 0..7 {
                    let h = 1e-5;
                    let (mut xp, mut xm) = (x.to_vec(), x.to_vec());
                    xp[j] += h;
                    xm[j] -= h;
                    let (mut gp, mut gm) = (vec![0.0; 13], vec![0.0; 13]);
                    b.gradient(&xp, &[0.0], &mut gp);
                    b.gradient(&xm, &[0.0], &mut gm);
                    for i in 0..13 {
                        let col = (gp[i] - gm[i]) / (xp[j] - xm[j]);
                        worst_h = worst_h.max((hess[i * 13 + j] - col).abs() / scale);
                    }
                }
                assert!(hess[7 * 13 + 7] == 0.0 && hess[12 * 13 + 3] == 0.0);
            }
        }
        eprintln!(
            "{} `{name}`: gradient vs differences {worst_g:.2e}, Hessian {worst_h:.2e} (relative), ∂h/∂q · q {worst_radial:.2e}",
            kind.label()
        );
        assert!(worst_g < 1e-7, "{worst_g}");
        assert!(worst_h < 1e-5, "{worst_h}");
        assert!(worst_radial < 1e-9, "{worst_radial}");
    }
}

#[test]
fn the_tangent_gradient_alone_would_be_caught() {
    // The planted error: ∂h/∂qvel (mj_jacSite's) used as if it were ∂h/∂qpos. It is
    // not even the right length, and padded with zeros it misses the differences.
    let model = quadrotor();
    let b = SiteDisc::sphere(
        &model,
        "s",
        PointKind::Site,
        "rotor_1",
        [0.4, -0.3, 1.1],
        0.5,
    )
    .unwrap();
    let x = random_state(&mut rng(76), 1.0, 1.0);
    let (p, jac) = b.site_kinematics(x.as_slice());
    let d = [p[0] - 0.4, p[1] + 0.3, p[2] - 1.1];
    let mut tangent = vec![0.0; 13];
    for i in 0..6 {
        tangent[i] = -2.0 * (0..3).map(|k| d[k] * jac[k * 6 + i]).sum::<f64>();
    }
    let fd = fd_gradient(&b, x.as_slice(), 7);
    let miss = max_diff(&tangent, &fd);
    eprintln!("tangent gradient as a qpos gradient misses by {miss:.2e}");
    assert!(miss > 1e-2, "{miss}");
}

#[test]
fn an_unknown_point_lists_the_names_of_its_kind() {
    let model = quadrotor();
    for (kind, name, known) in [
        (PointKind::Site, "tip", "rotor_4"),
        (PointKind::Body, "frame", "quadrotor"),
        (PointKind::Geom, "rotor", "prop_1"),
    ] {
        let err = SiteDisc::sphere(&model, "s", kind, name, [0.0; 3], 1.0).unwrap_err();
        eprintln!("{err}");
        assert!(
            matches!(&err, MjcfError::UnknownSite { kind: k, site: n, available, .. }
                if *k == kind.label() && n == name && available.iter().any(|a| a == known)),
            "{err:?}"
        );
        assert!(err.to_string().contains(known), "{err}");
    }
    // A non-finite centre.
    let err = SiteDisc::sphere(
        &model,
        "s",
        PointKind::Site,
        "centre",
        [0.0, f64::NAN, 0.0],
        1.0,
    )
    .unwrap_err();
    assert!(matches!(err, MjcfError::InvalidParameter { .. }), "{err:?}");
    // A sphere has no choice of plane.
    let s = SiteDisc::sphere(&model, "s", PointKind::Site, "centre", [0.0; 3], 1.0).unwrap();
    assert!(s.with_axes([0, 2]).is_err());
}

#[test]
fn the_difference_of_positions_is_mujocos_on_the_quaternion() {
    // The joint-pd error q_target ⊖ q: the local rotation vector for the free joint's
    // quaternion (a turn of 0.3 rad about body z), plain differences elsewhere.
    let model = quadrotor();
    let from = [0.5, -1.0, 2.0, 1.0, 0.0, 0.0, 0.0];
    let (s, c) = 0.15f64.sin_cos();
    let to = [1.5, 1.0, 5.0, c, 0.0, 0.0, s];
    let mut d = [0.0; 6];
    model.qpos_difference(&from, &to, &mut d);
    let want = [1.0, 2.0, 3.0, 0.0, 0.0, 0.3];
    eprintln!("quadrotor qpos difference {d:?}");
    assert!(max_diff(&d, &want) < 1e-14, "{d:?}");
    // Subtracting the quaternions' entries would be the planted error: far off.
    assert!((to[6] - from[6] - 0.3f64).abs() > 0.1);
    // Hinges and slides: exactly `to − from`.
    let arm = arm();
    let (a, b) = ([0.3, -1.2], [1.1, 0.4]);
    let mut e = [0.0; 2];
    arm.qpos_difference(&a, &b, &mut e);
    assert_eq!(e, [b[0] - a[0], b[1] - a[1]]);
}

#[test]
fn the_quadrotor_and_its_sphere_allocate_nothing() {
    let model = quadrotor();
    let b = SiteDisc::sphere(
        &model,
        "s",
        PointKind::Body,
        "quadrotor",
        [1.0, 0.0, 1.6],
        0.5,
    )
    .unwrap();
    let x = random_state(&mut rng(77), 1.0, 2.0);
    let (mut f, mut g, mut jf) = (
        DVector::zeros(13),
        DMatrix::zeros(13, 4),
        DMatrix::zeros(13, 13),
    );
    let (mut grad, mut hess) = ([0.0; 13], [0.0; 169]);
    model.eval_into(&x, &mut f, &mut g, &mut jf);
    b.hessian(x.as_slice(), &[0.0], &mut hess);
    let (h, allocations) = drcbf_testkit::alloc::count(|| {
        model.eval_into(&x, &mut f, &mut g, &mut jf);
        b.gradient(x.as_slice(), &[0.0], &mut grad);
        b.hessian(x.as_slice(), &[0.0], &mut hess);
        b.value(x.as_slice(), &[0.0])
    });
    eprintln!("quadrotor eval_into + sphere value, gradient, Hessian: {allocations} allocations (h = {h:.3})");
    assert_eq!(allocations, 0);
    // eval_into agrees with f, g and jac_f.
    assert_eq!(f, model.f(&x));
    assert_eq!(g, model.g(&x));
    assert_eq!(jf, model.jac_f(&x));
}
