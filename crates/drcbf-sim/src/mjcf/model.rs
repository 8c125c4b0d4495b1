//! [`MjcfModel`]: `ẋ = f(x) + g(x) u` evaluated by MuJoCo on the model's own data.

use std::path::Path;
use std::sync::{Arc, Mutex, MutexGuard};

use drcbf_core::dynamics::ControlAffine;
use mujoco_rs::prelude::{MjData, MjModel, MjModelError, MjtDisableBit, MjtEnableBit};
use nalgebra::{DMatrix, DVector};

use super::forces::{
    actuation_rows, actuator_bias_force, drift_force, input_bounds, set_position, set_velocity,
    solve,
};
use super::joints::{qpos_rate, qpos_rate_jacobian};
use super::layout::{self, Layout};
use super::{fd_step, MjcfError, MjcfOptions};

/// The terms of `M(q) q̈ = qfrc_passive − qfrc_bias + qfrc_actuator_bias + B(q, q̇) u`
/// at one state, as MuJoCo computes them (see [`MjcfModel::terms`]).
#[derive(Debug, Clone, PartialEq)]
pub struct MjcfTerms {
    /// The joint-space inertia `M(q)` (`nv × nv`, `mj_fullM`; armature included).
    pub mass: DMatrix<f64>,
    /// `qfrc_bias = C(q, q̇) q̇ + G(q)`: Coriolis, centrifugal and gravity forces.
    pub qfrc_bias: DVector<f64>,
    /// `qfrc_passive`: springs, dampers (joint and actuator damping), fluid forces and
    /// passive gravity compensation.
    pub qfrc_passive: DVector<f64>,
    /// The control-free part of the actuator force: `Σ_a momentᵀ_a bias_a(l, l̇)` (an
    /// actuator saturated by its force limits over its whole `ctrlrange` contributes
    /// its constant clipped force instead) plus the gravity compensation MuJoCo routes
    /// through actuators (`actuatorgravcomp`).
    pub qfrc_actuator_bias: DVector<f64>,
    /// `B(q, q̇) = momentᵀ(q) diag(gain_a(l, l̇))` (`nv × m`): generalised force per unit
    /// of each input (a zero column for a saturated actuator); exact for inputs inside
    /// [`input_bounds_at`](ControlAffine::input_bounds_at).
    pub actuation: DMatrix<f64>,
}

/// The model's own MuJoCo data and scratch buffers (one lock per evaluation).
struct Work {
    data: MjData<Arc<MjModel>>,
    /// Generalised force (`nv`).
    rhs: Vec<f64>,
    /// Acceleration at the nominal state, and at `x ± h e_j` (`nv` each).
    acc: Vec<f64>,
    acc_p: Vec<f64>,
    acc_m: Vec<f64>,
    /// `gain_a · moment_a`, one row of `nv` per input, and `M⁻¹` of them.
    rows: Vec<f64>,
    sol: Vec<f64>,
    /// A perturbed state (`nq + nv`).
    xs: Vec<f64>,
    /// The time derivative of `qpos` (`nq`).
    qdot: Vec<f64>,
}

/// A control-affine model derived from an MJCF through MuJoCo, for models whose joints
/// are hinges, slides, balls or free joints and whose actuators are affine in their
/// controls.
///
/// * state `x = (qpos, qvel)` (`n = nq + nv`; `nq = nv` for hinges and slides, a free
///   joint has 7 `qpos` and 6 `qvel`, a ball 4 and 3), input `u = ctrl` (`m = nu`, one
///   per actuator);
/// * `f(x) = (d qpos/dt, M⁻¹(q) (qfrc_passive − qfrc_bias + qfrc_actuator_bias))`,
///   `g(x) = (0, M⁻¹(q) B(q, q̇))` — see [`MjcfTerms`]; MuJoCo's `mj_solveM` applies
///   `M⁻¹` with the factorisation of `mj_fwdPosition`. `d qpos/dt` is `q̇` for a hinge
///   or slide, and for a free joint the world linear velocity (position) and
///   `½ q ⊗ (0, ω)` (quaternion `q`, `ω` the angular velocity in the body frame, as
///   MuJoCo's `qvel` holds it; a ball joint has the quaternion part only);
/// * the input box is `ctrlrange` ([`MjcfOptions::unlimited_ctrl`] for actuators without
///   one), narrowed at each state by the actuators' force limits
///   ([`input_bounds_at`](ControlAffine::input_bounds_at)): inside those bounds the
///   clipped force is exactly `gain·u + bias`; an actuator saturated over its whole
///   `ctrlrange` contributes its constant force to `f` and a zero column to `g`, its
///   bounds staying `ctrlrange` (so the model is exact for every control there);
/// * `∂f/∂x`: the `qpos` block is exact (`∂q̇/∂q̇ = I` for hinges and slides; the
///   quaternion rate is bilinear in `q` and `ω`), the acceleration block is a central
///   difference of `f` over all `nq + nv` coordinates with the step [`fd_step`]`(x_j)`.
///   MuJoCo normalises a quaternion before using it, so the acceleration's derivative
///   along `q` itself is zero (up to the difference's rounding).
///
/// Servos (`position`, `velocity`, affine `general`) are accepted: their bias
/// `b0 + b1 l + b2 l̇` depends on the state only and goes into `f`. Constraint forces
/// (contacts, joint and tendon limits) are not part of `f`: the model is the free motion.
///
/// The model keeps its own copy of the `MjModel` (contacts and constraints disabled,
/// which changes none of the terms above and skips collision detection) and one
/// `MjData` behind a [`Mutex`]: the trait's methods take `&self` and the filter holds
/// the model as `Box<dyn ControlAffine + Send + Sync>`, and one data (with its scratch
/// buffers) per model keeps [`eval_into`](ControlAffine::eval_into) free of
/// allocations, where a data per call would allocate MuJoCo's arena each time. Each
/// evaluation writes the whole state before reading, so a poisoned lock is recovered. Threads that evaluate the same model
/// at once wait for each other; give each worker its own [`Clone`] (a fresh `MjData` on
/// the same model).
pub struct MjcfModel {
    model: Arc<MjModel>,
    source_name: String,
    layout: Layout,
    work: Mutex<Work>,
}

impl std::fmt::Debug for MjcfModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MjcfModel")
            .field("source_name", &self.source_name)
            .field("joints", &self.layout.joint_names)
            .field("actuators", &self.layout.actuator_names)
            .field("input_lo", &self.layout.lo)
            .field("input_hi", &self.layout.hi)
            .finish()
    }
}

impl Clone for MjcfModel {
    /// The same model with its own `MjData`.
    ///
    /// # Panics
    /// If MuJoCo cannot allocate the data (as `MjData::new` does).
    fn clone(&self) -> Self {
        let work = Work::new(&self.model, &self.layout)
            .expect("MuJoCo could not allocate data for a clone of the derived model");
        Self {
            model: Arc::clone(&self.model),
            source_name: self.source_name.clone(),
            layout: self.layout.clone(),
            work: Mutex::new(work),
        }
    }
}

fn load_error(source_name: &str, e: MjModelError) -> MjcfError {
    let message = match e {
        MjModelError::LoadFailed(m) => m,
        other => other.to_string(),
    };
    MjcfError::Load {
        source_name: source_name.to_string(),
        message,
    }
}

impl MjcfModel {
    /// Derives the model of the MJCF file at `path` with the default [`MjcfOptions`].
    ///
    /// # Errors
    /// As [`MjcfModel::from_model`]; [`MjcfError::Load`] if MuJoCo rejects the file.
    pub fn from_path(path: impl AsRef<Path>) -> Result<Self, MjcfError> {
        Self::from_path_with(path, &MjcfOptions::default())
    }

    /// Derives the model of the MJCF file at `path` with `options`.
    ///
    /// # Errors
    /// As [`MjcfModel::from_path`].
    pub fn from_path_with(
        path: impl AsRef<Path>,
        options: &MjcfOptions,
    ) -> Result<Self, MjcfError> {
        let source_name = path.as_ref().display().to_string();
        let model = MjModel::from_xml(path.as_ref()).map_err(|e| load_error(&source_name, e))?;
        Self::from_model(model, &source_name, options)
    }

    /// Derives the model of MJCF text (`source_name` labels errors), default options.
    ///
    /// # Errors
    /// As [`MjcfModel::from_path`].
    pub fn from_xml(xml: &str, source_name: &str) -> Result<Self, MjcfError> {
        Self::from_xml_with(xml, source_name, &MjcfOptions::default())
    }

    /// Derives the model of MJCF text with `options`.
    ///
    /// # Errors
    /// As [`MjcfModel::from_path`].
    pub fn from_xml_with(
        xml: &str,
        source_name: &str,
        options: &MjcfOptions,
    ) -> Result<Self, MjcfError> {
        let model = MjModel::from_xml_string(xml).map_err(|e| load_error(source_name, e))?;
        Self::from_model(model, source_name, options)
    }

    /// Derives the model of a compiled `MjModel`, which it keeps (and alters: contacts
    /// and constraints off, sleeping off).
    ///
    /// # Errors
    /// [`MjcfError::UnsupportedJoint`] for a free or ball joint;
    /// [`MjcfError::UnsupportedActuator`] for an actuator that is not affine in its
    /// control (activation dynamics, a muscle, a delay, …);
    /// [`MjcfError::SharedForceLimit`] for a joint or tendon `actuatorfrcrange` that is
    /// not a bound on one input; [`MjcfError::ForceLimited`] with
    /// [`ForceLimits::Refuse`](super::ForceLimits::Refuse);
    /// [`MjcfError::UnlimitedControl`] unless `options` allow it;
    /// [`MjcfError::Constraint`] for an active equality or friction loss unless
    /// `options.ignore_constraints`; [`MjcfError::Empty`] without dofs or actuators;
    /// [`MjcfError::ActuationDisabled`]; [`MjcfError::InvalidParameter`] for a bad
    /// `options.unlimited_ctrl`; [`MjcfError::Allocation`].
    pub fn from_model(
        mut model: MjModel,
        source_name: &str,
        options: &MjcfOptions,
    ) -> Result<Self, MjcfError> {
        if let Some(b) = options.unlimited_ctrl {
            if !(b.is_finite() && b > 0.0) {
                return Err(MjcfError::InvalidParameter {
                    name: "MjcfOptions::unlimited_ctrl",
                    value: format!("{b}"),
                    reason: "must be finite and > 0",
                });
            }
        }
        let layout = layout::build(&model, source_name, options)?;
        let opt = model.opt_mut();
        opt.disableflags |=
            MjtDisableBit::mjDSBL_CONTACT as i32 | MjtDisableBit::mjDSBL_CONSTRAINT as i32;
        opt.enableflags &= !(MjtEnableBit::mjENBL_SLEEP as i32);
        let model = Arc::new(model);
        let work = Work::new(&model, &layout).ok_or_else(|| MjcfError::Allocation {
            source_name: source_name.to_string(),
        })?;
        Ok(Self {
            model,
            source_name: source_name.to_string(),
            layout,
            work: Mutex::new(work),
        })
    }

    /// The file path or label the model was loaded from.
    pub fn source_name(&self) -> &str {
        &self.source_name
    }

    /// The model's own `MjModel` (contacts and constraints disabled); a
    /// [`SiteDisc`](super::SiteDisc) shares it.
    pub fn model(&self) -> &Arc<MjModel> {
        &self.model
    }

    /// Degrees of freedom `nv` (the length of `qvel`).
    pub fn dofs(&self) -> usize {
        self.layout.nv
    }

    /// Position coordinates `nq` (the length of `qpos`; the state has `nq + nv`
    /// entries).
    pub fn qpos_dim(&self) -> usize {
        self.layout.nq
    }

    /// Every joint's kind and addresses, in model order.
    pub(super) fn joints(&self) -> &[super::joints::JointAdr] {
        &self.layout.joints
    }

    /// `to ⊖ from` into `out` (`nv`): the velocity that takes the positions `from` to
    /// `to` in unit time (MuJoCo's `mj_differentiatePos` with `dt = 1`): `to − from` for
    /// hinges and slides and a free joint's position, the local rotation vector
    /// `2 log(from* ⊗ to)` for a quaternion.
    ///
    /// # Panics
    /// If `from` or `to` do not have `nq` entries or `out` has not `nv`.
    pub fn qpos_difference(&self, from: &[f64], to: &[f64], out: &mut [f64]) {
        let (nq, nv) = (self.layout.nq, self.layout.nv);
        assert!(
            from.len() == nq && to.len() == nq && out.len() == nv,
            "{}: qpos difference of {} and {} entries into {}, expected {nq}, {nq}, {nv}",
            self.source_name,
            from.len(),
            to.len(),
            out.len()
        );
        // SAFETY: the model is live; `from`, `to` hold nq and `out` nv entries (checked).
        unsafe {
            mujoco_rs::mujoco_c::mj_differentiatePos(
                self.model.ffi(),
                out.as_mut_ptr(),
                1.0,
                from.as_ptr(),
                to.as_ptr(),
            );
        }
    }

    /// The `qpos` and `qvel` addresses of the first free joint, if any: its position
    /// is `qpos[a..a + 3]`, its quaternion `qpos[a + 3..a + 7]`, its world linear and
    /// body angular velocity `qvel[d..d + 3]`, `qvel[d + 3..d + 6]`.
    pub fn free_joint(&self) -> Option<(usize, usize)> {
        self.layout
            .joints
            .iter()
            .find(|j| j.kind == super::joints::JointKind::Free)
            .map(|j| (j.qpos, j.dof))
    }

    /// Joint names in `qpos` order (unnamed joints as `#<id>`).
    pub fn joint_names(&self) -> &[String] {
        &self.layout.joint_names
    }

    /// Actuator names in input order (unnamed actuators as `#<id>`).
    pub fn actuator_names(&self) -> &[String] {
        &self.layout.actuator_names
    }

    /// The dynamics' terms at `x = (qpos, qvel)`.
    ///
    /// # Panics
    /// If `x` does not have `nq + nv` entries.
    pub fn terms(&self, x: &DVector<f64>) -> MjcfTerms {
        let nv = self.layout.nv;
        let m = self.layout.inputs.len();
        let mut w = self.work();
        w.load(self.check(x));
        let mut dense = vec![0.0; nv * nv];
        w.data.full_m(&mut dense).expect("buffer of nv² entries");
        let d = &w.data;
        let qfrc_bias = DVector::from_column_slice(d.qfrc_bias());
        let qfrc_passive = DVector::from_column_slice(d.qfrc_passive());
        let mut rhs = vec![0.0; nv];
        actuator_bias_force(d, &self.layout, &mut rhs);
        let mut rows = vec![0.0; m * nv];
        actuation_rows(d, &self.layout, &mut rows);
        MjcfTerms {
            mass: DMatrix::from_row_slice(nv, nv, &dense),
            qfrc_bias,
            qfrc_passive,
            qfrc_actuator_bias: DVector::from_vec(rhs),
            // Row a of `rows` is column a of B.
            actuation: DMatrix::from_column_slice(nv, m, &rows),
        }
    }

    fn work(&self) -> MutexGuard<'_, Work> {
        // Every evaluation overwrites the state it reads, so a panic mid-evaluation
        // leaves nothing stale behind.
        self.work.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn check<'a>(&self, x: &'a DVector<f64>) -> &'a [f64] {
        let n = self.layout.nq + self.layout.nv;
        assert_eq!(
            x.len(),
            n,
            "{}: state has length {}, expected {n}",
            self.source_name,
            x.len()
        );
        x.as_slice()
    }

    /// `∂f/∂x` into `jf` at `x`; leaves the data at a perturbed state.
    fn jacobian(&self, w: &mut Work, x: &[f64], jf: &mut DMatrix<f64>) {
        let (nq, nv) = (self.layout.nq, self.layout.nv);
        jf.fill(0.0);
        qpos_rate_jacobian(&self.layout.joints, nq, x, |i, j, v| jf[(i, j)] = v);
        w.xs.copy_from_slice(x);
        // Velocity columns first: the positions stay at x, so only the velocity stage
        // reruns.
        set_position(&mut w.data, &x[..nq]);
        for j in (nq..nq + nv).chain(0..nq) {
            let h = fd_step(x[j]);
            let (xp, xm) = (x[j] + h, x[j] - h);
            for (xj, plus) in [(xp, true), (xm, false)] {
                let Work {
                    data,
                    rhs,
                    acc_p,
                    acc_m,
                    xs,
                    ..
                } = &mut *w;
                xs[j] = xj;
                if j < nq {
                    set_position(data, &xs[..nq]);
                }
                set_velocity(data, &xs[nq..]);
                drift_force(data, &self.layout, rhs);
                solve(data, if plus { acc_p } else { acc_m }, rhs, 1);
            }
            w.xs[j] = x[j];
            // Divide by the span between the two points evaluated (xp − xm, not 2h:
            // x ± h rounds).
            let span = xp - xm;
            for i in 0..nv {
                jf[(nq + i, j)] = (w.acc_p[i] - w.acc_m[i]) / span;
            }
        }
    }
}

impl Work {
    fn new(model: &Arc<MjModel>, layout: &Layout) -> Option<Self> {
        let (nq, nv, m) = (layout.nq, layout.nv, layout.inputs.len());
        let data = MjData::try_new(Arc::clone(model)).ok()?;
        Some(Self {
            data,
            rhs: vec![0.0; nv],
            acc: vec![0.0; nv],
            acc_p: vec![0.0; nv],
            acc_m: vec![0.0; nv],
            rows: vec![0.0; m * nv],
            sol: vec![0.0; m * nv],
            xs: vec![0.0; nq + nv],
            qdot: vec![0.0; nq],
        })
    }

    fn load(&mut self, x: &[f64]) {
        let nq = self.qdot.len();
        set_position(&mut self.data, &x[..nq]);
        set_velocity(&mut self.data, &x[nq..]);
    }

    /// `f`'s acceleration block into `self.acc` and `M⁻¹ B` into `self.sol`, at the
    /// loaded state.
    fn drift_and_input(&mut self, layout: &Layout) {
        let Work {
            data,
            rhs,
            acc,
            rows,
            sol,
            ..
        } = self;
        drift_force(data, layout, rhs);
        solve(data, acc, rhs, 1);
        let m = layout.inputs.len();
        if m > 0 {
            actuation_rows(data, layout, rows);
            solve(data, sol, rows, m);
        }
    }
}

impl ControlAffine for MjcfModel {
    fn state_dim(&self) -> usize {
        self.layout.nq + self.layout.nv
    }

    fn input_dim(&self) -> usize {
        self.layout.inputs.len()
    }

    fn f(&self, x: &DVector<f64>) -> DVector<f64> {
        let nq = self.layout.nq;
        let x = self.check(x);
        let mut w = self.work();
        w.load(x);
        let Work { data, rhs, acc, .. } = &mut *w;
        drift_force(data, &self.layout, rhs);
        solve(data, acc, rhs, 1);
        let mut f = DVector::zeros(x.len());
        qpos_rate(
            &self.layout.joints,
            &x[..nq],
            &x[nq..],
            &mut f.as_mut_slice()[..nq],
        );
        f.as_mut_slice()[nq..].copy_from_slice(acc);
        f
    }

    fn g(&self, x: &DVector<f64>) -> DMatrix<f64> {
        let (nq, nv) = (self.layout.nq, self.layout.nv);
        let mut g = DMatrix::zeros(nq + nv, self.layout.inputs.len());
        let mut w = self.work();
        w.load(self.check(x));
        w.drift_and_input(&self.layout);
        write_g(&w.sol, nq, nv, &mut g);
        g
    }

    fn jac_f(&self, x: &DVector<f64>) -> DMatrix<f64> {
        let n = self.layout.nq + self.layout.nv;
        let mut jf = DMatrix::zeros(n, n);
        let mut w = self.work();
        self.jacobian(&mut w, self.check(x), &mut jf);
        jf
    }

    /// The `ctrlrange` box (the widest bounds; see `input_bounds_at`).
    fn input_bounds(&self) -> (DVector<f64>, DVector<f64>) {
        (
            DVector::from_column_slice(&self.layout.lo),
            DVector::from_column_slice(&self.layout.hi),
        )
    }

    /// `ctrlrange` narrowed by the force limits at `x`: for `force = gain·u + bias`
    /// clipped to `[k_lo, k_hi]` (`forcerange`, a driven tendon's or joint's
    /// `actuatorfrcrange`), `u ∈ [(k_lo − bias)/gain, (k_hi − bias)/gain] ∩ ctrlrange`
    /// (ends swapped for `gain < 0`). A saturated actuator (the intersection has no
    /// interior) keeps `ctrlrange`: its force is the same for every control. No
    /// allocation; without force limits, the static box without evaluating MuJoCo.
    fn input_bounds_at(&self, x: &DVector<f64>, lo: &mut DVector<f64>, hi: &mut DVector<f64>) {
        if !self.layout.limited {
            lo.copy_from_slice(&self.layout.lo);
            hi.copy_from_slice(&self.layout.hi);
            return;
        }
        let mut w = self.work();
        w.load(self.check(x));
        input_bounds(&w.data, &self.layout, lo.as_mut_slice(), hi.as_mut_slice());
    }

    /// One lock, one nominal evaluation and the `2 (nq + nv)` perturbed ones of `∂f/∂x`
    /// (the `2 nv` velocity perturbations rerun only MuJoCo's velocity stage).
    fn eval_into(
        &self,
        x: &DVector<f64>,
        f: &mut DVector<f64>,
        g: &mut DMatrix<f64>,
        jf: &mut DMatrix<f64>,
    ) {
        let (nq, nv) = (self.layout.nq, self.layout.nv);
        let x = self.check(x);
        let mut w = self.work();
        w.load(x);
        w.drift_and_input(&self.layout);
        {
            let Work { qdot, acc, .. } = &mut *w;
            qpos_rate(&self.layout.joints, &x[..nq], &x[nq..], qdot);
            f.as_mut_slice()[..nq].copy_from_slice(qdot);
            f.as_mut_slice()[nq..].copy_from_slice(acc);
        }
        write_g(&w.sol, nq, nv, g);
        self.jacobian(&mut w, x, jf);
    }
}

/// `g = (0; M⁻¹ B)` from the solved rows (`m × nv`, row-major), the zero block `nq`
/// rows.
fn write_g(sol: &[f64], nq: usize, nv: usize, g: &mut DMatrix<f64>) {
    g.fill(0.0);
    for a in 0..g.ncols() {
        for i in 0..nv {
            g[(nq + i, a)] = sol[a * nv + i];
        }
    }
}
