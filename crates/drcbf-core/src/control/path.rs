//! Path following on the quadcopter's circle: the nominal tracks the path, not a
//! time-indexed point, so a robot held back by an obstacle is not dragged toward a
//! reference that has run ahead (which makes it cut across the circle).

use serde::{Deserialize, Serialize};

use super::{CircularReference, QuadcopterTracker};

/// The `[path_following]` table of a scenario: the nominal follows the reference circle
/// by a progress variable instead of time, and a stuck detector watches the speed and
/// the net progress along the circle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PathFollowingSpec {
    /// How far (rad of arc) the progress variable may run ahead of the robot's
    /// projection on the circle: while the robot is held back it waits there.
    #[serde(default = "default_max_lead")]
    pub max_lead_rad: f64,
    /// The tracker's position error is saturated at this length (m): a reference
    /// waiting far ahead pulls with at most `k_p` times it, so a released robot
    /// catches up without overshooting the circle (0: no saturation).
    #[serde(default = "default_max_error")]
    pub max_error_m: f64,
    /// Speed below which the robot counts as stalled, m/s.
    #[serde(default = "default_stuck_speed")]
    pub stuck_speed_mps: f64,
    /// How long it must stay below that speed to be stuck, s.
    #[serde(default = "default_stuck_secs")]
    pub stuck_secs: f64,
    /// Window of the net-progress criterion, s: the robot also counts as stalled while
    /// its arc length along the circle (in the reference's direction) over the last
    /// window is below [`Self::stuck_progress_m`], so a craft hovering beside an
    /// obstacle with a speed that jitters above the threshold is caught (0: off).
    #[serde(default = "default_stuck_window")]
    pub stuck_window_secs: f64,
    /// Net progress below which the window counts as stalled, m (2 s × 0.05 m/s by
    /// default: the speed threshold's, averaged).
    #[serde(default = "default_stuck_progress")]
    pub stuck_progress_m: f64,
}

fn default_max_lead() -> f64 {
    0.8
}
fn default_max_error() -> f64 {
    0.3
}
fn default_stuck_speed() -> f64 {
    0.05
}
fn default_stuck_secs() -> f64 {
    1.0
}
fn default_stuck_window() -> f64 {
    2.0
}
fn default_stuck_progress() -> f64 {
    0.1
}

impl Default for PathFollowingSpec {
    fn default() -> Self {
        Self {
            max_lead_rad: default_max_lead(),
            max_error_m: default_max_error(),
            stuck_speed_mps: default_stuck_speed(),
            stuck_secs: default_stuck_secs(),
            stuck_window_secs: default_stuck_window(),
            stuck_progress_m: default_stuck_progress(),
        }
    }
}

/// `angle` moved by a multiple of 2π to lie within π of `near`.
pub fn unwrap_near(angle: f64, near: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    angle + tau * ((near - angle) / tau).round()
}

/// The quadcopter's nominal as a path follower: a progress variable `φ_r` (the
/// reference point's angle on the circle) advances at
/// `φ̇_r = ω (1 − (φ_r − φ)/Δ)` — the reference's rate `ω` while it is at the robot's
/// projection `φ`, slowing to a stop `Δ` ahead of it (Δ = `max_lead_rad`) — and the
/// cascaded tracker follows the point `φ_r` with the consistent velocity
/// `R φ̇_r e⊥(φ_r)` and acceleration `−R φ̇_r² e(φ_r)`. While the robot tracks, `φ_r`
/// stays on it (no chord is cut); while a filter holds it back, the reference waits
/// `Δ` ahead (beyond the obstacle, for Δ larger than the obstacle's angular width)
/// instead of running off with the clock, so the robot goes around and returns to the
/// circle where it is. `φ` is unwrapped, so it counts laps.
#[derive(Debug, Clone, PartialEq)]
pub struct CircleFollower {
    /// The cascaded tracker (its reference gives the circle, speed and direction).
    pub tracker: QuadcopterTracker,
    /// Largest lead Δ of the progress variable over the projection (rad).
    pub max_lead_rad: f64,
    /// Control period (s): the progress variable's integration step.
    pub dt_secs: f64,
    /// Saturation of the position error (m; 0: none).
    pub max_error_m: f64,
    progress: f64,
    reference: f64,
}

impl CircleFollower {
    /// A follower whose progress starts at the projection of the position `p`.
    pub fn new(
        tracker: QuadcopterTracker,
        max_lead_rad: f64,
        max_error_m: f64,
        dt_secs: f64,
        p: [f64; 2],
    ) -> Self {
        let c = tracker.reference.centre;
        let a = (p[1] - c[1]).atan2(p[0] - c[0]);
        Self {
            tracker,
            max_lead_rad,
            dt_secs,
            max_error_m,
            progress: a,
            reference: a,
        }
    }

    /// The robot's projection angle `φ` (rad, unwrapped).
    pub fn progress(&self) -> f64 {
        self.progress
    }

    /// The progress variable `φ_r` (rad, unwrapped).
    pub fn reference_angle(&self) -> f64 {
        self.reference
    }

    /// Nominal thrusts at state `x = (x, y, θ, ẋ, ẏ, θ̇)`; advances the progress.
    pub fn control(&mut self, x: &[f64]) -> [f64; 2] {
        let r: CircularReference = self.tracker.reference;
        let c = r.centre;
        self.progress = unwrap_near((x[1] - c[1]).atan2(x[0] - c[0]), self.progress);
        let dir = r.omega.signum();
        // Lead in the direction of travel, never behind the robot.
        let lead = ((self.reference - self.progress) * dir).max(0.0);
        let rate = if self.max_lead_rad > 0.0 {
            r.omega * (1.0 - lead / self.max_lead_rad).clamp(0.0, 1.0)
        } else {
            0.0
        };
        self.reference = self.progress + dir * lead + rate * self.dt_secs;
        let phi = self.reference;
        let (s, co) = phi.sin_cos();
        let rad = r.radius;
        let mut pos = [c[0] + rad * co, c[1] + rad * s];
        let e = [pos[0] - x[0], pos[1] - x[1]];
        let norm = e[0].hypot(e[1]);
        if self.max_error_m > 0.0 && norm > self.max_error_m {
            let k = self.max_error_m / norm;
            pos = [x[0] + k * e[0], x[1] + k * e[1]];
        }
        // Velocity and acceleration of the path at the robot's own projection, at the
        // reference speed: the nominal keeps flowing along the path even while the
        // progress variable waits, so a robot pressed against a barrier slides around
        // it instead of resting where the pull and the barrier balance.
        let (sp, cp) = self.progress.sin_cos();
        let w = r.omega;
        let vel = [-rad * w * sp, rad * w * cp];
        let acc = [-rad * w * w * cp, -rad * w * w * sp];
        self.tracker.control_to(pos, vel, acc, x)
    }
}

/// Cross-track error of `p` to the circle: `|‖p − c‖ − R|`.
pub fn cross_track(reference: &CircularReference, p: [f64; 2]) -> f64 {
    ((p[0] - reference.centre[0]).hypot(p[1] - reference.centre[1]) - reference.radius).abs()
}

/// RMSE over one lap of the cross-track error of the path that follows the circle and
/// goes around each disc `(centre, radius)` along its boundary on the circle's inside
/// (the path that just clears each barrier): for the ray at angle φ from the circle's
/// centre, the point where it enters the first disc it meets before the circle, else
/// the circle. Uniform in φ over 20 000 rays.
pub fn clearing_path_rmse(reference: &CircularReference, discs: &[([f64; 2], f64)]) -> f64 {
    let n = 20_000;
    let c = reference.centre;
    let big_r = reference.radius;
    let mut sq = 0.0;
    for i in 0..n {
        let phi = std::f64::consts::TAU * i as f64 / n as f64;
        let dir = [phi.cos(), phi.sin()];
        let mut r_path = big_r;
        for &(o, rho) in discs {
            let d = [o[0] - c[0], o[1] - c[1]];
            let along = d[0] * dir[0] + d[1] * dir[1];
            let perp2 = d[0] * d[0] + d[1] * d[1] - along * along;
            if perp2 < rho * rho && along > 0.0 {
                let r_in = along - (rho * rho - perp2).sqrt();
                let r_out = along + (rho * rho - perp2).sqrt();
                // The ray's circle point lies in the disc: go around it on the inside.
                if r_in < big_r && big_r < r_out {
                    r_path = r_path.min(r_in.max(0.0));
                }
            }
        }
        sq += (big_r - r_path).powi(2);
    }
    (sq / n as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clearing_path_of_the_default_quadcopter_is_about_a_quarter_metre() {
        let r = CircularReference {
            centre: [0.0, 2.0],
            radius: 1.5,
            omega: 0.5,
            phase: 0.0,
        };
        let discs: Vec<([f64; 2], f64)> =
            [[1.13, 3.13], [-1.13, 3.13], [-1.13, 0.87], [1.13, 0.87]]
                .iter()
                .map(|&c| (c, 0.5))
                .collect();
        let v = clearing_path_rmse(&r, &discs);
        assert!((0.2..0.32).contains(&v), "{v}");
        assert_eq!(clearing_path_rmse(&r, &[]), 0.0);
    }

    #[test]
    fn unwrap_counts_turns() {
        let mut a = 0.0;
        for k in 0..100 {
            let raw = (0.1 * k as f64).sin().atan2((0.1 * k as f64).cos());
            a = unwrap_near(raw, a);
        }
        assert!((a - 9.9).abs() < 1e-9);
    }
}
