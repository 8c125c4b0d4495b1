//! Loading and validating a robot model; reading its analytic parameters.

mod index;
mod loader;
mod params;

pub use loader::ModelLoader;
pub use params::ServoLag;

use std::path::Path;
use std::sync::Arc;

use mujoco_rs::prelude::{MjModel, MjModelError, MjSpec, MjtJoint, MjtObjBase};

use super::obstacles::{parse_spec, place_obstacles, spec_error, ObstacleSpec};
use super::SimError;
pub use drcbf_core::dynamics::Robot;
use drcbf_core::dynamics::{
    DiffDrive, DiffDriveParams, PlanarQuadcopter, QuadcopterParams, RobotModel, Unicycle,
    UnicycleParams,
};

use super::geometry::{mesh_of, GeomInfo, GeomMesh, Obstacle};
use index::{build_index, detect_kind};

/// Indices resolved once at load time.
#[derive(Debug)]
pub(crate) struct ModelIndex {
    pub(crate) kind: Robot,
    pub(crate) robot_body: usize,
    /// The state's joints, in state order (3 for the built-in robots; an MJCF robot's
    /// every `qpos` and every `qvel` coordinate, in order).
    pub(crate) qpos_adr: Vec<usize>,
    pub(crate) dof_adr: Vec<usize>,
    pub(crate) actuators: Vec<usize>,
    pub(crate) ctrl_lo: Vec<f64>,
    pub(crate) ctrl_hi: Vec<f64>,
    /// Obstacle index of each geom, if it is one.
    pub(crate) geom_obstacle: Vec<Option<usize>>,
    pub(crate) obstacles: Vec<Obstacle>,
    pub(crate) geoms: Vec<GeomInfo>,
    /// Realised twin geom id of each obstacle (empty: the model has no twins).
    pub(crate) realised_twins: Vec<usize>,
    /// The robot's colliding geoms (the ones distances are measured from).
    pub(crate) robot_collision_geoms: Vec<usize>,
    /// Why MuJoCo's contacts cannot see the robot touch an obstacle (contacts
    /// disabled, or no pair of contact bits meets), if they cannot: collisions are
    /// then found by `mj_geomDistance` between [`distance_geoms`](Self::distance_geoms)
    /// and the obstacles.
    pub(crate) contact_blind: Option<String>,
    /// The robot geoms measured against the obstacles when contacts are blind (empty
    /// otherwise).
    pub(crate) distance_geoms: Vec<usize>,
    /// The diff-drive's wheels and parameters (`None` for the other kinds).
    pub(crate) diffdrive: Option<super::diffdrive::DiffDriveLayout>,
}

#[derive(Debug)]
struct Inner {
    model: Arc<MjModel>,
    source_name: String,
    index: ModelIndex,
    /// The controller's quadcopter parameters when the simulated model was altered by a
    /// mismatch (see [`SharedModel::with_mismatch`]); `None`: read them from `model`.
    nominal_quad: Option<QuadcopterParams>,
}

/// A validated robot model shared by many [`Plant`]s (one `Arc<MjModel>`).
///
/// Cloning is cheap (an `Arc`); the type is `Send + Sync`, so clone it into each worker
/// thread and [`spawn`](Self::spawn) a plant there.
#[derive(Debug, Clone)]
pub struct SharedModel {
    inner: Arc<Inner>,
}

fn load_error(source_name: &str, e: MjModelError) -> SimError {
    let message = match e {
        MjModelError::LoadFailed(m) => m,
        other => other.to_string(),
    };
    SimError::Load {
        source_name: source_name.to_string(),
        message,
    }
}

impl SharedModel {
    /// Validates an already loaded model.
    ///
    /// # Errors
    /// [`SimError::UnknownRobot`] if `kind` is `None` and detection fails;
    /// [`SimError::Missing`] naming a missing joint, actuator or site;
    /// [`SimError::Invalid`] for a joint of the wrong type or axis, joints on different
    /// bodies, an actuator without `ctrlrange`, or a malformed obstacle.
    pub fn from_model(
        model: MjModel,
        source_name: String,
        kind: Option<Robot>,
    ) -> Result<Self, SimError> {
        Self::from_model_with_obstacles(model, source_name, kind, None)
    }

    /// As [`SharedModel::from_model`], the obstacles being the geoms named
    /// `obstacle_names` (those [`place_obstacles`](crate::place_obstacles) placed)
    /// instead of every geom whose name starts with `obstacle`.
    ///
    /// # Errors
    /// As [`SharedModel::from_model`].
    pub fn from_model_with_obstacles(
        model: MjModel,
        source_name: String,
        kind: Option<Robot>,
        obstacle_names: Option<&[String]>,
    ) -> Result<Self, SimError> {
        let kind = match kind {
            Some(k) => k,
            None => detect_kind(&model, &source_name)?,
        };
        let index = build_index(&model, &source_name, kind, obstacle_names)?;
        let shared = Self {
            inner: Arc::new(Inner {
                model: Arc::new(model),
                source_name,
                index,
                nominal_quad: None,
            }),
        };
        // Fail at the door if the analytic parameters cannot be read.
        match kind {
            Robot::Unicycle => {
                shared.unicycle_params()?;
            }
            Robot::PlanarQuadcopter => {
                shared.quadcopter_params()?;
            }
            Robot::DiffDrive => {
                shared.diffdrive_params()?;
            }
            // Its controller model is derived from MuJoCo (`crate::mjcf`).
            Robot::Mjcf => {}
        }
        Ok(shared)
    }

    /// A model whose physics was altered (`model`, same structure as `nominal`) while
    /// the controller keeps `nominal`'s analytic parameters. No analytic-model checks
    /// run on `model`: mismatch may add effects the model lacks (e.g. damping).
    ///
    /// # Errors
    /// As [`SharedModel::from_model`]'s layout validation.
    pub(crate) fn from_model_with_nominal(
        model: MjModel,
        nominal: &SharedModel,
    ) -> Result<Self, SimError> {
        let kind = nominal.kind();
        let source_name = nominal.source_name().to_string();
        let names: Vec<String> = nominal.obstacles().iter().map(|o| o.name.clone()).collect();
        let index = build_index(&model, &source_name, kind, Some(&names))?;
        let nominal_quad = match kind {
            Robot::PlanarQuadcopter => Some(nominal.quadcopter_params()?),
            _ => None,
        };
        Ok(Self {
            inner: Arc::new(Inner {
                model: Arc::new(model),
                source_name,
                index,
                nominal_quad,
            }),
        })
    }

    /// The MuJoCo model.
    pub fn model(&self) -> &Arc<MjModel> {
        &self.inner.model
    }

    /// File path or label the model was loaded from.
    pub fn source_name(&self) -> &str {
        &self.inner.source_name
    }

    /// Robot kind.
    pub fn kind(&self) -> Robot {
        self.inner.index.kind
    }

    pub(crate) fn index(&self) -> &ModelIndex {
        &self.inner.index
    }

    /// Length of the controller's state: the built-in robot's, or `2 · joints` of an
    /// MJCF robot (`(qpos, qvel)`).
    pub fn state_dim(&self) -> usize {
        self.kind()
            .state_dim()
            .unwrap_or(self.inner.index.qpos_adr.len() + self.inner.index.dof_adr.len())
    }

    /// The id of the site `name`, if the model has one.
    pub fn site_id(&self, name: &str) -> Option<usize> {
        self.inner.model.name_to_id(MjtObjBase::mjOBJ_SITE, name)
    }

    /// The actuators' names, in input order.
    pub fn actuator_names(&self) -> Vec<String> {
        let m = &self.inner.model;
        self.inner
            .index
            .actuators
            .iter()
            .map(|&a| {
                m.id_to_name(MjtObjBase::mjOBJ_ACTUATOR, a)
                    .map_or_else(|| format!("actuator_{a}"), str::to_string)
            })
            .collect()
    }

    /// MuJoCo timestep (s).
    pub fn timestep_secs(&self) -> f64 {
        self.inner.model.opt().timestep
    }

    /// Number of MuJoCo steps in one control period of `period_secs`.
    ///
    /// # Errors
    /// [`SimError::Period`] unless `period_secs` is a positive integer multiple of the
    /// timestep (to 1e-6 relative).
    pub fn substeps_for(&self, period_secs: f64) -> Result<usize, SimError> {
        let dt = self.timestep_secs();
        let ratio = period_secs / dt;
        let n = ratio.round();
        if !(ratio.is_finite() && n >= 1.0 && (ratio - n).abs() <= 1e-6 * n) {
            return Err(SimError::Period {
                period_secs,
                timestep_secs: dt,
            });
        }
        // `n` is a finite positive integer here.
        Ok(n as usize)
    }

    /// The custom numeric field `name` (`<custom><numeric name=… data=…/>`), if present —
    /// robot constants such as the diff-drive's `lookahead_m` (start, goal and
    /// reference belong to the scenario, not the model).
    pub fn numeric(&self, name: &str) -> Option<&[f64]> {
        if name.contains('\0') {
            return None; // MuJoCo's name lookup would panic on an interior NUL
        }
        let m = &self.inner.model;
        let id = m.name_to_id(MjtObjBase::mjOBJ_NUMERIC, name)?;
        let adr = usize::try_from(m.numeric_adr()[id]).ok()?;
        let size = usize::try_from(m.numeric_size()[id]).ok()?;
        m.numeric_data().get(adr..adr + size)
    }

    /// The custom numeric field `name`, or `default` when the model lacks it.
    pub fn numeric_or<'a>(&'a self, name: &str, default: &'a [f64]) -> &'a [f64] {
        self.numeric(name).unwrap_or(default)
    }

    /// The obstacles (the geoms placed for the scenario, else those named
    /// `obstacle*`), in geom order.
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.inner.index.obstacles
    }

    /// Why MuJoCo's contacts cannot see the robot touch an obstacle, if they cannot
    /// (the model disables contacts, or no robot geom's contact bits meet an
    /// obstacle's). Plants then count a collision where `mj_geomDistance` finds a
    /// robot geom inside an obstacle, so a pass-through is never a silent "no
    /// contact"; `None` when contacts see them (or there are no obstacles).
    pub fn contact_blind(&self) -> Option<&str> {
        self.inner.index.contact_blind.as_deref()
    }

    /// Static description of every geom, indexed by geom id.
    pub fn geoms(&self) -> &[GeomInfo] {
        &self.inner.index.geoms
    }

    /// The triangles of geom `geom` when it is a mesh (in its own frame, placed by
    /// its pose), else `None`.
    pub fn geom_mesh(&self, geom: usize) -> Option<GeomMesh> {
        mesh_of(&self.inner.model, geom)
    }

    /// Actuator control ranges `(lo, hi)` in input order.
    pub fn control_range(&self) -> (&[f64], &[f64]) {
        (&self.inner.index.ctrl_lo, &self.inner.index.ctrl_hi)
    }

    fn wrong_kind(&self, requested: Robot) -> SimError {
        SimError::WrongKind {
            source_name: self.inner.source_name.clone(),
            actual: self.kind().label(),
            requested: requested.label(),
        }
    }

    fn invalid(&self, element: &'static str, name: &str, problem: String) -> SimError {
        SimError::Invalid {
            source_name: self.inner.source_name.clone(),
            element,
            name: name.to_string(),
            problem,
        }
    }

    fn missing(&self, element: &'static str, name: &str) -> SimError {
        SimError::Missing {
            source_name: self.inner.source_name.clone(),
            element,
            name: name.to_string(),
            kind: self.kind().label(),
        }
    }
}

impl SharedModel {
    /// Geom id of each obstacle's realised twin, in obstacle order (empty without twins).
    pub fn realised_twins(&self) -> &[usize] {
        &self.index().realised_twins
    }

    /// Whether the model carries realised twins.
    pub fn has_realised_twins(&self) -> bool {
        !self.index().realised_twins.is_empty()
    }
}
