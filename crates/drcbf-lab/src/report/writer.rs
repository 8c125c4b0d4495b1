//! The report writer: reads a results file, keeps the last record of each
//! episode, and writes `report.md`, `report.json` and the figures.

use std::path::{Path, PathBuf};

use drcbf_core::batch::{latest_by_key, read_results, BatchError};
use drcbf_core::fsio::write_atomic;

use super::cells::aggregate;
use super::figures::write_figures;
use super::markdown::markdown;

/// What [`write_report`] wrote, and what it noticed in the results.
#[derive(Debug, Default)]
pub struct ReportOutput {
    /// The files written.
    pub files: Vec<PathBuf>,
    /// Notes for the user: a torn last line ignored, records superseded by a
    /// later record of the same episode, records of several batch definitions.
    pub notes: Vec<String>,
}

/// Which batch definitions' records a report counts. A resume after an edit of
/// `set` or `base_seed` appends records of a new definition to the old ones; counting
/// both would count some cells' episodes twice.
#[derive(Debug, Clone, Copy)]
pub enum Definitions<'a> {
    /// The definition of the file's last record (the newest run).
    Newest,
    /// This definition ([`drcbf_core::batch::BatchSpec::batch_hash`]).
    Of(&'a str),
    /// This definition, and of it only the episodes whose keys are in the current
    /// grid: what `drcbf batch` reports (a grid shrunk on resume — fewer seeds, a
    /// filter dropped — still reported the cells it no longer has).
    Grid {
        /// The definition's hash.
        batch: &'a str,
        /// The keys of the grid's jobs.
        keys: &'a std::collections::HashSet<String>,
    },
    /// Every record (`drcbf report --all-definitions`).
    All,
}

/// Writes `report.md`, `report.json` and the plots into `dir`, each atomically.
/// Only the records of `definitions` count (the others are left out and said so);
/// each episode counts once: the last record of its key. Lines that are not
/// records (other than a torn last line) are an error naming them.
pub fn write_report(
    results: &Path,
    dir: &Path,
    definitions: Definitions<'_>,
) -> Result<ReportOutput, BatchError> {
    let mut read = read_results(results)?;
    let src = results.display().to_string();
    if !read.unreadable.is_empty() {
        return Err(BatchError::Unreadable {
            path: src,
            lines: read.unreadable,
        });
    }
    let mut notes = Vec::new();
    if read.torn_tail > 0 {
        notes.push(format!(
            "{src}: ignored a torn last line ({} bytes) of an interrupted run",
            read.torn_tail
        ));
    }
    let keep = match definitions {
        Definitions::All => None,
        Definitions::Of(h) | Definitions::Grid { batch: h, .. } => Some(h.to_owned()),
        Definitions::Newest => read.records.last().map(|r| r.identity.batch.clone()),
    };
    if let Some(keep) = keep {
        let before = read.records.len();
        let mut others: Vec<String> = Vec::new();
        read.records.retain(|r| {
            let ok = r.identity.batch == keep;
            if !ok && !others.contains(&r.identity.batch) {
                others.push(r.identity.batch.clone());
            }
            ok
        });
        let left = before - read.records.len();
        if left > 0 {
            notes.push(format!(
                "{src}: left out {left} record{} of {} other batch definition{} (an earlier `set`, `base_seed` or record format); `drcbf report --all-definitions` counts them",
                if left == 1 { "" } else { "s" },
                others.len(),
                if others.len() == 1 { "" } else { "s" },
            ));
        }
    }
    if let Definitions::Grid { keys, .. } = definitions {
        let before = read.records.len();
        read.records.retain(|r| keys.contains(&r.key));
        let left = before - read.records.len();
        if left > 0 {
            notes.push(format!(
                "{src}: left out {left} record{} of episodes no longer in the batch's grid (fewer seeds, or a filter, measure or shift dropped)",
                if left == 1 { "" } else { "s" },
            ));
        }
    }
    let (records, superseded) = latest_by_key(read.records);
    if superseded > 0 {
        notes.push(format!(
            "{src}: {superseded} records superseded by a later record of the same episode (a resume after an edit) left out"
        ));
    }
    let mut batches: Vec<&str> = records.iter().map(|r| r.identity.batch.as_str()).collect();
    batches.sort_unstable();
    batches.dedup();
    if batches.len() > 1 {
        notes.push(format!(
            "{src}: WARNING: records of {} batch definitions (different `set`, `base_seed` or record format) are counted together (--all-definitions)",
            batches.len()
        ));
    }
    if records.is_empty() {
        return Err(BatchError::Spec {
            path: src,
            message: "no episode records".into(),
        });
    }
    let cells = aggregate(&records);
    let mut files = Vec::new();
    let md = format!(
        "# Batch report\n\nSource: `{}` · {} episodes · {} cells. Intervals are 95% (Wilson for shares, normal for means).\n\n{}",
        results.display(),
        records.len(),
        cells.len(),
        markdown(&cells)
    );
    let md_path = dir.join("report.md");
    write_atomic(&md_path, md.as_bytes())?;
    files.push(md_path);
    let js_path = dir.join("report.json");
    let js = serde_json::to_string_pretty(&cells).map_err(|e| BatchError::Io {
        path: js_path.display().to_string(),
        source: std::io::Error::other(e),
    })?;
    write_atomic(&js_path, js.as_bytes())?;
    files.push(js_path);

    write_figures(dir, &src, &records, &cells, &mut files, &mut notes)?;
    Ok(ReportOutput { files, notes })
}
