//! A wheeled differential-drive robot: the standard (non-holonomic) unicycle, written in
//! look-ahead coordinates so that a position barrier sees both inputs.
//!
//! The chassis pose `(x, y, θ)` follows the standard unicycle
//!
//! ```text
//! ẋ = v cos θ,   ẏ = v sin θ,   θ̇ = ω,
//! ```
//!
//! with the inputs `(v, ω)` realised by two wheels of radius `r` on a track `b`:
//! `ω_L = (v − ω b/2)/r`, `ω_R = (v + ω b/2)/r` ([`DiffDriveParams::wheel_speeds`]).
//!
//! **Mixed relative degree.** A barrier on the chassis position, e.g. `h = ρ² − ‖p − c‖²`,
//! has `∇h·g = (−2(p − c)·(cos θ, sin θ), 0)`: `v` appears, `ω` never does, so a
//! first-order filter cannot steer around an obstacle, it can only brake. The controller
//! therefore tracks the **look-ahead point** `q = p + ℓ (cos θ, sin θ)` (ℓ > 0), whose
//! velocity
//!
//! ```text
//! q̇ = ⎡cos θ  −ℓ sin θ⎤ ⎡v⎤        θ̇ = ω
//!     ⎣sin θ   ℓ cos θ⎦ ⎣ω⎦ ,
//! ```
//!
//! has an invertible input matrix (determinant ℓ): every barrier on `q` has relative
//! degree 1 in both inputs, so every first-order filter kind applies unchanged. The
//! controller's state of [`DiffDrive`] is `(q_x, q_y, θ)` — the barriers' "position" is
//! the look-ahead point.
//!
//! **Input scaling.** The filter's input is `u = (v, v_⊥)` with `v_⊥ = ℓ ω`, the
//! look-ahead point's sideways speed: then `q̇ = R(θ) u` exactly (the paper's body-frame
//! equation, which holds for the look-ahead point of a non-holonomic robot, with
//! `θ̇ = v_⊥/ℓ` tied to it), and the QP's `‖u − u_nom‖²` is the squared speed error of
//! `q`. In `(v, ω)` the same QP would price a sideways metre 1/ℓ² times a forward one,
//! brake instead of steering, and stall in front of the obstacle. The plant turns `u`
//! into `ω = v_⊥/ℓ` and then into wheel speeds. Since `‖p − q‖ = ℓ`, keeping `q` at least `ρ + r_robot + ℓ` from
//! an obstacle's centre keeps the chassis at least `ρ + r_robot` away: the scenario's
//! obstacles are inflated by the robot radius **plus ℓ** (see
//! [`DiffDriveParams::barrier_margin_m`]). The price is conservatism of ℓ.

use nalgebra::{DMatrix, DVector};

use super::{require_positive, ControlAffine, DynamicsError};

/// The wheel hinges and their velocity servos, left then right (the model's input
/// is written as wheel speeds).
pub const WHEELS: [&str; 2] = ["wheel_l", "wheel_r"];

/// Parameters of the [`DiffDrive`] model (SI units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiffDriveParams {
    wheel_radius_m: f64,
    track_m: f64,
    lookahead_m: f64,
    v_max_mps: f64,
    omega_max_radps: f64,
}

impl DiffDriveParams {
    /// Wheel radius `r`, track `b` (distance between the wheels), look-ahead distance
    /// `ℓ`, and the input box `|v| ≤ v_max`, `|ω| ≤ ω_max`.
    ///
    /// # Errors
    /// [`DynamicsError::InvalidParameter`] naming the first value that is not finite and
    /// `> 0`.
    pub fn new(
        wheel_radius_m: f64,
        track_m: f64,
        lookahead_m: f64,
        v_max_mps: f64,
        omega_max_radps: f64,
    ) -> Result<Self, DynamicsError> {
        require_positive("wheel_radius_m", wheel_radius_m)?;
        require_positive("track_m", track_m)?;
        require_positive("lookahead_m", lookahead_m)?;
        require_positive("v_max_mps", v_max_mps)?;
        require_positive("omega_max_radps", omega_max_radps)?;
        Ok(Self {
            wheel_radius_m,
            track_m,
            lookahead_m,
            v_max_mps,
            omega_max_radps,
        })
    }

    /// Wheel radius `r` (m).
    pub fn wheel_radius_m(&self) -> f64 {
        self.wheel_radius_m
    }
    /// Track `b` (m).
    pub fn track_m(&self) -> f64 {
        self.track_m
    }
    /// Look-ahead distance `ℓ` (m).
    pub fn lookahead_m(&self) -> f64 {
        self.lookahead_m
    }
    /// Forward speed bound `v_max` (m/s).
    pub fn v_max_mps(&self) -> f64 {
        self.v_max_mps
    }
    /// Turn-rate bound `ω_max` (rad/s).
    pub fn omega_max_radps(&self) -> f64 {
        self.omega_max_radps
    }

    /// The filter's input `(v, v_⊥ = ℓω)` of body speeds `(v, ω)`.
    pub fn input_of(&self, v: f64, omega: f64) -> [f64; 2] {
        [v, self.lookahead_m * omega]
    }

    /// Body speeds `(v, ω)` of the filter's input `(v, v_⊥)`.
    pub fn body_of_input(&self, u: [f64; 2]) -> [f64; 2] {
        [u[0], u[1] / self.lookahead_m]
    }

    /// What the barriers add to each obstacle's radius beyond the robot's own radius:
    /// the look-ahead distance `ℓ` (the barrier is on the look-ahead point).
    pub fn barrier_margin_m(&self) -> f64 {
        self.lookahead_m
    }

    /// Wheel angular speeds `(ω_L, ω_R)` (rad/s, positive rolls forward) for body
    /// speeds `(v, ω)`: `ω_{L,R} = (v ∓ ω b/2)/r`.
    pub fn wheel_speeds(&self, v: f64, omega: f64) -> [f64; 2] {
        let half = 0.5 * self.track_m * omega;
        [
            (v - half) / self.wheel_radius_m,
            (v + half) / self.wheel_radius_m,
        ]
    }

    /// Body speeds `(v, ω)` of wheel speeds `(ω_L, ω_R)` (the inverse of
    /// [`wheel_speeds`](Self::wheel_speeds)).
    pub fn body_speeds(&self, wheel: [f64; 2]) -> [f64; 2] {
        let r = self.wheel_radius_m;
        [
            0.5 * r * (wheel[0] + wheel[1]),
            r * (wheel[1] - wheel[0]) / self.track_m,
        ]
    }

    /// Look-ahead state `(q_x, q_y, θ)` of a chassis pose `(x, y, θ)`.
    pub fn lookahead_of(&self, chassis: [f64; 3]) -> [f64; 3] {
        let (s, c) = chassis[2].sin_cos();
        [
            chassis[0] + self.lookahead_m * c,
            chassis[1] + self.lookahead_m * s,
            chassis[2],
        ]
    }

    /// Chassis pose `(x, y, θ)` of a look-ahead state `(q_x, q_y, θ)`.
    pub fn chassis_of(&self, lookahead: [f64; 3]) -> [f64; 3] {
        let (s, c) = lookahead[2].sin_cos();
        [
            lookahead[0] - self.lookahead_m * c,
            lookahead[1] - self.lookahead_m * s,
            lookahead[2],
        ]
    }

    /// Exact flow of the chassis unicycle over `dt` with `(v, ω)` held constant (an arc,
    /// or a straight line when `ω = 0`): the kinematic model the conformance tests
    /// compare MuJoCo against.
    pub fn unicycle_flow(chassis: [f64; 3], v: f64, omega: f64, dt: f64) -> [f64; 3] {
        let [x, y, th] = chassis;
        let th1 = th + omega * dt;
        if omega.abs() < 1e-12 {
            [x + v * dt * th.cos(), y + v * dt * th.sin(), th1]
        } else {
            let rad = v / omega;
            [
                x + rad * (th1.sin() - th.sin()),
                y - rad * (th1.cos() - th.cos()),
                th1,
            ]
        }
    }
}

/// The differential-drive robot as the controller sees it: state the look-ahead state
/// `(q_x, q_y, θ)`, input `(v, v_⊥ = ℓω)`, `f = 0`,
/// `g = [[cos θ, −sin θ], [sin θ, cos θ], [0, 1/ℓ]]` (see the module docs), input box
/// `|v| ≤ v_max`, `|v_⊥| ≤ ℓ ω_max`.
#[derive(Debug, Clone, PartialEq)]
pub struct DiffDrive {
    params: DiffDriveParams,
}

impl DiffDrive {
    /// The model with the given parameters.
    pub fn new(params: DiffDriveParams) -> Self {
        Self { params }
    }

    /// Its parameters.
    pub fn params(&self) -> &DiffDriveParams {
        &self.params
    }
}

impl ControlAffine for DiffDrive {
    fn state_dim(&self) -> usize {
        3
    }

    fn input_dim(&self) -> usize {
        2
    }

    /// `f = 0`.
    fn f(&self, _x: &DVector<f64>) -> DVector<f64> {
        DVector::zeros(3)
    }

    fn g(&self, x: &DVector<f64>) -> DMatrix<f64> {
        let (s, c) = x[2].sin_cos();
        let l = self.params.lookahead_m;
        DMatrix::from_row_slice(3, 2, &[c, -s, s, c, 0.0, 1.0 / l])
    }

    fn jac_f(&self, _x: &DVector<f64>) -> DMatrix<f64> {
        DMatrix::zeros(3, 3)
    }

    /// `∂g/∂θ = [[−sin θ, −cos θ], [cos θ, −sin θ], [0, 0]]`, else 0.
    fn dg_dx_into(&self, x: &DVector<f64>, i: usize, dg: &mut DMatrix<f64>) {
        dg.fill(0.0);
        if i == 2 {
            let (s, c) = x[2].sin_cos();
            dg.copy_from_slice(&[-s, c, 0.0, -c, -s, 0.0]);
        }
    }
    fn dg_dx_exact(&self) -> bool {
        true
    }

    fn input_bounds(&self) -> (DVector<f64>, DVector<f64>) {
        let (v, w) = (
            self.params.v_max_mps,
            self.params.lookahead_m * self.params.omega_max_radps,
        );
        (
            DVector::from_row_slice(&[-v, -w]),
            DVector::from_row_slice(&[v, w]),
        )
    }

    /// The static box (no allocation).
    fn input_bounds_at(&self, _x: &DVector<f64>, lo: &mut DVector<f64>, hi: &mut DVector<f64>) {
        let (v, w) = (
            self.params.v_max_mps,
            self.params.lookahead_m * self.params.omega_max_radps,
        );
        lo.copy_from_slice(&[-v, -w]);
        hi.copy_from_slice(&[v, w]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> DiffDriveParams {
        DiffDriveParams::new(0.05, 0.3, 0.2, 0.6, 2.5).unwrap()
    }

    #[test]
    fn wheel_speeds_round_trip() {
        let p = params();
        let w = p.wheel_speeds(0.4, -1.3);
        let [v, om] = p.body_speeds(w);
        assert!((v - 0.4).abs() < 1e-12 && (om + 1.3).abs() < 1e-12);
        // Turning left: the right wheel is faster.
        let [l, r] = p.wheel_speeds(0.0, 1.0);
        assert!(r > 0.0 && l < 0.0);
    }

    #[test]
    fn lookahead_dynamics_match_the_chassis_unicycle() {
        // q̇ from g(q) u equals d/dt of lookahead_of(chassis flow), by finite differences.
        let p = params();
        let m = DiffDrive::new(p);
        let chassis = [0.3, -0.2, 0.7];
        let (v, om) = (0.5, 1.1);
        let q = DVector::from_row_slice(&p.lookahead_of(chassis));
        let qdot = m.xdot(&q, &DVector::from_row_slice(&p.input_of(v, om)));
        let dt = 1e-6;
        let q1 = p.lookahead_of(DiffDriveParams::unicycle_flow(chassis, v, om, dt));
        for i in 0..3 {
            let fd = (q1[i] - q[i]) / dt;
            assert!((fd - qdot[i]).abs() < 1e-5, "{i}: {fd} vs {}", qdot[i]);
        }
        let back = p.chassis_of(p.lookahead_of(chassis));
        assert!((0..3).all(|i| (back[i] - chassis[i]).abs() < 1e-12));
    }

    #[test]
    fn both_inputs_reach_a_position_barrier() {
        // The position block of g is a rotation (det 1) at every heading.
        let m = DiffDrive::new(params());
        for th in [0.0, 0.9, 2.0, -2.5] {
            let g = m.g(&DVector::from_row_slice(&[0.0, 0.0, th]));
            let det = g[(0, 0)] * g[(1, 1)] - g[(0, 1)] * g[(1, 0)];
            assert!((det - 1.0).abs() < 1e-12);
        }
    }
}
