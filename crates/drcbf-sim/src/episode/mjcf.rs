//! An MJCF robot (`robot = "mjcf"`) in the episode: the controller's model derived
//! from its MJCF ([`MjcfModel`]), its barriers on the scenario's site
//! ([`SiteDisc`]) or between its geoms and an obstacle ([`GeomDistance`]), the
//! site's position (goal, path, drawing) and the nominal
//! controller ([`MjcfNominalController`]).

use nalgebra::{DMatrix, DVector};

use std::sync::Arc;

use drcbf_core::barrier::{Barrier, BarrierSpec, RobotGeoms, StateBound};
use drcbf_core::dynamics::ControlAffine;
use drcbf_core::scenario::{MjcfNominal, MjcfPointKind, MjcfSpec, Scenario, BUILTIN_MODELS};
use mujoco_rs::prelude::MjModel;

use super::error::EpisodeError;

mod lqr;
mod quadrotor;
use crate::mjcf::{GeomDistance, MjcfModel, PointKind, RobotGeomSet, SiteDisc};
use crate::SharedModel;

fn spec(scn: &Scenario) -> Result<&MjcfSpec, EpisodeError> {
    scn.mjcf
        .as_ref()
        .ok_or_else(|| EpisodeError::Mismatch("robot = \"mjcf\" needs an [mjcf] table".into()))
}

/// The controller's model: `mjcf.controller_model`, else the scenario's `model`,
/// derived by MuJoCo; its state and input must match the simulated robot's.
pub(crate) fn controller_model(
    scn: &Scenario,
    shared: &SharedModel,
) -> Result<MjcfModel, EpisodeError> {
    let m = spec(scn)?;
    let path = m.controller_model.as_deref().unwrap_or(&scn.model);
    let model = match path.strip_prefix("builtin:") {
        Some(name) => {
            let xml = BUILTIN_MODELS
                .iter()
                .find(|(n, _)| *n == name)
                .map(|(_, t)| *t)
                .ok_or_else(|| {
                    EpisodeError::Mismatch(format!("unknown built-in model `{name}`"))
                })?;
            MjcfModel::from_xml(xml, path)
        }
        None => MjcfModel::from_path(path),
    }
    .map_err(|e| EpisodeError::Mismatch(e.to_string()))?;
    let (n, m_in) = (model.state_dim(), model.input_dim());
    let (want_n, want_m) = (shared.state_dim(), shared.index().actuators.len());
    if (n, m_in) != (want_n, want_m) {
        return Err(EpisodeError::Mismatch(format!(
            "the controller's model {path} has state {n} and {m_in} inputs, the simulated {} has {want_n} and {want_m}",
            shared.source_name()
        )));
    }
    if scn.initial_state.len() != n {
        return Err(EpisodeError::Mismatch(format!(
            "initial_state has {} entries, but the state of {} has {n}: qpos of the joints {} ({} entries), then qvel ({})",
            scn.initial_state.len(),
            shared.source_name(),
            model.joint_names().join(", "),
            shared.model().nq(),
            shared.model().nv(),
        )));
    }
    Ok(model)
}

/// The guarded point of the scenario, as the sim names its kind.
fn point(scn: &Scenario) -> Result<(PointKind, &str), EpisodeError> {
    let (kind, name) = spec(scn)?.point().ok_or_else(|| {
        EpisodeError::Mismatch("[mjcf] names no guarded point (site, body or geom)".into())
    })?;
    let kind = match kind {
        MjcfPointKind::Site => PointKind::Site,
        MjcfPointKind::Body => PointKind::Body,
        MjcfPointKind::Geom => PointKind::Geom,
    };
    Ok((kind, name))
}

/// The world position of an MJCF robot's guarded point (`[mjcf]` site, body or
/// geom) when the simulated model is at the state `x = (qpos, qvel)`; `None` for a
/// robot that is not an MJCF one, an unknown point or a state MuJoCo refuses.
pub fn guarded_point_at(scn: &Scenario, shared: &SharedModel, x: &[f64]) -> Option<[f64; 3]> {
    let (kind, name) = point(scn).ok()?;
    let id = kind
        .resolve(shared.model(), name, shared.source_name())
        .ok()?;
    let mut plant = shared.spawn().ok()?;
    plant.reset(x).ok()?;
    Some(kind.world_position(plant.data(), id))
}

/// The robot's radius about the guarded point: `mjcf.point_radius_m`, else a site's
/// size, a geom's bounding radius (`geom_rbound`), or for a body the radius about its
/// origin of the sphere holding its own geoms (`‖geom_pos‖ + geom_rbound`, the
/// largest; 0 for a body without geoms).
pub(crate) fn point_radius(scn: &Scenario, shared: &SharedModel) -> Result<f64, EpisodeError> {
    let m = spec(scn)?;
    if let Some(r) = m.point_radius_m {
        return Ok(r);
    }
    let (kind, name) = point(scn)?;
    let model = shared.model();
    let id = kind
        .resolve(model, name, shared.source_name())
        .map_err(|e| EpisodeError::Mismatch(format!("mjcf.{}: {e}", kind.label())))?;
    Ok(match kind {
        PointKind::Site => model.site_size()[id][0],
        PointKind::Geom => model.geom_rbound()[id],
        PointKind::Body => (0..model.ngeom() as usize)
            .filter(|&g| model.geom_bodyid()[g] as usize == id)
            .map(|g| {
                let p = model.geom_pos()[g];
                (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() + model.geom_rbound()[g]
            })
            .fold(0.0, f64::max),
    })
}

/// The controller's MJCF (`mjcf.controller_model`, else `model`) compiled with the
/// scenario's obstacles placed as in the world's model: what the geometry barriers
/// measure distances in (the derived [`MjcfModel`] holds no obstacle).
fn geometry_model(scn: &Scenario) -> Result<Arc<MjModel>, EpisodeError> {
    let path = spec(scn)?.controller_model.as_deref().unwrap_or(&scn.model);
    let (mut s, source, _) = super::build::spec_with_obstacles(scn, path)?;
    let compiled = s
        .compile()
        .map_err(|e| EpisodeError::Mismatch(format!("{source}: {e}")))?;
    Ok(Arc::new(compiled))
}

/// One barrier per obstacle, in the scenario's order: a [`SiteDisc`] on the guarded
/// point for circles (world x–y), spheres (3-D) and half-planes (x–y or 3-D), each
/// inflated by the point's radius (a half-plane's boundary moves inward by it); a
/// [`StateBound`] for a state bound and for a joint limit (on the joint's `qpos`
/// entry, or its `qvel` entry with `velocity`; see [`joint_limit`]), not inflated; a
/// [`GeomDistance`] for a geometry barrier (no inflation: its distance is to the
/// robot's own geoms).
pub(crate) fn barriers(
    scn: &Scenario,
    model: &MjcfModel,
    shared: &SharedModel,
) -> Result<Vec<Box<dyn Barrier>>, EpisodeError> {
    let (kind, point_name) = point(scn)?;
    let r = point_radius(scn, shared)?;
    let geometry = if scn
        .obstacles
        .iter()
        .any(|o| matches!(o, BarrierSpec::Geometry(_)))
    {
        Some(geometry_model(scn)?)
    } else {
        None
    };
    let mismatch = |e: crate::mjcf::MjcfError| EpisodeError::Mismatch(e.to_string());
    scn.obstacles
        .iter()
        .map(|o| -> Result<Box<dyn Barrier>, EpisodeError> {
            Ok(match o {
                BarrierSpec::Geometry(g) => {
                    let robot = if g.robot_geoms.is_all() {
                        RobotGeomSet::All
                    } else {
                        match &g.robot_geoms {
                            RobotGeoms::Named(v) => RobotGeomSet::Named(v.clone()),
                            RobotGeoms::Keyword(k) => {
                                return Err(EpisodeError::Mismatch(format!(
                                    "obstacle `{}`: robot_geoms = {k:?} is neither \"all\" nor a list",
                                    g.name
                                )))
                            }
                        }
                    };
                    let geometry = geometry.as_ref().ok_or_else(|| {
                        EpisodeError::Mismatch("no geometry model for a geometry barrier".into())
                    })?;
                    let obstacle = g.obstacle_geom.as_deref().unwrap_or(&g.name);
                    Box::new(
                        GeomDistance::with_geometry(
                            model,
                            Arc::clone(geometry),
                            &g.name,
                            &robot,
                            obstacle,
                            g.margin,
                        )
                        .map_err(|e| EpisodeError::Mismatch(format!("obstacle `{}`: {e}", g.name)))?,
                    )
                }
                BarrierSpec::Circle {
                    name,
                    centre,
                    radius,
                } => Box::new(
                    SiteDisc::on_point(model, name, kind, point_name, *centre, radius + r)
                        .map_err(mismatch)?,
                ),
                BarrierSpec::Sphere {
                    name,
                    centre,
                    radius,
                } => Box::new(
                    SiteDisc::sphere(model, name, kind, point_name, *centre, radius + r)
                        .map_err(mismatch)?,
                ),
                BarrierSpec::HalfPlane {
                    name,
                    normal,
                    offset,
                } => Box::new(
                    SiteDisc::half_plane(model, name, kind, point_name, normal, offset - r)
                        .map_err(mismatch)?,
                ),
                BarrierSpec::StateBound { .. } => o
                    .build()
                    .map_err(|e| EpisodeError::Mismatch(format!("obstacle `{}`: {e}", o.name())))?,
                BarrierSpec::JointLimit {
                    name,
                    joint,
                    min,
                    max,
                    velocity,
                } => Box::new(joint_limit(model, name, joint, *min, *max, *velocity)?),
                other => {
                    return Err(EpisodeError::Mismatch(format!(
                        "obstacle `{}`: an MJCF robot's barriers are circles, spheres or half-planes on its guarded point, joint limits, state bounds and geometry barriers",
                        other.name()
                    )))
                }
            })
        })
        .collect()
}

/// The joint limit `name` on the hinge or slide `joint` of `model`: a
/// [`StateBound`] on its `qpos` entry (the position; relative degree 2 for a
/// torque-driven joint), or on its `qvel` entry `nq + dof` with `velocity` (degree
/// 1). The bounds are `min` and / or `max` where either is given (one alone: a
/// one-sided row), else both ends of the joint's MJCF `range` (in radians for a
/// hinge, as MuJoCo compiles it; a two-sided row); a velocity limit has no MJCF
/// range, so it needs `min` or `max`.
///
/// # Errors
/// [`EpisodeError::Mismatch`] naming the joint when the model has no joint of that
/// name (listing those it has), it is a ball or free joint, or it has no range
/// (`limited` off) and no `min` / `max` is given.
pub(crate) fn joint_limit(
    model: &MjcfModel,
    name: &str,
    joint: &str,
    min: Option<f64>,
    max: Option<f64>,
    velocity: bool,
) -> Result<StateBound, EpisodeError> {
    use mujoco_rs::prelude::{MjtJoint, MjtObjBase};
    let m = model.model();
    let source = model.source_name();
    let err = |why: String| {
        EpisodeError::Mismatch(format!(
            "obstacle `{name}`: joint `{joint}` of {source} {why}"
        ))
    };
    let Some(j) = m.name_to_id(MjtObjBase::mjOBJ_JOINT, joint) else {
        return Err(err(format!(
            "does not exist (its joints: {})",
            model.joint_names().join(", ")
        )));
    };
    match m.jnt_type()[j] {
        MjtJoint::mjJNT_HINGE | MjtJoint::mjJNT_SLIDE => {}
        _ => {
            return Err(err(
                "is a ball or free joint: a joint limit bounds a hinge or a slide".into(),
            ))
        }
    }
    let index = if velocity {
        model.qpos_dim() + m.jnt_dofadr()[j] as usize
    } else {
        m.jnt_qposadr()[j] as usize
    };
    let (lo, hi) = match (min.is_some() || max.is_some(), velocity, m.jnt_limited()[j]) {
        // Given bounds are the row's (one of them alone: a one-sided row).
        (true, _, _) => (min, max),
        (false, false, true) => {
            let range = m.jnt_range()[j];
            (Some(range[0]), Some(range[1]))
        }
        (false, true, _) => {
            return Err(err(
                "has no velocity range in its MJCF: a velocity limit needs min and/or max".into(),
            ))
        }
        (false, false, false) => {
            return Err(err(
                "has no range (it is not limited): give min and/or max".into()
            ))
        }
    };
    StateBound::new(name, index, lo, hi).map_err(|e| err(format!("bounds: {e}")))
}

/// Reads the site's planar position from the controller's state.
pub(crate) fn position_reader(scn: &Scenario, model: &MjcfModel) -> Result<SiteDisc, EpisodeError> {
    let (kind, name) = point(scn)?;
    SiteDisc::on_point(model, "position", kind, name, [0.0, 0.0], 1.0)
        .map_err(|e| EpisodeError::Mismatch(e.to_string()))
}

/// The MJCF robot's nominal: a desired joint acceleration `q̈*` (operational-space
/// PD of the site, joint-space PD, or a quadrotor's thrust-vector and attitude PD),
/// realised through the derived model `q̈ = f_q̈(x) + G(x) u` as the least-squares
/// input `u = G⁺ (q̈* − f_q̈)`, clamped to the input bounds at `x` (`ctrlrange`
/// narrowed by the force limits).
pub(crate) struct MjcfNominalController {
    model: MjcfModel,
    reader: SiteDisc,
    kind: MjcfNominal,
    kp: f64,
    kd: f64,
    /// The site's target: (x, y), or (x, y, z) (z = 0 for a planar goal).
    goal: [f64; 3],
    q_target: Vec<f64>,
    /// The quadrotor nominal's body (see [`quadrotor`]).
    flyer: Option<quadrotor::Flyer>,
    /// The lqr nominal's regulator (see [`lqr`]).
    regulator: Option<lqr::Regulator>,
}

impl MjcfNominalController {
    /// The scenario's nominal on the controller's `model`.
    pub(crate) fn new(scn: &Scenario, model: &MjcfModel) -> Result<Self, EpisodeError> {
        let m = spec(scn)?;
        // The joint-space nominal needs no goal; the others' is checked by the
        // scenario's validation. A planar goal has z = 0 (unread but by the quadrotor).
        let goal =
            match (&scn.goal, m.nominal) {
                (Some(g), _) if matches!(g.state.len(), 2 | 3) => [
                    g.state[0],
                    g.state[1],
                    g.state.get(2).copied().unwrap_or(0.0),
                ],
                (None, MjcfNominal::JointPd | MjcfNominal::Lqr) => [f64::NAN; 3],
                _ => return Err(EpisodeError::Mismatch(
                    "an MJCF robot's goal is a position (x, y) or (x, y, z) of its guarded point"
                        .into(),
                )),
            };
        if matches!(m.nominal, MjcfNominal::JointPd | MjcfNominal::Lqr)
            && m.q_target.len() != model.qpos_dim()
        {
            return Err(EpisodeError::Mismatch(format!(
                "mjcf.q_target has {} entries; {} has {} qpos entries",
                m.q_target.len(),
                model.source_name(),
                model.qpos_dim()
            )));
        }
        let flyer = match m.nominal {
            MjcfNominal::Quadrotor => Some(
                quadrotor::Flyer::new(model, m.attitude_kp, m.attitude_kd)
                    .map_err(EpisodeError::Mismatch)?,
            ),
            _ => None,
        };
        let regulator = match m.nominal {
            MjcfNominal::Lqr => Some(
                lqr::Regulator::new(model, &m.q_target, scn.control_dt_secs, m.kp, m.kd)
                    .map_err(EpisodeError::Mismatch)?,
            ),
            _ => None,
        };
        Ok(Self {
            regulator,
            model: model.clone(),
            reader: position_reader(scn, model)?,
            kind: m.nominal,
            kp: m.kp,
            kd: m.kd,
            goal,
            q_target: m.q_target.clone(),
            flyer,
        })
    }

    /// The nominal input at the controller's state `x` into `out`.
    pub(crate) fn control(&self, x: &[f64], out: &mut Vec<f64>) {
        let (nq, nv) = (self.model.qpos_dim(), self.model.dofs());
        if let Some(reg) = &self.regulator {
            let xv = DVector::from_column_slice(x);
            let m = self.model.input_dim();
            let (mut lo, mut hi) = (DVector::zeros(m), DVector::zeros(m));
            self.model.input_bounds_at(&xv, &mut lo, &mut hi);
            let mut u = DVector::zeros(m);
            reg.control(x, &mut u);
            out.clear();
            out.extend((0..m).map(|i| {
                let v = u[i];
                if v.is_finite() {
                    v.clamp(lo[i], hi[i])
                } else {
                    0.0
                }
            }));
            return;
        }
        let (q, qd) = (&x[..nq], DVector::from_column_slice(&x[nq..]));
        let acc = match self.kind {
            MjcfNominal::Quadrotor => {
                let (p, jac) = self.reader.site_kinematics(x);
                let j = DMatrix::from_fn(3, nv, |r, c| jac[r * nv + c]);
                let v = &j * &qd;
                let gains = quadrotor::PositionGains {
                    kp: self.kp,
                    kd: self.kd,
                    goal: self.goal,
                };
                match &self.flyer {
                    Some(fl) => fl.acceleration(x, p, [v[0], v[1], v[2]], &gains, nq, nv),
                    None => DVector::zeros(nv),
                }
            }
            // Handled above (the regulator gives the input itself).
            MjcfNominal::Lqr => DVector::zeros(nv),
            MjcfNominal::JointPd => {
                // q_target ⊖ q (MuJoCo's difference of positions: quaternions too).
                let mut err = vec![0.0; nv];
                self.model.qpos_difference(q, &self.q_target, &mut err);
                DVector::from_fn(nv, |i, _| self.kp * err[i] - self.kd * qd[i])
            }
            MjcfNominal::SitePd => {
                let (p, jac) = self.reader.site_kinematics(x);
                // The planar rows (world x, y) of the translational Jacobian.
                let j = DMatrix::from_fn(2, nv, |r, c| jac[r * nv + c]);
                let pd = &j * &qd;
                let a_x =
                    DVector::from_fn(2, |r, _| self.kp * (self.goal[r] - p[r]) - self.kd * pd[r]);
                let j_pinv = j
                    .clone()
                    .pseudo_inverse(1e-9)
                    .unwrap_or_else(|_| DMatrix::zeros(nv, 2));
                // The joints the site does not see are damped in the null space.
                let null = DMatrix::identity(nv, nv) - &j_pinv * &j;
                &j_pinv * a_x - null * (&qd * self.kd)
            }
        };
        let xv = DVector::from_column_slice(x);
        let f = self.model.f(&xv);
        let g = self.model.g(&xv);
        let m = g.ncols();
        let (mut lo, mut hi) = (DVector::zeros(m), DVector::zeros(m));
        self.model.input_bounds_at(&xv, &mut lo, &mut hi);
        let f_acc = f.rows(nq, nv).into_owned();
        let g_acc = g.rows(nq, nv).into_owned();
        let u = g_acc
            .pseudo_inverse(1e-9)
            .map(|gp| gp * (acc - f_acc))
            .unwrap_or_else(|_| DVector::zeros(m));
        out.clear();
        out.extend((0..m).map(|i| {
            let v = u[i];
            if v.is_finite() {
                v.clamp(lo[i], hi[i])
            } else {
                0.0
            }
        }));
    }

    /// The site's planar position at `x`.
    pub(crate) fn position(&self, x: &[f64]) -> [f64; 2] {
        let p = self.reader.site_position(x);
        [p[0], p[1]]
    }

    /// The site's world position at `x`.
    pub(crate) fn point(&self, x: &[f64]) -> [f64; 3] {
        self.reader.site_position(x)
    }
}
