//! Runs, reports and resumes of whole batches: undefined metrics, edited inputs,
//! locks, bad cells, failed episodes, unreadable lines, the mismatch axis, the
//! report's scene, seeds and plots.

use super::*;

#[test]
fn episodes_with_undefined_metrics_count_as_done() {
    // No obstacles: the minimum clearance is undefined (NaN).
    let d = tiny_dir(
        "no-obstacles",
        &TINY.replace(
            "\"duration_secs=0.3\"",
            "\"duration_secs=0.3\", \"obstacles=[]\"",
        ),
    );
    drcbf(
        &d,
        &["batch", "tiny.toml", "--out", "r.jsonl", "--no-report"],
    );
    assert_eq!(read_records(&d.join("r.jsonl")).unwrap().len(), 2);
    let o = drcbf(
        &d,
        &["batch", "tiny.toml", "--out", "r.jsonl", "--no-report"],
    );
    assert!(stdout(&o).contains("ran 0 episodes"), "{}", stdout(&o));
    assert_eq!(lines(&d.join("r.jsonl")), 2);
    drcbf(&d, &["report", "r.jsonl"]);
}

#[test]
fn an_edited_batch_or_scenario_file_reruns_instead_of_reusing() {
    let d = scratch("edited");
    let dubins = drcbf(&d, &["scenarios", "dubins"]).stdout;
    std::fs::write(d.join("s.toml"), &dubins).unwrap();
    let batch = TINY.replace("[\"dubins\"]", "[\"s.toml\"]");
    std::fs::write(d.join("tiny.toml"), &batch).unwrap();
    drcbf(
        &d,
        &["batch", "tiny.toml", "--out", "r.jsonl", "--no-report"],
    );
    // Edited overrides.
    std::fs::write(d.join("tiny.toml"), batch.replace("0.3", "0.4")).unwrap();
    let o = drcbf(
        &d,
        &["batch", "tiny.toml", "--out", "r.jsonl", "--no-report"],
    );
    let msg = stdout(&o);
    assert!(msg.contains("ran 2 episodes"), "{msg}");
    assert!(msg.contains("2 from a different job definition"), "{msg}");
    // Edited scenario file content (same name, same overrides).
    let text = String::from_utf8(dubins).unwrap();
    let edited = text.replacen("control_dt_secs = 0.01", "control_dt_secs = 0.02", 1);
    assert_ne!(edited, text, "the edit must change the file");
    std::fs::write(d.join("s.toml"), &edited).unwrap();
    let o = drcbf(
        &d,
        &["batch", "tiny.toml", "--out", "r.jsonl", "--no-report"],
    );
    assert!(stdout(&o).contains("ran 2 episodes"), "{}", stdout(&o));
    // An edited MJCF file that the scenario names.
    let xml = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/unicycle.xml");
    std::fs::copy(xml, d.join("m.xml")).unwrap();
    let with_file = edited.replacen("\"builtin:unicycle\"", "\"m.xml\"", 1);
    assert_ne!(with_file, edited, "the scenario must name the model file");
    std::fs::write(d.join("s.toml"), with_file).unwrap();
    drcbf(
        &d,
        &["batch", "tiny.toml", "--out", "r.jsonl", "--no-report"],
    );
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .open(d.join("m.xml"))
        .unwrap();
    std::io::Write::write_all(&mut f, b"<!-- edited -->\n").unwrap();
    let o = drcbf(
        &d,
        &["batch", "tiny.toml", "--out", "r.jsonl", "--no-report"],
    );
    assert!(stdout(&o).contains("ran 2 episodes"), "{}", stdout(&o));
    // The report counts each episode once: the latest record of each key.
    drcbf(&d, &["report", "r.jsonl"]);
    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("report/report.json")).unwrap())
            .unwrap();
    let episodes: u64 = rep
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["episodes"].as_u64().unwrap())
        .sum();
    assert_eq!(episodes, 2);
}

#[test]
fn a_locked_output_is_refused() {
    let d = tiny_dir("locked", TINY);
    let f = std::fs::File::create(d.join("r.jsonl")).unwrap();
    f.lock().unwrap();
    let o = drcbf_any(
        &d,
        &["batch", "tiny.toml", "--out", "r.jsonl", "--no-report"],
    );
    assert_refused(&o, &["r.jsonl", "locked"]);
    assert_eq!(lines(&d.join("r.jsonl")), 0);
    // Merging onto an output a batch is writing is refused too.
    drcbf(
        &d,
        &["batch", "tiny.toml", "--out", "s.jsonl", "--no-report"],
    );
    let o = drcbf_any(&d, &["batch", "merge", "--out", "r.jsonl", "s.jsonl"]);
    assert_refused(&o, &["r.jsonl", "locked"]);
    drop(f);
}

#[test]
fn a_bad_cell_fails_at_planning_naming_it() {
    let d = tiny_dir(
        "bad-cell",
        &TINY.replace(
            "[\"cbf\"]",
            "[\"cbf\", \"cvar-cbc\"]\nmeasures = [\"worst\"]",
        ),
    );
    let o = drcbf_any(
        &d,
        &["batch", "tiny.toml", "--out", "r.jsonl", "--no-report"],
    );
    assert_refused(&o, &["cvar-cbc|worst"]);
    assert!(!d.join("r.jsonl").exists());
}

#[test]
fn out_equal_to_the_batch_file_or_a_device_is_refused() {
    let d = tiny_dir("out-checks", TINY);
    let o = drcbf_any(
        &d,
        &["batch", "tiny.toml", "--out", "tiny.toml", "--no-report"],
    );
    assert_refused(&o, &["tiny.toml"]);
    assert_eq!(std::fs::read_to_string(d.join("tiny.toml")).unwrap(), TINY);
    let o = drcbf_any(
        &d,
        &["batch", "tiny.toml", "--out", "/dev/null", "--no-report"],
    );
    assert_refused(&o, &["/dev/null", "character device"]);
}

#[test]
fn failed_episodes_are_counted_in_the_final_line() {
    // A gust no integrator survives: every episode fails at run time.
    let d = tiny_dir(
        "failed",
        &TINY.replace(
            "\"duration_secs=0.3\"",
            "\"duration_secs=0.3\", \"gusts=[{start_secs=0.0, duration_secs=1.0, force=[1e300, 0.0], torque=0.0}]\"",
        ),
    );
    let o = drcbf(
        &d,
        &["batch", "tiny.toml", "--out", "r.jsonl", "--no-report"],
    );
    assert!(
        stdout(&o).contains("ran 2 episodes (2 failed)"),
        "{}",
        stdout(&o)
    );
    // Failed records read back and count as done.
    let recs = read_records(&d.join("r.jsonl")).unwrap();
    assert_eq!(recs.len(), 2);
    assert!(recs
        .iter()
        .all(|r| r.metrics.outcome == drcbf::outcome::Outcome::Failed));
    let o = drcbf(
        &d,
        &["batch", "tiny.toml", "--out", "r.jsonl", "--no-report"],
    );
    assert!(stdout(&o).contains("ran 0 episodes"), "{}", stdout(&o));
}

#[test]
fn unreadable_lines_are_named_by_report_and_resume() {
    let d = tiny_dir("unreadable", TINY);
    drcbf(
        &d,
        &["batch", "tiny.toml", "--out", "r.jsonl", "--no-report"],
    );
    let text = std::fs::read_to_string(d.join("r.jsonl")).unwrap();
    let (first, rest) = text.split_once('\n').unwrap();
    std::fs::write(d.join("r.jsonl"), format!("{first}\nnot a record\n{rest}")).unwrap();
    let o = drcbf_any(&d, &["report", "r.jsonl"]);
    assert_refused(&o, &["r.jsonl", "line 2"]);
    // A resume warns, naming the line, and runs nothing twice.
    let o = drcbf(
        &d,
        &["batch", "tiny.toml", "--out", "r.jsonl", "--no-report"],
    );
    assert!(stdout(&o).contains("ran 0 episodes"), "{}", stdout(&o));
    assert!(stderr(&o).contains("line 2"), "{}", stderr(&o));
}

/// The `mismatches` axis: two levels of one cell run as two cells whose records carry
/// their level (key, job and the level's effect on the episode), the default level
/// keeps the key of a batch without the axis, the report gets a mismatch column, a
/// resume skips both, and a repeated level is refused.
#[test]
fn a_mismatch_axis_runs_each_level_and_resumes() {
    let d = scratch("mismatch-axis");
    let batch = r#"
name = "mismatch-axis"
scenarios = ["dubins"]
filters = ["cbf"]
mismatches = [{}, { control_delay_steps = 3 }, { mass_scale = 4.0 }]
seeds = 1
set = ["duration_secs=0.5"]
"#;
    std::fs::write(d.join("m.toml"), batch).unwrap();
    let o = drcbf(&d, &["batch", "m.toml", "--out", "m.jsonl"]);
    assert!(stdout(&o).contains("ran 3 episodes"), "{}", stdout(&o));
    let recs = read_records(&d.join("m.jsonl")).unwrap();
    assert_eq!(recs.len(), 3);
    let none = recs.iter().find(|r| r.job.mismatch.is_none()).unwrap();
    let late = recs
        .iter()
        .find(|r| r.job.mismatch.control_delay_steps == 3)
        .unwrap();
    let heavy = recs
        .iter()
        .find(|r| r.job.mismatch.mass_scale == 4.0)
        .unwrap();
    assert!(
        heavy.key.contains("|mismatch=mass_scale=4.0|"),
        "{}",
        heavy.key
    );
    assert_eq!(late.job.mismatch.control_delay_steps, 3);
    assert!(!none.key.contains("mismatch"), "{}", none.key);
    assert!(
        late.key.contains("|mismatch=control_delay_steps=3|"),
        "{}",
        late.key
    );
    assert_ne!(none.identity.job, late.identity.job);
    // The delay (a change of the loop) and the mass (an edit of the MuJoCo model,
    // loaded per level) each change the physics, so the trajectories differ.
    let fp = |r: &EpisodeRecord| r.metrics.trajectory_fingerprint;
    assert_ne!(fp(none), fp(late));
    assert_ne!(fp(none), fp(heavy));
    let table = std::fs::read_to_string(d.join("report").join("report.md")).unwrap();
    assert!(table.contains("| mismatch |") && table.contains("control_delay_steps=3"));
    let o = drcbf(&d, &["batch", "m.toml", "--out", "m.jsonl", "--no-report"]);
    assert!(
        stdout(&o).contains("ran 0 episodes, skipped 3"),
        "{}",
        stdout(&o)
    );
    std::fs::write(
        d.join("dup.toml"),
        batch.replace("{}, { control", "{ control_delay_steps = 3 }, { control"),
    )
    .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_drcbf"))
        .args(["batch", "dup.toml", "--out", "dup.jsonl"])
        .current_dir(&d)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("`mismatches` lists"));
}

#[test]
fn a_report_draws_the_scene_the_records_hold_not_todays_files() {
    let d = scratch("scene");
    let dubins = drcbf(&d, &["scenarios", "dubins"]).stdout;
    let xml = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/unicycle.xml");
    std::fs::copy(xml, d.join("m.xml")).unwrap();
    let text = String::from_utf8(dubins)
        .unwrap()
        .replacen("\"builtin:unicycle\"", "\"m.xml\"", 1);
    assert!(
        text.contains("\"m.xml\""),
        "the scenario must name the model file"
    );
    std::fs::write(d.join("s.toml"), &text).unwrap();
    let batch = TINY.replace("[\"dubins\"]", "[\"s.toml\"]");
    std::fs::write(d.join("tiny.toml"), &batch).unwrap();
    drcbf(
        &d,
        &["batch", "tiny.toml", "--out", "r.jsonl", "--no-report"],
    );
    let recs = read_records(&d.join("r.jsonl")).unwrap();
    let scene = recs
        .iter()
        .find_map(|r| r.scene.clone())
        .expect("a record with a trajectory carries its scene");
    assert!(!scene.obstacles.is_empty(), "{scene:?}");
    assert!(scene.robot_radius_m > 0.0, "{scene:?}");
    assert!(scene.goal.is_some(), "{scene:?}");
    drcbf(&d, &["report", "r.jsonl", "--out", "before"]);
    let plot = "trajectories-s.svg";
    let before = std::fs::read(d.join("before").join(plot)).expect("trajectory plot");
    // The scenario moved its obstacles, then scenario and model went away.
    let moved = text.replacen("centre = [1.6, 1.4]", "centre = [5.0, 5.0]", 1);
    assert_ne!(moved, text, "the edit must move an obstacle");
    std::fs::write(d.join("s.toml"), moved).unwrap();
    drcbf(&d, &["report", "r.jsonl", "--out", "edited"]);
    std::fs::remove_file(d.join("s.toml")).unwrap();
    std::fs::remove_file(d.join("m.xml")).unwrap();
    drcbf(&d, &["report", "r.jsonl", "--out", "after"]);
    for dir in ["edited", "after"] {
        let again = std::fs::read(d.join(dir).join(plot)).expect(dir);
        assert!(again == before, "{dir}: the plot changed with the files");
    }
}

#[test]
fn a_batch_starts_at_the_seed_drcbf_run_shows() {
    // Before, batch seeds started at 0 while `drcbf run` (and every built-in) uses
    // seed 1: a batch's first episode was never the one the table showed.
    let d = tiny_dir("seed-convention", TINY);
    drcbf(
        &d,
        &[
            "batch",
            "tiny.toml",
            "--jobs",
            "1",
            "--out",
            "r.jsonl",
            "--no-report",
        ],
    );
    let recs = read_records(&d.join("r.jsonl")).unwrap();
    let first = recs.iter().min_by_key(|r| r.job.seed).unwrap();
    assert_eq!(first.job.seed, 1);
    drcbf(
        &d,
        &[
            "run",
            "dubins",
            "--compare",
            "cbf",
            "--set",
            "duration_secs=0.3",
            "--summary",
            "s.json",
        ],
    );
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("s.json")).unwrap()).unwrap();
    let run = &s["controllers"][0];
    assert_eq!(s["seed"], 1);
    assert_eq!(
        run["min_clearance_m"].as_f64().unwrap(),
        first.metrics.min_clearance_m,
        "the batch's seed-1 episode is drcbf run's"
    );
    assert_eq!(
        run["control_effort"].as_f64().unwrap(),
        first.metrics.control_effort
    );
}

#[test]
fn plots_name_the_batch_and_mark_each_shift_kind_apart() {
    // Before: titles named the scenario only, one line joined every shift kind at
    // increasing W1, the legend left out the measure's ε rule, and cbf (which reads
    // no ε) and `worst` (neither) ran once per ε.
    let d = tiny_dir(
        "plot-kinds",
        r#"
name = "kinds"
scenarios = ["dubins"]
filters = ["cbf", "dr-cbf"]
measures = ["worst"]
epsilons = [0.01, 0.05]
shifts = [{ kind = "none" }, { kind = "mean", delta = 0.05 }, { kind = "scale", factor = 1.5 }]
seeds = 1
set = ["duration_secs=0.5"]
"#,
    );
    let o = drcbf(
        &d,
        &["batch", "tiny.toml", "--jobs", "1", "--out", "r.jsonl"],
    );
    // 2 filters × 3 shifts: `worst` ran once, not once per ε.
    assert!(stdout(&o).contains("ran 6 episodes"), "{}", stdout(&o));
    let svg = std::fs::read_to_string(d.join("report/violation-vs-shift-dubins.svg")).unwrap();
    for needle in [
        "kinds · dubins: largest true violation probability",
        "shift: mean",
        "shift: scale",
        "shift: none",
        "dr-cbf (worst)",
        "nominal samples · N = 100",
    ] {
        assert!(svg.contains(needle), "`{needle}` not in the figure");
    }
    assert!(!svg.contains("ε=0.05"), "`worst` reads no ε");
    let traj = std::fs::read_to_string(d.join("report/trajectories-dubins.svg")).unwrap();
    assert!(
        traj.contains("kinds · dubins · shift none"),
        "no shift in the title"
    );
    assert!(traj.contains("seed 1"), "no seed in the legend");
}

/// A batch of unfiltered episodes only times no filter: its report is written,
/// complete and without a latency figure (it failed with `latency: plot: no
/// latencies` after writing half the report).
#[test]
fn a_batch_of_only_unfiltered_episodes_reports_without_a_latency_figure() {
    let d = scratch("only-none");
    std::fs::write(
        d.join("none.toml"),
        "name = \"only-none\"\nscenarios = [\"dubins\"]\nfilters = [\"none\"]\nseeds = 1\nset = [\"duration_secs=0.3\"]\n",
    )
    .unwrap();
    drcbf(&d, &["batch", "none.toml", "--out", "n.jsonl"]);
    let report = d.join("report");
    assert!(report.join("report.md").is_file() && report.join("report.json").is_file());
    assert!(!report.join("latency.svg").exists());
}
