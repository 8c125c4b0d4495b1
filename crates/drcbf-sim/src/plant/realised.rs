//! The realised obstacles of a plant: its own model copy, whose twin geoms are
//! moved and resized per step, and MuJoCo's signed distance to them.

use std::sync::Arc;

use mujoco_rs::prelude::{MjModel, MjtGeomBase};

use super::*;
use crate::geometry::Obstacle;
use crate::realise::*;

impl Plant {
    /// Gives this plant its own copy of the model (one `mj_copyModel`, see
    /// [module docs](self)) so its realised twins can be moved and resized per step.
    /// Idempotent; the copy is kept across [`reset`](Plant::reset) (which puts the twins
    /// back to their nominal geometry). Until this is called nothing changes: the plant
    /// steps the shared model exactly as before.
    ///
    /// # Errors
    /// [`SimError::NoRealisedTwins`] if the model was loaded without twins;
    /// [`SimError::MuJoCo`] if mujoco-rs refuses the model swap (not expected).
    pub fn enable_realised_obstacles(&mut self) -> Result<(), SimError> {
        if self.realised.is_some() {
            return Ok(());
        }
        if !self.shared.has_realised_twins() {
            return Err(SimError::NoRealisedTwins {
                source_name: self.shared.source_name().to_string(),
            });
        }
        // Initialise the shared model's layout snapshot first so the copy shares it and
        // mujoco-rs' compatibility check on every swap is a pointer compare.
        let _ = self.data.model().layout();
        let own = Arc::new(MjModel::clone(self.data.model()));
        self.data.try_swap_model(own).map_err(swap_error)?;
        let current = self
            .shared
            .obstacles()
            .iter()
            .map(|o| RealisedObstacle {
                centre: o.centre,
                radius_m: Some(o.radius_m),
            })
            .collect();
        self.realised = Some(RealisedState { current });
        Ok(())
    }

    /// Whether [`enable_realised_obstacles`](Self::enable_realised_obstacles) was called.
    pub fn realised_enabled(&self) -> bool {
        self.realised.is_some()
    }

    /// The current realised geometry of obstacle `index`.
    ///
    /// # Errors
    /// [`SimError::RealisedDisabled`]; [`SimError::ObstacleIndex`].
    pub fn realised_obstacle(&self, index: usize) -> Result<RealisedObstacle, SimError> {
        let state = self.realised.as_ref().ok_or(SimError::RealisedDisabled)?;
        state
            .current
            .get(index)
            .copied()
            .ok_or(SimError::ObstacleIndex {
                index,
                count: state.current.len(),
            })
    }

    /// Places obstacle `index`'s twin: centre `centre_plane` in the paper's plane (m;
    /// world via [`Robot::plane_to_world`], the out-of-plane coordinate stays the
    /// obstacle's), physical radius `radius_m` (m, any finite value: below
    /// [`MIN_TWIN_RADIUS_M`] the geom keeps that radius and
    /// [`realised_distance`](Self::realised_distance) corrects for it). Takes effect at
    /// once for distances and drawing; it never changes the physics.
    ///
    /// # Errors
    /// [`SimError::RealisedDisabled`]; [`SimError::ObstacleIndex`];
    /// [`SimError::NonFinite`] for a non-finite centre (`realised centre`) or radius
    /// (`realised radius`); nothing is changed then.
    pub fn set_realised_obstacle(
        &mut self,
        index: usize,
        centre_plane: [f64; 2],
        radius_m: f64,
    ) -> Result<(), SimError> {
        self.realise(
            index,
            RealisedObstacle {
                centre: centre_plane,
                radius_m: Some(radius_m),
            },
        )
    }

    /// Sets obstacle `index`'s twin to an arbitrary [`RealisedObstacle`] (including an
    /// empty unsafe set, `radius_m: None`, which hides it).
    ///
    /// # Errors
    /// As [`set_realised_obstacle`](Self::set_realised_obstacle).
    pub fn realise(&mut self, index: usize, r: RealisedObstacle) -> Result<(), SimError> {
        let count = self.shared.obstacles().len();
        if self.realised.is_none() {
            return Err(SimError::RealisedDisabled);
        }
        if index >= count {
            return Err(SimError::ObstacleIndex { index, count });
        }
        let t = self.data.time();
        if let Some(i) = r.centre.iter().position(|c| !c.is_finite()) {
            return Err(SimError::NonFinite {
                what: "realised centre",
                index: i,
                time_secs: t,
            });
        }
        if r.radius_m.is_some_and(|v| !v.is_finite()) {
            return Err(SimError::NonFinite {
                what: "realised radius",
                index: 0,
                time_secs: t,
            });
        }
        self.write_twin(index, r)?;
        if let Some(state) = self.realised.as_mut() {
            state.current[index] = r;
        }
        Ok(())
    }

    /// Realises the additive noise `w` (m²) of obstacle `index`'s barrier
    /// `h = ρ_b² − ‖p − c‖² + w`, `ρ_b` = nominal radius + [`SharedModel::robot_radius_m`]:
    /// radius [`additive_realised_radius`], nominal centre. Returns what was set.
    ///
    /// # Errors
    /// As [`set_realised_obstacle`](Self::set_realised_obstacle); `NonFinite` (`noise`)
    /// for a non-finite `w`.
    pub fn set_realised_additive(
        &mut self,
        index: usize,
        w: f64,
    ) -> Result<RealisedObstacle, SimError> {
        let o = self.nominal(index)?;
        if !w.is_finite() {
            return Err(SimError::NonFinite {
                what: "noise",
                index: 0,
                time_secs: self.data.time(),
            });
        }
        let rr = self.shared.robot_radius_m();
        let r = RealisedObstacle {
            centre: o.centre,
            radius_m: additive_realised_radius(o.radius_m + rr, rr, w),
        };
        self.realise(index, r)?;
        Ok(r)
    }

    /// Realises the centre noise `w` (m, paper plane) of obstacle `index`'s barrier
    /// `h = ρ_b² − ‖p − (c + w)‖²`: centre `c + w`, nominal radius. Returns what was set.
    ///
    /// # Errors
    /// As [`set_realised_obstacle`](Self::set_realised_obstacle).
    pub fn set_realised_centre_shift(
        &mut self,
        index: usize,
        w: [f64; 2],
    ) -> Result<RealisedObstacle, SimError> {
        let o = self.nominal(index)?;
        let r = RealisedObstacle {
            centre: [o.centre[0] + w[0], o.centre[1] + w[1]],
            radius_m: Some(o.radius_m),
        };
        self.realise(index, r)?;
        Ok(r)
    }

    /// Puts every twin back to its obstacle's nominal centre and radius.
    ///
    /// # Errors
    /// [`SimError::RealisedDisabled`]; [`SimError::MuJoCo`] (not expected).
    pub fn restore_realised_nominal(&mut self) -> Result<(), SimError> {
        if self.realised.is_none() {
            return Err(SimError::RealisedDisabled);
        }
        for i in 0..self.shared.obstacles().len() {
            let o = &self.shared.obstacles()[i];
            let r = RealisedObstacle {
                centre: o.centre,
                radius_m: Some(o.radius_m),
            };
            self.realise(i, r)?;
        }
        Ok(())
    }

    /// Signed distance (m) from the robot to obstacle `index`'s realised disc: the
    /// smallest `mj_geomDistance` over the robot's colliding geoms and the twin (negative
    /// = penetration depth = a physical violation of the realised obstacle), corrected
    /// for radii below [`MIN_TWIN_RADIUS_M`]; `+∞` for an empty unsafe set. For the
    /// round unicycle chassis it is `‖p − c‖ − r_t − r_robot`, i.e. `< 0` iff `h > 0`.
    ///
    /// Query-time CCD settings: see the [module docs](self).
    ///
    /// Measured at the current `qpos`: it runs `mj_kinematics` first, which refreshes
    /// MuJoCo's poses (e.g. [`geoms`](Self::geoms)) but not the dynamics (the next step
    /// recomputes them from `qpos`), so the trajectory is unaffected.
    ///
    /// # Errors
    /// [`SimError::RealisedDisabled`]; [`SimError::ObstacleIndex`];
    /// [`SimError::NoRobotGeoms`]; [`SimError::MuJoCo`] (not expected).
    pub fn realised_distance(&mut self, index: usize) -> Result<f64, SimError> {
        let r = self.realised_obstacle(index)?;
        if r.radius_m.is_none() {
            return Ok(f64::INFINITY);
        }
        self.data.kinematics();
        self.with_query_ccd(|p| p.distance_now(index, r))
    }

    /// [`realised_distance`](Self::realised_distance) of every obstacle, in obstacle order
    /// (one `mj_kinematics`).
    ///
    /// # Errors
    /// As [`realised_distance`](Self::realised_distance).
    pub fn realised_distances(&mut self) -> Result<Vec<f64>, SimError> {
        let n = self.shared.obstacles().len();
        if self.realised.is_none() {
            return Err(SimError::RealisedDisabled);
        }
        self.data.kinematics();
        self.with_query_ccd(|p| {
            (0..n)
                .map(|i| {
                    let r = p.realised_obstacle(i)?;
                    p.distance_now(i, r)
                })
                .collect()
        })
    }

    pub(super) fn nominal(&self, index: usize) -> Result<Obstacle, SimError> {
        let obstacles = self.shared.obstacles();
        obstacles
            .get(index)
            .cloned()
            .ok_or(SimError::ObstacleIndex {
                index,
                count: obstacles.len(),
            })
    }

    pub(super) fn distance_now(
        &mut self,
        index: usize,
        r: RealisedObstacle,
    ) -> Result<f64, SimError> {
        let Some(radius) = r.radius_m else {
            return Ok(f64::INFINITY);
        };
        let layout = self.shared.index();
        let twin = layout.realised_twins[index];
        if layout.robot_collision_geoms.is_empty() {
            return Err(SimError::NoRobotGeoms {
                source_name: self.shared.source_name().to_string(),
            });
        }
        let robot_geoms = layout.robot_collision_geoms.clone();
        let mut best = f64::INFINITY;
        for g in robot_geoms {
            // An upper bound on the true distance, so MuJoCo's cap never clips it.
            let (pg, pt) = (self.data.geom_xpos()[g], self.data.geom_xpos()[twin]);
            let rb = self.data.model().geom_rbound();
            let centres = (0..3).map(|k| (pg[k] - pt[k]).powi(2)).sum::<f64>().sqrt();
            let dist_max = centres + rb[g] + rb[twin] + 1.0;
            let d = self
                .data
                .try_geom_distance(g, twin, dist_max, None)
                .map_err(|e| SimError::MuJoCo {
                    call: "mj_geomDistance",
                    message: e.to_string(),
                })?;
            best = best.min(d);
        }
        let geom_radius = radius.max(MIN_TWIN_RADIUS_M);
        Ok(best + (geom_radius - radius))
    }

    /// Writes the twin geometry into this plant's model copy and its `geom_xpos`.
    pub(super) fn write_twin(&mut self, index: usize, r: RealisedObstacle) -> Result<(), SimError> {
        let kind = self.kind();
        let layout = self.shared.index();
        let twin = layout.realised_twins[index];
        let obstacle_geom = layout.obstacles[index].geom_id;
        let nominal_rgba = layout.geoms[twin].rgba;
        let shared_model = Arc::clone(self.shared.model());
        let nominal_world = shared_model.geom_pos()[obstacle_geom];
        let height = shared_model.geom_size()[layout.obstacles[index].geom_id][1];
        let shape = shared_model.geom_type()[twin];

        // World centre: in-plane coordinates from `centre`, the normal one the obstacle's.
        let n = kind.plane_normal();
        let off = (0..3).map(|k| n[k] * nominal_world[k]).sum::<f64>();
        let in_plane = kind.plane_to_world(r.centre);
        let world: [f64; 3] = [0, 1, 2].map(|k| in_plane[k] + n[k] * off);
        // Local position on the twin's static body: R_bᵀ (p − x_b).
        let body = shared_model.geom_bodyid()[twin] as usize;
        let xb = self.data.xpos()[body];
        let rb = self.data.xmat()[body];
        let local: [f64; 3] =
            [0, 1, 2].map(|j| (0..3).map(|i| rb[3 * i + j] * (world[i] - xb[i])).sum());

        let radius = r
            .radius_m
            .map_or(MIN_TWIN_RADIUS_M, |v| v.max(MIN_TWIN_RADIUS_M));
        let alpha = if r.radius_m.is_some() {
            nominal_rgba[3]
        } else {
            0.0
        };
        // A cylinder is stretched along the plane normal (never below the obstacle's
        // half-height) until escaping out of the plane is longer than any planar
        // penetration (≤ radius + the robot's bounding radius), so depths are planar.
        let (size1, half_z, rbound) = if shape == MjtGeomBase::mjGEOM_SPHERE {
            (0.0, radius, radius)
        } else {
            let xr = self.data.xpos()[layout.robot_body];
            let dz = (0..3).map(|k| n[k] * (xr[k] - world[k])).sum::<f64>().abs();
            let reach = layout
                .robot_collision_geoms
                .iter()
                .map(|&g| shared_model.geom_rbound()[g])
                .fold(0.0, f64::max);
            let h = height.max(dz + 2.0 * reach + radius);
            (h, h, radius.hypot(h))
        };

        drop(shared_model);
        self.with_own_model(|m| {
            m.geom_size_mut()[twin][0] = radius;
            if shape != MjtGeomBase::mjGEOM_SPHERE {
                m.geom_size_mut()[twin][1] = size1;
            }
            m.geom_pos_mut()[twin] = local;
            m.geom_rbound_mut()[twin] = rbound;
            m.geom_aabb_mut()[twin] = [0.0, 0.0, 0.0, radius, radius, half_z];
            m.geom_rgba_mut()[twin][3] = alpha;
        })?;
        self.data.geom_xpos_mut()[twin] = world;
        Ok(())
    }

    /// Runs `f` on this plant's own model copy (swapped out of the `MjData` meanwhile).
    /// `Arc::make_mut` only clones if someone else holds the copy (e.g. through
    /// `data().model_clone()`), keeping their snapshot intact.
    pub(super) fn with_own_model<R>(
        &mut self,
        f: impl FnOnce(&mut MjModel) -> R,
    ) -> Result<R, SimError> {
        let placeholder = Arc::clone(self.shared.model());
        let mut own = self.data.try_swap_model(placeholder).map_err(swap_error)?;
        let r = f(Arc::make_mut(&mut own));
        self.data.try_swap_model(own).map_err(swap_error)?;
        Ok(r)
    }

    /// Runs `f` with the query-time CCD settings in force (see [`QUERY_CCD_ITERATIONS`]),
    /// restoring the model's own settings before returning (also on error).
    pub(super) fn with_query_ccd<R>(
        &mut self,
        f: impl FnOnce(&mut Self) -> Result<R, SimError>,
    ) -> Result<R, SimError> {
        let saved = self.with_own_model(|m| {
            let o = m.opt_mut();
            let saved = (o.ccd_iterations, o.ccd_tolerance);
            o.ccd_iterations = o.ccd_iterations.max(QUERY_CCD_ITERATIONS);
            o.ccd_tolerance = o.ccd_tolerance.min(QUERY_CCD_TOLERANCE);
            saved
        })?;
        let r = f(self);
        self.with_own_model(|m| {
            let o = m.opt_mut();
            (o.ccd_iterations, o.ccd_tolerance) = saved;
        })?;
        r
    }
}

pub(super) fn swap_error(e: impl std::fmt::Display) -> SimError {
    SimError::MuJoCo {
        call: "MjData::try_swap_model",
        message: e.to_string(),
    }
}
