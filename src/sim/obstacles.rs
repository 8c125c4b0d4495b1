//! Injecting obstacle geoms into MJCF text before loading.

use super::SimError;

/// Start of the replaceable obstacle block in a model file.
pub const OBSTACLES_BEGIN: &str = "<!-- OBSTACLES BEGIN -->";
/// End of the replaceable obstacle block in a model file.
pub const OBSTACLES_END: &str = "<!-- OBSTACLES END -->";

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

/// Replaces the text between [`OBSTACLES_BEGIN`] and [`OBSTACLES_END`] in `xml` by one
/// geom per obstacle: `<geom name=… class="obstacle" pos="x y 0" size="r"/>`.
///
/// The block must sit where the plane coordinates `(x, y, 0)` and the geom's z axis mean
/// what the robot needs (the shipped models put it inside a `<frame>`: lifted for the
/// unicycle, rotated onto the x–z plane for the quadcopter); the `obstacle` default class
/// supplies type, half-height, contact bits and colour. `source_name` labels errors.
///
/// # Errors
/// [`SimError::MissingMarker`] without both markers in order; [`SimError::BadObstacle`]
/// for a name outside `[A-Za-z0-9_.-]`, a name not starting with `obstacle`, a duplicate
/// name, a non-finite centre or a radius that is not finite and > 0.
pub fn inject_obstacles(
    xml: &str,
    obstacles: &[ObstacleSpec],
    source_name: &str,
) -> Result<String, SimError> {
    let missing = |marker| SimError::MissingMarker {
        source_name: source_name.to_string(),
        marker,
    };
    let begin = xml.find(OBSTACLES_BEGIN).ok_or(missing(OBSTACLES_BEGIN))?;
    let body_start = begin + OBSTACLES_BEGIN.len();
    let end = xml[body_start..]
        .find(OBSTACLES_END)
        .map(|i| body_start + i)
        .ok_or(missing(OBSTACLES_END))?;

    let mut block = String::from("\n");
    for (i, o) in obstacles.iter().enumerate() {
        let bad = |problem: &str| SimError::BadObstacle {
            name: o.name.clone(),
            problem: problem.to_string(),
        };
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
        if obstacles[..i].iter().any(|p| p.name == o.name) {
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
        // `{:?}` prints f64 with round-trip precision.
        block.push_str(&format!(
            "      <geom name=\"{}\" class=\"obstacle\" pos=\"{:?} {:?} 0\" size=\"{:?}\"/>\n",
            o.name, o.centre[0], o.centre[1], o.radius_m
        ));
    }
    block.push_str("      ");
    Ok(format!("{}{}{}", &xml[..body_start], block, &xml[end..]))
}
