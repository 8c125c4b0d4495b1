//! `drcbf report`: the tables and plots of a results file, written beside it
//! (or into `--out`).

use std::path::{Path, PathBuf};

use anyhow::Result;

/// Writes the report of `results` into `out` (default: `report/` beside it).
pub(crate) fn cmd_report(
    results: &Path,
    out: Option<&Path>,
    definitions: drcbf_lab::report::Definitions<'_>,
) -> Result<()> {
    let dir = match out {
        Some(d) => d.to_path_buf(),
        None => results
            .parent()
            .map(|p| p.join("report"))
            .unwrap_or_else(|| PathBuf::from("report")),
    };
    let rep = drcbf_lab::report::write_report(results, &dir, definitions)?;
    for n in &rep.notes {
        ewriteln!("note: {n}");
    }
    for f in rep.files {
        outln!("wrote {}", f.display());
    }
    Ok(())
}
