//! `drcbf batch` end to end: shards as separate processes, merge, resume after a
//! crash, and independence of `--jobs`.
#![cfg(all(feature = "mujoco", feature = "cli"))]

use std::path::{Path, PathBuf};
use std::process::Command;

use drcbf::batch::{read_records, EpisodeRecord};

const BATCH: &str = r#"
name = "cli-test"
scenarios = ["dubins"]
filters = ["cbf", "dr-cbf"]
measures = ["worst", "wasserstein-ball"]
epsilons = [0.01]
shifts = [{ kind = "none" }, { kind = "mean", delta = 0.05 }]
seeds = 2
set = ["duration_secs=1.0", "filter.support=[-0.5, 0.5]"]
"#;

fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("batch-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    std::fs::write(d.join("batch.toml"), BATCH).unwrap();
    d
}

fn drcbf(dir: &Path, args: &[&str]) -> std::process::Output {
    let out = Command::new(env!("CARGO_BIN_EXE_drcbf"))
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "drcbf {args:?}: {}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// The records minus their machine-dependent timing, sorted by key.
fn canonical(path: &Path) -> Vec<serde_json::Value> {
    let mut recs: Vec<EpisodeRecord> = read_records(path).unwrap();
    recs.sort_by(|a, b| a.key.cmp(&b.key));
    recs.iter()
        .map(|r| {
            let mut v = serde_json::to_value(r).unwrap();
            v.as_object_mut().unwrap().remove("timing");
            v
        })
        .collect()
}

#[test]
fn three_shards_merge_to_the_single_process_run_and_jobs_do_not_matter() {
    let d = scratch("shards");
    drcbf(
        &d,
        &[
            "batch",
            "batch.toml",
            "--jobs",
            "1",
            "--out",
            "single.jsonl",
            "--no-report",
        ],
    );
    let single = canonical(&d.join("single.jsonl"));
    // cbf: 2 shifts × 2 seeds; dr-cbf: 2 measures × 2 shifts × 2 seeds.
    assert_eq!(single.len(), 12);
    // Three shards as three processes, then merge.
    let mut children = Vec::new();
    for k in 1..=3 {
        children.push(
            Command::new(env!("CARGO_BIN_EXE_drcbf"))
                .args([
                    "batch",
                    "batch.toml",
                    "--jobs",
                    "1",
                    "--shard",
                    &format!("{k}/3"),
                    "--out",
                    &format!("s{k}.jsonl"),
                ])
                .current_dir(&d)
                .output(),
        );
    }
    for c in children {
        assert!(c.unwrap().status.success());
    }
    drcbf(
        &d,
        &[
            "batch",
            "merge",
            "--out",
            "merged.jsonl",
            "s1.jsonl",
            "s2.jsonl",
            "s3.jsonl",
        ],
    );
    assert_eq!(canonical(&d.join("merged.jsonl")), single);
    // Two workers give the same episodes.
    drcbf(
        &d,
        &[
            "batch",
            "batch.toml",
            "--jobs",
            "2",
            "--out",
            "two.jsonl",
            "--no-report",
        ],
    );
    assert_eq!(canonical(&d.join("two.jsonl")), single);
}

#[test]
fn a_killed_batch_resumes_where_it_stopped() {
    let d = scratch("resume");
    drcbf(
        &d,
        &[
            "batch",
            "batch.toml",
            "--jobs",
            "2",
            "--out",
            "r.jsonl",
            "--no-report",
        ],
    );
    let full = canonical(&d.join("r.jsonl"));
    // Simulate a kill: keep 5 finished lines and half of the sixth.
    let text = std::fs::read_to_string(d.join("r.jsonl")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let mut torn = lines[..5].join("\n");
    torn.push('\n');
    torn.push_str(&lines[5][..lines[5].len() / 2]);
    std::fs::write(d.join("r.jsonl"), torn).unwrap();
    let out = drcbf(
        &d,
        &["batch", "batch.toml", "--jobs", "2", "--out", "r.jsonl"],
    );
    let msg = String::from_utf8_lossy(&out.stdout);
    assert!(msg.contains("ran 7 episodes, skipped 5"), "{msg}");
    assert_eq!(canonical(&d.join("r.jsonl")), full);
    // The report ran at the end: tables and plots exist.
    for f in [
        "report.md",
        "report.json",
        "latency.png",
        "latency.svg",
        "trajectories-dubins.png",
    ] {
        assert!(d.join("report").join(f).exists(), "missing report/{f}");
    }
    // Nothing left to do on a third run.
    let out = drcbf(
        &d,
        &["batch", "batch.toml", "--out", "r.jsonl", "--no-report"],
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("ran 0 episodes, skipped 12"));
}

#[test]
fn bad_batch_file_exits_2_with_one_line_naming_the_key() {
    let d = scratch("bad");
    std::fs::write(
        d.join("bad.toml"),
        "name = 'x'\nscenarios = ['dubins']\nfilters = ['cbf']\nseeds = 1\nsedes = 3\n",
    )
    .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_drcbf"))
        .args(["batch", "bad.toml"])
        .current_dir(&d)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("sedes"), "{err}");
}

// ---- Reliability: outputs, records, identity, locks, limits. ----

/// Two one-second-of-physics-or-less episodes: cheap enough for every check below.
const TINY: &str = r#"
name = "tiny"
scenarios = ["dubins"]
filters = ["cbf"]
seeds = 2
set = ["duration_secs=0.3"]
"#;

fn tiny_dir(name: &str, batch: &str) -> PathBuf {
    let d = scratch(name);
    std::fs::write(d.join("tiny.toml"), batch).unwrap();
    d
}

/// Runs drcbf without asserting success.
fn drcbf_any(dir: &Path, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_drcbf"))
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap()
}

fn stdout(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Exit 2 with one line on stderr containing every `needle`.
fn assert_refused(o: &std::process::Output, needles: &[&str]) {
    let err = stderr(o);
    assert_eq!(
        o.status.code(),
        Some(2),
        "stdout {}\nstderr {err}",
        stdout(o)
    );
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    for n in needles {
        assert!(err.contains(n), "`{n}` not in: {err}");
    }
}

fn partials(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("partial"))
        .collect()
}

fn lines(p: &Path) -> usize {
    std::fs::read_to_string(p).unwrap().lines().count()
}

#[test]
fn merge_writes_through_links_and_refuses_missing_foreign_empty_or_corrupt_shards() {
    let d = tiny_dir("merge-checks", TINY);
    for k in 1..=2 {
        let s = format!("{k}/2");
        let o = format!("s{k}.jsonl");
        drcbf(
            &d,
            &[
                "batch",
                "tiny.toml",
                "--jobs",
                "1",
                "--shard",
                &s,
                "--out",
                &o,
            ],
        );
    }
    // The same batch name with other overrides: a different batch.
    std::fs::write(d.join("other.toml"), TINY.replace("0.3", "0.4")).unwrap();
    drcbf(
        &d,
        &[
            "batch",
            "other.toml",
            "--jobs",
            "1",
            "--shard",
            "2/2",
            "--out",
            "s2b.jsonl",
        ],
    );
    // A link is written through, not replaced.
    std::fs::write(d.join("real.jsonl"), "old\n").unwrap();
    std::os::unix::fs::symlink("real.jsonl", d.join("out.jsonl")).unwrap();
    let o = drcbf(
        &d,
        &[
            "batch",
            "merge",
            "--out",
            "out.jsonl",
            "s1.jsonl",
            "s2.jsonl",
        ],
    );
    assert!(stdout(&o).contains("merged 2 episodes"), "{}", stdout(&o));
    let meta = std::fs::symlink_metadata(d.join("out.jsonl")).unwrap();
    assert!(meta.file_type().is_symlink(), "the link was replaced");
    assert_eq!(read_records(&d.join("real.jsonl")).unwrap().len(), 2);
    // A missing shard, a shard of another batch, an empty shard, a corrupt line.
    let o = drcbf_any(
        &d,
        &[
            "batch",
            "merge",
            "--out",
            "m.jsonl",
            "s1.jsonl",
            "gone.jsonl",
        ],
    );
    assert_refused(&o, &["gone.jsonl"]);
    let o = drcbf_any(
        &d,
        &[
            "batch",
            "merge",
            "--out",
            "m.jsonl",
            "s1.jsonl",
            "s2b.jsonl",
        ],
    );
    assert_refused(&o, &["s2b.jsonl"]);
    std::fs::write(d.join("empty.jsonl"), "").unwrap();
    let o = drcbf_any(
        &d,
        &[
            "batch",
            "merge",
            "--out",
            "m.jsonl",
            "s1.jsonl",
            "empty.jsonl",
        ],
    );
    assert_refused(&o, &["empty.jsonl"]);
    let s1 = std::fs::read_to_string(d.join("s1.jsonl")).unwrap();
    let s2 = std::fs::read_to_string(d.join("s2.jsonl")).unwrap();
    std::fs::write(d.join("corrupt.jsonl"), format!("{s1}garbage\n{s2}")).unwrap();
    let o = drcbf_any(&d, &["batch", "merge", "--out", "m.jsonl", "corrupt.jsonl"]);
    assert_refused(&o, &["corrupt.jsonl", "line 2"]);
    assert!(!d.join("m.jsonl").exists());
    // Duplicates are dropped and said so.
    let o = drcbf(
        &d,
        &[
            "batch", "merge", "--out", "m.jsonl", "s1.jsonl", "s1.jsonl", "s2.jsonl",
        ],
    );
    assert!(stdout(&o).contains("1 duplicate"), "{}", stdout(&o));
    assert_eq!(lines(&d.join("m.jsonl")), 2);
    assert!(partials(&d).is_empty(), "{:?}", partials(&d));
    // A shard left out is named (before, "merged 1 episodes" and exit 0) …
    std::fs::remove_file(d.join("m.jsonl")).unwrap();
    let o = drcbf_any(&d, &["batch", "merge", "--out", "m.jsonl", "s1.jsonl"]);
    assert_refused(&o, &["shard 2/2", "--allow-missing"]);
    assert!(!d.join("m.jsonl").exists());
    // … and merged without only when asked, with a warning; the incomplete
    // result keeps its shard tags, so adding the missing shard later completes it.
    let o = drcbf(
        &d,
        &[
            "batch",
            "merge",
            "--allow-missing",
            "--out",
            "m.jsonl",
            "s1.jsonl",
        ],
    );
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("without shard 2/2"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    drcbf(
        &d,
        &[
            "batch",
            "merge",
            "--out",
            "all.jsonl",
            "m.jsonl",
            "s2.jsonl",
        ],
    );
    assert!(read_records(&d.join("all.jsonl"))
        .unwrap()
        .iter()
        .all(|r| r.shard.is_none()));
    // More shards than jobs: some shard would be empty, indistinguishable from a
    // lost one.
    let o = drcbf_any(
        &d,
        &["batch", "tiny.toml", "--shard", "1/3", "--out", "x.jsonl"],
    );
    assert_refused(&o, &["1/3", "2 jobs"]);
}

#[test]
fn report_files_are_replaced_atomically_and_special_files_refused() {
    use std::os::unix::fs::MetadataExt;
    let d = tiny_dir("report-atomic", TINY);
    drcbf(
        &d,
        &["batch", "tiny.toml", "--jobs", "1", "--out", "r.jsonl"],
    );
    let rep = d.join("report");
    // Hard links see an in-place write; an atomic replacement leaves them alone.
    for f in ["report.md", "report.json", "latency.png", "latency.svg"] {
        std::fs::hard_link(rep.join(f), d.join(format!("keep-{f}"))).unwrap();
    }
    drcbf(&d, &["report", "r.jsonl"]);
    for f in ["report.md", "report.json", "latency.png", "latency.svg"] {
        let new = std::fs::metadata(rep.join(f)).unwrap().ino();
        let old = std::fs::metadata(d.join(format!("keep-{f}")))
            .unwrap()
            .ino();
        assert_ne!(new, old, "{f} was rewritten in place");
    }
    // A plot whose path is a link to a device is refused, not written into it.
    std::fs::remove_file(rep.join("latency.svg")).unwrap();
    std::os::unix::fs::symlink("/dev/null", rep.join("latency.svg")).unwrap();
    let o = drcbf_any(&d, &["report", "r.jsonl"]);
    assert_refused(&o, &["latency.svg", "character device"]);
    assert!(partials(&rep).is_empty(), "{:?}", partials(&rep));
}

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
    let plot = "trajectories-s.toml.svg";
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
