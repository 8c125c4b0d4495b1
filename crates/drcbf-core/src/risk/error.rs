//! Errors of the risk layer ([`RiskError`]).

use thiserror::Error;

use crate::diffopt::DiffOptError;

/// Errors of the risk layer; each names the bad value.
#[derive(Debug, Clone, Error, PartialEq)]
pub enum RiskError {
    /// A scalar parameter outside its range.
    #[error("invalid parameter `{name}` = {}: {reason}", short_number(*value))]
    InvalidParameter {
        /// Parameter name (`alpha`, `epsilon`, `lambda`, `radius_scale`, `weights`).
        name: &'static str,
        /// Its value (for `weights`, their sum).
        value: f64,
        /// The valid range.
        reason: &'static str,
    },
    /// No samples.
    #[error("no samples (N = 0)")]
    Empty,
    /// Two arrays of different lengths.
    #[error("`{name}` has {got} entries, expected {expected}")]
    LengthMismatch {
        /// Which array.
        name: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// NaN or ±∞ in the data.
    #[error("non-finite `{name}` at index {index}: {value}")]
    NonFinite {
        /// Which array or parameter.
        name: &'static str,
        /// Index into it (0 for a scalar).
        index: usize,
        /// The value.
        value: f64,
    },
    /// A value so large that sums of it overflow.
    #[error("`{name}` at index {index} = {value:e} exceeds 1e150 in magnitude")]
    TooLarge {
        /// Which array.
        name: &'static str,
        /// Index into it.
        index: usize,
        /// The value.
        value: f64,
    },
    /// `lo > hi`.
    #[error("support inverted: lo = {lo} > hi = {hi}")]
    SupportInverted {
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
    /// A noise sample outside `[lo, hi]`.
    #[error("noise sample {index} = {value} outside the support [{lo}, {hi}]")]
    OutsideSupport {
        /// Index of the sample.
        index: usize,
        /// Its value.
        value: f64,
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
    /// A negative weight.
    #[error("weight {index} = {value} is negative")]
    NegativeWeight {
        /// Index of the weight.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// A support-aware measure was given no noise samples.
    #[error("measure {measure} needs the noise samples w_m (RiskInput::with_noise)")]
    MissingNoise {
        /// The measure.
        measure: &'static str,
    },
    /// Clarabel did not solve the program.
    #[error("Clarabel status {status} after {iterations} iterations")]
    Solver {
        /// Clarabel's status.
        status: clarabel::solver::SolverStatus,
        /// Iterations taken.
        iterations: u32,
    },
    /// Clarabel reported success but its value is off the closed form of the same
    /// measure by more than [`PROGRAM_TOLERANCE`](super::PROGRAM_TOLERANCE) of the
    /// data's magnitude (its tolerances are partly absolute: a radius of 1e12 next
    /// to data of order 1 came back "Solved" with a value 400 times too large).
    #[error("the program's {what} {program:e} (Clarabel {status} after {iterations} iterations) is off the closed form's {closed_form:e} by more than {tolerance:e}: the program is inaccurate here, use the closed form")]
    Inaccurate {
        /// What disagrees: `value` or `VaR`.
        what: &'static str,
        /// The program's value.
        program: f64,
        /// The closed form's value.
        closed_form: f64,
        /// The allowed difference.
        tolerance: f64,
        /// Clarabel's status.
        status: clarabel::solver::SolverStatus,
        /// Iterations taken.
        iterations: u32,
    },
    /// An order-statistic measure given fewer samples than its promise needs.
    #[error("measure {measure} needs at least {needed} samples at these parameters, got N = {got}: no order statistic of {got} samples promises it")]
    TooFewSamples {
        /// The measure.
        measure: &'static str,
        /// Samples given.
        got: usize,
        /// The least N that works.
        needed: usize,
    },
    /// A measure without a convex program asked for on the program path.
    #[error("measure {measure} has no convex program (use the closed form)")]
    NoProgram {
        /// The measure.
        measure: &'static str,
    },
    /// Probability weights given to a measure defined for uniform samples only.
    #[error("measure {measure} is defined for equally weighted samples: give no weights")]
    UniformOnly {
        /// The measure.
        measure: &'static str,
    },
    /// The conic program could not be set up (a bug, reported rather than hidden).
    #[error("conic program setup failed: {0}")]
    Program(String),
}

/// A number for a message: as written for ordinary magnitudes, in e-notation past
/// 1e16 (`1e151`, not 152 digits).
fn short_number(v: f64) -> String {
    if v.is_finite() && v.abs() >= 1e16 {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

impl From<DiffOptError> for RiskError {
    fn from(e: DiffOptError) -> Self {
        match e {
            DiffOptError::Solver { status, iterations } => RiskError::Solver { status, iterations },
            other => RiskError::Program(other.to_string()),
        }
    }
}
