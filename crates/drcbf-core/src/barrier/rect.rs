//! [`BoxObstacle`]: a rectangle in the plane of motion, kept a radius away.

use super::{check_params, zero, Barrier, NoiseEntry, Shape};
use crate::error::ParamError;

/// `h = ρ² − d(p)² + w`: the position `p = (x[i], x[j])` must stay at least `ρ` from
/// the rectangle of centre `c`, half sizes `(a, b)` and rotation `ψ` (yaw, about
/// the plane's normal), `d` the distance from `p` to it (0 inside); additive noise
/// `w ∈ ℝ` in m², as for a disc.
///
/// In the rectangle's frame `q = Rᵀ(p − c)`, the excess `e_k = max(|q_k| − half_k, 0)`
/// gives `d² = ‖e‖²`, so `∇h = −2 R (sign(q) ⊙ e)` and `∇²h = −2 R D Rᵀ` with
/// `D = diag(1[|q_k| > half_k])`: exact, continuous in `p` (the Hessian jumps where
/// `p` crosses the lines through the rectangle's faces, as a capsule's does at its
/// ends). `ρ > 0` is needed: with `ρ = 0` the gradient vanishes on the rectangle
/// itself and no filter could act there. The built-in robots grow `ρ` by their
/// radius ([`super::BarrierSpec::inflated`]).
#[derive(Debug, Clone)]
pub struct BoxObstacle {
    name: String,
    /// Centre `c` \[m\].
    pub centre: [f64; 2],
    /// Half sizes `(a, b)` \[m\] along the rectangle's own axes.
    pub half_sizes: [f64; 2],
    /// `(cos ψ, sin ψ)` of its yaw.
    rot: [f64; 2],
    /// The distance `ρ` kept \[m\].
    pub radius: f64,
    /// State indices of `p`.
    position: [usize; 2],
}

impl BoxObstacle {
    /// The rectangle `centre ± half_sizes` turned by `yaw` \[rad\], kept `radius` away,
    /// on the position `(x[0], x[1])`.
    ///
    /// # Errors
    /// [`ParamError`] naming `obstacle.centre`, `obstacle.half_sizes`, `obstacle.yaw`
    /// or `obstacle.radius` when not finite, a half size not > 0, or `radius` not > 0.
    pub fn new(
        name: &str,
        centre: [f64; 2],
        half_sizes: [f64; 2],
        yaw: f64,
        radius: f64,
    ) -> Result<Self, ParamError> {
        let bad = |name: &'static str, value: String, reason: &'static str| ParamError {
            name,
            value,
            reason,
        };
        if centre.iter().any(|v| !v.is_finite()) {
            return Err(bad(
                "obstacle.centre",
                format!("{centre:?}"),
                "must be finite",
            ));
        }
        if half_sizes.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(bad(
                "obstacle.half_sizes",
                format!("{half_sizes:?}"),
                "must be finite and > 0",
            ));
        }
        if !yaw.is_finite() {
            return Err(bad("obstacle.yaw", format!("{yaw}"), "must be finite"));
        }
        if !(radius.is_finite() && radius > 0.0) {
            return Err(bad(
                "obstacle.radius",
                format!("{radius}"),
                "must be finite and > 0: the distance the box is kept (a built-in robot adds its own radius; with 0 the barrier has no gradient on the box)",
            ));
        }
        Ok(Self {
            name: name.to_owned(),
            centre,
            half_sizes,
            rot: [yaw.cos(), yaw.sin()],
            radius,
            position: [0, 1],
        })
    }

    /// The same box on the position `(x[i], x[j])`.
    pub fn with_position(mut self, i: usize, j: usize) -> Self {
        self.position = [i, j];
        self
    }

    /// `(q, e)`: `p` in the box's frame and the excess beyond its faces.
    fn local(&self, x: &[f64]) -> ([f64; 2], [f64; 2]) {
        let [c, s] = self.rot;
        let d = [
            x[self.position[0]] - self.centre[0],
            x[self.position[1]] - self.centre[1],
        ];
        let q = [c * d[0] + s * d[1], -s * d[0] + c * d[1]];
        let e = [0, 1].map(|k| (q[k].abs() - self.half_sizes[k]).max(0.0));
        (q, e)
    }

    /// The distance from `p` to the rectangle (0 inside).
    pub fn distance(&self, x: &[f64]) -> f64 {
        let (_, e) = self.local(x);
        e[0].hypot(e[1])
    }
}

impl Shape for BoxObstacle {
    fn disc(&self) -> Option<([f64; 2], f64)> {
        None
    }
    /// `d(p) − ρ`.
    fn clearance(&self, x: &[f64]) -> f64 {
        self.distance(x) - self.radius
    }
}

impl Barrier for BoxObstacle {
    fn name(&self) -> &str {
        &self.name
    }
    fn noise_dim(&self) -> usize {
        1
    }
    fn value(&self, x: &[f64], w: &[f64]) -> f64 {
        let (_, e) = self.local(x);
        self.radius * self.radius - e[0] * e[0] - e[1] * e[1] + w.first().copied().unwrap_or(0.0)
    }
    fn gradient(&self, x: &[f64], _w: &[f64], grad: &mut [f64]) {
        zero(grad);
        let (q, e) = self.local(x);
        // ∂(d²)/∂q = 2 sign(q) e, rotated back: ∂/∂p = R ∂/∂q.
        let g = [0, 1].map(|k| -2.0 * q[k].signum() * e[k]);
        let [c, s] = self.rot;
        grad[self.position[0]] = c * g[0] - s * g[1];
        grad[self.position[1]] = s * g[0] + c * g[1];
    }
    fn hessian(&self, x: &[f64], _w: &[f64], hess: &mut [f64]) {
        zero(hess);
        let n = x.len();
        let (q, _) = self.local(x);
        let on = [0, 1].map(|k| f64::from(u8::from(q[k].abs() > self.half_sizes[k])));
        let [c, s] = self.rot;
        // −2 R diag(on) Rᵀ with R = [[c, −s], [s, c]].
        let r = [[c, -s], [s, c]];
        let [i, j] = self.position;
        for (a, &ia) in [i, j].iter().enumerate() {
            for (b, &ib) in [i, j].iter().enumerate() {
                hess[ia * n + ib] = -2.0 * (0..2).map(|k| r[a][k] * on[k] * r[b][k]).sum::<f64>();
            }
        }
    }
    fn noise_entry(&self, _x: &[f64]) -> NoiseEntry {
        NoiseEntry::Additive
    }
    fn shape(&self) -> Option<&dyn Shape> {
        Some(self)
    }
    fn min_state_dim(&self) -> usize {
        self.position[0].max(self.position[1]) + 1
    }
    fn parameter_names(&self) -> &'static [&'static str] {
        &[
            "centre.x",
            "centre.y",
            "half_size.x",
            "half_size.y",
            "radius",
        ]
    }
    fn parameters(&self, out: &mut [f64]) {
        out[..2].copy_from_slice(&self.centre);
        out[2..4].copy_from_slice(&self.half_sizes);
        out[4] = self.radius;
    }
    fn set_parameters(&mut self, v: &[f64]) -> Result<(), (usize, &'static str)> {
        check_params(v, &[2, 3, 4])?;
        self.centre = [v[0], v[1]];
        self.half_sizes = [v[2], v[3]];
        self.radius = v[4];
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_match_finite_differences_in_every_region() {
        let b = BoxObstacle::new("b", [0.4, -0.2], [0.5, 0.2], 0.6, 0.15).unwrap();
        // Points beyond a face, beyond a corner, inside; a state of 3 entries.
        let mut worst: (f64, f64) = (0.0, 0.0);
        for p in [
            [1.3, 0.4],
            [0.2, 0.9],
            [-0.5, -0.9],
            [1.2, -1.0],
            [0.45, -0.18],
        ] {
            let x = [p[0], p[1], 0.3];
            let (mut g, mut h) = ([0.0; 3], [0.0; 9]);
            b.gradient(&x, &[0.0], &mut g);
            b.hessian(&x, &[0.0], &mut h);
            let eps = 1e-6;
            for i in 0..3 {
                let (mut xp, mut xm) = (x, x);
                xp[i] += eps;
                xm[i] -= eps;
                let fd = (b.value(&xp, &[0.0]) - b.value(&xm, &[0.0])) / (2.0 * eps);
                worst.0 = worst.0.max((fd - g[i]).abs());
                let (mut gp, mut gm) = ([0.0; 3], [0.0; 3]);
                b.gradient(&xp, &[0.0], &mut gp);
                b.gradient(&xm, &[0.0], &mut gm);
                for k in 0..3 {
                    worst.1 = worst
                        .1
                        .max(((gp[k] - gm[k]) / (2.0 * eps) - h[k * 3 + i]).abs());
                }
            }
        }
        assert!(worst.0 < 1e-8 && worst.1 < 1e-6, "worst {worst:?}");
        // The distance is the rectangle's: a point 0.3 beyond the rotated +x face.
        let (c, s) = (0.6f64.cos(), 0.6f64.sin());
        let p = [0.4 + 0.8 * c, -0.2 + 0.8 * s];
        assert!((b.distance(&p) - 0.3).abs() < 1e-12, "{}", b.distance(&p));
        assert!((b.clearance(&p) - 0.15).abs() < 1e-12);
        assert_eq!(b.distance(&[0.4, -0.2]), 0.0);
    }

    #[test]
    fn a_planted_error_is_caught_and_bad_parameters_named() {
        // The gradient without the rotation back (∂/∂q for ∂/∂p) misses the
        // differences by far at a yawed box.
        let b = BoxObstacle::new("b", [0.0, 0.0], [0.5, 0.2], 0.6, 0.1).unwrap();
        let x = [1.0, 0.7];
        let (q, e) = b.local(&x);
        let wrong = [0, 1].map(|k| -2.0 * q[k].signum() * e[k]);
        let eps = 1e-6;
        let fd0 = (b.value(&[x[0] + eps, x[1]], &[0.0]) - b.value(&[x[0] - eps, x[1]], &[0.0]))
            / (2.0 * eps);
        assert!((fd0 - wrong[0]).abs() > 0.1, "{fd0} vs {}", wrong[0]);
        for (r, key) in [
            (
                BoxObstacle::new("b", [0.0, 0.0], [0.5, 0.2], 0.0, 0.0),
                "obstacle.radius",
            ),
            (
                BoxObstacle::new("b", [0.0, 0.0], [0.0, 0.2], 0.0, 0.1),
                "obstacle.half_sizes",
            ),
            (
                BoxObstacle::new("b", [f64::NAN, 0.0], [0.5, 0.2], 0.0, 0.1),
                "obstacle.centre",
            ),
            (
                BoxObstacle::new("b", [0.0, 0.0], [0.5, 0.2], f64::INFINITY, 0.1),
                "obstacle.yaw",
            ),
        ] {
            let e = r.expect_err(key).to_string();
            assert!(e.contains(key), "{e}");
        }
    }
}
