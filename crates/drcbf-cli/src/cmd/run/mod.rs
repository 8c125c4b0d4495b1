//! `drcbf run`: a scenario in MuJoCo with one or more filters side by side,
//! optionally recorded to Rerun, with its summary, step log and terminal table.

mod observers;
mod table;

use std::path::Path;

use anyhow::{bail, Result};

use drcbf_core::filter::FilterKind;
use drcbf_core::scenario::Scenario;
use drcbf_lab::recording::{self, RunRecorder};
use drcbf_lab::LabError;
use drcbf_record::{BlueprintMessages, RecordSink};
use drcbf_sim::episode::{self, EpisodeSummary, NoObserver, Observer};
use drcbf_sim::SharedModel;

use self::observers::{StepLog, Tee};
use self::table::print_summary;
use crate::args::RunArgs;
use crate::output::{prepare_output, write_atomic};

/// Runs the episodes of the scenario and reports them: the files first, then the
/// table, then the recording closed (kept aside when the run is incomplete).
pub(crate) fn cmd_run(a: RunArgs) -> Result<()> {
    let mut overrides = a.set.clone();
    if let Some(seed) = a.seed {
        overrides.push(format!("seed={seed}"));
    }
    let scn = super::load_scenario(a.scenario.as_deref(), a.config.as_deref(), &overrides)?;
    let kinds = drcbf_lab::front::controllers(&a.compare, &scn)?;
    check_outputs(&a, &scn)?;
    let user_blueprint = user_blueprint(&a)?;
    let shared = episode::load_model(&scn)?;
    if let Some(why) = shared.contact_blind() {
        ewriteln!(
            "warning: {}: MuJoCo's contacts cannot see the robot touch an obstacle ({why}); collisions are counted where mj_geomDistance finds a robot geom inside one",
            shared.source_name()
        );
    }
    let mut recorder = sink(&a)
        .map(|s| recording::open(&scn, &shared, s))
        .transpose()?;
    if let Some(r) = recorder.as_mut() {
        let labels: Vec<String> = kinds.iter().map(|(_, l)| l.clone()).collect();
        r.start(&labels, user_blueprint)?;
        if let Some(url) = r.live_url() {
            ewriteln!("note: streaming the recording to {url}");
        }
    }

    let mut step_log = StepLog::default();
    let (summaries, failure) = run_episodes(
        &scn,
        &kinds,
        &shared,
        &mut recorder,
        &mut step_log,
        a.steps.is_some(),
    );
    // Files first, then the terminal: a closed standard output must not lose them.
    if let Some(p) = &a.steps {
        write_atomic(p, step_log.lines.as_bytes())?;
    }
    if let Some(p) = &a.summary {
        write_summary(p, &scn, &summaries, failure.as_ref())?;
    }
    if !summaries.is_empty() {
        let ran: Vec<FilterKind> = kinds.iter().map(|(k, _)| *k).collect();
        print_summary(&scn, &ran, &summaries)?;
    }
    if let Some(r) = recorder {
        close_recording(r, failure.is_some())?;
    }
    match failure {
        Some(e) => Err(e.into()),
        None => Ok(()),
    }
}

/// The recording the flags ask for: `--save FILE`, `--connect [URL]` or
/// `--spawn` (`None` when none is asked).
fn sink(a: &RunArgs) -> Option<RecordSink> {
    match (a.save.as_deref(), a.connect.as_deref(), a.spawn) {
        (Some(p), _, _) => Some(RecordSink::Save(p.to_path_buf())),
        (None, Some(url), _) => Some(RecordSink::Connect(
            (!url.is_empty()).then(|| url.to_owned()),
        )),
        (None, None, true) => Some(RecordSink::Spawn),
        (None, None, false) => None,
    }
}

/// Checks before any work that the recording goes to one sink and that the
/// output files are distinct, none of them an input (the scenario file, the
/// blueprint, an MJCF), and can be written.
fn check_outputs(a: &RunArgs, scn: &Scenario) -> Result<()> {
    let sinks = [a.save.is_some(), a.connect.is_some(), a.spawn];
    if sinks.iter().filter(|s| **s).count() > 1 {
        bail!("give one of --save, --connect, --spawn: a recording goes to one sink");
    }
    let outputs: Vec<(&str, &Path)> = [
        ("--summary", a.summary.as_deref()),
        ("--save", a.save.as_deref()),
        ("--steps", a.steps.as_deref()),
    ]
    .into_iter()
    .filter_map(|(n, p)| p.map(|p| (n, p)))
    .collect();
    drcbf_core::fsio::check_distinct(&outputs)?;
    let inputs = drcbf_lab::front::input_files(a.config.as_deref(), scn);
    let blueprint = a.blueprint.as_deref().map(|p| ("--blueprint", p));
    drcbf_lab::front::check_not_inputs(
        &outputs,
        inputs
            .iter()
            .map(|(n, p)| (*n, p.as_path()))
            .chain(blueprint),
    )?;
    for (_, p) in &outputs {
        prepare_output(p)?;
    }
    Ok(())
}

/// The `--blueprint` file, if given; refused without a recording to lay out.
fn user_blueprint(a: &RunArgs) -> Result<Option<BlueprintMessages>> {
    let recording = a.save.is_some() || a.connect.is_some() || a.spawn;
    if a.blueprint.is_some() && !recording {
        bail!("--blueprint lays out a recording: add --save FILE.rrd, --connect or --spawn");
    }
    // Read before the episodes, so a bad file fails at the door.
    Ok(a.blueprint
        .as_deref()
        .map(drcbf_record::read_blueprint_file)
        .transpose()?)
}

/// Runs the episodes in turn, each seen by the recorder (if any) and, with
/// `log_steps`, by the step log; and the error that makes the run incomplete.
fn run_episodes(
    scn: &Scenario,
    kinds: &[(FilterKind, String)],
    shared: &SharedModel,
    recorder: &mut Option<RunRecorder>,
    step_log: &mut StepLog,
    log_steps: bool,
) -> (Vec<EpisodeSummary>, Option<LabError>) {
    let obs: &mut dyn Observer = match recorder.as_mut() {
        Some(r) => r,
        None => &mut NoObserver,
    };
    let mut tee = Tee(obs, &mut *step_log);
    let obs: &mut dyn Observer = if log_steps { &mut tee } else { tee.0 };
    drcbf_lab::front::run_episodes(scn, kinds, shared, obs)
}

/// Writes the `--summary` JSON: the scenario, whether the run is complete (and
/// else why not) and the summaries of the episodes that finished.
fn write_summary(
    p: &Path,
    scn: &Scenario,
    summaries: &[EpisodeSummary],
    failure: Option<&LabError>,
) -> Result<()> {
    let j = drcbf_lab::front::summary_json(scn, summaries, failure);
    write_atomic(
        p,
        format!("{}\n", serde_json::to_string_pretty(&j)?).as_bytes(),
    )
}

/// Closes the recording: finished, or abandoned when the run is `incomplete`.
fn close_recording(r: RunRecorder, incomplete: bool) -> Result<()> {
    if incomplete {
        // Not complete: kept under a name that says so, never at --save.
        if let Some(kept) = r.abandon() {
            ewriteln!(
                "note: the recording of the incomplete run is kept as {}",
                kept.display()
            );
        }
    } else {
        r.finish()?;
    }
    Ok(())
}
