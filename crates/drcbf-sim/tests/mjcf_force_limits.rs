//! Actuator force limits as exact state-dependent input bounds: the derived bounds
//! against MuJoCo's own clipped actuator forces (a position servo, a velocity servo,
//! an affine `general` actuator with a negative gain on a joint with
//! `actuatorfrcrange` and actuator-level gravity compensation), the derived `f`, `g`
//! against MuJoCo's acceleration at saturated states, a filtered episode of the
//! shipped position-servo arm inside the bounds, and the planted errors these checks
//! catch (the unclipped law, the static box).
//!
//! Every test prints its worst measured error (`--nocapture` shows them).

use std::sync::Arc;

use drcbf_core::barrier::{Barrier, CircularObstacle};
use drcbf_core::dynamics::ControlAffine;
use drcbf_core::filter::{FilterConfig, FilterError, FilterKind, Gains, Objective, SafetyFilter};
use drcbf_core::scenario::Scenario;
use drcbf_sim::episode::{load_model, run_episode, Observer, Outcome, StepView};
use drcbf_sim::mjcf::ForceLimits;
use drcbf_sim::{MjcfError, MjcfModel, MjcfOptions};
use mujoco_rs::prelude::MjData;
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

// Every allocation of a counting thread is counted (drcbf_testkit::alloc).
#[global_allocator]
static GLOBAL: drcbf_testkit::alloc::Counting = drcbf_testkit::alloc::Counting;

#[path = "mjcf_common/mod.rs"]
mod mjcf_common;
use mjcf_common::point_mass_variant;

/// Three hinges about y in the vertical x–z plane (gravity acts): a position servo
/// on the shoulder, a velocity servo on the elbow (both with `forcerange`), and on
/// the wrist, whose body is gravity-compensated through its actuator, an affine
/// `general` actuator with a negative gain `−2 + 0.5 q` under the joint's
/// `actuatorfrcrange`.
const LIMITED_ARM: &str = r#"<mujoco model="limited_arm">
  <option gravity="0 0 -9.81"/>
  <worldbody>
    <body name="l1">
      <joint name="shoulder" type="hinge" axis="0 1 0" damping="0.05"/>
      <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.03" mass="1"/>
      <body name="l2" pos="0.5 0 0">
        <joint name="elbow" type="hinge" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.03" mass="0.6"/>
        <body name="l3" pos="0.4 0 0" gravcomp="1">
          <joint name="wrist" type="hinge" axis="0 1 0" actuatorfrcrange="-1.5 1.5" actuatorgravcomp="true"/>
          <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03" mass="0.4"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="servo" joint="shoulder" kp="20" kv="2" ctrlrange="-0.5 0.5" forcerange="-3 3"/>
    <velocity name="speed" joint="elbow" kv="5" ctrlrange="-1 1" forcerange="-2 2"/>
    <general name="affine" joint="wrist" gaintype="affine" gainprm="-2 0.5 0" biastype="affine" biasprm="0.3 -2 -0.5" ctrlrange="-1 1"/>
  </actuator>
</mujoco>"#;

/// Per actuator of [`LIMITED_ARM`], `gain = g0 + g1 l + g2 l̇`, `bias = b0 + b1 l + b2 l̇`.
const GAIN: [[f64; 3]; 3] = [[20.0, 0.0, 0.0], [5.0, 0.0, 0.0], [-2.0, 0.5, 0.0]];
const BIAS: [[f64; 3]; 3] = [[0.0, -20.0, -2.0], [0.0, 0.0, -5.0], [0.3, -2.0, -0.5]];
const CTRL: [[f64; 2]; 3] = [[-0.5, 0.5], [-1.0, 1.0], [-1.0, 1.0]];
/// The wrist's dof, whose actuator force MuJoCo clips after adding gravity compensation.
const WRIST: usize = 2;

fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

fn arm(force_limits: ForceLimits) -> MjcfModel {
    let options = MjcfOptions {
        force_limits,
        ..MjcfOptions::default()
    };
    MjcfModel::from_xml_with(LIMITED_ARM, "limited arm", &options).expect("limited arm")
}

/// A state with `|q| < 1.5`, `|q̇| < 3`.
fn random_state(r: &mut ChaCha8Rng) -> DVector<f64> {
    DVector::from_fn(6, |i, _| {
        let half = if i < 3 { 1.5 } else { 3.0 };
        r.random_range(-half..half)
    })
}

fn random_ctrl(r: &mut ChaCha8Rng) -> DVector<f64> {
    DVector::from_fn(3, |i, _| r.random_range(CTRL[i][0]..CTRL[i][1]))
}

/// MuJoCo's forward pass at `x` with `ctrl = u` on a fresh data of the derived model's
/// `MjModel` (contacts and constraints off: `qacc` is the free motion).
fn forward(
    model: &MjcfModel,
    x: &DVector<f64>,
    u: &DVector<f64>,
) -> MjData<Arc<mujoco_rs::prelude::MjModel>> {
    let nv = model.dofs();
    let mut d = MjData::new(Arc::clone(model.model()));
    d.qpos_mut().copy_from_slice(&x.as_slice()[..nv]);
    d.qvel_mut().copy_from_slice(&x.as_slice()[nv..]);
    d.ctrl_mut().copy_from_slice(u.as_slice());
    d.forward();
    d
}

fn bounds_at(model: &MjcfModel, x: &DVector<f64>) -> (DVector<f64>, DVector<f64>) {
    let m = model.input_dim();
    let (mut lo, mut hi) = (DVector::zeros(m), DVector::zeros(m));
    model.input_bounds_at(x, &mut lo, &mut hi);
    (lo, hi)
}

/// Inputs whose column of `g` is zero at `x`: saturated over all of `ctrlrange`.
fn saturated(model: &MjcfModel, x: &DVector<f64>) -> Vec<bool> {
    let g = model.g(x);
    (0..g.ncols())
        .map(|a| g.column(a).iter().all(|v| *v == 0.0))
        .collect()
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).fold(0.0, |m, (x, y)| m.max((x - y).abs()))
}

/// Over random states and controls: inside the derived bounds MuJoCo's clipped
/// generalised actuator force is the unclipped `gain·u + bias` (+ the wrist's gravity
/// compensation); outside them it is the force at the nearest bound; for a saturated
/// input it is the same for every control. So the bounds are exact: neither wider
/// (the force would be clipped inside) nor narrower (moving past them would change it).
#[test]
fn the_bounds_are_where_mujoco_stops_clipping() {
    let model = arm(ForceLimits::Exact);
    let mut r = rng(7);
    let (mut worst_in, mut worst_out, mut worst_sat): (f64, f64, f64) = (0.0, 0.0, 0.0);
    let mut count = [[0usize; 3]; 3]; // [inside, outside, saturated] per actuator
    let mut narrowed = [0usize; 3];
    for _ in 0..300 {
        let x = random_state(&mut r);
        let (lo, hi) = bounds_at(&model, &x);
        let sat = saturated(&model, &x);
        for a in 0..3 {
            assert!(
                CTRL[a][0] <= lo[a] && lo[a] <= hi[a] && hi[a] <= CTRL[a][1],
                "bounds of input {a} at {x}: [{}, {}]",
                lo[a],
                hi[a]
            );
            if !sat[a] && (lo[a] > CTRL[a][0] || hi[a] < CTRL[a][1]) {
                narrowed[a] += 1;
            }
        }
        for _ in 0..4 {
            let u = random_ctrl(&mut r);
            let d = forward(&model, &x, &u);
            let (len, vel) = (d.actuator_length(), d.actuator_velocity());
            let qfrc = d.qfrc_actuator();
            for a in 0..3 {
                if sat[a] {
                    let mut u2 = u.clone();
                    u2[a] = r.random_range(CTRL[a][0]..CTRL[a][1]);
                    let d2 = forward(&model, &x, &u2);
                    worst_sat = worst_sat.max((d2.qfrc_actuator()[a] - qfrc[a]).abs());
                    count[a][2] += 1;
                } else if lo[a] <= u[a] && u[a] <= hi[a] {
                    let gain = GAIN[a][0] + GAIN[a][1] * len[a] + GAIN[a][2] * vel[a];
                    let bias = BIAS[a][0] + BIAS[a][1] * len[a] + BIAS[a][2] * vel[a];
                    let gc = if a == WRIST {
                        d.qfrc_gravcomp()[WRIST]
                    } else {
                        0.0
                    };
                    worst_in = worst_in.max((qfrc[a] - (gain * u[a] + bias + gc)).abs());
                    count[a][0] += 1;
                } else {
                    let mut at_bound = u.clone();
                    at_bound[a] = u[a].clamp(lo[a], hi[a]);
                    let d2 = forward(&model, &x, &at_bound);
                    worst_out = worst_out.max((d2.qfrc_actuator()[a] - qfrc[a]).abs());
                    count[a][1] += 1;
                }
            }
        }
    }
    eprintln!(
        "force limits vs MuJoCo: inside the bounds |qfrc − (gain u + bias)| ≤ {worst_in:.2e}, \
         outside |qfrc(u) − qfrc(nearest bound)| ≤ {worst_out:.2e}, saturated |Δqfrc| ≤ {worst_sat:.2e}; \
         [inside, outside, saturated] draws per actuator {count:?}, narrowed states {narrowed:?}"
    );
    assert!(worst_in <= 1e-10 && worst_out <= 1e-10 && worst_sat <= 1e-10);
    for a in 0..3 {
        assert!(count[a].iter().all(|&c| c >= 20), "actuator {a}: {count:?}");
        assert!(narrowed[a] >= 20, "actuator {a}: {narrowed:?}");
    }
}

/// States where at least one actuator saturates, and `(input, saturated)` pairs.
fn saturated_states(model: &MjcfModel, seed: u64, want: usize) -> Vec<DVector<f64>> {
    let mut r = rng(seed);
    let mut out = Vec::new();
    while out.len() < want {
        let x = random_state(&mut r);
        if saturated(model, &x).iter().any(|s| *s) {
            out.push(x);
        }
    }
    out
}

/// A random control inside the bounds at `x`.
fn ctrl_within(r: &mut ChaCha8Rng, lo: &DVector<f64>, hi: &DVector<f64>) -> DVector<f64> {
    DVector::from_fn(lo.len(), |i, _| {
        if lo[i] < hi[i] {
            r.random_range(lo[i]..hi[i])
        } else {
            lo[i]
        }
    })
}

/// At saturated states, `f + g u` is MuJoCo's free acceleration for every control
/// inside the bounds (a saturated input anywhere in `ctrlrange`).
#[test]
fn the_derived_model_is_mujocos_acceleration_at_saturated_states() {
    let model = arm(ForceLimits::Exact);
    let mut r = rng(11);
    let mut worst: f64 = 0.0;
    let mut saturated_inputs = [0usize; 3];
    for x in saturated_states(&model, 12, 100) {
        let (lo, hi) = bounds_at(&model, &x);
        for (a, s) in saturated(&model, &x).iter().enumerate() {
            saturated_inputs[a] += *s as usize;
        }
        for _ in 0..3 {
            let u = ctrl_within(&mut r, &lo, &hi);
            let xdot = model.xdot(&x, &u);
            let d = forward(&model, &x, &u);
            worst = worst.max(max_diff(&xdot.as_slice()[3..], d.qacc()));
            worst = worst.max(max_diff(&xdot.as_slice()[..3], &x.as_slice()[3..]));
        }
    }
    eprintln!(
        "saturated states: |f + g u − MuJoCo qacc| ≤ {worst:.2e} (saturated inputs per actuator over 100 states: {saturated_inputs:?})"
    );
    assert!(worst <= 1e-9);
    assert!(
        saturated_inputs.iter().all(|&c| c >= 5),
        "{saturated_inputs:?}"
    );
}

/// Planted errors the checks above catch: the unclipped law (the force limits
/// ignored) at saturated states, and the static `ctrlrange` box in place of the
/// bounds at the state (a control beyond them is clipped by MuJoCo, not by the model).
#[test]
fn the_unclipped_law_and_the_static_box_are_caught() {
    let exact = arm(ForceLimits::Exact);
    let unclipped = arm(ForceLimits::Ignore);
    let mut r = rng(13);
    let (mut worst_exact, mut least_unclipped, mut least_static) = (0.0_f64, f64::MAX, f64::MAX);
    for x in saturated_states(&exact, 14, 50) {
        let (lo, hi) = bounds_at(&exact, &x);
        let u = ctrl_within(&mut r, &lo, &hi);
        let qacc = forward(&exact, &x, &u).qacc().to_vec();
        worst_exact = worst_exact.max(max_diff(&exact.xdot(&x, &u).as_slice()[3..], &qacc));
        let wrong = max_diff(&unclipped.xdot(&x, &u).as_slice()[3..], &qacc);
        least_unclipped = least_unclipped.min(wrong);
        // The end of ctrlrange farthest past a narrowed bound.
        if let Some(a) = (0..3).find(|&a| hi[a] < CTRL[a][1] - 0.1 || lo[a] > CTRL[a][0] + 0.1) {
            let mut beyond = u.clone();
            beyond[a] = if hi[a] < CTRL[a][1] - 0.1 {
                CTRL[a][1]
            } else {
                CTRL[a][0]
            };
            let qacc_b = forward(&exact, &x, &beyond).qacc().to_vec();
            let err = max_diff(&exact.xdot(&x, &beyond).as_slice()[3..], &qacc_b);
            least_static = least_static.min(err);
        }
    }
    eprintln!(
        "planted: exact model |f + g u − qacc| ≤ {worst_exact:.2e}; the unclipped law misses by ≥ {least_unclipped:.2e}; \
         a control past the bounds (the static box) misses by ≥ {least_static:.2e}"
    );
    assert!(worst_exact <= 1e-9);
    assert!(least_unclipped > 0.1, "{least_unclipped}");
    assert!(
        least_static > 0.1 && least_static < f64::MAX,
        "{least_static}"
    );
}

/// The project's own unicycle (velocity servos with `forcerange` on a site
/// transmission) derives by default now, and its bounds narrow with the velocity.
#[test]
fn the_unicycle_derives_with_its_force_limits() {
    let model = MjcfModel::from_path(drcbf_testkit::model_path("unicycle.xml")).expect("unicycle");
    assert_eq!((model.state_dim(), model.input_dim()), (6, 3));
    // At rest the servos' force kv u stays inside ±60 N (|u| ≤ 2 m/s, kv = 20) and
    // inside ±1 N m for ω (|u| ≤ 3 rad/s, kv = 0.2 gives 0.6 N m): the box is ctrlrange.
    let rest = DVector::zeros(6);
    let (lo, hi) = bounds_at(&model, &rest);
    assert_eq!((lo, hi), model.input_bounds());
    // Yawing at 10 rad/s, the yaw servo's force 0.2 (u − 10) ≥ −1 needs u ≥ 5: beyond
    // ctrlrange, so it is saturated at −1 N m, its column of g zero and its box ctrlrange.
    let spinning = DVector::from_row_slice(&[0.0, 0.0, 0.0, 0.0, 0.0, 10.0]);
    assert!(saturated(&model, &spinning)[2]);
    let u = DVector::from_row_slice(&[0.5, -0.5, 1.0]);
    let xdot = model.xdot(&spinning, &u);
    let qacc = forward(&model, &spinning, &u).qacc().to_vec();
    let err = max_diff(&xdot.as_slice()[3..], &qacc);
    eprintln!(
        "unicycle spinning at 10 rad/s: |f + g u − MuJoCo qacc| = {err:.2e} (yaw acc {:.3})",
        qacc[2]
    );
    assert!(err <= 1e-9);
    // At 61 m/s forward (body frame = world at θ = 0) the vx servo, 20 (u − 61) ≥ −60,
    // needs u ≥ 58: saturated too; at 2.5 m/s it needs u ≥ −0.5: a narrowed bound.
    let fast = DVector::from_row_slice(&[0.0, 0.0, 0.0, 2.5, 0.0, 0.0]);
    let (lo, _) = bounds_at(&model, &fast);
    assert!((lo[0] - -0.5).abs() <= 1e-12, "{lo}");
}

/// The bounds at a state are computed without allocating (the filter reads them
/// every step).
#[test]
fn the_bounds_at_a_state_allocate_nothing() {
    let model = arm(ForceLimits::Exact);
    let x = DVector::from_row_slice(&[0.3, -0.2, 1.0, 0.5, -1.0, 2.0]);
    let (mut lo, mut hi) = (DVector::zeros(3), DVector::zeros(3));
    model.input_bounds_at(&x, &mut lo, &mut hi);
    let ((), allocations) = drcbf_testkit::alloc::count(|| {
        model.input_bounds_at(&x, &mut lo, &mut hi);
    });
    eprintln!(
        "input_bounds_at: {allocations} allocations (bounds {:?}, {:?})",
        lo.as_slice(),
        hi.as_slice()
    );
    assert_eq!(allocations, 0);
}

/// A joint limit on the sum of several actuators' forces is no bound on one input:
/// refused by name, as is a joint moved through a site by a limited joint's neighbour.
#[test]
fn shared_joint_limits_are_refused_by_name() {
    let two = point_mass_variant(
        r#"actuatorfrcrange="-0.5 0.5""#,
        r#"<motor name="m1" joint="x" ctrlrange="-1 1"/><motor name="m2" joint="x" ctrlrange="-1 1"/><motor joint="y" ctrlrange="-1 1"/>"#,
    );
    let err = MjcfModel::from_xml(&two, "two motors").expect_err("shared joint limit");
    eprintln!("two motors on a limited joint: {err}");
    assert!(
        matches!(&err, MjcfError::SharedForceLimit { element: "joint", name, actuators, .. }
            if name == "x" && actuators == &["m1", "m2"]),
        "{err:?}"
    );
    assert!(err.to_string().contains("`x`"));
    // One motor per joint: the joint limit is a bound on that motor's control.
    let one = point_mass_variant(
        r#"actuatorfrcrange="-0.5 0.5""#,
        r#"<motor joint="x" ctrlrange="-1 1"/><motor joint="y" ctrlrange="-1 1"/>"#,
    );
    let model = MjcfModel::from_xml(&one, "one motor").expect("one motor per joint");
    let (lo, hi) = bounds_at(&model, &DVector::zeros(4));
    assert_eq!(
        (lo.as_slice(), hi.as_slice()),
        (&[-0.5, -1.0][..], &[0.5, 1.0][..])
    );
}

/// A point mass whose slide `x` is pulled through the fixed tendon `t` (limited to
/// ±0.5 N) by `motors`, and pushed along `y` by a motor.
fn tendon_variant(motors: &str) -> String {
    format!(
        r#"<mujoco><worldbody><body>
        <joint name="x" type="slide" axis="1 0 0"/><joint name="y" type="slide" axis="0 1 0"/>
        <inertial pos="0 0 0" mass="2" diaginertia="0.001 0.001 0.001"/></body></worldbody>
        <tendon><fixed name="t" actuatorfrcrange="-0.5 0.5"><joint joint="x" coef="2"/></fixed></tendon>
        <actuator>{motors}<motor joint="y" ctrlrange="-1 1"/></actuator></mujoco>"#
    )
}

/// A tendon's `actuatorfrcrange` with one actuator is a bound on its control (MuJoCo
/// clips the tendon force exactly there); with two it is refused naming the tendon.
#[test]
fn a_tendon_limit_with_one_actuator_is_a_bound() {
    let xml = tendon_variant(r#"<motor name="pull" tendon="t" gear="0.8" ctrlrange="-1 1"/>"#);
    let model = MjcfModel::from_xml(&xml, "one tendon motor").expect("one motor on the tendon");
    let x = DVector::zeros(4);
    let (lo, hi) = bounds_at(&model, &x);
    // force = gear·u (MuJoCo's gain is 1; the gear scales the moment): |u| ≤ 0.5.
    assert_eq!((lo[0], hi[0]), (-0.5, 0.5));
    let mut worst: f64 = 0.0;
    for u0 in [-1.0, -0.7, -0.5, -0.2, 0.0, 0.3, 0.5, 0.9, 1.0] {
        let u = DVector::from_row_slice(&[u0, 0.0]);
        let d = forward(&model, &x, &u);
        worst = worst.max((d.actuator_force()[0] - f64::clamp(u0, -0.5, 0.5)).abs());
        let xdot = model.xdot(&x, &u.map(|v: f64| v.clamp(-0.5, 0.5)));
        worst = worst.max(max_diff(&xdot.as_slice()[2..], d.qacc()));
    }
    eprintln!("tendon limit: |MuJoCo force − clip(u)|, |f + g clip(u) − qacc| ≤ {worst:.2e}");
    assert!(worst <= 1e-12);
    let two = tendon_variant(
        r#"<motor name="a" tendon="t" ctrlrange="-1 1"/><motor name="b" tendon="t" ctrlrange="-1 1"/>"#,
    );
    let err = MjcfModel::from_xml(&two, "two tendon motors").expect_err("shared tendon limit");
    eprintln!("two motors on a limited tendon: {err}");
    assert!(
        matches!(&err, MjcfError::SharedForceLimit { element: "tendon", name, .. } if name == "t"),
        "{err:?}"
    );
}

/// Records each step's state and applied input.
#[derive(Default)]
struct Inputs {
    steps: Vec<(Vec<f64>, Vec<f64>)>,
}

impl Observer for Inputs {
    fn on_step(&mut self, view: &StepView<'_>) {
        self.steps.push((view.state.to_vec(), view.diag.u.clone()));
    }
}

/// The scenario `scenarios/arm-position.toml` on the model at `model_path` under
/// the filter `kind`: the summary, the worst excursion of an applied setpoint
/// past the bounds at its state, and how many input-steps sat on a narrowed bound.
fn episode_inside_bounds(
    model_path: &str,
    kind: FilterKind,
) -> (drcbf_sim::episode::EpisodeSummary, f64, usize) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../drcbf-core/scenarios/arm-position.toml");
    let set = vec![format!("model=\"{model_path}\"")];
    let scn = Scenario::from_file(&path, &set).expect("arm-position scenario");
    let shared = load_model(&scn).expect("model");
    let mut seen = Inputs::default();
    let summary = run_episode(&scn, kind, kind.as_str(), &shared, &mut seen).expect("episode");
    let model = MjcfModel::from_path(model_path).expect("arm");
    let (static_lo, static_hi) = model.input_bounds();
    let (mut worst, mut binding) = (f64::NEG_INFINITY, 0usize);
    for (x, u) in &seen.steps {
        let (lo, hi) = bounds_at(&model, &DVector::from_column_slice(x));
        for a in 0..u.len() {
            worst = worst.max(lo[a] - u[a]).max(u[a] - hi[a]);
            // On a narrowed bound (to the QP's tolerance): the force limit is active.
            let at = |b: f64| (u[a] - b).abs() <= 1e-9;
            if (at(lo[a]) && lo[a] > static_lo[a]) || (at(hi[a]) && hi[a] < static_hi[a]) {
                binding += 1;
            }
        }
    }
    assert!(!seen.steps.is_empty());
    (summary, worst, binding)
}

/// The shipped position-servo arm unfiltered, under the vanilla CBF and under the
/// high-order DR filter, and the same arm with its force limits halved (±0.6 N m,
/// ±0.3 N m) under the DR filter, where the limits bind: every applied setpoint is
/// inside the bounds at its state (where the torque is affine); the unfiltered arm
/// hits the obstacle, the filtered ones reach the goal without touching it, the DR
/// filter with no step whose true violation probability exceeds 1 − α.
#[test]
fn a_filtered_episode_stays_inside_the_state_dependent_bounds() {
    let shipped = drcbf_testkit::model_path("arm_position.xml");
    let xml = std::fs::read_to_string(&shipped).expect("arm_position.xml");
    // The elbow's first (its ±0.6 is the shoulder's halved limit).
    let halved = xml
        .replace(r#"forcerange="-0.6 0.6""#, r#"forcerange="-0.3 0.3""#)
        .replace(r#"forcerange="-1.2 1.2""#, r#"forcerange="-0.6 0.6""#);
    assert_ne!(xml, halved);
    let dir = drcbf_testkit::scratch!("mjcf-force-limits-halved");
    let tight = dir.join("arm_position_halved.xml");
    std::fs::write(&tight, halved).expect("write the variant");
    let tight = tight.display().to_string();
    let runs = [
        ("shipped", &shipped, FilterKind::None),
        ("shipped", &shipped, FilterKind::Cbf),
        ("shipped", &shipped, FilterKind::HoDrCbfExact),
        ("halved", &tight, FilterKind::HoDrCbfExact),
    ];
    for (label, path, kind) in runs {
        let (summary, worst, binding) = episode_inside_bounds(path, kind);
        eprintln!(
            "arm-position ({label} limits), {}: {} steps, outcome {:?}, collisions {}, min clearance {:.4} m, \
             steps above 1 − α {}, worst excursion past the bounds {worst:.2e}, on a narrowed bound {binding} input-steps",
            kind.as_str(),
            summary.steps,
            summary.outcome,
            summary.collision_steps,
            summary.min_clearance_m,
            summary.steps_violating
        );
        assert!(worst <= 0.0, "{label} {kind:?}: {worst}");
        if kind == FilterKind::None {
            assert_eq!(summary.outcome, Outcome::Collision, "{summary:?}");
            continue;
        }
        assert_eq!(summary.outcome, Outcome::Goal, "{label}: {summary:?}");
        assert_eq!(summary.collision_steps, 0, "{label}");
        if kind == FilterKind::HoDrCbfExact {
            assert_eq!(summary.steps_violating, 0, "{label}: {summary:?}");
        }
        if label == "halved" {
            assert!(binding >= 5, "{label}: {binding}");
        }
    }
}

/// `ẋ = u` in the plane, whose bound on `u_0` narrows with the state:
/// `u_0 ∈ [−1, 1 − x_0]` (empty past `x_0 = 2`), `u_1 ∈ [−1, 1]`.
struct Narrowing;

impl ControlAffine for Narrowing {
    fn state_dim(&self) -> usize {
        2
    }
    fn input_dim(&self) -> usize {
        2
    }
    fn f(&self, _x: &DVector<f64>) -> DVector<f64> {
        DVector::zeros(2)
    }
    fn g(&self, _x: &DVector<f64>) -> DMatrix<f64> {
        DMatrix::identity(2, 2)
    }
    fn jac_f(&self, _x: &DVector<f64>) -> DMatrix<f64> {
        DMatrix::zeros(2, 2)
    }
    fn input_bounds(&self) -> (DVector<f64>, DVector<f64>) {
        (
            DVector::from_element(2, -1.0),
            DVector::from_element(2, 1.0),
        )
    }
    fn input_bounds_at(&self, x: &DVector<f64>, lo: &mut DVector<f64>, hi: &mut DVector<f64>) {
        lo.fill(-1.0);
        hi[0] = 1.0 - x[0];
        hi[1] = 1.0;
    }
}

/// The filter reads the model's bounds at each step's state (filtered and
/// unfiltered), and refuses a state where they are empty, naming them.
#[test]
fn the_filter_refreshes_its_bounds_every_step() {
    for kind in [FilterKind::Cbf, FilterKind::None] {
        let cfg = FilterConfig {
            kind,
            gains: vec![Gains { k1: 1.0, k2: 1.0 }],
            objective: Objective::MinNorm,
            ..FilterConfig::default()
        };
        let far: Box<dyn Barrier> = Box::new(CircularObstacle::new("far", [50.0, 50.0], 0.5));
        let mut filter = SafetyFilter::new(cfg, Box::new(Narrowing), vec![far]).expect("filter");
        for x0 in [-0.5, 0.0, 0.25, 0.9, 1.5] {
            let out = filter
                .step(0.0, &[x0, 0.0], Some(&[5.0, 5.0]))
                .expect("step");
            // On the bounds at the state (to the QP's tolerance), never past them.
            let err = max_diff(&out.u, &[1.0 - x0, 1.0]);
            assert!(err <= 1e-9, "{kind:?} at x0 = {x0}: {:?}", out.u);
            assert!(out.u[0] <= 1.0 - x0 && out.u[1] <= 1.0, "{:?}", out.u);
        }
        let err = filter
            .step(0.0, &[3.0, 0.0], Some(&[5.0, 5.0]))
            .expect_err("empty bounds");
        eprintln!("{kind:?}, empty bounds at x0 = 3: {err}");
        assert!(
            matches!(
                &err,
                FilterError::EmptyInputBounds { index: 0, lo, hi } if *lo == -1.0 && *hi == -2.0
            ),
            "{err:?}"
        );
    }
}
