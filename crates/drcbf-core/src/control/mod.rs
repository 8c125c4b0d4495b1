//! Nominal controllers and references — what the safety filter modifies.
//!
//! The Dubins car uses the paper's CLF objective inside the QP itself
//! ([`crate::filter::Objective::Clf`]); the planar quadcopter uses the tracker
//! below as the nominal input of a min-norm filter; the differential-drive robot uses
//! [`LookAheadGoToGoal`] as its min-norm nominal.

mod goto;
pub mod path;

pub use goto::LookAheadGoToGoal;
pub use path::{CircleFollower, PathFollowingSpec};

use crate::dynamics::QuadcopterParams;
use serde::{Deserialize, Serialize};

/// A circular reference `r(t) = c + R (cos(ωt + φ), sin(ωt + φ))` in the plane.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CircularReference {
    /// Centre `c` \[m\].
    pub centre: [f64; 2],
    /// Radius `R` \[m\].
    pub radius: f64,
    /// Angular rate `ω` [rad/s].
    pub omega: f64,
    /// Phase `φ` \[rad\].
    pub phase: f64,
}

impl CircularReference {
    /// Position, velocity and acceleration at time `t`.
    pub fn at(&self, t: f64) -> ([f64; 2], [f64; 2], [f64; 2]) {
        let a = self.omega * t + self.phase;
        let (s, c) = a.sin_cos();
        let r = self.radius;
        let w = self.omega;
        (
            [self.centre[0] + r * c, self.centre[1] + r * s],
            [-r * w * s, r * w * c],
            [-r * w * w * c, -r * w * w * s],
        )
    }

    /// Points along the circle (for drawing).
    pub fn polyline(&self, n: usize) -> Vec<[f64; 2]> {
        (0..=n)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / n as f64;
                [
                    self.centre[0] + self.radius * a.cos(),
                    self.centre[1] + self.radius * a.sin(),
                ]
            })
            .collect()
    }
}

/// Gains of the quadcopter tracker.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackerGains {
    /// Position gain [1/s²].
    pub kp: f64,
    /// Velocity gain [1/s].
    pub kd: f64,
    /// Attitude gain [1/s²].
    pub k_theta: f64,
    /// Attitude-rate gain [1/s].
    pub k_omega: f64,
}

impl Default for TrackerGains {
    fn default() -> Self {
        Self {
            kp: 4.0,
            kd: 3.0,
            k_theta: 60.0,
            k_omega: 14.0,
        }
    }
}

/// Cascaded tracker for the planar quadcopter (`ẍ = T/m sinθ`, `ÿ = T/m cosθ − g`,
/// `θ̈ = (T_r − T_l) L/J`): a PD on position gives the desired acceleration
/// `a = r̈ + k_p (r − p) + k_d (ṙ − v)`, hence `T = m‖(a_x, a_y + g)‖` and
/// `θ_d = atan2(a_x, a_y + g)`; a PD on attitude gives the thrust differential
/// `T_r − T_l = J (k_θ (θ_d − θ) − k_ω θ̇) / L`. Output clamped to `[0, T_max]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuadcopterTracker {
    /// Reference.
    pub reference: CircularReference,
    /// Gains.
    pub gains: TrackerGains,
    /// Mass, inertia, arm, gravity and thrust limit (read from the MJCF by the caller).
    pub params: QuadcopterParams,
}

impl QuadcopterTracker {
    /// Nominal thrusts `(T_r, T_l)` at time `t`, state `(x, y, θ, ẋ, ẏ, θ̇)`.
    pub fn control(&self, t: f64, x: &[f64]) -> [f64; 2] {
        let (r, v, a) = self.reference.at(t);
        self.control_to(r, v, a, x)
    }

    /// Nominal thrusts toward the reference point `r` with velocity `v` and
    /// acceleration `a` (the time-indexed [`control`](Self::control) and the path
    /// follower [`CircleFollower`] both end here).
    pub fn control_to(&self, r: [f64; 2], v: [f64; 2], a: [f64; 2], x: &[f64]) -> [f64; 2] {
        let k = self.gains;
        let c = self.params;
        let ax = a[0] + k.kp * (r[0] - x[0]) + k.kd * (v[0] - x[3]);
        let ay = a[1] + k.kp * (r[1] - x[1]) + k.kd * (v[1] - x[4]);
        let fy = (ay + c.gravity_mps2()).max(0.2 * c.gravity_mps2());
        let thrust = c.mass_kg() * (ax * ax + fy * fy).sqrt();
        let theta_d = ax.atan2(fy).clamp(-0.6, 0.6);
        let alpha = k.k_theta * (theta_d - x[2]) - k.k_omega * x[5];
        let diff = c.inertia_kgm2() * alpha / c.arm_length_m();
        [
            (0.5 * (thrust + diff)).clamp(0.0, c.thrust_max_n()),
            (0.5 * (thrust - diff)).clamp(0.0, c.thrust_max_n()),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_derivatives_are_consistent() {
        let r = CircularReference {
            centre: [0.0, 1.0],
            radius: 2.0,
            omega: 0.5,
            phase: 0.3,
        };
        let h = 1e-5;
        let (p0, v0, a0) = r.at(1.0);
        let (pp, vp, _) = r.at(1.0 + h);
        let (pm, vm, _) = r.at(1.0 - h);
        for i in 0..2 {
            assert!(((pp[i] - pm[i]) / (2.0 * h) - v0[i]).abs() < 1e-8);
            assert!(((vp[i] - vm[i]) / (2.0 * h) - a0[i]).abs() < 1e-8);
        }
        assert!(((p0[0]).powi(2) + (p0[1] - 1.0).powi(2) - 4.0).abs() < 1e-12);
    }

    #[test]
    fn tracker_hovers_at_the_reference() {
        let c = QuadcopterParams::new(1.0, 0.01, 0.2, 9.81, 10.0).expect("physical");
        let tr = QuadcopterTracker {
            reference: CircularReference {
                centre: [0.0, 1.0],
                radius: 0.0,
                omega: 0.0,
                phase: 0.0,
            },
            gains: TrackerGains::default(),
            params: c,
        };
        let u = tr.control(0.0, &[0.0, 1.0, 0.0, 0.0, 0.0, 0.0]);
        assert!(
            (u[0] - 4.905).abs() < 1e-9 && (u[1] - 4.905).abs() < 1e-9,
            "{u:?}"
        );
        // Displaced to the left → tilts right (positive θ_d → T_r > T_l).
        let u = tr.control(0.0, &[-0.5, 1.0, 0.0, 0.0, 0.0, 0.0]);
        assert!(u[0] > u[1]);
    }
}
