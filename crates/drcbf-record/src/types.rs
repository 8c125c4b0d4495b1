//! Plain-data inputs of the recorder: shapes, poses and per-step diagnostics.
//!
//! Nothing here knows about MuJoCo or the filter: the closed loop copies its
//! numbers into these types and hands them over. Lengths are metres, times
//! seconds (or microseconds where the name says `_us`), angles radians.

/// Shape of a geom, sized as in MuJoCo (half sizes, not full sizes), expressed
/// in the geom's own frame: centred on its origin, axis of revolution along +Z.
#[derive(Debug, Clone, PartialEq)]
pub enum GeomShape {
    /// A box with the given half extents along x, y, z.
    Box {
        /// Half extents, metres.
        half_extents: [f64; 3],
    },
    /// A sphere.
    Sphere {
        /// Radius, metres.
        radius: f64,
    },
    /// An ellipsoid with the given semi-axes.
    Ellipsoid {
        /// Semi-axes along x, y, z, metres.
        half_extents: [f64; 3],
    },
    /// A capsule along Z: a cylinder of `2 * half_length` with hemispherical caps.
    Capsule {
        /// Radius, metres.
        radius: f64,
        /// Half the length of the cylindrical part, metres.
        half_length: f64,
    },
    /// A cylinder along Z of length `2 * half_length`.
    Cylinder {
        /// Radius, metres.
        radius: f64,
        /// Half the length, metres.
        half_length: f64,
    },
    /// A flat rectangle in the geom's XY plane. MuJoCo's size 0 means an infinite
    /// plane; the caller picks a finite extent to draw.
    Plane {
        /// Half extents along x and y, metres.
        half_extents: [f64; 2],
    },
    /// A triangle mesh (MuJoCo's mesh geom), drawn as its triangles.
    Mesh {
        /// Vertex positions in the geom's frame, metres.
        vertices: Vec<[f64; 3]>,
        /// Triangles, as indices into `vertices` (counter-clockwise seen from
        /// outside, as MuJoCo stores them).
        triangles: Vec<[u32; 3]>,
    },
}

/// A named, coloured geom shape.
#[derive(Debug, Clone, PartialEq)]
pub struct GeomVisual {
    /// Name, used as the last entity path part.
    pub name: String,
    /// Shape in the geom's frame.
    pub shape: GeomShape,
    /// Colour, RGBA in `[0, 1]` (MuJoCo's `geom_rgba`); alpha below 1 is drawn
    /// translucent.
    pub rgba: [f32; 4],
}

/// Position and orientation of a frame in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Position, metres (MuJoCo's `xpos`).
    pub pos: [f64; 3],
    /// Rotation matrix, row-major (MuJoCo's `xmat`): `mat[3 * r + c]`.
    pub mat: [f64; 9],
}

impl Pose {
    /// The identity rotation.
    pub const IDENTITY_MAT: [f64; 9] = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];

    /// A pose at `pos` with no rotation.
    pub fn from_position(pos: [f64; 3]) -> Self {
        Self {
            pos,
            mat: Self::IDENTITY_MAT,
        }
    }
}

/// A geom placed in the world (obstacles, floor).
#[derive(Debug, Clone, PartialEq)]
pub struct PlacedGeom {
    /// What it looks like.
    pub visual: GeomVisual,
    /// Where it is.
    pub pose: Pose,
}

/// The noisy region around an obstacle, drawn as two rings in the plane of motion.
#[derive(Debug, Clone, PartialEq)]
pub struct NoiseBand {
    /// Name of the obstacle the band belongs to; the band is logged under it.
    pub obstacle: String,
    /// Centre of both rings in the world, metres.
    pub center: [f64; 3],
    /// Radius of the inner ring, metres.
    pub inner_radius_m: f64,
    /// Radius of the outer ring, metres.
    pub outer_radius_m: f64,
    /// Normal of the rings' plane (the plane of motion): `[0, 0, 1]` for
    /// horizontal rings.
    pub normal: [f64; 3],
    /// Colour of the rings, RGBA in `[0, 1]`.
    pub rgba: [f32; 4],
}

/// The goal, drawn as a point whose radius is the goal tolerance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Goal {
    /// Position, metres.
    pub position: [f64; 3],
    /// Tolerance radius, metres.
    pub radius_m: f64,
}

/// Everything static in the scene, logged once with [`crate::Recorder::log_scene_static`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Scene {
    /// The floor, if any.
    pub floor: Option<PlacedGeom>,
    /// Obstacles; each is logged under its `visual.name`.
    pub obstacles: Vec<PlacedGeom>,
    /// Walls (half-planes), logged as obstacles are but left out of
    /// [`Scene::bounds`]: they span the scene many times over, and the camera and
    /// floor would fit them instead of where the robots go.
    pub walls: Vec<PlacedGeom>,
    /// Noise bands, each under its obstacle's entity.
    pub bands: Vec<NoiseBand>,
    /// The goal, if any.
    pub goal: Option<Goal>,
    /// Reference path (world positions, metres); not logged when empty.
    pub reference: Vec<[f64; 3]>,
}

impl GeomShape {
    /// Radius of a sphere about the geom's origin that holds the shape.
    pub fn bounding_radius(&self) -> f64 {
        let norm = |h: &[f64]| h.iter().map(|v| v * v).sum::<f64>().sqrt();
        match self {
            GeomShape::Box { half_extents } | GeomShape::Ellipsoid { half_extents } => {
                norm(half_extents)
            }
            GeomShape::Sphere { radius } => *radius,
            GeomShape::Capsule {
                radius,
                half_length,
            } => radius + half_length,
            GeomShape::Cylinder {
                radius,
                half_length,
            } => norm(&[*radius, *half_length]),
            GeomShape::Plane { half_extents } => norm(half_extents),
            GeomShape::Mesh { vertices, .. } => {
                vertices.iter().map(|v| norm(v)).fold(0.0, f64::max)
            }
        }
    }
}

impl Scene {
    /// The axis-aligned box `(min, max)` holding the obstacles, their bands,
    /// the goal and the reference path — everything but the floor and the walls — or `None`
    /// for an empty scene.
    pub fn bounds(&self) -> Option<([f64; 3], [f64; 3])> {
        let mut b: Option<([f64; 3], [f64; 3])> = None;
        let mut add = |p: [f64; 3], r: f64| {
            let (lo, hi) = b.get_or_insert((p, p));
            for i in 0..3 {
                lo[i] = lo[i].min(p[i] - r);
                hi[i] = hi[i].max(p[i] + r);
            }
        };
        for o in &self.obstacles {
            add(o.pose.pos, o.visual.shape.bounding_radius());
        }
        for band in &self.bands {
            add(band.center, band.outer_radius_m);
        }
        if let Some(g) = &self.goal {
            add(g.position, g.radius_m);
        }
        for &p in &self.reference {
            add(p, 0.0);
        }
        b
    }
}

/// Per-obstacle diagnostics of one control step.
#[derive(Debug, Clone, PartialEq)]
pub struct ObstacleStep {
    /// Obstacle name, the last part of its plot paths.
    pub name: String,
    /// Barrier value h(x) at the nominal (noise-free) state; safe when ≤ 0.
    pub h: f64,
    /// Risk R(x) = ρ(h(x, w_1..w_N)) of the sampled barrier values, when the filter
    /// estimates one (every drcbf filter does, whether its row enforces it or not).
    pub risk: Option<f64>,
    /// The function the filter's QP row keeps ≤ 0 when it is not R itself (ψ of the
    /// high-order filters, ρ(ψ_m) of the approximate one, the CVaR of the condition
    /// of `cvar-cbc`).
    pub row_value: Option<f64>,
    /// Value at risk, when the measure has one.
    pub var: Option<f64>,
    /// W1 between the world's law and the controller's samples at this step, when
    /// evaluated (the premise of the guarantee is W1 ≤ ε).
    pub w1_to_samples: Option<f64>,
    /// Whether the premise of the guarantee held at this step (1) or not (0).
    pub premise_held: Option<bool>,
    /// Value of the barrier condition (≤ 0 when met), e.g. ∇R·ẋ + κR.
    pub slack: f64,
    /// Whether the QP row bound the input this step (a positive dual).
    pub active: bool,
    /// The slack the relaxed QP put on the row (0 when the hard QP was solved).
    pub relaxation: f64,
}

impl ObstacleStep {
    /// The row's state as plotted and marked: 0 inactive, 1 active, 2 relaxed.
    pub fn row_state(&self) -> u8 {
        if self.relaxation > 0.0 {
            2
        } else {
            u8::from(self.active)
        }
    }
}

/// Diagnostics of one control step of one controller.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StepRecord {
    /// Step index, the `step` timeline.
    pub step: i64,
    /// Simulated time, seconds, the `sim_time` timeline.
    pub time_secs: f64,
    /// Per-obstacle values, in any order; each obstacle gets its own series.
    pub obstacles: Vec<ObstacleStep>,
    /// Nominal control.
    pub u_nom: Vec<f64>,
    /// Filtered (applied) control.
    pub u: Vec<f64>,
    /// CLF relaxation, if the QP has one.
    pub delta: Option<f64>,
    /// QP status as a number for the plot (the caller's encoding, e.g. 0 = optimal).
    pub qp_status_code: i64,
    /// QP status as text; a change from the previous step is logged as an event.
    pub qp_status: String,
    /// Time spent on the risk program, microseconds, if there is one.
    pub risk_solve_time_us: Option<f64>,
    /// Time spent on the control QP, microseconds.
    pub qp_solve_time_us: f64,
    /// World poses of the robot geoms, in the order they were passed to
    /// [`crate::Recorder::log_robot_geoms_static`].
    pub robot_geom_poses: Vec<Pose>,
    /// Robot position for the trajectory, metres.
    pub robot_position: [f64; 3],
    /// World position of the point the barriers guard (`[x, y, z]`, metres),
    /// if the caller has one: logged as three series, `x`, `y` and `z`.
    pub guarded_point: Option<[f64; 3]>,
}

/// Severity of an event in `events/<controller>`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EventLevel {
    /// Detail, e.g. a QP status change.
    Debug,
    /// Normal progress, e.g. episode end at the goal.
    Info,
    /// Something the filter handled, e.g. a fallback or input saturation.
    Warn,
    /// A safety failure, e.g. a collision.
    Error,
}
