//! The `drcbf` command-line tool: argument parsing and printing over the
//! application services of `drcbf-lab` (scenario loading, the batch runner,
//! reports, the falsifier). The binary is the facade package's `src/main.rs`,
//! which calls [`main`].

// The output macros (`outln!`, `ewriteln!`, `out!`) come first, for the modules
// after them.
#[macro_use]
mod output;
mod args;
mod cmd;
mod progress;

use std::io::Write;
use std::process::ExitCode;

use clap::Parser;

use crate::args::{Cli, Command};

/// Runs the `drcbf` command line on the process arguments; the exit code is 0 on
/// success and 2 on any error (one line on stderr).
pub fn main() -> ExitCode {
    drcbf_sim::keep_mujoco_log_off_disk();
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) {
                let text = e.render().to_string();
                let mut out = std::io::stdout().lock();
                return match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
                    Ok(()) => ExitCode::SUCCESS,
                    Err(e) => {
                        let _ = writeln!(
                            std::io::stderr(),
                            "error: cannot write to standard output: {e}"
                        );
                        ExitCode::from(2)
                    }
                };
            }
            if e.kind() == ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand {
                // `drcbf` alone: the help, on stderr, and a usage error.
                let _ = writeln!(std::io::stderr(), "{}", e.render());
                return ExitCode::from(2);
            }
            let _ = writeln!(
                std::io::stderr(),
                "error: {} (see drcbf --help)",
                drcbf_lab::printable(&clap_one_line(&e))
            );
            return ExitCode::from(2);
        }
    };
    if stdout_is_closed() {
        // Rust's standard output swallows writes to a closed descriptor (EBADF):
        // the table would be lost while the exit code said success.
        let _ = writeln!(
            std::io::stderr(),
            "error: standard output is closed: nothing printed would reach anyone (redirect it, e.g. > /dev/null)"
        );
        return ExitCode::from(2);
    }
    let result = match cli.command {
        Command::Risk(a) => cmd::risk::cmd_risk(a),
        Command::Run(a) => cmd::run::cmd_run(a),
        Command::Batch(a) => cmd::batch::cmd_batch(a),
        Command::Report {
            results,
            out,
            all_definitions,
        } => cmd::report::cmd_report(
            &results,
            out.as_deref(),
            if all_definitions {
                drcbf_lab::report::Definitions::All
            } else {
                drcbf_lab::report::Definitions::Newest
            },
        ),
        Command::Calibrate(a) => cmd::calibrate::cmd_calibrate(a),
        Command::Falsify(a) => cmd::falsify::cmd_falsify(a),
        Command::Scenarios { name, schema } => cmd::scenarios::cmd_scenarios(name, schema),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let msg = drcbf_lab::one_line(e.as_ref());
            // stderr may be closed too: nothing left to report to, the code says it.
            let _ = writeln!(std::io::stderr(), "error: {msg}");
            ExitCode::from(2)
        }
    }
}

/// Whether the process started with file descriptor 1 closed (`drcbf run … >&-`).
///
/// Rust's runtime reopens a closed standard descriptor on `/dev/null` (read-write)
/// before `main`, which is what a script's own read-write `/dev/null` (Python's
/// `subprocess.DEVNULL`) looks like too; so the descriptor is looked at before the
/// runtime starts, by a constructor in `.init_array`, and a `/dev/null` of any mode
/// is an output like any other.
fn stdout_is_closed() -> bool {
    STDOUT_CLOSED_AT_START.load(std::sync::atomic::Ordering::Relaxed)
}

static STDOUT_CLOSED_AT_START: std::sync::atomic::AtomicBool =
    std::sync::atomic::AtomicBool::new(false);

#[cfg(target_os = "linux")]
#[used]
#[link_section = ".init_array"]
static CHECK_STDOUT_AT_START: extern "C" fn() = {
    extern "C" fn check() {
        // SAFETY: F_GETFD only reads the descriptor's flags; -1 (EBADF) means fd 1
        // is not open.
        if unsafe { libc::fcntl(1, libc::F_GETFD) } == -1 {
            STDOUT_CLOSED_AT_START.store(true, std::sync::atomic::Ordering::Relaxed);
        }
    }
    check
};

/// clap's message on one line: its text up to the usage block, the lines joined
/// (a missing argument's name is on the line after "were not provided:").
fn clap_one_line(e: &clap::Error) -> String {
    let text = e.render().to_string();
    let parts: Vec<&str> = text
        .lines()
        .map(str::trim)
        .take_while(|l| !l.starts_with("Usage:") && !l.starts_with("For more information"))
        .filter(|l| !l.is_empty())
        .collect();
    let joined = parts.join(" ");
    let joined = joined.trim_start_matches("error: ");
    if joined.is_empty() {
        "bad arguments".to_owned()
    } else {
        joined.to_owned()
    }
}
