//! What every front end of drcbf shares (the command line and the Python
//! package): the scenario a user names, the controllers to compare, the episodes
//! run in turn, and the summary document (`drcbf run --summary`).

use std::path::{Path, PathBuf};

use drcbf_core::filter::FilterKind;
use drcbf_core::scenario::Scenario;
use drcbf_sim::episode::{self, EpisodeSummary, Observer};
use drcbf_sim::SharedModel;

use crate::error::{chain_text, LabError};

/// What the functions of this module return.
pub type Result<T, E = LabError> = std::result::Result<T, E>;

/// The scenario of a built-in name or of a file (exactly one of them), with
/// `overrides` (`KEY=VALUE`, TOML values) applied.
pub fn load_scenario(
    scenario: Option<&str>,
    config: Option<&Path>,
    overrides: &[String],
) -> Result<Scenario> {
    Ok(match (scenario, config) {
        (Some(_), Some(_)) => return Err(LabError::BothScenarioSources),
        (Some(name), None) => Scenario::builtin(name, overrides)?,
        (None, Some(path)) => Scenario::from_file(path, overrides)?,
        (None, None) => return Err(LabError::NoScenario),
    })
}

/// The files a run reads besides its built-in data: the scenario file and the
/// MJCF files it names (`model`, `mjcf.controller_model`), with the option or key
/// that names each.
pub fn input_files(config: Option<&Path>, scn: &Scenario) -> Vec<(&'static str, PathBuf)> {
    let mut v = Vec::new();
    if let Some(c) = config {
        v.push(("--config", c.to_path_buf()));
    }
    if !scn.model.starts_with("builtin:") {
        v.push(("the scenario's model", PathBuf::from(&scn.model)));
    }
    if let Some(c) = scn.mjcf.as_ref().and_then(|m| m.controller_model.as_ref()) {
        v.push(("mjcf.controller_model", PathBuf::from(c)));
    }
    v
}

/// Refuses an output that resolves (through links) to one of the inputs: writing
/// it would replace the file being read.
pub fn check_not_inputs<'a>(
    outputs: &[(&str, &Path)],
    inputs: impl IntoIterator<Item = (&'a str, &'a Path)>,
) -> Result<()> {
    for (input, i) in inputs {
        for (output, o) in outputs {
            drcbf_core::fsio::check_distinct(&[(input, i), (output, o)])?;
        }
    }
    Ok(())
}

/// The filters to run with their labels: `compare`'s, else the scenario's own;
/// a filter named twice (also through an alias, `none` and `nominal`) is refused,
/// as a batch refuses it.
pub fn controllers(compare: &[String], scn: &Scenario) -> Result<Vec<(FilterKind, String)>> {
    let kinds = controllers_as_given(compare, scn)?;
    for (i, (k, label)) in kinds.iter().enumerate() {
        if let Some((_, first)) = kinds[..i].iter().find(|(k0, _)| k0 == k) {
            let alias = if first == label {
                String::new()
            } else {
                format!(" (as `{first}` too)")
            };
            return Err(LabError::DuplicateController {
                label: label.clone(),
                alias,
            });
        }
    }
    Ok(kinds)
}

fn controllers_as_given(compare: &[String], scn: &Scenario) -> Result<Vec<(FilterKind, String)>> {
    Ok(if compare.is_empty() {
        vec![(scn.filter.kind, scn.filter.kind.as_str().to_owned())]
    } else {
        compare
            .iter()
            .map(|s| {
                let s = s.trim();
                FilterKind::parse(s)
                    .map(|k| (k, s.to_owned()))
                    .ok_or_else(|| LabError::UnknownController {
                        name: s.to_owned(),
                        known: FilterKind::NAMES,
                    })
            })
            .collect::<Result<_>>()?
    })
}

/// Runs the episodes in turn, each seen by `observer`, and returns the
/// summaries of those that finished with the error that makes the run incomplete.
///
/// Every finished episode is kept even when a later one fails; an episode whose
/// outcome is `failed` (its filter or plant gave up) is a result, kept, but the run
/// is then not complete.
pub fn run_episodes(
    scn: &Scenario,
    kinds: &[(FilterKind, String)],
    shared: &SharedModel,
    observer: &mut dyn Observer,
) -> (Vec<EpisodeSummary>, Option<LabError>) {
    let mut summaries: Vec<EpisodeSummary> = Vec::new();
    let mut failure = None;
    for (kind, label) in kinds {
        match episode::run_episode(scn, *kind, label, shared, &mut *observer) {
            Ok(s) => summaries.push(s),
            Err(e) => {
                failure = Some(LabError::Controller {
                    label: label.clone(),
                    source: e,
                });
                break;
            }
        }
    }
    if failure.is_none() {
        if let Some(f) = summaries
            .iter()
            .find(|s| s.outcome == drcbf_sim::episode::Outcome::Failed)
        {
            failure = Some(LabError::EpisodeFailed {
                controller: f.controller.clone(),
                step: f.steps,
                reason: f.reason.clone(),
            });
        }
    }
    (summaries, failure)
}

/// The summary document: the scenario, whether the run is complete (and else
/// why not) and the summaries of the episodes that finished.
pub fn summary_json(
    scn: &Scenario,
    summaries: &[EpisodeSummary],
    failure: Option<&LabError>,
) -> serde_json::Value {
    let mut j = serde_json::json!({
        "scenario": scn.name,
        "seed": scn.seed,
        "shift_w1": scn.shift_w1(),
        "complete": failure.is_none(),
        "controllers": summaries,
    });
    if let Some(e) = failure {
        j["error"] = serde_json::Value::String(chain_text(e));
    }
    j
}
