//! Realised uncertainty as MuJoCo geometry: one non-colliding "twin" geom per obstacle
//! whose radius and centre follow the world's noise `w_t`, and signed distances from the
//! robot to it by MuJoCo's own `mj_geomDistance`.
//!
//! # Semantics
//! The barrier of a circular obstacle with additive noise is
//! `h = ρ_b² − ‖p − c‖² + w` with `ρ_b = r_obstacle + r_robot` (the barrier treats the
//! robot as the point `p`; see [`SharedModel::robot_radius_m`]). The robot is unsafe iff
//! `h > 0` iff `‖p − c‖ < sqrt(ρ_b² + w)` (never if `ρ_b² + w ≤ 0`). The realised
//! *physical* obstacle is therefore the disc of radius `r_t = sqrt(ρ_b² + w_t) − r_robot`
//! about `c` ([`additive_realised_radius`]), and the robot physically violates iff the
//! signed distance of its geoms to that disc is negative — for a round robot exactly
//! `h > 0`. An uncertain centre `h = ρ_b² − ‖p − (c + w)‖²` moves the disc to `c + w_t`
//! with the nominal radius ([`Plant::set_realised_centre_shift`]). The noisy-rim barrier
//! (`σ(p) ξ`, state dependent) has no fixed realised shape and is not supported here.
//!
//! # Mechanics
//! - Load a model with twins: [`ModelLoader::realised`](crate::ModelLoader::realised) (and siblings) parse
//!   the MJCF into an `mjSpec`, append a static body `realised_obstacles` holding one geom
//!   `realised_<obstacle name>` per obstacle (same type, pose and size; `contype = 0`,
//!   `conaffinity = 0`, massless, semi-transparent orange, group 3) and compile. Geom and
//!   body ids of everything else are unchanged (the twins come last).
//! - A plant steps the shared `Arc<MjModel>` until [`Plant::enable_realised_obstacles`]
//!   gives it its own copy (one `mj_copyModel`). Geom sizes live in the model, so each
//!   [`Plant::set_realised_obstacle`] swaps the copy out of the `MjData` (mujoco-rs'
//!   checked `try_swap_model`; the layouts are one `Arc`, so the check is a pointer
//!   compare), mutates `geom_size`, `geom_pos`, `geom_rbound`, `geom_aabb` (and
//!   `geom_rgba`) of the twin, swaps it back, and writes the twin's `geom_xpos`. No model
//!   is cloned per call. A cylinder twin is also stretched along the plane normal (never
//!   below the obstacle's half-height) so that escaping out of the plane is always longer
//!   than the planar penetration: depths are then planar, as the barrier's are.
//! - Twins never collide: MuJoCo filters them out (their body's contact bits are 0) before
//!   any narrow phase, so the trajectory is bit-identical to the twin-free model.
//! - [`Plant::realised_distance`] runs `mj_kinematics` (the state after a step is ahead
//!   of the step's kinematics) and returns the smallest `mj_geomDistance` between the
//!   robot's colliding geoms and the twin. During the query the copy's
//!   `opt.ccd_iterations` / `opt.ccd_tolerance` are raised to [`QUERY_CCD_ITERATIONS`] /
//!   [`QUERY_CCD_TOLERANCE`] (restored right after, so stepping never sees them): with
//!   MuJoCo's defaults, EPA penetration depths of cylinders are off by up to 4e-6 m at
//!   0.9 m depth; with them separated distances are exact to 1e-15 and depths to ~1e-10
//!   (exactly concentric deep overlaps stay EPA-limited, ~3e-5 relative).

use mujoco_rs::prelude::{MjModel, MjSpec, MjtGeomBase, MjtObjBase, MjtSameFrame, SpecItem};

use crate::geometry::{GeomInfo, Obstacle};
use crate::SimError;

/// Name prefix of a realised twin: the twin of obstacle `obstacle_3` is `realised_obstacle_3`.
pub const REALISED_PREFIX: &str = "realised_";

/// Name of the static body that holds the twins added by the `*_realised` loaders.
pub const REALISED_BODY: &str = "realised_obstacles";

/// Colour of the twins the loaders add (linear RGBA).
pub const REALISED_RGBA: [f32; 4] = [1.0, 0.6, 0.1, 0.3];

/// Visibility group of the twins the loaders add.
pub const REALISED_GROUP: i32 = 3;

/// Smallest radius a twin geom is given (m). A realised radius below it (including
/// `r_t ≤ 0`, when `sqrt(ρ_b² + w) ≤ r_robot`) is drawn at this radius and the distance
/// is corrected by the difference, which is exact for a disc in the plane.
pub const MIN_TWIN_RADIUS_M: f64 = 1e-3;

/// CCD iterations `mj_geomDistance` gets during realised-distance queries (at least;
/// the model's own `opt.ccd_iterations` if larger). Penetration depths come from EPA,
/// whose polytope around round shapes needs many more iterations than contact
/// detection; the model's setting is restored before any step, so physics is unchanged.
pub const QUERY_CCD_ITERATIONS: i32 = 1000;

/// CCD tolerance during realised-distance queries (at most; see [`QUERY_CCD_ITERATIONS`]).
pub const QUERY_CCD_TOLERANCE: f64 = 1e-10;

/// The realised geometry of one obstacle at the current step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RealisedObstacle {
    /// Centre in the paper's plane (m).
    pub centre: [f64; 2],
    /// Physical radius `r_t` (m); may be `≤ 0` (the robot's centre must then be within
    /// `r_robot + r_t` of the centre to violate). `None`: the unsafe set is empty
    /// (`ρ_b² + w ≤ 0`), the twin is hidden and its distance is `+∞`.
    pub radius_m: Option<f64>,
}

/// Realised physical radius for the additive-noise barrier `h = ρ_b² − ‖p − c‖² + w`:
/// `sqrt(ρ_b² + w) − r_robot`, or `None` when `ρ_b² + w ≤ 0` (never unsafe).
/// `rho_b_m = r_obstacle + r_robot` (m), `w` in m².
pub fn additive_realised_radius(rho_b_m: f64, robot_radius_m: f64, w: f64) -> Option<f64> {
    let s = rho_b_m * rho_b_m + w;
    (s > 0.0).then(|| s.sqrt() - robot_radius_m)
}

/// Per-plant state of the realised twins.
#[derive(Debug)]
pub(crate) struct RealisedState {
    pub(crate) current: Vec<RealisedObstacle>,
}

pub(crate) fn edit_error(source_name: &str, e: impl std::fmt::Display) -> SimError {
    SimError::Load {
        source_name: source_name.to_string(),
        message: e.to_string(),
    }
}

/// Compiles `spec` once to find its obstacles, then adds their twins and compiles again.
pub(crate) fn compile_with_twins(mut spec: MjSpec, source_name: &str) -> Result<MjModel, SimError> {
    let base = spec.compile().map_err(|e| edit_error(source_name, e))?;
    struct Twin {
        name: String,
        kind: MjtGeomBase,
        size: [f64; 3],
        pos: [f64; 3],
        quat: [f64; 4],
    }
    let mut twins = Vec::new();
    for g in 0..base.ngeom() as usize {
        let Some(name) = base.id_to_name(MjtObjBase::mjOBJ_GEOM, g) else {
            continue;
        };
        if name.starts_with("obstacle") && base.geom_bodyid()[g] == 0 {
            twins.push(Twin {
                name: format!("{REALISED_PREFIX}{name}"),
                kind: base.geom_type()[g],
                size: base.geom_size()[g],
                pos: base.geom_pos()[g],
                quat: base.geom_quat()[g],
            });
        }
    }
    drop(base);
    let body = spec.world_body_mut().add_body();
    body.set_name(REALISED_BODY)
        .map_err(|e| edit_error(source_name, format!("body `{REALISED_BODY}`: {e}")))?;
    for t in &twins {
        let geom = body.add_geom();
        geom.set_name(&t.name)
            .map_err(|e| edit_error(source_name, format!("geom `{}`: {e}", t.name)))?;
        geom.set_type(t.kind);
        geom.set_contype(0);
        geom.set_conaffinity(0);
        geom.set_group(REALISED_GROUP);
        geom.set_density(0.0);
        geom.set_mass(0.0);
        geom.with_size(t.size)
            .with_pos(t.pos)
            .with_quat(t.quat)
            .with_rgba(REALISED_RGBA);
    }
    let mut model = spec.compile().map_err(|e| edit_error(source_name, e))?;
    // Twins move by `geom_pos`: never let kinematics take the body frame as theirs.
    for t in &twins {
        if let Some(g) = model.name_to_id(MjtObjBase::mjOBJ_GEOM, &t.name) {
            model.geom_sameframe_mut()[g] = MjtSameFrame::mjSAMEFRAME_NONE;
        }
    }
    Ok(model)
}

/// Finds the twin `realised_<name>` of every obstacle (all or none), marks them in
/// `geoms`, and checks they cannot collide and sit on static bodies.
pub(crate) fn find_twins(
    model: &MjModel,
    obstacles: &[Obstacle],
    geoms: &mut [GeomInfo],
    invalid: &dyn Fn(&'static str, &str, String) -> SimError,
) -> Result<Vec<usize>, SimError> {
    let mut twins = Vec::with_capacity(obstacles.len());
    for (i, o) in obstacles.iter().enumerate() {
        let name = format!("{REALISED_PREFIX}{}", o.name);
        if name.contains('\0') {
            continue;
        }
        let Some(g) = model.name_to_id(MjtObjBase::mjOBJ_GEOM, &name) else {
            continue;
        };
        let body = model.geom_bodyid()[g];
        let static_body = usize::try_from(body)
            .ok()
            .and_then(|b| model.body_weldid().get(b).copied())
            == Some(0);
        if !static_body {
            return Err(invalid(
                "geom",
                &name,
                "realised twins must be on a static body".into(),
            ));
        }
        if geoms[g].collides {
            return Err(invalid(
                "geom",
                &name,
                "realised twins must not collide (contype = conaffinity = 0)".into(),
            ));
        }
        if model.geom_type()[g] != model.geom_type()[o.geom_id] {
            return Err(invalid(
                "geom",
                &name,
                format!("must have the type of obstacle `{}`", o.name),
            ));
        }
        geoms[g].realised_of = Some(i);
        twins.push(g);
    }
    if !twins.is_empty() && twins.len() != obstacles.len() {
        let lacking = obstacles
            .iter()
            .find(|o| {
                !geoms
                    .iter()
                    .any(|g| g.name.as_deref() == Some(&format!("{REALISED_PREFIX}{}", o.name)))
            })
            .map_or("?", |o| o.name.as_str());
        return Err(invalid(
            "geom",
            lacking,
            "has no realised twin while other obstacles have one".into(),
        ));
    }
    Ok(twins)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn additive_radius_follows_the_barrier() {
        // ρ_b = 0.6, robot 0.1: w = 0 gives the nominal 0.5.
        assert_eq!(additive_realised_radius(0.6, 0.1, 0.0), Some(0.5));
        let r = additive_realised_radius(0.6, 0.1, 0.13).expect("some");
        assert!((r - (0.49f64.sqrt() - 0.1)).abs() < 1e-15);
        // Below the robot's radius: a "negative" physical radius, still a non-empty set.
        let r = additive_realised_radius(0.6, 0.1, -0.355).expect("some");
        assert!(r < 0.0 && (r + 0.1 - 0.005f64.sqrt()).abs() < 1e-15);
        // ρ_b² + w ≤ 0: never unsafe.
        assert_eq!(additive_realised_radius(0.6, 0.1, -0.36), None);
        assert_eq!(additive_realised_radius(0.6, 0.1, -1.0), None);
    }
}
