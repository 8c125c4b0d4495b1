//! The `drcbf` command-line tool: argument parsing, the commands, the batch
//! runner ([`runner`]) and reports ([`report`]). The binary is the facade package's
//! `src/main.rs`, which calls [`main`].

// The output macros (`outln!`, `ewriteln!`, `out!`) come first, for the modules
// after them.
#[macro_use]
mod output;
mod args;
mod cmd;
pub mod front;
pub mod report;
pub mod runner;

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
                return match e.print() {
                    Ok(()) => ExitCode::SUCCESS,
                    Err(_) => ExitCode::from(2),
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
                clap_one_line(&e)
            );
            return ExitCode::from(2);
        }
    };
    let result = match cli.command {
        Command::Risk(a) => cmd::risk::cmd_risk(a),
        Command::Run(a) => cmd::run::cmd_run(a),
        Command::Batch(a) => cmd::batch::cmd_batch(a),
        Command::Report { results, out } => cmd::report::cmd_report(&results, out.as_deref()),
        Command::Calibrate(a) => cmd::calibrate::cmd_calibrate(a),
        Command::Scenarios { name } => cmd::scenarios::cmd_scenarios(name),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let msg = front::one_line(&e);
            // stderr may be closed too: nothing left to report to, the code says it.
            let _ = writeln!(std::io::stderr(), "error: {msg}");
            ExitCode::from(2)
        }
    }
}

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
