//! The commands, one module each, and what several of them share: the scenario
//! named on the command line.

pub(crate) mod batch;
pub(crate) mod calibrate;
pub(crate) mod report;
pub(crate) mod risk;
pub(crate) mod run;
pub(crate) mod scenarios;

use std::path::Path;

use anyhow::{bail, Result};

use drcbf_core::scenario::Scenario;

/// The scenario of a built-in name or of a `--config` file (exactly one of them),
/// with `overrides` (`--set KEY=VALUE`) applied.
fn load_scenario(
    scenario: Option<&str>,
    config: Option<&Path>,
    overrides: &[String],
) -> Result<Scenario> {
    Ok(match (scenario, config) {
        (Some(_), Some(_)) => bail!("give a built-in scenario name or --config FILE, not both"),
        (Some(name), None) => Scenario::builtin(name, overrides)?,
        (None, Some(path)) => Scenario::from_file(path, overrides)?,
        (None, None) => {
            bail!("name a scenario (dubins, quadcopter, quadcopter-path, diffdrive) or give --config FILE")
        }
    })
}
