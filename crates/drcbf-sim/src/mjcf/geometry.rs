//! [`GeomDistance`]: a geometry barrier, `h = margin − d(q) + w` with `d` MuJoCo's
//! signed distance (`mj_geomDistance`) between robot geoms and one static obstacle
//! geom, differentiated through the witness points and `mj_jac`.

use std::os::raw::c_int;
use std::sync::{Arc, Mutex, MutexGuard};

use drcbf_core::barrier::{Barrier, NoiseEntry, Shape};
use mujoco_rs::mujoco_c::mj_jac;
use mujoco_rs::prelude::{MjData, MjModel, MjtObjBase};

use super::joints::{has_quaternions, JointAdr};
use super::site::PointKind;
use super::tangent::tangent_to_qpos;
use super::{fd_step, MjcfError, MjcfModel};

/// Which robot geoms a [`GeomDistance`] measures.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RobotGeomSet {
    /// Every collision geom of the robot: on a body that moves (MuJoCo's
    /// `body_weldid ≠ 0`, so not the world body nor a body welded to it) with
    /// `contype ≠ 0` or `conaffinity ≠ 0`.
    All,
    /// These geoms, by name (each on a moving body).
    Named(Vec<String>),
}

/// Below this `|d|` (m) the witness points are too close to give the normal; the
/// direction between the geoms' centres is used instead.
const TOUCH_EPS: f64 = 1e-10;

/// The barrier's own MuJoCo data and buffers.
struct GeomWork {
    data: MjData<Arc<MjModel>>,
    /// Translational Jacobian at the witness point (`3 × nv`).
    jac: Vec<f64>,
    /// Gradient in tangent coordinates (`nv`), and in `qpos` at `q ± h e_j` (`nq`).
    gv: Vec<f64>,
    gq_p: Vec<f64>,
    gq_m: Vec<f64>,
    /// Perturbed positions (`nq`).
    qs: Vec<f64>,
    /// The differenced gradients before symmetrising (`nq × nq`).
    curv: Vec<f64>,
}

/// The nearest pair at the loaded kinematics.
#[derive(Debug, Clone, Copy)]
struct Nearest {
    /// Signed distance (m), negative in penetration.
    dist: f64,
    /// The robot geom.
    geom: usize,
    /// `fromto`: the witness point on the robot geom, then on the obstacle.
    fromto: [f64; 6],
}

/// `h(x, w) = margin − d(q) + w`, safe while `h ≤ 0`: the robot geoms must stay at
/// least `margin` from a static obstacle geom, `d(q) = min_g mj_geomDistance(g, o)`
/// the signed distance (negative in penetration) of the nearest robot geom `g`, the
/// noise `w ∈ ℝ` additive (so `P(h > 0)` has the closed form of
/// [`NoiseEntry::Additive`]).
///
/// For the state `x = (q, q̇)` of a [`MjcfModel`] (`q = qpos`):
/// * **gradient**: with the witness points `p_a` (on `g`) and `p_b` (on the
///   obstacle) that MuJoCo returns (`fromto`) and `n = (p_b − p_a)/d` — the unit
///   normal from the robot to the obstacle, for `d > 0` and in penetration alike
///   (then `p_b − p_a = d n` points the other way) — the obstacle being static,
///   `∂d/∂q = −nᵀ J_a(p_a) E(q)`, `J_a` the translational Jacobian (`mj_jac`) of the
///   point `p_a` fixed on `g`'s body (`3 × nv`, tangent coordinates) and `E` the
///   chain rule to `qpos` (the identity for hinges and slides; the quaternion map for
///   ball and free joints). `nᵀ J(p)` is the same for every point `p` on the line
///   through the witness points, so the choice of `p_a` or `p_b` does not matter. At
///   `|d| < 1e-10` the normal is the direction between the two geoms' centres.
///   `∂h/∂q = −∂d/∂q`, `∂h/∂q̇ = 0`;
/// * **Hessian**: central differences of that exact gradient over the `nq`
///   coordinates (step [`fd_step`]), symmetrised; `q̇` rows and columns zero.
///   Measured in `crates/drcbf-sim/tests/geometry_barrier.rs` (worst of 40 states a
///   pair): the gradient against differences of the value to 2.1e-10 (sphere,
///   capsule and, apart, box obstacles; 1.5e-10 through a free joint), the Hessian
///   against differences of the gradient to 1.8e-8 (4.9e-8 free joint) and against
///   second differences of the value to 1.6e-6 (1.5e-5), the latter the second
///   differences' own error. In penetration with a box, MuJoCo's depth (from its
///   box–capsule contact points) is not differentiable along its normal and the
///   gradient misses it by up to 0.11; apart it is exact;
/// * with several robot geoms the row is the nearest: `d` is continuous but not
///   differentiable where the nearest geom switches (the gradient jumps there, and
///   the Hessian's differences straddling the switch are meaningless). A row per
///   link is one barrier per link.
///
/// It shares a compiled model that holds the obstacle (the controller's
/// [`MjcfModel`] itself, or [`GeomDistance::with_geometry`]'s copy of it with the
/// obstacles placed) and keeps its own `MjData` and buffers behind a [`Mutex`]: no
/// allocation per call.
pub struct GeomDistance {
    name: String,
    source_name: String,
    obstacle: usize,
    obstacle_name: String,
    robot: Vec<usize>,
    robot_names: Vec<String>,
    margin: f64,
    nq: usize,
    nv: usize,
    joints: Option<Vec<JointAdr>>,
    work: Mutex<GeomWork>,
}

impl std::fmt::Debug for GeomDistance {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GeomDistance")
            .field("name", &self.name)
            .field("source_name", &self.source_name)
            .field("obstacle", &self.obstacle_name)
            .field("robot_geoms", &self.robot_names)
            .field("margin", &self.margin)
            .finish()
    }
}

impl GeomDistance {
    /// The barrier `name` keeping the geoms `robot` of `model` `margin` metres from
    /// the world-body geom `obstacle` of the same model.
    ///
    /// # Errors
    /// As [`GeomDistance::with_geometry`].
    pub fn new(
        model: &MjcfModel,
        name: &str,
        robot: &RobotGeomSet,
        obstacle: &str,
        margin: f64,
    ) -> Result<Self, MjcfError> {
        Self::with_geometry(
            model,
            Arc::clone(model.model()),
            name,
            robot,
            obstacle,
            margin,
        )
    }

    /// As [`GeomDistance::new`], the distances measured in `geometry`: the model of
    /// `model` with obstacle geoms added to its world body (same joints, in the same
    /// order, so the same state).
    ///
    /// # Errors
    /// [`MjcfError::InvalidParameter`] for a margin that is not finite and ≥ 0;
    /// [`MjcfError::UnknownSite`] (kind `geom`, listing the model's geoms) for an
    /// unknown geom; [`MjcfError::Geometry`] for an obstacle that is not a world-body
    /// geom, a robot geom that is not on a moving body or is the obstacle, `"all"`
    /// finding no collision geom, or a `geometry` whose joints differ from `model`'s;
    /// [`MjcfError::Allocation`].
    pub fn with_geometry(
        model: &MjcfModel,
        geometry: Arc<MjModel>,
        name: &str,
        robot: &RobotGeomSet,
        obstacle: &str,
        margin: f64,
    ) -> Result<Self, MjcfError> {
        let source_name = model.source_name().to_string();
        let problem = |problem: String| MjcfError::Geometry {
            source_name: source_name.clone(),
            barrier: name.to_string(),
            problem,
        };
        if !(margin.is_finite() && margin >= 0.0) {
            return Err(MjcfError::InvalidParameter {
                name: "geometry margin",
                value: format!("{margin}"),
                reason: "must be finite and ≥ 0",
            });
        }
        let (nq, nv) = (model.qpos_dim(), model.dofs());
        let m = &*geometry;
        let same_joints = m.nq() as usize == nq
            && m.nv() as usize == nv
            && m.njnt() == model.model().njnt()
            && m.jnt_type() == model.model().jnt_type()
            && m.jnt_qposadr() == model.model().jnt_qposadr();
        if !same_joints {
            return Err(problem(format!(
                "its geometry model has nq = {}, nv = {} and {} joints, the controller's {nq}, {nv} and {} (or other joint types)",
                m.nq(),
                m.nv(),
                m.njnt(),
                model.model().njnt()
            )));
        }
        let obs = PointKind::Geom.resolve(m, obstacle, &source_name)?;
        if m.geom_bodyid()[obs] != 0 {
            return Err(problem(format!(
                "the obstacle geom `{obstacle}` is on a body, not the world body (an obstacle is static)"
            )));
        }
        let moving = |g: usize| m.body_weldid()[m.geom_bodyid()[g] as usize] != 0;
        let geom_name = |g: usize| {
            m.id_to_name(MjtObjBase::mjOBJ_GEOM, g)
                .filter(|n| !n.is_empty())
                .map_or_else(|| format!("#{g}"), str::to_string)
        };
        let robot_ids: Vec<usize> = match robot {
            RobotGeomSet::All => {
                let ids: Vec<usize> = (0..m.ngeom() as usize)
                    .filter(|&g| g != obs && moving(g))
                    .filter(|&g| m.geom_contype()[g] != 0 || m.geom_conaffinity()[g] != 0)
                    .collect();
                if ids.is_empty() {
                    return Err(problem(
                        "robot_geoms = \"all\" finds no collision geom (contype or conaffinity ≠ 0) on the robot's moving bodies; name the geoms".into(),
                    ));
                }
                ids
            }
            RobotGeomSet::Named(names) => {
                let mut ids = Vec::with_capacity(names.len());
                for n in names {
                    let g = PointKind::Geom.resolve(m, n, &source_name)?;
                    if !moving(g) {
                        return Err(problem(format!(
                            "the robot geom `{n}` is not on a moving body (the world body or one welded to it)"
                        )));
                    }
                    if !ids.contains(&g) {
                        ids.push(g);
                    }
                }
                if ids.is_empty() {
                    return Err(problem("robot_geoms names no geom".into()));
                }
                ids
            }
        };
        let robot_names = robot_ids.iter().map(|&g| geom_name(g)).collect();
        let joints = has_quaternions(model.joints()).then(|| model.joints().to_vec());
        let data = MjData::try_new(Arc::clone(&geometry)).map_err(|_| MjcfError::Allocation {
            source_name: source_name.clone(),
        })?;
        Ok(Self {
            name: name.to_string(),
            obstacle: obs,
            obstacle_name: obstacle.to_string(),
            robot: robot_ids,
            robot_names,
            margin,
            nq,
            nv,
            joints,
            work: Mutex::new(GeomWork {
                data,
                jac: vec![0.0; 3 * nv],
                gv: vec![0.0; nv],
                gq_p: vec![0.0; nq],
                gq_m: vec![0.0; nq],
                qs: vec![0.0; nq],
                curv: vec![0.0; nq * nq],
            }),
            source_name,
        })
    }

    /// The robot geoms measured (names, `#id` for unnamed ones).
    pub fn robot_geoms(&self) -> &[String] {
        &self.robot_names
    }

    /// The obstacle geom's name.
    pub fn obstacle(&self) -> &str {
        &self.obstacle_name
    }

    /// The margin (m).
    pub fn margin(&self) -> f64 {
        self.margin
    }

    /// The signed distance `d(q)` (m) at the positions `q = x[..nq]`, the robot geom
    /// (its index in [`GeomDistance::robot_geoms`]) that attains it, and MuJoCo's
    /// witness points (`fromto`: on the robot geom, then on the obstacle).
    ///
    /// # Panics
    /// If `x` has fewer than `nq` entries.
    pub fn distance(&self, x: &[f64]) -> (f64, usize, [f64; 6]) {
        let mut w = self.work();
        self.place(&mut w.data, x, false);
        let near = self.nearest(&mut w.data);
        let idx = self.robot.iter().position(|&g| g == near.geom).unwrap_or(0);
        (near.dist, idx, near.fromto)
    }

    fn work(&self) -> MutexGuard<'_, GeomWork> {
        self.work.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn place(&self, d: &mut MjData<Arc<MjModel>>, x: &[f64], jacobian: bool) {
        assert!(
            x.len() >= self.nq,
            "{} ({}): state has length {}, expected at least nq = {}",
            self.name,
            self.source_name,
            x.len(),
            self.nq
        );
        load(d, &x[..self.nq], jacobian);
    }

    /// The nearest robot geom and its signed distance at the loaded kinematics. The
    /// cap `dist_max` of each call is above the true distance (centres apart plus both
    /// bounding radii, plus 1 m), so MuJoCo never clips it.
    fn nearest(&self, d: &mut MjData<Arc<MjModel>>) -> Nearest {
        let o = self.obstacle;
        let mut best = Nearest {
            dist: f64::INFINITY,
            geom: self.robot[0],
            fromto: [0.0; 6],
        };
        for &g in &self.robot {
            let (pg, po) = (d.geom_xpos()[g], d.geom_xpos()[o]);
            let rb = d.model().geom_rbound();
            let centres = (0..3).map(|k| (pg[k] - po[k]).powi(2)).sum::<f64>().sqrt();
            let dist_max = centres + rb[g] + rb[o] + 1.0;
            let mut fromto = [0.0; 6];
            // Both ids were resolved in this model, so the call cannot fail on them.
            let Ok(dist) = d.try_geom_distance(g, o, dist_max, Some(&mut fromto)) else {
                continue;
            };
            if dist < best.dist {
                best = Nearest {
                    dist,
                    geom: g,
                    fromto,
                };
            }
        }
        best
    }

    /// `∂h/∂q` (`nq`) into `out` at the loaded kinematics (with comPos).
    fn gradient_q(&self, w: &mut GeomWork, out: &mut [f64]) {
        let GeomWork { data, jac, gv, .. } = w;
        let near = self.nearest(data);
        let n = normal(data, &near, self.obstacle);
        let body = data.model().geom_bodyid()[near.geom];
        let point = [near.fromto[0], near.fromto[1], near.fromto[2]];
        // SAFETY: model and data are live; `jac` holds 3·nv entries; the rotational
        // Jacobian is not requested (null); `body` is a geom's body id of this model;
        // kinematics and comPos ran for the loaded positions.
        unsafe {
            mj_jac(
                data.model().ffi(),
                data.ffi(),
                jac.as_mut_ptr(),
                std::ptr::null_mut(),
                point.as_ptr() as *const [f64; 3],
                body as c_int,
            );
        }
        let nv = self.nv;
        // ∂h/∂δ = −∂d/∂δ = nᵀ J_a.
        let tangent = |i: usize| n[0] * jac[i] + n[1] * jac[nv + i] + n[2] * jac[2 * nv + i];
        match &self.joints {
            None => (0..nv).for_each(|i| out[i] = tangent(i)),
            Some(joints) => {
                (0..nv).for_each(|i| gv[i] = tangent(i));
                tangent_to_qpos(joints, &data.qpos()[..self.nq], gv, out);
            }
        }
    }

    fn check_state(&self, x: &[f64], out: usize, hessian: bool) {
        let n = self.nq + self.nv;
        assert!(
            x.len() == n && out == if hessian { n * n } else { n },
            "{} ({}): {} of a state of length {} into {out} entries, expected state length {n}",
            self.name,
            self.source_name,
            if hessian { "hessian" } else { "gradient" },
            x.len()
        );
    }
}

/// The unit normal from the robot geom to the obstacle: `(p_b − p_a)/d` (for `d > 0`
/// and in penetration alike), the centres' direction when `|d|` is too small to give
/// it, 0 when that is too.
fn normal(d: &MjData<Arc<MjModel>>, near: &Nearest, obstacle: usize) -> [f64; 3] {
    let ft = &near.fromto;
    if near.dist.abs() >= TOUCH_EPS {
        let diff = [ft[3] - ft[0], ft[4] - ft[1], ft[5] - ft[2]];
        let len = (diff[0] * diff[0] + diff[1] * diff[1] + diff[2] * diff[2]).sqrt();
        if len > 0.0 {
            // ‖p_b − p_a‖ = |d|; the sign of d orients it.
            let s = near.dist.signum() / len;
            return diff.map(|c| c * s);
        }
    }
    let (pg, po) = (d.geom_xpos()[near.geom], d.geom_xpos()[obstacle]);
    let diff = [po[0] - pg[0], po[1] - pg[1], po[2] - pg[2]];
    let len = (diff[0] * diff[0] + diff[1] * diff[1] + diff[2] * diff[2]).sqrt();
    if len > 0.0 {
        diff.map(|c| c / len)
    } else {
        [0.0; 3]
    }
}

/// Positions `q` and the kinematics (`mj_kinematics`, and `mj_comPos` for Jacobians).
fn load(d: &mut MjData<Arc<MjModel>>, q: &[f64], jacobian: bool) {
    d.qpos_mut().copy_from_slice(q);
    d.kinematics();
    if jacobian {
        d.com_pos();
    }
}

impl Barrier for GeomDistance {
    fn name(&self) -> &str {
        &self.name
    }

    fn noise_dim(&self) -> usize {
        1
    }

    fn value(&self, x: &[f64], w: &[f64]) -> f64 {
        let mut work = self.work();
        self.place(&mut work.data, x, false);
        let near = self.nearest(&mut work.data);
        self.margin - near.dist + w.first().copied().unwrap_or(0.0)
    }

    fn gradient(&self, x: &[f64], _w: &[f64], grad: &mut [f64]) {
        self.check_state(x, grad.len(), false);
        let mut guard = self.work();
        let w = &mut *guard;
        self.place(&mut w.data, x, true);
        grad.fill(0.0);
        self.gradient_q(w, &mut grad[..self.nq]);
    }

    fn hessian(&self, x: &[f64], _w: &[f64], hess: &mut [f64]) {
        self.check_state(x, hess.len(), true);
        let (nq, n) = (self.nq, self.nq + self.nv);
        let mut guard = self.work();
        let w = &mut *guard;
        // Take the buffers out so `gradient_q` may borrow the rest (no allocation:
        // `take` swaps in an empty Vec).
        let mut qs = std::mem::take(&mut w.qs);
        let mut gq_p = std::mem::take(&mut w.gq_p);
        let mut gq_m = std::mem::take(&mut w.gq_m);
        let mut curv = std::mem::take(&mut w.curv);
        qs.copy_from_slice(&x[..nq]);
        for j in 0..nq {
            let h = fd_step(x[j]);
            let (qp, qm) = (x[j] + h, x[j] - h);
            qs[j] = qp;
            load(&mut w.data, &qs, true);
            self.gradient_q(w, &mut gq_p);
            qs[j] = qm;
            load(&mut w.data, &qs, true);
            self.gradient_q(w, &mut gq_m);
            qs[j] = x[j];
            let span = qp - qm;
            for i in 0..nq {
                curv[i * nq + j] = (gq_p[i] - gq_m[i]) / span;
            }
        }
        hess.fill(0.0);
        for i in 0..nq {
            for j in 0..nq {
                hess[i * n + j] = 0.5 * (curv[i * nq + j] + curv[j * nq + i]);
            }
        }
        w.qs = qs;
        w.gq_p = gq_p;
        w.gq_m = gq_m;
        w.curv = curv;
    }

    fn noise_entry(&self, _x: &[f64]) -> NoiseEntry {
        NoiseEntry::Additive
    }

    fn shape(&self) -> Option<&dyn Shape> {
        Some(self)
    }
}

impl Shape for GeomDistance {
    /// The obstacle geom's centre (world x, y) and bounding radius (`geom_rbound`):
    /// a disc that covers it (the recording draws the geom itself).
    fn disc(&self) -> Option<([f64; 2], f64)> {
        let w = self.work();
        let m = w.data.model();
        let p = m.geom_pos()[self.obstacle];
        Some(([p[0], p[1]], m.geom_rbound()[self.obstacle]))
    }

    /// `d(q)`: the signed distance of the nearest robot geom to the obstacle (m,
    /// negative in penetration; the margin not subtracted).
    fn clearance(&self, x: &[f64]) -> f64 {
        let mut w = self.work();
        self.place(&mut w.data, x, false);
        self.nearest(&mut w.data).dist
    }
}
