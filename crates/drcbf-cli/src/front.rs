//! What every front end of drcbf shares (this command line and the Python
//! package): the scenario a user names, the controllers to compare, the episodes
//! run in turn, and the summary document (`drcbf run --summary`).

use std::path::Path;

use anyhow::{anyhow, bail, Result};

use drcbf_core::filter::FilterKind;
use drcbf_core::scenario::Scenario;
use drcbf_sim::episode::{self, EpisodeSummary, Observer};
use drcbf_sim::SharedModel;

/// The scenario of a built-in name or of a file (exactly one of them), with
/// `overrides` (`KEY=VALUE`, TOML values) applied.
pub fn load_scenario(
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

/// The filters to run with their labels: `compare`'s, else the scenario's own.
pub fn controllers(compare: &[String], scn: &Scenario) -> Result<Vec<(FilterKind, String)>> {
    Ok(if compare.is_empty() {
        vec![(scn.filter.kind, scn.filter.kind.as_str().to_owned())]
    } else {
        compare
            .iter()
            .map(|s| {
                let s = s.trim();
                FilterKind::parse(s)
                    .map(|k| (k, s.to_owned()))
                    .ok_or_else(|| {
                        anyhow!(
                            "unknown controller `{s}` in --compare (one of {})",
                            FilterKind::NAMES
                        )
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
) -> (Vec<EpisodeSummary>, Option<anyhow::Error>) {
    let mut summaries: Vec<EpisodeSummary> = Vec::new();
    let mut failure = None;
    for (kind, label) in kinds {
        match episode::run_episode(scn, *kind, label, shared, &mut *observer) {
            Ok(s) => summaries.push(s),
            Err(e) => {
                failure = Some(anyhow::Error::new(e).context(format!("controller {label}")));
                break;
            }
        }
    }
    if failure.is_none() {
        if let Some(f) = summaries
            .iter()
            .find(|s| s.outcome == drcbf_sim::episode::Outcome::Failed)
        {
            failure = Some(anyhow!(
                "controller {}: the episode failed at step {}: {}",
                f.controller,
                f.steps,
                f.reason
            ));
        }
    }
    (summaries, failure)
}

/// The summary document: the scenario, whether the run is complete (and else
/// why not) and the summaries of the episodes that finished.
pub fn summary_json(
    scn: &Scenario,
    summaries: &[EpisodeSummary],
    failure: Option<&anyhow::Error>,
) -> serde_json::Value {
    let mut j = serde_json::json!({
        "scenario": scn.name,
        "seed": scn.seed,
        "shift_w1": scn.shift_w1(),
        "complete": failure.is_none(),
        "controllers": summaries,
    });
    if let Some(e) = failure {
        j["error"] = serde_json::Value::String(format!("{e:#}"));
    }
    j
}

/// An error's chain of causes on one line, skipping a cause that its parent's
/// message already quotes (how the command line reports every error).
pub fn one_line(e: &anyhow::Error) -> String {
    let mut msg = String::new();
    for cause in e.chain() {
        let c = cause.to_string();
        if msg.contains(&c) {
            continue;
        }
        if !msg.is_empty() {
            msg.push_str(": ");
        }
        msg.push_str(&c);
    }
    msg.replace('\n', " ")
}
