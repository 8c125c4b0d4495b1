//! [`StateBound`]: bounds `min ≤ x_i ≤ max` on one state coordinate (a joint's
//! position or velocity, a cart's place, any entry of a built-in or Python-defined
//! robot's state).

use super::{check_params, zero, Barrier, NoiseEntry, Shape};
use crate::error::ParamError;

/// Bounds on the state coordinate `x_i`, one barrier row, additive noise `w ∈ ℝ`:
///
/// * `max` only: `h = x_i − max + w`;
/// * `min` only: `h = min − x_i + w`;
/// * both (`min < max`): `h = ((x_i − m)² − r²)/(2r) + w` with the centre
///   `m = (min + max)/2` and half-width `r = (max − min)/2`, one smooth row that is
///   `≤ 0` exactly on `[min, max]`; `∂h/∂x_i = (x_i − m)/r` is `±1` at the limits and
///   `∂²h/∂x_i² = 1/r`.
///
/// The noise is in the coordinate's units (m, rad, m/s, rad/s) for the one-sided
/// forms, and there at the limits for the two-sided one (where `|∂h/∂x_i| = 1`). It
/// has no geometry: [`Shape::clearance`] is NaN (the episode's clearance is in
/// metres; the margin to the limit is `−h(x, 0)`), and scenario inflation by the
/// robot's radius leaves it alone.
#[derive(Debug, Clone)]
pub struct StateBound {
    name: String,
    /// The state coordinate `i`.
    pub index: usize,
    /// The lower bound, if any.
    pub min: Option<f64>,
    /// The upper bound, if any.
    pub max: Option<f64>,
}

impl StateBound {
    /// Bounds on `x[index]`.
    ///
    /// # Errors
    /// [`ParamError`] `obstacle.min` / `obstacle.max` when neither is given, one is
    /// not finite, or `min ≥ max`.
    pub fn new(
        name: &str,
        index: usize,
        min: Option<f64>,
        max: Option<f64>,
    ) -> Result<Self, ParamError> {
        let finite = |key: &'static str, v: Option<f64>| match v {
            Some(v) if !v.is_finite() => Err(ParamError {
                name: key,
                value: format!("{v}"),
                reason: "must be finite",
            }),
            _ => Ok(()),
        };
        finite("obstacle.min", min)?;
        finite("obstacle.max", max)?;
        match (min, max) {
            (None, None) => Err(ParamError {
                name: "obstacle.max",
                value: "missing".into(),
                reason: "a state bound needs min, max or both",
            }),
            (Some(lo), Some(hi)) if lo >= hi => Err(ParamError {
                name: "obstacle.min",
                value: format!("{lo} (max = {hi})"),
                reason: "must be < max",
            }),
            (Some(lo), Some(hi)) if !(hi - lo).is_finite() => Err(ParamError {
                name: "obstacle.max",
                value: format!("{hi} (min = {lo})"),
                reason: "max − min must be finite",
            }),
            _ => Ok(Self {
                name: name.to_owned(),
                index,
                min,
                max,
            }),
        }
    }

    /// `(h₀, ∂h₀/∂x_i, ∂²h₀/∂x_i²)` at `x_i = v`.
    fn local(&self, v: f64) -> (f64, f64, f64) {
        match (self.min, self.max) {
            (Some(lo), Some(hi)) => {
                let m = 0.5 * lo + 0.5 * hi;
                let r = 0.5 * (hi - lo);
                let d = v - m;
                // (d² − r²)/(2r) as ((d − r)/(2r))(d + r): no overflow for bounds near
                // f64's range.
                ((d - r) / (2.0 * r) * (d + r), d / r, 1.0 / r)
            }
            (None, Some(hi)) => (v - hi, 1.0, 0.0),
            (Some(lo), None) => (lo - v, -1.0, 0.0),
            // Refused by `new`.
            (None, None) => (f64::NAN, 0.0, 0.0),
        }
    }
}

impl Shape for StateBound {
    /// None: a state bound is no disc.
    fn disc(&self) -> Option<([f64; 2], f64)> {
        None
    }
    /// NaN: a bound on a coordinate has no geometry (see [`StateBound`]).
    fn clearance(&self, _x: &[f64]) -> f64 {
        f64::NAN
    }
}

impl Barrier for StateBound {
    fn name(&self) -> &str {
        &self.name
    }
    fn noise_dim(&self) -> usize {
        1
    }
    fn value(&self, x: &[f64], w: &[f64]) -> f64 {
        self.local(x[self.index]).0 + w.first().copied().unwrap_or(0.0)
    }
    fn gradient(&self, x: &[f64], _w: &[f64], grad: &mut [f64]) {
        zero(grad);
        grad[self.index] = self.local(x[self.index]).1;
    }
    fn hessian(&self, x: &[f64], _w: &[f64], hess: &mut [f64]) {
        zero(hess);
        let n = x.len();
        hess[self.index * n + self.index] = self.local(x[self.index]).2;
    }
    fn noise_entry(&self, _x: &[f64]) -> NoiseEntry {
        NoiseEntry::Additive
    }
    fn shape(&self) -> Option<&dyn Shape> {
        Some(self)
    }
    fn min_state_dim(&self) -> usize {
        self.index.saturating_add(1)
    }
    fn parameter_names(&self) -> &'static [&'static str] {
        match (self.min, self.max) {
            (Some(_), Some(_)) => &["min", "max"],
            (Some(_), None) => &["min"],
            (None, _) => &["max"],
        }
    }
    fn parameters(&self, out: &mut [f64]) {
        for (o, v) in out.iter_mut().zip(self.min.iter().chain(self.max.iter())) {
            *o = *v;
        }
    }
    fn set_parameters(&mut self, v: &[f64]) -> Result<(), (usize, &'static str)> {
        check_params(v, &[])?;
        match (self.min, self.max) {
            (Some(_), Some(_)) if v[0] >= v[1] => return Err((1, "must be > min")),
            (Some(_), Some(_)) => {
                self.min = Some(v[0]);
                self.max = Some(v[1]);
            }
            (Some(_), None) => self.min = Some(v[0]),
            (None, _) => self.max = Some(v[0]),
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_form_is_zero_at_its_limits() {
        let hi = StateBound::new("hi", 1, None, Some(2.0)).unwrap();
        let lo = StateBound::new("lo", 1, Some(-1.0), None).unwrap();
        let two = StateBound::new("two", 1, Some(-1.0), Some(2.0)).unwrap();
        for (b, at) in [(&hi, 2.0), (&lo, -1.0), (&two, 2.0), (&two, -1.0)] {
            assert!(b.value(&[7.0, at], &[0.0]).abs() < 1e-15, "{}", b.name());
        }
        // Inside, every form is negative; the noise adds.
        for b in [&hi, &lo, &two] {
            assert!(b.value(&[0.0, 0.5], &[0.0]) < 0.0);
            assert_eq!(
                b.value(&[0.0, 0.5], &[0.25]),
                b.value(&[0.0, 0.5], &[0.0]) + 0.25
            );
        }
        assert_eq!(two.min_state_dim(), 2);
        assert!(StateBound::new("bad", 0, Some(f64::NAN), None).is_err());
        assert!(StateBound::new("bad", 0, Some(1.0), Some(0.0)).is_err());
    }
}
