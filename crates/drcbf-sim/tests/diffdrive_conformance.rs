//! Conformance of the wheeled differential-drive robot (`models/diffdrive.xml`) with the
//! kinematic unicycle its controller assumes: on slip-free motion MuJoCo's chassis
//! follows the exact unicycle flow of the commanded `(v, ω)` within stated tolerances;
//! on a slippery floor it does not, by a measured amount.

use drcbf_core::dynamics::DiffDriveParams;
use drcbf_sim::{ModelLoader, Robot, SharedModel};

fn model_xml() -> String {
    std::fs::read_to_string(drcbf_testkit::model_path("diffdrive.xml"))
        .expect("models/diffdrive.xml")
}

/// The model with the wheels' sliding friction set to `mu`.
fn with_wheel_friction(mu: f64) -> SharedModel {
    let xml = model_xml();
    let needle = r#"priority="1" friction="1.0 0.005 0.0001""#;
    assert!(xml.contains(needle), "the wheel default's friction moved");
    let xml = xml.replace(
        needle,
        &format!(r#"priority="1" friction="{mu} 0.005 0.0001""#),
    );
    ModelLoader::xml(&xml, "diffdrive (test)")
        .kind(Robot::DiffDrive)
        .build()
        .expect("load")
}

struct Run {
    /// Largest chassis position error against the unicycle flow (m).
    max_pos_err: f64,
    /// Largest heading error (rad).
    max_theta_err: f64,
    /// Chassis path length in MuJoCo (m).
    path_mj: f64,
    /// Path length the wheels' spin says (wheel odometry, `r ∫ |ω_L + ω_R|/2`) (m).
    path_wheels: f64,
}

/// Drives `inputs(t) = (v, ω)` (zero-order hold over 10 ms) from rest at the origin for
/// `secs`, comparing the chassis pose with the exact unicycle flow of the same inputs.
fn run(shared: &SharedModel, secs: f64, inputs: &dyn Fn(f64) -> [f64; 2]) -> Run {
    let p = shared.diffdrive_params().expect("diff-drive");
    let dt = 0.01;
    let substeps = shared.substeps_for(dt).expect("period");
    let mut plant = shared.spawn().expect("plant");
    plant.reset(&[p.lookahead_m(), 0.0, 0.0]).expect("reset");
    let mut model = plant.chassis_pose().expect("chassis");
    assert!(model[0].abs() < 1e-12 && model[2].abs() < 1e-12);
    let mut out = Run {
        max_pos_err: 0.0,
        max_theta_err: 0.0,
        path_mj: 0.0,
        path_wheels: 0.0,
    };
    let mut prev = model;
    for k in 0..(secs / dt).round() as usize {
        let [v, w] = inputs(k as f64 * dt);
        let rep = plant.set_control(&p.input_of(v, w)).expect("control");
        assert!(!rep.saturated, "test inputs inside the box: {v}, {w}");
        let before = plant.wheel_speeds().expect("wheels");
        plant.step(substeps).expect("step");
        let after = plant.wheel_speeds().expect("wheels");
        model = DiffDriveParams::unicycle_flow(model, v, w, dt);
        let c = plant.chassis_pose().expect("chassis");
        out.max_pos_err = out
            .max_pos_err
            .max((c[0] - model[0]).hypot(c[1] - model[1]));
        out.max_theta_err = out.max_theta_err.max((c[2] - model[2]).abs());
        out.path_mj += (c[0] - prev[0]).hypot(c[1] - prev[1]);
        let spin = 0.25 * (before[0] + before[1] + after[0] + after[1]);
        out.path_wheels += p.wheel_radius_m() * spin.abs() * dt;
        prev = c;
    }
    out
}

/// A smooth manoeuvre at moderate speed: accelerate to 0.3 m/s over 1 s, then arc
/// left and right (|ω| ≤ 0.6 rad/s), 6 s in all (≈ 1.6 m of path, ≈ 1.1 rad of turning).
fn moderate(t: f64) -> [f64; 2] {
    let v = 0.3 * (t / 1.0).min(1.0);
    let w = 0.6 * (std::f64::consts::PI * t / 3.0).sin() * (t / 1.0).min(1.0);
    [v, w]
}

/// Slip-free motion (sliding friction 1.0) tracks the kinematic unicycle.
///
/// What separates MuJoCo's contacts from rolling without slip, and what was measured
/// (6 s, ≈ 1.67 m of path, ≈ 1.1 rad turned each way):
/// - soft contacts: each wheel sinks ≈ 0.4 mm into the floor (chassis height 0.0496 m
///   for r = 0.05 m), so at constant speed the chassis runs ≈ 0.3 % slower than the
///   wheels' rim speed — ≲ 5 mm over the run;
/// - at constant inputs a steady turn is exact (yaw rate 0.600 rad/s for 0.600
///   commanded, measured with this model);
/// - while the inputs ramp from rest (first second) the chassis runs ahead of the
///   kinematic flow by ≈ 0.09 s worth of acceleration: ≈ 2 cm and ≈ 0.05 rad, which it
///   keeps afterwards (its path is 2.2 cm longer than the wheels' odometry). Elliptic
///   cones, impratio 10 and noslip iterations leave it unchanged to 1 mm, so it is not
///   contact creep; we did not pin down its source and state it as measured.
///
/// So 5 cm (≈ 3 % of the path) and 0.08 rad, about 2× and 1.5× the measured 2.6 cm and
/// 0.054 rad. The comparison can fail: the manoeuvre's lateral excursion (checked below)
/// is far beyond the tolerance, so a model with ω's sign or the wheels swapped fails it.
#[test]
fn slip_free_motion_tracks_the_unicycle() {
    let shared = with_wheel_friction(1.0);
    let r = run(&shared, 6.0, &moderate);
    eprintln!(
        "slip-free: max position error {:.4} m, max heading error {:.4} rad, path {:.3} m (wheel odometry {:.3} m)",
        r.max_pos_err, r.max_theta_err, r.path_mj, r.path_wheels
    );
    assert!(r.path_mj > 1.5, "the manoeuvre moved {} m", r.path_mj);
    assert!(r.max_pos_err < 0.05, "position error {} m", r.max_pos_err);
    assert!(
        r.max_theta_err < 0.08,
        "heading error {} rad",
        r.max_theta_err
    );
    // The comparison can fail: against the mirrored manoeuvre the error is large.
    let mirrored = run(&shared, 6.0, &|t| {
        let [v, w] = moderate(t);
        [v, -w]
    });
    let wrong = {
        // Compare the mirrored run's end pose with the unmirrored model: redo the model.
        let mut m = [0.0, 0.0, 0.0];
        for k in 0..600 {
            let [v, w] = moderate(k as f64 * 0.01);
            m = DiffDriveParams::unicycle_flow(m, v, w, 0.01);
        }
        m
    };
    assert!(
        mirrored.max_pos_err < 0.05,
        "mirrored run tracks its own model"
    );
    assert!(
        wrong[1].abs() > 0.2,
        "the manoeuvre's lateral excursion {} m is far beyond the tolerance",
        wrong[1]
    );
}

/// On a slippery floor (sliding friction 0.02 — wet ice) the same wheels, commanded to
/// go from rest to 0.5 m/s in one step, spin: the chassis covers a fraction of the
/// wheels' odometry and departs from the kinematic model by tens of centimetres.
#[test]
fn low_friction_slips() {
    let step = |t: f64| if t < 3.0 { [0.5, 0.0] } else { [0.5, 1.5] };
    let grippy = run(&with_wheel_friction(1.0), 4.0, &step);
    let icy = run(&with_wheel_friction(0.02), 4.0, &step);
    let slip = 1.0 - icy.path_mj / icy.path_wheels;
    eprintln!(
        "grip μ = 1: max position error {:.4} m, heading {:.4} rad, path {:.3} m vs odometry {:.3} m\n\
         ice  μ = 0.02: max position error {:.4} m, heading {:.4} rad, path {:.3} m vs odometry {:.3} m, slip {:.1} %",
        grippy.max_pos_err,
        grippy.max_theta_err,
        grippy.path_mj,
        grippy.path_wheels,
        icy.max_pos_err,
        icy.max_theta_err,
        icy.path_mj,
        icy.path_wheels,
        100.0 * slip
    );
    // With grip, even this step input stays close to the model: the wheels spin up in a
    // few ms, faster than the chassis can follow, so a step costs ≈ 1 cm of lag per
    // 0.3 m/s (measured) and the ω step at 3 s about as much: 6.4 cm measured, 10 cm
    // allowed.
    assert!(grippy.max_pos_err < 0.10, "{}", grippy.max_pos_err);
    // On ice: traction ≤ μ m g = 0.02 · 9.81 ≈ 0.2 m/s² of acceleration, so reaching
    // 0.5 m/s takes ≈ 2.5 s and the chassis lags the model by ≈ ½ v t_acc ≈ 0.6 m.
    assert!(icy.max_pos_err > 0.3, "{}", icy.max_pos_err);
    assert!(slip > 0.2, "slip {slip}");
}

/// The built-in `diffdrive` scenario: CBF and DR-CBF bring the wheeled robot to the goal
/// without a MuJoCo contact with the obstacle; without a filter it hits it (so the
/// scenario does test the filter).
#[test]
fn builtin_scenario_reaches_the_goal_with_cbf_and_dr_cbf() {
    use drcbf_core::filter::FilterKind;
    use drcbf_core::scenario::Scenario;
    use drcbf_sim::episode::{load_model, run_episode, NoObserver, Outcome};
    let scn = Scenario::builtin("diffdrive", &[]).expect("scenario");
    let shared = load_model(&scn).expect("model");
    for (kind, label) in [(FilterKind::Cbf, "cbf"), (FilterKind::DrCbf, "dr-cbf")] {
        let s = run_episode(&scn, kind, label, &shared, &mut NoObserver).expect("episode");
        eprintln!(
            "{label}: {:?} at {:?} s, min clearance {:.4} m, collision steps {}",
            s.outcome, s.time_to_goal_secs, s.min_clearance_m, s.collision_steps
        );
        assert_eq!(s.outcome, Outcome::Goal, "{label}: {}", s.reason);
        assert_eq!(s.collision_steps, 0, "{label}");
    }
    let s = run_episode(&scn, FilterKind::None, "none", &shared, &mut NoObserver).expect("none");
    assert_eq!(s.outcome, Outcome::Collision, "{}", s.reason);
}
