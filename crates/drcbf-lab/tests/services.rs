//! The application services as a front end uses them: a batch heard through
//! `Progress` (and resumed), errors on one line, the falsifier's log and result.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use drcbf_core::batch::{read_records, BatchSpec};
use drcbf_lab::falsify::{falsify, Objective, Search};
use drcbf_lab::runner::{run_batch, run_batch_with, Progress, RunOptions};
use drcbf_lab::{chain_text, one_line, LabError};

fn scratch(name: &str) -> std::path::PathBuf {
    drcbf_testkit::scratch!(&format!("lab-{name}"))
}

/// Counts what the runner says.
#[derive(Default)]
struct Heard {
    notes: Mutex<Vec<String>>,
    started: AtomicUsize,
    done: AtomicUsize,
    finished: AtomicUsize,
}

impl Progress for Heard {
    fn note(&self, text: &str) {
        self.notes.lock().unwrap().push(text.to_owned());
    }
    fn start(&self, episodes: usize) {
        self.started.store(episodes, Ordering::SeqCst);
    }
    fn episode_done(&self) {
        self.done.fetch_add(1, Ordering::SeqCst);
    }
    fn finish(&self) {
        self.finished.fetch_add(1, Ordering::SeqCst);
    }
}

const BATCH: &str = r#"
name = "lab-progress"
scenarios = ["dubins"]
filters = ["none", "cbf"]
seeds = 2
set = ["duration_secs=0.3"]
"#;

#[test]
fn a_batch_reports_each_episode_to_its_progress_and_a_resumed_one_runs_none() {
    let d = scratch("progress");
    let spec = BatchSpec::from_toml_str(BATCH, "lab-progress.toml").unwrap();
    let opts = RunOptions {
        jobs: 2,
        shard: None,
        out: d.join("episodes.jsonl"),
        cancel: None,
    };
    let heard = Heard::default();
    let o = run_batch_with(&spec, &opts, &heard).unwrap();
    assert_eq!(o.ran, 4, "2 filters × 2 seeds");
    assert_eq!(heard.started.load(Ordering::SeqCst), 4);
    assert_eq!(heard.done.load(Ordering::SeqCst), 4, "one call per record");
    assert_eq!(heard.finished.load(Ordering::SeqCst), 1);
    assert_eq!(read_records(&opts.out).unwrap().len(), 4);
    // Resumed: every record is there, nothing runs, the progress hears 0.
    let again = Heard::default();
    let o = run_batch_with(&spec, &opts, &again).unwrap();
    assert_eq!((o.ran, o.skipped), (0, 4));
    assert_eq!(again.done.load(Ordering::SeqCst), 0);
    // The silent runner writes the same records (its seeds are the jobs').
    let quiet = RunOptions {
        out: d.join("quiet.jsonl"),
        ..opts.clone()
    };
    run_batch(&spec, &quiet).unwrap();
    let key = |p: &std::path::Path| {
        let mut v: Vec<_> = read_records(p)
            .unwrap()
            .into_iter()
            .map(|r| (r.key, r.metrics.min_clearance_m.to_bits(), r.metrics.steps))
            .collect();
        v.sort();
        v
    };
    assert_eq!(key(&opts.out), key(&quiet.out));
}

#[test]
fn a_skipped_cell_is_a_note_to_the_progress_not_a_line_on_stderr() {
    let d = scratch("notes");
    // cvar-cbc reads α from cvar or the ball only: crossed with the mean, that
    // cell is skipped, with a note.
    let text = r#"
name = "lab-notes"
scenarios = ["quadcopter-path"]
filters = ["cvar-cbc"]
measures = ["cvar", "mean"]
seeds = 1
set = ["duration_secs=0.2"]
"#;
    let spec = BatchSpec::from_toml_str(text, "lab-notes.toml").unwrap();
    let opts = RunOptions {
        jobs: 1,
        shard: None,
        out: d.join("episodes.jsonl"),
        cancel: None,
    };
    let heard = Heard::default();
    run_batch_with(&spec, &opts, &heard).unwrap();
    let notes = heard.notes.lock().unwrap();
    assert!(
        notes.iter().all(|n| n.starts_with("cell ")),
        "notes name their cell: {notes:?}"
    );
    assert_eq!(notes.len(), 1, "the mean's cell, once: {notes:?}");
    assert!(notes[0].contains("cvar-cbc takes its α from cvar or wasserstein-ball only"));
}

#[test]
fn an_error_chain_is_one_line_without_repeating_a_quoted_cause() {
    let e = LabError::Controller {
        label: "dr-cbf".into(),
        source: drcbf_sim::episode::EpisodeError::Interrupted,
    };
    let inner = drcbf_sim::episode::EpisodeError::Interrupted.to_string();
    assert_eq!(one_line(&e), format!("controller dr-cbf: {inner}"));
    assert_eq!(chain_text(&e), format!("controller dr-cbf: {inner}"));
    // A transparent wrapper says its cause once, though both are in the chain.
    let s = drcbf_core::scenario::Scenario::builtin("nope", &[]).unwrap_err();
    let e = LabError::from(s);
    let line = one_line(&e);
    assert_eq!(line.matches("nope").count(), 1, "{line}");
    // Control characters of a quoted input cannot reach the terminal.
    let e = LabError::Unsupported("a\u{1b}[2Jb\nc".into());
    assert_eq!(one_line(&e), "a\\u{1b}[2Jb c");
}

fn search(objective: Objective, budget: usize) -> Search {
    Search {
        scenario: Some("dubins".into()),
        config: None,
        set: vec!["duration_secs=0.5".into()],
        filter: "cbf".into(),
        objective,
        radius: 0.05,
        start_box: 0.1,
        budget,
        rounds: 2,
        seed: 3,
        jobs: 2,
    }
}

#[test]
fn the_falsifier_logs_a_header_and_each_round_and_returns_a_command_that_reproduces_it() {
    let mut lines = Vec::new();
    let worst = falsify(&search(Objective::MinClearance, 4), &mut |l| {
        lines.push(l.to_owned());
        Ok(())
    })
    .unwrap();
    assert_eq!(lines.len(), 3, "header and two rounds: {lines:?}");
    assert!(lines[0].starts_with("falsify dubins · filter cbf · objective min-clearance"));
    assert!(lines[1].starts_with("round 1: worst min clearance = "));
    assert_eq!(worst.evaluated, 4);
    assert_eq!(&worst.command[..4], ["drcbf", "run", "dubins", "--compare"]);
    // The command's overrides rebuild the worst episode exactly.
    let sets: Vec<String> = worst
        .command
        .windows(2)
        .filter(|w| w[0] == "--set")
        .map(|w| w[1].clone())
        .collect();
    let scn = drcbf_core::scenario::Scenario::builtin("dubins", &sets).unwrap();
    let shared = drcbf_sim::episode::load_model(&scn).unwrap();
    let again = drcbf_sim::episode::run_episode(
        &scn,
        drcbf_core::filter::FilterKind::Cbf,
        "cbf",
        &shared,
        &mut drcbf_sim::episode::NoObserver,
    )
    .unwrap();
    assert_eq!(
        again.min_clearance_m.to_bits(),
        worst.summary.min_clearance_m.to_bits()
    );
}

#[test]
fn the_falsifier_refuses_a_budget_too_small_naming_it_before_any_episode() {
    let mut lines = 0;
    let e = falsify(&search(Objective::MaxP, 3), &mut |_| {
        lines += 1;
        Ok(())
    })
    .unwrap_err();
    assert!(
        matches!(
            e,
            LabError::Parameter {
                name: "--budget",
                ..
            }
        ),
        "{e}"
    );
    assert_eq!(
        e.to_string(),
        "--budget = 3 must give each of the 2 rounds at least 2 episodes"
    );
    assert_eq!(lines, 0, "nothing logged");
}

#[test]
fn the_falsifier_bounds_its_work_and_never_wraps_rounds_times_two() {
    // `rounds * 2` wrapped to 0 for a huge --rounds, then indexed an empty round.
    let huge_rounds = Search {
        rounds: usize::MAX / 2 + 1,
        ..search(Objective::MaxP, 4)
    };
    let e = falsify(&huge_rounds, &mut |_| Ok(())).unwrap_err();
    assert!(
        e.to_string()
            .starts_with("--budget = 4 must give each of the"),
        "{e}"
    );
    // A budget past the limit is refused before anything is allocated.
    let e = falsify(&search(Objective::MaxP, usize::MAX), &mut |_| Ok(())).unwrap_err();
    assert_eq!(
        e.to_string(),
        format!(
            "--budget = {} must be at most {} episodes",
            usize::MAX,
            drcbf_lab::falsify::MAX_BUDGET
        )
    );
}

#[test]
fn the_falsifier_runs_exactly_its_budget_when_the_rounds_do_not_divide_it() {
    let mut lines = Vec::new();
    let worst = falsify(&search(Objective::MinClearance, 5), &mut |l| {
        lines.push(l.to_owned());
        Ok(())
    })
    .unwrap();
    assert_eq!(worst.evaluated, 5, "3 + 2, not 2 × 2");
    assert!(
        lines[0].contains("2 rounds × 2–3 (5 in all) episodes"),
        "{}",
        lines[0]
    );
}

#[test]
fn the_falsifier_refuses_to_call_a_failed_episode_the_worst_case() {
    // A plant that diverges at once: every episode fails.
    let failing = Search {
        set: vec![
            "duration_secs=0.5".into(),
            "initial_state=[1e308, 0.0, 0.0]".into(),
        ],
        ..search(Objective::MaxP, 4)
    };
    match falsify(&failing, &mut |_| Ok(())) {
        Err(LabError::AllFailed { episodes, .. }) => assert_eq!(episodes, 4),
        other => panic!("expected every episode to fail, got {other:?}"),
    }
}

#[test]
fn the_falsifiers_command_names_a_scenario_file_by_its_absolute_path() {
    // Tests run in their crate's folder: a path relative to it.
    let relative = "../drcbf-core/scenarios/dubins.toml";
    assert!(std::path::Path::new(relative).is_file());
    let a = Search {
        scenario: None,
        config: Some(relative.into()),
        ..search(Objective::MinClearance, 4)
    };
    let worst = falsify(&a, &mut |_| Ok(())).unwrap();
    let at = worst.command.iter().position(|s| s == "--config").unwrap();
    let shown = std::path::Path::new(&worst.command[at + 1]);
    assert!(shown.is_absolute(), "{shown:?}");
    assert_eq!(
        shown.canonicalize().unwrap(),
        std::path::Path::new(relative).canonicalize().unwrap()
    );
}

/// A batch over a model whose contacts cannot see a collision (dm_control's point
/// mass disables contacts) says so before it runs, naming the scenario: its
/// collision counts come from distances; a model whose contacts can see them says
/// nothing.
#[test]
fn a_batch_notes_a_model_whose_collisions_are_counted_by_distance() {
    let d = scratch("contact-blind");
    let stock = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/stock_mjcf");
    let text = format!(
        r#"
name = "lab-blind"
scenarios = ["{}", "{}"]
filters = ["none"]
seeds = 1
set = ["duration_secs=0.1"]
"#,
        stock.join("dm-control-point-mass.toml").display(),
        stock.join("gymnasium-reacher.toml").display()
    );
    let spec = BatchSpec::from_toml_str(&text, "lab-blind.toml").unwrap();
    let opts = RunOptions {
        jobs: 1,
        shard: None,
        out: d.join("episodes.jsonl"),
        cancel: None,
    };
    let heard = Heard::default();
    run_batch_with(&spec, &opts, &heard).unwrap();
    let notes = heard.notes.lock().unwrap();
    assert_eq!(notes.len(), 1, "{notes:?}");
    assert!(
        notes[0].contains("dm-control-point-mass.toml")
            && notes[0].contains("disables contacts")
            && notes[0].contains("mj_geomDistance"),
        "{notes:?}"
    );
}
