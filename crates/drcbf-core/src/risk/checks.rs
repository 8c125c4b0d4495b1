//! Validation of a measure's parameters and its input data ([`validate`]).

use super::{Measure, RiskError, RiskInput, Support};

pub(super) fn check_alpha(alpha: f64) -> Result<(), RiskError> {
    if alpha > 0.0 && alpha < 1.0 {
        Ok(())
    } else {
        Err(RiskError::InvalidParameter {
            name: "alpha",
            value: alpha,
            reason: "must lie in (0, 1)",
        })
    }
}

fn check_nonneg(name: &'static str, v: f64) -> Result<(), RiskError> {
    // Bounded like the data: `ε · K` and `λ · dist` must stay finite.
    if (0.0..=MAX_MAGNITUDE).contains(&v) {
        Ok(())
    } else {
        Err(RiskError::InvalidParameter {
            name,
            value: v,
            reason: "must lie in [0, 1e150]",
        })
    }
}

/// Largest magnitude of data a measure accepts: sums of a few values and support
/// shifts must stay finite (`f64::MAX + 1.9` is `inf`), with room to spare.
pub const MAX_MAGNITUDE: f64 = 1e150;

fn check_finite_slice(name: &'static str, v: &[f64]) -> Result<(), RiskError> {
    // One branch-free pass first (it vectorises; NaN and ±∞ fail `≤` too): the
    // filter calls this on every step's N values, and N reaches 10⁴.
    if all_within(v, MAX_MAGNITUDE) {
        return Ok(());
    }
    if let Some(index) = v.iter().position(|x| !x.is_finite()) {
        return Err(RiskError::NonFinite {
            name,
            index,
            value: v[index],
        });
    }
    match v.iter().position(|x| x.abs() > MAX_MAGNITUDE) {
        Some(index) => Err(RiskError::TooLarge {
            name,
            index,
            value: v[index],
        }),
        None => Ok(()),
    }
}

/// Whether every `|x| ≤ bound` (false for NaN), without early exit.
fn all_within(v: &[f64], bound: f64) -> bool {
    v.iter().fold(true, |ok, x| ok & (x.abs() <= bound))
}

/// Whether every `lo ≤ x ≤ hi` (false for NaN), without early exit.
fn all_in(v: &[f64], lo: f64, hi: f64) -> bool {
    v.iter().fold(true, |ok, &x| ok & (x >= lo) & (x <= hi))
}

pub(crate) fn check_support(s: Support) -> Result<(), RiskError> {
    if !s.lo.is_finite() {
        return Err(RiskError::NonFinite {
            name: "support.lo",
            index: 0,
            value: s.lo,
        });
    }
    if !s.hi.is_finite() {
        return Err(RiskError::NonFinite {
            name: "support.hi",
            index: 0,
            value: s.hi,
        });
    }
    if s.lo > s.hi {
        return Err(RiskError::SupportInverted { lo: s.lo, hi: s.hi });
    }
    check_finite_slice("support", &[s.lo, s.hi])
}

pub(crate) fn check_weights(w: &[f64], n: usize) -> Result<(), RiskError> {
    if w.len() != n {
        return Err(RiskError::LengthMismatch {
            name: "weights",
            expected: n,
            got: w.len(),
        });
    }
    check_finite_slice("weights", w)?;
    if let Some(index) = w.iter().position(|&x| x < 0.0) {
        return Err(RiskError::NegativeWeight {
            index,
            value: w[index],
        });
    }
    let sum: f64 = w.iter().sum();
    if (sum - 1.0).abs() > 1e-9 {
        return Err(RiskError::InvalidParameter {
            name: "weights",
            value: sum,
            reason: "must sum to 1 within 1e-9",
        });
    }
    Ok(())
}

/// Validate a measure and its input; never panics.
pub fn validate(measure: &Measure, input: &RiskInput<'_>) -> Result<(), RiskError> {
    let n = input.values.len();
    if n == 0 {
        return Err(RiskError::Empty);
    }
    if n > u32::MAX as usize {
        return Err(RiskError::LengthMismatch {
            name: "values",
            expected: u32::MAX as usize,
            got: n,
        });
    }
    check_finite_slice("values", input.values)?;
    if let Some(w) = input.weights {
        check_weights(w, n)?;
    }
    check_nonneg("radius_scale", input.radius_scale)?;
    match *measure {
        Measure::Mean | Measure::Worst => {}
        Measure::Cvar { alpha } => check_alpha(alpha)?,
        Measure::PaperCase2 { alpha, lambda, .. }
        | Measure::WassersteinPenalty { alpha, lambda, .. } => {
            check_alpha(alpha)?;
            check_nonneg("lambda", lambda)?;
        }
        Measure::WassersteinBall { alpha, epsilon, .. } => {
            check_alpha(alpha)?;
            check_nonneg("epsilon", epsilon)?;
        }
        Measure::Gaussian { alpha } | Measure::Moment { alpha } | Measure::Conformal { alpha } => {
            check_alpha(alpha)?
        }
        Measure::SampleVar { alpha, delta } => {
            check_alpha(alpha)?;
            if !(delta > 0.0 && delta < 1.0) {
                return Err(RiskError::InvalidParameter {
                    name: "delta",
                    value: delta,
                    reason: "must lie in (0, 1)",
                });
            }
        }
    }
    if let Some(s) = measure.support() {
        check_support(s)?;
        let w = input.noise.ok_or(RiskError::MissingNoise {
            measure: measure.name(),
        })?;
        if w.len() != n {
            return Err(RiskError::LengthMismatch {
                name: "noise",
                expected: n,
                got: w.len(),
            });
        }
        check_finite_slice("noise", w)?;
        if all_in(w, s.lo, s.hi) {
            return Ok(());
        }
        if let Some(index) = w.iter().position(|&x| x < s.lo || x > s.hi) {
            return Err(RiskError::OutsideSupport {
                index,
                value: w[index],
                lo: s.lo,
                hi: s.hi,
            });
        }
    }
    Ok(())
}
