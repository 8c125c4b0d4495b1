//! Typed errors of the library. Each module has its own error enum naming the bad
//! value; [`Error`](enum@Error) gathers them for callers that handle everything in one place.

use thiserror::Error;

/// Any error of the library.
#[derive(Debug, Error)]
pub enum Error {
    /// A parameter outside its valid range, named with its value.
    #[error("invalid parameter `{name}` = {value}: {reason}")]
    InvalidParameter {
        /// Parameter name as the user spells it.
        name: &'static str,
        /// The offending value, formatted.
        value: String,
        /// What the valid range is.
        reason: &'static str,
    },
}

/// Result alias of the library.
pub type Result<T, E = Error> = std::result::Result<T, E>;
