//! MuJoCo physics plant (feature `mujoco`): the robots of the paper as MJCF models.
//!
//! - [`SharedModel`] loads and validates one MJCF model (an `Arc<MjModel>` plus the
//!   indices of the robot's joints, actuators, sites and obstacle geoms) and reads the
//!   analytic-model parameters from it ([`SharedModel::unicycle_params`],
//!   [`SharedModel::quadcopter_params`]). It is cheap to clone and `Send + Sync`: spawn one
//!   [`Plant`] per rollout / worker thread with [`SharedModel::spawn`].
//! - [`Plant`] owns one `MjData`: reset to a controller state, read the controller's state
//!   vector, write clamped controls, step with substeps, report obstacle contacts, apply
//!   wind-gust wrenches, expose the scene's geoms for recorders.
//! - Realised uncertainty ([`realise`]): models loaded with
//!   [`ModelLoader::realised`] carry one non-colliding twin
//!   geom per obstacle; [`Plant::enable_realised_obstacles`] gives a plant its own model
//!   copy, [`Plant::set_realised_obstacle`] moves / resizes a twin per step, and
//!   [`Plant::realised_distance`] measures the robot's signed distance to it with
//!   `mj_geomDistance` (negative = physical violation of the realised obstacle).
//! - [`place_obstacles`] replaces a model's obstacle geoms in its `mjSpec` (in the world
//!   body's frame [`OBSTACLE_FRAME`], class [`OBSTACLE_CLASS`]) so scenarios can place
//!   their own obstacles; [`ModelLoader::spec`] compiles the edited spec.
//!
//! Robot conventions (see `models/*.xml`):
//!
//! | kind | joints (qpos) | actuators (ctrl) | controller state |
//! |---|---|---|---|
//! | [`Robot::Unicycle`] | slide `x`, slide `y`, hinge `theta` (z) | `vx`, `vy`, `omega` (velocity servos, site `base`) | `(x, y, θ)` |
//! | [`Robot::DiffDrive`] | free joint `root`, hinges `wheel_l`, `wheel_r` | `wheel_l`, `wheel_r` (velocity servos; the input `(v, ω)` is written as wheel speeds) | look-ahead `(q_x, q_y, θ)` |
//! | [`Robot::PlanarQuadcopter`] | slide `x`, slide `y` (world z), hinge `theta` (world y) | `thrust_r`, `thrust_l` (motors, sites `rotor_r`, `rotor_l`) | `(x, y, θ, ẋ, ẏ, θ̇)` |
//!
//! The "plane" of the paper is MuJoCo's x–y plane for the unicycle and x–z plane for the
//! quadcopter; obstacle centres and planar forces are given in paper coordinates.

mod diffdrive;
mod error;
mod geometry;
pub mod mismatch;
pub mod mjcf;
mod model;
mod obstacles;
mod plant;
pub mod realise;

pub mod episode;

pub use error::SimError;
pub use geometry::{GeomInfo, GeomMesh, GeomType, Obstacle};
pub use mjcf::{
    GeomDistance, MjcfError, MjcfModel, MjcfOptions, PointKind, RobotGeomSet, SiteDisc,
};
pub use model::{ModelLoader, Robot, ServoLag, SharedModel};
pub use obstacles::{
    obstacle_half_height, parse_spec, parse_spec_file, place_boxes, place_geometry,
    place_obstacles, place_obstacles_with, place_spheres, place_walls, BoxObstacleSpec,
    ObstacleSpec, SphereObstacleSpec, WallObstacleSpec, MAX_MJCF_BYTES, OBSTACLE_CLASS,
    OBSTACLE_CONTACT_BITS, OBSTACLE_FRAME, WALL_HALF_THICKNESS_M,
};
pub use plant::{ControlReport, GeomView, ObstacleContact, Plant, StepReport};
pub use realise::{
    additive_realised_radius, RealisedObstacle, MIN_TWIN_RADIUS_M, QUERY_CCD_ITERATIONS,
    QUERY_CCD_TOLERANCE, REALISED_BODY, REALISED_GROUP, REALISED_PREFIX, REALISED_RGBA,
};

/// Re-export of the MuJoCo model type the plant is built on.
pub use mujoco_rs::prelude::MjModel;

/// Keeps MuJoCo's warnings on the console and out of `MUJOCO_LOG.TXT`, which its
/// default handler otherwise appends to in the working directory (a user's
/// checkout, a batch's folder). drcbf reports what matters itself (a diverged
/// simulation is [`SimError::Unstable`]).
///
/// Call it once at program start, before any model exists and before other
/// threads run: MuJoCo's handler configuration is a process global.
pub fn keep_mujoco_log_off_disk() {
    use mujoco_rs::wrappers::mj_logging::{log_config, set_log_config};
    // SAFETY: the caller runs this before any MuJoCo object exists and before any
    // other thread starts (the function's documented contract), so nothing reads
    // the global configuration while it changes.
    unsafe { set_log_config(log_config().with_logto_file(false)) }
}
