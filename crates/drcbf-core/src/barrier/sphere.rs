//! [`SphereObstacle`]: a ball in 3-D, on the position `(x[0], x[1], x[2])`.

use super::{check_params, zero, Barrier, NoiseEntry, Outline, Shape};

/// `h = ρ² − ‖p − c‖² + w` with `p = (x[i], x[j], x[k])` a 3-D position of the state
/// (`[0, 1, 2]` unless [`SphereObstacle::with_position`]) and `c ∈ ℝ³`: outside a
/// ball, additive noise `w ∈ ℝ`. `∇h = −2 (p − c)` and `∇²h = −2 I₃` on the position
/// block. (An MJCF robot's sphere acts on a point of its kinematics instead; this is
/// the sphere of a state that holds the position itself.)
#[derive(Debug, Clone)]
pub struct SphereObstacle {
    name: String,
    /// Centre `c` \[m\].
    pub centre: [f64; 3],
    /// Radius `ρ` \[m\].
    pub radius: f64,
    /// State indices of the position `p`.
    pub position: [usize; 3],
}

impl SphereObstacle {
    /// A ball of radius `radius` at `centre`.
    pub fn new(name: &str, centre: [f64; 3], radius: f64) -> Self {
        Self {
            name: name.to_owned(),
            centre,
            radius,
            position: [0, 1, 2],
        }
    }

    /// The same ball on the position `(x[i], x[j], x[k])`.
    pub fn with_position(mut self, position: [usize; 3]) -> Self {
        self.position = position;
        self
    }

    fn offset(&self, x: &[f64]) -> [f64; 3] {
        [0, 1, 2].map(|k| x[self.position[k]] - self.centre[k])
    }
}

impl Shape for SphereObstacle {
    /// The ball's x, y and radius.
    fn disc(&self) -> Option<([f64; 2], f64)> {
        Some(([self.centre[0], self.centre[1]], self.radius))
    }
    fn outline(&self) -> Outline {
        Outline::Ball {
            centre: self.centre,
            radius: self.radius,
        }
    }
    /// `‖p − c‖ − ρ`.
    fn clearance(&self, x: &[f64]) -> f64 {
        let d = self.offset(x);
        (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() - self.radius
    }
}

impl Barrier for SphereObstacle {
    fn name(&self) -> &str {
        &self.name
    }
    fn noise_dim(&self) -> usize {
        1
    }
    fn value(&self, x: &[f64], w: &[f64]) -> f64 {
        let d = self.offset(x);
        self.radius * self.radius - d[0] * d[0] - d[1] * d[1] - d[2] * d[2]
            + w.first().copied().unwrap_or(0.0)
    }
    fn gradient(&self, x: &[f64], _w: &[f64], grad: &mut [f64]) {
        zero(grad);
        let d = self.offset(x);
        for k in 0..3 {
            grad[self.position[k]] = -2.0 * d[k];
        }
    }
    fn hessian(&self, x: &[f64], _w: &[f64], hess: &mut [f64]) {
        zero(hess);
        let n = x.len();
        for i in self.position {
            hess[i * n + i] = -2.0;
        }
    }
    fn noise_entry(&self, _x: &[f64]) -> NoiseEntry {
        NoiseEntry::Additive
    }
    fn shape(&self) -> Option<&dyn Shape> {
        Some(self)
    }
    fn parameter_names(&self) -> &'static [&'static str] {
        &["centre.x", "centre.y", "centre.z", "radius"]
    }
    fn parameters(&self, out: &mut [f64]) {
        out[..3].copy_from_slice(&self.centre);
        out[3] = self.radius;
    }
    fn set_parameters(&mut self, v: &[f64]) -> Result<(), (usize, &'static str)> {
        check_params(v, &[3])?;
        self.centre = [v[0], v[1], v[2]];
        self.radius = v[3];
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sphere_gradient_and_hessian_match_differences() {
        let s = SphereObstacle::new("s", [1.0, -0.5, 2.0], 0.4);
        let x = [0.3, 0.2, 1.1, 7.0];
        let mut g = [0.0; 4];
        s.gradient(&x, &[0.0], &mut g);
        for j in 0..4 {
            let h = 1e-6;
            let (mut xp, mut xm) = (x, x);
            xp[j] += h;
            xm[j] -= h;
            let fd = (s.value(&xp, &[0.0]) - s.value(&xm, &[0.0])) / (2.0 * h);
            assert!((fd - g[j]).abs() < 1e-8, "column {j}: {fd} vs {}", g[j]);
        }
        let mut hess = [0.0; 16];
        s.hessian(&x, &[0.0], &mut hess);
        assert_eq!(hess[0], -2.0);
        assert_eq!(hess[2 * 4 + 2], -2.0);
        assert_eq!(hess[3 * 4 + 3], 0.0);
        // Inside the ball by the noise: h = ρ² − ‖p − c‖² + w.
        let d2 = 0.7f64.powi(2) + 0.7f64.powi(2) + 0.9f64.powi(2);
        assert!((s.value(&x, &[0.5]) - (0.16 - d2 + 0.5)).abs() < 1e-12);
        assert!((s.clearance(&x) - (d2.sqrt() - 0.4)).abs() < 1e-12);
    }
}
