//! [`SiteDisc`]: a disc (or sphere, or half-plane) obstacle on a named site's, body's
//! or geom's position, differentiated through MuJoCo's kinematics.

use std::os::raw::c_int;
use std::sync::{Arc, Mutex, MutexGuard};

use drcbf_core::barrier::{Barrier, NoiseEntry, Outline, Shape};
use mujoco_rs::mujoco_c::{mj_jacBody, mj_jacGeom, mj_jacSite};
use mujoco_rs::prelude::{MjData, MjModel, MjtObjBase};

use super::joints::{has_quaternions, JointAdr};
use super::tangent::tangent_to_qpos;
use super::{fd_step, MjcfError, MjcfModel};

/// What kind of element the guarded point is: its world position is MuJoCo's
/// `site_xpos`, `xpos` (the body frame's origin) or `geom_xpos`, and its Jacobian
/// `mj_jacSite`, `mj_jacBody` or `mj_jacGeom`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PointKind {
    /// A `<site>`.
    Site,
    /// A `<body>`'s frame origin.
    Body,
    /// A `<geom>`'s centre.
    Geom,
}

impl PointKind {
    /// `site`, `body` or `geom`.
    pub fn label(self) -> &'static str {
        match self {
            Self::Site => "site",
            Self::Body => "body",
            Self::Geom => "geom",
        }
    }

    fn object(self) -> MjtObjBase {
        match self {
            Self::Site => MjtObjBase::mjOBJ_SITE,
            Self::Body => MjtObjBase::mjOBJ_BODY,
            Self::Geom => MjtObjBase::mjOBJ_GEOM,
        }
    }

    fn count(self, m: &MjModel) -> usize {
        (match self {
            Self::Site => m.nsite(),
            Self::Body => m.nbody(),
            Self::Geom => m.ngeom(),
        }) as usize
    }

    /// The id of the element `name` of this kind in `m`, or the error listing the
    /// named ones there are.
    pub fn resolve(self, m: &MjModel, name: &str, source_name: &str) -> Result<usize, MjcfError> {
        m.name_to_id(self.object(), name).ok_or_else(|| {
            let available = (0..self.count(m))
                .filter_map(|i| m.id_to_name(self.object(), i))
                .filter(|n| !n.is_empty())
                .map(str::to_string)
                .collect();
            MjcfError::UnknownSite {
                source_name: source_name.to_string(),
                kind: self.label(),
                site: name.to_string(),
                available,
            }
        })
    }

    /// The element's world position in the data's current kinematics.
    pub fn world_position(self, d: &MjData<Arc<MjModel>>, id: usize) -> [f64; 3] {
        match self {
            Self::Site => d.site_xpos()[id],
            Self::Body => d.xpos()[id],
            Self::Geom => d.geom_xpos()[id],
        }
    }
}

/// The point's own MuJoCo data and Jacobian buffers (`3 × nv`, row-major).
struct SiteWork {
    data: MjData<Arc<MjModel>>,
    jac: Vec<f64>,
    jac_p: Vec<f64>,
    jac_m: Vec<f64>,
    /// `Σ_k (p − c)_k ∂J_k/∂q` before symmetrising (`nv × nv`); with quaternions, the
    /// differenced gradients (`nq × nq`).
    curv: Vec<f64>,
    /// Perturbed positions (`nq`).
    qs: Vec<f64>,
    /// Gradients in tangent (`nv`) and `qpos` (`nq`) coordinates, and at `q ± h e_j`.
    gv: Vec<f64>,
    gq_p: Vec<f64>,
    gq_m: Vec<f64>,
}

/// `h(x, w) = ρ² − ‖P p(q) − c‖² + w`: the point `p` (a site such as an end
/// effector, a body's origin or a geom's centre: [`PointKind`]) must stay out of the
/// disc of radius `ρ` about `c` in the plane of two world axes (`P` picks them; x and
/// y unless [`SiteDisc::with_axes`]), or out of the ball about a 3-D `c` (`P = I₃`,
/// [`SiteDisc::sphere`]); safe while `h ≤ 0`, the noise `w ∈ ℝ` additive.
///
/// For a [`MjcfModel`]'s state `x = (q, q̇)` (`q = qpos`, `nq` entries):
/// * `∂h/∂q = −2 (P p − c)ᵀ P J_p(q) E(q)` with the exact translational Jacobian
///   `J_p` (`3 × nv`, w.r.t. MuJoCo's tangent coordinates: `mj_jacSite`, `mj_jac` at
///   the body origin, `mj_jacGeom`) and `E = ∂δ/∂q` the derivative of the tangent
///   displacement w.r.t. `qpos` (the identity for hinges and slides, the quaternion map
///   of `tangent_to_qpos` for ball and free joints); `∂h/∂q̇ = 0`;
/// * hinges and slides only: `∂²h/∂q² = −2 (J_Pᵀ J_P + Σ_k (P p − c)_k ∂²p_k/∂q²)`
///   (`J_P = P J_p`), the second derivatives of the position by central differences of
///   `J_p` with the step [`fd_step`]`(q_j)` (then symmetrised); with a ball or free
///   joint, central differences of the exact `∂h/∂q` over the `nq` coordinates (then
///   symmetrised). The `q̇` rows and columns are zero.
///
/// A half-plane ([`SiteDisc::half_plane`]) is `h = n̂·P p(q) − b + w` with a unit
/// normal `n̂` (world x–y with `P` picking x, y, or 3-D with `P = I₃`): `∂h/∂q =
/// n̂ᵀ P J_p(q) E(q)` and, for hinges and slides, `∂²h/∂q² = Σ_k n̂_k ∂²(P p)_k/∂q²` by
/// the same central differences of `J_p` (no Gauss–Newton term: `h` is linear in
/// `p`); with a ball or free joint, differences of the exact gradient as for a disc.
/// The disc and sphere arithmetic is untouched by it.
///
/// It shares the model's `MjModel` and keeps its own `MjData` behind a [`Mutex`]
/// (the trait takes `&self` and must be `Sync`); each call writes the positions it
/// reads, so a poisoned lock is recovered.
pub struct SiteDisc {
    name: String,
    source_name: String,
    kind: PointKind,
    site: usize,
    site_name: String,
    /// The world axes `P` picks (2, or 3 for a sphere); `centre` has as many entries.
    axes: Vec<usize>,
    centre: Vec<f64>,
    radius: f64,
    /// `Some((n̂, b))` for a half-plane (`n̂` of `axes.len()` entries, the rest 0);
    /// `None` for a disc or sphere (`centre`, `radius`).
    plane: Option<([f64; 3], f64)>,
    nq: usize,
    nv: usize,
    /// The joints, for the chain rule to `qpos`; `None` for hinges and slides only
    /// (then `qpos` is the tangent coordinates).
    joints: Option<Vec<JointAdr>>,
    work: Mutex<SiteWork>,
}

impl std::fmt::Debug for SiteDisc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SiteDisc")
            .field("name", &self.name)
            .field("source_name", &self.source_name)
            .field("point", &self.kind)
            .field("point_name", &self.site_name)
            .field("axes", &self.axes)
            .field("centre", &self.centre)
            .field("radius", &self.radius)
            .field("plane", &self.plane)
            .finish()
    }
}

impl SiteDisc {
    /// The disc of radius `radius` about `centre` (world x, y) that the site `site` of
    /// `model` must avoid; `name` names the obstacle.
    ///
    /// # Errors
    /// [`MjcfError::UnknownSite`]; [`MjcfError::InvalidParameter`] for a radius that is
    /// not finite and `> 0` or a non-finite centre; [`MjcfError::Allocation`].
    pub fn new(
        model: &MjcfModel,
        name: &str,
        site: &str,
        centre: [f64; 2],
        radius: f64,
    ) -> Result<Self, MjcfError> {
        Self::on_point(model, name, PointKind::Site, site, centre, radius)
    }

    /// The disc of radius `radius` about `centre` (world x, y) that the point `point`
    /// (a site, a body's origin or a geom's centre, by `kind`) of `model` must avoid;
    /// `name` names the obstacle.
    ///
    /// # Errors
    /// [`MjcfError::UnknownSite`] (listing the model's names of that kind);
    /// [`MjcfError::InvalidParameter`] for a radius that is not finite and `> 0` or a
    /// non-finite centre; [`MjcfError::Allocation`].
    pub fn on_point(
        model: &MjcfModel,
        name: &str,
        kind: PointKind,
        point: &str,
        centre: [f64; 2],
        radius: f64,
    ) -> Result<Self, MjcfError> {
        Self::build(model, name, kind, point, &centre, radius)
    }

    /// The ball of radius `radius` about the world point `centre` that the point
    /// `point` (of kind `kind`) must avoid: `P = I₃`.
    ///
    /// # Errors
    /// As [`SiteDisc::on_point`].
    pub fn sphere(
        model: &MjcfModel,
        name: &str,
        kind: PointKind,
        point: &str,
        centre: [f64; 3],
        radius: f64,
    ) -> Result<Self, MjcfError> {
        Self::build(model, name, kind, point, &centre, radius)
    }

    /// The half-plane `n̂·P p ≤ offset` that the point `point` (of kind `kind`) must
    /// keep to, `n̂ = normal/‖normal‖`: world x–y for a 2-entry normal, 3-D for 3.
    ///
    /// # Errors
    /// [`MjcfError::UnknownSite`]; [`MjcfError::InvalidParameter`] for a normal of
    /// another length, not finite or zero, or a non-finite offset;
    /// [`MjcfError::Allocation`].
    pub fn half_plane(
        model: &MjcfModel,
        name: &str,
        kind: PointKind,
        point: &str,
        normal: &[f64],
        offset: f64,
    ) -> Result<Self, MjcfError> {
        // The core's half-plane checks and normalises the normal (one rule for both).
        let plane = drcbf_core::barrier::HalfPlane::new(name, normal, offset).map_err(|e| {
            MjcfError::InvalidParameter {
                name: e.name,
                value: e.value,
                reason: e.reason,
            }
        })?;
        let n = plane.normal();
        // The disc's fields are placeholders (the centre at the origin, radius 1).
        let mut b = Self::build(model, name, kind, point, &vec![0.0; plane.dim()], 1.0)?;
        b.plane = Some((n, offset));
        Ok(b)
    }

    /// A disc in world x, y (`centre` of 2 entries) or a ball (3 entries).
    fn build(
        model: &MjcfModel,
        name: &str,
        kind: PointKind,
        point: &str,
        centre: &[f64],
        radius: f64,
    ) -> Result<Self, MjcfError> {
        let source_name = model.source_name().to_string();
        let m = model.model();
        let id = kind.resolve(m, point, &source_name)?;
        let axes = match centre.len() {
            2 => vec![0, 1],
            3 => vec![0, 1, 2],
            _ => {
                return Err(MjcfError::InvalidParameter {
                    name: "SiteDisc centre",
                    value: format!("{centre:?}"),
                    reason: "must have 2 (a disc in x, y) or 3 (a sphere) entries",
                })
            }
        };
        if !(radius.is_finite() && radius > 0.0) {
            return Err(MjcfError::InvalidParameter {
                name: "SiteDisc radius",
                value: format!("{radius}"),
                reason: "must be finite and > 0",
            });
        }
        if let Some(c) = centre.iter().find(|c| !c.is_finite()) {
            return Err(MjcfError::InvalidParameter {
                name: "SiteDisc centre",
                value: format!("{c}"),
                reason: "must be finite",
            });
        }
        let (nq, nv) = (model.qpos_dim(), model.dofs());
        let joints = has_quaternions(model.joints()).then(|| model.joints().to_vec());
        let data = MjData::try_new(Arc::clone(m)).map_err(|_| MjcfError::Allocation {
            source_name: source_name.clone(),
        })?;
        Ok(Self {
            name: name.to_string(),
            source_name,
            kind,
            site: id,
            site_name: point.to_string(),
            axes,
            centre: centre.to_vec(),
            radius,
            plane: None,
            nq,
            nv,
            joints,
            work: Mutex::new(SiteWork {
                data,
                jac: vec![0.0; 3 * nv],
                jac_p: vec![0.0; 3 * nv],
                jac_m: vec![0.0; 3 * nv],
                curv: vec![0.0; nq.max(nv) * nq.max(nv)],
                qs: vec![0.0; nq],
                gv: vec![0.0; nv],
                gq_p: vec![0.0; nq],
                gq_m: vec![0.0; nq],
            }),
        })
    }

    /// The same disc in the plane of the world axes `axes` (0 = x, 1 = y, 2 = z; the
    /// centre's coordinates follow them): `[0, 2]` for an x–z plane.
    ///
    /// # Errors
    /// [`MjcfError::InvalidParameter`] unless the axes are distinct and below 3, or for
    /// a sphere (whose `P` is `I₃`).
    pub fn with_axes(mut self, axes: [usize; 2]) -> Result<Self, MjcfError> {
        if axes[0] == axes[1]
            || axes.iter().any(|a| *a > 2)
            || self.axes.len() != 2
            || self.plane.is_some()
        {
            return Err(MjcfError::InvalidParameter {
                name: "SiteDisc axes",
                value: format!("{axes:?}"),
                reason: "must be two distinct world axes among 0, 1, 2",
            });
        }
        self.axes = axes.to_vec();
        Ok(self)
    }

    /// The guarded point's name.
    pub fn site(&self) -> &str {
        &self.site_name
    }

    /// The guarded point's kind.
    pub fn point_kind(&self) -> PointKind {
        self.kind
    }

    /// The world axes of the plane (all three for a sphere).
    pub fn axes(&self) -> &[usize] {
        &self.axes
    }

    /// The point's world position at the state `x = (q, q̇)` (or positions `q` alone).
    ///
    /// # Panics
    /// If `x` has fewer than `nq` entries.
    pub fn site_position(&self, x: &[f64]) -> [f64; 3] {
        let mut w = self.work();
        self.place(&mut w, x, false);
        self.kind.world_position(&w.data, self.site)
    }

    /// The point's world position and its translational Jacobian w.r.t. `qvel`
    /// (`3 × nv`, row-major) at the positions `q = x[..nq]`.
    ///
    /// # Panics
    /// If `x` has fewer than `nq` entries.
    pub fn site_kinematics(&self, x: &[f64]) -> ([f64; 3], Vec<f64>) {
        let mut w = self.work();
        self.place(&mut w, x, true);
        let SiteWork { data, jac, .. } = &mut *w;
        point_jacobian(data, self.kind, self.site, jac);
        (
            self.kind.world_position(data, self.site),
            jac[..3 * self.nv].to_vec(),
        )
    }

    fn work(&self) -> MutexGuard<'_, SiteWork> {
        self.work.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Kinematics at `q = x[..nq]` (and what the Jacobian needs when `jacobian`).
    fn place(&self, w: &mut SiteWork, x: &[f64], jacobian: bool) {
        assert!(
            x.len() >= self.nq,
            "{}: state has length {}, expected at least nq = {}",
            self.source_name,
            x.len(),
            self.nq
        );
        load(&mut w.data, &x[..self.nq], jacobian);
    }

    /// `P p − c` at the loaded positions (the first `axes.len()` entries).
    fn offset(&self, d: &MjData<Arc<MjModel>>) -> [f64; 3] {
        let p = self.kind.world_position(d, self.site);
        let mut out = [0.0; 3];
        for (k, (a, c)) in self.axes.iter().zip(&self.centre).enumerate() {
            out[k] = p[*a] - c;
        }
        out
    }

    /// `n̂·P p` at the loaded positions.
    fn along(&self, d: &MjData<Arc<MjModel>>, n: &[f64; 3]) -> f64 {
        let p = self.kind.world_position(d, self.site);
        let mut s = 0.0;
        for (k, a) in self.axes.iter().enumerate() {
            s += n[k] * p[*a];
        }
        s
    }

    /// `ρ² − ‖P p − c‖²` from the offset.
    fn h0(&self, d: &[f64; 3]) -> f64 {
        let mut h = self.radius * self.radius;
        for dk in &d[..self.axes.len()] {
            h -= dk * dk;
        }
        h
    }

    /// `∂h/∂q` (`nq`) into `out` at the loaded kinematics (with comPos); `jac` and `gv`
    /// are scratch.
    fn gradient_q(
        &self,
        d: &MjData<Arc<MjModel>>,
        jac: &mut [f64],
        gv: &mut [f64],
        out: &mut [f64],
    ) {
        let nv = self.nv;
        point_jacobian(d, self.kind, self.site, jac);
        let off = self.offset(d);
        let tangent = |i: usize| {
            if let Some((n, _)) = &self.plane {
                // n̂ᵀ P J_p.
                let mut s = 0.0;
                for (k, a) in self.axes.iter().enumerate() {
                    s += n[k] * jac[a * nv + i];
                }
                return s;
            }
            let mut s = 0.0;
            for (k, a) in self.axes.iter().enumerate() {
                s += off[k] * jac[a * nv + i];
            }
            -2.0 * s
        };
        match &self.joints {
            None => (0..nv).for_each(|i| out[i] = tangent(i)),
            Some(joints) => {
                (0..nv).for_each(|i| gv[i] = tangent(i));
                let qpos = &d.qpos()[..self.nq];
                tangent_to_qpos(joints, qpos, gv, out);
            }
        }
    }

    fn check_state(&self, x: &[f64], out: usize, what: &str) {
        let n = self.nq + self.nv;
        assert!(
            x.len() == n && out == n * if what == "hessian" { n } else { 1 },
            "{} ({}): {what} of a state of length {} into {out} entries, expected state length {n}",
            self.name,
            self.source_name,
            x.len()
        );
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

/// The point's translational Jacobian (`3 × nv`, row-major) into `jac`: MuJoCo's
/// `mj_jacSite`, `mj_jacBody` or `mj_jacGeom`.
fn point_jacobian(d: &MjData<Arc<MjModel>>, kind: PointKind, id: usize, jac: &mut [f64]) {
    let nv = d.model().ffi().nv as usize;
    assert!(jac.len() >= 3 * nv, "Jacobian buffer too small");
    let jacobian = match kind {
        PointKind::Site => mj_jacSite,
        PointKind::Body => mj_jacBody,
        PointKind::Geom => mj_jacGeom,
    };
    // SAFETY: model and data are live; `jac` holds 3·nv entries (checked); the rotational
    // Jacobian is not requested (null); `id` was resolved by name for this kind, so it
    // is in range; kinematics and comPos ran for the loaded positions.
    unsafe {
        jacobian(
            d.model().ffi(),
            d.ffi(),
            jac.as_mut_ptr(),
            std::ptr::null_mut(),
            id as c_int,
        );
    }
}

impl SiteDisc {
    /// `∂²h/∂q²` by central differences of the exact [`Barrier::gradient`] over the
    /// `nq` coordinates, symmetrised (models with a ball or free joint).
    fn hessian_fd(&self, x: &[f64], hess: &mut [f64]) {
        let (nq, n) = (self.nq, self.nq + self.nv);
        let mut guard = self.work();
        let SiteWork {
            data,
            jac,
            curv,
            qs,
            gv,
            gq_p,
            gq_m,
            ..
        } = &mut *guard;
        qs.copy_from_slice(&x[..nq]);
        for j in 0..nq {
            let h = fd_step(x[j]);
            let (qp, qm) = (x[j] + h, x[j] - h);
            qs[j] = qp;
            load(data, qs, true);
            self.gradient_q(data, jac, gv, gq_p);
            qs[j] = qm;
            load(data, qs, true);
            self.gradient_q(data, jac, gv, gq_m);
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
    }
}

impl Barrier for SiteDisc {
    fn name(&self) -> &str {
        &self.name
    }

    fn noise_dim(&self) -> usize {
        1
    }

    fn value(&self, x: &[f64], w: &[f64]) -> f64 {
        let mut work = self.work();
        self.place(&mut work, x, false);
        if let Some((n, b)) = &self.plane {
            return self.along(&work.data, n) - b + w[0];
        }
        let d = self.offset(&work.data);
        self.h0(&d) + w[0]
    }

    fn gradient(&self, x: &[f64], _w: &[f64], grad: &mut [f64]) {
        self.check_state(x, grad.len(), "gradient");
        let mut guard = self.work();
        let w = &mut *guard;
        self.place(w, x, true);
        grad.fill(0.0);
        let SiteWork { data, jac, gv, .. } = w;
        self.gradient_q(data, jac, gv, &mut grad[..self.nq]);
    }

    fn hessian(&self, x: &[f64], _w: &[f64], hess: &mut [f64]) {
        self.check_state(x, hess.len(), "hessian");
        if self.joints.is_some() {
            return self.hessian_fd(x, hess);
        }
        let (nv, n) = (self.nv, self.nq + self.nv);
        let axes = &self.axes;
        let mut guard = self.work();
        let SiteWork {
            data,
            jac,
            jac_p,
            jac_m,
            curv,
            qs,
            ..
        } = &mut *guard;
        // The weights d = P p − c and J at x itself.
        qs.copy_from_slice(&x[..nv]);
        load(data, qs, true);
        point_jacobian(data, self.kind, self.site, jac);
        // The weights: d = P p − c for a disc, n̂ for a half-plane.
        let d = match &self.plane {
            Some((n, _)) => *n,
            None => self.offset(data),
        };
        // curv[i, j] = Σ_k d_k ∂J_k,i/∂q_j by central differences of the Jacobian.
        for j in 0..nv {
            let h = fd_step(x[j]);
            let (qp, qm) = (x[j] + h, x[j] - h);
            qs[j] = qp;
            load(data, qs, true);
            point_jacobian(data, self.kind, self.site, jac_p);
            qs[j] = qm;
            load(data, qs, true);
            point_jacobian(data, self.kind, self.site, jac_m);
            qs[j] = x[j];
            let span = qp - qm;
            for i in 0..nv {
                let mut s = 0.0;
                for (k, a) in axes.iter().enumerate() {
                    s += d[k] * (jac_p[a * nv + i] - jac_m[a * nv + i]);
                }
                curv[i * nv + j] = s / span;
            }
        }
        hess.fill(0.0);
        if self.plane.is_some() {
            // ∂²h/∂q² = Σ_k n̂_k ∂²(P p)_k/∂q² (h is linear in p).
            for i in 0..nv {
                for j in 0..nv {
                    hess[i * n + j] = 0.5 * (curv[i * nv + j] + curv[j * nv + i]);
                }
            }
            return;
        }
        for i in 0..nv {
            for j in 0..nv {
                let mut gauss = 0.0;
                for a in axes {
                    gauss += jac[a * nv + i] * jac[a * nv + j];
                }
                let second = 0.5 * (curv[i * nv + j] + curv[j * nv + i]);
                hess[i * n + j] = -2.0 * (gauss + second);
            }
        }
    }

    fn noise_entry(&self, _x: &[f64]) -> NoiseEntry {
        NoiseEntry::Additive
    }

    fn shape(&self) -> Option<&dyn Shape> {
        Some(self)
    }
}

impl Shape for SiteDisc {
    /// The disc's centre and radius (a sphere's x, y and radius).
    fn disc(&self) -> Option<([f64; 2], f64)> {
        if self.plane.is_some() {
            return None;
        }
        Some(([self.centre[0], self.centre[1]], self.radius))
    }

    /// A disc, a ball or a half-plane in world coordinates.
    fn outline(&self) -> Outline {
        match (&self.plane, self.axes.len()) {
            (Some((normal, offset)), _) => Outline::HalfPlane {
                normal: *normal,
                offset: *offset,
            },
            (None, 3) => Outline::Ball {
                centre: [self.centre[0], self.centre[1], self.centre[2]],
                radius: self.radius,
            },
            (None, _) => Outline::Disc {
                centre: [self.centre[0], self.centre[1]],
                radius: self.radius,
            },
        }
    }

    /// `‖P p − c‖ − ρ` (negative inside the disc or ball); `b − n̂·P p` for a
    /// half-plane.
    fn clearance(&self, x: &[f64]) -> f64 {
        let mut w = self.work();
        self.place(&mut w, x, false);
        if let Some((n, b)) = &self.plane {
            return b - self.along(&w.data, n);
        }
        let d = self.offset(&w.data);
        let dist = if self.axes.len() == 2 {
            d[0].hypot(d[1])
        } else {
            (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
        };
        dist - self.radius
    }
}
