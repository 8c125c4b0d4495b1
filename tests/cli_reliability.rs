//! Reliability of `drcbf run` / `drcbf risk` on hostile input: outputs that never
//! replace special files or links, nothing left half-written, closed or full
//! standard output, failed episodes reported as such, and one-line exit-2 errors.
//! Each test reproduces a defect found by trying the tool as a new user would.

#![cfg(feature = "cli")]

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Stdio;

#[path = "common/cli.rs"]
mod cli;
mod common;
use cli::drcbf;

fn scratch(name: &str) -> PathBuf {
    common::scratch(&format!("cli-rel-{name}"))
}

fn run(dir: &Path, args: &[&str]) -> (i32, String, String) {
    cli::run(dir, args, None)
}

fn fails_with(dir: &Path, args: &[&str], needle: &str) -> String {
    cli::fails_with(dir, args, None, needle)
}

fn entries(d: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(d)
        .expect("read dir")
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[cfg(feature = "mujoco")]
const SHORT: &str = "duration_secs=0.3";

#[cfg(feature = "mujoco")]
#[test]
fn outputs_never_replace_devices_and_write_through_links() {
    let d = scratch("special");
    // /dev/null as --summary / --save / --steps: refused, the device untouched.
    for flag in ["--summary", "--save", "--steps"] {
        fails_with(
            &d,
            &["run", "dubins", "--set", SHORT, flag, "/dev/null"],
            "character device",
        );
        let m = std::fs::metadata("/dev/null").expect("meta");
        assert!(
            std::os::unix::fs::FileTypeExt::is_char_device(&m.file_type()),
            "/dev/null is no longer a device"
        );
    }
    fails_with(
        &d,
        &["run", "dubins", "--set", SHORT, "--summary", "/dev/full"],
        "character device",
    );
    // A folder as the summary.
    fails_with(
        &d,
        &["run", "dubins", "--set", SHORT, "--summary", "."],
        "directory",
    );
    // A symlinked summary: the link stays a link, its target gets the summary.
    std::fs::write(d.join("real.json"), "old").expect("write");
    std::os::unix::fs::symlink("real.json", d.join("link.json")).expect("symlink");
    let (code, _, err) = run(
        &d,
        &["run", "dubins", "--set", SHORT, "--summary", "link.json"],
    );
    assert_eq!(code, 0, "{err}");
    let meta = std::fs::symlink_metadata(d.join("link.json")).expect("meta");
    assert!(meta.file_type().is_symlink(), "the link was replaced");
    let text = std::fs::read_to_string(d.join("real.json")).expect("read");
    assert!(text.contains("\"complete\": true"), "{text}");
    // No temporary left beside them.
    assert_eq!(entries(&d), ["link.json", "real.json"]);
}

#[cfg(feature = "mujoco")]
#[test]
fn one_file_for_two_outputs_is_refused() {
    let d = scratch("same");
    fails_with(
        &d,
        &[
            "run",
            "dubins",
            "--set",
            SHORT,
            "--summary",
            "x",
            "--save",
            "x",
        ],
        "--summary",
    );
    fails_with(
        &d,
        &[
            "run",
            "dubins",
            "--set",
            SHORT,
            "--steps",
            "a.jsonl",
            "--summary",
            "./a.jsonl",
        ],
        "--steps",
    );
    assert!(entries(&d).is_empty(), "{:?}", entries(&d));
}

#[cfg(feature = "mujoco")]
#[test]
fn a_closed_or_full_stdout_is_an_error_and_the_summary_is_kept() {
    let d = scratch("pipe");
    // Standard output is /dev/full: the summary file is written first, then the
    // table fails with one line and exit 2 (it used to panic).
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .expect("/dev/full");
    let out = drcbf(
        &d,
        &["run", "dubins", "--set", SHORT, "--summary", "s.json"],
    )
    .stdout(full)
    .stderr(Stdio::piped())
    .output()
    .expect("spawn");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("standard output"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let s = std::fs::read_to_string(d.join("s.json")).expect("summary kept");
    assert!(s.contains("\"controllers\""), "{s}");
    // A pipe closed after one byte (`| head -c1`).
    let mut child = drcbf(&d, &["scenarios", "dubins"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    drop(child.stdout.take());
    let out = child.wait_with_output().expect("wait");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert!(matches!(out.status.code(), Some(0) | Some(2)), "{err}");
}

#[cfg(feature = "mujoco")]
#[test]
fn a_failed_episode_is_not_complete_and_exits_2_without_a_mujoco_log() {
    let d = scratch("failed");
    // A gust far beyond anything physical: MuJoCo diverges at the first step.
    let (code, out, err) = run(
        &d,
        &[
            "run",
            "quadcopter",
            "--set",
            "duration_secs=0.5",
            "--set",
            "gusts=[{start_secs=0, duration_secs=1, force=[1e300, 0]}]",
            "--summary",
            "s.json",
        ],
    );
    assert_eq!(code, 2, "{err}");
    assert!(out.contains("failed"), "the table shows the outcome: {out}");
    let last = err.trim().lines().last().unwrap_or("");
    assert!(
        last.starts_with("error:") && last.contains("failed"),
        "{err}"
    );
    let s = std::fs::read_to_string(d.join("s.json")).expect("summary");
    assert!(s.contains("\"complete\": false"), "{s}");
    assert!(s.contains("\"error\""), "{s}");
    // MuJoCo's default handler used to append its warning to MUJOCO_LOG.TXT here.
    assert_eq!(entries(&d), ["s.json"]);

    // With a recording: nothing at --save (the run is not complete), no
    // `.partial-<pid>` left behind, the data kept under a name that says so.
    let (code, _, err) = run(
        &d,
        &[
            "run",
            "quadcopter",
            "--set",
            "duration_secs=0.5",
            "--set",
            "gusts=[{start_secs=0, duration_secs=1, force=[1e300, 0]}]",
            "--save",
            "q.rrd",
        ],
    );
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("q.incomplete.rrd"), "{err}");
    assert_eq!(entries(&d), ["q.incomplete.rrd", "s.json"]);
}

#[cfg(feature = "mujoco")]
#[test]
fn a_recording_writes_through_a_link_and_sweeps_dead_runs_partials() {
    let d = scratch("rrd-link");
    std::os::unix::fs::symlink("real.rrd", d.join("link.rrd")).expect("symlink");
    // The partial file of a run killed with -9 (pid 0 is never a live process).
    std::fs::write(d.join("real.rrd.partial-0"), "torn").expect("write");
    let (code, _, err) = run(&d, &["run", "dubins", "--set", SHORT, "--save", "link.rrd"]);
    assert_eq!(code, 0, "{err}");
    let meta = std::fs::symlink_metadata(d.join("link.rrd")).expect("meta");
    assert!(
        meta.file_type().is_symlink(),
        "the link was replaced by the recording"
    );
    let rrd = std::fs::read(d.join("real.rrd")).expect("the link's target holds it");
    assert!(
        rrd.starts_with(b"RRF"),
        "not an .rrd: {:?}",
        &rrd[..rrd.len().min(8)]
    );
    assert_eq!(entries(&d), ["link.rrd", "real.rrd"]);
}

#[cfg(feature = "mujoco")]
#[test]
fn argument_errors_name_the_argument_and_a_bare_call_is_an_error() {
    let d = scratch("args");
    // A missing required argument: its name is on clap's second line.
    fails_with(&d, &["risk", "--measure", "cvar"], "--samples");
    // The largest u64 seed used to pass clap and fail later in TOML.
    fails_with(
        &d,
        &["run", "dubins", "--seed", "18446744073709551615"],
        "--seed",
    );
    // `drcbf` alone printed help and exited 0.
    let (code, out, err) = run(&d, &[]);
    assert_eq!(code, 2, "{out}{err}");
    assert!(err.contains("Usage"), "{err}");
    // --connect used to be ignored silently when --save was given.
    fails_with(
        &d,
        &[
            "run",
            "dubins",
            "--set",
            SHORT,
            "--save",
            "a.rrd",
            "--connect",
        ],
        "one of --save, --connect, --spawn",
    );
    assert!(entries(&d).is_empty(), "{:?}", entries(&d));
}

#[cfg(feature = "mujoco")]
#[test]
fn hostile_scenario_values_exit_2_naming_the_key() {
    let d = scratch("values");
    for (set, key) in [
        ("duration_secs=1e20", "limits.max_steps"),
        ("duration_secs=1e9", "limits.max_steps"),
        ("filter.n_samples=1000000000000000000", "limits.max_samples"),
        ("controller_noise.stdd=1", "stdd"),
        ("goal.tolerance_m=nan", "goal.tolerance_m"),
    ] {
        fails_with(&d, &["run", "dubins", "--set", set], key);
    }
}

#[test]
fn a_huge_token_in_a_samples_file_is_not_echoed() {
    let d = scratch("token");
    let mut f = std::fs::File::create(d.join("big.txt")).expect("create");
    let chunk = vec![b'7'; 1 << 16];
    for _ in 0..64 {
        f.write_all(&chunk).expect("write");
    }
    drop(f);
    let err = fails_with(
        &d,
        &["risk", "--measure", "cvar", "--samples", "big.txt"],
        "longer than",
    );
    assert!(err.len() < 300, "{} bytes of error", err.len());
    std::fs::write(d.join("word.txt"), format!("0.1\n{}\n", "x".repeat(1000))).expect("w");
    let err = fails_with(
        &d,
        &["risk", "--measure", "cvar", "--samples", "word.txt"],
        "word.txt:2",
    );
    assert!(err.len() < 300, "{err}");
}

#[test]
fn the_program_path_is_accurate_at_large_magnitudes() {
    // Samples of order 1e9: Clarabel's absolute tolerances used to leave the
    // "Solved" value 4–47 % off the closed form; the program now solves a scaled
    // copy (the measures are positively homogeneous) and scales back.
    let d = scratch("magnitude");
    let mut text = String::new();
    let mut x: u64 = 12345;
    for _ in 0..100 {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let u = (x >> 11) as f64 / (1u64 << 53) as f64;
        text.push_str(&format!("{}\n", 1e9 * (2.0 * u - 1.0)));
    }
    std::fs::write(d.join("s.txt"), text).expect("write");
    for (measure, extra) in [
        ("worst", vec![]),
        ("cvar", vec!["--h", "1e10"]),
        ("wasserstein-ball", vec!["--epsilon", "1e8"]),
        (
            "wasserstein-penalty",
            vec!["--lambda", "0.5", "--support", "-2e9,2e9"],
        ),
    ] {
        let value = |path: &str| -> f64 {
            let mut args = vec![
                "risk",
                "--measure",
                measure,
                "--samples",
                "s.txt",
                "--format",
                "json",
                "--path",
                path,
            ];
            args.extend(extra.iter().copied());
            let (code, out, err) = run(&d, &args);
            assert_eq!(code, 0, "{measure} {path}: {err}");
            let j: serde_json::Value = serde_json::from_str(out.trim()).expect("json");
            j["value"].as_f64().expect("value")
        };
        let cf = value("closed-form");
        let pr = value("program");
        let rel = (cf - pr).abs() / cf.abs().max(1.0);
        assert!(
            rel < 1e-6,
            "{measure}: closed form {cf}, program {pr} (rel {rel:.2e})"
        );
    }
}

#[test]
fn an_output_is_never_one_of_the_inputs() {
    // `drcbf run --config c.toml --summary c.toml` replaced the scenario with JSON;
    // `batch merge --out s1.jsonl s1.jsonl s2.jsonl` overwrote a shard.
    let d = scratch("output-is-input");
    let (code, scenario, _) = run(&d, &["scenarios", "dubins"]);
    assert_eq!(code, 0);
    std::fs::write(d.join("c.toml"), &scenario).unwrap();
    for opt in ["--summary", "--steps", "--save"] {
        fails_with(
            &d,
            &["run", "--config", "c.toml", opt, "c.toml"],
            &format!("c.toml is given as both --config and {opt}"),
        );
    }
    // Through a link too.
    std::os::unix::fs::symlink("c.toml", d.join("link.json")).unwrap();
    fails_with(
        &d,
        &["run", "--config", "c.toml", "--summary", "link.json"],
        "is given as both --config and --summary",
    );
    assert_eq!(std::fs::read_to_string(d.join("c.toml")).unwrap(), scenario);
    std::fs::write(d.join("s1.jsonl"), "shard one\n").unwrap();
    std::fs::write(d.join("s2.jsonl"), "shard two\n").unwrap();
    fails_with(
        &d,
        &[
            "batch", "merge", "--out", "s1.jsonl", "s1.jsonl", "s2.jsonl",
        ],
        "s1.jsonl is given as both an input shard and --out",
    );
    assert_eq!(
        std::fs::read_to_string(d.join("s1.jsonl")).unwrap(),
        "shard one\n"
    );
}

#[test]
fn a_controller_named_twice_is_refused_as_in_a_batch() {
    let d = scratch("compare-twice");
    fails_with(
        &d,
        &["run", "dubins", "--compare", "cbf,cbf"],
        "controller `cbf` is given twice in --compare: each runs once",
    );
    fails_with(
        &d,
        &["run", "dubins", "--compare", "none,nominal"],
        "controller `nominal` is given twice in --compare (as `none` too)",
    );
}

#[cfg(feature = "mujoco")]
const TINY_BATCH: &str = "name = \"tiny\"\nscenarios = [\"dubins\"]\nfilters = [\"cbf\"]\nseeds = 2\nset = [\"duration_secs=0.3\"]\n";

#[cfg(feature = "mujoco")]
#[test]
fn a_batch_whose_stdout_fails_still_writes_its_report() {
    let d = scratch("batch-stdout");
    std::fs::write(d.join("b.toml"), TINY_BATCH).expect("write");
    // `drcbf batch b.toml > /dev/full` (or `| true`): before, the tally line failed
    // first and `report/` was never written.
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .expect("/dev/full");
    let out = drcbf(&d, &["batch", "b.toml", "--jobs", "1", "--out", "r.jsonl"])
        .stdout(full)
        .stderr(Stdio::piped())
        .output()
        .expect("spawn");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("standard output"), "{err}");
    assert!(d.join("report/report.md").is_file(), "{:?}", entries(&d));
    assert!(d.join("report/report.json").is_file());
}

#[cfg(feature = "mujoco")]
#[test]
fn a_report_counts_only_the_current_batch_definition() {
    let d = scratch("stale");
    std::fs::write(d.join("b.toml"), TINY_BATCH).expect("write");
    let ok = |args: &[&str]| {
        let (code, out, err) = run(&d, args);
        assert_eq!(code, 0, "{args:?}: {out}{err}");
        (out, err)
    };
    ok(&["batch", "b.toml", "--jobs", "1", "--out", "r.jsonl"]);
    // A resume with `base_seed` changed: seeds 2 and 3 now; seed 1 is stale.
    std::fs::write(d.join("b.toml"), format!("{TINY_BATCH}base_seed = 2\n")).expect("write");
    let (_, err) = ok(&["batch", "b.toml", "--jobs", "1", "--out", "r.jsonl"]);
    assert!(err.contains("left out 2 records"), "{err}");
    let episodes = |dir: &str| -> Vec<u64> {
        let text = std::fs::read_to_string(d.join(dir).join("report.json")).expect("report");
        let v: serde_json::Value = serde_json::from_str(&text).expect("json");
        v.as_array()
            .expect("cells")
            .iter()
            .map(|c| c["episodes"].as_u64().expect("episodes"))
            .collect()
    };
    // Before, the cell counted 3 episodes: seed 1 of the old definition too.
    assert_eq!(episodes("report"), [2]);
    // `report` alone: the newest definition, unless told otherwise.
    ok(&["report", "r.jsonl", "--out", "newest"]);
    assert_eq!(episodes("newest"), [2]);
    let (_, err) = ok(&["report", "r.jsonl", "--out", "all", "--all-definitions"]);
    assert!(err.contains("counted together"), "{err}");
    assert_eq!(episodes("all"), [3]);
}

#[test]
fn every_risk_option_is_checked_and_the_program_is_checked_against_the_closed_form() {
    let d = scratch("risk-options");
    std::fs::write(d.join("s.txt"), "0.1\n-0.2\n0.3\n0.05\n").expect("write");
    let risk = |extra: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = ["risk", "--samples", "s.txt"]
            .iter()
            .map(|s| (*s).to_owned())
            .collect();
        v.extend(extra.iter().map(|s| (*s).to_owned()));
        v
    };
    // Options the measure does not read were accepted out of range; 1e151 passed
    // the documented 1e150 bound; 1e308 ended in "non-finite `value (overflow)`"
    // or Clarabel's "DualInfeasible" without naming the option.
    for (extra, needle) in [
        (&["--measure", "cvar", "--epsilon", "-1"][..], "--epsilon"),
        (&["--measure", "cvar", "--lambda", "nan"][..], "--lambda"),
        (&["--measure", "cvar", "--support", "5,-5"][..], "--support"),
        (&["--measure", "mean", "--alpha", "1.5"][..], "--alpha"),
        (
            &["--measure", "wasserstein-ball", "--epsilon", "1e151"][..],
            "epsilon",
        ),
        (
            &["--measure", "wasserstein-ball", "--epsilon", "1e308"][..],
            "epsilon",
        ),
        (
            &[
                "--measure",
                "wasserstein-penalty",
                "--lambda",
                "1e308",
                "--support",
                "-1,1",
                "--path",
                "program",
            ][..],
            "lambda",
        ),
    ] {
        let args = risk(extra);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        fails_with(&d, &args, needle);
    }
    let err = fails_with(
        &d,
        &[
            "risk",
            "--measure",
            "cvar",
            "--samples",
            "s.txt",
            "--epsilon",
            "-1",
        ],
        "does not use it",
    );
    assert!(err.contains("cvar"), "{err}");
    // `--epsilon 1e12 --path program` said "Solved" with the VaR 131.1 where the
    // closed form's is 0.3 (the value right only because ε·K dwarfs the rest): now
    // an error naming both; with a support the value itself was off (0.858 for 0.5).
    fails_with(
        &d,
        &[
            "risk",
            "--measure",
            "wasserstein-ball",
            "--epsilon",
            "1e12",
            "--path",
            "program",
            "--samples",
            "s.txt",
        ],
        "VaR",
    );
    fails_with(
        &d,
        &[
            "risk",
            "--measure",
            "wasserstein-ball",
            "--epsilon",
            "1e12",
            "--support",
            "-0.5,0.5",
            "--path",
            "program",
            "--samples",
            "s.txt",
        ],
        "inaccurate",
    );
}

#[test]
fn negative_numbers_are_errors_naming_their_option() {
    let d = scratch("negative");
    // A batch to read (a shard is parsed once its batch is).
    std::fs::write(
        d.join("b.toml"),
        "name = \"b\"\nscenarios = [\"dubins\"]\nfilters = [\"cbf\"]\nseeds = 1\n",
    )
    .expect("write");
    // clap read `-1` as an unknown flag: "unexpected argument '-1'".
    for (args, name) in [
        (&["batch", "b.toml", "--jobs", "-1"][..], "--jobs"),
        (&["batch", "b.toml", "--jobs", "1000000000"][..], "--jobs"),
        (&["batch", "b.toml", "--jobs", "0"][..], "--jobs"),
        (&["run", "dubins", "--seed", "-1"][..], "--seed"),
        (
            &["calibrate", "dubins", "--confidence", "-0.5"][..],
            "--confidence",
        ),
        (&["calibrate", "dubins", "--reps", "-3"][..], "--reps"),
        (&["batch", "b.toml", "--shard", "-1/2"][..], "--shard"),
    ] {
        let err = fails_with(&d, args, name);
        assert!(!err.contains("unexpected argument"), "{args:?}: {err}");
    }
}

/// `calibrate SCENARIO --support garbage` exited 0, the value never read: it is
/// checked and becomes the scenario's filter.support.
#[test]
fn calibrate_reads_its_support_for_a_scenario_too() {
    let d = scratch("calibrate-support");
    fails_with(
        &d,
        &["calibrate", "dubins", "--support", "garbage"],
        "--support `garbage`",
    );
    let (code, out, err) = run(
        &d,
        &[
            "calibrate",
            "dubins",
            "--support=-0.5,0.5",
            "--n",
            "20",
            "--reps",
            "5",
        ],
    );
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("support [-0.5, 0.5]"), "{out}");
    assert!(!out.contains("DKW needs a support"), "{out}");
}

#[cfg(all(feature = "mujoco", feature = "rerun"))]
#[test]
fn a_recording_that_cannot_be_written_names_the_file_and_the_cause_and_leaves_nothing() {
    use std::os::unix::process::CommandExt;
    let d = scratch("fsize");
    std::fs::write(d.join("old.rrd"), b"previous").expect("write");
    // A 64 KiB file-size limit stands in for a full disk (with SIGXFSZ ignored a
    // write past it fails with EFBIG, as a full disk fails with ENOSPC). Before:
    // "cannot flush the recording: File-writer thread shut down prematurely" and
    // an `old.rrd.partial-<pid>` left behind.
    let mut cmd = drcbf(
        &d,
        &[
            "run",
            "dubins",
            "--set",
            "duration_secs=2.0",
            "--save",
            "old.rrd",
        ],
    );
    // SAFETY: async-signal-safe calls only, between fork and exec.
    unsafe {
        cmd.pre_exec(|| {
            libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
            let lim = libc::rlimit {
                rlim_cur: 64 * 1024,
                rlim_max: 64 * 1024,
            };
            if libc::setrlimit(libc::RLIMIT_FSIZE, &lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let out = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .output()
        .expect("spawn");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("old.rrd"), "{err}");
    assert!(err.contains("os error"), "no cause in: {err}");
    assert_eq!(entries(&d), ["old.rrd"], "partial left behind");
    assert_eq!(std::fs::read(d.join("old.rrd")).expect("read"), b"previous");
}

#[test]
fn a_closed_stdout_or_a_full_one_for_help_is_an_error_on_stderr() {
    let d = scratch("closed");
    // `drcbf --help > /dev/full` exited 2 with nothing on stderr.
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .expect("/dev/full");
    let out = drcbf(&d, &["--help"])
        .stdout(full)
        .stderr(Stdio::piped())
        .output()
        .expect("spawn");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("standard output"), "{err}");
    // `drcbf scenarios dubins >&-` (stdout closed, not a pipe) exited 0 with the
    // output silently lost: now exit 2 before any work.
    use std::os::unix::process::CommandExt;
    let mut cmd = drcbf(&d, &["scenarios", "dubins"]);
    // SAFETY: close(2) only, between fork and exec.
    unsafe {
        cmd.pre_exec(|| {
            libc::close(1);
            Ok(())
        });
    }
    let out = cmd.stderr(Stdio::piped()).output().expect("spawn");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("standard output is closed"), "{err}");
    // A read-write /dev/null (Python's subprocess.DEVNULL) is an output like any
    // other: it was taken for a closed one, so every scripted command refused.
    let devnull = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open("/dev/null")
        .expect("/dev/null");
    let out = drcbf(&d, &["scenarios", "dubins"])
        .stdout(devnull)
        .stderr(Stdio::piped())
        .output()
        .expect("spawn");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{err}");
    assert!(err.is_empty(), "{err}");
}

#[cfg(feature = "mujoco")]
#[test]
fn records_of_a_newer_format_and_control_characters_are_not_taken_in() {
    let d = scratch("format");
    std::fs::write(d.join("b.toml"), TINY_BATCH).expect("write");
    let (code, _, err) = run(
        &d,
        &[
            "batch",
            "b.toml",
            "--jobs",
            "1",
            "--out",
            "r.jsonl",
            "--no-report",
        ],
    );
    assert_eq!(code, 0, "{err}");
    // `identity.format = 9` was counted by `report` as if this build knew it.
    let text = std::fs::read_to_string(d.join("r.jsonl")).expect("read");
    assert!(text.contains("\"format\":2"), "{text}");
    std::fs::write(
        d.join("r.jsonl"),
        text.replacen("\"format\":2", "\"format\":9", 1),
    )
    .expect("write");
    fails_with(&d, &["report", "r.jsonl"], "record format 9");
    // A carriage return in a samples file was echoed raw into the terminal.
    std::fs::write(d.join("s.txt"), "0.1\n1\r2\n").expect("write");
    let err = fails_with(
        &d,
        &["risk", "--measure", "cvar", "--samples", "s.txt"],
        "s.txt:2",
    );
    assert!(!err.contains('\r'), "{err:?}");
    assert!(err.contains("\\r"), "{err:?}");
}

#[cfg(feature = "mujoco")]
#[test]
fn a_far_goal_keeps_the_clf_qp_solvable_and_the_robot_off_the_obstacle() {
    // `goal.state = [300, 300, 0]`: V = ½‖x − x_goal‖² ≈ 9·10⁴ made both QPs
    // "infeasible" to Clarabel at every step; the fallback (the clamped nominal)
    // drove cbf and dr-cbf straight into the obstacle on the way.
    let d = scratch("far-goal");
    let (code, out, err) = run(
        &d,
        &[
            "run",
            "dubins",
            "--compare",
            "cbf,dr-cbf",
            "--set",
            "goal.state=[300.0, 300.0, 0.0]",
            "--set",
            "duration_secs=3.0",
            "--summary",
            "s.json",
        ],
    );
    assert_eq!(code, 0, "{out}{err}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("s.json")).expect("summary"))
            .expect("json");
    for c in s["controllers"].as_array().expect("controllers") {
        assert_eq!(c["collision_steps"], 0, "{c}");
        assert_eq!(c["fallback_steps"], 0, "{c}");
        assert!(
            c["min_clearance_m"].as_f64().expect("clearance") > 0.0,
            "{c}"
        );
    }
}

#[test]
fn devices_folders_and_links_to_them_are_refused_as_inputs_before_reading() {
    // `run --config /dev/zero` (also batch, report, a link to it) read without bound
    // and grew until the OOM killer ended it.
    let d = scratch("input-devices");
    let link = d.join("zero.toml");
    let _ = std::fs::remove_file(&link);
    std::os::unix::fs::symlink("/dev/zero", &link).expect("symlink");
    let link = link.display().to_string();
    for args in [
        vec!["run", "--config", "/dev/zero"],
        vec!["run", "--config", link.as_str()],
        vec!["batch", "/dev/zero"],
        vec!["report", "/dev/zero"],
    ] {
        let e = fails_with(&d, &args, "a character device, not a regular file");
        assert!(e.contains("zero"), "{args:?}: {e}");
    }
    let e = fails_with(
        &d,
        &["run", "--config", "/tmp"],
        "a directory, not a regular file",
    );
    assert!(e.contains("/tmp"), "{e}");
}

#[cfg(feature = "mujoco")]
#[test]
fn a_grid_shrunk_on_resume_reports_only_its_own_cells_and_a_foreign_out_is_kept() {
    let d = scratch("shrunk");
    std::fs::write(d.join("b.toml"), TINY_BATCH).expect("write");
    let ok = |args: &[&str]| {
        let (code, out, err) = run(&d, args);
        assert_eq!(code, 0, "{args:?}: {out}{err}");
        (out, err)
    };
    ok(&["batch", "b.toml", "--jobs", "1", "--out", "r.jsonl"]);
    // The same definition with one seed fewer: its report counted the old seed.
    let fewer = TINY_BATCH.replace("seeds = 2", "seeds = 1");
    assert_ne!(fewer, TINY_BATCH, "the tiny batch has seeds = 2");
    std::fs::write(d.join("b.toml"), fewer).expect("write");
    let (_, err) = ok(&["batch", "b.toml", "--jobs", "1", "--out", "r.jsonl"]);
    assert!(
        err.contains("left out 1 record of episodes no longer in the batch's grid"),
        "{err}"
    );
    let text = std::fs::read_to_string(d.join("report/report.json")).expect("report");
    let v: serde_json::Value = serde_json::from_str(&text).expect("json");
    let episodes: Vec<u64> = v
        .as_array()
        .expect("cells")
        .iter()
        .map(|c| c["episodes"].as_u64().expect("n"))
        .collect();
    assert_eq!(episodes, [1]);
    // --out naming the batch file (or any text without records) is refused and the
    // file is left as it was.
    let before = std::fs::read_to_string(d.join("b.toml")).expect("read");
    std::fs::hard_link(d.join("b.toml"), d.join("same.jsonl")).expect("hard link");
    fails_with(
        &d,
        &["batch", "b.toml", "--out", "same.jsonl"],
        "is not a results file",
    );
    assert_eq!(
        std::fs::read_to_string(d.join("b.toml")).expect("read"),
        before
    );
}
