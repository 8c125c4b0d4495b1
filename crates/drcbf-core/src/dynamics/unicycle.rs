//! The paper's Dubins car / unicycle (eq. *dubinskinematics*).

use nalgebra::{DMatrix, DVector};

use super::{ControlAffine, DynamicsError};

/// Input bounds of the [`Unicycle`]: commanded body-frame velocities.
///
/// Build with [`UnicycleParams::new`], which rejects non-finite or empty ranges.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnicycleParams {
    /// Lower bounds `(v_x, v_y, ω)` in m/s, m/s, rad/s.
    input_lo: [f64; 3],
    /// Upper bounds `(v_x, v_y, ω)` in m/s, m/s, rad/s.
    input_hi: [f64; 3],
}

const INPUT_NAMES_LO: [&str; 3] = ["v_x_min_mps", "v_y_min_mps", "omega_min_radps"];
const INPUT_NAMES_HI: [&str; 3] = ["v_x_max_mps", "v_y_max_mps", "omega_max_radps"];

impl UnicycleParams {
    /// Bounds `input_lo ≤ (v_x, v_y, ω) ≤ input_hi`.
    ///
    /// # Errors
    /// [`DynamicsError::InvalidParameter`] naming the first non-finite bound, or the upper
    /// bound of a range with `lo > hi`.
    pub fn new(input_lo: [f64; 3], input_hi: [f64; 3]) -> Result<Self, DynamicsError> {
        for i in 0..3 {
            for (name, v) in [
                (INPUT_NAMES_LO[i], input_lo[i]),
                (INPUT_NAMES_HI[i], input_hi[i]),
            ] {
                if !v.is_finite() {
                    return Err(DynamicsError::InvalidParameter {
                        name,
                        value: v,
                        reason: "must be finite",
                    });
                }
            }
            if input_lo[i] > input_hi[i] {
                return Err(DynamicsError::InvalidParameter {
                    name: INPUT_NAMES_HI[i],
                    value: input_hi[i],
                    reason: "must be >= the matching lower bound",
                });
            }
        }
        Ok(Self { input_lo, input_hi })
    }

    /// Symmetric bounds `|v_x|, |v_y| ≤ v_max_mps`, `|ω| ≤ omega_max_radps`.
    ///
    /// # Errors
    /// As [`UnicycleParams::new`]; a negative maximum is an empty range.
    pub fn symmetric(v_max_mps: f64, omega_max_radps: f64) -> Result<Self, DynamicsError> {
        Self::new(
            [-v_max_mps, -v_max_mps, -omega_max_radps],
            [v_max_mps, v_max_mps, omega_max_radps],
        )
    }

    /// Lower input bounds `(v_x, v_y, ω)`.
    pub fn input_lo(&self) -> [f64; 3] {
        self.input_lo
    }

    /// Upper input bounds `(v_x, v_y, ω)`.
    pub fn input_hi(&self) -> [f64; 3] {
        self.input_hi
    }
}

/// The Dubins car / unicycle of the paper, eq. *dubinskinematics*:
///
/// ```text
/// ⎡ẋ⎤   ⎡cos θ  −sin θ  0⎤ ⎡v_x⎤
/// ⎢ẏ⎥ = ⎢sin θ   cos θ  0⎥ ⎢v_y⎥ ,   f(x) = 0,  g(x) = R(θ) ⊕ 1.
/// ⎣θ̇⎦   ⎣  0       0    1⎦ ⎣ ω ⎦
/// ```
///
/// State `(x, y, θ)` (m, m, rad), input body-frame `(v_x, v_y, ω)` (m/s, m/s, rad/s).
///
/// These are the paper's equations as written: with a lateral velocity `v_y` the robot
/// is holonomic (it can strafe), unlike a wheeled robot; the non-holonomic wheeled base
/// is [`super::DiffDrive`].
#[derive(Debug, Clone, PartialEq)]
pub struct Unicycle {
    params: UnicycleParams,
}

impl Unicycle {
    /// The unicycle with the given input bounds.
    pub fn new(params: UnicycleParams) -> Self {
        Self { params }
    }

    /// Its parameters.
    pub fn params(&self) -> &UnicycleParams {
        &self.params
    }
}

impl ControlAffine for Unicycle {
    fn state_dim(&self) -> usize {
        3
    }

    fn input_dim(&self) -> usize {
        3
    }

    /// `f(x) = 0`.
    fn f(&self, _x: &DVector<f64>) -> DVector<f64> {
        DVector::zeros(3)
    }

    /// `g(x) = [[cos θ, −sin θ, 0], [sin θ, cos θ, 0], [0, 0, 1]]`.
    fn g(&self, x: &DVector<f64>) -> DMatrix<f64> {
        let (s, c) = x[2].sin_cos();
        DMatrix::from_row_slice(3, 3, &[c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0])
    }

    /// `∂f/∂x = 0`.
    fn jac_f(&self, _x: &DVector<f64>) -> DMatrix<f64> {
        DMatrix::zeros(3, 3)
    }

    fn eval_into(
        &self,
        x: &DVector<f64>,
        f: &mut DVector<f64>,
        g: &mut DMatrix<f64>,
        jf: &mut DMatrix<f64>,
    ) {
        let (s, c) = x[2].sin_cos();
        f.fill(0.0);
        jf.fill(0.0);
        g.copy_from_slice(&[c, s, 0.0, -s, c, 0.0, 0.0, 0.0, 1.0]);
    }

    /// `∂g/∂θ = [[−sin θ, −cos θ, 0], [cos θ, −sin θ, 0], [0, 0, 0]]`, else 0.
    fn dg_dx_into(&self, x: &DVector<f64>, i: usize, dg: &mut DMatrix<f64>) {
        dg.fill(0.0);
        if i == 2 {
            let (s, c) = x[2].sin_cos();
            dg.copy_from_slice(&[-s, c, 0.0, -c, -s, 0.0, 0.0, 0.0, 0.0]);
        }
    }
    fn dg_dx_exact(&self) -> bool {
        true
    }

    fn input_bounds(&self) -> (DVector<f64>, DVector<f64>) {
        (
            DVector::from_row_slice(&self.params.input_lo),
            DVector::from_row_slice(&self.params.input_hi),
        )
    }

    /// The static box (no allocation).
    fn input_bounds_at(&self, _x: &DVector<f64>, lo: &mut DVector<f64>, hi: &mut DVector<f64>) {
        lo.copy_from_slice(&self.params.input_lo);
        hi.copy_from_slice(&self.params.input_hi);
    }
}
