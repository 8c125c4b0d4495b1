//! Resolving a model's robot once at load time: its kind, joints, actuators,
//! sites, obstacle geoms and realised twins (the [`ModelIndex`] every plant reads).

use super::*;
use crate::geometry::{quat_to_mat, GeomType, GEOMETRY_TOL};

// What a MuJoCo model of each robot must hold (its joints, in state order).
/// Joint types and local axes the analytic model assumes, in state order.
pub(super) fn joint_spec(robot: Robot) -> [(MjtJoint, [f64; 3]); 3] {
    const H: MjtJoint = MjtJoint::mjJNT_HINGE;
    const S: MjtJoint = MjtJoint::mjJNT_SLIDE;
    match robot {
        // The diff-drive's joints are resolved by `crate::diffdrive::build`, an MJCF
        // robot's by `resolve_mjcf_joints`: neither reads this.
        Robot::Unicycle | Robot::DiffDrive | Robot::Mjcf => [
            (S, [1.0, 0.0, 0.0]),
            (S, [0.0, 1.0, 0.0]),
            (H, [0.0, 0.0, 1.0]),
        ],
        Robot::PlanarQuadcopter => [
            (S, [1.0, 0.0, 0.0]),
            (S, [0.0, 0.0, 1.0]),
            (H, [0.0, 1.0, 0.0]),
        ],
    }
}

pub(super) fn detect_kind(model: &MjModel, source_name: &str) -> Result<Robot, SimError> {
    if model
        .name_to_id(MjtObjBase::mjOBJ_ACTUATOR, "thrust_r")
        .is_some()
    {
        Ok(Robot::PlanarQuadcopter)
    } else if model.name_to_id(MjtObjBase::mjOBJ_ACTUATOR, "vx").is_some() {
        Ok(Robot::Unicycle)
    } else if model
        .name_to_id(MjtObjBase::mjOBJ_ACTUATOR, "wheel_l")
        .is_some()
    {
        Ok(Robot::DiffDrive)
    } else {
        Err(SimError::UnknownRobot {
            source_name: source_name.to_string(),
        })
    }
}

type Missing<'a> = &'a dyn Fn(&'static str, &str) -> SimError;
type Invalid<'a> = &'a dyn Fn(&'static str, &str, String) -> SimError;

/// The joints' addresses in state order, the robot's body and (diff-drive) its wheels.
type Joints = (
    Vec<usize>,
    Vec<usize>,
    usize,
    Option<crate::diffdrive::DiffDriveLayout>,
);

/// The actuators in input order and their control ranges.
type Actuators = (Vec<usize>, Vec<f64>, Vec<f64>);

/// Every geom, the obstacles among them, and each geom's obstacle index.
type Geoms = (Vec<GeomInfo>, Vec<Obstacle>, Vec<Option<usize>>);

pub(super) fn build_index(
    model: &MjModel,
    source_name: &str,
    kind: Robot,
    obstacle_names: Option<&[String]>,
) -> Result<ModelIndex, SimError> {
    let missing = |element, name: &str| SimError::Missing {
        source_name: source_name.to_string(),
        element,
        name: name.to_string(),
        kind: kind.label(),
    };
    let invalid = |element, name: &str, problem: String| SimError::Invalid {
        source_name: source_name.to_string(),
        element,
        name: name.to_string(),
        problem,
    };
    let (qpos_adr, dof_adr, robot_body, diffdrive) =
        resolve_joints(model, source_name, kind, &missing, &invalid)?;
    let (actuators, ctrl_lo, ctrl_hi) = resolve_actuators(model, kind, &missing, &invalid)?;
    let (mut geoms, obstacles, geom_obstacle) =
        scan_geoms(model, kind, robot_body, obstacle_names, &invalid)?;
    let realised_twins = crate::realise::find_twins(model, &obstacles, &mut geoms, &invalid)?;
    let robot_collision_geoms = geoms
        .iter()
        .filter(|g| g.is_robot && g.collides)
        .map(|g| g.id)
        .collect();

    let (contact_blind, distance_geoms) = contact_blindness(model, &geoms, &obstacles);
    Ok(ModelIndex {
        contact_blind,
        distance_geoms,
        kind,
        robot_body,
        qpos_adr,
        dof_adr,
        actuators,
        ctrl_lo,
        ctrl_hi,
        geom_obstacle,
        obstacles,
        geoms,
        realised_twins,
        robot_collision_geoms,
        diffdrive,
    })
}

/// Joints: x, y, theta on one body, with the types and axes the analytic model
/// assumes (the diff-drive: a free joint and two wheel hinges).
fn resolve_joints(
    model: &MjModel,
    source_name: &str,
    kind: Robot,
    missing: Missing<'_>,
    invalid: Invalid<'_>,
) -> Result<Joints, SimError> {
    if kind == Robot::Mjcf {
        return resolve_mjcf_joints(model, missing);
    }
    let mut qpos_adr = vec![0; 3];
    let mut dof_adr = vec![0; 3];
    let mut robot_body = None;
    let mut diffdrive = None;
    if kind == Robot::DiffDrive {
        let (d, q, v) = crate::diffdrive::build(model, source_name)?;
        robot_body = Some(d.body);
        qpos_adr = q.to_vec();
        dof_adr = v.to_vec();
        diffdrive = Some(d);
    }
    let generic_joints = if kind == Robot::DiffDrive {
        Vec::new()
    } else {
        kind.joints().into_iter().zip(joint_spec(kind)).collect()
    };
    for (i, (name, (jtype, axis))) in generic_joints.into_iter().enumerate() {
        let j = model
            .name_to_id(MjtObjBase::mjOBJ_JOINT, name)
            .ok_or_else(|| missing("joint", name))?;
        if model.jnt_type()[j] != jtype {
            let expected = if jtype == MjtJoint::mjJNT_SLIDE {
                "slide"
            } else {
                "hinge"
            };
            return Err(invalid(
                "joint",
                name,
                format!("must be a {expected} joint"),
            ));
        }
        let a = model.jnt_axis()[j];
        if (0..3).any(|k| (a[k] - axis[k]).abs() > GEOMETRY_TOL) {
            return Err(invalid(
                "joint",
                name,
                format!("axis {a:?} must be {axis:?}"),
            ));
        }
        let body = model.jnt_bodyid()[j] as usize;
        match robot_body {
            None => robot_body = Some(body),
            Some(b) if b != body => {
                return Err(invalid(
                    "joint",
                    name,
                    "must be on the same body as joint `x`".into(),
                ))
            }
            Some(_) => {}
        }
        qpos_adr[i] = model.jnt_qposadr()[j] as usize;
        dof_adr[i] = model.jnt_dofadr()[j] as usize;
    }
    let robot_body = robot_body.ok_or_else(|| missing("joint", "x"))?;
    if kind != Robot::DiffDrive && model.body_jntnum()[robot_body] != 3 {
        return Err(invalid(
            "body",
            model
                .id_to_name(MjtObjBase::mjOBJ_BODY, robot_body)
                .unwrap_or("<robot>"),
            "must have exactly the joints x, y, theta".into(),
        ));
    }
    Ok((qpos_adr, dof_adr, robot_body, diffdrive))
}

/// An MJCF robot's joints: every `qpos` and `qvel` coordinate in order (the state is
/// `(qpos, qvel)`: hinges, slides, balls and free joints); its body is the first
/// joint's.
fn resolve_mjcf_joints(model: &MjModel, missing: Missing<'_>) -> Result<Joints, SimError> {
    if model.njnt() == 0 {
        return Err(missing("joint", "any"));
    }
    let qpos_adr = (0..model.nq() as usize).collect();
    let dof_adr = (0..model.nv() as usize).collect();
    let robot_body = model.jnt_bodyid()[0] as usize;
    Ok((qpos_adr, dof_adr, robot_body, None))
}

/// Actuators in input order, with finite control ranges, and the sites the model
/// needs.
fn resolve_actuators(
    model: &MjModel,
    kind: Robot,
    missing: Missing<'_>,
    invalid: Invalid<'_>,
) -> Result<Actuators, SimError> {
    let mut actuators = Vec::new();
    let mut ctrl_lo = Vec::new();
    let mut ctrl_hi = Vec::new();
    // An MJCF robot: every actuator, in model order.
    let all: Vec<String> = if kind == Robot::Mjcf {
        (0..model.nu() as usize)
            .map(|a| {
                model
                    .id_to_name(MjtObjBase::mjOBJ_ACTUATOR, a)
                    .map_or_else(|| format!("actuator {a}"), str::to_string)
            })
            .collect()
    } else {
        kind.actuators().iter().map(|s| (*s).to_string()).collect()
    };
    if all.is_empty() {
        return Err(missing("actuator", "any"));
    }
    for (k, name) in all.iter().enumerate() {
        let name = name.as_str();
        let a = if kind == Robot::Mjcf {
            k
        } else {
            model
                .name_to_id(MjtObjBase::mjOBJ_ACTUATOR, name)
                .ok_or_else(|| missing("actuator", name))?
        };
        let range = model.actuator_ctrlrange()[a];
        if !model.actuator_ctrllimited()[a]
            || range[0] >= range[1]
            || !range.iter().all(|v| v.is_finite())
        {
            return Err(invalid(
                "actuator",
                name,
                "needs a ctrlrange lo < hi".into(),
            ));
        }
        actuators.push(a);
        ctrl_lo.push(range[0]);
        ctrl_hi.push(range[1]);
    }
    if kind == Robot::Unicycle && model.name_to_id(MjtObjBase::mjOBJ_SITE, "base").is_none() {
        return Err(missing("site", "base"));
    }
    for name in match kind {
        Robot::Unicycle | Robot::DiffDrive | Robot::Mjcf => &[][..],
        Robot::PlanarQuadcopter => &["rotor_r", "rotor_l"][..],
    } {
        if model.name_to_id(MjtObjBase::mjOBJ_SITE, name).is_none() {
            return Err(missing("site", name));
        }
    }
    Ok((actuators, ctrl_lo, ctrl_hi))
}

/// Geoms and obstacles: the robot's geoms are its body's and every body's below it;
/// the obstacles are the geoms named in `obstacle_names` (the ones placed for a
/// scenario), else every geom whose name starts with `obstacle`.
fn scan_geoms(
    model: &MjModel,
    kind: Robot,
    robot_body: usize,
    obstacle_names: Option<&[String]>,
    invalid: Invalid<'_>,
) -> Result<Geoms, SimError> {
    let ngeom = model.ngeom() as usize;
    let mut geoms = Vec::with_capacity(ngeom);
    let mut obstacles = Vec::new();
    let mut geom_obstacle = Vec::with_capacity(ngeom);
    let normal = kind.plane_normal();
    for g in 0..ngeom {
        let name = model
            .id_to_name(MjtObjBase::mjOBJ_GEOM, g)
            .map(str::to_string);
        let shape = GeomType::from_mj(model.geom_type()[g]);
        let body = model.geom_bodyid()[g] as usize;
        // The robot is its body and every body below it (the diff-drive's wheels).
        let mut on_robot = body == robot_body;
        let mut b = body;
        while !on_robot && b != 0 {
            b = model.body_parentid()[b] as usize;
            on_robot = b == robot_body;
        }
        let is_obstacle = name.as_deref().is_some_and(|n| match obstacle_names {
            Some(names) => names.iter().any(|o| o == n),
            None => n.starts_with("obstacle"),
        });
        let mut obstacle_index = None;
        if let (true, Some(n)) = (is_obstacle, name.as_deref()) {
            if body != 0 {
                return Err(invalid(
                    "geom",
                    n,
                    "obstacles must be static geoms of the world body".into(),
                ));
            }
            let r = quat_to_mat(model.geom_quat()[g]);
            let axis_dot = (0..3).map(|i| r[i][2] * normal[i]).sum::<f64>().abs();
            match shape {
                // A box is a wall (an obstacle `kind = "half-plane"`).
                GeomType::Sphere | GeomType::Box => {}
                GeomType::Cylinder if (axis_dot - 1.0).abs() < 1e-6 => {}
                // An MJCF robot's geometry barriers keep it from any static geom
                // (capsules, boxes, …): contacts and mj_geomDistance see them all.
                _ if kind == Robot::Mjcf => {}
                _ => {
                    return Err(invalid(
                        "geom",
                        n,
                        format!("obstacles must be spheres, boxes (walls) or cylinders with axis {normal:?}"),
                    ))
                }
            }
            obstacle_index = Some(obstacles.len());
            obstacles.push(Obstacle {
                name: n.to_string(),
                geom_id: g,
                centre: kind.world_to_plane(model.geom_pos()[g]),
                // A sphere's or pillar's radius; a bounding radius for the other
                // shapes an MJCF robot's geometry barriers take.
                radius_m: match shape {
                    GeomType::Sphere | GeomType::Cylinder => model.geom_size()[g][0],
                    _ => model.geom_rbound()[g],
                },
            });
        }
        geom_obstacle.push(obstacle_index);
        geoms.push(GeomInfo {
            id: g,
            name,
            shape,
            size: model.geom_size()[g],
            rgba: model.geom_rgba()[g],
            is_robot: on_robot,
            is_obstacle,
            collides: model.geom_contype()[g] != 0 || model.geom_conaffinity()[g] != 0,
            realised_of: None,
        });
    }
    Ok((geoms, obstacles, geom_obstacle))
}

/// Whether MuJoCo's collision detection can report the robot touching an obstacle:
/// not when contacts are disabled (`<flag contact="disable"/>`), nor when no robot
/// geom's `contype`/`conaffinity` meets an obstacle's (MuJoCo's rule: a pair collides
/// if `contype₁ & conaffinity₂` or `contype₂ & conaffinity₁` is nonzero). Then the
/// reason, and the robot geoms to measure by distance instead: its colliding ones,
/// else all of them.
fn contact_blindness(
    model: &MjModel,
    geoms: &[GeomInfo],
    obstacles: &[Obstacle],
) -> (Option<String>, Vec<usize>) {
    if obstacles.is_empty() {
        return (None, Vec::new());
    }
    let robot: Vec<usize> = geoms.iter().filter(|g| g.is_robot).map(|g| g.id).collect();
    let (ct, ca) = (model.geom_contype(), model.geom_conaffinity());
    let meets = |r: usize| {
        obstacles
            .iter()
            .any(|o| (ct[r] & ca[o.geom_id]) != 0 || (ct[o.geom_id] & ca[r]) != 0)
    };
    let disabled =
        model.opt().disableflags & mujoco_rs::prelude::MjtDisableBit::mjDSBL_CONTACT as i32 != 0;
    let reason = if disabled {
        "the model disables contacts (<flag contact=\"disable\"/>)".to_string()
    } else if robot.iter().any(|&r| meets(r)) {
        return (None, Vec::new());
    } else {
        "no robot geom's contype/conaffinity meets an obstacle's".to_string()
    };
    let colliding: Vec<usize> = robot
        .iter()
        .copied()
        .filter(|&r| ct[r] != 0 || ca[r] != 0)
        .collect();
    let measured = if colliding.is_empty() {
        robot
    } else {
        colliding
    };
    (Some(reason), measured)
}
