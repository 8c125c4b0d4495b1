//! The `quadrotor` nominal of an MJCF robot: a free-flying body whose thrust acts along
//! its body z axis. It gives the desired joint acceleration `q̈*`; the caller maps it
//! to rotor inputs through the derived model (`u = G⁺ (q̈* − f_q̈)`).
//!
//! * Position: `a* = kp (goal − p) − kd ṗ − g` (`g` MuJoCo's gravity vector, so
//!   `−g = g e₃` upwards), its horizontal part capped at `tan 35°` of its vertical
//!   part (no steeper tilt is asked for), and at least `0.2 ‖g‖` upwards.
//! * Attitude: `b₃* = a*/‖a*‖`, yaw held at zero (`b₂* = b₃* × e₁/‖·‖`,
//!   `b₁* = b₂* × b₃*`), `R* = [b₁* b₂* b₃*]`; the error
//!   `e_R = ½ vee(R*ᵀ R − Rᵀ R*)` and `ω̇* = −kR e_R − kω ω` (body frame, as MuJoCo's
//!   free-joint `qvel`).
//! * The thrust can only accelerate along the current body z axis `b₃ = R e₃`, so the
//!   translational part asked for is what it can give: `v̇* = (a*·b₃) b₃ + g`.
//!
//! Other dofs (if the model has any) are damped: `q̈*_i = −kd q̇_i`.

use nalgebra::DVector;

use crate::mjcf::MjcfModel;

/// The position loop's gains and goal.
pub(crate) struct PositionGains {
    pub(crate) kp: f64,
    pub(crate) kd: f64,
    pub(crate) goal: [f64; 3],
}

/// The free-flying body's addresses, gravity and attitude gains.
pub(crate) struct Flyer {
    qpos: usize,
    dof: usize,
    gravity: [f64; 3],
    k_r: f64,
    k_w: f64,
}

/// `tan 35°`: the steepest tilt the position loop asks for.
const MAX_TILT_TAN: f64 = 0.700_207_538_209_709_9;

impl Flyer {
    /// The first free joint of `model`.
    ///
    /// # Errors
    /// A message if the model has no free joint.
    pub(crate) fn new(model: &MjcfModel, k_r: f64, k_w: f64) -> Result<Self, String> {
        let (qpos, dof) = model.free_joint().ok_or_else(|| {
            format!(
                "mjcf.nominal = \"quadrotor\" needs a free joint; {} has none",
                model.source_name()
            )
        })?;
        Ok(Self {
            qpos,
            dof,
            gravity: model.model().opt().gravity,
            k_r,
            k_w,
        })
    }

    /// `q̈*` (`nv`) at the state `x` (`nq + nv`), with the guarded point's position
    /// `p` and velocity `v`.
    pub(crate) fn acceleration(
        &self,
        x: &[f64],
        p: [f64; 3],
        v: [f64; 3],
        gains: &PositionGains,
        nq: usize,
        nv: usize,
    ) -> DVector<f64> {
        let g = self.gravity;
        let mut a: [f64; 3] =
            std::array::from_fn(|k| gains.kp * (gains.goal[k] - p[k]) - gains.kd * v[k] - g[k]);
        let g_norm = norm(&g).max(1e-9);
        a[2] = a[2].max(0.2 * g_norm);
        let horizontal = a[0].hypot(a[1]);
        let cap = MAX_TILT_TAN * a[2];
        if horizontal > cap {
            a[0] *= cap / horizontal;
            a[1] *= cap / horizontal;
        }
        let b3d = scale(&a, 1.0 / norm(&a));
        let b2d = unit(&cross(&b3d, &[1.0, 0.0, 0.0]));
        let b1d = cross(&b2d, &b3d);
        let rd = columns(&b1d, &b2d, &b3d);
        let q = &x[self.qpos + 3..self.qpos + 7];
        let r = rotation(q);
        let w = &x[nq + self.dof + 3..nq + self.dof + 6];
        // e_R = ½ vee(R*ᵀR − RᵀR*).
        let m = mul_tn(&rd, &r);
        let e_r = [
            0.5 * (m[2][1] - m[1][2]),
            0.5 * (m[0][2] - m[2][0]),
            0.5 * (m[1][0] - m[0][1]),
        ];
        let b3 = [r[0][2], r[1][2], r[2][2]];
        let along = a[0] * b3[0] + a[1] * b3[1] + a[2] * b3[2];
        let mut acc = DVector::from_fn(nv, |i, _| -gains.kd * x[nq + i]);
        for k in 0..3 {
            acc[self.dof + k] = along * b3[k] + g[k];
            acc[self.dof + 3 + k] = -self.k_r * e_r[k] - self.k_w * w[k];
        }
        acc
    }
}

fn norm(a: &[f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

fn scale(a: &[f64; 3], s: f64) -> [f64; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// `a/‖a‖`, or `e₂` for a vanishing `a` (`b₃*` along `e₁`: never asked for, the tilt
/// is capped).
fn unit(a: &[f64; 3]) -> [f64; 3] {
    let n = norm(a);
    if n > 1e-12 {
        scale(a, 1.0 / n)
    } else {
        [0.0, 1.0, 0.0]
    }
}

fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// The matrix with columns `c0, c1, c2` (`m[row][col]`).
fn columns(c0: &[f64; 3], c1: &[f64; 3], c2: &[f64; 3]) -> [[f64; 3]; 3] {
    std::array::from_fn(|i| [c0[i], c1[i], c2[i]])
}

/// `Aᵀ B`.
fn mul_tn(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[k][i] * b[k][j]).sum()))
}

/// The body-to-world rotation of the quaternion `q = (w, x, y, z)` (normalised first:
/// the observed state's quaternion may be off unit length).
fn rotation(q: &[f64]) -> [[f64; 3]; 3] {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        .sqrt()
        .max(1e-12);
    let (w, x, y, z) = (q[0] / n, q[1] / n, q[2] / n, q[3] / n);
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}
