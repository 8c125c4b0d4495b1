//! Safety constraints `h(x, w) ≤ 0` with analytic state derivatives.
//!
//! [`Barrier`] is the math the filters need: the value, state gradient and Hessian of
//! `h(x, w)`, the dimension of `w` and how `w` enters. Drawing and clearance are a
//! separate, optional [`Shape`]. The built-in barriers act on a planar position
//! `p = (x[i], x[j])` of the state (`[i, j] = [0, 1]` unless set with
//! `with_position`) and say how their noise enters:
//!
//! | type | `h(x, w)` | noise |
//! |---|---|---|
//! | [`CircularObstacle`] | `ρ² − ‖p − c‖² + w` | additive, `w ∈ ℝ` |
//! | [`NoisyRimObstacle`] | `ρ² − ‖p − c‖² + σ(x) ξ` | state-dependent scale, `ξ ∈ ℝ` |
//! | [`UncertainCentreObstacle`] | `ρ² − ‖p − (c + w)‖²` | uncertain centre, `w ∈ ℝ²` |
//! | [`SphereObstacle`] | `ρ² − ‖p₃ − c‖²` + w, `p₃, c ∈ ℝ³` | additive, `w ∈ ℝ` |
//! | [`BoxObstacle`] | `ρ² − d(p, rectangle)² + w` | additive, `w ∈ ℝ` |
//! | [`HalfPlane`] | `n̂·p − b + w` (`p ∈ ℝ²` or `ℝ³`, `n̂` a unit normal) | additive, `w ∈ ℝ` \[m\] |
//! | [`StateBound`] | `x_i − max + w`, `min − x_i + w`, or `((x_i − m)² − r²)/(2r) + w` | additive, `w ∈ ℝ` (units of `x_i`) |
//!
//! with the "noisy rim" scale `σ(x) = σ₀ + σ₁ exp(−(‖p − c‖ − ρ)² / (2 b²))`: the
//! noise is strongest on the obstacle's rim, like the shaded band of the paper's
//! figures.
//!
//! How each kind of noise reaches the risk layer: `docs/math.md#the-safety-constraint`.

use serde::{Deserialize, Serialize};

use crate::error::ParamError;

mod bound;
mod plane;
mod rect;
mod sphere;
pub use bound::StateBound;
pub use plane::HalfPlane;
pub use rect::BoxObstacle;
pub use sphere::SphereObstacle;

mod geometry_spec;
pub use geometry_spec::{GeometryShape, GeometrySpec, PlacedShape, RobotGeoms};

/// How the noise enters `h`; the risk layer uses it to pick its fast path and to
/// form the state gradient of the support bounds and of the ball radius.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NoiseEntry {
    /// `h(x, w) = h₀(x) + w`, `w` scalar, so `∇ₓh` and `∇²ₓh` do not depend on `w`:
    /// the filters evaluate `h(x, 0)`, `∇ₓh(x, 0)` and `∇²ₓh(x, 0)` once per step and
    /// form `h(x, 0) + w_m` for the samples.
    Additive,
    /// `h(x, ξ) = h₀(x) + σ(x) ξ`, `ξ` scalar, with `σ(x)`, its gradient and Hessian
    /// in the two state coordinates `position` (σ depends on no other coordinate);
    /// the filters form `h(x, 0) + σ ξ_m` for the samples.
    Scaled {
        /// σ(x).
        sigma: f64,
        /// ∂σ/∂(x\[position\[0\]\], x\[position\[1\]\]).
        dsigma: [f64; 2],
        /// The matching 2 × 2 Hessian, row-major (the support bounds `h₀ + σ ξ_hi`
        /// and the ball radius `σ ε` curve with it, so the high-order filters need
        /// it).
        d2sigma: [f64; 4],
        /// The state indices σ depends on.
        position: [usize; 2],
    },
    /// `h(x, w) = ρ² − ‖p − (c + w)‖²`, `w ∈ ℝ²`, `p = (x[position[0]],
    /// x[position[1]])`: a disc whose centre is uncertain. The filters solve the
    /// exact second-order cone program of the W1 ball for it.
    UncertainCentre {
        /// Nominal centre `c`.
        centre: [f64; 2],
        /// Radius `ρ`.
        radius: f64,
        /// The state indices of `p`.
        position: [usize; 2],
    },
    /// Anything else: only per-sample values count.
    General,
}

impl NoiseEntry {
    /// σ where `h = h₀ + σw` rises with a scalar w (1 for additive noise, σ for a
    /// scaled entry with σ > 0); `None` otherwise.
    pub fn rising_scale(&self) -> Option<f64> {
        match *self {
            NoiseEntry::Additive => Some(1.0),
            NoiseEntry::Scaled { sigma, .. } if sigma > 0.0 => Some(sigma),
            _ => None,
        }
    }
}

/// A safety constraint `h(x, w) ≤ 0` with analytic `∇ₓh` and `∇²ₓh`.
///
/// `x` is the full state; `w` the noise sample (length [`Barrier::noise_dim`]).
/// Gradients are written into `grad` (length `x.len()`), Hessians into the
/// row-major `hess` (length `x.len()²`); both are *overwritten*. The noise-free
/// barrier is `h(x, 0)` with `0` of length `noise_dim`.
pub trait Barrier: Send + Sync + std::fmt::Debug {
    /// Name of the obstacle (used in diagnostics and recordings).
    fn name(&self) -> &str;
    /// Dimension of the noise sample.
    fn noise_dim(&self) -> usize;
    /// `h(x, w)`.
    fn value(&self, x: &[f64], w: &[f64]) -> f64;
    /// `∇ₓh(x, w)`.
    fn gradient(&self, x: &[f64], w: &[f64], grad: &mut [f64]);
    /// `∇²ₓh(x, w)`, row-major.
    fn hessian(&self, x: &[f64], w: &[f64], hess: &mut [f64]);
    /// How the noise enters at `x`.
    fn noise_entry(&self, x: &[f64]) -> NoiseEntry;
    /// `h(x, w_s)` for the samples `ws` (`out.len()` rows of
    /// [`Barrier::noise_dim`] entries, row-major) into `out`. The risk path calls
    /// it once per obstacle where it needs every sample's value. Default:
    /// [`Barrier::value`] per sample, in order; a barrier with a fixed cost per
    /// call (a Python callback) overrides it with one call for all samples.
    fn values_into(&self, x: &[f64], ws: &[f64], out: &mut [f64]) {
        let d = self.noise_dim().max(1);
        for (o, w) in out.iter_mut().zip(ws.chunks_exact(d)) {
            *o = self.value(x, w);
        }
    }
    /// `∇ₓh(x, w_s)` for the samples `ws` into the rows of `out` (`N × x.len()`,
    /// row-major). Default: [`Barrier::gradient`] per sample, in order.
    fn gradients_into(&self, x: &[f64], ws: &[f64], out: &mut [f64]) {
        let (d, n) = (self.noise_dim().max(1), x.len());
        if n == 0 {
            return;
        }
        for (o, w) in out.chunks_exact_mut(n).zip(ws.chunks_exact(d)) {
            self.gradient(x, w, o);
        }
    }
    /// Whether [`Barrier::gradients_into`] over all samples is cheaper than the
    /// single calls the risk path makes only for samples of non-zero weight (false
    /// by default: the built-in barriers keep their per-sample path).
    fn batched(&self) -> bool {
        false
    }
    /// The obstacle's physical shape, for drawing and clearance (`None`: the
    /// barrier has none; recordings then draw nothing and clearance is NaN).
    fn shape(&self) -> Option<&dyn Shape> {
        None
    }
    /// The shortest state this barrier can read (one past the largest state index it
    /// reads; 0 when it does not say): a filter over a shorter state is refused at
    /// build, naming both lengths, instead of indexing past the state.
    fn min_state_dim(&self) -> usize {
        0
    }
    /// Names of the barrier's differentiable parameters, in the order of
    /// [`Barrier::parameters`] (none by default). The filter names them
    /// `<obstacle>.<name>` among its θ (`docs/derivatives.md`).
    fn parameter_names(&self) -> &'static [&'static str] {
        &[]
    }
    /// The parameters' values into `out` (length `parameter_names().len()`).
    fn parameters(&self, _out: &mut [f64]) {}
    /// Sets the parameters (length `parameter_names().len()`, checked by the
    /// caller). `Err((index, reason))` names the first value outside its domain
    /// and leaves the barrier unchanged.
    fn set_parameters(&mut self, _v: &[f64]) -> Result<(), (usize, &'static str)> {
        Ok(())
    }
}

/// The first entry of `v` that is not finite, or (for the indices in `positive`)
/// not `> 0`, as a barrier parameter error.
pub(crate) fn check_params(v: &[f64], positive: &[usize]) -> Result<(), (usize, &'static str)> {
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err((i, "must be finite"));
    }
    match positive
        .iter()
        .find(|&&i| v.get(i).is_some_and(|x| *x <= 0.0))
    {
        Some(&i) => Err((i, "must be > 0")),
        None => Ok(()),
    }
}

/// What a recording draws for an obstacle \[m\], in the coordinates of the position
/// the barrier reads: a built-in robot's plane of motion (`(x, z)` for the planar
/// quadcopter, as its discs), an MJCF robot's world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outline {
    /// A disc in the x–y plane.
    Disc {
        /// Centre `(x, y)`.
        centre: [f64; 2],
        /// Radius.
        radius: f64,
    },
    /// A ball in 3-D.
    Ball {
        /// Centre `(x, y, z)`.
        centre: [f64; 3],
        /// Radius.
        radius: f64,
    },
    /// The half-space `n̂·p > b` (`n̂` a unit normal; `n̂_z = 0` for a planar one).
    HalfPlane {
        /// Unit normal `n̂`, pointing into the unsafe side.
        normal: [f64; 3],
        /// Offset `b` along `n̂`.
        offset: f64,
    },
    /// Nothing to draw (a bound on a state coordinate).
    None,
}

/// The physical shape of an obstacle: what recordings draw and what clearance is
/// measured to (not used by the filters).
pub trait Shape {
    /// Centre and radius of the disc that draws the obstacle (a ball's x, y and
    /// radius); `None` for a shape that is no disc (a half-plane, a state bound).
    fn disc(&self) -> Option<([f64; 2], f64)>;
    /// Signed clearance from the obstacle's boundary (negative inside) \[m\]; NaN
    /// for a shape without geometry.
    fn clearance(&self, x: &[f64]) -> f64;
    /// What draws it: by default the [`Shape::disc`], or nothing without one.
    fn outline(&self) -> Outline {
        match self.disc() {
            Some((centre, radius)) => Outline::Disc { centre, radius },
            None => Outline::None,
        }
    }
}

/// Clearance of `b` at `x`, NaN when it has no [`Shape`].
pub fn clearance(b: &dyn Barrier, x: &[f64]) -> f64 {
    b.shape().map_or(f64::NAN, |s| s.clearance(x))
}

/// The disc drawing `b`, if it has a [`Shape`] that is a disc.
pub fn disc(b: &dyn Barrier) -> Option<([f64; 2], f64)> {
    b.shape().and_then(|s| s.disc())
}

/// The outline drawing `b` ([`Outline::None`] without a [`Shape`]).
pub fn outline(b: &dyn Barrier) -> Outline {
    b.shape().map_or(Outline::None, |s| s.outline())
}

/// Serializable description of a barrier, as scenario files spell it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum BarrierSpec {
    /// Circular obstacle with additive noise (the paper's).
    Circle {
        /// Name.
        name: String,
        /// Centre `c` \[m\].
        centre: [f64; 2],
        /// Radius `ρ` \[m\].
        radius: f64,
    },
    /// Circular obstacle whose noise scale peaks on its rim.
    NoisyRim {
        /// Name.
        name: String,
        /// Centre \[m\].
        centre: [f64; 2],
        /// Radius \[m\].
        radius: f64,
        /// Base scale σ₀ (multiplies ξ).
        sigma0: f64,
        /// Rim scale σ₁.
        sigma1: f64,
        /// Rim band width b \[m\].
        band: f64,
    },
    /// Circular obstacle whose centre is uncertain (`w ∈ ℝ²`).
    UncertainCentre {
        /// Name.
        name: String,
        /// Nominal centre \[m\].
        centre: [f64; 2],
        /// Radius \[m\].
        radius: f64,
    },
    /// A ball in 3-D with additive noise, `h = ρ² − ‖p − c‖² + w` (for a robot with a
    /// 3-D position: an MJCF robot's point).
    Sphere {
        /// Name.
        name: String,
        /// Centre `c` \[m\] (world x, y, z).
        centre: [f64; 3],
        /// Radius `ρ` \[m\].
        radius: f64,
    },
    /// A geometry barrier, `h = margin − d(q) + w` with `d` MuJoCo's signed distance
    /// between robot geoms and an obstacle geom (MJCF robots only; built by
    /// `drcbf-sim`, not by [`BarrierSpec::build`]).
    Geometry(Box<GeometrySpec>),
    /// A wall: unsafe where `n̂·p > b`, `h = n̂·p − b + w` ([`HalfPlane`]); `p` the
    /// planar position (built-in robots: `(x[0], x[1])`; an MJCF robot's guarded
    /// point in world x–y), or the 3-D one for a 3-entry normal (MJCF robots).
    HalfPlane {
        /// Name.
        name: String,
        /// Normal `n` pointing into the unsafe side (2 or 3 entries; normalised).
        normal: Vec<f64>,
        /// Offset `b` \[m\] along the unit normal.
        offset: f64,
    },
    /// Bounds on one state coordinate ([`StateBound`]); not a geometric obstacle, so
    /// not inflated by the robot's radius.
    StateBound {
        /// Name.
        name: String,
        /// The state coordinate `i` (`< ` the state's length).
        index: usize,
        /// Lower bound (units of `x_i`).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        min: Option<f64>,
        /// Upper bound (units of `x_i`).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        max: Option<f64>,
    },
    /// A rectangle in the plane of motion ([`BoxObstacle`]), `h = ρ² − d² + w` with
    /// `d` the distance to it: a box, a building, a table (built-in and Python
    /// robots; an MJCF robot's is a geometry barrier with `shape = "box"`).
    Box {
        /// Name.
        name: String,
        /// Centre \[m\].
        centre: [f64; 2],
        /// Half sizes along its own axes \[m\].
        half_sizes: [f64; 2],
        /// Rotation in the plane \[rad\].
        #[serde(default)]
        yaw: f64,
        /// The distance kept from it \[m\] (rounded corners; a built-in robot adds its
        /// radius, so 0 means no contact).
        #[serde(default)]
        radius: f64,
    },
    /// An MJCF robot's joint limit: a [`StateBound`] on the hinge's or slide's `qpos`
    /// entry (or its `qvel` entry with `velocity`), the bounds from the joint's MJCF
    /// `range` unless `min` / `max` are given. Built by the physics layer (it needs
    /// the model); [`BarrierSpec::build`] refuses it.
    JointLimit {
        /// Name.
        name: String,
        /// The MJCF joint.
        joint: String,
        /// Lower bound (m or rad; m/s or rad/s with `velocity`); default the range's.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        min: Option<f64>,
        /// Upper bound; default the range's.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        max: Option<f64>,
        /// Bound the joint's velocity instead of its position (relative degree 1
        /// for a torque-driven joint, where the position's is 2).
        #[serde(default)]
        velocity: bool,
    },
}

impl BarrierSpec {
    /// Builds the barrier, checking its parameters.
    ///
    /// # Errors
    /// [`ParamError`] naming a bad parameter; for [`BarrierSpec::Geometry`] always
    /// (its barrier needs MuJoCo: `drcbf-sim` builds it; [`GeometrySpec::check`]
    /// checks its fields).
    pub fn build(&self) -> Result<Box<dyn Barrier>, ParamError> {
        if let BarrierSpec::Geometry(g) = self {
            g.check()?;
            return Err(geometry_needs_mujoco());
        }
        let check = |name: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(ParamError {
                    name,
                    value: format!("{v}"),
                    reason: "must be finite and > 0",
                })
            }
        };
        let centre: &[f64] = match self {
            BarrierSpec::Circle { centre, .. }
            | BarrierSpec::NoisyRim { centre, .. }
            | BarrierSpec::UncertainCentre { centre, .. } => centre,
            BarrierSpec::Sphere { centre, .. } => centre,
            BarrierSpec::Geometry(_) => &[],
            BarrierSpec::HalfPlane { .. }
            | BarrierSpec::StateBound { .. }
            | BarrierSpec::JointLimit { .. }
            | BarrierSpec::Box { .. } => &[],
        };
        if let Some(c) = centre.iter().find(|c| !c.is_finite()) {
            return Err(ParamError {
                name: "obstacle.centre",
                value: format!("{c}"),
                reason: "must be finite",
            });
        }
        Ok(match self {
            BarrierSpec::Circle {
                name,
                centre,
                radius,
            } => {
                check("obstacle.radius", *radius)?;
                Box::new(CircularObstacle::new(name, *centre, *radius))
            }
            BarrierSpec::NoisyRim {
                name,
                centre,
                radius,
                sigma0,
                sigma1,
                band,
            } => {
                check("obstacle.radius", *radius)?;
                check("obstacle.band", *band)?;
                if !(sigma0.is_finite() && *sigma0 >= 0.0) {
                    return Err(ParamError {
                        name: "obstacle.sigma0",
                        value: format!("{sigma0}"),
                        reason: "must be finite and ≥ 0",
                    });
                }
                if !(sigma1.is_finite() && *sigma1 >= 0.0) {
                    return Err(ParamError {
                        name: "obstacle.sigma1",
                        value: format!("{sigma1}"),
                        reason: "must be finite and ≥ 0",
                    });
                }
                Box::new(NoisyRimObstacle {
                    base: CircularObstacle::new(name, *centre, *radius),
                    sigma0: *sigma0,
                    sigma1: *sigma1,
                    band: *band,
                })
            }
            BarrierSpec::UncertainCentre {
                name,
                centre,
                radius,
            } => {
                check("obstacle.radius", *radius)?;
                Box::new(UncertainCentreObstacle {
                    base: CircularObstacle::new(name, *centre, *radius),
                })
            }
            BarrierSpec::Sphere {
                name,
                centre,
                radius,
            } => {
                check("obstacle.radius", *radius)?;
                Box::new(SphereObstacle::new(name, *centre, *radius))
            }
            BarrierSpec::Geometry(_) => return Err(geometry_needs_mujoco()),
            BarrierSpec::HalfPlane {
                name,
                normal,
                offset,
            } => Box::new(HalfPlane::new(name, normal, *offset)?),
            BarrierSpec::StateBound {
                name,
                index,
                min,
                max,
            } => Box::new(StateBound::new(name, *index, *min, *max)?),
            BarrierSpec::Box {
                name,
                centre,
                half_sizes,
                yaw,
                radius,
            } => Box::new(BoxObstacle::new(name, *centre, *half_sizes, *yaw, *radius)?),
            BarrierSpec::JointLimit { joint, .. } => {
                return Err(ParamError {
                    name: "obstacle.joint",
                    value: joint.clone(),
                    reason: "a joint limit needs an MJCF robot (robot = \"mjcf\"), whose model has the joint; elsewhere use kind = \"state-bound\" with the state index",
                })
            }
        })
    }

    /// The same barrier with its radius grown by `margin` (e.g. the robot's radius,
    /// so that a point-robot barrier means no physical contact); a half-plane's
    /// boundary moves inward by `margin` (`b − margin`). State bounds and joint
    /// limits are no geometric obstacles: unchanged.
    pub fn inflated(&self, margin: f64) -> Self {
        let mut s = self.clone();
        match &mut s {
            BarrierSpec::Circle { radius, .. }
            | BarrierSpec::NoisyRim { radius, .. }
            | BarrierSpec::UncertainCentre { radius, .. }
            | BarrierSpec::Sphere { radius, .. }
            | BarrierSpec::Box { radius, .. } => *radius += margin,
            // The distance is between the robot's own geoms and the obstacle's: no
            // robot radius to add.
            BarrierSpec::Geometry(_) => {}
            BarrierSpec::HalfPlane { offset, .. } => *offset -= margin,
            BarrierSpec::StateBound { .. } | BarrierSpec::JointLimit { .. } => {}
        }
        s
    }

    /// Name of the obstacle.
    pub fn name(&self) -> &str {
        match self {
            BarrierSpec::Circle { name, .. }
            | BarrierSpec::NoisyRim { name, .. }
            | BarrierSpec::UncertainCentre { name, .. }
            | BarrierSpec::Sphere { name, .. }
            | BarrierSpec::HalfPlane { name, .. }
            | BarrierSpec::StateBound { name, .. }
            | BarrierSpec::JointLimit { name, .. }
            | BarrierSpec::Box { name, .. } => name,
            BarrierSpec::Geometry(g) => &g.name,
        }
    }
}

/// What [`BarrierSpec::build`] says of a geometry barrier.
fn geometry_needs_mujoco() -> ParamError {
    ParamError {
        name: "obstacle.kind",
        value: "geometry".into(),
        reason: "a geometry barrier is built through MuJoCo for an MJCF robot (robot = \"mjcf\"), not by BarrierSpec::build",
    }
}

fn zero(buf: &mut [f64]) {
    buf.iter_mut().for_each(|v| *v = 0.0);
}

/// `h = ρ² − ‖p − c‖² + w`: outside a disc, additive noise (the paper's barrier).
#[derive(Debug, Clone)]
pub struct CircularObstacle {
    name: String,
    /// Centre `c` \[m\].
    pub centre: [f64; 2],
    /// Radius `ρ` \[m\].
    pub radius: f64,
    /// State indices of the position `p`.
    pub position: [usize; 2],
}

impl CircularObstacle {
    /// A disc of radius `radius` at `centre`.
    pub fn new(name: &str, centre: [f64; 2], radius: f64) -> Self {
        Self {
            name: name.to_owned(),
            centre,
            radius,
            position: [0, 1],
        }
    }

    /// The same disc on the position `(x[i], x[j])` instead of `(x[0], x[1])`.
    pub fn with_position(mut self, i: usize, j: usize) -> Self {
        self.position = [i, j];
        self
    }

    /// `p − c`.
    fn offset(&self, x: &[f64]) -> [f64; 2] {
        [
            x[self.position[0]] - self.centre[0],
            x[self.position[1]] - self.centre[1],
        ]
    }

    /// Noise-free part `h₀(p) = ρ² − ‖p − c‖²`.
    fn h0(&self, x: &[f64]) -> f64 {
        let d = self.offset(x);
        self.radius * self.radius - d[0].powi(2) - d[1].powi(2)
    }

    /// `∇h₀ = −2 (p − c)` on the position block.
    fn grad0(&self, x: &[f64], grad: &mut [f64]) {
        zero(grad);
        let d = self.offset(x);
        grad[self.position[0]] = -2.0 * d[0];
        grad[self.position[1]] = -2.0 * d[1];
    }

    /// `∇²h₀ = −2 I` on the position block.
    fn hess0(&self, n: usize, hess: &mut [f64]) {
        zero(hess);
        let [i, j] = self.position;
        hess[i * n + i] = -2.0;
        hess[j * n + j] = -2.0;
    }
}

impl Shape for CircularObstacle {
    fn disc(&self) -> Option<([f64; 2], f64)> {
        Some((self.centre, self.radius))
    }
    /// `‖p − c‖ − ρ`.
    fn clearance(&self, x: &[f64]) -> f64 {
        let d = self.offset(x);
        (d[0].powi(2) + d[1].powi(2)).sqrt() - self.radius
    }
}

impl Barrier for CircularObstacle {
    fn name(&self) -> &str {
        &self.name
    }
    fn noise_dim(&self) -> usize {
        1
    }
    fn value(&self, x: &[f64], w: &[f64]) -> f64 {
        self.h0(x) + w.first().copied().unwrap_or(0.0)
    }
    fn gradient(&self, x: &[f64], _w: &[f64], grad: &mut [f64]) {
        self.grad0(x, grad);
    }
    fn hessian(&self, x: &[f64], _w: &[f64], hess: &mut [f64]) {
        self.hess0(x.len(), hess);
    }
    fn noise_entry(&self, _x: &[f64]) -> NoiseEntry {
        NoiseEntry::Additive
    }
    fn shape(&self) -> Option<&dyn Shape> {
        Some(self)
    }
    fn parameter_names(&self) -> &'static [&'static str] {
        &["centre.x", "centre.y", "radius"]
    }
    fn parameters(&self, out: &mut [f64]) {
        out[0] = self.centre[0];
        out[1] = self.centre[1];
        out[2] = self.radius;
    }
    fn set_parameters(&mut self, v: &[f64]) -> Result<(), (usize, &'static str)> {
        check_params(v, &[2])?;
        self.centre = [v[0], v[1]];
        self.radius = v[2];
        Ok(())
    }
}

/// `h = ρ² − ‖p − c‖² + σ(x) ξ` with `σ(x) = σ₀ + σ₁ exp(−(r − ρ)²/(2b²))`,
/// `r = ‖p − c‖`: state-dependent noise that peaks on the rim.
#[derive(Debug, Clone)]
pub struct NoisyRimObstacle {
    base: CircularObstacle,
    /// Base scale σ₀.
    pub sigma0: f64,
    /// Rim scale σ₁.
    pub sigma1: f64,
    /// Band width b \[m\].
    pub band: f64,
}

impl NoisyRimObstacle {
    /// Builds the obstacle (parameters as in [`BarrierSpec::NoisyRim`]).
    pub fn new(
        name: &str,
        centre: [f64; 2],
        radius: f64,
        sigma0: f64,
        sigma1: f64,
        band: f64,
    ) -> Self {
        Self {
            base: CircularObstacle::new(name, centre, radius),
            sigma0,
            sigma1,
            band,
        }
    }

    /// The same obstacle on the position `(x[i], x[j])`.
    pub fn with_position(mut self, i: usize, j: usize) -> Self {
        self.base = self.base.with_position(i, j);
        self
    }

    /// `σ`, `∇_p σ`, `∇²_p σ` (2×2 row-major) at `x`.
    pub fn sigma(&self, x: &[f64]) -> (f64, [f64; 2], [f64; 4]) {
        let d = self.base.offset(x);
        let r = (d[0] * d[0] + d[1] * d[1]).sqrt().max(1e-12);
        let b2 = self.band * self.band;
        let e = (-(r - self.base.radius).powi(2) / (2.0 * b2)).exp();
        let s = self.sigma0 + self.sigma1 * e;
        // dσ/dr = −σ₁ e (r − ρ)/b², d²σ/dr² = σ₁ e ((r − ρ)²/b² − 1)/b².
        let u = r - self.base.radius;
        let ds_dr = -self.sigma1 * e * u / b2;
        let d2s_dr2 = self.sigma1 * e * (u * u / b2 - 1.0) / b2;
        let n = [d[0] / r, d[1] / r];
        let g = [ds_dr * n[0], ds_dr * n[1]];
        // ∇²σ = σ'' n nᵀ + (σ'/r)(I − n nᵀ).
        let mut h = [0.0; 4];
        for i in 0..2 {
            for j in 0..2 {
                let nn = n[i] * n[j];
                let id = if i == j { 1.0 } else { 0.0 };
                h[2 * i + j] = d2s_dr2 * nn + ds_dr / r * (id - nn);
            }
        }
        (s, g, h)
    }
}

impl Barrier for NoisyRimObstacle {
    fn name(&self) -> &str {
        &self.base.name
    }
    fn noise_dim(&self) -> usize {
        1
    }
    fn value(&self, x: &[f64], w: &[f64]) -> f64 {
        let (s, _, _) = self.sigma(x);
        self.base.h0(x) + s * w.first().copied().unwrap_or(0.0)
    }
    fn gradient(&self, x: &[f64], w: &[f64], grad: &mut [f64]) {
        self.base.grad0(x, grad);
        let xi = w.first().copied().unwrap_or(0.0);
        let (_, g, _) = self.sigma(x);
        let [i, j] = self.base.position;
        grad[i] += xi * g[0];
        grad[j] += xi * g[1];
    }
    fn hessian(&self, x: &[f64], w: &[f64], hess: &mut [f64]) {
        let n = x.len();
        self.base.hess0(n, hess);
        let xi = w.first().copied().unwrap_or(0.0);
        let (_, _, h) = self.sigma(x);
        let [i, j] = self.base.position;
        hess[i * n + i] += xi * h[0];
        hess[i * n + j] += xi * h[1];
        hess[j * n + i] += xi * h[2];
        hess[j * n + j] += xi * h[3];
    }
    fn noise_entry(&self, x: &[f64]) -> NoiseEntry {
        let (sigma, dsigma, d2sigma) = self.sigma(x);
        NoiseEntry::Scaled {
            sigma,
            dsigma,
            d2sigma,
            position: self.base.position,
        }
    }
    fn shape(&self) -> Option<&dyn Shape> {
        Some(&self.base)
    }
    fn parameter_names(&self) -> &'static [&'static str] {
        &["centre.x", "centre.y", "radius", "sigma0", "sigma1", "band"]
    }
    fn parameters(&self, out: &mut [f64]) {
        self.base.parameters(&mut out[..3]);
        out[3] = self.sigma0;
        out[4] = self.sigma1;
        out[5] = self.band;
    }
    fn set_parameters(&mut self, v: &[f64]) -> Result<(), (usize, &'static str)> {
        check_params(v, &[2, 5])?;
        if let Some(i) = [3, 4].into_iter().find(|&i| v[i] < 0.0) {
            return Err((i, "must be >= 0"));
        }
        self.base.set_parameters(&v[..3])?;
        self.sigma0 = v[3];
        self.sigma1 = v[4];
        self.band = v[5];
        Ok(())
    }
}

/// `h = ρ² − ‖p − (c + w)‖²`, `w ∈ ℝ²`: the obstacle's centre is uncertain.
/// The loss is concave in `w`.
#[derive(Debug, Clone)]
pub struct UncertainCentreObstacle {
    base: CircularObstacle,
}

impl UncertainCentreObstacle {
    /// Builds the obstacle at nominal centre `centre`.
    pub fn new(name: &str, centre: [f64; 2], radius: f64) -> Self {
        Self {
            base: CircularObstacle::new(name, centre, radius),
        }
    }

    /// The same obstacle on the position `(x[i], x[j])`.
    pub fn with_position(mut self, i: usize, j: usize) -> Self {
        self.base = self.base.with_position(i, j);
        self
    }
}

impl Barrier for UncertainCentreObstacle {
    fn name(&self) -> &str {
        &self.base.name
    }
    fn noise_dim(&self) -> usize {
        2
    }
    fn value(&self, x: &[f64], w: &[f64]) -> f64 {
        let (w0, w1) = (
            w.first().copied().unwrap_or(0.0),
            w.get(1).copied().unwrap_or(0.0),
        );
        let [i, j] = self.base.position;
        self.base.radius.powi(2)
            - (x[i] - self.base.centre[0] - w0).powi(2)
            - (x[j] - self.base.centre[1] - w1).powi(2)
    }
    fn gradient(&self, x: &[f64], w: &[f64], grad: &mut [f64]) {
        let (w0, w1) = (
            w.first().copied().unwrap_or(0.0),
            w.get(1).copied().unwrap_or(0.0),
        );
        zero(grad);
        let [i, j] = self.base.position;
        grad[i] = -2.0 * (x[i] - self.base.centre[0] - w0);
        grad[j] = -2.0 * (x[j] - self.base.centre[1] - w1);
    }
    fn hessian(&self, x: &[f64], _w: &[f64], hess: &mut [f64]) {
        self.base.hess0(x.len(), hess);
    }
    fn noise_entry(&self, _x: &[f64]) -> NoiseEntry {
        NoiseEntry::UncertainCentre {
            centre: self.base.centre,
            radius: self.base.radius,
            position: self.base.position,
        }
    }
    fn shape(&self) -> Option<&dyn Shape> {
        Some(&self.base)
    }
    fn parameter_names(&self) -> &'static [&'static str] {
        self.base.parameter_names()
    }
    fn parameters(&self, out: &mut [f64]) {
        self.base.parameters(out);
    }
    fn set_parameters(&mut self, v: &[f64]) -> Result<(), (usize, &'static str)> {
        self.base.set_parameters(v)
    }
}

#[cfg(test)]
mod tests;
