//! The analytic models' parameters read from a loaded MuJoCo model (masses,
//! inertias, arms, servo gains), checked against what each analytic model assumes.

use super::*;
use crate::geometry::{inertia_about, quat_to_mat, GeomType, GEOMETRY_TOL};

/// Velocity-servo lag time constants of the unicycle's actuators: a step in the
/// commanded velocity is followed as `1 − e^{−t/τ}` (without force saturation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoLag {
    /// `τ = m / kv` of `vx` and `vy` (s).
    pub translation_secs: f64,
    /// `τ = I_zz / kv` of `omega` (s).
    pub yaw_secs: f64,
}

impl SharedModel {
    /// Radius of the robot in the plane: the largest horizontal bounding radius of
    /// its colliding geoms (cylinder/sphere/capsule: the radius; box: its half
    /// diagonal; geoms are assumed centred on the body). Barriers inflate obstacles by it, so a
    /// point-robot barrier `h ≤ 0` means no physical contact.
    ///
    /// The diff-drive's geoms sit on several bodies (wheels, caster): for it the radius
    /// is the largest `‖offset_xy‖ + bounding-sphere radius` over its colliding geoms,
    /// offsets from the chassis origin (conservative by at most the bounding sphere's
    /// excess over the planar extent).
    pub fn robot_radius_m(&self) -> f64 {
        if self.kind() == Robot::DiffDrive {
            let m = &self.inner.model;
            let root = self.inner.index.robot_body;
            return self
                .geoms()
                .iter()
                .filter(|g| g.is_robot && g.collides)
                .map(|g| {
                    let mut p = m.geom_pos()[g.id];
                    let mut b = m.geom_bodyid()[g.id] as usize;
                    while b != root && b != 0 {
                        let r = quat_to_mat(m.body_quat()[b]);
                        let o = m.body_pos()[b];
                        p = [0, 1, 2].map(|i| o[i] + (0..3).map(|k| r[i][k] * p[k]).sum::<f64>());
                        b = m.body_parentid()[b] as usize;
                    }
                    p[0].hypot(p[1]) + m.geom_rbound()[g.id]
                })
                .fold(0.0, f64::max);
        }
        self.geoms()
            .iter()
            .filter(|g| g.is_robot && g.collides)
            .map(|g| match g.shape {
                GeomType::Box => g.size.iter().map(|v| v * v).sum::<f64>().sqrt(),
                _ => g.size[0],
            })
            .fold(0.0, f64::max)
    }

    /// Unicycle input bounds read from the actuators' `ctrlrange` (`vx`, `vy`, `omega`).
    ///
    /// # Errors
    /// [`SimError::WrongKind`] for a quadcopter model; [`SimError::Params`] for empty ranges.
    pub fn unicycle_params(&self) -> Result<UnicycleParams, SimError> {
        if self.kind() != Robot::Unicycle {
            return Err(self.wrong_kind(Robot::Unicycle));
        }
        let l = &self.inner.index;
        Ok(UnicycleParams::new(
            [l.ctrl_lo[0], l.ctrl_lo[1], l.ctrl_lo[2]],
            [l.ctrl_hi[0], l.ctrl_hi[1], l.ctrl_hi[2]],
        )?)
    }

    /// Lag time constants of the unicycle's velocity servos, `τ = m/kv` and `I_zz/kv`,
    /// from the robot body's mass and inertia about the hinge and the actuators' `kv`.
    ///
    /// # Errors
    /// [`SimError::WrongKind`] for a quadcopter; [`SimError::Invalid`] if an actuator is
    /// not a velocity servo (`gainprm[0] = kv > 0`, `biasprm = (0, 0, −kv)`).
    pub fn unicycle_servo_lag(&self) -> Result<ServoLag, SimError> {
        if self.kind() != Robot::Unicycle {
            return Err(self.wrong_kind(Robot::Unicycle));
        }
        let m = &self.inner.model;
        let l = &self.inner.index;
        let mut kv = [0.0; 3];
        for (i, &a) in l.actuators.iter().enumerate() {
            let gain = m.actuator_gainprm()[a][0];
            let bias = m.actuator_biasprm()[a];
            if !(gain > 0.0 && bias[0] == 0.0 && bias[1] == 0.0 && bias[2] == -gain) {
                return Err(self.invalid(
                    "actuator",
                    Robot::Unicycle.actuators()[i],
                    "is not a velocity servo (expected <velocity kv=...>)".to_string(),
                ));
            }
            kv[i] = gain;
        }
        let mass = m.body_mass()[l.robot_body];
        let izz = inertia_about(m, l.robot_body, [0.0, 0.0, 1.0]);
        Ok(ServoLag {
            translation_secs: mass / kv[0].min(kv[1]),
            yaw_secs: izz / kv[2],
        })
    }

    /// Quadcopter parameters read from the model (for a model altered by a mismatch, the
    /// nominal model's: the controller keeps them): `m` = robot body mass, `J` = its inertia
    /// about the hinge axis, `L` = the rotor sites' distance from the centre of mass along
    /// body x, `g` = −gravity z, `T_max` = upper `ctrlrange` of the thrust actuators.
    ///
    /// # Errors
    /// [`SimError::WrongKind`] for a unicycle model; [`SimError::Invalid`] when the model
    /// departs from eq. Quadkinematics: child bodies, centre of mass off the hinge, rotor
    /// sites not at body `x = ∓L` (`rotor_r` must be at `−L`) or rotated, thrust not along
    /// body z with unit gain, `ctrlrange` not `[0, T_max]` equal for both rotors, gravity
    /// not along −z, joint damping/armature/friction/stiffness; [`SimError::Params`] if a
    /// value is not physical.
    pub fn quadcopter_params(&self) -> Result<QuadcopterParams, SimError> {
        if self.kind() != Robot::PlanarQuadcopter {
            return Err(self.wrong_kind(Robot::PlanarQuadcopter));
        }
        if let Some(p) = self.inner.nominal_quad {
            return Ok(p);
        }
        let m = &self.inner.model;
        let l = &self.inner.index;
        let b = l.robot_body;
        let body_name = m
            .id_to_name(MjtObjBase::mjOBJ_BODY, b)
            .unwrap_or("<robot>")
            .to_string();
        let mass = m.body_mass()[b];
        if (m.body_subtreemass()[b] - mass).abs() > GEOMETRY_TOL * mass.max(1.0) {
            return Err(self.invalid("body", &body_name, "must not have child bodies".into()));
        }
        let ipos = m.body_ipos()[b];
        if ipos.iter().any(|c| c.abs() > GEOMETRY_TOL) {
            return Err(self.invalid(
                "body",
                &body_name,
                format!("centre of mass {ipos:?} must be at the body origin (the hinge)"),
            ));
        }
        let inertia = inertia_about(m, b, [0.0, 1.0, 0.0]);
        let arm = self.quad_rotor_arm(b, &body_name)?;
        self.check_quad_thrusters()?;
        self.check_quad_joints()?;
        let gravity = m.opt().gravity;
        if gravity[0] != 0.0 || gravity[1] != 0.0 {
            return Err(self.invalid("option", "gravity", format!("{gravity:?} must be along -z")));
        }
        Ok(QuadcopterParams::new(
            mass,
            inertia,
            arm,
            -gravity[2],
            l.ctrl_hi[0],
        )?)
    }

    /// The quadcopter's arm `L` from its rotor sites on body `b` (`body_name`):
    /// positions along body x, no rotation (gear acts in the site frame).
    fn quad_rotor_arm(&self, b: usize, body_name: &str) -> Result<f64, SimError> {
        let m = &self.inner.model;
        let mut site_x = [0.0; 2];
        for (i, name) in ["rotor_r", "rotor_l"].into_iter().enumerate() {
            let s = m
                .name_to_id(MjtObjBase::mjOBJ_SITE, name)
                .ok_or_else(|| self.missing("site", name))?;
            if m.site_bodyid()[s] as usize != b {
                return Err(self.invalid("site", name, format!("must be on body `{body_name}`")));
            }
            let q = m.site_quat()[s];
            if (q[0].abs() - 1.0).abs() > GEOMETRY_TOL {
                return Err(self.invalid(
                    "site",
                    name,
                    format!("must not be rotated (quat {q:?})"),
                ));
            }
            site_x[i] = m.site_pos()[s][0];
        }
        let arm = site_x[1];
        if !(arm > 0.0 && (site_x[0] + arm).abs() <= GEOMETRY_TOL) {
            return Err(self.invalid(
                "site",
                "rotor_r",
                format!(
                    "must be at body x = -L and rotor_l at x = +L (found x_r = {}, x_l = {}): a thrust along body z at x = p gives the torque -p·T about +y",
                    site_x[0], site_x[1]
                ),
            ));
        }
        Ok(arm)
    }

    /// The quadcopter's thrust actuators: gear along site z, unit gain, no bias,
    /// ctrlrange `[0, T_max]` equal for both.
    fn check_quad_thrusters(&self) -> Result<(), SimError> {
        let m = &self.inner.model;
        let l = &self.inner.index;
        for (i, &a) in l.actuators.iter().enumerate() {
            let name = Robot::PlanarQuadcopter.actuators()[i];
            let gear = m.actuator_gear()[a];
            if gear != [0.0, 0.0, 1.0, 0.0, 0.0, 0.0] {
                return Err(self.invalid(
                    "actuator",
                    name,
                    format!("gear {gear:?} must be 0 0 1 0 0 0"),
                ));
            }
            let gain = m.actuator_gainprm()[a][0];
            let bias = m.actuator_biasprm()[a];
            if gain != 1.0 || bias[..3].iter().any(|&v| v != 0.0) {
                return Err(self.invalid(
                    "actuator",
                    name,
                    "must be a motor (gain 1, no bias)".into(),
                ));
            }
            if l.ctrl_lo[i] != 0.0 {
                return Err(self.invalid(
                    "actuator",
                    name,
                    format!("ctrlrange must start at 0 (found {})", l.ctrl_lo[i]),
                ));
            }
        }
        if l.ctrl_hi[0] != l.ctrl_hi[1] {
            return Err(self.invalid(
                "actuator",
                "thrust_l",
                format!(
                    "ctrlrange upper bound {} differs from thrust_r's {}",
                    l.ctrl_hi[1], l.ctrl_hi[0]
                ),
            ));
        }
        Ok(())
    }

    /// The quadcopter's joints have no damping, armature or friction loss.
    fn check_quad_joints(&self) -> Result<(), SimError> {
        let m = &self.inner.model;
        let l = &self.inner.index;
        for (i, &d) in l.dof_adr.iter().enumerate() {
            let effects = [
                ("damping", m.dof_damping()[d]),
                ("armature", m.dof_armature()[d]),
                ("frictionloss", m.dof_frictionloss()[d]),
            ];
            let jnt = Robot::PlanarQuadcopter.joints()[i];
            for (what, v) in effects {
                if v != 0.0 {
                    return Err(self.invalid(
                        "joint",
                        jnt,
                        format!("{what} = {v} is not in the analytic model"),
                    ));
                }
            }
        }
        Ok(())
    }

    /// The analytic model of this robot with parameters read from the MJCF.
    ///
    /// # Errors
    /// As [`SharedModel::unicycle_params`] / [`SharedModel::quadcopter_params`].
    pub fn analytic_model(&self) -> Result<RobotModel, SimError> {
        Ok(match self.kind() {
            Robot::Unicycle => RobotModel::Unicycle(Unicycle::new(self.unicycle_params()?)),
            Robot::PlanarQuadcopter => {
                RobotModel::PlanarQuadcopter(PlanarQuadcopter::new(self.quadcopter_params()?))
            }
            Robot::DiffDrive => RobotModel::DiffDrive(DiffDrive::new(self.diffdrive_params()?)),
            // Derived from MuJoCo instead: `crate::mjcf::MjcfModel`.
            Robot::Mjcf => return Err(self.wrong_kind(Robot::Unicycle)),
        })
    }

    /// Differential-drive parameters read from the model: wheel radius `r` (size of geom
    /// `wheel_l`), track `b` (distance between the wheel bodies), and the custom numerics
    /// `lookahead_m`, `v_max_mps`, `omega_max_radps` (checked at load: the input box maps
    /// into the wheels' `ctrlrange`).
    ///
    /// # Errors
    /// [`SimError::WrongKind`] for another robot kind.
    pub fn diffdrive_params(&self) -> Result<DiffDriveParams, SimError> {
        match &self.inner.index.diffdrive {
            Some(d) => Ok(d.params),
            None => Err(self.wrong_kind(Robot::DiffDrive)),
        }
    }
}
