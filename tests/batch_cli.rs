//! `drcbf batch` end to end: shards as separate processes, merge, resume after a
//! crash, and independence of `--jobs`.
#![cfg(feature = "mujoco")]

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
