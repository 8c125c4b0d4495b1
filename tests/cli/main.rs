//! The `drcbf` command line: outputs and errors (exit code 2, one line).

#![cfg(feature = "cli")]

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

#[path = "../common/cli.rs"]
mod cli;
#[path = "../common/mod.rs"]
mod common;
use cli::{fails_with, run};

fn scratch(name: &str) -> PathBuf {
    common::scratch(&format!("cli-{name}"))
}

#[test]
fn risk_json_has_the_documented_fields() {
    let d = scratch("risk");
    let samples = "0.1\n-0.2\n# a comment\n0.3\n\n0.05\n";
    let (code, out, err) = run(
        &d,
        &[
            "risk",
            "--measure",
            "cvar",
            "--alpha",
            "0.5",
            "--h",
            "-1",
            "--format",
            "json",
            "--samples",
            "-",
        ],
        Some(samples),
    );
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    for k in [
        "measure",
        "value",
        "var",
        "weights",
        "path",
        "status",
        "solve_time_us",
    ] {
        assert!(v.get(k).is_some(), "missing {k} in {v}");
    }
    // CVaR_0.5 of c = −1 + {0.1, −0.2, 0.3, 0.05}: the mean of the two largest.
    assert!(
        (v["value"].as_f64().unwrap() - (-1.0 + 0.2)).abs() < 1e-12,
        "{v}"
    );
    let w: Vec<f64> = v["weights"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert_eq!(w, vec![0.5, 0.0, 0.5, 0.0]);
    // The program path agrees.
    let (_, out2, _) = run(
        &d,
        &[
            "risk",
            "--measure",
            "cvar",
            "--alpha",
            "0.5",
            "--h",
            "-1",
            "--format",
            "json",
            "--path",
            "program",
            "--samples",
            "-",
        ],
        Some(samples),
    );
    let v2: serde_json::Value = serde_json::from_str(out2.trim()).unwrap();
    assert!((v2["value"].as_f64().unwrap() - v["value"].as_f64().unwrap()).abs() < 1e-7);
    assert_eq!(v2["path"], "program");
}

#[test]
fn risk_bad_input_exits_2_naming_the_problem() {
    let d = scratch("risk-bad");
    let s = Some("0.1\n0.2\n");
    fails_with(
        &d,
        &[
            "risk",
            "--measure",
            "cvar",
            "--alpha",
            "1.5",
            "--samples",
            "-",
        ],
        s,
        "alpha",
    );
    fails_with(
        &d,
        &[
            "risk",
            "--measure",
            "wasserstein-ball",
            "--epsilon",
            "-1",
            "--samples",
            "-",
        ],
        s,
        "epsilon",
    );
    fails_with(
        &d,
        &["risk", "--measure", "wasserstein-penalty", "--samples", "-"],
        s,
        "support",
    );
    fails_with(
        &d,
        &[
            "risk",
            "--measure",
            "wasserstein-penalty",
            "--support",
            "0.5,-0.5",
            "--samples",
            "-",
        ],
        s,
        "0.5",
    );
    fails_with(
        &d,
        &[
            "risk",
            "--measure",
            "wasserstein-ball",
            "--support",
            "-0.1,0.1",
            "--samples",
            "-",
        ],
        s,
        "0.2",
    );
    fails_with(
        &d,
        &["risk", "--measure", "cvarr", "--samples", "-"],
        s,
        "cvarr",
    );
    fails_with(
        &d,
        &["risk", "--measure", "cvar", "--samples", "-"],
        Some("0.1\nabc\n"),
        ":2:",
    );
    fails_with(
        &d,
        &["risk", "--measure", "cvar", "--samples", "-"],
        Some(""),
        "N = 0",
    );
    fails_with(
        &d,
        &["risk", "--measure", "cvar", "--samples", "nope.txt"],
        None,
        "nope.txt",
    );
}

#[cfg(feature = "mujoco")]
#[test]
fn run_errors_exit_2_with_one_line() {
    let d = scratch("run-bad");
    fails_with(&d, &["run", "dubbins"], None, "dubbins");
    fails_with(
        &d,
        &["run", "dubins", "--compare", "cbf,dr-cfb"],
        None,
        "dr-cfb",
    );
    fails_with(
        &d,
        &["run", "dubins", "--set", "filter.alpah=0.9"],
        None,
        "alpah",
    );
    fails_with(
        &d,
        &["run", "dubins", "--set", "filter.alpha=1.2"],
        None,
        "filter.alpha",
    );
    fails_with(
        &d,
        &["run", "dubins", "--set", "control_dt_secs=-0.01"],
        None,
        "control_dt_secs",
    );
    fails_with(
        &d,
        &["run", "dubins", "--set", "model=missing.xml"],
        None,
        "missing.xml",
    );
    std::fs::write(d.join("bad.toml"), "name = \"x\"\nrobot = = 1\n").unwrap();
    fails_with(&d, &["run", "--config", "bad.toml"], None, "line 2");
    std::fs::create_dir_all(d.join("a-dir")).unwrap();
    fails_with(&d, &["run", "dubins", "--summary", "a-dir"], None, "a-dir");
    fails_with(
        &d,
        &["run", "dubins", "--summary", "/proc/nope/s.json"],
        None,
        "/proc/nope",
    );
    assert!(!d.join("a-dir").join("s.json").exists());
}

#[cfg(feature = "mujoco")]
#[test]
fn run_prints_the_table_and_writes_json() {
    let d = scratch("run-ok");
    let (code, out, err) = run(
        &d,
        &[
            "run",
            "dubins",
            "--compare",
            "cbf,dr-cbf",
            "--set",
            "duration_secs=1.0",
            "--summary",
            "out/s.json",
        ],
        None,
    );
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("cbf") && out.contains("dr-cbf") && out.contains("seed 1"),
        "{out}"
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("out/s.json")).unwrap()).unwrap();
    assert_eq!(v["controllers"].as_array().unwrap().len(), 2);
    assert_eq!(v["seed"], 1);
    assert!(!d.join("out/s.json.partial").exists());
}

#[cfg(feature = "mujoco")]
#[test]
fn run_summary_and_step_log_carry_the_premise_of_the_guarantee() {
    let d = scratch("run-premise");
    let (code, out, err) = run(
        &d,
        &[
            "run",
            "dubins",
            "--compare",
            "cbf,dr-cbf",
            "--set",
            "duration_secs=1.0",
            "--set",
            "filter.measure=wasserstein-ball",
            "--set",
            "filter.epsilon=0.05",
            "--summary",
            "s.json",
            "--steps",
            "steps.jsonl",
        ],
        None,
    );
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("theorem violations 0"), "{out}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("s.json")).unwrap()).unwrap();
    for c in v["controllers"].as_array().unwrap() {
        for key in [
            "premise_held",
            "premise_failed",
            "theorem_violations",
            "violations_outside_premise",
            "mean_w1_to_samples",
            "risk_positive_steps",
            "samples",
        ] {
            assert!(c.get(key).is_some(), "summary lacks {key}: {c}");
        }
        let steps = c["steps"].as_u64().unwrap();
        let evaluated = c["premise_held"].as_u64().unwrap() + c["premise_failed"].as_u64().unwrap();
        assert_eq!(evaluated, steps, "one obstacle: one premise per step");
    }
    let log = std::fs::read_to_string(d.join("steps.jsonl")).unwrap();
    let lines: Vec<serde_json::Value> = log
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert!(lines.len() > 150, "{}", lines.len());
    let p = &lines[10]["obstacles"][0]["premise"];
    let w1 = p["w1_to_samples"].as_f64().unwrap();
    assert!(w1 > 0.0 && w1 < 0.05, "{p}");
    assert!(p["holds"].is_boolean());
    // The QP's side of the step (missing before): the nominal input, the status,
    // the solver and the rows' slacks.
    let l = &lines[10];
    assert_eq!(
        l["u_nom"].as_array().map(Vec::len),
        l["u"].as_array().map(Vec::len)
    );
    let status = l["qp"]["status"]["kind"].as_str().unwrap();
    assert!(
        ["optimal", "relaxed", "fallback", "unfiltered"].contains(&status),
        "{l}"
    );
    assert!(l["obstacles"][0]["slack"].is_f64(), "{l}");
    assert!(lines.iter().any(|l| l["qp"]["solver"] == "active-set"));
    // A built-in robot's guarded point is its planar position, on the floor.
    for l in &lines {
        let p: Vec<f64> = serde_json::from_value(l["guarded_point"].clone()).unwrap();
        let x: Vec<f64> = serde_json::from_value(l["state"].clone()).unwrap();
        assert_eq!(p, vec![x[0], x[1], 0.0], "{l}");
    }
}

/// An MJCF robot's `--steps` lines carry its guarded point (the barrier site) in
/// the world: three finite numbers, moving with the arm.
#[cfg(feature = "mujoco")]
#[test]
fn run_step_log_of_an_mjcf_robot_carries_the_guarded_point() {
    let d = scratch("run-guarded-point");
    let config = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/arm.toml");
    let (code, _, err) = run(
        &d,
        &[
            "run",
            "--config",
            config.to_str().unwrap(),
            "--set",
            "duration_secs=0.2",
            "--steps",
            "steps.jsonl",
        ],
        None,
    );
    assert_eq!(code, 0, "{err}");
    let log = std::fs::read_to_string(d.join("steps.jsonl")).unwrap();
    let points: Vec<Vec<f64>> = log
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            serde_json::from_value(v["guarded_point"].clone()).unwrap()
        })
        .collect();
    assert_eq!(points.len(), 20, "0.2 s at 100 Hz");
    for p in &points {
        assert_eq!(p.len(), 3, "{p:?}");
        assert!(p.iter().all(|v| v.is_finite()), "{p:?}");
    }
    assert_ne!(points[0], points[19], "the point moves with the arm");
}

/// `world.adversary` from the command line: the run table names it, the CVaR
/// check's slack is 0 at r = ε (the world attains R), the summary says how close
/// to 1 − α the chance adversary came, and a bad radius is one line, exit 2.
#[cfg(feature = "mujoco")]
#[test]
fn run_against_a_world_that_answers_the_samples() {
    let d = scratch("run-adversary");
    let base = [
        "run",
        "dubins",
        "--compare",
        "dr-cbf",
        "--set",
        "filter.measure=wasserstein-ball",
        "--set",
        "filter.epsilon=0.05",
    ];
    let mut args: Vec<&str> = base.to_vec();
    args.extend([
        "--set",
        "world.adversary={kind=\"sample-worst\", radius=0.05}",
    ]);
    let (code, out, err) = run(&d, &args, None);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("world noise: sample-worst r = 0.05"), "{out}");
    assert!(out.contains("R − CVaR mean 0.0000 min 0.0000"), "{out}");
    assert!(out.contains("above R 0 times"), "{out}");
    let mut args: Vec<&str> = base.to_vec();
    args.extend([
        "--set",
        "world.adversary={kind=\"sample-chance-worst\", radius=0.05}",
        "--summary",
        "s.json",
    ]);
    let (code, _, err) = run(&d, &args, None);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("s.json")).unwrap()).unwrap();
    let p = v["controllers"][0]["max_p_premise_held"].as_f64().unwrap();
    assert!(p > 0.04 && p <= 0.05, "{p}");
    let mut args: Vec<&str> = base.to_vec();
    args.extend([
        "--set",
        "world.adversary={kind=\"sample-worst\", radius=-1}",
    ]);
    let (code, out, err) = run(&d, &args, None);
    assert_eq!(code, 2, "{out}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("world.adversary.radius"), "{err}");
}

#[cfg(all(feature = "mujoco", feature = "rerun"))]
fn run_with_path(dir: &Path, args: &[&str], path: &str) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_drcbf"))
        .args(args)
        .current_dir(dir)
        .env("PATH", path)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[cfg(all(feature = "mujoco", feature = "rerun"))]
#[test]
fn spawn_without_a_working_viewer_exits_2_and_keeps_the_results() {
    let dir = scratch("spawn");
    let args = [
        "run",
        "dubins",
        "--compare",
        "cbf",
        "--spawn",
        "--summary",
        "summary.json",
    ];
    // No viewer on PATH: refused before any episode runs.
    let (code, out, err) = run_with_path(&dir, &args, "/nonexistent");
    assert_eq!(code, 2, "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("cannot spawn the Rerun viewer"), "{err}");
    assert!(out.is_empty(), "{out}");
    // A viewer that exits at once (a machine without a display): the episode runs,
    // its table and summary are kept, and the bounded flush ends the run with 2.
    let bin = dir.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    let viewer = bin.join("rerun");
    std::fs::write(&viewer, "#!/bin/sh\nexit 0\n").unwrap();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&viewer, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
    let path = format!("{}:/usr/bin:/bin", bin.display());
    let (code, out, err) = run_with_path(&dir, &args, &path);
    assert_eq!(code, 2, "{err}");
    let last = err.trim().lines().last().unwrap_or("");
    assert!(
        last.starts_with("error: cannot flush the recording"),
        "{err}"
    );
    assert!(out.lines().any(|l| l.starts_with("cbf ")), "{out}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["controllers"].as_array().map(Vec::len), Some(1));
}

#[cfg(all(feature = "mujoco", feature = "rerun"))]
#[test]
fn run_blueprint_file_replaces_the_default_layout_and_bad_files_exit_2() {
    use drcbf::record::blueprint::view_names;
    use drcbf::record::rerun::blueprint::{Blueprint, BlueprintActivation, TextDocumentView};

    let d = scratch("blueprint");
    // A user's blueprint, saved for another application: it is moved to the
    // recording's, so it applies.
    {
        let rec = drcbf::record::rerun::RecordingStreamBuilder::new("someone-else")
            .save(d.join("mine.rbl"))
            .unwrap();
        Blueprint::new(TextDocumentView::new("my own view"))
            .send(&rec, BlueprintActivation::default())
            .unwrap();
        rec.flush_blocking().unwrap();
    }
    let args = |bp: &'static str, save: bool| {
        let mut a = vec![
            "run",
            "dubins",
            "--set",
            "duration_secs=0.2",
            "--compare",
            "cbf",
        ];
        if save {
            a.extend(["--save", "out.rrd"]);
        }
        a.extend(["--blueprint", bp]);
        a
    };
    let (code, _, err) = run(&d, &args("mine.rbl", true), None);
    assert_eq!(code, 0, "{err}");
    let c = drcbf::record::readback::read_rrd_file(&d.join("out.rrd")).unwrap();
    let bp = c.blueprint.expect("a blueprint");
    assert_eq!(bp.application_id, "drcbf-dubins");
    assert_eq!(bp.activation, Some((true, true)));
    let names = bp.values("ViewBlueprint:display_name");
    assert!(names.contains(&"my own view"), "{names:?}");
    assert!(
        !names.contains(&view_names::SCENE),
        "not the default: {names:?}"
    );

    fails_with(&d, &args("missing.rbl", true), None, "missing.rbl");
    std::fs::write(d.join("notes.rbl"), "not a blueprint\n").unwrap();
    fails_with(&d, &args("notes.rbl", true), None, "notes.rbl");
    fails_with(&d, &args("mine.rbl", false), None, "--blueprint");
}

/// The `drcbf run` command lines of `scripts/run-main`, with `runs/` moved into `dir`.
#[cfg(feature = "mujoco")]
fn main_job_commands(dir: &Path) -> Vec<Vec<String>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let script = std::fs::read_to_string(root.join("scripts/run-main")).expect("run-main");
    script
        .lines()
        .filter_map(|l| l.trim().strip_prefix("./target/release/drcbf "))
        .map(|l| {
            l.split_whitespace()
                .filter(|a| *a != "\"$@\"")
                .map(|a| {
                    if let Some(rest) = a.strip_prefix("runs/") {
                        dir.join(rest).display().to_string()
                    } else if a.starts_with("scenarios/") {
                        root.join(a).display().to_string()
                    } else {
                        a.to_owned()
                    }
                })
                .collect()
        })
        .collect()
}

#[cfg(all(feature = "mujoco", feature = "rerun"))]
#[test]
fn the_main_job_checks_a_premise_that_holds_and_says_where_there_is_none() {
    // Before, the main job's guarantee line was empty by construction: "premise held
    // on 0 of 747 obstacle-steps" for both controllers (measure `worst`, no ball).
    let d = scratch("main-job");
    let cmds = main_job_commands(&d);
    assert_eq!(cmds.len(), 2, "{cmds:?}");
    let mut outputs = Vec::new();
    for c in &cmds {
        let args: Vec<&str> = c.iter().map(String::as_str).collect();
        let (code, out, err) = run(&d, &args, None);
        assert_eq!(code, 0, "{args:?}: {out}{err}");
        outputs.push(out);
    }
    // The paper's case: neither controller has a premise, and each says why.
    let paper = &outputs[0];
    assert!(
        paper.contains("cbf                no premise: no risk layer"),
        "{paper}"
    );
    assert!(
        paper.contains("dr-cbf             no premise: `worst`"),
        "{paper}"
    );
    // The data-driven setting: the header says what decides the episodes …
    let data = &outputs[1];
    for needle in [
        "measure wasserstein-ball · ε = 0.022 (given) · N = 100",
        "samples (filter.samples = world): drawn from the world's law",
        "world noise: gaussian mean=0 std=0.1",
        "not realised in MuJoCo",
    ] {
        assert!(data.contains(needle), "`{needle}` not in {data}");
    }
    // … and the DR-CBF's premise held on most steps, with no theorem violation.
    let line = data
        .lines()
        .find(|l| l.starts_with("dr-cbf") && l.contains("premise held on"))
        .unwrap_or_else(|| panic!("no premise line in {data}"));
    let words: Vec<&str> = line.split_whitespace().collect();
    let at = words.iter().position(|w| *w == "on").expect("held on");
    let held: usize = words[at + 1].parse().expect("held");
    let of: usize = words[at + 3].parse().expect("of");
    assert!(held > 0 && 10 * held >= 8 * of, "{line}");
    assert!(line.contains("theorem violations 0 "), "{line}");
    // … and the sharper CVaR check held on every one of those steps.
    assert!(
        line.contains(&format!(
            "CVaR check on {held} held steps: the world's CVaR above R 0 times"
        )),
        "{line}"
    );
    assert!(d.join("dubins-data.rrd").is_file() && d.join("dubins-data-summary.json").is_file());
}

#[test]
fn the_schema_lists_every_key_and_is_the_docs_page() {
    let d = scratch("schema");
    let (code, out, err) = run(&d, &["scenarios", "--schema"], None);
    assert_eq!(code, 0, "{err}");
    for row in [
        "| `filter.alpha` | float | - | (0, 1) | 0.95 |",
        "| `true_noise.dof` |",
        "| `obstacles[].centre` |",
        "| `limits.max_steps` |",
    ] {
        assert!(out.contains(row), "`{row}` not in the schema");
    }
    let page = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/scenario-keys.md"),
    )
    .expect("docs/scenario-keys.md");
    assert_eq!(
        page, out,
        "docs/scenario-keys.md is stale: drcbf scenarios --schema > docs/scenario-keys.md"
    );
}

#[cfg(feature = "mujoco")]
#[test]
fn a_noise_law_changes_kind_through_set_and_errors_show_how() {
    let d = scratch("kind");
    // Before: "unknown field `std`" (the Gaussian's) for any kind change by --set.
    let (code, out, err) = run(
        &d,
        &[
            "run",
            "dubins",
            "--compare",
            "cbf",
            "--set",
            "duration_secs=0.3",
            "--set",
            "true_noise.kind=student-t",
            "--set",
            "true_noise.scale=0.08",
            "--set",
            "true_noise.dof=3",
        ],
        None,
    );
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("world noise: student-t mean=0 scale=0.08 dof=3"),
        "{out}"
    );
    // A kind without its fields: the error names the missing one and how to write it.
    let err = fails_with(
        &d,
        &["run", "dubins", "--set", "true_noise.kind=student-t"],
        None,
        "missing field `scale`",
    );
    assert!(err.contains("student-t: mean, scale, dof"), "{err}");
    // The sample source reads as `world` also when TOML makes it a boolean.
    let (code, out, err) = run(
        &d,
        &[
            "run",
            "dubins",
            "--set",
            "duration_secs=0.3",
            "--set",
            "filter.samples=true",
        ],
        None,
    );
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("filter.samples = world"), "{out}");
}

mod falsify;
