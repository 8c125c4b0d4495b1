//! Scenarios as TOML: what runs, in which world, with which filter.
//!
//! The built-ins `dubins` and `quadcopter` reproduce the paper (Sec. IV.A and
//! IV.B); `quadcopter-path` (the quadcopter with a path-following nominal) and
//! `diffdrive` (a wheeled robot) go beyond it. All are embedded in the binary. A
//! user file is read with
//! [`Scenario::from_toml_str`]; `--set key=value` overrides any dotted key
//! ([`apply_override`]) before validation. Unknown keys are errors.
//!
//! The module's files: `builtins` (the embedded tables), `error`, `spec` (the
//! serde structs), `keys` (the declaration of every key: type, unit, rule, default,
//! meaning), `schema` (the key table generated from them),
//! `mismatch`, `load` (parsing and overrides), `validate` (by the declared rules),
//! `derived` (quantities computed from a scenario) and `filter_config` (the
//! [`FilterConfig`](crate::filter::FilterConfig) it declares).

mod builtins;
mod derived;
mod error;
mod filter_config;
pub mod keys;
mod load;
mod mismatch;
mod spec;
mod validate;

#[cfg(test)]
mod tests;

pub use builtins::{BUILTINS, BUILTIN_MODELS};
pub use error::ScenarioError;
pub use filter_config::FilterConfigError;
pub use load::apply_override;
pub mod schema;
// The measure's name lives beside the measure it builds; scenario files spell it.
pub use crate::risk::{MeasureName, DEFAULT_DELTA};
pub use mismatch::Mismatch;
pub use spec::{
    Epsilon, FilterSpec, GoalSpec, Gust, Limits, MjcfNominal, MjcfPointKind, MjcfSpec, QpObjective,
    QpSpec, Realise, Scenario, WorldSpec, DEFAULT_MAX_SAMPLES, DEFAULT_MAX_STEPS,
};

pub use crate::dynamics::Robot;
