//! Each `[mismatch]` knob moves MuJoCo's physics away from the controller's model by the
//! amount it states, while the controller's parameters stay the nominal ones. Every
//! test measures the effect open loop in MuJoCo against a closed form, and checks the
//! nominal model (knob off) does not show it, so the check can fail.

use drcbf_core::scenario::Scenario;
use drcbf_sim::episode::{load_model, StateEstimate};
use drcbf_sim::{Plant, SharedModel};
use mujoco_rs::prelude::MjModel;

fn model(scenario: &str, set: &[&str]) -> SharedModel {
    let o: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    let scn = Scenario::builtin(scenario, &o).expect("scenario");
    load_model(&scn).expect("model")
}

/// The quadcopter at rest at (0, 1) (far from the obstacles), level.
fn quad_at_rest(shared: &SharedModel) -> Plant {
    let mut p = shared.spawn().expect("plant");
    p.reset(&[0.0, 1.0, 0.0, 0.0, 0.0, 0.0]).expect("reset");
    p
}

/// Steps the plant for `secs` at its 1 ms timestep with `u` held.
fn hold(p: &mut Plant, u: &[f64], secs: f64) {
    let n = (secs / p.shared().timestep_secs()).round() as usize;
    p.set_control(u).expect("control");
    p.step(n).expect("step");
}

/// Mass × 1.5: the nominal hover thrust (m g / 2 per rotor, the controller's m) now
/// leaves a downward acceleration g (1 − 1/1.5) = g/3.
#[test]
fn mass_scale_makes_nominal_hover_sink_at_g_over_3() {
    for (scale, expect_frac) in [(1.0, 0.0), (1.5, 1.0 / 3.0)] {
        let shared = model("quadcopter", &[&format!("mismatch.mass_scale={scale}")]);
        let q = shared.quadcopter_params().expect("nominal params");
        assert!(
            (q.mass_kg() - 0.5).abs() < 1e-12,
            "controller keeps m = 0.5"
        );
        let mut p = quad_at_rest(&shared);
        let t_hover = 0.5 * q.mass_kg() * q.gravity_mps2();
        let secs = 0.2;
        hold(&mut p, &[t_hover, t_hover], secs);
        let a = -2.0 * (p.state()[1] - 1.0) / (secs * secs);
        let expect = expect_frac * q.gravity_mps2();
        eprintln!("mass × {scale}: measured sink {a:.4} m/s², stated {expect:.4}");
        assert!((a - expect).abs() < 0.01, "scale {scale}: {a} vs {expect}");
    }
}

/// Inertia × 2: a thrust difference ΔT turns the body at θ̈ = L ΔT / (2 J), half the
/// model's.
#[test]
fn inertia_scale_halves_the_pitch_acceleration() {
    let mut acc = Vec::new();
    for scale in [1.0, 2.0] {
        let shared = model("quadcopter", &[&format!("mismatch.inertia_scale={scale}")]);
        let q = shared.quadcopter_params().expect("params");
        let mut p = quad_at_rest(&shared);
        let th = 0.5 * q.mass_kg() * q.gravity_mps2();
        let d = 0.1;
        let secs = 0.1;
        hold(&mut p, &[th + d, th - d], secs);
        let theta = p.state()[2];
        let measured = 2.0 * theta / (secs * secs);
        let model = q.arm_length_m() * 2.0 * d / q.inertia_kgm2();
        eprintln!("inertia × {scale}: θ̈ {measured:.4} rad/s², model {model:.4}");
        acc.push((measured, model));
    }
    assert!(
        (acc[0].0.abs() - acc[0].1).abs() < 0.01 * acc[0].1,
        "{acc:?}"
    );
    assert!(
        (acc[1].0.abs() - 0.5 * acc[1].1).abs() < 0.01 * acc[1].1,
        "{acc:?}"
    );
}

/// Servo gain × 0.25: the unicycle's velocity servo lag τ = m/kv grows from 0.05 s to
/// 0.2 s, so one τ after a 1 m/s step the speed is 1 − e⁻¹ of it instead of 1 − e⁻⁴.
#[test]
fn servo_gain_scale_stretches_the_velocity_lag() {
    for (scale, tau) in [(1.0, 0.05f64), (0.25, 0.2)] {
        let shared = model("dubins", &[&format!("mismatch.servo_gain_scale={scale}")]);
        let mut p = shared.spawn().expect("plant");
        p.reset(&[0.0, 0.0, 0.0]).expect("reset");
        hold(&mut p, &[1.0, 0.0, 0.0], 0.2);
        let v = p.joint_velocity()[0];
        let expect = 1.0 - (-0.2 / tau).exp();
        eprintln!(
            "servo gain × {scale}: speed at 0.2 s {v:.4} m/s, first-order lag says {expect:.4}"
        );
        assert!((v - expect).abs() < 0.01, "{v} vs {expect}");
    }
}

/// Rotor time constant 0.05 s: a thrust step reaches 1 − e⁻¹ of its value after 0.05 s
/// (the model: all of it at once).
#[test]
fn rotor_time_constant_filters_the_thrust() {
    for tau in [0.0, 0.05] {
        let shared = model(
            "quadcopter",
            &[&format!("mismatch.rotor_time_constant_secs={tau}")],
        );
        let mut p = quad_at_rest(&shared);
        hold(&mut p, &[4.0, 4.0], 0.05);
        let force = p.data().actuator_force()[0];
        let expect = if tau > 0.0 {
            4.0 * (1.0 - (-1.0f64).exp())
        } else {
            4.0
        };
        eprintln!("rotor τ = {tau}: thrust after 0.05 s {force:.4} N, stated {expect:.4}");
        // MuJoCo reports the force of the last 1 ms step's start (its actuator state
        // before that step's update), so allow one step of the filter: 4 (dt/τ) e⁻¹ ≈ 0.03 N.
        assert!((force - expect).abs() < 0.03, "{force} vs {expect}");
    }
}

/// The rotor lag set on the `MjSpec` compiles to the same actuators as the MJCF
/// `<general dyntype="filterexact" dynprm="τ" gainprm="1">` written in place of each
/// `<motor>`: dynamics, gain and bias types and parameters, one activation each.
#[test]
fn rotor_lag_on_the_spec_is_the_mjcf_filtered_general_actuator() {
    let tau = 0.05;
    let lagged = model(
        "quadcopter",
        &[&format!("mismatch.rotor_time_constant_secs={tau}")],
    );
    let nominal = model("quadcopter", &[]);
    let xml = drcbf_core::scenario::BUILTIN_MODELS
        .iter()
        .find(|(n, _)| *n == "planar_quadcopter")
        .expect("built-in quadcopter")
        .1
        .replace(
            "<motor ",
            &format!(r#"<general dyntype="filterexact" dynprm="{tau}" gainprm="1" "#),
        );
    let text = MjModel::from_xml_string(&xml).expect("MJCF with general actuators");
    let (a, b, n) = (lagged.model(), &text, nominal.model());
    assert_eq!(a.actuator_dyntype(), b.actuator_dyntype());
    assert_eq!(a.actuator_dynprm(), b.actuator_dynprm());
    assert_eq!(a.actuator_gaintype(), b.actuator_gaintype());
    assert_eq!(a.actuator_gainprm(), b.actuator_gainprm());
    assert_eq!(a.actuator_biastype(), b.actuator_biastype());
    assert_eq!(a.actuator_biasprm(), b.actuator_biasprm());
    assert_eq!(a.actuator_actnum(), b.actuator_actnum());
    assert_eq!(a.actuator_actnum(), &[1, 1]);
    // The nominal motors have no dynamics: the check above is not vacuous.
    assert_eq!(n.actuator_actnum(), &[0, 0]);
    assert_ne!(n.actuator_dyntype(), a.actuator_dyntype());
}

/// Wheel friction 0.05: the base is traction limited, so a step to 0.5 m/s gains at
/// most μ g = 0.49 m/s² (all the weight on the wheels would give exactly that; the
/// caster carries some, so less), against the model's instant 0.5 m/s.
#[test]
fn wheel_friction_limits_the_acceleration() {
    for (mu, limit) in [(None, None), (Some(0.05), Some(0.05 * 9.81))] {
        let set = mu.map(|m| format!("mismatch.wheel_friction={m}"));
        let set: Vec<&str> = set.iter().map(String::as_str).collect();
        let shared = model("diffdrive", &set);
        let d = shared.diffdrive_params().expect("params");
        let mut p = shared.spawn().expect("plant");
        p.reset(&[d.lookahead_m(), 0.0, 0.0]).expect("reset");
        hold(&mut p, &[0.5, 0.0], 0.5);
        let v = p.joint_velocity()[0];
        eprintln!(
            "wheel friction {mu:?}: speed after 0.5 s {v:.4} m/s (traction bound {limit:?} m/s²)"
        );
        match limit {
            None => assert!(v > 0.45, "grip reaches the commanded speed: {v}"),
            Some(a) => assert!(v <= a * 0.5 * 1.02 && v > 0.3 * a * 0.5, "{v}"),
        }
    }
}

/// Linear drag 2 N s/m on the falling quadcopter (no thrust): v(t) = −(m g/c)(1 − e^{−ct/m}),
/// 1.58 m/s after 0.2 s instead of free fall's 1.96.
#[test]
fn linear_drag_slows_the_fall() {
    for c in [0.0, 2.0] {
        let shared = model("quadcopter", &[&format!("mismatch.linear_drag_nspm={c}")]);
        let q = shared.quadcopter_params().expect("params");
        let mut p = quad_at_rest(&shared);
        hold(&mut p, &[0.0, 0.0], 0.2);
        let v = p.state()[4];
        let (m, g) = (q.mass_kg(), q.gravity_mps2());
        let expect = if c > 0.0 {
            -(m * g / c) * (1.0 - (-c * 0.2 / m).exp())
        } else {
            -g * 0.2
        };
        eprintln!("drag {c} N s/m: fall speed after 0.2 s {v:.4} m/s, stated {expect:.4}");
        assert!((v - expect).abs() < 0.005, "{v} vs {expect}");
    }
}

/// Control delay 3: a speed command sent at control step 1 reaches the unicycle's
/// servos at step 4; without delay it moves during step 1.
#[test]
fn control_delay_holds_the_command_back() {
    for delay in [0usize, 3] {
        let shared = model(
            "dubins",
            &[&format!("mismatch.control_delay_steps={delay}")],
        );
        let mut p = shared.spawn().expect("plant");
        p.set_control_delay(delay);
        p.reset(&[0.0, 0.0, 0.0]).expect("reset");
        let substeps = shared.substeps_for(0.01).expect("period");
        let mut moved_at = None;
        for k in 0..10 {
            let u = if k == 0 { [0.0; 3] } else { [1.0, 0.0, 0.0] };
            p.set_control(&u).expect("control");
            p.step(substeps).expect("step");
            if moved_at.is_none() && p.joint_velocity()[0] > 1e-6 {
                moved_at = Some(k);
            }
        }
        eprintln!("delay {delay}: first moves during control step {moved_at:?}");
        assert_eq!(moved_at, Some(1 + delay));
    }
}

/// State-estimate noise: what the controller reads differs from the true state by
/// zero-mean Gaussian errors of the stated standard deviations (2·10⁴ reads).
#[test]
fn state_noise_has_the_stated_spread() {
    let std = [0.05, 0.02, 0.1];
    let mut est = StateEstimate::new(std.to_vec(), 7);
    let x = [1.0, -2.0, 0.5];
    let n = 20_000;
    let (mut sum, mut sq) = ([0.0; 3], [0.0; 3]);
    for _ in 0..n {
        let y = est.observe(&x).to_vec();
        for i in 0..3 {
            let e = y[i] - x[i];
            sum[i] += e;
            sq[i] += e * e;
        }
    }
    for i in 0..3 {
        let mean = sum[i] / n as f64;
        let sd = (sq[i] / n as f64 - mean * mean).sqrt();
        eprintln!(
            "component {i}: mean error {mean:.5}, std {sd:.5} (stated {})",
            std[i]
        );
        // Standard errors: mean σ/√n ≈ 0.007σ, std ≈ 0.005σ; 4 of them.
        assert!(mean.abs() < 0.03 * std[i] && (sd / std[i] - 1.0).abs() < 0.03);
    }
    // No noise: the truth, unchanged.
    let mut exact = StateEstimate::new(Vec::new(), 7);
    assert_eq!(exact.observe(&x), &x[..]);
}
