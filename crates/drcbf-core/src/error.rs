//! The parameter error of the noise laws and barriers, and the [`Rule`] a numeric
//! setting's range is: a leaf, so that every module can use them without importing
//! the modules above it.

use thiserror::Error;

mod rule;
pub use rule::Rule;

/// A parameter outside its valid range, named with its value.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("invalid parameter `{name}` = {value}: {reason}")]
pub struct ParamError {
    /// Parameter name as the user spells it.
    pub name: &'static str,
    /// The offending value, formatted.
    pub value: String,
    /// What the valid range is.
    pub reason: &'static str,
}
