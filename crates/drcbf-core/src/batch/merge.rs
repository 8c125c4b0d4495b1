//! Merging shard outputs of one batch.

use std::collections::BTreeSet;

use super::*;

/// What [`merge`] did.
#[derive(Debug, Default, Clone)]
pub struct MergeOutcome {
    /// Records written.
    pub episodes: usize,
    /// Records dropped because another input held the same job (same key and
    /// job identity).
    pub duplicates: usize,
    /// Records dropped because a later line of the same input re-ran the key.
    pub superseded: usize,
    /// Inputs whose torn last line was ignored.
    pub torn: Vec<PathBuf>,
    /// The split the records were run in (`n` of their `k/n`), if they say.
    pub shards: Option<usize>,
    /// Shards of that split no input held (merged anyway: `allow_missing`).
    pub missing_shards: Vec<usize>,
}

/// Merges the results files of one batch's shards into `out` (sorted by key,
/// written atomically). Refused: no inputs, a missing or empty input, an input
/// with unreadable lines, inputs of different batches (name or [`Identity`]),
/// the same scenario name with different content, the same key with different
/// job identities, records of different splits (`k/n` with different `n`), an
/// incomplete set of shards unless `allow_missing` (then
/// [`MergeOutcome::missing_shards`] names them), and an `out` that a running batch
/// holds locked.
pub fn merge(
    inputs: &[PathBuf],
    out: &Path,
    allow_missing: bool,
) -> Result<MergeOutcome, BatchError> {
    let fail = |m: String| Err(BatchError::Merge(m));
    if inputs.is_empty() {
        return fail("give the shard results files to merge".into());
    }
    let target = crate::fsio::resolve_output(out)?;
    // Replacing a file a batch is appending to would lose its later records.
    let _held = match std::fs::File::open(&target) {
        Ok(f) => {
            lock_exclusive(&f, out)?;
            Some(f)
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(e) => return Err(io_err(out)(e)),
    };
    let mut outcome = MergeOutcome::default();
    let mut seen = Seen::default();
    for (i, p) in inputs.iter().enumerate() {
        let r = read_results(p)?;
        if !r.unreadable.is_empty() {
            return Err(BatchError::Unreadable {
                path: p.display().to_string(),
                lines: r.unreadable,
            });
        }
        if r.torn_tail > 0 {
            outcome.torn.push(p.clone());
        }
        if r.records.is_empty() {
            return fail(format!("{} holds no episode records", p.display()));
        }
        let (recs, superseded) = latest_by_key(r.records);
        outcome.superseded += superseded;
        for rec in recs {
            seen.add(inputs, i, rec).map_err(BatchError::Merge)?;
        }
    }
    outcome.duplicates = seen.duplicates;
    if let Some((n, _)) = seen.split {
        outcome.missing_shards = seen
            .missing_shards(n, allow_missing)
            .map_err(BatchError::Merge)?;
        outcome.shards = Some(n);
    }
    // A complete merge is the unsharded run, record for record; an incomplete one
    // keeps its tags, so merging the missing shards in later is checked again.
    let complete = outcome.missing_shards.is_empty();
    write_records(&mut seen.all, complete, &target, out)?;
    outcome.episodes = seen.all.len();
    Ok(outcome)
}

/// What a merge has read so far, each new record checked against it.
#[derive(Default)]
struct Seen {
    /// The records by key, with the input that first held each.
    all: BTreeMap<String, (EpisodeRecord, usize)>,
    /// `(batch name, batch identity, first input)`.
    batch: Option<(String, String, usize)>,
    /// Per scenario name, its content hash and the first input running it.
    scenarios: BTreeMap<String, (String, usize)>,
    /// The split (n, first input saying it) and the shards seen.
    split: Option<(usize, usize)>,
    shards: BTreeSet<usize>,
    /// Records of a job another input already held.
    duplicates: usize,
}

impl Seen {
    /// Adds record `rec` of input `i` (of `inputs`), or says why the inputs are not
    /// the shards of one batch.
    fn add(&mut self, inputs: &[PathBuf], i: usize, rec: EpisodeRecord) -> Result<(), String> {
        let p = &inputs[i];
        let id = &rec.identity;
        match &self.batch {
            None => self.batch = Some((id.batch_name.clone(), id.batch.clone(), i)),
            Some((name, hash, j)) if *name != id.batch_name || *hash != id.batch => {
                let why = if *name != id.batch_name {
                    format!("batch `{name}` and batch `{}`", id.batch_name)
                } else {
                    format!(
                        "batch `{name}` with different `set`, `base_seed` or record format (identity {hash} and {})",
                        id.batch
                    )
                };
                return Err(format!(
                    "{} and {} hold different batches ({why}): merge the shards of one batch definition",
                    inputs[*j].display(),
                    p.display()
                ));
            }
            Some(_) => {}
        }
        if let Some(ShardTag { k, n }) = rec.shard {
            match self.split {
                None => self.split = Some((n, i)),
                Some((m, j)) if m != n => {
                    return Err(format!(
                        "{} holds shards of {m} and {} of {n}: merge the shards of one split",
                        inputs[j].display(),
                        p.display()
                    ));
                }
                Some(_) => {}
            }
            self.shards.insert(k);
        }
        match self.scenarios.get(&rec.job.scenario) {
            None => {
                self.scenarios
                    .insert(rec.job.scenario.clone(), (id.scenario.clone(), i));
            }
            Some((h, j)) if *h != id.scenario => {
                return Err(format!(
                    "{} and {} ran different contents of scenario `{}`",
                    inputs[*j].display(),
                    p.display(),
                    rec.job.scenario
                ));
            }
            Some(_) => {}
        }
        match self.all.get(&rec.key) {
            None => {
                self.all.insert(rec.key.clone(), (rec, i));
            }
            Some((old, j)) if old.identity.job != rec.identity.job => {
                return Err(format!(
                    "{} and {} hold different jobs under one key `{}`",
                    inputs[*j].display(),
                    p.display(),
                    rec.key
                ));
            }
            Some(_) => self.duplicates += 1,
        }
        Ok(())
    }

    /// The shards of the split into `n` no input held: refused unless
    /// `allow_missing`.
    fn missing_shards(&self, n: usize, allow_missing: bool) -> Result<Vec<usize>, String> {
        let missing: Vec<usize> = (1..=n).filter(|k| !self.shards.contains(k)).collect();
        if !missing.is_empty() && !allow_missing {
            let names: Vec<String> = missing.iter().map(|k| format!("{k}/{n}")).collect();
            return Err(format!(
                "shard{} {} of the {n} missing: give {} results file{}, or --allow-missing to merge without {}",
                if missing.len() == 1 { "" } else { "s" },
                names.join(", "),
                if missing.len() == 1 { "its" } else { "their" },
                if missing.len() == 1 { "" } else { "s" },
                if missing.len() == 1 { "it" } else { "them" },
            ));
        }
        Ok(missing)
    }
}

/// Writes the records, sorted by key, atomically to `target` (named `out` in
/// errors); `complete` drops their shard tags.
fn write_records(
    all: &mut BTreeMap<String, (EpisodeRecord, usize)>,
    complete: bool,
    target: &Path,
    out: &Path,
) -> Result<(), BatchError> {
    let mut f = std::io::BufWriter::new(crate::fsio::AtomicFile::create(target)?);
    for (r, _) in all.values_mut() {
        if complete {
            r.shard = None;
        }
        let line = serde_json::to_string(r).map_err(|e| BatchError::Io {
            path: out.display().to_string(),
            source: std::io::Error::other(e),
        })?;
        writeln!(f, "{line}").map_err(io_err(out))?;
    }
    let f = f
        .into_inner()
        .map_err(|e| io_err(out)(std::io::Error::other(e.to_string())))?;
    f.commit()?;
    Ok(())
}

/// Keys already present in a results file.
pub fn done_keys(path: &Path) -> Result<HashSet<String>, BatchError> {
    Ok(read_records(path)?.into_iter().map(|r| r.key).collect())
}
