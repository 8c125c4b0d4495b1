//! Errors of the MuJoCo plant.

use std::path::PathBuf;

use thiserror::Error;

use drcbf_core::dynamics::DynamicsError;

/// Everything that can go wrong loading, validating or stepping a MuJoCo plant.
#[derive(Debug, Error)]
pub enum SimError {
    /// The MJCF file could not be read (only when obstacles are injected: MuJoCo reads
    /// the file itself otherwise).
    #[error("cannot read MJCF file {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// MuJoCo rejected the model; `message` is MuJoCo's own.
    #[error("MuJoCo failed to load {source_name}: {message}")]
    Load {
        /// The file path (or the label of an in-memory model).
        source_name: String,
        /// MuJoCo's error message.
        message: String,
    },
    /// The model lacks an element the robot kind requires.
    #[error("model {source_name}: missing {element} `{name}` required by the {kind}")]
    Missing {
        /// The file path or label.
        source_name: String,
        /// `joint`, `actuator`, `site`, …
        element: &'static str,
        /// The required name.
        name: String,
        /// The robot kind, human-readable.
        kind: &'static str,
    },
    /// An element exists but does not fit the analytic model.
    #[error("model {source_name}: {element} `{name}` {problem}")]
    Invalid {
        /// The file path or label.
        source_name: String,
        /// `joint`, `actuator`, `site`, `body`, `geom`, `option`, …
        element: &'static str,
        /// The element's name.
        name: String,
        /// What is wrong with it.
        problem: String,
    },
    /// Neither actuator `thrust_r` nor `vx` exists, so the robot kind is unknown.
    #[error(
        "model {source_name}: cannot detect the robot kind (no actuator `thrust_r` for a planar quadcopter nor `vx` for a unicycle)"
    )]
    UnknownRobot {
        /// The file path or label.
        source_name: String,
    },
    /// Parameters for one robot kind were requested from a model of the other.
    #[error("model {source_name} is a {actual}, not a {requested}")]
    WrongKind {
        /// The file path or label.
        source_name: String,
        /// What the model is.
        actual: &'static str,
        /// What was asked for.
        requested: &'static str,
    },
    /// A state or control vector of the wrong length.
    #[error("{what} has length {got}, expected {expected}")]
    Length {
        /// `state` or `control`.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Given length.
        got: usize,
    },
    /// A non-finite number in an input, or in the simulated state.
    #[error("non-finite {what} (component {index}) at t = {time_secs} s")]
    NonFinite {
        /// `state`, `control`, `force`, `torque`, `simulated state`.
        what: &'static str,
        /// Offending component.
        index: usize,
        /// Simulation time.
        time_secs: f64,
    },
    /// MuJoCo flagged the simulation as unstable (and reset its data).
    #[error("MuJoCo reported {warning} at t = {time_secs} s: the simulation diverged")]
    Unstable {
        /// The warning (`bad qacc`, …).
        warning: &'static str,
        /// Simulation time.
        time_secs: f64,
    },
    /// A control period that is not a positive multiple of the timestep.
    #[error("control period {period_secs} s is not a positive integer multiple of the timestep {timestep_secs} s")]
    Period {
        /// Requested period.
        period_secs: f64,
        /// Model timestep.
        timestep_secs: f64,
    },
    /// An obstacle that cannot be injected.
    #[error("obstacle `{name}`: {problem}")]
    BadObstacle {
        /// Obstacle name.
        name: String,
        /// What is wrong.
        problem: String,
    },
    /// The model lacks what obstacles are placed with (the world body's frame
    /// `obstacle_plane`, the default class `obstacle`).
    #[error("model {source_name}: {what} not found, cannot place obstacles")]
    MissingObstacleFrame {
        /// The file path or label.
        source_name: String,
        /// What is missing.
        what: &'static str,
    },
    /// MuJoCo could not allocate its data.
    #[error("MuJoCo could not allocate data for {source_name}")]
    Allocation {
        /// The file path or label.
        source_name: String,
    },
    /// Realised obstacles were requested from a model without realised twins (load it
    /// with [`ModelLoader::realised`](crate::ModelLoader::realised)).
    #[error("model {source_name} has no realised obstacle twins (load it with `ModelLoader::realised(true)`)")]
    NoRealisedTwins {
        /// The file path or label.
        source_name: String,
    },
    /// A realised-obstacle call before [`Plant::enable_realised_obstacles`](super::Plant::enable_realised_obstacles).
    #[error(
        "realised obstacles are not enabled on this plant (call enable_realised_obstacles first)"
    )]
    RealisedDisabled,
    /// An obstacle index out of range.
    #[error("obstacle index {index} out of range ({count} obstacles)")]
    ObstacleIndex {
        /// The index given.
        index: usize,
        /// Number of obstacles.
        count: usize,
    },
    /// The robot has no colliding geom to measure distances from.
    #[error("model {source_name}: the robot has no colliding geom to measure distances from")]
    NoRobotGeoms {
        /// The file path or label.
        source_name: String,
    },
    /// A MuJoCo call through mujoco-rs failed (`call` names it, `message` is the wrapper's).
    #[error("MuJoCo {call} failed: {message}")]
    MuJoCo {
        /// The call, e.g. `mj_geomDistance`.
        call: &'static str,
        /// The error message.
        message: String,
    },
    /// The parameters read from the model are not physical.
    #[error(transparent)]
    Params(#[from] DynamicsError),
}
