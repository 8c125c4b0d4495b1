//! Go-to-goal nominal of the differential-drive robot, in its look-ahead coordinates.

use crate::dynamics::DiffDriveParams;

/// Drives the look-ahead point `q` toward a goal as a saturated single integrator,
/// `q̇_des = −k (q − q_f)` with `‖q̇_des‖ ≤ v_max`, then inverts the look-ahead map
/// `q̇ = R(θ) (v, v_⊥)`: `v = cos θ q̇_x + sin θ q̇_y`, `v_⊥ = −sin θ q̇_x + cos θ q̇_y`
/// (the filter's input, `v_⊥ = ℓω`), scaled down (keeping the direction of `q̇`) into
/// the box `|v| ≤ v_max`, `|v_⊥| ≤ ℓ ω_max`.
///
/// As the min-norm filter's nominal, its tangential velocity along an obstacle survives
/// the filter, so the robot slides around the obstacle instead of stopping where a
/// CLF's gradient (which also weighs the heading error) balances the barrier's.
#[derive(Debug, Clone, PartialEq)]
pub struct LookAheadGoToGoal {
    /// Goal of the look-ahead point (m).
    pub goal: [f64; 2],
    /// Gain `k` (1/s).
    pub gain: f64,
    /// Robot parameters (look-ahead ℓ and the input box).
    pub params: DiffDriveParams,
}

impl LookAheadGoToGoal {
    /// The nominal `(v, v_⊥)` at the look-ahead state `x = (q_x, q_y, θ)`.
    pub fn control(&self, x: &[f64]) -> [f64; 2] {
        let p = &self.params;
        let mut d = [
            -self.gain * (x[0] - self.goal[0]),
            -self.gain * (x[1] - self.goal[1]),
        ];
        let speed = d[0].hypot(d[1]);
        if speed > p.v_max_mps() {
            d = d.map(|c| c * p.v_max_mps() / speed);
        }
        let (s, c) = x[2].sin_cos();
        let v = c * d[0] + s * d[1];
        let w = -s * d[0] + c * d[1];
        let scale = 1.0_f64
            .min(p.v_max_mps() / v.abs().max(f64::MIN_POSITIVE))
            .min(p.lookahead_m() * p.omega_max_radps() / w.abs().max(f64::MIN_POSITIVE));
        [v * scale, w * scale]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::{ControlAffine, DiffDrive};
    use nalgebra::DVector;

    #[test]
    fn look_ahead_velocity_points_at_the_goal() {
        let params = DiffDriveParams::new(0.05, 0.3, 0.2, 0.6, 2.5).unwrap();
        let ctl = LookAheadGoToGoal {
            goal: [1.0, 0.5],
            gain: 1.0,
            params,
        };
        let x = [0.0, 0.0, 0.3];
        let u = ctl.control(&x);
        assert!(u[0].abs() <= 0.6 + 1e-12 && u[1].abs() <= 0.5 + 1e-12);
        let qdot =
            DiffDrive::new(params).xdot(&DVector::from_row_slice(&x), &DVector::from_row_slice(&u));
        // Parallel to (goal − q): zero cross product, positive dot product.
        let cross = qdot[0] * 0.5 - qdot[1] * 1.0;
        assert!(cross.abs() < 1e-12 && qdot[0] > 0.0, "{qdot}");
    }
}
