//! The batch runner: plans a batch, skips the jobs its results file already
//! holds, runs the rest in parallel (rayon; each episode seeded by its own seed, so
//! the records do not depend on `--jobs`) and appends one record per episode.

use std::path::PathBuf;

use drcbf_core::batch::*;
use drcbf_core::outcome::Outcome;
use drcbf_sim::episode::{self, Observer, StepView};
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// Options of [`run_batch`].
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Worker threads.
    pub jobs: usize,
    /// `(k, n)` shard.
    pub shard: Option<(usize, usize)>,
    /// Results file.
    pub out: PathBuf,
    /// Set from another thread to stop: the jobs not yet started are skipped and
    /// the records written so far are kept (a later run resumes from them).
    pub cancel: Option<Arc<AtomicBool>>,
}

impl RunOptions {
    fn cancelled(&self) -> bool {
        self.cancel
            .as_ref()
            .is_some_and(|c| c.load(Ordering::Relaxed))
    }
}

struct Trajectory(Vec<[f32; 2]>);
impl Observer for Trajectory {
    fn on_step(&mut self, v: &StepView<'_>) {
        if v.step.is_multiple_of(5) {
            self.0.push([v.position[0] as f32, v.position[1] as f32]);
        }
    }
}

/// What a front end shows of a running batch (a progress bar, notes): called
/// from the worker threads, so it is `Sync`. Every method does nothing by default.
pub trait Progress: Sync {
    /// A note about the plan, before any episode runs (a cell skipped, and why).
    fn note(&self, _text: &str) {}
    /// The episodes about to run (after skipping those already done).
    fn start(&self, _episodes: usize) {}
    /// One episode done (its record appended).
    fn episode_done(&self) {}
    /// Every episode done, or the batch stopped.
    fn finish(&self) {}
}

/// Shows nothing.
#[derive(Debug, Default, Clone, Copy)]
pub struct Silent;
impl Progress for Silent {}

/// What [`run_batch`] did.
#[derive(Debug, Default, Clone)]
pub struct BatchOutcome {
    /// Episodes run now.
    pub ran: usize,
    /// Of those, episodes that failed (outcome `failed`: a non-finite state,
    /// a filter or simulation error).
    pub failed: usize,
    /// Jobs skipped: the file held a record of the identical job.
    pub skipped: usize,
    /// Jobs re-run although the file held a record under their key: it came
    /// from a different job definition (edited `set`, scenario content,
    /// `base_seed`, or an older record format). The new record supersedes it.
    pub stale: usize,
    /// Records of the file whose key is not in this (shard of the) grid.
    pub foreign: usize,
    /// Bytes of a torn last line cut off before appending.
    pub torn_tail: usize,
    /// Lines of the file that are not records (left in place; their
    /// episodes count as not done).
    pub unreadable: Vec<usize>,
    /// Stopped by [`RunOptions::cancel`] before every job ran.
    pub cancelled: bool,
}

/// Runs one job to a record (a setup failure is a failed record, not an error).
pub fn run_job(
    spec: &BatchSpec,
    plan: &Plan,
    planned: &PlannedJob,
    models: &HashMap<String, drcbf_sim::SharedModel>,
) -> EpisodeRecord {
    let job = &planned.job;
    let identity = plan.identity(planned);
    let t0 = Instant::now();
    let failed = |reason: String| EpisodeRecord {
        key: job.key(),
        cell: job.cell(),
        job: job.clone(),
        identity: identity.clone(),
        shift_w1: f64::NAN,
        metrics: Metrics {
            outcome: Outcome::Failed,
            reason,
            ..Default::default()
        },
        timing: Timing::default(),
        trajectory: None,
        scene: None,
        shard: None,
    };
    let scn = match job.scenario(spec) {
        Ok(s) => s,
        Err(e) => return failed(e),
    };
    let Some(shared) = models.get(&model_key(job)) else {
        return failed("model not loaded".into());
    };
    let mut traj = Trajectory(Vec::new());
    let res = episode::run_episode(&scn, job.filter, job.filter.as_str(), shared, &mut traj);
    let s = match res {
        Ok(s) => s,
        Err(e) => return failed(e.to_string()),
    };
    EpisodeRecord {
        key: job.key(),
        cell: job.cell(),
        job: job.clone(),
        identity,
        shift_w1: s.shift_w1,
        metrics: Metrics::from_summary(&s, scn.goal.is_some()),
        timing: Timing {
            latency_p50_us: s.latency_p50_us,
            latency_p99_us: s.latency_p99_us,
            episode_ms: t0.elapsed().as_secs_f64() * 1e3,
        },
        trajectory: job.keep_trajectory.then_some(traj.0),
        scene: job
            .keep_trajectory
            .then(|| EpisodeScene::of(&scn, shared.robot_radius_m())),
        shard: None,
    }
}

/// One MuJoCo model per scenario and mismatch level (keyed as [`model_key`]):
/// mass, inertia, servo gains, rotor lag, friction and drag are edits of the
/// model itself.
fn load_models(spec: &BatchSpec) -> Result<HashMap<String, drcbf_sim::SharedModel>, BatchError> {
    let mut models = HashMap::new();
    for s in &spec.scenarios {
        let base = load_scenario(s, &spec.set)?;
        for m in &spec.mismatches {
            let mut scn = base.clone();
            if !m.is_none() {
                scn.mismatch = m.clone();
            }
            let model = episode::load_model(&scn).map_err(|e| BatchError::Spec {
                path: s.clone(),
                message: e.to_string(),
            })?;
            models.insert(format!("{s}|{}", mismatch_label(m)), model);
        }
    }
    Ok(models)
}

/// Drops the jobs whose identical record the results file holds (counted as
/// skipped), keeps those it holds under another definition (stale, re-run), and
/// counts the file's records of no job here (foreign).
fn skip_done(jobs: &mut Vec<PlannedJob>, records: Vec<EpisodeRecord>, outcome: &mut BatchOutcome) {
    // Key → job hashes the file holds (`None`: a record without identity).
    let mut held: HashMap<String, Vec<Option<u64>>> = HashMap::new();
    for r in records {
        held.entry(r.key)
            .or_default()
            .push(parse_job_hash(&r.identity.job));
    }
    // Keys are unique in a plan: what is left in `held` afterwards is foreign.
    jobs.retain(|j| match held.remove(&j.job.key()) {
        Some(ids) if ids.contains(&Some(j.job_hash)) => {
            outcome.skipped += 1;
            false
        }
        Some(_) => {
            outcome.stale += 1;
            true
        }
        None => true,
    });
    outcome.foreign = held.values().map(Vec::len).sum();
}

/// Runs (or resumes) a batch, showing nothing: [`run_batch_with`] and [`Silent`].
pub fn run_batch(spec: &BatchSpec, opts: &RunOptions) -> Result<BatchOutcome, BatchError> {
    run_batch_with(spec, opts, &Silent)
}

/// Runs (or resumes) a batch. Planning comes first and touches no file:
/// every cell's scenario is resolved and its filter built, so a bad cell is
/// an error naming it before any episode runs. Then the results file is
/// locked, read, and every job whose identical record it holds is skipped.
/// `progress` hears of the plan's notes and of each episode done.
pub fn run_batch_with(
    spec: &BatchSpec,
    opts: &RunOptions,
    progress: &dyn Progress,
) -> Result<BatchOutcome, BatchError> {
    let models = load_models(spec)?;
    let mut plan = spec.plan_with(&mut |job, scn| {
        let shared = models
            .get(&model_key(job))
            .ok_or_else(|| "model not loaded".to_owned())?;
        episode::build_filter(scn, job.filter, shared, scn.seed)
            .map(drop)
            .map_err(|e| e.to_string())
    })?;
    for why in &plan.skipped {
        progress.note(&format!("cell {why}"));
    }
    // A model whose contacts cannot see the robot touch an obstacle: its collisions
    // are counted by distance, which the user should know before reading a 0.
    let mut blind: Vec<(&String, &str)> = models
        .iter()
        .filter_map(|(k, m)| m.contact_blind().map(|why| (k, why)))
        .collect();
    blind.sort();
    for (key, why) in blind {
        let scenario = key.split('|').next().unwrap_or(key);
        progress.note(&format!(
            "scenario {scenario}: MuJoCo's contacts cannot see the robot touch an obstacle ({why}); collisions are counted where mj_geomDistance finds a robot geom inside one"
        ));
    }
    let mut jobs = std::mem::take(&mut plan.jobs);
    if let Some((k, n)) = opts.shard {
        // An empty shard writes no record, so `merge` could not tell it from a
        // missing one.
        if n > jobs.len() {
            return Err(BatchError::ShardTooFine {
                k,
                n,
                jobs: jobs.len(),
            });
        }
        jobs = shard(jobs, k, n);
    }
    let tag = opts.shard.map(|(k, n)| ShardTag { k, n });
    let (writer, read) = ResultsWriter::open(&opts.out)?;
    let mut outcome = BatchOutcome {
        torn_tail: read.torn_tail,
        unreadable: read.unreadable,
        ..Default::default()
    };
    skip_done(&mut jobs, read.records, &mut outcome);
    let writer = Mutex::new(writer);
    progress.start(jobs.len());
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.jobs.max(1))
        .build()
        .map_err(|e| BatchError::Io {
            path: "thread pool".into(),
            source: std::io::Error::other(e),
        })?;
    let first_err: Mutex<Option<BatchError>> = Mutex::new(None);
    let failed = AtomicUsize::new(0);
    let ran = AtomicUsize::new(0);
    pool.install(|| {
        use rayon::prelude::*;
        jobs.par_iter().for_each(|job| {
            if opts.cancelled() {
                return;
            }
            let mut rec = run_job(spec, &plan, job, &models);
            rec.shard = tag;
            ran.fetch_add(1, Ordering::Relaxed);
            if rec.metrics.outcome == Outcome::Failed {
                failed.fetch_add(1, Ordering::Relaxed);
            }
            if let Ok(mut w) = writer.lock() {
                if let Err(e) = w.append(&rec) {
                    if let Ok(mut fe) = first_err.lock() {
                        fe.get_or_insert(e);
                    }
                }
            }
            progress.episode_done();
        });
    });
    progress.finish();
    if let Some(e) = first_err.into_inner().ok().flatten() {
        return Err(e);
    }
    outcome.ran = ran.into_inner();
    outcome.failed = failed.into_inner();
    outcome.cancelled = opts.cancelled();
    Ok(outcome)
}
