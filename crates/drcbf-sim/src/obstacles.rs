//! Placing obstacle geoms in a model's `mjSpec` before compiling.

use mujoco_rs::prelude::{FrameChild, MjEditError, MjSpec, SpecElement, SpecItem, SpecObject};

use super::SimError;

/// Name of the `<frame>` on the world body that obstacles are placed in.
pub const OBSTACLE_FRAME: &str = "obstacle_plane";
/// Default class that supplies the obstacles' type, half-height, contact bits and colour.
pub const OBSTACLE_CLASS: &str = "obstacle";

/// A circular obstacle to place, in the paper's plane coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct ObstacleSpec {
    /// Geom name; letters, digits, `_`, `-` and `.` only. Names starting with
    /// `obstacle` are recognised as obstacles when the model is loaded.
    pub name: String,
    /// Centre `(x, y)` in the paper's plane (m).
    pub centre: [f64; 2],
    /// Radius (m), > 0.
    pub radius_m: f64,
}

impl ObstacleSpec {
    /// Obstacle `obstacle_<index>` at `centre` with `radius_m`.
    pub fn numbered(index: usize, centre: [f64; 2], radius_m: f64) -> Self {
        Self {
            name: format!("obstacle_{index}"),
            centre,
            radius_m,
        }
    }
}

/// Parses MJCF text into a spec to edit (e.g. with [`place_obstacles`]); `source_name`
/// labels errors.
///
/// # Errors
/// [`SimError::Load`] with `source_name` and MuJoCo's message.
pub fn parse_spec(xml: &str, source_name: &str) -> Result<MjSpec, SimError> {
    MjSpec::from_xml_string(xml).map_err(|e| spec_error(source_name, e))
}

/// A spec error as [`SimError::Load`] with MuJoCo's own message (as loading the text
/// directly reports it).
pub(super) fn spec_error(source_name: &str, e: MjEditError) -> SimError {
    let message = match e {
        MjEditError::ParseFailed(m) | MjEditError::CompileFailed(m) => m,
        other => other.to_string(),
    };
    SimError::Load {
        source_name: source_name.to_string(),
        message,
    }
}

/// Replaces the obstacles of `spec` by one geom per obstacle: every world-body geom
/// whose name starts with `obstacle` is deleted, then each obstacle is added to the world
/// body in class [`OBSTACLE_CLASS`], at `(x, y, 0)` in frame [`OBSTACLE_FRAME`], with
/// `size[0]` = its radius (the other sizes come from the class). This is what the MJCF
/// `<geom name=… class="obstacle" pos="x y 0" size="r"/>` inside that frame gives.
///
/// The frame must sit where the plane coordinates `(x, y, 0)` and the geom's z axis mean
/// what the robot needs (the shipped models lift it for the unicycle and rotate it onto
/// the x–z plane for the quadcopter). Added geoms come after the world body's other
/// geoms, so a model whose obstacle frame holds its last world geoms keeps its geom ids.
/// `source_name` labels errors.
///
/// # Errors
/// [`SimError::MissingObstacleFrame`] without the frame or the class;
/// [`SimError::BadObstacle`] for a name outside `[A-Za-z0-9_.-]`, a name not starting
/// with `obstacle`, a duplicate name, a non-finite centre or a radius that is not finite
/// and > 0 (checked before `spec` changes), or a name MuJoCo refuses.
pub fn place_obstacles(
    spec: &mut MjSpec,
    obstacles: &[ObstacleSpec],
    source_name: &str,
) -> Result<(), SimError> {
    for (i, o) in obstacles.iter().enumerate() {
        validate(o, &obstacles[..i])?;
    }
    let missing = |what| SimError::MissingObstacleFrame {
        source_name: source_name.to_string(),
        what,
    };
    if spec.frame(OBSTACLE_FRAME).is_none() {
        return Err(missing("frame `obstacle_plane`"));
    }
    if spec.default(OBSTACLE_CLASS).is_none() {
        return Err(missing("default class `obstacle`"));
    }
    let placeholders: Vec<String> = spec
        .world_body()
        .geom_iter(false)
        .map(|g| g.name().to_string())
        .filter(|n| n.starts_with("obstacle"))
        .collect();
    for name in &placeholders {
        if let Some(g) = spec.geom_mut(name) {
            // SAFETY: each placeholder is found by its (unique) name and deleted once; no
            // handle into the spec outlives this statement.
            unsafe { g.delete() }.map_err(|e| bad_name(name, &e.to_string()))?;
        }
    }
    for o in obstacles {
        let geom = spec
            .world_body_mut()
            .add_geom_with_class(OBSTACLE_CLASS)
            .map_err(|_| missing("default class `obstacle`"))?;
        geom.set_name(&o.name)
            .map_err(|e| bad_name(&o.name, &e.to_string()))?;
        let mut size = *geom.size();
        size[0] = o.radius_m;
        geom.with_pos([o.centre[0], o.centre[1], 0.0])
            .with_size(size);
        geom.set_frame(OBSTACLE_FRAME)
            .map_err(|e| missing_frame_error(source_name, e))?;
    }
    Ok(())
}

fn bad_name(name: &str, problem: &str) -> SimError {
    SimError::BadObstacle {
        name: name.to_string(),
        problem: problem.to_string(),
    }
}

fn missing_frame_error(source_name: &str, e: MjEditError) -> SimError {
    SimError::MissingObstacleFrame {
        source_name: source_name.to_string(),
        what: if matches!(e, MjEditError::FrameParentMismatch) {
            "frame `obstacle_plane` on the world body"
        } else {
            "frame `obstacle_plane`"
        },
    }
}

/// Checks one obstacle against the rules of [`place_obstacles`]; `before` are the
/// obstacles placed ahead of it.
fn validate(o: &ObstacleSpec, before: &[ObstacleSpec]) -> Result<(), SimError> {
    let bad = |problem: &str| bad_name(&o.name, problem);
    let name_ok = !o.name.is_empty()
        && o.name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'));
    if !name_ok {
        return Err(bad("name must be non-empty and use only [A-Za-z0-9_.-]"));
    }
    if !o.name.starts_with("obstacle") {
        return Err(bad("name must start with `obstacle`"));
    }
    if before.iter().any(|p| p.name == o.name) {
        return Err(bad("duplicate name"));
    }
    if !o.centre.iter().all(|c| c.is_finite()) {
        return Err(bad(&format!("centre {:?} must be finite", o.centre)));
    }
    if !(o.radius_m.is_finite() && o.radius_m > 0.0) {
        return Err(bad(&format!(
            "radius_m = {} must be finite and > 0",
            o.radius_m
        )));
    }
    Ok(())
}
