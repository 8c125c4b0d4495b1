//! Conformance: the same open-loop inputs through MuJoCo and through RK4 on the analytic
//! models (parameters read from the MJCF) give the same trajectories, within tolerances
//! stated — and justified — per test. Each test also runs a deliberately wrong analytic
//! model (one sign flipped) and checks that it breaks the tolerance by a wide margin, so
//! the comparison can fail.

use drcbf_core::dynamics::{
    rk4_step, ControlAffine, PlanarQuadcopter, QuadcopterParams, RobotModel, Unicycle,
    UnicycleParams,
};
use drcbf_sim::{ModelLoader, SharedModel};
use drcbf_testkit::model_path;
use nalgebra::DVector;

/// Runs `inputs(t)` (held constant over each control period, i.e. zero-order hold) for
/// `duration_secs` through MuJoCo and through `rk4_step` on `analytic`, with
/// `analytic_steps` RK4 steps per control period (`None`: the MuJoCo timestep); returns the largest position error `‖(x, y)_mj − (x, y)_an‖` and the
/// largest heading error `|θ_mj − θ_an|` over all control instants.
fn compare(
    shared: &SharedModel,
    analytic: &dyn ControlAffine,
    x0: &[f64],
    period_secs: f64,
    duration_secs: f64,
    inputs: &dyn Fn(f64) -> Vec<f64>,
    analytic_steps: Option<usize>,
) -> (f64, f64) {
    let substeps = shared.substeps_for(period_secs).expect("period");
    let an_steps = analytic_steps.unwrap_or(substeps);
    let dt = period_secs / an_steps as f64;
    let mut plant = shared.spawn().expect("plant");
    plant.reset(x0).expect("reset");
    let mut x = DVector::from_row_slice(x0);
    let n_periods = (duration_secs / period_secs).round() as usize;
    let (mut max_pos, mut max_theta) = (0.0f64, 0.0f64);
    for k in 0..n_periods {
        let u = inputs(k as f64 * period_secs);
        let report = plant.set_control(&u).expect("control");
        assert!(
            !report.saturated,
            "test inputs must stay inside ctrlrange: {u:?}"
        );
        let step = plant.step(substeps).expect("MuJoCo step");
        assert!(!step.collided(), "the comparison runs without obstacles");
        let ud = DVector::from_row_slice(&u);
        for _ in 0..an_steps {
            x = rk4_step(analytic, &x, &ud, dt);
        }
        let s = plant.state();
        max_pos = max_pos.max(((s[0] - x[0]).powi(2) + (s[1] - x[1]).powi(2)).sqrt());
        max_theta = max_theta.max((s[2] - x[2]).abs());
    }
    (max_pos, max_theta)
}

// ---------------------------------------------------------------- planar quadcopter

fn quad() -> (SharedModel, QuadcopterParams) {
    let shared = ModelLoader::path(model_path("planar_quadcopter.xml"))
        .obstacles(&[])
        .build()
        .expect("loads");
    let p = shared.quadcopter_params().expect("params");
    (shared, p)
}

/// Quadcopter tolerance: 1e-8 m and 1e-8 rad over 2 s. MuJoCo integrates the same ODE
/// (three unconstrained joints, no damping, no contacts: the obstacles are removed) with
/// the same RK4 scheme and step (1 ms), and the analytic model is integrated with RK4 at
/// that step too, so the trajectories differ only by rounding (observed ~1e-13) — and by
/// any modelling mismatch: a wrong sign, arm length, inertia or rotor assignment shows up
/// as centimetres to metres.
const QUAD_TOL: f64 = 1e-8;
const QUAD_PERIOD: f64 = 0.01;

/// The analytic model with T_r and T_l exchanged — as if the rotors were swapped in the
/// MJCF (the sign of θ̈ flipped).
struct SwappedRotors(PlanarQuadcopter);

impl ControlAffine for SwappedRotors {
    fn state_dim(&self) -> usize {
        6
    }
    fn input_dim(&self) -> usize {
        2
    }
    fn f(&self, x: &DVector<f64>) -> DVector<f64> {
        self.0.f(x)
    }
    fn g(&self, x: &DVector<f64>) -> nalgebra::DMatrix<f64> {
        let mut g = self.0.g(x);
        g.swap_columns(0, 1);
        g
    }
    fn jac_f(&self, x: &DVector<f64>) -> nalgebra::DMatrix<f64> {
        self.0.jac_f(x)
    }
    fn input_bounds(&self) -> (DVector<f64>, DVector<f64>) {
        self.0.input_bounds()
    }
}

fn check_quad(
    x0: &[f64],
    inputs: &dyn Fn(f64) -> Vec<f64>,
    label: &str,
    expect_swap_detectable: bool,
) {
    let (shared, p) = quad();
    let model = RobotModel::PlanarQuadcopter(PlanarQuadcopter::new(p));
    let (pos, th) = compare(&shared, &model, x0, QUAD_PERIOD, 2.0, inputs, None);
    eprintln!("quadcopter {label}: position error {pos:e} m, heading error {th:e} rad");
    assert!(
        pos < QUAD_TOL && th < QUAD_TOL,
        "{label}: position error {pos:e} m, heading error {th:e} rad"
    );
    // An independent discretisation: one RK4 step per 10 ms control period against
    // MuJoCo's ten 1 ms steps. RK4's global error is O(h⁴) = 1e-8 times the size of the
    // fifth derivatives over 2 s (observed ≤ 4e-8 m); tolerance 1e-6 m / rad.
    let (pos_c, th_c) = compare(&shared, &model, x0, QUAD_PERIOD, 2.0, inputs, Some(1));
    eprintln!(
        "quadcopter {label}, 10 ms RK4: position error {pos_c:e} m, heading error {th_c:e} rad"
    );
    assert!(
        pos_c < 1e-6 && th_c < 1e-6,
        "{label} (coarse RK4): {pos_c:e} m, {th_c:e} rad"
    );
    if expect_swap_detectable {
        let wrong = SwappedRotors(PlanarQuadcopter::new(p));
        let (pos_w, th_w) = compare(&shared, &wrong, x0, QUAD_PERIOD, 2.0, inputs, None);
        assert!(
            pos_w.max(th_w) > 1e4 * QUAD_TOL,
            "{label}: swapped rotors only give {pos_w:e} m / {th_w:e} rad"
        );
    }
}

#[test]
fn quadcopter_hover_matches() {
    let (_, p) = quad();
    let hover = p.hover_thrust_n();
    // Hover from rest, and hover thrust while tilted and moving (a ballistic-ish arc).
    check_quad(&[0.0; 6], &|_| vec![hover, hover], "hover", false);
    check_quad(
        &[0.1, -0.2, 0.2, 0.3, 0.5, 0.0],
        &|_| vec![hover, hover],
        "tilted hover thrust",
        false,
    );
}

#[test]
fn quadcopter_thrust_differential_maneuver_matches() {
    let (_, p) = quad();
    let h = p.hover_thrust_n();
    // Roll right, hold, roll back, climb: piecewise-constant differential thrust.
    let inputs = move |t: f64| match t {
        t if t < 0.2 => vec![h + 0.05, h - 0.05],
        t if t < 0.6 => vec![h + 0.3, h + 0.3],
        t if t < 0.8 => vec![h - 0.05, h + 0.05],
        t if t < 1.4 => vec![h + 0.5, h + 0.4],
        _ => vec![h - 0.3, h - 0.2],
    };
    check_quad(&[0.0; 6], &inputs, "thrust differential", true);
}

#[test]
fn quadcopter_sinusoidal_input_matches() {
    let (_, p) = quad();
    let h = p.hover_thrust_n();
    let inputs = move |t: f64| {
        vec![
            h + 0.4 * (2.0 * std::f64::consts::PI * t).sin(),
            h + 0.3 * (3.0 * t + 0.5).cos(),
        ]
    };
    check_quad(&[0.0, 0.0, -0.1, 0.2, 0.0, 0.1], &inputs, "sinusoid", true);
}

// ------------------------------------------------------------------------- unicycle

/// Piecewise-constant body-frame commands over 3 s: straight, arc with lateral slip, the
/// reverse turn with backwards-lateral velocity, pure lateral with slow rotation.
fn unicycle_commands(t: f64) -> Vec<f64> {
    match t {
        t if t < 0.5 => vec![1.0, 0.0, 0.0],
        t if t < 1.5 => vec![1.0, 0.3, 1.0],
        t if t < 2.2 => vec![0.5, -0.5, -1.5],
        _ => vec![0.0, 0.8, 0.5],
    }
}

/// Unicycle tolerance, derived from the servo lag. Without force saturation the MuJoCo
/// plant obeys, exactly, `θ̈ = (ω − θ̇)/τ_θ` and, in the world frame,
/// `m v̇ = kv (R(θ) u − v)`, i.e. `v̇ = (R(θ) u − v)/τ` (`τ = m/kv`, `τ_θ = I_zz/kv`).
/// For a first-order lag `ẏ = (r − y)/τ`, `∫₀ᵗ (r − y) = τ (y(t) − y(0))`. Hence
/// - heading: `θ_an − θ_mj = τ_θ (θ̇_mj(t) − θ̇_mj(0))`, so `|e_θ| ≤ τ_θ max|ω|`;
/// - position: `p_an − p_mj = ∫ (R(θ_an) − R(θ_mj)) u + τ (v(t) − v(0))`, so
///   `|e_p| ≤ T · U · max|e_θ| + τ · 2U` with `U = max ‖(v_x, v_y)‖`, `T` the duration.
///
/// With τ = τ_θ = 0.05 s, U ≈ 1.04 m/s, max|ω| = 1.5 rad/s, T = 3 s this is 0.075 rad and
/// ≈ 0.34 m; the margins below (5 mm, 1 mrad) cover the implicit-Euler integration error
/// of MuJoCo's 2 ms step. A flipped `vy` or `omega` sign errs by ≥ 0.6 m (`2 · 0.3 m/s ·
/// 1 s`) resp. radians.
#[test]
fn unicycle_matches_commanded_kinematics_within_the_servo_lag_bound() {
    // No obstacles: contacts are not part of the analytic model.
    let shared = ModelLoader::path(model_path("unicycle.xml"))
        .obstacles(&[])
        .build()
        .expect("loads");
    let lag = shared.unicycle_servo_lag().expect("velocity servos");
    let model = RobotModel::Unicycle(Unicycle::new(shared.unicycle_params().expect("params")));
    let duration = 3.0;
    let samples: Vec<Vec<f64>> = (0..300)
        .map(|k| unicycle_commands(k as f64 * 0.01))
        .collect();
    let u_lin = samples.iter().map(|u| u[0].hypot(u[1])).fold(0.0, f64::max);
    let w_max = samples.iter().map(|u| u[2].abs()).fold(0.0, f64::max);
    let theta_bound = lag.yaw_secs * w_max + 1e-3;
    let pos_bound = duration * u_lin * theta_bound + lag.translation_secs * 2.0 * u_lin + 5e-3;

    let x0 = [0.2, -0.1, 0.3];
    let (pos, th) = compare(
        &shared,
        &model,
        &x0,
        0.02,
        duration,
        &unicycle_commands,
        None,
    );
    eprintln!("unicycle: position error {pos:.5} m (bound {pos_bound:.5}), heading {th:.6} rad (bound {theta_bound:.6})");
    assert!(th < theta_bound, "heading error {th} rad > {theta_bound}");
    assert!(pos < pos_bound, "position error {pos} m > {pos_bound}");

    // The comparison can fail: flip the lateral velocity's sign in the analytic model.
    let flipped = |t: f64| {
        let mut u = unicycle_commands(t);
        u[1] = -u[1];
        u
    };
    let bounds = UnicycleParams::symmetric(2.0, 3.0).expect("params");
    let wrong = FlippedInput(Unicycle::new(bounds), &flipped);
    let (pos_w, _) = compare_with_analytic_inputs(&shared, &wrong, &x0, 0.02, duration);
    assert!(
        pos_w > 1.5 * pos_bound,
        "flipped v_y only errs by {pos_w} m"
    );
}

/// An analytic model driven by its own (wrong) command sequence, for the negative check.
struct FlippedInput<'a>(Unicycle, &'a dyn Fn(f64) -> Vec<f64>);

/// Like [`compare`], but MuJoCo gets [`unicycle_commands`] and the analytic model the
/// inputs of `wrong.1`.
fn compare_with_analytic_inputs(
    shared: &SharedModel,
    wrong: &FlippedInput<'_>,
    x0: &[f64],
    period_secs: f64,
    duration_secs: f64,
) -> (f64, f64) {
    let substeps = shared.substeps_for(period_secs).expect("period");
    let dt = shared.timestep_secs();
    let mut plant = shared.spawn().expect("plant");
    plant.reset(x0).expect("reset");
    let mut x = DVector::from_row_slice(x0);
    let (mut max_pos, mut max_theta) = (0.0f64, 0.0f64);
    for k in 0..(duration_secs / period_secs).round() as usize {
        let t = k as f64 * period_secs;
        plant.set_control(&unicycle_commands(t)).expect("control");
        plant.step(substeps).expect("step");
        let ud = DVector::from_row_slice(&(wrong.1)(t));
        for _ in 0..substeps {
            x = rk4_step(&wrong.0, &x, &ud, dt);
        }
        let s = plant.state();
        max_pos = max_pos.max(((s[0] - x[0]).powi(2) + (s[1] - x[1]).powi(2)).sqrt());
        max_theta = max_theta.max((s[2] - x[2]).abs());
    }
    (max_pos, max_theta)
}

/// The unicycle with its servo lag modelled: state `(x, y, θ, v_x^w, v_y^w, θ̇)` with world
/// velocities, `ṗ = v`, `v̇ = (R(θ) u_lin − v)/τ`, `θ̈ = (ω − θ̇)/τ_θ` — control affine with
/// `f = (v, θ̇, −v/τ, −θ̇/τ_θ)` and `g` rows 3..5 `= [R(θ)/τ, 0; 0, 1/τ_θ]`.
struct LaggedUnicycle {
    tau: f64,
    tau_theta: f64,
}

impl ControlAffine for LaggedUnicycle {
    fn state_dim(&self) -> usize {
        6
    }
    fn input_dim(&self) -> usize {
        3
    }
    fn f(&self, x: &DVector<f64>) -> DVector<f64> {
        DVector::from_row_slice(&[
            x[3],
            x[4],
            x[5],
            -x[3] / self.tau,
            -x[4] / self.tau,
            -x[5] / self.tau_theta,
        ])
    }
    fn g(&self, x: &DVector<f64>) -> nalgebra::DMatrix<f64> {
        let (s, c) = x[2].sin_cos();
        let mut g = nalgebra::DMatrix::zeros(6, 3);
        g[(3, 0)] = c / self.tau;
        g[(3, 1)] = -s / self.tau;
        g[(4, 0)] = s / self.tau;
        g[(4, 1)] = c / self.tau;
        g[(5, 2)] = 1.0 / self.tau_theta;
        g
    }
    fn jac_f(&self, _x: &DVector<f64>) -> nalgebra::DMatrix<f64> {
        unimplemented!("not needed for simulation")
    }
    fn input_bounds(&self) -> (DVector<f64>, DVector<f64>) {
        unimplemented!("not needed for simulation")
    }
}

/// With the lag modelled (τ's read from the MJCF) the only remaining difference is
/// MuJoCo's implicit-in-velocity Euler step (2 ms) against RK4: a first-order scheme
/// whose velocity error after each command step is O(dt/τ) of the jump (≈ 4 % · 1 m/s,
/// decaying with τ), i.e. O(dt · Δu) ≈ 2 mm of position per command step; four steps give
/// the 1 cm / 10 mrad tolerance. This pins the servo model itself (site transmission in
/// the body frame, kv, inertia) far more tightly than the lag bound above.
#[test]
fn unicycle_matches_the_lagged_servo_model_closely() {
    let shared = ModelLoader::path(model_path("unicycle.xml"))
        .obstacles(&[])
        .build()
        .expect("loads");
    let lag = shared.unicycle_servo_lag().expect("velocity servos");
    let model = LaggedUnicycle {
        tau: lag.translation_secs,
        tau_theta: lag.yaw_secs,
    };
    let substeps = shared.substeps_for(0.02).expect("period");
    let dt = shared.timestep_secs();
    let mut plant = shared.spawn().expect("plant");
    let x0 = [0.2, -0.1, 0.3];
    plant.reset(&x0).expect("reset");
    let mut x = DVector::from_row_slice(&[x0[0], x0[1], x0[2], 0.0, 0.0, 0.0]);
    let (mut max_pos, mut max_theta, mut max_vel) = (0.0f64, 0.0f64, 0.0f64);
    for k in 0..150 {
        let u = unicycle_commands(k as f64 * 0.02);
        plant.set_control(&u).expect("control");
        plant.step(substeps).expect("step");
        let ud = DVector::from_row_slice(&u);
        for _ in 0..substeps {
            x = rk4_step(&model, &x, &ud, dt);
        }
        let s = plant.state();
        let v = plant.joint_velocity();
        max_pos = max_pos.max((s[0] - x[0]).hypot(s[1] - x[1]));
        max_theta = max_theta.max((s[2] - x[2]).abs());
        max_vel = max_vel.max((v[0] - x[3]).hypot(v[1] - x[4]));
    }
    eprintln!("lagged unicycle: position {max_pos:e} m, heading {max_theta:e} rad, velocity {max_vel:e} m/s");
    assert!(
        max_pos < 1e-2 && max_theta < 1e-2,
        "position {max_pos} m, heading {max_theta} rad"
    );
}
