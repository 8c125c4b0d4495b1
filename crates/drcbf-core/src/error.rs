//! The parameter error of the noise laws and barriers: a leaf, so that every
//! module can return it without importing the modules above it.

use thiserror::Error;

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
