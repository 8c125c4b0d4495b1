//! Realised uncertainty as MuJoCo geometry: one non-colliding "twin" geom per obstacle
//! whose radius and centre follow the world's noise `w_t`, and signed distances from the
//! robot to it by MuJoCo's own `mj_geomDistance`.
//!
//! # Semantics
//! The barrier of a circular obstacle with additive noise is
//! `h = ρ_b² − ‖p − c‖² + w` with `ρ_b = r_obstacle + r_robot` (the barrier treats the
//! robot as the point `p`; see [`SharedModel::robot_radius_m`]). The robot is unsafe iff
//! `h > 0` iff `‖p − c‖ < sqrt(ρ_b² + w)` (never if `ρ_b² + w ≤ 0`). The realised
//! *physical* obstacle is therefore the disc of radius `r_t = sqrt(ρ_b² + w_t) − r_robot`
//! about `c` ([`additive_realised_radius`]), and the robot physically violates iff the
//! signed distance of its geoms to that disc is negative — for a round robot exactly
//! `h > 0`. An uncertain centre `h = ρ_b² − ‖p − (c + w)‖²` moves the disc to `c + w_t`
//! with the nominal radius ([`Plant::set_realised_centre_shift`]). The noisy-rim barrier
//! (`σ(p) ξ`, state dependent) has no fixed realised shape and is not supported here.
//!
//! # Mechanics
//! - Load a model with twins: [`SharedModel::from_xml_str_realised`] (and siblings) parse
//!   the MJCF into an `mjSpec`, append a static body `realised_obstacles` holding one geom
//!   `realised_<obstacle name>` per obstacle (same type, pose and size; `contype = 0`,
//!   `conaffinity = 0`, massless, semi-transparent orange, group 3) and compile. Geom and
//!   body ids of everything else are unchanged (the twins come last).
//! - A plant steps the shared `Arc<MjModel>` until [`Plant::enable_realised_obstacles`]
//!   gives it its own copy (one `mj_copyModel`). Geom sizes live in the model, so each
//!   [`Plant::set_realised_obstacle`] swaps the copy out of the `MjData` (mujoco-rs'
//!   checked `try_swap_model`; the layouts are one `Arc`, so the check is a pointer
//!   compare), mutates `geom_size`, `geom_pos`, `geom_rbound`, `geom_aabb` (and
//!   `geom_rgba`) of the twin, swaps it back, and writes the twin's `geom_xpos`. No model
//!   is cloned per call. A cylinder twin is also stretched along the plane normal (never
//!   below the obstacle's half-height) so that escaping out of the plane is always longer
//!   than the planar penetration: depths are then planar, as the barrier's are.
//! - Twins never collide: MuJoCo filters them out (their body's contact bits are 0) before
//!   any narrow phase, so the trajectory is bit-identical to the twin-free model.
//! - [`Plant::realised_distance`] runs `mj_kinematics` (the state after a step is ahead
//!   of the step's kinematics) and returns the smallest `mj_geomDistance` between the
//!   robot's colliding geoms and the twin. During the query the copy's
//!   `opt.ccd_iterations` / `opt.ccd_tolerance` are raised to [`QUERY_CCD_ITERATIONS`] /
//!   [`QUERY_CCD_TOLERANCE`] (restored right after, so stepping never sees them): with
//!   MuJoCo's defaults, EPA penetration depths of cylinders are off by up to 4e-6 m at
//!   0.9 m depth; with them separated distances are exact to 1e-15 and depths to ~1e-10
//!   (exactly concentric deep overlaps stay EPA-limited, ~3e-5 relative).

use std::path::Path;
use std::sync::Arc;

use mujoco_rs::prelude::{MjModel, MjSpec, MjtGeomBase, MjtObjBase, MjtSameFrame, SpecItem};

use super::model::{GeomInfo, Obstacle};
use super::obstacles::ObstacleSpec;
use super::plant::Plant;
use super::{Robot, SharedModel, SimError};

/// Name prefix of a realised twin: the twin of obstacle `obstacle_3` is `realised_obstacle_3`.
pub const REALISED_PREFIX: &str = "realised_";
/// Name of the static body that holds the twins added by the `*_realised` loaders.
pub const REALISED_BODY: &str = "realised_obstacles";
/// Colour of the twins the loaders add (linear RGBA).
pub const REALISED_RGBA: [f32; 4] = [1.0, 0.6, 0.1, 0.3];
/// Visibility group of the twins the loaders add.
pub const REALISED_GROUP: i32 = 3;
/// Smallest radius a twin geom is given (m). A realised radius below it (including
/// `r_t ≤ 0`, when `sqrt(ρ_b² + w) ≤ r_robot`) is drawn at this radius and the distance
/// is corrected by the difference, which is exact for a disc in the plane.
pub const MIN_TWIN_RADIUS_M: f64 = 1e-3;

/// CCD iterations `mj_geomDistance` gets during realised-distance queries (at least;
/// the model's own `opt.ccd_iterations` if larger). Penetration depths come from EPA,
/// whose polytope around round shapes needs many more iterations than contact
/// detection; the model's setting is restored before any step, so physics is unchanged.
pub const QUERY_CCD_ITERATIONS: i32 = 1000;
/// CCD tolerance during realised-distance queries (at most; see [`QUERY_CCD_ITERATIONS`]).
pub const QUERY_CCD_TOLERANCE: f64 = 1e-10;

/// The realised geometry of one obstacle at the current step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RealisedObstacle {
    /// Centre in the paper's plane (m).
    pub centre: [f64; 2],
    /// Physical radius `r_t` (m); may be `≤ 0` (the robot's centre must then be within
    /// `r_robot + r_t` of the centre to violate). `None`: the unsafe set is empty
    /// (`ρ_b² + w ≤ 0`), the twin is hidden and its distance is `+∞`.
    pub radius_m: Option<f64>,
}

/// Realised physical radius for the additive-noise barrier `h = ρ_b² − ‖p − c‖² + w`:
/// `sqrt(ρ_b² + w) − r_robot`, or `None` when `ρ_b² + w ≤ 0` (never unsafe).
/// `rho_b_m = r_obstacle + r_robot` (m), `w` in m².
pub fn additive_realised_radius(rho_b_m: f64, robot_radius_m: f64, w: f64) -> Option<f64> {
    let s = rho_b_m * rho_b_m + w;
    (s > 0.0).then(|| s.sqrt() - robot_radius_m)
}

/// Per-plant state of the realised twins.
#[derive(Debug)]
pub(crate) struct RealisedState {
    current: Vec<RealisedObstacle>,
}

fn edit_error(source_name: &str, e: impl std::fmt::Display) -> SimError {
    SimError::Load {
        source_name: source_name.to_string(),
        message: e.to_string(),
    }
}

/// Compiles `spec` once to find its obstacles, then adds their twins and compiles again.
fn compile_with_twins(mut spec: MjSpec, source_name: &str) -> Result<MjModel, SimError> {
    let base = spec.compile().map_err(|e| edit_error(source_name, e))?;
    struct Twin {
        name: String,
        kind: MjtGeomBase,
        size: [f64; 3],
        pos: [f64; 3],
        quat: [f64; 4],
    }
    let mut twins = Vec::new();
    for g in 0..base.ngeom() as usize {
        let Some(name) = base.id_to_name(MjtObjBase::mjOBJ_GEOM, g) else {
            continue;
        };
        if name.starts_with("obstacle") && base.geom_bodyid()[g] == 0 {
            twins.push(Twin {
                name: format!("{REALISED_PREFIX}{name}"),
                kind: base.geom_type()[g],
                size: base.geom_size()[g],
                pos: base.geom_pos()[g],
                quat: base.geom_quat()[g],
            });
        }
    }
    drop(base);
    let body = spec.world_body_mut().add_body();
    body.set_name(REALISED_BODY)
        .map_err(|e| edit_error(source_name, format!("body `{REALISED_BODY}`: {e}")))?;
    for t in &twins {
        let geom = body.add_geom();
        geom.set_name(&t.name)
            .map_err(|e| edit_error(source_name, format!("geom `{}`: {e}", t.name)))?;
        geom.set_type(t.kind);
        geom.set_contype(0);
        geom.set_conaffinity(0);
        geom.set_group(REALISED_GROUP);
        geom.set_density(0.0);
        geom.set_mass(0.0);
        geom.with_size(t.size)
            .with_pos(t.pos)
            .with_quat(t.quat)
            .with_rgba(REALISED_RGBA);
    }
    let mut model = spec.compile().map_err(|e| edit_error(source_name, e))?;
    // Twins move by `geom_pos`: never let kinematics take the body frame as theirs.
    for t in &twins {
        if let Some(g) = model.name_to_id(MjtObjBase::mjOBJ_GEOM, &t.name) {
            model.geom_sameframe_mut()[g] = MjtSameFrame::mjSAMEFRAME_NONE;
        }
    }
    Ok(model)
}

/// Finds the twin `realised_<name>` of every obstacle (all or none), marks them in
/// `geoms`, and checks they cannot collide and sit on static bodies.
pub(crate) fn find_twins(
    model: &MjModel,
    obstacles: &[Obstacle],
    geoms: &mut [GeomInfo],
    invalid: &dyn Fn(&'static str, &str, String) -> SimError,
) -> Result<Vec<usize>, SimError> {
    let mut twins = Vec::with_capacity(obstacles.len());
    for (i, o) in obstacles.iter().enumerate() {
        let name = format!("{REALISED_PREFIX}{}", o.name);
        if name.contains('\0') {
            continue;
        }
        let Some(g) = model.name_to_id(MjtObjBase::mjOBJ_GEOM, &name) else {
            continue;
        };
        let body = model.geom_bodyid()[g];
        let static_body = usize::try_from(body)
            .ok()
            .and_then(|b| model.body_weldid().get(b).copied())
            == Some(0);
        if !static_body {
            return Err(invalid(
                "geom",
                &name,
                "realised twins must be on a static body".into(),
            ));
        }
        if geoms[g].collides {
            return Err(invalid(
                "geom",
                &name,
                "realised twins must not collide (contype = conaffinity = 0)".into(),
            ));
        }
        if model.geom_type()[g] != model.geom_type()[o.geom_id] {
            return Err(invalid(
                "geom",
                &name,
                format!("must have the type of obstacle `{}`", o.name),
            ));
        }
        geoms[g].realised_of = Some(i);
        twins.push(g);
    }
    if !twins.is_empty() && twins.len() != obstacles.len() {
        let lacking = obstacles
            .iter()
            .find(|o| {
                !geoms
                    .iter()
                    .any(|g| g.name.as_deref() == Some(&format!("{REALISED_PREFIX}{}", o.name)))
            })
            .map_or("?", |o| o.name.as_str());
        return Err(invalid(
            "geom",
            lacking,
            "has no realised twin while other obstacles have one".into(),
        ));
    }
    Ok(twins)
}

impl SharedModel {
    /// As [`SharedModel::from_xml_str`], with one realised twin geom per obstacle (see the
    /// [module docs](self)): non-colliding, massless, on an added static body
    /// `realised_obstacles`. Physics is unchanged; plants spawned from it can
    /// [`enable_realised_obstacles`](Plant::enable_realised_obstacles).
    ///
    /// # Errors
    /// [`SimError::Load`] if MuJoCo rejects the text or the edited spec (e.g. a name
    /// `realised_*` already taken); validation errors as [`SharedModel::from_model`].
    pub fn from_xml_str_realised(
        xml: &str,
        source_name: &str,
        kind: Option<Robot>,
    ) -> Result<Self, SimError> {
        let spec = MjSpec::from_xml_string(xml).map_err(|e| edit_error(source_name, e))?;
        let model = compile_with_twins(spec, source_name)?;
        Self::from_model(model, source_name.to_string(), kind)
    }

    /// As [`SharedModel::from_path`] (`kind: None` detects the robot), with realised
    /// twins (see [`SharedModel::from_xml_str_realised`]).
    ///
    /// # Errors
    /// As [`SharedModel::from_xml_str_realised`].
    pub fn from_path_realised(
        path: impl AsRef<Path>,
        kind: Option<Robot>,
    ) -> Result<Self, SimError> {
        let path = path.as_ref();
        let source_name = path.display().to_string();
        let spec = MjSpec::from_xml(path).map_err(|e| edit_error(&source_name, e))?;
        let model = compile_with_twins(spec, &source_name)?;
        Self::from_model(model, source_name, kind)
    }

    /// As [`SharedModel::from_path_with_obstacles`], with realised twins.
    ///
    /// # Errors
    /// As [`SharedModel::from_path_with_obstacles`] and
    /// [`SharedModel::from_xml_str_realised`].
    pub fn from_path_with_obstacles_realised(
        path: impl AsRef<Path>,
        obstacles: &[ObstacleSpec],
    ) -> Result<Self, SimError> {
        let (spec, source_name) = super::model::read_with_obstacles(path.as_ref(), obstacles)?;
        Self::from_spec_realised(spec, &source_name, None)
    }

    /// As [`SharedModel::from_spec`], with realised twins (see
    /// [`SharedModel::from_xml_str_realised`]).
    ///
    /// # Errors
    /// As [`SharedModel::from_xml_str_realised`].
    pub fn from_spec_realised(
        spec: MjSpec,
        source_name: &str,
        kind: Option<Robot>,
    ) -> Result<Self, SimError> {
        let model = compile_with_twins(spec, source_name)?;
        Self::from_model(model, source_name.to_string(), kind)
    }

    /// Geom id of each obstacle's realised twin, in obstacle order (empty without twins).
    pub fn realised_twins(&self) -> &[usize] {
        &self.layout().realised_twins
    }

    /// Whether the model carries realised twins.
    pub fn has_realised_twins(&self) -> bool {
        !self.layout().realised_twins.is_empty()
    }
}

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

    fn nominal(&self, index: usize) -> Result<Obstacle, SimError> {
        let obstacles = self.shared.obstacles();
        obstacles
            .get(index)
            .cloned()
            .ok_or(SimError::ObstacleIndex {
                index,
                count: obstacles.len(),
            })
    }

    fn distance_now(&mut self, index: usize, r: RealisedObstacle) -> Result<f64, SimError> {
        let Some(radius) = r.radius_m else {
            return Ok(f64::INFINITY);
        };
        let layout = self.shared.layout();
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
    fn write_twin(&mut self, index: usize, r: RealisedObstacle) -> Result<(), SimError> {
        let kind = self.kind();
        let layout = self.shared.layout();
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
}

impl Plant {
    /// Runs `f` on this plant's own model copy (swapped out of the `MjData` meanwhile).
    /// `Arc::make_mut` only clones if someone else holds the copy (e.g. through
    /// `data().model_clone()`), keeping their snapshot intact.
    fn with_own_model<R>(&mut self, f: impl FnOnce(&mut MjModel) -> R) -> Result<R, SimError> {
        let placeholder = Arc::clone(self.shared.model());
        let mut own = self.data.try_swap_model(placeholder).map_err(swap_error)?;
        let r = f(Arc::make_mut(&mut own));
        self.data.try_swap_model(own).map_err(swap_error)?;
        Ok(r)
    }

    /// Runs `f` with the query-time CCD settings in force (see [`QUERY_CCD_ITERATIONS`]),
    /// restoring the model's own settings before returning (also on error).
    fn with_query_ccd<R>(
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

fn swap_error(e: impl std::fmt::Display) -> SimError {
    SimError::MuJoCo {
        call: "MjData::try_swap_model",
        message: e.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn additive_radius_follows_the_barrier() {
        // ρ_b = 0.6, robot 0.1: w = 0 gives the nominal 0.5.
        assert_eq!(additive_realised_radius(0.6, 0.1, 0.0), Some(0.5));
        let r = additive_realised_radius(0.6, 0.1, 0.13).expect("some");
        assert!((r - (0.49f64.sqrt() - 0.1)).abs() < 1e-15);
        // Below the robot's radius: a "negative" physical radius, still a non-empty set.
        let r = additive_realised_radius(0.6, 0.1, -0.355).expect("some");
        assert!(r < 0.0 && (r + 0.1 - 0.005f64.sqrt()).abs() < 1e-15);
        // ρ_b² + w ≤ 0: never unsafe.
        assert_eq!(additive_realised_radius(0.6, 0.1, -0.36), None);
        assert_eq!(additive_realised_radius(0.6, 0.1, -1.0), None);
    }
}
