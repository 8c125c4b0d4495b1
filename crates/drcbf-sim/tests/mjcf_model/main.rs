//! The control-affine model and the site barrier derived from an MJCF
//! (`drcbf_sim::mjcf`), against closed forms: the double integrator, the textbook
//! two-link arm, the hand-written planar quadcopter and the unicycle's servo lag; their
//! derivatives against finite differences (what they refuse: `mjcf_refusals.rs`).
//!
//! Every test prints its worst measured error (`--nocapture` shows them).

use std::sync::Arc;

use drcbf_core::barrier::{Barrier, NoiseEntry};
use drcbf_core::dynamics::{ControlAffine, PlanarQuadcopter, Unicycle};
use drcbf_sim::mjcf::{fd_step, ForceLimits, FD_REL_STEP};
use drcbf_sim::{MjcfError, MjcfModel, MjcfOptions, SharedModel, SiteDisc};
use mujoco_rs::prelude::MjData;
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[path = "../mjcf_common/mod.rs"]
mod mjcf_common;
use mjcf_common::point_mass_variant;

// Every allocation of a counting thread is counted (drcbf_testkit::alloc).
#[global_allocator]
static GLOBAL: drcbf_testkit::alloc::Counting = drcbf_testkit::alloc::Counting;
use drcbf_testkit::model_path;

/// A test model of `tests/models/`.
fn test_model(name: &str) -> String {
    format!("{}/tests/models/{name}", env!("CARGO_MANIFEST_DIR"))
}

fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

fn uniform(rng: &mut ChaCha8Rng, n: usize, half_width: f64) -> DVector<f64> {
    DVector::from_fn(n, |_, _| rng.random_range(-half_width..half_width))
}

fn max_abs(m: impl IntoIterator<Item = f64>) -> f64 {
    m.into_iter().fold(0.0, |a, v| a.max(v.abs()))
}

/// Largest `|a − b|`, elementwise.
fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    max_abs(a.iter().zip(b).map(|(x, y)| x - y))
}

/// MuJoCo's own unconstrained acceleration `qacc_smooth` at `x` with `ctrl = u`, on a
/// fresh data of the derived model's `MjModel` (a check independent of the derived
/// model's assembly of f and g).
fn mujoco_qacc(model: &MjcfModel, x: &DVector<f64>, u: &DVector<f64>) -> Vec<f64> {
    let nq = model.qpos_dim();
    let mut d = MjData::new(Arc::clone(model.model()));
    d.qpos_mut().copy_from_slice(&x.as_slice()[..nq]);
    d.qvel_mut().copy_from_slice(&x.as_slice()[nq..]);
    d.ctrl_mut().copy_from_slice(u.as_slice());
    d.forward();
    d.qacc_smooth().to_vec()
}

/// Worst `|(f + g u)_v − qacc_smooth|` over `states` random states with velocities in
/// `±v_half` and random inputs inside the box shrunk by `u_shrink`.
fn worst_against_mujoco(
    model: &MjcfModel,
    seed: u64,
    states: usize,
    q_half: f64,
    v_half: f64,
    u_shrink: f64,
) -> f64 {
    let nv = model.dofs();
    let (lo, hi) = model.input_bounds();
    let mut r = rng(seed);
    let mut worst: f64 = 0.0;
    for _ in 0..states {
        let mut x = uniform(&mut r, 2 * nv, q_half);
        for i in nv..2 * nv {
            x[i] = r.random_range(-v_half..v_half);
        }
        let u = DVector::from_fn(lo.len(), |i, _| {
            let (a, b) = (lo[i] * u_shrink, hi[i] * u_shrink);
            if a < b {
                r.random_range(a..b)
            } else {
                a
            }
        });
        let xdot = model.xdot(&x, &u);
        let qacc = mujoco_qacc(model, &x, &u);
        worst = worst.max(max_diff(&xdot.as_slice()[nv..], &qacc));
        worst = worst.max(max_diff(&xdot.as_slice()[..nv], &x.as_slice()[nv..]));
    }
    worst
}

/// Central difference of `model.f` with the step `rel · max(1, |x_j|)`.
fn fd_jacobian(model: &dyn ControlAffine, x: &DVector<f64>, rel: f64) -> DMatrix<f64> {
    let n = x.len();
    let mut j = DMatrix::zeros(n, n);
    for c in 0..n {
        let h = rel * x[c].abs().max(1.0);
        let (mut xp, mut xm) = (x.clone(), x.clone());
        xp[c] += h;
        xm[c] -= h;
        let df = (model.f(&xp) - model.f(&xm)) / (xp[c] - xm[c]);
        j.set_column(c, &df);
    }
    j
}

/// `max |J − J_ref| / max(1, max |J_ref|)`.
fn rel_err(j: &DMatrix<f64>, reference: &DMatrix<f64>) -> f64 {
    max_diff(j.as_slice(), reference.as_slice()) / max_abs(reference.iter().copied()).max(1.0)
}

// ---------------------------------------------------------------- the point mass

#[test]
fn point_mass_is_the_double_integrator() {
    let model = MjcfModel::from_path(test_model("double_integrator_2kg.xml")).expect("point mass");
    assert_eq!((model.state_dim(), model.input_dim()), (4, 2));
    assert_eq!(model.joint_names(), ["x", "y"]);
    assert_eq!(model.actuator_names(), ["ux", "uy"]);
    let mass = 2.0;
    let mut r = rng(1);
    let (mut worst_f, mut worst_g, mut worst_j): (f64, f64, f64) = (0.0, 0.0, 0.0);
    for _ in 0..50 {
        let x = uniform(&mut r, 4, 3.0);
        let f = model.f(&x);
        let f_exact = [x[2], x[3], 0.0, 0.0];
        worst_f = worst_f.max(max_diff(f.as_slice(), &f_exact));
        let g = model.g(&x);
        let g_exact = DMatrix::from_row_slice(
            4,
            2,
            &[0.0, 0.0, 0.0, 0.0, 1.0 / mass, 0.0, 0.0, 1.0 / mass],
        );
        worst_g = worst_g.max(max_diff(g.as_slice(), g_exact.as_slice()));
        let mut j_exact = DMatrix::zeros(4, 4);
        j_exact[(0, 2)] = 1.0;
        j_exact[(1, 3)] = 1.0;
        worst_j = worst_j.max(max_diff(model.jac_f(&x).as_slice(), j_exact.as_slice()));
    }
    let worst_mj = worst_against_mujoco(&model, 2, 50, 3.0, 3.0, 1.0);
    eprintln!(
        "point mass: |f − (v, 0)| ≤ {worst_f:.2e}, |g − (0; I/m)| ≤ {worst_g:.2e}, \
         |∂f/∂x − [0 I; 0 0]| ≤ {worst_j:.2e}, |f + g u − MuJoCo qacc| ≤ {worst_mj:.2e}"
    );
    assert!(worst_f <= 1e-9 && worst_g <= 1e-9 && worst_j <= 1e-9 && worst_mj <= 1e-9);
    let (lo, hi) = model.input_bounds();
    assert_eq!(
        (lo.as_slice(), hi.as_slice()),
        (&[-2.0, -2.0][..], &[2.0, 2.0][..])
    );
}

#[test]
fn damping_and_servo_biases_go_into_f() {
    let (m, b, kp, kv) = (2.0, 0.3, 4.0, 1.5);
    let damped = MjcfModel::from_xml(
        &point_mass_variant(
            &format!(r#"damping="{b}""#),
            r#"<motor joint="x" ctrlrange="-1 1"/><motor joint="y" ctrlrange="-1 1"/>"#,
        ),
        "damped",
    )
    .expect("damped point mass");
    let servos = MjcfModel::from_xml(
        &point_mass_variant(
            "",
            &format!(
                r#"<position name="px" joint="x" kp="{kp}" ctrlrange="-1 1"/>
                   <velocity name="vy" joint="y" kv="{kv}" ctrlrange="-1 1"/>"#
            ),
        ),
        "servos",
    )
    .expect("servo point mass");
    let mut r = rng(3);
    let mut worst: f64 = 0.0;
    for _ in 0..30 {
        let x = uniform(&mut r, 4, 2.0);
        let f = damped.f(&x);
        worst = worst.max(max_diff(f.as_slice(), &[x[2], x[3], -b * x[2] / m, 0.0]));
        let f = servos.f(&x);
        worst = worst.max(max_diff(
            f.as_slice(),
            &[x[2], x[3], -kp * x[0] / m, -kv * x[3] / m],
        ));
        let g = servos.g(&x);
        worst = worst.max(max_diff(
            g.as_slice(),
            &[0.0, 0.0, kp / m, 0.0, 0.0, 0.0, 0.0, kv / m],
        ));
    }
    let worst_mj = worst_against_mujoco(&damped, 4, 30, 2.0, 2.0, 1.0)
        .max(worst_against_mujoco(&servos, 5, 30, 2.0, 2.0, 1.0));
    eprintln!(
        "damped point mass and servos: |f, g − closed form| ≤ {worst:.2e}, |f + g u − MuJoCo qacc| ≤ {worst_mj:.2e}"
    );
    assert!(worst <= 1e-9 && worst_mj <= 1e-9);
}

/// A spring-damper joint with a position servo with damping (`kp`, `kv`), and a
/// `damper` actuator, whose gain `−kv q̇` depends on the state (gaintype affine): f and
/// g against MuJoCo's own acceleration.
#[test]
fn affine_gains_springs_and_servo_damping_agree_with_mujoco() {
    let (m, k, b, kp, kv, kd) = (2.0, 3.0, 0.7, 4.0, 0.5, 2.0);
    let model = MjcfModel::from_xml(
        &point_mass_variant(
            &format!(r#"damping="{b}" stiffness="{k}""#),
            &format!(
                r#"<position joint="x" kp="{kp}" kv="{kv}" ctrlrange="-1 1"/>
                   <damper joint="y" kv="{kd}" ctrlrange="0 1"/>"#
            ),
        ),
        "spring-damper",
    )
    .expect("spring-damper");
    let mut r = rng(6);
    let mut worst: f64 = 0.0;
    for _ in 0..30 {
        let x = uniform(&mut r, 4, 2.0);
        let f = model.f(&x);
        let fx = (-k * x[0] - b * x[2] - kp * x[0] - kv * x[2]) / m;
        worst = worst.max(max_diff(f.as_slice(), &[x[2], x[3], fx, 0.0]));
        let g = model.g(&x);
        worst = worst.max(max_diff(
            g.as_slice(),
            &[0.0, 0.0, kp / m, 0.0, 0.0, 0.0, 0.0, -kd * x[3] / m],
        ));
    }
    let worst_mj = worst_against_mujoco(&model, 7, 30, 2.0, 2.0, 1.0);
    eprintln!(
        "spring-damper, damped position servo, damper actuator: |f, g − closed form| ≤ {worst:.2e}, \
         |f + g u − MuJoCo qacc| ≤ {worst_mj:.2e}"
    );
    assert!(worst <= 1e-9 && worst_mj <= 1e-9);
}

/// Gravity compensation routed through the actuators (`actuatorgravcomp`) is part of
/// `qfrc_actuator`, not `qfrc_passive`: the derived drift carries it.
#[test]
fn actuator_gravity_compensation_is_in_the_drift() {
    let xml = std::fs::read_to_string(test_model("textbook_two_link_arm.xml"))
        .expect("arm MJCF")
        .replace(
            r#"<body name="link1" pos="0 0 0">"#,
            r#"<body name="link1" pos="0 0 0" gravcomp="1">"#,
        )
        .replace(
            r#"<body name="link2" pos="1.0 0 0">"#,
            r#"<body name="link2" pos="1.0 0 0" gravcomp="1">"#,
        )
        .replace(
            r#"<joint name="shoulder" type="hinge" axis="0 0 1"/>"#,
            r#"<joint name="shoulder" type="hinge" axis="0 0 1" actuatorgravcomp="true"/>"#,
        );
    let model = MjcfModel::from_xml(&xml, "arm with gravcomp").expect("arm with gravcomp");
    let mut r = rng(8);
    let mut worst: f64 = 0.0;
    for _ in 0..30 {
        let x = uniform(&mut r, 4, 3.0);
        let t = model.terms(&x);
        // Full compensation: the actuator path cancels G1 on the shoulder, the passive
        // path G2 on the elbow; only C q̇ remains.
        let x0 = [x[0], x[1], 0.0, 0.0];
        let gravity = ARM.bias(&x0);
        worst = worst.max((t.qfrc_actuator_bias[0] - gravity[0]).abs());
        worst = worst.max((t.qfrc_passive[1] - gravity[1]).abs());
        worst = worst.max(t.qfrc_actuator_bias[1].abs().max(t.qfrc_passive[0].abs()));
    }
    let worst_mj = worst_against_mujoco(&model, 9, 30, 3.0, 3.0, 1.0);
    eprintln!(
        "arm with gravcomp (shoulder through the actuators): |compensation − G| ≤ {worst:.2e}, \
         |f + g u − MuJoCo qacc| ≤ {worst_mj:.2e}"
    );
    assert!(worst <= 1e-9 && worst_mj <= 1e-9);
}

// ---------------------------------------------------------------- the two-link arm

/// The textbook planar two-link arm of `tests/models/textbook_two_link_arm.xml`.
struct Arm {
    m1: f64,
    m2: f64,
    l1: f64,
    l2: f64,
    lc1: f64,
    lc2: f64,
    i1: f64,
    i2: f64,
    g: f64,
}

const ARM: Arm = Arm {
    m1: 1.0,
    m2: 0.5,
    l1: 1.0,
    l2: 0.8,
    lc1: 0.5,
    lc2: 0.4,
    i1: 0.02,
    i2: 0.01,
    g: 9.81,
};

impl Arm {
    /// `M(q)`, row-major.
    fn mass(&self, q2: f64) -> [f64; 4] {
        let c2 = q2.cos();
        let m11 = self.m1 * self.lc1.powi(2)
            + self.m2 * (self.l1.powi(2) + self.lc2.powi(2) + 2.0 * self.l1 * self.lc2 * c2)
            + self.i1
            + self.i2;
        let m12 = self.m2 * (self.lc2.powi(2) + self.l1 * self.lc2 * c2) + self.i2;
        let m22 = self.m2 * self.lc2.powi(2) + self.i2;
        [m11, m12, m12, m22]
    }

    /// `C(q, q̇) q̇ + G(q)` with `h = −m2 l1 lc2 sin q2`, gravity along −y.
    fn bias(&self, x: &[f64]) -> [f64; 2] {
        let (q1, q2, w1, w2) = (x[0], x[1], x[2], x[3]);
        let h = -self.m2 * self.l1 * self.lc2 * q2.sin();
        let c = [h * (2.0 * w1 * w2 + w2 * w2), -h * w1 * w1];
        let g1 = (self.m1 * self.lc1 + self.m2 * self.l1) * self.g * q1.cos()
            + self.m2 * self.lc2 * self.g * (q1 + q2).cos();
        let g2 = self.m2 * self.lc2 * self.g * (q1 + q2).cos();
        [c[0] + g1, c[1] + g2]
    }

    /// `M⁻¹ y`.
    fn solve(&self, q2: f64, y: [f64; 2]) -> [f64; 2] {
        let [a, b, _, d] = self.mass(q2);
        let det = a * d - b * b;
        [(d * y[0] - b * y[1]) / det, (a * y[1] - b * y[0]) / det]
    }

    /// `f(x) = (q̇, −M⁻¹ (C q̇ + G))`.
    fn f(&self, x: &[f64]) -> [f64; 4] {
        let b = self.bias(x);
        let a = self.solve(x[1], [-b[0], -b[1]]);
        [x[2], x[3], a[0], a[1]]
    }

    /// The end effector `p(q)`, its Jacobian (row-major) and the Hessians of `p_x`, `p_y`.
    fn ee(&self, q: &[f64]) -> ([f64; 2], [f64; 4], [[f64; 4]; 2]) {
        let (s1, c1) = q[0].sin_cos();
        let (s12, c12) = (q[0] + q[1]).sin_cos();
        let (l1, l2) = (self.l1, self.l2);
        let p = [l1 * c1 + l2 * c12, l1 * s1 + l2 * s12];
        let j = [-l1 * s1 - l2 * s12, -l2 * s12, l1 * c1 + l2 * c12, l2 * c12];
        let hx = [-l1 * c1 - l2 * c12, -l2 * c12, -l2 * c12, -l2 * c12];
        let hy = [-l1 * s1 - l2 * s12, -l2 * s12, -l2 * s12, -l2 * s12];
        (p, j, [hx, hy])
    }
}

/// The textbook model as a `ControlAffine` (for its finite-difference Jacobian).
struct TextbookArm;

impl ControlAffine for TextbookArm {
    fn state_dim(&self) -> usize {
        4
    }
    fn input_dim(&self) -> usize {
        2
    }
    fn f(&self, x: &DVector<f64>) -> DVector<f64> {
        DVector::from_row_slice(&ARM.f(x.as_slice()))
    }
    fn g(&self, x: &DVector<f64>) -> DMatrix<f64> {
        let c0 = ARM.solve(x[1], [1.0, 0.0]);
        let c1 = ARM.solve(x[1], [0.0, 1.0]);
        DMatrix::from_row_slice(4, 2, &[0.0, 0.0, 0.0, 0.0, c0[0], c1[0], c0[1], c1[1]])
    }
    fn jac_f(&self, x: &DVector<f64>) -> DMatrix<f64> {
        fd_jacobian(self, x, 1e-5)
    }
    fn input_bounds(&self) -> (DVector<f64>, DVector<f64>) {
        unreachable!()
    }
}

fn arm() -> MjcfModel {
    MjcfModel::from_path(test_model("textbook_two_link_arm.xml")).expect("two-link arm")
}

#[test]
fn two_link_arm_matches_the_textbook_formulas() {
    let model = arm();
    assert_eq!(model.joint_names(), ["shoulder", "elbow"]);
    let mut r = rng(11);
    let (mut worst_m, mut worst_b, mut worst_f, mut worst_g, mut worst_j): (
        f64,
        f64,
        f64,
        f64,
        f64,
    ) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for _ in 0..50 {
        let x = uniform(&mut r, 4, 3.0);
        let t = model.terms(&x);
        let m_ref = ARM.mass(x[1]);
        worst_m = worst_m.max(max_diff(t.mass.transpose().as_slice(), &m_ref) / max_abs(m_ref));
        let b_ref = ARM.bias(x.as_slice());
        worst_b = worst_b.max(max_diff(t.qfrc_bias.as_slice(), &b_ref) / max_abs(b_ref).max(1.0));
        assert!(max_abs(t.qfrc_passive.iter().copied()) == 0.0);
        assert!(max_abs(t.qfrc_actuator_bias.iter().copied()) == 0.0);
        assert_eq!(t.actuation, DMatrix::identity(2, 2));
        let f_ref = ARM.f(x.as_slice());
        worst_f = worst_f.max(max_diff(model.f(&x).as_slice(), &f_ref) / max_abs(f_ref).max(1.0));
        let g_ref = TextbookArm.g(&x);
        worst_g = worst_g.max(rel_err(&model.g(&x), &g_ref));
        worst_j = worst_j.max(rel_err(&model.jac_f(&x), &TextbookArm.jac_f(&x)));
    }
    let worst_mj = worst_against_mujoco(&model, 12, 50, 3.0, 3.0, 1.0);
    eprintln!(
        "two-link arm (relative): M {worst_m:.2e}, C q̇ + G {worst_b:.2e}, f {worst_f:.2e}, g {worst_g:.2e}, \
         ∂f/∂x vs FD of the textbook f {worst_j:.2e}; |f + g u − MuJoCo qacc| ≤ {worst_mj:.2e}"
    );
    assert!(worst_m <= 1e-9 && worst_b <= 1e-9 && worst_f <= 1e-9 && worst_g <= 1e-9);
    assert!(worst_j <= 1e-6, "∂f/∂x off the textbook by {worst_j:e}");
    assert!(worst_mj <= 1e-9);
    let (lo, hi) = model.input_bounds();
    assert_eq!(
        (lo.as_slice(), hi.as_slice()),
        (&[-10.0, -5.0][..], &[10.0, 5.0][..])
    );
}

/// A wrong textbook (the Coriolis sign flipped) must fail the comparison by far, so the
/// test above can fail.
#[test]
fn a_wrong_textbook_arm_is_caught() {
    let model = arm();
    let x = DVector::from_row_slice(&[0.3, 1.1, 2.0, -1.5]);
    let t = model.terms(&x);
    let mut wrong = ARM.bias(x.as_slice());
    let h = -ARM.m2 * ARM.l1 * ARM.lc2 * x[1].sin();
    wrong[1] -= 2.0 * (-h * x[2] * x[2]);
    let err = max_diff(t.qfrc_bias.as_slice(), &wrong);
    eprintln!("flipped Coriolis sign: |C q̇ + G − MuJoCo| = {err:.2e}");
    assert!(err > 0.1);
}

// ---------------------------------------------------------------- derivatives

#[test]
fn jac_f_matches_a_central_difference_with_another_step() {
    // The unicycle's force limits, as exact input bounds (default): a servo saturates
    // over its whole ctrlrange only past |v| = 5 m/s, |ω| = 8 rad/s (above the |q̇| < 4
    // drawn here), so f is the unclipped law's.
    let unicycle = MjcfModel::from_path(model_path("unicycle.xml")).expect("unicycle");
    let quad = MjcfModel::from_path(model_path("planar_quadcopter.xml")).expect("quadcopter");
    let damped = MjcfModel::from_xml(
        &point_mass_variant(
            r#"damping="0.7" stiffness="3""#,
            r#"<position joint="x" kp="4" kv="0.5" ctrlrange="-1 1"/><motor joint="y" ctrlrange="-1 1"/>"#,
        ),
        "spring-damper",
    )
    .expect("spring-damper");
    let models: [(&str, &MjcfModel); 4] = [
        ("two-link arm", &arm()),
        ("quadcopter", &quad),
        ("unicycle", &unicycle),
        ("spring-damper", &damped),
    ];
    let mut r = rng(21);
    for (label, model) in models {
        let n = model.state_dim();
        let mut worst: f64 = 0.0;
        let mut worst_eval: f64 = 0.0;
        for _ in 0..20 {
            let x = uniform(&mut r, n, 4.0);
            let j = model.jac_f(&x);
            worst = worst.max(rel_err(&j, &fd_jacobian(model, &x, 1e-4)));
            // eval_into gives the same f, g and ∂f/∂x as the three methods.
            let mut f = DVector::zeros(n);
            let mut g = DMatrix::zeros(n, model.input_dim());
            let mut jf = DMatrix::zeros(n, n);
            model.eval_into(&x, &mut f, &mut g, &mut jf);
            worst_eval = worst_eval
                .max(max_diff(f.as_slice(), model.f(&x).as_slice()))
                .max(max_diff(g.as_slice(), model.g(&x).as_slice()))
                .max(max_diff(jf.as_slice(), j.as_slice()));
        }
        eprintln!(
            "{label}: ∂f/∂x (step ε^(1/3)) vs central difference (step 1e-4), relative {worst:.2e}; \
             eval_into vs f, g, jac_f {worst_eval:.2e}"
        );
        assert!(worst <= 1e-6, "{label}: {worst:e}");
        assert!(
            worst_eval == 0.0,
            "{label}: eval_into differs by {worst_eval:e}"
        );
    }
    assert!((FD_REL_STEP - f64::EPSILON.cbrt()).abs() <= 1e-20);
    assert_eq!(fd_step(0.25), FD_REL_STEP);
    assert_eq!(fd_step(-3.0), 3.0 * FD_REL_STEP);
}

// ---------------------------------------------------------------- the shipped robots

#[test]
fn quadcopter_matches_the_hand_written_model() {
    let path = model_path("planar_quadcopter.xml");
    let derived = MjcfModel::from_path(&path).expect("quadcopter");
    let hand = PlanarQuadcopter::new(
        SharedModel::from_path(&path)
            .expect("shared model")
            .quadcopter_params()
            .expect("params"),
    );
    assert_eq!(derived.joint_names(), ["x", "y", "theta"]);
    assert_eq!(derived.actuator_names(), ["thrust_r", "thrust_l"]);
    assert_eq!((derived.state_dim(), derived.input_dim()), (6, 2));
    let mut r = rng(31);
    let (mut worst_f, mut worst_g, mut worst_j): (f64, f64, f64) = (0.0, 0.0, 0.0);
    for _ in 0..50 {
        let x = uniform(&mut r, 6, 4.0);
        worst_f = worst_f.max(max_diff(derived.f(&x).as_slice(), hand.f(&x).as_slice()));
        worst_g = worst_g.max(max_diff(derived.g(&x).as_slice(), hand.g(&x).as_slice()));
        worst_j = worst_j.max(max_diff(
            derived.jac_f(&x).as_slice(),
            hand.jac_f(&x).as_slice(),
        ));
    }
    let worst_mj = worst_against_mujoco(&derived, 32, 50, 4.0, 4.0, 1.0);
    eprintln!(
        "planar quadcopter, derived vs hand-written: f {worst_f:.2e}, g {worst_g:.2e}, ∂f/∂x {worst_j:.2e}; \
         |f + g u − MuJoCo qacc| ≤ {worst_mj:.2e}"
    );
    assert!(worst_f <= 1e-9 && worst_g <= 1e-9 && worst_mj <= 1e-9);
    // ∂f/∂x is exact for the hand-written model; the derived one differences a
    // constant acceleration (0, −g, 0), so only rounding remains.
    assert!(worst_j <= 1e-6);
    assert_eq!(derived.input_bounds(), hand.input_bounds());
}

#[test]
fn unicycle_servos_are_refused_for_their_force_limits_when_asked() {
    let err = MjcfModel::from_path_with(
        model_path("unicycle.xml"),
        &MjcfOptions {
            force_limits: ForceLimits::Refuse,
            ..MjcfOptions::default()
        },
    )
    .expect_err("force-limited servos");
    eprintln!("unicycle, force limits refused: {err}");
    match &err {
        MjcfError::ForceLimited {
            element,
            name,
            lo,
            hi,
            ..
        } => {
            assert_eq!(
                (*element, name.as_str(), *lo, *hi),
                ("actuator", "vx", -60.0, 60.0)
            );
        }
        other => panic!("expected ForceLimited, got {other:?}"),
    }
    assert!(err.to_string().contains("`vx`"));
}

/// The derived unicycle is second order: its velocity servos (`kv (u − v)` through the
/// site `base`) make `q̈ = (R(θ) u − q̇) / τ` per axis, `τ = m/kv`, `I_zz/kv_ω`. The
/// hand-written model is the first-order kinematics `q̇ = R(θ) u` — the derived model's
/// equilibrium (`q̈ = 0` exactly when `q̇ = R(θ) u`), reached with the lag `τ`.
#[test]
fn unicycle_derived_model_is_the_hand_written_kinematics_behind_a_servo_lag() {
    let path = model_path("unicycle.xml");
    // Default options: the force limits are exact input bounds; a servo saturates over
    // its whole ctrlrange only past |v| = 5 m/s, |ω| = 8 rad/s (above the |q̇| < 3 drawn
    // here), so f and g are the unclipped law below.
    let derived = MjcfModel::from_path(&path).expect("unicycle");
    let shared = SharedModel::from_path(&path).expect("shared model");
    let hand = Unicycle::new(shared.unicycle_params().expect("params"));
    let lag = shared.unicycle_servo_lag().expect("servo lag");
    let tau = [lag.translation_secs, lag.translation_secs, lag.yaw_secs];
    assert_eq!((derived.state_dim(), derived.input_dim()), (6, 3));
    assert_eq!(derived.input_bounds(), hand.input_bounds());
    let mut r = rng(41);
    let (mut worst_lag, mut worst_eq): (f64, f64) = (0.0, 0.0);
    for _ in 0..50 {
        let x = uniform(&mut r, 6, 3.0);
        let (lo, hi) = hand.input_bounds();
        let u = DVector::from_fn(3, |i, _| r.random_range(lo[i]..hi[i]));
        let q = x.rows(0, 3).into_owned();
        let kin = hand.g(&q) * &u; // R(θ) u, the hand-written q̇
        let xdot = derived.xdot(&x, &u);
        for i in 0..3 {
            let expected = (kin[i] - x[3 + i]) / tau[i];
            worst_lag = worst_lag.max((xdot[3 + i] - expected).abs());
        }
        // On the hand-written model's velocity the servos are at rest.
        let mut xe = x.clone();
        xe.rows_mut(3, 3).copy_from(&kin);
        let xdot_e = derived.xdot(&xe, &u);
        worst_eq = worst_eq.max(max_abs(xdot_e.rows(3, 3).iter().copied()));
        worst_eq = worst_eq.max(max_diff(xdot_e.rows(0, 3).as_slice(), kin.as_slice()));
    }
    // Inside the force range (|kv (u − v)| ≤ 60 N, ≤ 1 N m) the unclipped model is MuJoCo's.
    let worst_mj = worst_against_mujoco(&derived, 42, 50, 3.0, 0.5, 1.0);
    eprintln!(
        "unicycle: |q̈ − (R(θ) u − q̇)/τ| ≤ {worst_lag:.2e} (τ = {:.3} s, {:.3} s), \
         at q̇ = R(θ) u: |q̈|, |q̇ − R(θ) u| ≤ {worst_eq:.2e}; |f + g u − MuJoCo qacc| ≤ {worst_mj:.2e}",
        tau[0], tau[2]
    );
    assert!(worst_lag <= 1e-9 && worst_eq <= 1e-9 && worst_mj <= 1e-9);
}

// ---------------------------------------------------------------- the site barrier

mod quadrotor;
mod site;
