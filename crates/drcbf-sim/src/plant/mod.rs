//! One rollout's MuJoCo data: reset, state, controls, stepping, contacts, disturbances.

mod realised;

use std::sync::Arc;

use mujoco_rs::prelude::{MjData, MjModel, MjtWarning};
use nalgebra::DVector;

use super::realise::RealisedState;
use super::SimError;
use crate::geometry::GeomInfo;
use crate::model::{Robot, SharedModel};

/// What [`Plant::set_control`] applied.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ControlReport {
    /// The controls written to `ctrl`, after clamping to `ctrlrange`.
    pub applied: Vec<f64>,
    /// Per input: was the request outside `ctrlrange`?
    pub clamped: Vec<bool>,
    /// Any input clamped.
    pub saturated: bool,
}

/// A contact between the robot and an obstacle.
#[derive(Debug, Clone, PartialEq)]
pub struct ObstacleContact {
    /// Obstacle index into [`SharedModel::obstacles`].
    pub obstacle: usize,
    /// Obstacle geom name.
    pub obstacle_name: String,
    /// Robot geom id in contact.
    pub robot_geom: usize,
    /// Penetration depth `max(0, −dist)` (m); for a step report, the deepest over the steps.
    pub penetration_m: f64,
    /// World position of the (deepest) contact point.
    pub position: [f64; 3],
    /// Simulation time at which it was (deepest) detected (s).
    pub time_secs: f64,
}

/// What happened during [`Plant::step`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StepReport {
    /// Simulation time after the steps (s).
    pub time_secs: f64,
    /// Robot–obstacle contacts seen in any substep, one per obstacle (deepest kept).
    pub contacts: Vec<ObstacleContact>,
}

impl StepReport {
    /// Whether the robot touched any obstacle.
    pub fn collided(&self) -> bool {
        !self.contacts.is_empty()
    }
}

/// A geom's static description and current world pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeomView<'a> {
    /// Static description (name, shape, size at load time, colour).
    pub info: &'a GeomInfo,
    /// Current size parameters (MuJoCo's `geom_size` of the model this plant steps):
    /// equal to `info.size` except for realised twins resized by
    /// [`Plant::set_realised_obstacle`].
    pub size: [f64; 3],
    /// World position of the geom frame (m).
    pub pos: [f64; 3],
    /// World orientation, row-major 3×3 (MuJoCo's `geom_xmat`).
    pub mat: [f64; 9],
}

const DIVERGENCE_WARNINGS: [(MjtWarning, &str); 3] = [
    (MjtWarning::mjWARN_BADQPOS, "bad qpos"),
    (MjtWarning::mjWARN_BADQVEL, "bad qvel"),
    (MjtWarning::mjWARN_BADQACC, "bad qacc"),
];

/// One MuJoCo rollout of a [`SharedModel`] (owns one `MjData`; `Send`).
#[derive(Debug)]
pub struct Plant {
    pub(super) shared: SharedModel,
    /// Holds the shared `Arc<MjModel>`, or this plant's own copy once realised obstacles
    /// are enabled (see [`Plant::enable_realised_obstacles`]).
    pub(super) data: MjData<Arc<MjModel>>,
    warning_counts: [i32; 3],
    /// Per-step realised obstacle geometry; `None` (the default) costs nothing.
    pub(super) realised: Option<RealisedState>,
    /// The diff-drive's unwrapped yaw (rad), tracked every substep so the heading the
    /// controller reads is continuous across ±π (unused by the other kinds).
    yaw: f64,
    /// Control delay in control steps (see [`Plant::set_control_delay`]).
    delay: usize,
    /// Requests not yet applied, oldest first (`delay` of them once started).
    pending: std::collections::VecDeque<Vec<f64>>,
    /// The delayed request being applied this call (a buffer cycled through
    /// `pending`, so a delayed control allocates nothing after the first call).
    delayed: Vec<f64>,
}

impl Plant {
    /// Loads `path` (see [`SharedModel::from_path`]) and spawns one plant.
    ///
    /// # Errors
    /// As [`SharedModel::from_path`] and [`SharedModel::spawn`].
    pub fn from_path(path: impl AsRef<std::path::Path>) -> Result<Self, SimError> {
        SharedModel::from_path(path)?.spawn()
    }

    pub(crate) fn new(shared: SharedModel) -> Result<Self, SimError> {
        let mut data =
            MjData::try_new(Arc::clone(shared.model())).map_err(|_| SimError::Allocation {
                source_name: shared.source_name().to_string(),
            })?;
        data.forward();
        let mut plant = Self {
            shared,
            data,
            warning_counts: [0; 3],
            realised: None,
            yaw: 0.0,
            delay: 0,
            pending: std::collections::VecDeque::new(),
            delayed: Vec::new(),
        };
        plant.warning_counts = plant.read_warning_counts();
        Ok(plant)
    }

    /// The shared model.
    pub fn shared(&self) -> &SharedModel {
        &self.shared
    }

    /// Robot kind.
    pub fn kind(&self) -> Robot {
        self.shared.kind()
    }

    /// Escape hatch: the MuJoCo data. Its model is the shared one, or this plant's own
    /// copy (with the twins' current geometry) once realised obstacles are enabled.
    pub fn data(&self) -> &MjData<Arc<MjModel>> {
        &self.data
    }

    /// Simulation time (s).
    pub fn time_secs(&self) -> f64 {
        self.data.time()
    }

    /// Resets MuJoCo's data (time 0, zero controls and external forces) and sets the
    /// robot to the controller state `state`: `(x, y, θ)` for the unicycle (at rest),
    /// `(x, y, θ, ẋ, ẏ, θ̇)` for the quadcopter. With realised obstacles enabled, the
    /// twins go back to their nominal geometry (the plant keeps its model copy).
    ///
    /// # Errors
    /// [`SimError::Length`] or [`SimError::NonFinite`] for a bad `state`.
    pub fn reset(&mut self, state: &[f64]) -> Result<(), SimError> {
        let n = self.shared.state_dim();
        if state.len() != n {
            return Err(SimError::Length {
                what: "state",
                expected: n,
                got: state.len(),
            });
        }
        if let Some(index) = state.iter().position(|v| !v.is_finite()) {
            return Err(SimError::NonFinite {
                what: "state",
                index,
                time_secs: self.data.time(),
            });
        }
        self.data.reset();
        self.pending.clear();
        let layout = self.shared.index();
        if let Some(d) = &layout.diffdrive {
            // Controller state = look-ahead state; MuJoCo's is the chassis' free joint.
            let [x, y, th] = d.params.chassis_of([state[0], state[1], state[2]]);
            let q = &mut self.data.qpos_mut()[d.qpos..d.qpos + 7];
            q[0] = x;
            q[1] = y;
            // q[2] keeps the model's initial height (wheels on the floor).
            let (s, c) = (0.5 * th).sin_cos();
            q[3..7].copy_from_slice(&[c, 0.0, 0.0, s]);
            self.yaw = th;
            self.data.forward();
            if self.realised.is_some() {
                self.restore_realised_nominal()?;
            }
            self.warning_counts = self.read_warning_counts();
            return Ok(());
        }
        let nj = layout.qpos_adr.len();
        // (x, y, θ) robots start at rest; the others' state carries velocities (an
        // MJCF robot's is (qpos, qvel), which differ in length with ball or free joints).
        let with_velocity = state.len() == nj + layout.dof_adr.len();
        for (&a, &v) in layout.qpos_adr.iter().zip(state) {
            self.data.qpos_mut()[a] = v;
        }
        for (i, &d) in layout.dof_adr.iter().enumerate() {
            self.data.qvel_mut()[d] = if with_velocity { state[nj + i] } else { 0.0 };
        }
        self.data.forward();
        if self.realised.is_some() {
            // After `forward`: the twins' static body poses are needed (reset zeroes them).
            self.restore_realised_nominal()?;
        }
        self.warning_counts = self.read_warning_counts();
        Ok(())
    }

    /// The controller's state read from `qpos` / `qvel` (see [`Plant::reset`]).
    pub fn state(&self) -> DVector<f64> {
        let mut x = DVector::zeros(self.shared.state_dim());
        self.state_into(x.as_mut_slice());
        x
    }

    /// Writes the controller's state into `out` (length [`Robot::state_dim`]; extra
    /// entries are left alone, missing ones skipped).
    pub fn state_into(&self, out: &mut [f64]) {
        let layout = self.shared.index();
        if let Some(d) = &layout.diffdrive {
            let la = d.params.lookahead_of(self.chassis_pose_of(d));
            for (o, v) in out.iter_mut().zip(la) {
                *o = v;
            }
            return;
        }
        let qpos = self.data.qpos();
        let qvel = self.data.qvel();
        let nj = layout.qpos_adr.len();
        for (i, o) in out.iter_mut().take(nj).enumerate() {
            *o = qpos[layout.qpos_adr[i]];
        }
        if matches!(self.kind(), Robot::PlanarQuadcopter | Robot::Mjcf) {
            let nv = layout.dof_adr.len();
            for (i, o) in out.iter_mut().skip(nj).take(nv).enumerate() {
                *o = qvel[layout.dof_adr[i]];
            }
        }
    }

    /// Generalised velocities `(ẋ, ẏ, θ̇)` of the robot's joints (world-frame rates; for
    /// the quadcopter, `ẏ` is the world-z rate).
    pub fn joint_velocity(&self) -> [f64; 3] {
        let layout = self.shared.index();
        let qvel = self.data.qvel();
        if let Some(d) = &layout.diffdrive {
            // Free joint: linear velocity in world axes, angular in the body frame.
            let w = &qvel[d.dof + 3..d.dof + 6];
            let r = self.data.xmat()[d.body];
            return [
                qvel[d.dof],
                qvel[d.dof + 1],
                r[6] * w[0] + r[7] * w[1] + r[8] * w[2],
            ];
        }
        if self.kind() == Robot::Mjcf {
            // Joint rates of an arbitrary robot are no planar velocity; the planar
            // speed only feeds path following, which an MJCF robot has not.
            return [0.0; 3];
        }
        [0, 1, 2].map(|i| qvel[layout.dof_adr[i]])
    }

    /// Writes `u` (input order of [`Robot::actuators`]) to `ctrl`, clamped to each
    /// actuator's `ctrlrange`, and reports what was clamped. Controls persist until the
    /// next call.
    ///
    /// # Errors
    /// [`SimError::Length`] for a wrong length, [`SimError::NonFinite`] for NaN or ±∞
    /// (nothing is written then).
    pub fn set_control(&mut self, u: &[f64]) -> Result<ControlReport, SimError> {
        let mut report = ControlReport::default();
        self.set_control_into(u, &mut report)?;
        Ok(report)
    }

    /// [`set_control`](Self::set_control) into `report`, reusing its vectors: no
    /// allocation after the first call (the episode loop's path).
    ///
    /// # Errors
    /// As [`set_control`](Self::set_control); `report` is unspecified on error.
    pub fn set_control_into(
        &mut self,
        u: &[f64],
        report: &mut ControlReport,
    ) -> Result<(), SimError> {
        let layout = self.shared.index();
        let n = layout.actuators.len();
        if u.len() != n {
            return Err(SimError::Length {
                what: "control",
                expected: n,
                got: u.len(),
            });
        }
        if let Some(index) = u.iter().position(|v| !v.is_finite()) {
            return Err(SimError::NonFinite {
                what: "control",
                index,
                time_secs: self.data.time(),
            });
        }
        // Control delay: the request joins the queue and the one `delay` calls old is
        // applied; the first request fills the queue, as if it had been commanded
        // before the episode started. The applied request's buffer takes the new
        // request's place at the back, so the queue's buffers are reused.
        if self.delay == 0 {
            self.write_control(u, report);
            return Ok(());
        }
        if self.pending.is_empty() {
            self.pending
                .extend(std::iter::repeat_n(u.to_vec(), self.delay));
        }
        let mut delayed = std::mem::take(&mut self.delayed);
        if let Some(front) = self.pending.pop_front() {
            let mut back = std::mem::replace(&mut delayed, front);
            back.clear();
            back.extend_from_slice(u);
            self.pending.push_back(back);
        }
        self.write_control(&delayed, report);
        self.delayed = delayed;
        Ok(())
    }

    /// Writes the (checked) request `u` to `ctrl`, clamped, into `report`.
    fn write_control(&mut self, u: &[f64], report: &mut ControlReport) {
        let layout = self.shared.index();
        let applied = &mut report.applied;
        let clamped = &mut report.clamped;
        applied.clear();
        clamped.clear();
        if let Some(d) = &layout.diffdrive {
            // u = (v, v_⊥ = ℓω), clamped to the controller's box, written as wheel speeds
            // (the box maps into the wheels' ctrlrange, checked at load).
            let hi = [
                d.params.v_max_mps(),
                d.params.lookahead_m() * d.params.omega_max_radps(),
            ];
            for i in 0..2 {
                let v = u[i].clamp(-hi[i], hi[i]);
                applied.push(v);
                clamped.push(v != u[i]);
            }
            let [v, w] = d.params.body_of_input([applied[0], applied[1]]);
            let wheels = d.params.wheel_speeds(v, w);
            for (i, &a) in layout.actuators.iter().enumerate() {
                self.data.ctrl_mut()[a] = wheels[i].clamp(layout.ctrl_lo[i], layout.ctrl_hi[i]);
            }
        } else {
            for (i, &a) in layout.actuators.iter().enumerate() {
                let v = u[i].clamp(layout.ctrl_lo[i], layout.ctrl_hi[i]);
                self.data.ctrl_mut()[a] = v;
                applied.push(v);
                clamped.push(v != u[i]);
            }
        }
        report.saturated = clamped.iter().any(|&c| c);
    }

    /// Runs `substeps` MuJoCo steps (each of the model timestep) with the current
    /// controls and external wrench, collecting robot–obstacle contacts.
    ///
    /// Contacts come from each step's collision detection, i.e. the state at the start
    /// of that step.
    ///
    /// # Errors
    /// [`SimError::NonFinite`] if the simulated state becomes non-finite and
    /// [`SimError::Unstable`] if MuJoCo flags bad qpos/qvel/qacc (MuJoCo then resets its
    /// data, so the plant must be [`reset`](Self::reset) before further use).
    pub fn step(&mut self, substeps: usize) -> Result<StepReport, SimError> {
        let mut report = StepReport::default();
        for _ in 0..substeps {
            let before = self.data.time();
            self.data.step();
            if self.shared.index().contact_blind.is_some() {
                self.collect_penetrations(&mut report.contacts);
            } else {
                self.collect_contacts(&mut report.contacts);
            }
            self.check_health(before)?;
            if let Some(d) = &self.shared.index().diffdrive {
                // A substep turns far less than π, so unwrapping near the last yaw is exact.
                let q = &self.data.qpos()[d.qpos + 3..d.qpos + 7];
                self.yaw = super::diffdrive::unwrap_near(
                    super::diffdrive::yaw_of([q[0], q[1], q[2], q[3]]),
                    self.yaw,
                );
            }
        }
        report.time_secs = self.data.time();
        Ok(report)
    }

    /// Delays every control by `steps` calls of [`set_control`](Self::set_control)
    /// (0: none, the default): the actuators receive the request of `steps` control
    /// periods ago — a transport delay the controller's model does not have. Clears
    /// the queue; [`reset`](Self::reset) clears it too and keeps the delay.
    pub fn set_control_delay(&mut self, steps: usize) {
        self.delay = steps;
        self.pending.clear();
    }

    /// [`set_control`](Self::set_control) then [`step`](Self::step).
    ///
    /// # Errors
    /// As the two calls.
    pub fn advance(
        &mut self,
        u: &[f64],
        substeps: usize,
    ) -> Result<(ControlReport, StepReport), SimError> {
        let c = self.set_control(u)?;
        let s = self.step(substeps)?;
        Ok((c, s))
    }

    /// [`advance`](Self::advance) with the control report written into `ctrl`
    /// (no allocation for it after the first call).
    ///
    /// # Errors
    /// As [`set_control`](Self::set_control) and [`step`](Self::step).
    pub fn advance_into(
        &mut self,
        u: &[f64],
        substeps: usize,
        ctrl: &mut ControlReport,
    ) -> Result<StepReport, SimError> {
        self.set_control_into(u, ctrl)?;
        self.step(substeps)
    }

    /// Robot–obstacle contacts of the last collision detection.
    pub fn contacts(&self) -> Vec<ObstacleContact> {
        let mut out = Vec::new();
        self.collect_contacts(&mut out);
        out
    }

    /// Robot–obstacle overlaps found by `mj_geomDistance` (a negative signed
    /// distance) in the kinematics of the step's start, for models whose contacts
    /// cannot see them (see [`SharedModel::contact_blind`]).
    fn collect_penetrations(&mut self, out: &mut Vec<ObstacleContact>) {
        let layout = self.shared.index();
        let t = self.data.time();
        for (obstacle, o) in layout.obstacles.iter().enumerate() {
            for &r in &layout.distance_geoms {
                let mut fromto = [0.0; 6];
                let Ok(dist) = self
                    .data
                    .try_geom_distance(r, o.geom_id, 0.0, Some(&mut fromto))
                else {
                    continue;
                };
                if dist >= 0.0 {
                    continue;
                }
                let position = [0, 1, 2].map(|i| 0.5 * (fromto[i] + fromto[i + 3]));
                let penetration_m = -dist;
                match out.iter_mut().find(|p| p.obstacle == obstacle) {
                    Some(prev) if penetration_m > prev.penetration_m => {
                        prev.penetration_m = penetration_m;
                        prev.position = position;
                        prev.robot_geom = r;
                        prev.time_secs = t;
                    }
                    Some(_) => {}
                    None => out.push(ObstacleContact {
                        obstacle,
                        obstacle_name: o.name.clone(),
                        robot_geom: r,
                        penetration_m,
                        position,
                        time_secs: t,
                    }),
                }
            }
        }
    }

    fn collect_contacts(&self, out: &mut Vec<ObstacleContact>) {
        let layout = self.shared.index();
        let t = self.data.time();
        for c in self.data.contact() {
            let (g1, g2) = (c.geom[0], c.geom[1]);
            if g1 < 0 || g2 < 0 {
                continue; // flex contacts
            }
            let (g1, g2) = (g1 as usize, g2 as usize);
            let (obstacle, robot_geom) = match (layout.geom_obstacle[g1], layout.geom_obstacle[g2])
            {
                (Some(o), None) if layout.geoms[g2].is_robot => (o, g2),
                (None, Some(o)) if layout.geoms[g1].is_robot => (o, g1),
                _ => continue,
            };
            let penetration_m = (-c.dist).max(0.0);
            if let Some(prev) = out.iter_mut().find(|p| p.obstacle == obstacle) {
                if penetration_m > prev.penetration_m {
                    prev.penetration_m = penetration_m;
                    prev.position = c.pos;
                    prev.robot_geom = robot_geom;
                    prev.time_secs = t;
                }
            } else {
                out.push(ObstacleContact {
                    obstacle,
                    obstacle_name: layout.obstacles[obstacle].name.clone(),
                    robot_geom,
                    penetration_m,
                    position: c.pos,
                    time_secs: t,
                });
            }
        }
    }

    fn read_warning_counts(&self) -> [i32; 3] {
        let w = self.data.warning();
        DIVERGENCE_WARNINGS.map(|(k, _)| w[k as usize].number)
    }

    fn check_health(&mut self, time_before: f64) -> Result<(), SimError> {
        let counts = self.read_warning_counts();
        // MuJoCo's auto-reset on divergence also clears the warning counters before
        // counting the new warning, so a repeated divergence may not raise a count: the
        // clock jumping back to 0 betrays it.
        if self.data.time() < time_before {
            self.warning_counts = counts;
            return Err(SimError::Unstable {
                warning: "auto-reset",
                time_secs: time_before,
            });
        }
        for (i, (_, label)) in DIVERGENCE_WARNINGS.iter().enumerate() {
            if counts[i] > self.warning_counts[i] {
                self.warning_counts = counts;
                return Err(SimError::Unstable {
                    warning: label,
                    time_secs: self.data.time(),
                });
            }
        }
        let layout = self.shared.index();
        // The state's coordinates in order (positions, then velocities).
        let coordinates = layout.qpos_adr.iter().map(|&a| self.data.qpos()[a]);
        let rates = layout.dof_adr.iter().map(|&d| self.data.qvel()[d]);
        if let Some(index) = coordinates.chain(rates).position(|v| !v.is_finite()) {
            return Err(SimError::NonFinite {
                what: "simulated state",
                index,
                time_secs: self.data.time(),
            });
        }
        Ok(())
    }

    /// Sets the external wrench on the robot body (MuJoCo `xfrc_applied`): `force_n` and
    /// `torque_nm` in world coordinates, applied at the body's centre of mass. It persists
    /// until changed, cleared or [`reset`](Self::reset).
    ///
    /// # Errors
    /// [`SimError::NonFinite`] for a non-finite component (nothing is written then).
    pub fn set_external_wrench(
        &mut self,
        force_n: [f64; 3],
        torque_nm: [f64; 3],
    ) -> Result<(), SimError> {
        for (what, v) in [("force", force_n), ("torque", torque_nm)] {
            if let Some(index) = v.iter().position(|c| !c.is_finite()) {
                return Err(SimError::NonFinite {
                    what,
                    index,
                    time_secs: self.data.time(),
                });
            }
        }
        let b = self.shared.index().robot_body;
        let w = &mut self.data.xfrc_applied_mut()[b];
        w[..3].copy_from_slice(&force_n);
        w[3..].copy_from_slice(&torque_nm);
        Ok(())
    }

    /// Sets a force `(F_x, F_y)` in the paper's plane on the robot's centre of mass
    /// (world x–y for the unicycle, world x–z for the quadcopter), no torque.
    ///
    /// # Errors
    /// As [`Plant::set_external_wrench`].
    pub fn set_planar_force(&mut self, force_n: [f64; 2]) -> Result<(), SimError> {
        self.set_planar_wrench(force_n, 0.0)
    }

    /// Sets a force `(F_x, F_y)` in the paper's plane and a torque about the plane's
    /// normal (the θ hinge's axis: positive turns θ up) on the robot's centre of mass.
    ///
    /// # Errors
    /// As [`Plant::set_external_wrench`].
    pub fn set_planar_wrench(&mut self, force_n: [f64; 2], torque_nm: f64) -> Result<(), SimError> {
        let f = self.kind().plane_to_world(force_n);
        let t = self.kind().plane_normal().map(|a| a * torque_nm);
        self.set_external_wrench(f, t)
    }

    /// Removes the external wrench.
    pub fn clear_external_wrench(&mut self) {
        let b = self.shared.index().robot_body;
        self.data.xfrc_applied_mut()[b] = [0.0; 6];
    }

    /// The external wrench `(force, torque)` currently applied (world frame).
    pub fn external_wrench(&self) -> ([f64; 3], [f64; 3]) {
        let w = self.data.xfrc_applied()[self.shared.index().robot_body];
        ([w[0], w[1], w[2]], [w[3], w[4], w[5]])
    }

    /// Every geom with its current world pose (for drawing the scene).
    pub fn geoms(&self) -> Vec<GeomView<'_>> {
        let pos = self.data.geom_xpos();
        let mat = self.data.geom_xmat();
        let size = self.data.model().geom_size();
        self.shared
            .geoms()
            .iter()
            .map(|info| GeomView {
                info,
                pos: pos[info.id],
                mat: mat[info.id],
                size: size[info.id],
            })
            .collect()
    }

    /// The diff-drive's chassis pose `(x, y, θ)` (axle midpoint, unwrapped yaw), or
    /// `None` for the other kinds, whose state is their pose.
    pub fn chassis_pose(&self) -> Option<[f64; 3]> {
        self.shared
            .index()
            .diffdrive
            .as_ref()
            .map(|d| self.chassis_pose_of(d))
    }

    /// The diff-drive's wheel spin rates `(ω_L, ω_R)` (rad/s), or `None`.
    pub fn wheel_speeds(&self) -> Option<[f64; 2]> {
        let d = self.shared.index().diffdrive.as_ref()?;
        let qvel = self.data.qvel();
        Some(d.wheel_dof.map(|i| qvel[i]))
    }

    fn chassis_pose_of(&self, d: &super::diffdrive::DiffDriveLayout) -> [f64; 3] {
        let q = &self.data.qpos()[d.qpos..d.qpos + 7];
        let yaw = super::diffdrive::unwrap_near(
            super::diffdrive::yaw_of([q[3], q[4], q[5], q[6]]),
            self.yaw,
        );
        [q[0], q[1], yaw]
    }

    /// World position of the robot body's frame origin (m).
    pub fn robot_position_world(&self) -> [f64; 3] {
        self.data.xpos()[self.shared.index().robot_body]
    }
}

impl SharedModel {
    /// A fresh plant (its own `MjData`) at the model's initial state.
    ///
    /// # Errors
    /// [`SimError::Allocation`] if MuJoCo cannot allocate the data.
    pub fn spawn(&self) -> Result<Plant, SimError> {
        Plant::new(self.clone())
    }
}
