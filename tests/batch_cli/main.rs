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

mod runs;
