//! `drcbf batch`: runs (or resumes) a Monte-Carlo batch with the parallel
//! runner and reports it, or merges shard outputs (`drcbf batch merge`).

use std::path::{Path, PathBuf};

use anyhow::{anyhow, Result};

use drcbf_core::batch::{self, BatchSpec};

use crate::args::{BatchArgs, BatchSub};
use drcbf_lab::runner::{self, BatchOutcome, RunOptions};

/// `drcbf batch`: runs (or resumes) a batch, then writes its report; or merges
/// shard outputs.
pub(crate) fn cmd_batch(a: BatchArgs) -> Result<()> {
    if let Some(BatchSub::Merge {
        out,
        inputs,
        allow_missing,
    }) = a.merge
    {
        return cmd_merge(&out, &inputs, allow_missing);
    }
    let path = a
        .batch
        .ok_or_else(|| anyhow!("give a batch file: drcbf batch <batch.toml>"))?;
    let spec = BatchSpec::from_file(&path)?;
    let shard = a.shard.as_deref().map(batch::parse_shard).transpose()?;
    let out = match (a.out, shard) {
        (Some(o), _) => o,
        (None, Some((k, n))) => {
            PathBuf::from(format!("results/{}/episodes.{k}-of-{n}.jsonl", spec.name))
        }
        (None, None) => PathBuf::from(format!("results/{}/episodes.jsonl", spec.name)),
    };
    // Appending the results to the batch file itself would corrupt it; a device
    // or folder is refused here, before planning.
    drcbf_core::fsio::check_distinct(&[("the batch file", &path), ("--out", &out)])?;
    let report_dir = out
        .parent()
        .map(|p| p.join("report"))
        .unwrap_or_else(|| PathBuf::from("report"));
    if !a.no_report && shard.is_none() && report_dir.exists() {
        // A report that cannot be written is found now, not after the last episode.
        drcbf_core::fsio::probe_output(&report_dir.join("report.md"))?;
    }
    let jobs = match a.jobs {
        // clap bounds it to 1 ..= MAX_JOBS.
        Some(j) => usize::try_from(j).unwrap_or(crate::args::MAX_JOBS),
        None => std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1),
    };
    let opts = RunOptions {
        jobs,
        shard,
        out: out.clone(),
        cancel: None,
    };
    let bar = crate::progress::Bar::new(std::io::IsTerminal::is_terminal(&std::io::stderr()));
    let t0 = std::time::Instant::now();
    let o = runner::run_batch_with(&spec, &opts, &bar)?;
    let secs = t0.elapsed().as_secs_f64();
    // The report is written before anything goes to standard output, which may be
    // a closed pipe (`drcbf batch f.toml | true`): the results never come without it.
    let report = if !a.no_report && shard.is_none() {
        let hash = spec.batch_hash();
        let keys = spec.jobs().iter().map(|j| j.key()).collect();
        Some(drcbf_lab::report::write_report(
            &out,
            &report_dir,
            drcbf_lab::report::Definitions::Grid {
                batch: &hash,
                keys: &keys,
            },
        )?)
    } else {
        None
    };
    print_outcome(&spec.name, &out, &o, secs, jobs)?;
    if let Some(rep) = report {
        for n in &rep.notes {
            ewriteln!("note: {n}");
        }
        for f in rep.files {
            outln!("wrote {}", f.display());
        }
    }
    Ok(())
}

/// `drcbf batch merge`: combines shard outputs into `out`.
fn cmd_merge(out: &Path, inputs: &[PathBuf], allow_missing: bool) -> Result<()> {
    // The output must not be one of the shards it reads.
    drcbf_lab::front::check_not_inputs(
        &[("--out", out)],
        inputs.iter().map(|p| ("an input shard", p.as_path())),
    )?;
    let m = batch::merge(inputs, out, allow_missing)?;
    if let (Some(n), false) = (m.shards, m.missing_shards.is_empty()) {
        let names: Vec<String> = m
            .missing_shards
            .iter()
            .map(|k| format!("{k}/{n}"))
            .collect();
        ewriteln!(
            "WARNING: merged without shard{} {} (--allow-missing): the result is incomplete",
            if names.len() == 1 { "" } else { "s" },
            names.join(", ")
        );
    }
    for p in &m.torn {
        ewriteln!(
            "note: {}: ignored a torn last line of an interrupted run",
            p.display()
        );
    }
    let mut dropped = Vec::new();
    if m.duplicates > 0 {
        dropped.push(format!(
            "{} duplicate record{} (same job in several inputs)",
            m.duplicates,
            if m.duplicates == 1 { "" } else { "s" }
        ));
    }
    if m.superseded > 0 {
        dropped.push(format!(
            "{} superseded by a later record of the same episode",
            m.superseded
        ));
    }
    let dropped = if dropped.is_empty() {
        String::new()
    } else {
        format!("; dropped {}", dropped.join(", "))
    };
    outln!(
        "merged {} episodes into {}{dropped}",
        m.episodes,
        out.display()
    );
    Ok(())
}

/// Reports what a batch run did: notes and warnings on the results file, then
/// the one-line tally.
fn print_outcome(name: &str, out: &Path, o: &BatchOutcome, secs: f64, jobs: usize) -> Result<()> {
    if o.torn_tail > 0 {
        ewriteln!(
            "note: {}: cut off a torn last line ({} bytes) of an interrupted run; its episode ran again",
            out.display(),
            o.torn_tail
        );
    }
    if !o.unreadable.is_empty() {
        ewriteln!(
            "WARNING: {}: {} unreadable line{} ({}) left in place and ignored (an episode they held is run again); `report` and `merge` refuse the file until the lines are removed",
            out.display(),
            o.unreadable.len(),
            if o.unreadable.len() == 1 { "" } else { "s" },
            o.unreadable
                .iter()
                .take(10)
                .map(|l| format!("line {l}"))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let failed = if o.failed > 0 {
        format!(" ({} failed)", o.failed)
    } else {
        String::new()
    };
    let mut ignored = String::new();
    if o.stale > 0 {
        ignored.push_str(&format!(
            ", ignored {} from a different job definition or an older record format (re-run)",
            o.stale
        ));
    }
    if o.foreign > 0 {
        ignored.push_str(&format!(
            ", {} records not in this grid left alone",
            o.foreign
        ));
    }
    outln!(
        "batch {}: ran {} episodes{failed}, skipped {} already done{ignored}, in {secs:.1} s with {jobs} jobs ({:.1} episodes/s) -> {}",
        name,
        o.ran,
        o.skipped,
        if secs > 0.0 { o.ran as f64 / secs } else { 0.0 },
        out.display()
    );
    Ok(())
}
