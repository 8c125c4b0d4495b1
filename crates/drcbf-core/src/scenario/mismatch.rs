//! The `[mismatch]` table: how the simulated robot differs from the controller's model.
//!
//! Every knob is a physical effect in MuJoCo (or in what the controller reads), never a
//! change to the controller's model, which keeps the nominal parameters of the MJCF.

use serde::{Deserialize, Serialize};

fn one() -> f64 {
    1.0
}

/// Physics that departs from the controller's model (all default to none).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mismatch {
    /// Robot masses (every body of the robot) × this factor.
    #[serde(default = "one")]
    pub mass_scale: f64,
    /// Robot rotational inertias × this factor.
    #[serde(default = "one")]
    pub inertia_scale: f64,
    /// Velocity-servo gains `kv` (unicycle servos, diff-drive wheels) × this factor:
    /// below 1 the servos lag more (`τ = m/kv`).
    #[serde(default = "one")]
    pub servo_gain_scale: f64,
    /// Quadcopter rotor spin-up: each thrust follows its command through the
    /// first-order filter `τ Ṫ = u − T` (MuJoCo `dyntype="filterexact"`), seconds;
    /// 0 = instant (the model).
    #[serde(default)]
    pub rotor_time_constant_secs: f64,
    /// Diff-drive wheels' sliding friction with the floor (the model's MJCF: 1.0);
    /// low values make the wheels slip.
    #[serde(default)]
    pub wheel_friction: Option<f64>,
    /// Linear drag `F = −c v` on the robot's translation (MuJoCo joint damping of the
    /// translational degrees of freedom), N s/m.
    #[serde(default)]
    pub linear_drag_nspm: f64,
    /// The control reaches the actuators this many control steps late (0 = the model).
    #[serde(default)]
    pub control_delay_steps: u32,
    /// The controller reads the state with additive Gaussian noise of these standard
    /// deviations, one per state component (empty = exact state). Metrics and
    /// collisions use the true state.
    #[serde(default)]
    pub state_noise_std: Vec<f64>,
}

impl Default for Mismatch {
    fn default() -> Self {
        Self {
            mass_scale: 1.0,
            inertia_scale: 1.0,
            servo_gain_scale: 1.0,
            rotor_time_constant_secs: 0.0,
            wheel_friction: None,
            linear_drag_nspm: 0.0,
            control_delay_steps: 0,
            state_noise_std: Vec::new(),
        }
    }
}

impl Mismatch {
    /// No knob is set: the physics is the model's.
    pub fn is_none(&self) -> bool {
        *self == Self::default()
    }

    /// Whether any knob changes the MuJoCo model itself (not delay or sensing).
    pub fn changes_model(&self) -> bool {
        self.mass_scale != 1.0
            || self.inertia_scale != 1.0
            || self.servo_gain_scale != 1.0
            || self.rotor_time_constant_secs != 0.0
            || self.wheel_friction.is_some()
            || self.linear_drag_nspm != 0.0
    }

    /// The first knob outside the range its key declares: `(key, value, reason)`;
    /// `state_dim` is the length `state_noise_std` must have when not empty.
    pub fn check(&self, state_dim: usize) -> Result<(), (&'static str, String, String)> {
        use super::keys::{self as k, Key};
        let check = |key: &Key, v: f64| {
            key.rule
                .check(v)
                .map_err(|reason| (key.key, format!("{v}"), reason))
        };
        check(&k::MISMATCH_MASS_SCALE, self.mass_scale)?;
        check(&k::MISMATCH_INERTIA_SCALE, self.inertia_scale)?;
        check(&k::MISMATCH_SERVO_GAIN_SCALE, self.servo_gain_scale)?;
        check(
            &k::MISMATCH_ROTOR_TIME_CONSTANT_SECS,
            self.rotor_time_constant_secs,
        )?;
        if let Some(mu) = self.wheel_friction {
            check(&k::MISMATCH_WHEEL_FRICTION, mu)?;
        }
        check(&k::MISMATCH_LINEAR_DRAG_NSPM, self.linear_drag_nspm)?;
        check(
            &k::MISMATCH_CONTROL_DELAY_STEPS,
            f64::from(self.control_delay_steps),
        )?;
        if !self.state_noise_std.is_empty() {
            if self.state_noise_std.len() != state_dim {
                return Err((
                    k::MISMATCH_STATE_NOISE_STD.key,
                    format!("{:?}", self.state_noise_std),
                    format!("needs {state_dim} entries (one per state component) or none"),
                ));
            }
            for &s in &self.state_noise_std {
                check(&k::MISMATCH_STATE_NOISE_STD, s)?;
            }
        }
        Ok(())
    }
}
