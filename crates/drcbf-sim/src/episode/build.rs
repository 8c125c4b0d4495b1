//! What an episode is built from: the scenario's model with its obstacles
//! injected, the barriers inflated by the robot's radius, and the filter.

use drcbf_core::barrier::{Barrier, BarrierSpec, HalfPlane, PlacedShape};
use drcbf_core::dynamics::{ControlAffine, Robot};
use drcbf_core::filter::{FilterKind, SafetyFilter};
use drcbf_core::scenario::{Realise, Scenario, BUILTIN_MODELS};

use super::error::EpisodeError;
use super::mjcf;
use crate::obstacles::{
    obstacle_half_height, parse_spec_file, place_boxes, place_geometry, place_obstacles_with,
    place_spheres, place_walls, BoxObstacleSpec, SphereObstacleSpec, WallObstacleSpec,
};
use crate::{parse_spec, ModelLoader, ObstacleSpec, SharedModel};
use mujoco_rs::prelude::MjSpec;

/// The MJCF `model` (`builtin:NAME` or a path) parsed into a spec with the scenario's
/// obstacles placed (pillars, spheres, walls, geometry barriers' shapes), its source
/// name, and the names of the geoms that are obstacles (the placed ones, then the
/// MJCF's own geoms the geometry barriers name).
pub(crate) fn spec_with_obstacles(
    scn: &Scenario,
    model: &str,
) -> Result<(MjSpec, String, Vec<String>), EpisodeError> {
    let builtin = match model.strip_prefix("builtin:") {
        Some(name) => Some(
            BUILTIN_MODELS
                .iter()
                .find(|(n, _)| *n == name)
                .map(|(_, t)| *t)
                .ok_or_else(|| {
                    EpisodeError::Mismatch(format!("unknown built-in model `{name}`"))
                })?,
        ),
        None => None,
    };
    let path = std::path::Path::new(model);
    let source = match builtin {
        Some(_) => model.to_string(),
        None => path.display().to_string(),
    };
    // Spheres go to their world position; the others are discs (pillars).
    let spheres: Vec<SphereObstacleSpec> = scn
        .obstacles
        .iter()
        .filter_map(|o| match o {
            BarrierSpec::Sphere {
                name,
                centre,
                radius,
            } => Some(SphereObstacleSpec {
                name: name.clone(),
                centre: *centre,
                radius_m: *radius,
            }),
            _ => None,
        })
        .collect();
    // Half-planes are walls (thin boxes on their unsafe side); state bounds and joint
    // limits have no geometry and place nothing; the rest are discs (pillars).
    let mut walls: Vec<WallObstacleSpec> = Vec::new();
    for o in &scn.obstacles {
        if let BarrierSpec::HalfPlane { name, .. } = o {
            let b = half_plane(o)?;
            walls.push(WallObstacleSpec {
                name: name.clone(),
                normal: b.normal(),
                offset: b.offset,
                planar: b.dim() == 2,
            });
        }
    }
    let boxes: Vec<BoxObstacleSpec> = scn
        .obstacles
        .iter()
        .filter_map(|o| match o {
            BarrierSpec::Box {
                name,
                centre,
                half_sizes,
                yaw,
                ..
            } => Some(BoxObstacleSpec {
                name: name.clone(),
                centre: *centre,
                half_sizes: *half_sizes,
                yaw: *yaw,
            }),
            _ => None,
        })
        .collect();
    let specs: Vec<ObstacleSpec> = scn
        .obstacles
        .iter()
        .filter(|o| {
            !matches!(
                o,
                BarrierSpec::Sphere { .. }
                    | BarrierSpec::Box { .. }
                    | BarrierSpec::Geometry(_)
                    | BarrierSpec::HalfPlane { .. }
                    | BarrierSpec::StateBound { .. }
                    | BarrierSpec::JointLimit { .. }
            )
        })
        .map(|o| {
            let b = o
                .build()
                .map_err(|e| EpisodeError::Mismatch(e.to_string()))?;
            let (c, r) = drcbf_core::barrier::disc(b.as_ref()).ok_or_else(|| {
                EpisodeError::Mismatch(format!("obstacle `{}` has no shape", o.name()))
            })?;
            Ok(ObstacleSpec {
                name: o.name().to_owned(),
                centre: c,
                radius_m: r,
            })
        })
        .collect::<Result<_, EpisodeError>>()?;
    let (shapes, existing) = geometry_obstacles(scn)?;
    let names: Vec<String> = specs
        .iter()
        .map(|o| o.name.clone())
        .chain(spheres.iter().map(|o| o.name.clone()))
        .chain(walls.iter().map(|w| w.name.clone()))
        .chain(boxes.iter().map(|b| b.name.clone()))
        .chain(shapes.iter().map(|(n, _)| n.clone()))
        .chain(existing)
        .collect();
    let mut spec = match builtin {
        Some(xml) => parse_spec(xml, &source),
        None => parse_spec_file(path),
    }?;
    let half_height = obstacle_half_height(&mut spec, &source)?;
    place_obstacles_with(&mut spec, &specs, half_height, &source)?;
    place_spheres(&mut spec, &spheres, &specs)?;
    let discs = specs.len() + spheres.len();
    if !walls.is_empty() {
        let reach = wall_half_length(&mut spec, &source)?;
        place_walls(
            &mut spec,
            &walls,
            &names[..discs],
            reach,
            half_height,
            &source,
        )?;
    }
    let before_boxes = discs + walls.len();
    if !boxes.is_empty() {
        place_boxes(
            &mut spec,
            &boxes,
            &names[..before_boxes],
            half_height,
            &source,
        )?;
    }
    if !shapes.is_empty() {
        place_geometry(&mut spec, &shapes, &names[..before_boxes + boxes.len()])?;
    }
    Ok((spec, source, names))
}

/// Loads the scenario's model (built-in or file) with its obstacles injected. A file
/// is parsed by MuJoCo from its path, so its includes and assets resolve as MuJoCo
/// resolves them (against the model's folder).
pub fn load_model(scn: &Scenario) -> Result<SharedModel, EpisodeError> {
    let kind = scn.robot;
    // `rotor_tau`: the thrust motors' first-order lag (mismatch), set on the spec.
    let load = |rotor_tau: Option<f64>| -> Result<SharedModel, EpisodeError> {
        let (mut spec, source, names) = spec_with_obstacles(scn, &scn.model)?;
        if let Some(tau) = rotor_tau {
            crate::mismatch::filter_rotors(&mut spec, tau, &source)?;
        }
        Ok(ModelLoader::spec(spec, &source)
            .kind(kind)
            .obstacle_names(&names)
            .realised(scn.world.realise != Realise::Off)
            .build()?)
    };
    let nominal = load(None)?;
    if !scn.mismatch.changes_model() {
        return Ok(nominal);
    }
    // The simulated robot departs from the model; the controller keeps `nominal`'s
    // parameters (see `crate::mismatch`).
    let tau = scn.mismatch.rotor_time_constant_secs;
    let actual = if tau > 0.0 {
        load(Some(tau))?
    } else {
        nominal.clone()
    };
    Ok(actual.with_mismatch(&nominal, &scn.mismatch)?)
}

/// How far a wall reaches along its boundary either way \[m\]: four times the
/// compiled scene's extent (`stat.extent`), at least 10 m, so it spans the scene.
fn wall_half_length(spec: &mut MjSpec, source: &str) -> Result<f64, crate::SimError> {
    let model = spec
        .compile()
        .map_err(|e| crate::obstacles::spec_error(source, e))?;
    let extent = model.stat().extent;
    Ok(if extent.is_finite() {
        (4.0 * extent).max(10.0)
    } else {
        10.0
    })
}

/// A half-plane obstacle built (its normal normalised).
fn half_plane(o: &BarrierSpec) -> Result<HalfPlane, EpisodeError> {
    match o {
        BarrierSpec::HalfPlane {
            name,
            normal,
            offset,
        } => HalfPlane::new(name, normal, *offset)
            .map_err(|e| EpisodeError::Mismatch(format!("obstacle `{name}`: {e}"))),
        other => Err(EpisodeError::Mismatch(format!(
            "obstacle `{}` is not a half-plane",
            other.name()
        ))),
    }
}

/// A placed geometry obstacle: its name and checked shape.
type NamedShape = (String, PlacedShape);

/// The geometry barriers' obstacles (`kind = "geometry"`): the shapes to place
/// (name, checked shape) and the names of the MJCF's own geoms they name
/// (`obstacle_geom`), which count as obstacles too.
pub(crate) fn geometry_obstacles(
    scn: &Scenario,
) -> Result<(Vec<NamedShape>, Vec<String>), EpisodeError> {
    let (mut shapes, mut existing) = (Vec::new(), Vec::new());
    for o in &scn.obstacles {
        let BarrierSpec::Geometry(g) = o else {
            continue;
        };
        let bad = |e: String| EpisodeError::Mismatch(format!("obstacle `{}`: {e}", g.name));
        match g.placed().map_err(|e| bad(e.to_string()))? {
            Some(shape) => shapes.push((g.name.clone(), shape)),
            None => {
                let name = g.obstacle_geom.clone().unwrap_or_default();
                if name.starts_with("obstacle") {
                    // place_obstacles_with deletes the world geoms named `obstacle…`
                    // (the built-in robots' placeholders).
                    return Err(bad(format!(
                        "obstacle_geom `{name}`: a world geom named `obstacle…` is a placeholder the scenario's obstacles replace; name the MJCF's geom otherwise"
                    )));
                }
                existing.push(name);
            }
        }
    }
    Ok((shapes, existing))
}

/// The scenario's barriers, each obstacle inflated by the robot's radius (read from
/// the model), so `h ≤ 0` for the robot's centre means no contact.
pub fn build_barriers(
    scn: &Scenario,
    shared: &SharedModel,
) -> Result<Vec<Box<dyn Barrier>>, EpisodeError> {
    if scn.robot == Robot::Mjcf {
        let model = mjcf::controller_model(scn, shared)?;
        return mjcf::barriers(scn, &model, shared);
    }
    // The diff-drive's barrier is on its look-ahead point, ℓ ahead of the chassis:
    // inflating by ℓ more keeps the chassis itself a robot radius clear.
    let r = shared.robot_radius_m()
        + shared
            .diffdrive_params()
            .map_or(0.0, |p| p.barrier_margin_m());
    scn.obstacles
        .iter()
        .map(|o| {
            o.inflated(r)
                .build()
                .map_err(|e| EpisodeError::Mismatch(e.to_string()))
        })
        .collect()
}

/// Builds the filter of `kind` for the scenario.
pub fn build_filter(
    scn: &Scenario,
    kind: FilterKind,
    shared: &SharedModel,
    seed: u64,
) -> Result<SafetyFilter, EpisodeError> {
    let (model, barriers): (Box<dyn ControlAffine + Send + Sync>, _) = if scn.robot == Robot::Mjcf {
        // The controller's model derived from its MJCF, the barriers on its site.
        let model = mjcf::controller_model(scn, shared)?;
        let barriers = mjcf::barriers(scn, &model, shared)?;
        (Box::new(model), barriers)
    } else {
        (
            Box::new(shared.analytic_model()?),
            build_barriers(scn, shared)?,
        )
    };
    let cfg = scn
        .filter_config(kind, seed)
        .map_err(|e| EpisodeError::Mismatch(e.to_string()))?;
    Ok(SafetyFilter::new(cfg, model, barriers)?)
}
