//! Placing obstacle geoms in a model's `mjSpec` before compiling.

use mujoco_rs::prelude::{
    FrameChild, MjEditError, MjSpec, MjtGeomBase, SpecElement, SpecItem, SpecObject,
};
use mujoco_rs::wrappers::mj_editing::MjsGeom;

use super::SimError;

/// Name of the `<frame>` on the world body that obstacles are placed in.
pub const OBSTACLE_FRAME: &str = "obstacle_plane";
/// Default class that supplies the obstacles' type, half-height, contact bits and colour.
pub const OBSTACLE_CLASS: &str = "obstacle";

/// A circular obstacle to place, in the paper's plane coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct ObstacleSpec {
    /// Geom name; letters, digits, `_`, `-` and `.` only, unique in the model.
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

/// The largest MJCF file [`parse_spec_file`] reads (64 MiB; its meshes and textures
/// are separate files).
pub const MAX_MJCF_BYTES: u64 = 64 << 20;

/// Parses the MJCF file at `path` into a spec to edit. MuJoCo reads the file itself,
/// so `<include>`, mesh and texture paths resolve against the model's own folder (as
/// MuJoCo's loader resolves them), from any working folder.
///
/// # Errors
/// [`SimError::Io`] if the file cannot be read, is not a regular file or is larger
/// than [`MAX_MJCF_BYTES`]; [`SimError::Load`] with the path and MuJoCo's message.
pub fn parse_spec_file(path: &std::path::Path) -> Result<MjSpec, SimError> {
    // A missing or unreadable file is an I/O error naming it, as reading it would be;
    // a device or FIFO (`/dev/zero`) or a file past MAX_MJCF_BYTES is refused before
    // MuJoCo reads it whole.
    let io = |source| SimError::Io {
        path: path.to_path_buf(),
        source,
    };
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_file() {
        return Err(io(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "not a regular file",
        )));
    }
    if meta.len() > MAX_MJCF_BYTES {
        return Err(io(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!(
                "{} bytes, more than the {MAX_MJCF_BYTES} an MJCF file may have",
                meta.len()
            ),
        )));
    }
    MjSpec::from_xml(path).map_err(|e| spec_error(&path.display().to_string(), e))
}

/// The half-height of obstacles placed in `spec` without the class
/// [`OBSTACLE_CLASS`]: the compiled model's extent (`stat.extent`, the size of the
/// whole scene), so each pillar spans the robot's reach above and below its plane;
/// 1 m when the spec has the class (its height is the class's) or compiles to no
/// extent.
///
/// # Errors
/// [`SimError::Load`] if the spec does not compile.
pub fn obstacle_half_height(spec: &mut MjSpec, source_name: &str) -> Result<f64, SimError> {
    if spec.default(OBSTACLE_CLASS).is_some() {
        return Ok(1.0);
    }
    let model = spec.compile().map_err(|e| spec_error(source_name, e))?;
    let extent = model.stat().extent;
    Ok(if extent.is_finite() && extent > 0.0 {
        extent
    } else {
        1.0
    })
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

/// Contact bits of obstacles placed without the class [`OBSTACLE_CLASS`]: every bit
/// (but the sign), so any geom with a nonzero `conaffinity` or `contype` meets them.
pub const OBSTACLE_CONTACT_BITS: i32 = i32::MAX;

/// Colour of obstacles placed without the class [`OBSTACLE_CLASS`].
const OBSTACLE_RGBA: [f32; 4] = [0.85, 0.3, 0.25, 0.6];

/// Replaces the obstacles of `spec` by one geom per obstacle: every world-body geom
/// whose name starts with `obstacle` is deleted, then each obstacle is added to the
/// world body as a cylinder of its radius about the vertical axis of its frame.
///
/// * With a frame [`OBSTACLE_FRAME`] on the world body (the shipped models), the geom
///   is at `(x, y, 0)` in that frame; the frame must sit where the plane coordinates
///   `(x, y, 0)` and the geom's z axis mean what the robot needs (the shipped models
///   lift it for the unicycle and rotate it onto the x–z plane for the quadcopter).
/// * Without it, at world `(x, y, 0)`, axis world z: a pillar through the x–y plane.
/// * With a default class [`OBSTACLE_CLASS`], the class gives its type, half-height,
///   contact bits and colour (only `size[0]` is set to the radius).
/// * Without it, a cylinder of half-height `half_height_m` with every contact bit
///   ([`OBSTACLE_CONTACT_BITS`]), so it meets any geom that can collide at all.
///
/// Nothing else in the model changes: a model as its author wrote it needs neither
/// the frame nor the class. Added geoms come after the world body's other geoms, so
/// a model whose obstacle frame holds its last world geoms keeps its geom ids.
/// `source_name` labels errors.
///
/// # Errors
/// [`SimError::BadObstacle`] for a name outside `[A-Za-z0-9_.-]`, a duplicate name, a
/// non-finite centre, a radius that is not finite and > 0 (checked before `spec`
/// changes), or a name MuJoCo refuses; [`SimError::InvalidParameter`]-like
/// [`SimError::BadObstacle`] for a half-height that is not finite and > 0;
/// [`SimError::MissingObstacleFrame`] for a frame `obstacle_plane` that is not on the
/// world body.
pub fn place_obstacles(
    spec: &mut MjSpec,
    obstacles: &[ObstacleSpec],
    source_name: &str,
) -> Result<(), SimError> {
    place_obstacles_with(spec, obstacles, 1.0, source_name)
}

/// [`place_obstacles`] with the half-height `half_height_m` of obstacles placed without
/// the class [`OBSTACLE_CLASS`].
///
/// # Errors
/// As [`place_obstacles`].
pub fn place_obstacles_with(
    spec: &mut MjSpec,
    obstacles: &[ObstacleSpec],
    half_height_m: f64,
    source_name: &str,
) -> Result<(), SimError> {
    for (i, o) in obstacles.iter().enumerate() {
        validate(o, &obstacles[..i])?;
    }
    if !(half_height_m.is_finite() && half_height_m > 0.0) {
        return Err(bad_name(
            "obstacles",
            &format!("half-height {half_height_m} must be finite and > 0"),
        ));
    }
    let in_frame = spec.frame(OBSTACLE_FRAME).is_some();
    let with_class = spec.default(OBSTACLE_CLASS).is_some();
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
        let geom = add_obstacle_geom(spec, &o.name, with_class)?;
        let mut size = *geom.size();
        size[0] = o.radius_m;
        if !with_class {
            size[1] = half_height_m;
            geom.set_type(MjtGeomBase::mjGEOM_CYLINDER);
        }
        geom.with_pos([o.centre[0], o.centre[1], 0.0])
            .with_size(size);
        if in_frame {
            geom.set_frame(OBSTACLE_FRAME)
                .map_err(|e| missing_frame_error(source_name, e))?;
        }
    }
    Ok(())
}

/// A sphere obstacle at a world position (an MJCF robot's 3-D obstacle).
#[derive(Debug, Clone, PartialEq)]
pub struct SphereObstacleSpec {
    /// Geom name, as for [`ObstacleSpec::name`].
    pub name: String,
    /// Centre `(x, y, z)` in world coordinates (m).
    pub centre: [f64; 3],
    /// Radius (m), > 0.
    pub radius_m: f64,
}

/// Adds one sphere geom per obstacle to the world body of `spec`, at `centre` in world
/// coordinates (never in the obstacle frame), type sphere, `size[0]` = its radius: in
/// class [`OBSTACLE_CLASS`] when the model has one (its contact bits and colour), else
/// as [`place_obstacles_with`] makes its pillars (every contact bit, group 0, the
/// obstacle colour). Call it after [`place_obstacles_with`] (which clears the
/// placeholders); `placed` are the discs that call placed, checked for duplicate
/// names.
///
/// # Errors
/// [`SimError::BadObstacle`] for a bad or duplicate name, a non-finite centre or a
/// radius that is not finite and > 0 (checked before `spec` changes), or a name MuJoCo
/// refuses.
pub fn place_spheres(
    spec: &mut MjSpec,
    spheres: &[SphereObstacleSpec],
    placed: &[ObstacleSpec],
) -> Result<(), SimError> {
    let mut seen: Vec<ObstacleSpec> = placed.to_vec();
    for o in spheres {
        let flat = ObstacleSpec {
            name: o.name.clone(),
            centre: [o.centre[0], o.centre[1]],
            radius_m: o.radius_m,
        };
        validate(&flat, &seen)?;
        if !o.centre[2].is_finite() {
            return Err(bad_name(
                &o.name,
                &format!("centre {:?} must be finite", o.centre),
            ));
        }
        seen.push(flat);
    }
    let with_class = spec.default(OBSTACLE_CLASS).is_some();
    for o in spheres {
        let geom = add_obstacle_geom(spec, &o.name, with_class)?;
        let mut size = *geom.size();
        size[0] = o.radius_m;
        geom.set_type(MjtGeomBase::mjGEOM_SPHERE);
        geom.with_pos(o.centre).with_size(size);
    }
    Ok(())
}

/// A wall to place: the half-space `n̂·p > b` an obstacle `kind = "half-plane"` makes
/// unsafe, as a thin box on that side with its face on the boundary.
#[derive(Debug, Clone, PartialEq)]
pub struct WallObstacleSpec {
    /// Geom name, as for [`ObstacleSpec::name`].
    pub name: String,
    /// Unit normal `n̂` into the unsafe side: `[nx, ny, 0]` with `planar`, else 3-D.
    pub normal: [f64; 3],
    /// Offset `b` (m) along `n̂` (the physical boundary, not inflated).
    pub offset: f64,
    /// A planar wall (a 2-entry normal): in the plane of the pillars (the obstacle
    /// frame when the model has one), as tall as they are; else a slab in world
    /// coordinates.
    pub planar: bool,
}

/// Half-thickness of a placed wall \[m\] (a 5 cm box).
pub const WALL_HALF_THICKNESS_M: f64 = 0.025;

/// Adds one box geom per wall to the world body of `spec`: its face `n̂·p = b` on the
/// boundary, [`WALL_HALF_THICKNESS_M`] deep into the unsafe side, `half_length_m`
/// along the boundary either way from the point `b n̂` (and `half_height_m` across
/// the plane for a planar wall: the pillars' height), so MuJoCo's contacts (or its
/// distance queries) count a robot that crosses it. A planar wall goes where the
/// pillars go (the frame [`OBSTACLE_FRAME`] when the model has one, rotated about its
/// z axis), a 3-D one to world coordinates. In class [`OBSTACLE_CLASS`] when the
/// model has one (its contact bits and colour), else as the pillars are made. Call it
/// after [`place_obstacles_with`]; `placed` are the names placed before, checked for
/// duplicates.
///
/// # Errors
/// [`SimError::BadObstacle`] for a bad or duplicate name, a non-unit or non-finite
/// normal, a non-finite offset or a size that is not finite and > 0;
/// [`SimError::MissingObstacleFrame`] as [`place_obstacles`].
pub fn place_walls(
    spec: &mut MjSpec,
    walls: &[WallObstacleSpec],
    placed: &[String],
    half_length_m: f64,
    half_height_m: f64,
    source_name: &str,
) -> Result<(), SimError> {
    let mut seen = already_placed(placed);
    for w in walls {
        let flat = ObstacleSpec {
            name: w.name.clone(),
            centre: [w.offset, 0.0],
            radius_m: 1.0,
        };
        validate(&flat, &seen)?;
        let len = w.normal.iter().map(|v| v * v).sum::<f64>().sqrt();
        let unit = (len - 1.0).abs() <= 1e-9;
        if !unit || (w.planar && w.normal[2] != 0.0) {
            return Err(bad_name(
                &w.name,
                &format!("normal {:?} must be a unit vector", w.normal),
            ));
        }
        seen.push(flat);
    }
    for (what, v) in [
        ("half-length", half_length_m),
        ("half-height", half_height_m),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(bad_name(
                "walls",
                &format!("{what} {v} must be finite and > 0"),
            ));
        }
    }
    let in_frame = spec.frame(OBSTACLE_FRAME).is_some();
    let with_class = spec.default(OBSTACLE_CLASS).is_some();
    for w in walls {
        let n = w.normal;
        let depth = w.offset + WALL_HALF_THICKNESS_M;
        let centre = [n[0] * depth, n[1] * depth, n[2] * depth];
        let across = if w.planar {
            half_height_m
        } else {
            half_length_m
        };
        let geom = add_obstacle_geom(spec, &w.name, with_class)?;
        geom.set_type(MjtGeomBase::mjGEOM_BOX);
        geom.with_pos(centre).with_quat(quat_from_x(n)).with_size([
            WALL_HALF_THICKNESS_M,
            half_length_m,
            across,
        ]);
        if w.planar && in_frame {
            geom.set_frame(OBSTACLE_FRAME)
                .map_err(|e| missing_frame_error(source_name, e))?;
        }
    }
    Ok(())
}

/// The unit quaternion `(w, x, y, z)` of the shortest rotation taking the x axis to
/// the unit vector `n` (about z for a planar `n`).
fn quat_from_x(n: [f64; 3]) -> [f64; 4] {
    // q = (1 + e_x·n, e_x × n) normalised; e_x × n = (0, −n_z, n_y).
    let w = 1.0 + n[0];
    if w < 1e-12 {
        // n = −e_x: a half turn about z.
        return [0.0, 0.0, 0.0, 1.0];
    }
    let q = [w, 0.0, -n[2], n[1]];
    let len = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    q.map(|v| v / len)
}

/// Adds one geom per placed geometry-barrier obstacle (`kind = "geometry"` with a
/// `shape`) to the world body of `spec`, in world coordinates (never in the obstacle
/// frame): a sphere at its centre, a capsule along its segment (`fromto`), a box at
/// its centre with its orientation; in class [`OBSTACLE_CLASS`] when the model has one
/// (its contact bits and colour; the type set here), else with every contact bit,
/// group 0 and the obstacle colour, as [`place_obstacles_with`] makes its pillars.
/// Call it after [`place_obstacles_with`] and [`place_spheres`]; `placed` are the
/// names they placed, checked for duplicates.
///
/// # Errors
/// [`SimError::BadObstacle`] for a bad or duplicate name (checked before `spec`
/// changes) or a name MuJoCo refuses.
pub fn place_geometry(
    spec: &mut MjSpec,
    shapes: &[(String, drcbf_core::barrier::PlacedShape)],
    placed: &[String],
) -> Result<(), SimError> {
    let mut seen = already_placed(placed);
    for (name, _) in shapes {
        let flat = ObstacleSpec {
            name: name.clone(),
            centre: [0.0, 0.0],
            radius_m: 1.0,
        };
        validate(&flat, &seen)?;
        seen.push(flat);
    }
    let with_class = spec.default(OBSTACLE_CLASS).is_some();
    for (name, shape) in shapes {
        let geom = add_obstacle_geom(spec, name, with_class)?;
        let mut size = *geom.size();
        use drcbf_core::barrier::PlacedShape as P;
        match *shape {
            P::Sphere { centre, radius } => {
                size[0] = radius;
                geom.set_type(MjtGeomBase::mjGEOM_SPHERE);
                geom.with_pos(centre).with_size(size);
            }
            P::Capsule { from, to, radius } => {
                size[0] = radius;
                geom.set_type(MjtGeomBase::mjGEOM_CAPSULE);
                geom.with_size(size)
                    .with_fromto([from[0], from[1], from[2], to[0], to[1], to[2]]);
            }
            P::Box {
                centre,
                half_sizes,
                quat,
            } => {
                geom.set_type(MjtGeomBase::mjGEOM_BOX);
                geom.with_pos(centre).with_quat(quat).with_size(half_sizes);
            }
        }
    }
    Ok(())
}

/// A planar box to place (`kind = "box"`): a rectangle in the plane of motion,
/// extruded across it as the pillars are.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxObstacleSpec {
    /// Geom name, as for [`ObstacleSpec::name`].
    pub name: String,
    /// Centre in the plane \[m\].
    pub centre: [f64; 2],
    /// Half sizes along its own axes \[m\].
    pub half_sizes: [f64; 2],
    /// Its rotation in the plane \[rad\].
    pub yaw: f64,
}

/// Adds one box geom per planar box to the world body of `spec`, where the pillars go
/// (the frame [`OBSTACLE_FRAME`] when the model has one) and as tall as they are
/// (`half_height_m`), turned by its yaw about the frame's z axis; in class
/// [`OBSTACLE_CLASS`] when the model has one, else as the pillars are made. `placed`
/// are the names placed before, checked for duplicates.
///
/// # Errors
/// [`SimError::BadObstacle`] for a bad or duplicate name or a size that is not finite
/// and > 0; [`SimError::MissingObstacleFrame`] as [`place_obstacles`].
pub fn place_boxes(
    spec: &mut MjSpec,
    boxes: &[BoxObstacleSpec],
    placed: &[String],
    half_height_m: f64,
    source_name: &str,
) -> Result<(), SimError> {
    let mut seen = already_placed(placed);
    for b in boxes {
        let flat = ObstacleSpec {
            name: b.name.clone(),
            centre: b.centre,
            radius_m: 1.0,
        };
        validate(&flat, &seen)?;
        let sizes = [b.half_sizes[0], b.half_sizes[1], half_height_m];
        if sizes.iter().any(|v| !(v.is_finite() && *v > 0.0)) || !b.yaw.is_finite() {
            return Err(bad_name(
                &b.name,
                &format!(
                    "half sizes {sizes:?} and yaw {} must be finite (sizes > 0)",
                    b.yaw
                ),
            ));
        }
        seen.push(flat);
    }
    let in_frame = spec.frame(OBSTACLE_FRAME).is_some();
    let with_class = spec.default(OBSTACLE_CLASS).is_some();
    for b in boxes {
        let geom = add_obstacle_geom(spec, &b.name, with_class)?;
        geom.set_type(MjtGeomBase::mjGEOM_BOX);
        let (s, c) = (0.5 * b.yaw).sin_cos();
        geom.with_pos([b.centre[0], b.centre[1], 0.0])
            .with_quat([c, 0.0, 0.0, s])
            .with_size([b.half_sizes[0], b.half_sizes[1], half_height_m]);
        if in_frame {
            geom.set_frame(OBSTACLE_FRAME)
                .map_err(|e| missing_frame_error(source_name, e))?;
        }
    }
    Ok(())
}

/// The names placed before, as specs the duplicate check ([`validate`]) reads.
fn already_placed(placed: &[String]) -> Vec<ObstacleSpec> {
    placed
        .iter()
        .map(|n| ObstacleSpec {
            name: n.clone(),
            centre: [0.0; 2],
            radius_m: 1.0,
        })
        .collect()
}

/// A new world-body geom named `name` for an obstacle: in class [`OBSTACLE_CLASS`]
/// when the model has it (`with_class`), else with every contact bit
/// ([`OBSTACLE_CONTACT_BITS`]), group 0, no material and the obstacle colour. The
/// caller sets its type, size and position.
fn add_obstacle_geom<'s>(
    spec: &'s mut MjSpec,
    name: &str,
    with_class: bool,
) -> Result<&'s mut MjsGeom, SimError> {
    let world = spec.world_body_mut();
    let geom = if with_class {
        world
            .add_geom_with_class(OBSTACLE_CLASS)
            .map_err(|e| bad_name(name, &e.to_string()))?
    } else {
        world.add_geom()
    };
    geom.set_name(name)
        .map_err(|e| bad_name(name, &e.to_string()))?;
    if !with_class {
        geom.set_contype(OBSTACLE_CONTACT_BITS);
        geom.set_conaffinity(OBSTACLE_CONTACT_BITS);
        geom.set_group(0);
        geom.set_material("");
        geom.with_rgba(OBSTACLE_RGBA);
    }
    Ok(geom)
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
