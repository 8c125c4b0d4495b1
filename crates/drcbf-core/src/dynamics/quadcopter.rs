//! The paper's planar quadcopter (eq. *Quadkinematics*).

use nalgebra::{DMatrix, DVector};

use super::{require_positive, ControlAffine, DynamicsError};

/// Physical parameters of the [`PlanarQuadcopter`] (SI units).
///
/// Build with [`QuadcopterParams::new`], which rejects non-physical values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuadcopterParams {
    mass_kg: f64,
    inertia_kgm2: f64,
    arm_length_m: f64,
    gravity_mps2: f64,
    thrust_max_n: f64,
}

impl QuadcopterParams {
    /// Mass `m`, moment of inertia `J` about the pitch axis, arm length `L` (distance of
    /// each rotor from the centre of mass), gravity `g` (magnitude, acting along −y) and
    /// maximum thrust per rotor `T_max` (each thrust lies in `[0, T_max]`).
    ///
    /// # Errors
    /// [`DynamicsError::InvalidParameter`] naming the first value that is not finite and
    /// `> 0` (`gravity_mps2` may be 0).
    pub fn new(
        mass_kg: f64,
        inertia_kgm2: f64,
        arm_length_m: f64,
        gravity_mps2: f64,
        thrust_max_n: f64,
    ) -> Result<Self, DynamicsError> {
        require_positive("mass_kg", mass_kg)?;
        require_positive("inertia_kgm2", inertia_kgm2)?;
        require_positive("arm_length_m", arm_length_m)?;
        if !(gravity_mps2.is_finite() && gravity_mps2 >= 0.0) {
            return Err(DynamicsError::InvalidParameter {
                name: "gravity_mps2",
                value: gravity_mps2,
                reason: "must be finite and >= 0",
            });
        }
        require_positive("thrust_max_n", thrust_max_n)?;
        Ok(Self {
            mass_kg,
            inertia_kgm2,
            arm_length_m,
            gravity_mps2,
            thrust_max_n,
        })
    }

    /// Mass `m` (kg).
    pub fn mass_kg(&self) -> f64 {
        self.mass_kg
    }
    /// Moment of inertia `J` about the pitch axis (kg m²).
    pub fn inertia_kgm2(&self) -> f64 {
        self.inertia_kgm2
    }
    /// Arm length `L` (m).
    pub fn arm_length_m(&self) -> f64 {
        self.arm_length_m
    }
    /// Gravity magnitude `g` (m/s²).
    pub fn gravity_mps2(&self) -> f64 {
        self.gravity_mps2
    }
    /// Maximum thrust of each rotor `T_max` (N).
    pub fn thrust_max_n(&self) -> f64 {
        self.thrust_max_n
    }
    /// Thrust per rotor that hovers at `θ = 0`: `m g / 2`.
    pub fn hover_thrust_n(&self) -> f64 {
        0.5 * self.mass_kg * self.gravity_mps2
    }
}

/// The planar quadcopter of the paper, eq. *Quadkinematics*:
///
/// ```text
/// ẍ = (T_r + T_l)/m · sin θ
/// ÿ = (T_r + T_l)/m · cos θ − g
/// θ̈ = (T_r − T_l) · L/J
/// ```
///
/// State `(x, y, θ, ẋ, ẏ, θ̇)`, input `(T_r, T_l)` in `[0, T_max]²`. In control-affine form
/// `f(x) = (ẋ, ẏ, θ̇, 0, −g, 0)` and the columns of `g(x)` are
/// `g_r = (0, 0, 0, sin θ/m, cos θ/m, L/J)`, `g_l = (0, 0, 0, sin θ/m, cos θ/m, −L/J)`.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanarQuadcopter {
    params: QuadcopterParams,
}

impl PlanarQuadcopter {
    /// The quadcopter with the given parameters.
    pub fn new(params: QuadcopterParams) -> Self {
        Self { params }
    }

    /// Its parameters.
    pub fn params(&self) -> &QuadcopterParams {
        &self.params
    }
}

impl ControlAffine for PlanarQuadcopter {
    fn state_dim(&self) -> usize {
        6
    }

    fn input_dim(&self) -> usize {
        2
    }

    /// `f(x) = (ẋ, ẏ, θ̇, 0, −g, 0)`.
    fn f(&self, x: &DVector<f64>) -> DVector<f64> {
        DVector::from_row_slice(&[x[3], x[4], x[5], 0.0, -self.params.gravity_mps2, 0.0])
    }

    /// Columns `g_r = (0, 0, 0, sin θ/m, cos θ/m, L/J)`, `g_l = (0, 0, 0, sin θ/m, cos θ/m, −L/J)`.
    fn g(&self, x: &DVector<f64>) -> DMatrix<f64> {
        let p = &self.params;
        let (s, c) = x[2].sin_cos();
        let a = p.arm_length_m / p.inertia_kgm2;
        let mut g = DMatrix::zeros(6, 2);
        for j in 0..2 {
            g[(3, j)] = s / p.mass_kg;
            g[(4, j)] = c / p.mass_kg;
        }
        g[(5, 0)] = a;
        g[(5, 1)] = -a;
        g
    }

    /// `∂f/∂x`: ones at `(0, 3)`, `(1, 4)`, `(2, 5)` (positions integrate velocities).
    fn jac_f(&self, _x: &DVector<f64>) -> DMatrix<f64> {
        let mut j = DMatrix::zeros(6, 6);
        j[(0, 3)] = 1.0;
        j[(1, 4)] = 1.0;
        j[(2, 5)] = 1.0;
        j
    }

    fn eval_into(
        &self,
        x: &DVector<f64>,
        f: &mut DVector<f64>,
        g: &mut DMatrix<f64>,
        jf: &mut DMatrix<f64>,
    ) {
        let p = &self.params;
        f.copy_from_slice(&[x[3], x[4], x[5], 0.0, -p.gravity_mps2, 0.0]);
        let (s, c) = x[2].sin_cos();
        let a = p.arm_length_m / p.inertia_kgm2;
        g.fill(0.0);
        for j in 0..2 {
            g[(3, j)] = s / p.mass_kg;
            g[(4, j)] = c / p.mass_kg;
        }
        g[(5, 0)] = a;
        g[(5, 1)] = -a;
        jf.fill(0.0);
        jf[(0, 3)] = 1.0;
        jf[(1, 4)] = 1.0;
        jf[(2, 5)] = 1.0;
    }

    /// `∂g/∂θ`: `(cos θ/m, −sin θ/m)` in rows 3, 4 of both columns; else 0.
    fn dg_dx_into(&self, x: &DVector<f64>, i: usize, dg: &mut DMatrix<f64>) {
        dg.fill(0.0);
        if i == 2 {
            let (s, c) = x[2].sin_cos();
            for j in 0..2 {
                dg[(3, j)] = c / self.params.mass_kg;
                dg[(4, j)] = -s / self.params.mass_kg;
            }
        }
    }
    fn dg_dx_exact(&self) -> bool {
        true
    }

    /// `[0, T_max]` for both rotors.
    fn input_bounds(&self) -> (DVector<f64>, DVector<f64>) {
        (
            DVector::zeros(2),
            DVector::from_element(2, self.params.thrust_max_n),
        )
    }

    /// The static box (no allocation).
    fn input_bounds_at(&self, _x: &DVector<f64>, lo: &mut DVector<f64>, hi: &mut DVector<f64>) {
        lo.fill(0.0);
        hi.fill(self.params.thrust_max_n);
    }
}
