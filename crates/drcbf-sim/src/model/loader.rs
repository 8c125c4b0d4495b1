//! Loading a model: from a file, MJCF text or an edited spec, with the
//! scenario's obstacles and realised twins, through one builder.

use super::*;
use crate::realise::{compile_with_twins, edit_error};

/// Where a model's MJCF comes from.
enum Source {
    Path(std::path::PathBuf),
    Xml { text: String, source_name: String },
    Spec { spec: MjSpec, source_name: String },
}

/// Builds a [`SharedModel`]: pick the source, then optionally the robot kind, the
/// obstacles and realised twins, then [`build`](Self::build).
///
/// ```no_run
/// use drcbf_sim::{ModelLoader, Robot};
/// # fn main() -> Result<(), drcbf_sim::SimError> {
/// let model = ModelLoader::path("models/unicycle.xml")
///     .kind(Robot::Unicycle)
///     .realised(true)
///     .build()?;
/// # let _ = model; Ok(()) }
/// ```
///
/// * **kind**: `None` (the default) detects the robot from its actuators (`thrust_r` →
///   planar quadcopter, `vx` → unicycle, the wheel servos → differential drive).
/// * **obstacles**: replaces the model's obstacle geoms (see [`place_obstacles`]); a file
///   is parsed by MuJoCo from its path, so its includes resolve against its folder.
/// * **realised**: one realised twin geom per obstacle (see [`crate::realise`]):
///   non-colliding, massless, on an added static body `realised_obstacles`. Physics is
///   unchanged; plants spawned from it can
///   [`enable_realised_obstacles`](crate::Plant::enable_realised_obstacles).
pub struct ModelLoader {
    source: Source,
    kind: Option<Robot>,
    obstacles: Option<Vec<ObstacleSpec>>,
    obstacle_names: Option<Vec<String>>,
    realised: bool,
}

impl ModelLoader {
    fn new(source: Source) -> Self {
        Self {
            source,
            kind: None,
            obstacles: None,
            obstacle_names: None,
            realised: false,
        }
    }

    /// The MJCF file at `path` (errors name the path).
    pub fn path(path: impl AsRef<Path>) -> Self {
        Self::new(Source::Path(path.as_ref().to_path_buf()))
    }

    /// MJCF text; `source_name` labels errors.
    pub fn xml(text: &str, source_name: &str) -> Self {
        Self::new(Source::Xml {
            text: text.to_owned(),
            source_name: source_name.to_owned(),
        })
    }

    /// An edited `mjSpec` (e.g. after [`place_obstacles`]); `source_name` labels errors.
    pub fn spec(spec: MjSpec, source_name: &str) -> Self {
        Self::new(Source::Spec {
            spec,
            source_name: source_name.to_owned(),
        })
    }

    /// Forces the robot kind (no detection).
    pub fn kind(self, kind: Robot) -> Self {
        self.kind_or_detect(Some(kind))
    }

    /// Forces the robot kind, or detects it for `None`.
    pub fn kind_or_detect(mut self, kind: Option<Robot>) -> Self {
        self.kind = kind;
        self
    }

    /// Replaces the model's obstacles by `obstacles` (which are then the model's
    /// obstacles, whatever their names).
    pub fn obstacles(mut self, obstacles: &[ObstacleSpec]) -> Self {
        self.obstacle_names = Some(obstacles.iter().map(|o| o.name.clone()).collect());
        self.obstacles = Some(obstacles.to_vec());
        self
    }

    /// The geoms named `names` are the model's obstacles (those a spec had placed
    /// with [`place_obstacles`]), instead of every geom whose name starts with
    /// `obstacle`.
    pub fn obstacle_names(mut self, names: &[String]) -> Self {
        self.obstacle_names = Some(names.to_vec());
        self
    }

    /// Adds (or not) one realised twin geom per obstacle.
    pub fn realised(mut self, realised: bool) -> Self {
        self.realised = realised;
        self
    }

    /// Loads, edits, compiles and validates the model.
    ///
    /// # Errors
    /// [`SimError::Io`] if a file cannot be read (with obstacles); [`SimError::Load`] with
    /// the source name and MuJoCo's message for malformed MJCF or a rejected edit (e.g. a
    /// name `realised_*` already taken); the errors of [`place_obstacles`]; validation
    /// errors as [`SharedModel::from_model`].
    pub fn build(self) -> Result<SharedModel, SimError> {
        let Self {
            source,
            kind,
            obstacles,
            obstacle_names,
            realised,
        } = self;
        let names = obstacle_names.as_deref();
        let (spec, source_name) = match (source, obstacles) {
            (Source::Path(path), None) => {
                let source_name = path.display().to_string();
                if !realised {
                    // From the file itself, so relative includes resolve.
                    let model =
                        MjModel::from_xml(&path).map_err(|e| load_error(&source_name, e))?;
                    return SharedModel::from_model_with_obstacles(model, source_name, kind, names);
                }
                let spec = MjSpec::from_xml(&path).map_err(|e| edit_error(&source_name, e))?;
                (spec, source_name)
            }
            (Source::Path(path), Some(obstacles)) => read_with_obstacles(&path, &obstacles)?,
            (Source::Xml { text, source_name }, None) => {
                if !realised {
                    let model =
                        MjModel::from_xml_string(&text).map_err(|e| load_error(&source_name, e))?;
                    return SharedModel::from_model_with_obstacles(model, source_name, kind, names);
                }
                let spec =
                    MjSpec::from_xml_string(&text).map_err(|e| edit_error(&source_name, e))?;
                (spec, source_name)
            }
            (Source::Xml { text, source_name }, Some(obstacles)) => {
                let mut spec = parse_spec(&text, &source_name)?;
                place_obstacles(&mut spec, &obstacles, &source_name)?;
                (spec, source_name)
            }
            (
                Source::Spec {
                    mut spec,
                    source_name,
                },
                obstacles,
            ) => {
                if let Some(obstacles) = obstacles {
                    place_obstacles(&mut spec, &obstacles, &source_name)?;
                }
                (spec, source_name)
            }
        };
        let model = if realised {
            compile_with_twins(spec, &source_name)?
        } else {
            let mut spec = spec;
            spec.compile().map_err(|e| spec_error(&source_name, e))?
        };
        SharedModel::from_model_with_obstacles(model, source_name, kind, names)
    }
}

impl SharedModel {
    /// Loads the MJCF file at `path`, detecting the robot kind: shorthand for
    /// `ModelLoader::path(path).build()` ([`ModelLoader`] for the other sources and
    /// options).
    ///
    /// # Errors
    /// As [`ModelLoader::build`].
    pub fn from_path(path: impl AsRef<Path>) -> Result<Self, SimError> {
        ModelLoader::path(path).build()
    }
}

/// Parses the MJCF file at `path` (by MuJoCo, so its includes resolve against its
/// folder) into a spec and places the obstacles: `(spec, source name)`.
fn read_with_obstacles(
    path: &Path,
    obstacles: &[ObstacleSpec],
) -> Result<(MjSpec, String), SimError> {
    let source_name = path.display().to_string();
    let mut spec = crate::obstacles::parse_spec_file(path)?;
    place_obstacles(&mut spec, obstacles, &source_name)?;
    Ok((spec, source_name))
}
