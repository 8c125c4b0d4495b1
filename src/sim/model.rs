//! Loading and validating a robot model; reading its analytic parameters.

use std::path::Path;
use std::sync::Arc;

use mujoco_rs::prelude::{MjModel, MjModelError, MjSpec, MjtGeomBase, MjtJoint, MjtObjBase};

use super::obstacles::{parse_spec, place_obstacles, spec_error, ObstacleSpec};
use super::plant::Plant;
use super::SimError;
use crate::dynamics::{
    DiffDrive, DiffDriveParams, PlanarQuadcopter, QuadcopterParams, RobotModel, Unicycle,
    UnicycleParams,
};
pub use crate::scenario::Robot;

/// Tolerance for "this model quantity is zero / equal" checks (lengths in m, unitless).
const GEOMETRY_TOL: f64 = 1e-9;

// `Robot` (scenario files spell it `unicycle`, `planar-quadcopter`, `diff-drive`)
// is defined with the scenario; what a MuJoCo model of each robot must hold is here.
impl Robot {
    /// Human-readable name.
    pub fn label(self) -> &'static str {
        match self {
            Robot::Unicycle => "unicycle",
            Robot::PlanarQuadcopter => "planar quadcopter",
            Robot::DiffDrive => "differential-drive robot",
        }
    }

    /// Length of the controller's state vector.
    pub fn state_dim(self) -> usize {
        match self {
            Robot::Unicycle | Robot::DiffDrive => 3,
            Robot::PlanarQuadcopter => 6,
        }
    }

    /// Length of the control vector.
    pub fn input_dim(self) -> usize {
        self.actuators().len()
    }

    /// Joint names, in state order: `x`, `y`, `theta`.
    pub fn joints(self) -> [&'static str; 3] {
        ["x", "y", "theta"]
    }

    /// Actuator names, in input order.
    pub fn actuators(self) -> &'static [&'static str] {
        match self {
            Robot::Unicycle => &["vx", "vy", "omega"],
            Robot::PlanarQuadcopter => &["thrust_r", "thrust_l"],
            Robot::DiffDrive => &super::diffdrive::WHEELS,
        }
    }

    /// Joint types and local axes the analytic model assumes, in state order.
    fn joint_spec(self) -> [(MjtJoint, [f64; 3]); 3] {
        const H: MjtJoint = MjtJoint::mjJNT_HINGE;
        const S: MjtJoint = MjtJoint::mjJNT_SLIDE;
        match self {
            // The diff-drive's joints are resolved by `super::diffdrive::build`.
            Robot::Unicycle | Robot::DiffDrive => [
                (S, [1.0, 0.0, 0.0]),
                (S, [0.0, 1.0, 0.0]),
                (H, [0.0, 0.0, 1.0]),
            ],
            Robot::PlanarQuadcopter => [
                (S, [1.0, 0.0, 0.0]),
                (S, [0.0, 0.0, 1.0]),
                (H, [0.0, 1.0, 0.0]),
            ],
        }
    }

    /// World coordinates of a paper-plane point `(a, b)` (third coordinate 0).
    pub fn plane_to_world(self, p: [f64; 2]) -> [f64; 3] {
        match self {
            Robot::Unicycle | Robot::DiffDrive => [p[0], p[1], 0.0],
            Robot::PlanarQuadcopter => [p[0], 0.0, p[1]],
        }
    }

    /// Paper-plane coordinates of a world point.
    pub fn world_to_plane(self, w: [f64; 3]) -> [f64; 2] {
        match self {
            Robot::Unicycle | Robot::DiffDrive => [w[0], w[1]],
            Robot::PlanarQuadcopter => [w[0], w[2]],
        }
    }

    /// World axis normal to the paper plane (obstacle cylinder axis; also the axis
    /// of the heading / pitch hinge, so a positive torque about it increases θ).
    pub fn plane_normal(self) -> [f64; 3] {
        match self {
            Robot::Unicycle | Robot::DiffDrive => [0.0, 0.0, 1.0],
            Robot::PlanarQuadcopter => [0.0, 1.0, 0.0],
        }
    }
}

/// A circular obstacle of the loaded model (a geom named `obstacle*`).
#[derive(Debug, Clone, PartialEq)]
pub struct Obstacle {
    /// Geom name.
    pub name: String,
    /// Geom id in the model.
    pub geom_id: usize,
    /// Centre in the paper's plane (m).
    pub centre: [f64; 2],
    /// Radius (m): the cylinder's (or sphere's) radius.
    pub radius_m: f64,
}

/// Geometric primitive of a geom (MuJoCo's `mjtGeom`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GeomShape {
    /// Infinite plane; `size` = (half-x, half-y for rendering, grid spacing).
    Plane,
    /// Height field.
    HeightField,
    /// Sphere; `size[0]` = radius.
    Sphere,
    /// Capsule; `size` = (radius, half-length).
    Capsule,
    /// Ellipsoid; `size` = semi-axes.
    Ellipsoid,
    /// Cylinder along its local z; `size` = (radius, half-height).
    Cylinder,
    /// Box; `size` = half-extents.
    Box,
    /// Mesh.
    Mesh,
    /// Signed distance field or anything else.
    Other,
}

impl GeomShape {
    fn from_mj(t: MjtGeomBase) -> Self {
        match t {
            MjtGeomBase::mjGEOM_PLANE => GeomShape::Plane,
            MjtGeomBase::mjGEOM_HFIELD => GeomShape::HeightField,
            MjtGeomBase::mjGEOM_SPHERE => GeomShape::Sphere,
            MjtGeomBase::mjGEOM_CAPSULE => GeomShape::Capsule,
            MjtGeomBase::mjGEOM_ELLIPSOID => GeomShape::Ellipsoid,
            MjtGeomBase::mjGEOM_CYLINDER => GeomShape::Cylinder,
            MjtGeomBase::mjGEOM_BOX => GeomShape::Box,
            MjtGeomBase::mjGEOM_MESH => GeomShape::Mesh,
            _ => GeomShape::Other,
        }
    }
}

/// Static description of one geom, for drawing the scene.
#[derive(Debug, Clone, PartialEq)]
pub struct GeomInfo {
    /// Geom id.
    pub id: usize,
    /// Name, if the MJCF gives one.
    pub name: Option<String>,
    /// Primitive type.
    pub shape: GeomShape,
    /// MuJoCo's geom-specific size parameters (see [`GeomShape`]).
    pub size: [f64; 3],
    /// Colour (linear RGBA in `[0, 1]`).
    pub rgba: [f32; 4],
    /// Part of the robot body.
    pub is_robot: bool,
    /// One of the obstacles.
    pub is_obstacle: bool,
    /// Takes part in collisions (`contype` or `conaffinity` non-zero).
    pub collides: bool,
    /// For a realised twin (a non-colliding geom named `realised_<obstacle name>`, see
    /// [`SharedModel::from_xml_str_realised`]): the index of its obstacle.
    pub realised_of: Option<usize>,
}

/// Velocity-servo lag time constants of the unicycle's actuators: a step in the
/// commanded velocity is followed as `1 − e^{−t/τ}` (without force saturation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoLag {
    /// `τ = m / kv` of `vx` and `vy` (s).
    pub translation_secs: f64,
    /// `τ = I_zz / kv` of `omega` (s).
    pub yaw_secs: f64,
}

/// Indices resolved once at load time.
#[derive(Debug)]
pub(crate) struct Layout {
    pub(crate) kind: Robot,
    pub(crate) robot_body: usize,
    pub(crate) qpos_adr: [usize; 3],
    pub(crate) dof_adr: [usize; 3],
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
    /// The diff-drive's wheels and parameters (`None` for the other kinds).
    pub(crate) diffdrive: Option<super::diffdrive::DiffDriveLayout>,
}

#[derive(Debug)]
struct Inner {
    model: Arc<MjModel>,
    source_name: String,
    layout: Layout,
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
    /// Loads the MJCF file at `path` and detects the robot kind from its actuators
    /// (`thrust_r` → planar quadcopter, `vx` → unicycle).
    ///
    /// # Errors
    /// [`SimError::Load`] with the path and MuJoCo's message for a malformed file; see
    /// [`SharedModel::from_model`] for validation errors.
    pub fn from_path(path: impl AsRef<Path>) -> Result<Self, SimError> {
        let path = path.as_ref();
        let source_name = path.display().to_string();
        let model = MjModel::from_xml(path).map_err(|e| load_error(&source_name, e))?;
        Self::from_model(model, source_name, None)
    }

    /// Loads the MJCF file at `path` as the given robot `kind` (no detection).
    ///
    /// # Errors
    /// As [`SharedModel::from_path`].
    pub fn from_path_with_kind(path: impl AsRef<Path>, kind: Robot) -> Result<Self, SimError> {
        let path = path.as_ref();
        let source_name = path.display().to_string();
        let model = MjModel::from_xml(path).map_err(|e| load_error(&source_name, e))?;
        Self::from_model(model, source_name, Some(kind))
    }

    /// Loads the MJCF file at `path` with its obstacles replaced by `obstacles` (see
    /// [`place_obstacles`]). The text is parsed from memory, so the file must not
    /// reference other files by relative path (the shipped models do not).
    ///
    /// # Errors
    /// [`SimError::Io`] if the file cannot be read, the errors of [`place_obstacles`], and
    /// those of [`SharedModel::from_spec`].
    pub fn from_path_with_obstacles(
        path: impl AsRef<Path>,
        obstacles: &[ObstacleSpec],
    ) -> Result<Self, SimError> {
        let (spec, source_name) = read_with_obstacles(path.as_ref(), obstacles)?;
        Self::from_spec(spec, &source_name, None)
    }

    /// Compiles an edited `mjSpec` (e.g. after [`place_obstacles`]); `source_name` labels
    /// errors. `kind` forces the robot kind (`None` detects it).
    ///
    /// # Errors
    /// [`SimError::Load`] with `source_name` and MuJoCo's message; validation errors as
    /// [`SharedModel::from_model`].
    pub fn from_spec(
        mut spec: MjSpec,
        source_name: &str,
        kind: Option<Robot>,
    ) -> Result<Self, SimError> {
        let model = spec.compile().map_err(|e| spec_error(source_name, e))?;
        Self::from_model(model, source_name.to_string(), kind)
    }

    /// Loads MJCF text; `source_name` labels errors. `kind` forces the robot kind
    /// (`None` detects it).
    ///
    /// # Errors
    /// [`SimError::Load`] with `source_name` and MuJoCo's message; validation errors as
    /// [`SharedModel::from_model`].
    pub fn from_xml_str(
        xml: &str,
        source_name: &str,
        kind: Option<Robot>,
    ) -> Result<Self, SimError> {
        let model = MjModel::from_xml_string(xml).map_err(|e| load_error(source_name, e))?;
        Self::from_model(model, source_name.to_string(), kind)
    }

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
        let kind = match kind {
            Some(k) => k,
            None => detect_kind(&model, &source_name)?,
        };
        let layout = build_layout(&model, &source_name, kind)?;
        let shared = Self {
            inner: Arc::new(Inner {
                model: Arc::new(model),
                source_name,
                layout,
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
        let layout = build_layout(&model, &source_name, kind)?;
        let nominal_quad = match kind {
            Robot::PlanarQuadcopter => Some(nominal.quadcopter_params()?),
            _ => None,
        };
        Ok(Self {
            inner: Arc::new(Inner {
                model: Arc::new(model),
                source_name,
                layout,
                nominal_quad,
            }),
        })
    }

    /// A fresh plant (its own `MjData`) at the model's initial state.
    ///
    /// # Errors
    /// [`SimError::Allocation`] if MuJoCo cannot allocate the data.
    pub fn spawn(&self) -> Result<Plant, SimError> {
        Plant::new(self.clone())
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
        self.inner.layout.kind
    }

    pub(crate) fn layout(&self) -> &Layout {
        &self.inner.layout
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

    /// The obstacles (geoms named `obstacle*`), in geom order.
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.inner.layout.obstacles
    }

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
            let root = self.inner.layout.robot_body;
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
                GeomShape::Box => g.size.iter().map(|v| v * v).sum::<f64>().sqrt(),
                _ => g.size[0],
            })
            .fold(0.0, f64::max)
    }

    /// Static description of every geom, indexed by geom id.
    pub fn geoms(&self) -> &[GeomInfo] {
        &self.inner.layout.geoms
    }

    /// Actuator control ranges `(lo, hi)` in input order.
    pub fn control_range(&self) -> (&[f64], &[f64]) {
        (&self.inner.layout.ctrl_lo, &self.inner.layout.ctrl_hi)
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

    /// Unicycle input bounds read from the actuators' `ctrlrange` (`vx`, `vy`, `omega`).
    ///
    /// # Errors
    /// [`SimError::WrongKind`] for a quadcopter model; [`SimError::Params`] for empty ranges.
    pub fn unicycle_params(&self) -> Result<UnicycleParams, SimError> {
        if self.kind() != Robot::Unicycle {
            return Err(self.wrong_kind(Robot::Unicycle));
        }
        let l = &self.inner.layout;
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
        let l = &self.inner.layout;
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
        let l = &self.inner.layout;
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

        // Rotor sites: positions along body x, no rotation (gear acts in the site frame).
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

        // Thrust actuators: gear along site z, unit gain, no bias, ctrlrange [0, T_max].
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
        match &self.inner.layout.diffdrive {
            Some(d) => Ok(d.params),
            None => Err(self.wrong_kind(Robot::DiffDrive)),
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

/// Rotation matrix (row-major) of a unit quaternion `(w, x, y, z)` (MuJoCo's order).
pub(crate) fn quat_to_mat(q: [f64; 4]) -> [[f64; 3]; 3] {
    let [w, x, y, z] = q;
    let r = nalgebra::UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(w, x, y, z))
        .to_rotation_matrix();
    let m = r.matrix();
    std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]))
}

/// Moment of inertia of `body` about the body-frame unit `axis` through its centre of mass:
/// `aᵀ R diag(I) Rᵀ a` with `R` the principal axes (`body_iquat`).
fn inertia_about(m: &MjModel, body: usize, axis: [f64; 3]) -> f64 {
    let r = quat_to_mat(m.body_iquat()[body]);
    let diag = m.body_inertia()[body];
    (0..3)
        .map(|k| {
            let proj: f64 = (0..3).map(|i| r[i][k] * axis[i]).sum();
            diag[k] * proj * proj
        })
        .sum()
}

fn detect_kind(model: &MjModel, source_name: &str) -> Result<Robot, SimError> {
    if model
        .name_to_id(MjtObjBase::mjOBJ_ACTUATOR, "thrust_r")
        .is_some()
    {
        Ok(Robot::PlanarQuadcopter)
    } else if model.name_to_id(MjtObjBase::mjOBJ_ACTUATOR, "vx").is_some() {
        Ok(Robot::Unicycle)
    } else if model
        .name_to_id(MjtObjBase::mjOBJ_ACTUATOR, "wheel_l")
        .is_some()
    {
        Ok(Robot::DiffDrive)
    } else {
        Err(SimError::UnknownRobot {
            source_name: source_name.to_string(),
        })
    }
}

fn build_layout(model: &MjModel, source_name: &str, kind: Robot) -> Result<Layout, SimError> {
    let missing = |element, name: &str| SimError::Missing {
        source_name: source_name.to_string(),
        element,
        name: name.to_string(),
        kind: kind.label(),
    };
    let invalid = |element, name: &str, problem: String| SimError::Invalid {
        source_name: source_name.to_string(),
        element,
        name: name.to_string(),
        problem,
    };

    // Joints: x, y, theta on one body, with the types and axes the analytic model assumes
    // (the diff-drive: a free joint and two wheel hinges).
    let mut qpos_adr = [0; 3];
    let mut dof_adr = [0; 3];
    let mut robot_body = None;
    let mut diffdrive = None;
    if kind == Robot::DiffDrive {
        let (d, q, v) = super::diffdrive::build(model, source_name)?;
        robot_body = Some(d.body);
        qpos_adr = q;
        dof_adr = v;
        diffdrive = Some(d);
    }
    let generic_joints = if kind == Robot::DiffDrive {
        Vec::new()
    } else {
        kind.joints().into_iter().zip(kind.joint_spec()).collect()
    };
    for (i, (name, (jtype, axis))) in generic_joints.into_iter().enumerate() {
        let j = model
            .name_to_id(MjtObjBase::mjOBJ_JOINT, name)
            .ok_or_else(|| missing("joint", name))?;
        if model.jnt_type()[j] != jtype {
            let expected = if jtype == MjtJoint::mjJNT_SLIDE {
                "slide"
            } else {
                "hinge"
            };
            return Err(invalid(
                "joint",
                name,
                format!("must be a {expected} joint"),
            ));
        }
        let a = model.jnt_axis()[j];
        if (0..3).any(|k| (a[k] - axis[k]).abs() > GEOMETRY_TOL) {
            return Err(invalid(
                "joint",
                name,
                format!("axis {a:?} must be {axis:?}"),
            ));
        }
        let body = model.jnt_bodyid()[j] as usize;
        match robot_body {
            None => robot_body = Some(body),
            Some(b) if b != body => {
                return Err(invalid(
                    "joint",
                    name,
                    "must be on the same body as joint `x`".into(),
                ))
            }
            Some(_) => {}
        }
        qpos_adr[i] = model.jnt_qposadr()[j] as usize;
        dof_adr[i] = model.jnt_dofadr()[j] as usize;
    }
    let robot_body = robot_body.ok_or_else(|| missing("joint", "x"))?;
    if kind != Robot::DiffDrive && model.body_jntnum()[robot_body] != 3 {
        return Err(invalid(
            "body",
            model
                .id_to_name(MjtObjBase::mjOBJ_BODY, robot_body)
                .unwrap_or("<robot>"),
            "must have exactly the joints x, y, theta".into(),
        ));
    }

    // Actuators in input order, with finite control ranges.
    let mut actuators = Vec::new();
    let mut ctrl_lo = Vec::new();
    let mut ctrl_hi = Vec::new();
    for &name in kind.actuators() {
        let a = model
            .name_to_id(MjtObjBase::mjOBJ_ACTUATOR, name)
            .ok_or_else(|| missing("actuator", name))?;
        let range = model.actuator_ctrlrange()[a];
        if !model.actuator_ctrllimited()[a]
            || range[0] >= range[1]
            || !range.iter().all(|v| v.is_finite())
        {
            return Err(invalid(
                "actuator",
                name,
                "needs a ctrlrange lo < hi".into(),
            ));
        }
        actuators.push(a);
        ctrl_lo.push(range[0]);
        ctrl_hi.push(range[1]);
    }
    if kind == Robot::Unicycle && model.name_to_id(MjtObjBase::mjOBJ_SITE, "base").is_none() {
        return Err(missing("site", "base"));
    }
    for name in match kind {
        Robot::Unicycle | Robot::DiffDrive => &[][..],
        Robot::PlanarQuadcopter => &["rotor_r", "rotor_l"][..],
    } {
        if model.name_to_id(MjtObjBase::mjOBJ_SITE, name).is_none() {
            return Err(missing("site", name));
        }
    }

    // Geoms and obstacles.
    let ngeom = model.ngeom() as usize;
    let mut geoms = Vec::with_capacity(ngeom);
    let mut obstacles = Vec::new();
    let mut geom_obstacle = Vec::with_capacity(ngeom);
    let normal = kind.plane_normal();
    for g in 0..ngeom {
        let name = model
            .id_to_name(MjtObjBase::mjOBJ_GEOM, g)
            .map(str::to_string);
        let shape = GeomShape::from_mj(model.geom_type()[g]);
        let body = model.geom_bodyid()[g] as usize;
        // The robot is its body and every body below it (the diff-drive's wheels).
        let mut on_robot = body == robot_body;
        let mut b = body;
        while !on_robot && b != 0 {
            b = model.body_parentid()[b] as usize;
            on_robot = b == robot_body;
        }
        let is_obstacle = name.as_deref().is_some_and(|n| n.starts_with("obstacle"));
        let mut obstacle_index = None;
        if let (true, Some(n)) = (is_obstacle, name.as_deref()) {
            if body != 0 {
                return Err(invalid(
                    "geom",
                    n,
                    "obstacles must be static geoms of the world body".into(),
                ));
            }
            let r = quat_to_mat(model.geom_quat()[g]);
            let axis_dot = (0..3).map(|i| r[i][2] * normal[i]).sum::<f64>().abs();
            match shape {
                GeomShape::Sphere => {}
                GeomShape::Cylinder if (axis_dot - 1.0).abs() < 1e-6 => {}
                _ => {
                    return Err(invalid(
                        "geom",
                        n,
                        format!("obstacles must be spheres or cylinders with axis {normal:?}"),
                    ))
                }
            }
            obstacle_index = Some(obstacles.len());
            obstacles.push(Obstacle {
                name: n.to_string(),
                geom_id: g,
                centre: kind.world_to_plane(model.geom_pos()[g]),
                radius_m: model.geom_size()[g][0],
            });
        }
        geom_obstacle.push(obstacle_index);
        geoms.push(GeomInfo {
            id: g,
            name,
            shape,
            size: model.geom_size()[g],
            rgba: model.geom_rgba()[g],
            is_robot: on_robot,
            is_obstacle,
            collides: model.geom_contype()[g] != 0 || model.geom_conaffinity()[g] != 0,
            realised_of: None,
        });
    }
    let realised_twins = super::realise::find_twins(model, &obstacles, &mut geoms, &invalid)?;
    let robot_collision_geoms = geoms
        .iter()
        .filter(|g| g.is_robot && g.collides)
        .map(|g| g.id)
        .collect();

    Ok(Layout {
        kind,
        robot_body,
        qpos_adr,
        dof_adr,
        actuators,
        ctrl_lo,
        ctrl_hi,
        geom_obstacle,
        obstacles,
        geoms,
        realised_twins,
        robot_collision_geoms,
        diffdrive,
    })
}

/// Parses the MJCF file at `path` into a spec and places the obstacles:
/// `(spec, source name)`.
pub(super) fn read_with_obstacles(
    path: &Path,
    obstacles: &[ObstacleSpec],
) -> Result<(MjSpec, String), SimError> {
    let source_name = path.display().to_string();
    let xml = std::fs::read_to_string(path).map_err(|source| SimError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut spec = parse_spec(&xml, &source_name)?;
    place_obstacles(&mut spec, obstacles, &source_name)?;
    Ok((spec, source_name))
}
