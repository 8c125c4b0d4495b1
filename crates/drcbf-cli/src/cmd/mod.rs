//! The commands, one module each, and what several of them share: the scenario
//! named on the command line.

pub(crate) mod batch;
pub(crate) mod calibrate;
pub(crate) mod falsify;
pub(crate) mod report;
pub(crate) mod risk;
pub(crate) mod run;
mod samples;
pub(crate) mod scenarios;

use std::path::Path;

use anyhow::Result;

use drcbf_core::scenario::Scenario;

/// The scenario of a built-in name or of a `--config` file (exactly one of them),
/// with `overrides` (`--set KEY=VALUE`) applied.
fn load_scenario(
    scenario: Option<&str>,
    config: Option<&Path>,
    overrides: &[String],
) -> Result<Scenario> {
    Ok(drcbf_lab::front::load_scenario(
        scenario, config, overrides,
    )?)
}
