//! The application's errors: each names the bad value, and one that wraps
//! another says only what it adds (its cause is its `source`), so a chain of
//! causes reads as one line ([`one_line`], [`chain_text`]).

use drcbf_core::batch::BatchError;
use drcbf_core::fsio::OutputError;
use drcbf_core::scenario::ScenarioError;
use drcbf_sim::episode::EpisodeError;

/// What the application services refuse or fail at.
#[derive(Debug, thiserror::Error)]
pub enum LabError {
    /// Both a built-in scenario name and a scenario file were given.
    #[error("give a built-in scenario name or --config FILE, not both")]
    BothScenarioSources,
    /// Neither a built-in scenario name nor a scenario file was given.
    #[error(
        "name a scenario (dubins, quadcopter, quadcopter-path, diffdrive) or give --config FILE"
    )]
    NoScenario,
    /// A scenario that does not load or validate.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// An output that cannot be written (or would replace an input).
    #[error(transparent)]
    Output(#[from] OutputError),
    /// A batch that does not plan, run or report.
    #[error(transparent)]
    Batch(#[from] BatchError),
    /// The model of a scenario does not load, or a filter cannot be built.
    #[error(transparent)]
    Episode(#[from] EpisodeError),
    /// A controller name that is not a filter kind.
    #[error("unknown controller `{name}` in --compare (one of {known})")]
    UnknownController {
        /// The name given.
        name: String,
        /// Every spelling there is.
        known: &'static str,
    },
    /// A controller named twice (also through an alias).
    #[error("controller `{label}` is given twice in --compare{alias}: each runs once")]
    DuplicateController {
        /// The name as given the second time.
        label: String,
        /// ` (as `first` too)` when the first spelling differed, else empty.
        alias: String,
    },
    /// An episode of a controller stopped with an error (its cause is the source).
    #[error("controller {label}")]
    Controller {
        /// The controller's label.
        label: String,
        /// Why its episode stopped.
        #[source]
        source: EpisodeError,
    },
    /// An episode ran to its end with outcome `failed` (its plant diverged or its
    /// filter gave up).
    #[error("controller {controller}: the episode failed at step {step}: {reason}")]
    EpisodeFailed {
        /// The controller's label.
        controller: String,
        /// The step it failed at.
        step: usize,
        /// Why.
        reason: String,
    },
    /// A search or run parameter out of its range (`--radius`, `--budget`, …).
    #[error("{name} = {value} must {rule}")]
    Parameter {
        /// The parameter's name, as the command line spells it.
        name: &'static str,
        /// The value given.
        value: String,
        /// What it must satisfy.
        rule: String,
    },
    /// Every episode of a search failed (its plant diverged or its filter gave up):
    /// there is no worst case to report.
    #[error("every one of the {episodes} episodes failed, so nothing was searched (the first: {reason})")]
    AllFailed {
        /// Episodes run.
        episodes: usize,
        /// Why the first failed one did.
        reason: String,
    },
    /// A count or level outside the range a table takes (`--reps`, `--n`,
    /// `--confidence`).
    #[error("{name} {value} must be in {range}")]
    OutOfRange {
        /// The parameter's name, as the command line spells it.
        name: &'static str,
        /// The value given.
        value: String,
        /// The range it must lie in.
        range: &'static str,
    },
    /// A request the scenario cannot serve (say, a planar search of a robot
    /// without a planar start).
    #[error("{0}")]
    Unsupported(String),
    /// Writing a result failed (standard output closed, a full disk).
    #[error(transparent)]
    Io(#[from] std::io::Error),
    /// The thread pool of a parallel run could not start.
    #[error("thread pool: {0}")]
    ThreadPool(String),
}

/// An error's chain of causes on one line, skipping a cause that its parent's
/// message already quotes (how the command line reports every error).
pub fn one_line(e: &(dyn std::error::Error + 'static)) -> String {
    let mut msg = String::new();
    let mut cause = Some(e);
    while let Some(c) = cause {
        let text = c.to_string();
        if !msg.contains(&text) {
            if !msg.is_empty() {
                msg.push_str(": ");
            }
            msg.push_str(&text);
        }
        cause = c.source();
    }
    printable(&msg)
}

/// Every message of an error's chain of causes, joined by `: ` (as a summary
/// document stores the error that made its run incomplete).
pub fn chain_text(e: &(dyn std::error::Error + 'static)) -> String {
    let mut parts = Vec::new();
    let mut cause = Some(e);
    while let Some(c) = cause {
        parts.push(c.to_string());
        cause = c.source();
    }
    parts.join(": ")
}

/// The most characters an error line shows: messages quote the user's input,
/// which may be a whole file.
const MAX_LINE_CHARS: usize = 2000;

/// `s` as one printable line: line breaks and tabs are spaces, other control
/// characters are escaped (`\r`, `\u{1b}`), so a quoted input cannot move the
/// cursor or rewrite the terminal; cut to [`MAX_LINE_CHARS`] with an ellipsis.
pub fn printable(s: &str) -> String {
    let mut out = String::with_capacity(s.len().min(MAX_LINE_CHARS + 8));
    for (i, c) in s.chars().enumerate() {
        if i == MAX_LINE_CHARS {
            out.push('…');
            break;
        }
        match c {
            '\n' | '\t' => out.push(' '),
            c if c.is_control() => out.extend(c.escape_default()),
            c => out.push(c),
        }
    }
    out
}
