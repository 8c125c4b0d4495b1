//! Control-affine robot models `ẋ = f(x) + g(x) u` — the controller's view of the plant.
//!
//! Pure Rust over [`nalgebra`] dynamic vectors; never touches MuJoCo. The two models of
//! the paper (Sec. IV) are
//! - [`Unicycle`] (Dubins car, eq. *dubinskinematics*): state `(x, y, θ)`, input the
//!   body-frame velocities `(v_x, v_y, ω)`, `f = 0`, `g = R(θ)`;
//! - [`PlanarQuadcopter`] (eq. *Quadkinematics*): state `(x, y, θ, ẋ, ẏ, θ̇)`, input the
//!   rotor thrusts `(T_r, T_l)`.
//!
//! The unicycle above is the paper's equation as written: body-frame `(v_x, v_y, ω)`,
//! so it is holonomic (it can strafe). [`DiffDrive`] is a real wheeled robot: the
//! standard non-holonomic unicycle `ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω` with `(v, ω)`
//! realised by two wheels, in look-ahead coordinates (see [`diffdrive`]).
//!
//! [`RobotModel`] wraps any of them behind the same [`ControlAffine`] interface, and
//! [`rk4_step`] integrates any of them with the input held constant (zero-order hold).
//!
//! Vectors are `DVector<f64>` / `DMatrix<f64>` so barriers and filters can be written once
//! for any state dimension. `f`, `g` and `jac_f` return fresh values (a few small
//! allocations); the filter's per-step [`ControlAffine::eval_into`] writes into its
//! own buffers instead, without allocating for the built-in models.

pub mod diffdrive;
mod quadcopter;
mod unicycle;

pub use diffdrive::{DiffDrive, DiffDriveParams};

pub use quadcopter::{PlanarQuadcopter, QuadcopterParams};
pub use unicycle::{Unicycle, UnicycleParams};

use nalgebra::{DMatrix, DVector};
use thiserror::Error;

/// Errors of the dynamics module.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum DynamicsError {
    /// A model parameter outside its valid range, named with its value.
    #[error("invalid parameter `{name}` = {value}: {reason}")]
    InvalidParameter {
        /// Parameter name (field name of the parameter struct).
        name: &'static str,
        /// The offending value.
        value: f64,
        /// What the valid range is.
        reason: &'static str,
    },
}

/// Checks that `value` is finite and strictly positive.
pub(crate) fn require_positive(name: &'static str, value: f64) -> Result<(), DynamicsError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(DynamicsError::InvalidParameter {
            name,
            value,
            reason: "must be finite and > 0",
        })
    }
}

/// A control-affine system `ẋ = f(x) + g(x) u` with box input bounds.
///
/// Conventions, shared by every implementation:
/// - `x` has length [`state_dim`](Self::state_dim) `= n`, `u` has length
///   [`input_dim`](Self::input_dim) `= m`; callers pass correctly sized vectors
///   (implementations may panic on a size mismatch, as nalgebra does).
/// - [`jac_f`](Self::jac_f) is the `n × n` matrix `∂f/∂x` (the high-order filters
///   need it for `∇ψ = ∇²φ f + J_fᵀ∇φ + κ₁∇φ`).
/// - [`eval_into`](Self::eval_into) writes `f`, `g` and `∂f/∂x` into the caller's
///   buffers: the filter calls it once per step; override it to keep the step free
///   of allocations (the default calls the three allocating methods).
pub trait ControlAffine {
    /// State dimension `n`.
    fn state_dim(&self) -> usize;
    /// Input dimension `m`.
    fn input_dim(&self) -> usize;
    /// Drift `f(x)` (length `n`).
    fn f(&self, x: &DVector<f64>) -> DVector<f64>;
    /// Input matrix `g(x)` (`n × m`).
    fn g(&self, x: &DVector<f64>) -> DMatrix<f64>;
    /// `∂f/∂x` (`n × n`).
    fn jac_f(&self, x: &DVector<f64>) -> DMatrix<f64>;
    /// Box bounds `(u_lo, u_hi)` of the input, elementwise `u_lo ≤ u ≤ u_hi`: the
    /// static box (for a model whose bounds depend on the state, the widest one, see
    /// [`input_bounds_at`](Self::input_bounds_at)).
    fn input_bounds(&self) -> (DVector<f64>, DVector<f64>);

    /// The input bounds at state `x` into `lo`, `hi` (length `m`, overwritten):
    /// `lo_i(x) ≤ u_i ≤ hi_i(x)`, with `lo_i(x) ≤ hi_i(x)`. A model whose input
    /// saturates with the state (an actuator force limit `F_lo ≤ a(x) u + b(x) ≤ F_hi`
    /// is the bound `u ∈ [(F_lo − b)/a, (F_hi − b)/a]` for `a > 0`) narrows its static
    /// box here; the filter reads these bounds every step.
    ///
    /// The default copies [`input_bounds`](Self::input_bounds), which allocates:
    /// override it to keep the filter's step free of allocations.
    fn input_bounds_at(&self, x: &DVector<f64>, lo: &mut DVector<f64>, hi: &mut DVector<f64>) {
        let _ = x;
        let (l, h) = self.input_bounds();
        lo.copy_from(&l);
        hi.copy_from(&h);
    }

    /// `f(x)`, `g(x)` and `∂f/∂x` into `f` (length `n`), `g` (`n × m`) and `jf`
    /// (`n × n`), overwritten.
    fn eval_into(
        &self,
        x: &DVector<f64>,
        f: &mut DVector<f64>,
        g: &mut DMatrix<f64>,
        jf: &mut DMatrix<f64>,
    ) {
        f.copy_from(&self.f(x));
        g.copy_from(&self.g(x));
        jf.copy_from(&self.jac_f(x));
    }

    /// `∂g/∂x_i` at `x` into `dg` (`n × m`, overwritten): what the filter's
    /// sensitivity needs for the exact state derivative of a row's input
    /// coefficients `gᵀ∇φ`. Default: central differences of [`ControlAffine::g`]
    /// with step `cbrt(ε_mach)·max(1, |x_i|)` (error `O(h²)`, and it allocates);
    /// the built-in robots override it with the exact derivative
    /// ([`ControlAffine::dg_dx_exact`]).
    fn dg_dx_into(&self, x: &DVector<f64>, i: usize, dg: &mut DMatrix<f64>) {
        let h = f64::EPSILON.cbrt() * x[i].abs().max(1.0);
        let mut xp = x.clone();
        xp[i] = x[i] + h;
        let gp = self.g(&xp);
        xp[i] = x[i] - h;
        let gm = self.g(&xp);
        dg.copy_from(&((gp - gm) / (2.0 * h)));
    }

    /// Whether [`ControlAffine::dg_dx_into`] is exact (false for the default
    /// central differences).
    fn dg_dx_exact(&self) -> bool {
        false
    }

    /// The vector field `ẋ = f(x) + g(x) u`.
    fn xdot(&self, x: &DVector<f64>, u: &DVector<f64>) -> DVector<f64> {
        let mut dx = self.f(x);
        dx.gemv(1.0, &self.g(x), u, 1.0);
        dx
    }
}

/// One classical Runge–Kutta (RK4) step of `ẋ = f(x) + g(x) u` over `dt` seconds with
/// `u` held constant:
/// `k1 = F(x)`, `k2 = F(x + dt/2 k1)`, `k3 = F(x + dt/2 k2)`, `k4 = F(x + dt k3)`,
/// `x⁺ = x + dt/6 (k1 + 2 k2 + 2 k3 + k4)`.
pub fn rk4_step<M: ControlAffine + ?Sized>(
    model: &M,
    x: &DVector<f64>,
    u: &DVector<f64>,
    dt: f64,
) -> DVector<f64> {
    let k1 = model.xdot(x, u);
    let k2 = model.xdot(&(x + &k1 * (0.5 * dt)), u);
    let k3 = model.xdot(&(x + &k2 * (0.5 * dt)), u);
    let k4 = model.xdot(&(x + &k3 * dt), u);
    x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0)
}

/// Which robot: the scenario's `robot` key, and the kind of MuJoCo model the
/// simulation loads for it (the physics layer checks what each model must hold).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Robot {
    /// Dubins car / unicycle, state (x, y, θ).
    Unicycle,
    /// Planar quadcopter, state (x, y, θ, ẋ, ẏ, θ̇).
    PlanarQuadcopter,
    /// Wheeled differential-drive robot (`diff-drive`), look-ahead state (q_x, q_y, θ),
    /// input (v, ω).
    DiffDrive,
    /// Any MJCF robot of hinge and slide joints moving in the x–y plane: state
    /// `(qpos, qvel)`, input `ctrl`; the controller's model is derived from MuJoCo
    /// (the scenario's `[mjcf]` table names the site its barriers act on).
    Mjcf,
}

impl Robot {
    /// Human-readable name.
    pub fn label(self) -> &'static str {
        match self {
            Robot::Unicycle => "unicycle",
            Robot::PlanarQuadcopter => "planar quadcopter",
            Robot::DiffDrive => "differential-drive robot",
            Robot::Mjcf => "MJCF robot",
        }
    }

    /// Length of the controller's state vector (`None` for [`Robot::Mjcf`], whose
    /// state is `(qpos, qvel)` of its model).
    pub fn state_dim(self) -> Option<usize> {
        match self {
            Robot::Unicycle | Robot::DiffDrive => Some(3),
            Robot::PlanarQuadcopter => Some(6),
            Robot::Mjcf => None,
        }
    }

    /// Length of the control vector.
    pub fn input_dim(self) -> usize {
        self.actuators().len()
    }

    /// Joint names, in state order: `x`, `y`, `theta`.
    pub fn joints(self) -> [&'static str; 3] {
        ["x", "y", "theta"]
    }

    /// Actuator names, in input order (none for [`Robot::Mjcf`]: every actuator of
    /// its model, in model order).
    pub fn actuators(self) -> &'static [&'static str] {
        match self {
            Robot::Unicycle => &["vx", "vy", "omega"],
            Robot::PlanarQuadcopter => &["thrust_r", "thrust_l"],
            Robot::DiffDrive => &diffdrive::WHEELS,
            Robot::Mjcf => &[],
        }
    }

    /// World coordinates of a paper-plane point `(a, b)` (third coordinate 0).
    pub fn plane_to_world(self, p: [f64; 2]) -> [f64; 3] {
        match self {
            Robot::Unicycle | Robot::DiffDrive | Robot::Mjcf => [p[0], p[1], 0.0],
            Robot::PlanarQuadcopter => [p[0], 0.0, p[1]],
        }
    }

    /// Paper-plane coordinates of a world point.
    pub fn world_to_plane(self, w: [f64; 3]) -> [f64; 2] {
        match self {
            Robot::Unicycle | Robot::DiffDrive | Robot::Mjcf => [w[0], w[1]],
            Robot::PlanarQuadcopter => [w[0], w[2]],
        }
    }

    /// World axis normal to the paper plane (obstacle cylinder axis; also the axis
    /// of the heading / pitch hinge, so a positive torque about it increases θ).
    pub fn plane_normal(self) -> [f64; 3] {
        match self {
            Robot::Unicycle | Robot::DiffDrive | Robot::Mjcf => [0.0, 0.0, 1.0],
            Robot::PlanarQuadcopter => [0.0, 1.0, 0.0],
        }
    }
}

/// Any of the robots (the paper's two and the wheeled one), behind one [`ControlAffine`] interface (delegates).
#[derive(Debug, Clone, PartialEq)]
pub enum RobotModel {
    /// The Dubins car / unicycle.
    Unicycle(Unicycle),
    /// The planar quadcopter.
    PlanarQuadcopter(PlanarQuadcopter),
    /// The wheeled differential-drive robot (look-ahead coordinates).
    DiffDrive(DiffDrive),
}

macro_rules! delegate {
    ($self:ident, $m:ident => $e:expr) => {
        match $self {
            RobotModel::Unicycle($m) => $e,
            RobotModel::PlanarQuadcopter($m) => $e,
            RobotModel::DiffDrive($m) => $e,
        }
    };
}

impl ControlAffine for RobotModel {
    fn state_dim(&self) -> usize {
        delegate!(self, m => m.state_dim())
    }
    fn input_dim(&self) -> usize {
        delegate!(self, m => m.input_dim())
    }
    fn f(&self, x: &DVector<f64>) -> DVector<f64> {
        delegate!(self, m => m.f(x))
    }
    fn g(&self, x: &DVector<f64>) -> DMatrix<f64> {
        delegate!(self, m => m.g(x))
    }
    fn jac_f(&self, x: &DVector<f64>) -> DMatrix<f64> {
        delegate!(self, m => m.jac_f(x))
    }
    fn input_bounds(&self) -> (DVector<f64>, DVector<f64>) {
        delegate!(self, m => m.input_bounds())
    }
    fn input_bounds_at(&self, x: &DVector<f64>, lo: &mut DVector<f64>, hi: &mut DVector<f64>) {
        delegate!(self, m => m.input_bounds_at(x, lo, hi))
    }
    fn eval_into(
        &self,
        x: &DVector<f64>,
        f: &mut DVector<f64>,
        g: &mut DMatrix<f64>,
        jf: &mut DMatrix<f64>,
    ) {
        delegate!(self, m => m.eval_into(x, f, g, jf))
    }
    fn dg_dx_into(&self, x: &DVector<f64>, i: usize, dg: &mut DMatrix<f64>) {
        delegate!(self, m => m.dg_dx_into(x, i, dg))
    }
    fn dg_dx_exact(&self) -> bool {
        delegate!(self, m => m.dg_dx_exact())
    }
}
