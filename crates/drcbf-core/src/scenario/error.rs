//! Errors reading, overriding and validating a scenario.

use thiserror::Error;

/// Errors reading a scenario.
#[derive(Debug, Error)]
pub enum ScenarioError {
    /// Not a built-in and not a file.
    #[error(
        "unknown scenario `{0}` (built-ins: dubins, quadcopter, quadcopter-path, diffdrive; or give --config FILE)"
    )]
    Unknown(String),
    /// The TOML does not parse or does not match the schema (message carries the line).
    #[error("{source_name}: {message}")]
    Toml {
        /// File or built-in name.
        source_name: String,
        /// The parser's message, with line and column.
        message: String,
    },
    /// An override is not `key=value` or names no key.
    #[error("bad --set `{0}`: {1}")]
    Override(String, String),
    /// A value outside its range.
    #[error("scenario `{scenario}`: `{key}` = {value}: {reason}")]
    Invalid {
        /// Scenario name.
        scenario: String,
        /// Dotted key.
        key: String,
        /// Value.
        value: String,
        /// Why.
        reason: String,
    },
    /// A file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// Path.
        path: String,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
}
