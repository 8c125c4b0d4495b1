//! [`HalfPlane`]: a wall `n̂·p ≤ b` on a planar (or 3-D) position of the state.

use super::{check_params, zero, Barrier, NoiseEntry, Outline, Shape};
use crate::error::ParamError;

/// `h = n̂·p − b + w`: the position `p = (x[i], x[j])` (or `(x[i], x[j], x[k])` for a
/// 3-entry normal) must stay on the side `n̂·p ≤ b` of a plane, with the unit normal
/// `n̂ = n/‖n‖` pointing into the unsafe side and `b` the plane's offset along it
/// \[m\]; additive noise `w ∈ ℝ` in metres. `∇h = n̂` on the position block, `∇²h = 0`.
/// A corridor `|y| ≤ a` is two of them: `n = (0, 1), b = a` and `n = (0, −1), b = a`.
#[derive(Debug, Clone)]
pub struct HalfPlane {
    name: String,
    /// The unit normal `n̂` (2 or 3 entries; the third 0 for a planar one).
    normal: [f64; 3],
    /// 2 (planar) or 3.
    dim: usize,
    /// The offset `b` \[m\] along `n̂`.
    pub offset: f64,
    /// State indices of the position `p` (the first `dim` are read).
    position: [usize; 3],
}

impl HalfPlane {
    /// The half-plane `n̂·p ≤ offset` with `n̂ = normal/‖normal‖`, `normal` of 2 or 3
    /// entries, on the position `(x[0], x[1])` (or `(x[0], x[1], x[2])`).
    ///
    /// # Errors
    /// [`ParamError`] `obstacle.normal` for a normal of another length, with a
    /// non-finite entry or of zero length; `obstacle.offset` for a non-finite offset.
    pub fn new(name: &str, normal: &[f64], offset: f64) -> Result<Self, ParamError> {
        let bad = |reason| ParamError {
            name: "obstacle.normal",
            value: format!("{normal:?}"),
            reason,
        };
        if !matches!(normal.len(), 2 | 3) {
            return Err(bad(
                "needs 2 entries (a planar position) or 3 (a 3-D position)",
            ));
        }
        if normal.iter().any(|v| !v.is_finite()) {
            return Err(bad("must be finite"));
        }
        // Scaled by its largest entry first, so a normal of huge or tiny entries
        // normalises without overflow or underflow.
        let scale = normal.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        if scale == 0.0 {
            return Err(bad("must not be zero (it is normalised)"));
        }
        // Entries of ordinary size are divided by ‖n‖ as they are (exact for the
        // common normals); only extreme ones are scaled first.
        let scale = if (1e-100..=1e100).contains(&scale) {
            1.0
        } else {
            scale
        };
        let len = normal
            .iter()
            .map(|v| (v / scale).powi(2))
            .sum::<f64>()
            .sqrt();
        if !offset.is_finite() {
            return Err(ParamError {
                name: "obstacle.offset",
                value: format!("{offset}"),
                reason: "must be finite",
            });
        }
        let mut n = [0.0; 3];
        for (k, v) in normal.iter().enumerate() {
            n[k] = (v / scale) / len;
        }
        Ok(Self {
            name: name.to_owned(),
            normal: n,
            dim: normal.len(),
            offset,
            position: [0, 1, 2],
        })
    }

    /// The same half-plane on the position `(x[p[0]], x[p[1]](, x[p[2]]))`.
    pub fn with_position(mut self, position: [usize; 3]) -> Self {
        self.position = position;
        self
    }

    /// The unit normal `n̂` (its first [`HalfPlane::dim`] entries; the rest 0).
    pub fn normal(&self) -> [f64; 3] {
        self.normal
    }

    /// 2 for a planar half-plane, 3 for a 3-D one.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// `n̂·p`.
    fn along(&self, x: &[f64]) -> f64 {
        (0..self.dim)
            .map(|k| self.normal[k] * x[self.position[k]])
            .sum()
    }
}

impl Shape for HalfPlane {
    /// None: a half-plane is no disc.
    fn disc(&self) -> Option<([f64; 2], f64)> {
        None
    }
    /// `b − n̂·p` \[m\]: the distance to the plane, negative past it.
    fn clearance(&self, x: &[f64]) -> f64 {
        self.offset - self.along(x)
    }
    fn outline(&self) -> Outline {
        Outline::HalfPlane {
            normal: self.normal,
            offset: self.offset,
        }
    }
}

impl Barrier for HalfPlane {
    fn name(&self) -> &str {
        &self.name
    }
    fn noise_dim(&self) -> usize {
        1
    }
    fn value(&self, x: &[f64], w: &[f64]) -> f64 {
        self.along(x) - self.offset + w.first().copied().unwrap_or(0.0)
    }
    fn gradient(&self, _x: &[f64], _w: &[f64], grad: &mut [f64]) {
        zero(grad);
        for k in 0..self.dim {
            grad[self.position[k]] += self.normal[k];
        }
    }
    fn hessian(&self, _x: &[f64], _w: &[f64], hess: &mut [f64]) {
        zero(hess);
    }
    fn noise_entry(&self, _x: &[f64]) -> NoiseEntry {
        NoiseEntry::Additive
    }
    fn shape(&self) -> Option<&dyn Shape> {
        Some(self)
    }
    fn min_state_dim(&self) -> usize {
        self.position[..self.dim].iter().max().map_or(0, |i| i + 1)
    }
    fn parameter_names(&self) -> &'static [&'static str] {
        &["offset"]
    }
    fn parameters(&self, out: &mut [f64]) {
        out[0] = self.offset;
    }
    fn set_parameters(&mut self, v: &[f64]) -> Result<(), (usize, &'static str)> {
        check_params(v, &[])?;
        self.offset = v[0];
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_normal_is_normalised_and_the_position_read() {
        let b = HalfPlane::new("w", &[3.0, 4.0], 1.0)
            .unwrap()
            .with_position([2, 0, 1]);
        assert_eq!(b.normal(), [0.6, 0.8, 0.0]);
        assert_eq!((b.dim(), b.min_state_dim()), (2, 3));
        // n̂·(x[2], x[0]) − b = 0.6·1 + 0.8·0.5 − 1 = 0.
        assert!(b.value(&[0.5, 9.0, 1.0], &[0.0]).abs() < 1e-15);
        let mut g = [0.0; 3];
        b.gradient(&[0.5, 9.0, 1.0], &[0.0], &mut g);
        assert_eq!(g, [0.8, 0.0, 0.6]);
        let e = HalfPlane::new("w", &[0.0, 0.0, 0.0], 1.0).unwrap_err();
        assert_eq!(e.name, "obstacle.normal");
    }
}
