//! Errors of a batch and the format constants of its records.

use super::*;

/// Errors of a batch.
#[derive(Debug, Error)]
pub enum BatchError {
    /// The batch file does not parse or names a bad key (message names it).
    #[error("{path}: {message}")]
    Spec {
        /// File.
        path: String,
        /// What is wrong.
        message: String,
    },
    /// A scenario of the grid is invalid.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// I/O on the results.
    #[error("{path}: {source}")]
    Io {
        /// Path.
        path: String,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
    /// A `--shard` that is not `k/n` with `1 ≤ k ≤ n`.
    #[error("bad --shard `{0}`: expected k/n with 1 ≤ k ≤ n")]
    Shard(String),
    /// A `--shard k/n` that splits the grid into more shards than it has jobs: some
    /// shard would write no record, and `merge` could not tell it from a lost one.
    #[error("--shard {k}/{n}: the grid has {jobs} jobs, so some shards would be empty: split it into at most {jobs}")]
    ShardTooFine {
        /// The shard asked for.
        k: usize,
        /// The number of shards.
        n: usize,
        /// Jobs in the grid.
        jobs: usize,
    },
    /// An output that cannot be written (a device, a folder, two options naming
    /// one file).
    #[error(transparent)]
    Output(#[from] crate::fsio::OutputError),
    /// Another process holds the results file's lock.
    #[error("{path} is locked by another drcbf batch{}: wait for it to finish or use another --out", holder.map(|p| format!(" (pid {p})")).unwrap_or_default())]
    Locked {
        /// The results file.
        path: String,
        /// The holder's process id, when the kernel's lock table names it.
        holder: Option<u32>,
    },
    /// Lines of a results file that are not records (not the torn last line).
    #[error("{path}: {} unreadable line{} ({}): not episode records; remove or repair them", lines.len(), if lines.len() == 1 { "" } else { "s" }, line_list(lines))]
    Unreadable {
        /// The results file.
        path: String,
        /// Their 1-based line numbers.
        lines: Vec<usize>,
    },
    /// An output that holds lines but not one episode record: another file (a
    /// scenario, notes), which appending records would corrupt.
    #[error("{path} is not a results file ({} line{} and no episode record): refusing to append to it; give --out a new file or a results file", lines, if *lines == 1 { "" } else { "s" })]
    NotResults {
        /// The file.
        path: String,
        /// How many lines it holds.
        lines: usize,
    },
    /// The results file was removed or replaced while the batch appended to it:
    /// the records written since would be lost with the unlinked file.
    #[error("{path} was removed or replaced while the batch wrote it: stopped so that no record goes to a file nobody can read; the same command resumes")]
    Vanished {
        /// The results file.
        path: String,
    },
    /// A record written in a newer record format than this build reads.
    #[error("{path}: record {record} (`{key}`) has record format {format}, newer than this drcbf's {}: read it with the drcbf that wrote it", RECORD_FORMAT)]
    NewerFormat {
        /// The results file.
        path: String,
        /// The record's key.
        key: String,
        /// Its 1-based position among the file's records.
        record: usize,
        /// Its format.
        format: u32,
    },
    /// Shard files that cannot be merged.
    #[error("batch merge: {0}")]
    Merge(String),
    /// One cell of the grid cannot run (its scenario or filter is invalid).
    #[error("cell `{cell}`: {message}")]
    Cell {
        /// The cell (its key without the seed).
        cell: String,
        /// Why.
        message: String,
    },
}

/// `2, 4, 9` (the first ten, then `…`).
pub(super) fn line_list(lines: &[usize]) -> String {
    let mut s: Vec<String> = lines.iter().take(10).map(|l| l.to_string()).collect();
    if lines.len() > 10 {
        s.push("…".into());
    }
    format!(
        "line{} {}",
        if lines.len() == 1 { "" } else { "s" },
        s.join(", ")
    )
}

/// Version of the record format. 2: records carry an [`Identity`], and non-finite
/// numbers are written explicitly (see [`nonfinite`]). Records without an
/// identity (format 0, older writers) are read, but a resume never reuses them.
pub const RECORD_FORMAT: u32 = 2;

/// The largest grid a batch may plan unless its file sets `max_jobs`.
pub const DEFAULT_MAX_JOBS: u64 = 1_000_000;

pub(super) fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> BatchError + '_ {
    move |source| BatchError::Io {
        path: path.display().to_string(),
        source,
    }
}
