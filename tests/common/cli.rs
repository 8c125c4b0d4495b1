//! Runners of the `drcbf` binary for the top-level tests (`#[path = "common/cli.rs"]
//! mod cli;`): exit code, stdout, stderr, and the one-line-error check.
#![allow(dead_code)]

use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};

/// The binary, with `args`, in `dir`.
pub fn drcbf(dir: &Path, args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_drcbf"));
    c.args(args).current_dir(dir);
    c
}

/// Runs the binary with `stdin` (closed when `None`): `(exit code, stdout, stderr)`.
pub fn run(dir: &Path, args: &[&str], stdin: Option<&str>) -> (i32, String, String) {
    let mut child = drcbf(dir, args)
        .stdin(if stdin.is_some() {
            Stdio::piped()
        } else {
            Stdio::null()
        })
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn drcbf");
    if let (Some(s), Some(mut pipe)) = (stdin, child.stdin.take()) {
        // The tool may exit on a bad flag before reading its input.
        let _ = pipe.write_all(s.as_bytes());
    }
    let out = child.wait_with_output().expect("wait for drcbf");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Asserts exit code 2 with exactly one stderr line containing `needle`; returns it.
pub fn fails_with(dir: &Path, args: &[&str], stdin: Option<&str>, needle: &str) -> String {
    let (code, _, err) = run(dir, args, stdin);
    assert_eq!(code, 2, "{args:?}: exit {code}, stderr {err}");
    assert_eq!(
        err.trim().lines().count(),
        1,
        "{args:?}: one line expected, got {err}"
    );
    assert!(err.contains(needle), "{args:?}: `{needle}` not in {err}");
    err
}
