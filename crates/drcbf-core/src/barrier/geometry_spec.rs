//! [`GeometrySpec`]: the scenario's description of a geometry barrier,
//! `h(x, w) = margin − d(q) + w` with `d` MuJoCo's signed distance between robot geoms
//! and one obstacle geom (`kind = "geometry"`, MJCF robots only). The barrier itself
//! needs MuJoCo and is built by `drcbf-sim` (`GeomDistance`); this module holds the
//! fields and their checks.

use serde::{Deserialize, Serialize};

use crate::error::ParamError;

/// Which robot geoms a geometry barrier measures: `"all"` (every collision geom of the
/// robot's moving bodies) or a list of geom names. With several, the barrier's row is
/// the nearest of them (`d = min`), non-smooth where the nearest switches.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum RobotGeoms {
    /// Geom names of the robot's MJCF.
    Named(Vec<String>),
    /// `"all"` (any other string is refused by [`GeometrySpec::check`]).
    Keyword(String),
}

impl RobotGeoms {
    /// Whether this is `"all"`.
    pub fn is_all(&self) -> bool {
        matches!(self, RobotGeoms::Keyword(k) if k == "all")
    }
}

/// The shape of an obstacle drcbf places into the model for a geometry barrier.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GeometryShape {
    /// A ball: `centre`, `radius`.
    Sphere,
    /// A segment swept by a ball: `from`, `to`, `radius`.
    Capsule,
    /// A box: `centre`, `half_sizes`, optionally `yaw` (about world z) or `quat`.
    Box,
}

impl GeometryShape {
    /// `sphere`, `capsule` or `box`.
    pub fn label(self) -> &'static str {
        match self {
            Self::Sphere => "sphere",
            Self::Capsule => "capsule",
            Self::Box => "box",
        }
    }
}

/// A geometry barrier of the scenario: `h(x, w) = margin − d(q) + w`, safe while
/// `h ≤ 0`, where `d(q)` is MuJoCo's signed distance (`mj_geomDistance`) between the
/// robot geoms `robot_geoms` and one obstacle geom: a shape placed into the model
/// (`shape` with its fields, in world coordinates) or a geom of the world body the
/// MJCF already has (`obstacle_geom`). Additive noise `w ∈ ℝ` (in metres).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeometrySpec {
    /// Name (of the placed geom, too).
    pub name: String,
    /// The robot geoms: `"all"` or a list of names.
    pub robot_geoms: RobotGeoms,
    /// The distance to keep \[m\], ≥ 0.
    #[serde(default)]
    pub margin: f64,
    /// A geom of the MJCF's world body to keep away from (instead of `shape`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub obstacle_geom: Option<String>,
    /// The shape drcbf places (instead of `obstacle_geom`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shape: Option<GeometryShape>,
    /// Centre of a sphere or box \[m\] (world x, y, z).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub centre: Option<[f64; 3]>,
    /// Radius of a sphere or capsule \[m\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<f64>,
    /// A capsule's segment start \[m\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub from: Option<[f64; 3]>,
    /// A capsule's segment end \[m\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub to: Option<[f64; 3]>,
    /// A box's half sizes \[m\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub half_sizes: Option<[f64; 3]>,
    /// A box's rotation about world z \[rad\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub yaw: Option<f64>,
    /// A box's orientation as a quaternion `(w, x, y, z)` (normalised when placed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quat: Option<[f64; 4]>,
}

/// A placed obstacle's geometry, checked: what `drcbf-sim` adds to the model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PlacedShape {
    /// Sphere at `centre` of `radius`.
    Sphere {
        /// Centre \[m\].
        centre: [f64; 3],
        /// Radius \[m\].
        radius: f64,
    },
    /// Capsule from `from` to `to` of `radius`.
    Capsule {
        /// Segment start \[m\].
        from: [f64; 3],
        /// Segment end \[m\].
        to: [f64; 3],
        /// Radius \[m\].
        radius: f64,
    },
    /// Box at `centre` with `half_sizes`, orientation `quat` (unit, `(w, x, y, z)`).
    Box {
        /// Centre \[m\].
        centre: [f64; 3],
        /// Half sizes \[m\].
        half_sizes: [f64; 3],
        /// Unit quaternion.
        quat: [f64; 4],
    },
}

fn bad(name: &'static str, value: String, reason: &'static str) -> ParamError {
    ParamError {
        name,
        value,
        reason,
    }
}

fn finite3(name: &'static str, v: Option<[f64; 3]>) -> Result<[f64; 3], ParamError> {
    let v = v.ok_or_else(|| bad(name, "missing".into(), "is required for this shape"))?;
    if v.iter().all(|c| c.is_finite()) {
        Ok(v)
    } else {
        Err(bad(name, format!("{v:?}"), "must be finite"))
    }
}

fn positive(name: &'static str, v: Option<f64>) -> Result<f64, ParamError> {
    let v = v.ok_or_else(|| bad(name, "missing".into(), "is required for this shape"))?;
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(bad(name, format!("{v}"), "must be finite and > 0"))
    }
}

impl GeometrySpec {
    /// Checks the fields: `margin` finite and ≥ 0, `robot_geoms` `"all"` or a non-empty
    /// list of names, exactly one of `obstacle_geom` and `shape`, and the shape's own
    /// fields (and none of another shape's).
    ///
    /// # Errors
    /// [`ParamError`] naming the field (`obstacle.margin`, `obstacle.robot_geoms`, …).
    pub fn check(&self) -> Result<(), ParamError> {
        if !(self.margin.is_finite() && self.margin >= 0.0) {
            return Err(bad(
                "obstacle.margin",
                format!("{}", self.margin),
                "must be finite and ≥ 0",
            ));
        }
        match &self.robot_geoms {
            RobotGeoms::Keyword(k) if k != "all" => {
                return Err(bad(
                    "obstacle.robot_geoms",
                    format!("{k:?}"),
                    "must be \"all\" or a list of geom names",
                ))
            }
            RobotGeoms::Named(v) if v.is_empty() || v.iter().any(String::is_empty) => {
                return Err(bad(
                    "obstacle.robot_geoms",
                    format!("{v:?}"),
                    "must be \"all\" or a non-empty list of geom names",
                ))
            }
            _ => {}
        }
        match (&self.obstacle_geom, self.shape) {
            (Some(_), Some(s)) => Err(bad(
                "obstacle.shape",
                s.label().into(),
                "give either obstacle_geom (a geom of the MJCF) or shape (a geom drcbf places), not both",
            )),
            (None, None) => Err(bad(
                "obstacle.shape",
                "missing".into(),
                "a geometry obstacle needs obstacle_geom (a geom of the MJCF) or shape = \"sphere\" | \"capsule\" | \"box\"",
            )),
            (Some(g), None) => {
                if g.is_empty() {
                    return Err(bad(
                        "obstacle.obstacle_geom",
                        "\"\"".into(),
                        "must name a geom",
                    ));
                }
                let shape_fields = self.centre.is_some()
                    || self.radius.is_some()
                    || self.from.is_some()
                    || self.to.is_some()
                    || self.half_sizes.is_some()
                    || self.yaw.is_some()
                    || self.quat.is_some();
                if shape_fields {
                    return Err(bad(
                        "obstacle.obstacle_geom",
                        g.clone(),
                        "takes its shape from the MJCF: centre, radius, from, to, half_sizes, yaw and quat belong to a placed shape",
                    ));
                }
                Ok(())
            }
            (None, Some(_)) => self.placed().map(|_| ()),
        }
    }

    /// The shape to place, checked; `None` for an `obstacle_geom`.
    ///
    /// # Errors
    /// As [`GeometrySpec::check`] for the shape's fields.
    pub fn placed(&self) -> Result<Option<PlacedShape>, ParamError> {
        let Some(shape) = self.shape else {
            return Ok(None);
        };
        let unused = |name: &'static str, set: bool| {
            if set {
                Err(bad(
                    name,
                    shape.label().into(),
                    "is not a field of this shape",
                ))
            } else {
                Ok(())
            }
        };
        Ok(Some(match shape {
            GeometryShape::Sphere => {
                unused("obstacle.from", self.from.is_some())?;
                unused("obstacle.to", self.to.is_some())?;
                unused("obstacle.half_sizes", self.half_sizes.is_some())?;
                unused("obstacle.yaw", self.yaw.is_some())?;
                unused("obstacle.quat", self.quat.is_some())?;
                PlacedShape::Sphere {
                    centre: finite3("obstacle.centre", self.centre)?,
                    radius: positive("obstacle.radius", self.radius)?,
                }
            }
            GeometryShape::Capsule => {
                unused("obstacle.centre", self.centre.is_some())?;
                unused("obstacle.half_sizes", self.half_sizes.is_some())?;
                unused("obstacle.yaw", self.yaw.is_some())?;
                unused("obstacle.quat", self.quat.is_some())?;
                let from = finite3("obstacle.from", self.from)?;
                let to = finite3("obstacle.to", self.to)?;
                let len = (0..3)
                    .map(|k| (to[k] - from[k]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                if len <= 1e-9 {
                    return Err(bad(
                        "obstacle.to",
                        format!("{to:?}"),
                        "must differ from obstacle.from (a capsule of zero length is a sphere)",
                    ));
                }
                PlacedShape::Capsule {
                    from,
                    to,
                    radius: positive("obstacle.radius", self.radius)?,
                }
            }
            GeometryShape::Box => {
                unused("obstacle.from", self.from.is_some())?;
                unused("obstacle.to", self.to.is_some())?;
                unused("obstacle.radius", self.radius.is_some())?;
                let centre = finite3("obstacle.centre", self.centre)?;
                let half_sizes = self.half_sizes.ok_or_else(|| {
                    bad(
                        "obstacle.half_sizes",
                        "missing".into(),
                        "is required for a box",
                    )
                })?;
                if !half_sizes.iter().all(|h| h.is_finite() && *h > 0.0) {
                    return Err(bad(
                        "obstacle.half_sizes",
                        format!("{half_sizes:?}"),
                        "must be finite and > 0",
                    ));
                }
                let quat = match (self.yaw, self.quat) {
                    (Some(_), Some(_)) => {
                        return Err(bad(
                            "obstacle.quat",
                            "set with yaw".into(),
                            "give yaw or quat, not both",
                        ))
                    }
                    (Some(y), None) if y.is_finite() => {
                        [(0.5 * y).cos(), 0.0, 0.0, (0.5 * y).sin()]
                    }
                    (Some(y), None) => {
                        return Err(bad("obstacle.yaw", format!("{y}"), "must be finite"))
                    }
                    (None, Some(q)) => {
                        let n = q.iter().map(|c| c * c).sum::<f64>().sqrt();
                        if !(n.is_finite() && n > 1e-12) {
                            return Err(bad(
                                "obstacle.quat",
                                format!("{q:?}"),
                                "must be finite and nonzero",
                            ));
                        }
                        q.map(|c| c / n)
                    }
                    (None, None) => [1.0, 0.0, 0.0, 0.0],
                };
                PlacedShape::Box {
                    centre,
                    half_sizes,
                    quat,
                }
            }
        }))
    }
}
