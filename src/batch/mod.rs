//! Monte-Carlo batches: a grid of scenarios × filters × risk parameters × true-noise
//! shifts × seeds, run in parallel, one JSON line per episode, resumable, shardable.
//!
//! * **Deterministic.** The job list is the grid in a fixed order; every episode is
//!   seeded by its own seed, so results never depend on `--jobs` or on order.
//! * **Crash-safe.** Each finished episode is appended as one line and flushed; a
//!   killed batch keeps them, and the same command resumes, skipping every key it
//!   finds (a torn last line is ignored and its episode re-run).
//! * **Shards.** `--shard k/n` keeps job `i` iff `i mod n = k − 1`; `merge` combines
//!   shard outputs (deduplicated by key, sorted).

pub mod report;

use std::collections::{BTreeMap, HashSet};
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::filter::SampleSource;
use crate::noise::Noise;
use crate::scenario::{MeasureName, Scenario, ScenarioError};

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
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> BatchError + '_ {
    move |source| BatchError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// A shift of the true noise against the controller's nominal Gaussian `N(μ, σ²)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Shift {
    /// The true noise is the nominal.
    None,
    /// `N(μ + delta, σ²)`.
    Mean {
        /// Shift of the mean.
        delta: f64,
    },
    /// `N(μ, (factor σ)²)`.
    Scale {
        /// Inflation factor.
        factor: f64,
    },
    /// Laplace with the nominal's mean and standard deviation.
    Laplace {
        /// Extra mean shift.
        #[serde(default)]
        delta: f64,
    },
    /// Student-t with ν degrees of freedom, the nominal's mean and standard deviation.
    StudentT {
        /// Degrees of freedom ν > 2.
        dof: f64,
    },
    /// `(1 − weight) N(μ, σ²) + weight N(μ + offset, σ²)`.
    Mixture {
        /// Weight of the shifted component.
        weight: f64,
        /// Offset of its mean.
        offset: f64,
    },
    /// The CVaR-worst law at level `alpha` in the type-1 Wasserstein ball of
    /// radius `radius` around the nominal ([`Noise::CvarWorst`]): the upper
    /// `1 − alpha` tail moved up, by `radius / (1 − alpha)` without a cap, never
    /// above `hi` with one. Works for any (continuous) nominal law.
    CvarWorst {
        /// Ball radius r ≥ 0 (W1 to the nominal is exactly r).
        radius: f64,
        /// CVaR level α ∈ (0, 1).
        alpha: f64,
        /// Optional support upper bound nothing is moved above.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        hi: Option<f64>,
    },
    /// The chance-worst law at `threshold` in the ball of radius `radius` around
    /// the nominal ([`Noise::ChanceWorst`]): the mass just below the threshold
    /// moved just above it. Works for any (continuous) nominal law.
    ChanceWorst {
        /// Ball radius r ≥ 0 (W1 to the nominal is exactly r).
        radius: f64,
        /// Threshold t of the chance `P(w > t)`.
        threshold: f64,
    },
}

impl Shift {
    /// Short label used in keys and tables.
    pub fn label(&self) -> String {
        match self {
            Shift::None => "none".into(),
            Shift::Mean { delta } => format!("mean{delta:+}"),
            Shift::Scale { factor } => format!("scale×{factor}"),
            Shift::Laplace { delta } => format!("laplace{delta:+}"),
            Shift::StudentT { dof } => format!("t{dof}"),
            Shift::Mixture { weight, offset } => format!("mix{weight}@{offset:+}"),
            Shift::CvarWorst { radius, alpha, hi } => match hi {
                Some(h) => format!("cvar-worst r={radius} α={alpha} hi={h}"),
                None => format!("cvar-worst r={radius} α={alpha}"),
            },
            Shift::ChanceWorst { radius, threshold } => {
                format!("chance-worst r={radius} @{threshold}")
            }
        }
    }

    /// The true noise for a nominal law.
    pub fn apply(&self, nominal: &Noise) -> Result<Noise, String> {
        // The adversarial laws are push-forwards of any continuous nominal.
        let adversarial = match *self {
            Shift::CvarWorst { radius, alpha, hi } => Some(Noise::CvarWorst {
                base: Box::new(nominal.clone()),
                alpha,
                radius,
                hi,
            }),
            Shift::ChanceWorst { radius, threshold } => Some(Noise::ChanceWorst {
                base: Box::new(nominal.clone()),
                threshold,
                radius,
            }),
            _ => None,
        };
        if let Some(n) = adversarial {
            n.validate().map_err(|e| e.to_string())?;
            return Ok(n);
        }
        let Noise::Gaussian { mean, std } = *nominal else {
            return match self {
                Shift::None => Ok(nominal.clone()),
                _ => Err("shifts are defined against a Gaussian controller_noise".into()),
            };
        };
        let n = match *self {
            Shift::None => nominal.clone(),
            Shift::Mean { delta } => Noise::Gaussian {
                mean: mean + delta,
                std,
            },
            Shift::Scale { factor } => Noise::Gaussian {
                mean,
                std: factor * std,
            },
            Shift::Laplace { delta } => Noise::Laplace {
                mean: mean + delta,
                scale: std / std::f64::consts::SQRT_2,
            },
            Shift::StudentT { dof } => {
                if dof <= 2.0 {
                    return Err(format!(
                        "student-t dof = {dof} must exceed 2 (finite variance)"
                    ));
                }
                Noise::StudentT {
                    mean,
                    scale: std * ((dof - 2.0) / dof).sqrt(),
                    dof,
                }
            }
            Shift::Mixture { weight, offset } => Noise::Mixture {
                mean1: mean,
                std1: std,
                mean2: mean + offset,
                std2: std,
                weight,
            },
            Shift::CvarWorst { .. } | Shift::ChanceWorst { .. } => {
                unreachable!("handled above")
            }
        };
        n.validate().map_err(|e| e.to_string())?;
        Ok(n)
    }
}

/// A batch file.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BatchSpec {
    /// Name (the default output folder is `results/<name>`).
    pub name: String,
    /// Built-in scenario names or scenario files.
    pub scenarios: Vec<String>,
    /// Filters.
    pub filters: Vec<String>,
    /// Risk measures (DR filters only; others run once).
    #[serde(default = "default_measures")]
    pub measures: Vec<MeasureName>,
    /// CVaR levels.
    #[serde(default = "default_alphas")]
    pub alphas: Vec<f64>,
    /// Ball radii (DR filters).
    #[serde(default = "default_eps")]
    pub epsilons: Vec<f64>,
    /// Sample counts (DR filters).
    #[serde(default = "default_ns")]
    pub n_samples: Vec<usize>,
    /// True-noise shifts.
    #[serde(default = "default_shifts")]
    pub shifts: Vec<Shift>,
    /// Where the controller's samples come from (`filter.samples`): `nominal`,
    /// `true`, `window`.
    #[serde(default = "default_sources")]
    pub samples: Vec<SampleSource>,
    /// Seeds per cell.
    pub seeds: u64,
    /// First seed.
    #[serde(default)]
    pub base_seed: u64,
    /// Scenario overrides applied to every episode (`key=value`).
    #[serde(default)]
    pub set: Vec<String>,
    /// How many seeds per cell keep a (downsampled) trajectory for plots.
    #[serde(default = "default_traj")]
    pub trajectories_per_cell: u64,
}

fn default_measures() -> Vec<MeasureName> {
    vec![MeasureName::Worst]
}
fn default_alphas() -> Vec<f64> {
    vec![0.95]
}
fn default_eps() -> Vec<f64> {
    vec![0.01]
}
fn default_ns() -> Vec<usize> {
    vec![100]
}
fn default_shifts() -> Vec<Shift> {
    vec![Shift::None]
}
fn default_sources() -> Vec<SampleSource> {
    vec![SampleSource::Nominal]
}
fn default_traj() -> u64 {
    1
}

/// One episode of the grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Job {
    /// Scenario name or file.
    pub scenario: String,
    /// Filter.
    pub filter: String,
    /// Measure (`-` for filters without a risk layer).
    pub measure: String,
    /// α.
    pub alpha: f64,
    /// ε.
    pub epsilon: f64,
    /// N_s.
    pub n_samples: usize,
    /// Shift.
    pub shift: Shift,
    /// Where the controller's samples come from.
    #[serde(default)]
    pub samples: SampleSource,
    /// Seed.
    pub seed: u64,
    /// Keep a trajectory.
    pub keep_trajectory: bool,
}

impl Job {
    /// The cell (everything but the seed).
    pub fn cell(&self) -> String {
        // The nominal source keeps the keys of records written before the axis.
        let source = match self.samples {
            SampleSource::Nominal => String::new(),
            s => format!("|samples={}", s.as_str()),
        };
        format!(
            "{}|{}|{}|a={}|e={}|n={}|{}{source}",
            self.scenario,
            self.filter,
            self.measure,
            self.alpha,
            self.epsilon,
            self.n_samples,
            self.shift.label()
        )
    }

    /// Unique key of the episode.
    pub fn key(&self) -> String {
        format!("{}|seed={}", self.cell(), self.seed)
    }

    /// The scenario of this job with its overrides applied.
    pub fn scenario(&self, spec: &BatchSpec) -> Result<Scenario, String> {
        let mut ov = spec.set.clone();
        ov.push(format!("filter.kind=\"{}\"", self.filter));
        if self.measure != "-" {
            ov.push(format!("filter.measure=\"{}\"", self.measure));
            ov.push(format!("filter.epsilon={}", fmt_f(self.epsilon)));
            ov.push(format!("filter.n_samples={}", self.n_samples));
        }
        ov.push(format!("filter.alpha={}", fmt_f(self.alpha)));
        ov.push(format!("filter.samples=\"{}\"", self.samples.as_str()));
        ov.push(format!("seed={}", self.seed));
        let base = load_scenario(&self.scenario, &ov).map_err(|e| e.to_string())?;
        let mut s = base;
        s.true_noise = self.shift.apply(&s.controller_noise)?;
        s.validate().map_err(|e| e.to_string())?;
        Ok(s)
    }
}

fn fmt_f(v: f64) -> String {
    // TOML needs a decimal point or exponent for floats.
    let s = format!("{v:?}");
    if s.contains('.') || s.contains('e') || s.contains("inf") || s.contains("NaN") {
        s
    } else {
        format!("{s}.0")
    }
}

/// A built-in name or a file.
pub fn load_scenario(name: &str, overrides: &[String]) -> Result<Scenario, ScenarioError> {
    if crate::scenario::BUILTINS.iter().any(|(n, _)| *n == name) {
        Scenario::builtin(name, overrides)
    } else {
        Scenario::from_file(Path::new(name), overrides)
    }
}

fn uses_risk(filter: &str) -> bool {
    !matches!(filter, "cbf" | "none" | "nominal")
}

impl BatchSpec {
    /// Reads and checks a batch file.
    pub fn from_file(path: &Path) -> Result<Self, BatchError> {
        let text = std::fs::read_to_string(path).map_err(io_err(path))?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Parses and checks batch TOML.
    pub fn from_toml_str(text: &str, source: &str) -> Result<Self, BatchError> {
        let spec: BatchSpec = toml::from_str(text).map_err(|e| BatchError::Spec {
            path: source.to_owned(),
            message: e.to_string().trim().replace('\n', " "),
        })?;
        let bad = |m: String| BatchError::Spec {
            path: source.to_owned(),
            message: m,
        };
        if spec.scenarios.is_empty() {
            return Err(bad("`scenarios` is empty".into()));
        }
        if spec.filters.is_empty() {
            return Err(bad("`filters` is empty".into()));
        }
        for f in &spec.filters {
            if crate::filter::FilterKind::parse(f).is_none() {
                return Err(bad(format!(
                    "`filters`: unknown filter `{f}` (one of {})",
                    crate::filter::FilterKind::NAMES
                )));
            }
        }
        if spec.seeds == 0 {
            return Err(bad("`seeds` must be ≥ 1".into()));
        }
        for a in &spec.alphas {
            if !(*a > 0.0 && *a < 1.0) {
                return Err(bad(format!("`alphas`: {a} is not in (0, 1)")));
            }
        }
        for e in &spec.epsilons {
            if !(e.is_finite() && *e >= 0.0) {
                return Err(bad(format!("`epsilons`: {e} must be ≥ 0")));
            }
        }
        if spec.n_samples.contains(&0) {
            return Err(bad("`n_samples`: 0 is not allowed".into()));
        }
        if spec.measures.is_empty()
            || spec.alphas.is_empty()
            || spec.epsilons.is_empty()
            || spec.n_samples.is_empty()
            || spec.shifts.is_empty()
        {
            return Err(bad(
                "`measures`, `alphas`, `epsilons`, `n_samples`, `shifts` must not be empty".into(),
            ));
        }
        // Every scenario must load, and every shift apply to it.
        for s in &spec.scenarios {
            let scn =
                load_scenario(s, &spec.set).map_err(|e| bad(format!("scenario `{s}`: {e}")))?;
            for sh in &spec.shifts {
                sh.apply(&scn.controller_noise)
                    .map_err(|e| bad(format!("`shifts` {}: {e}", sh.label())))?;
            }
        }
        Ok(spec)
    }

    /// The full job list in its fixed order.
    pub fn jobs(&self) -> Vec<Job> {
        let mut out = Vec::new();
        for scenario in &self.scenarios {
            for filter in &self.filters {
                let risk = uses_risk(filter);
                let measures: Vec<String> = if risk {
                    self.measures
                        .iter()
                        .map(|m| m.as_str().to_owned())
                        .collect()
                } else {
                    vec!["-".into()]
                };
                let eps = if risk {
                    self.epsilons.clone()
                } else {
                    vec![self.epsilons[0]]
                };
                let ns = if risk {
                    self.n_samples.clone()
                } else {
                    vec![self.n_samples[0]]
                };
                for measure in &measures {
                    for &alpha in &self.alphas {
                        for &epsilon in &eps {
                            for &n_samples in &ns {
                                for shift in &self.shifts {
                                    for &samples in &self.samples {
                                        for i in 0..self.seeds {
                                            out.push(Job {
                                                scenario: scenario.clone(),
                                                filter: filter.clone(),
                                                measure: measure.clone(),
                                                alpha,
                                                epsilon,
                                                n_samples,
                                                shift: shift.clone(),
                                                samples,
                                                seed: self.base_seed + i,
                                                keep_trajectory: i < self.trajectories_per_cell,
                                            });
                                        }
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
        out
    }
}

/// `k/n` → `(k, n)`.
pub fn parse_shard(s: &str) -> Result<(usize, usize), BatchError> {
    let bad = || BatchError::Shard(s.to_owned());
    let (k, n) = s.split_once('/').ok_or_else(bad)?;
    let k: usize = k.trim().parse().map_err(|_| bad())?;
    let n: usize = n.trim().parse().map_err(|_| bad())?;
    if k == 0 || n == 0 || k > n {
        return Err(bad());
    }
    Ok((k, n))
}

/// Keeps job `i` iff `i mod n = k − 1`.
pub fn shard(jobs: Vec<Job>, k: usize, n: usize) -> Vec<Job> {
    jobs.into_iter()
        .enumerate()
        .filter(|(i, _)| i % n == k - 1)
        .map(|(_, j)| j)
        .collect()
}

/// One line of the results file.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// Unique key.
    pub key: String,
    /// Cell (key without the seed).
    pub cell: String,
    /// The job.
    pub job: Job,
    /// W1 distance of the true noise to the nominal.
    pub shift_w1: f64,
    /// Metrics (see [`crate::episode::EpisodeSummary`]); `timing` holds the
    /// machine-dependent ones.
    pub metrics: Metrics,
    /// Latencies (machine dependent, excluded from determinism checks).
    pub timing: Timing,
    /// Downsampled planar trajectory, when kept.
    #[serde(default)]
    pub trajectory: Option<Vec<[f32; 2]>>,
}

/// Deterministic per-episode metrics.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// goal | timeout | collision | failed
    pub outcome: String,
    /// Why.
    pub reason: String,
    /// Success: goal reached (go-to-goal) or full run without collision (tracking).
    pub success: bool,
    /// Steps.
    pub steps: usize,
    /// Minimum clearance [m].
    pub min_clearance_m: f64,
    /// Max over steps of the true violation probability.
    pub max_p_violation: f64,
    /// Mean over steps.
    pub mean_p_violation: f64,
    /// Fraction of steps with P_true > 1 − α.
    pub frac_steps_above: f64,
    /// Steps in contact.
    pub collision_steps: usize,
    /// Time to goal [s].
    pub time_to_goal_secs: Option<f64>,
    /// Tracking RMSE [m].
    pub tracking_rmse_m: Option<f64>,
    /// Path length [m].
    pub path_length_m: f64,
    /// Control effort.
    pub control_effort: f64,
    /// Relaxed-QP steps.
    pub relaxed_steps: u64,
    /// Fallback steps.
    pub fallback_steps: u64,
    /// Steps where the filter's own R(x) > 0 (fresh samples re-estimate it).
    #[serde(default)]
    pub risk_positive_steps: usize,
    /// Obstacle-steps where the premise of the DR guarantee held
    /// ([`crate::episode::PremiseStep`]).
    #[serde(default)]
    pub premise_held: usize,
    /// Obstacle-steps where it failed.
    #[serde(default)]
    pub premise_failed: usize,
    /// Obstacle-steps with the premise held and P_true > 1 − α (must be 0).
    #[serde(default)]
    pub theorem_violations: usize,
    /// Obstacle-steps with the premise failed and P_true > 1 − α.
    #[serde(default)]
    pub violations_outside_premise: usize,
    /// Obstacle-steps where the premise on the support held (the world's law
    /// clamped onto the declared support within ε of the samples, R ≤ 0).
    #[serde(default)]
    pub premise_on_support_held: usize,
    /// Obstacle-steps with it held and P_true > 1 − α + P(w ∉ support) (must be 0).
    #[serde(default)]
    pub support_bound_violations: usize,
    /// Mean W1 between the world's law and the controller's samples (`None` when
    /// not evaluated, e.g. 2-D noise).
    #[serde(default)]
    pub mean_w1_to_samples: Option<f64>,
    /// Largest of them.
    #[serde(default)]
    pub max_w1_to_samples: Option<f64>,
    /// A fingerprint of the trajectory (steps, path length, clearance, effort, bit
    /// for bit): episodes with equal fingerprints drove the same path, e.g. the same
    /// seed re-scored under another shift when the samples come from the nominal
    /// model. The report counts distinct ones and puts intervals over them only.
    #[serde(default)]
    pub trajectory_fingerprint: u64,
    /// Obstacle-steps measured against realised geometry (`world.realize`).
    #[serde(default)]
    pub realised_steps: usize,
    /// Physical violations among them (MuJoCo's signed distance < 0).
    #[serde(default)]
    pub realised_violations: usize,
    /// `Σ P_true` over them (expected physical violations).
    #[serde(default)]
    pub realised_expected: f64,
    /// `Σ P_true(1 − P_true)` over them.
    #[serde(default)]
    pub realised_variance: f64,
}

/// Machine-dependent numbers.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct Timing {
    /// Filter latency p50 [µs].
    pub latency_p50_us: f64,
    /// Filter latency p99 [µs].
    pub latency_p99_us: f64,
    /// Wall time of the whole episode [ms].
    pub episode_ms: f64,
}

/// Reads the records of a results file; torn or foreign lines are skipped.
pub fn read_records(path: &Path) -> Result<Vec<EpisodeRecord>, BatchError> {
    let f = match std::fs::File::open(path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(vec![]),
        Err(e) => return Err(io_err(path)(e)),
    };
    let mut out = Vec::new();
    for line in std::io::BufReader::new(f).lines() {
        let line = line.map_err(io_err(path))?;
        if let Ok(r) = serde_json::from_str::<EpisodeRecord>(&line) {
            out.push(r);
        }
    }
    Ok(out)
}

/// Appends lines to the results file, one flushed write per record.
pub struct ResultsWriter {
    path: PathBuf,
    file: std::fs::File,
}

impl ResultsWriter {
    /// Opens `path` for appending; a torn last line gets its newline first.
    pub fn open(path: &Path) -> Result<Self, BatchError> {
        if let Some(p) = path.parent() {
            std::fs::create_dir_all(p).map_err(io_err(p))?;
        }
        let needs_nl = match std::fs::read(path) {
            Ok(bytes) => !bytes.is_empty() && bytes.last() != Some(&b'\n'),
            Err(_) => false,
        };
        let mut file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(io_err(path))?;
        if needs_nl {
            file.write_all(b"\n").map_err(io_err(path))?;
        }
        Ok(Self {
            path: path.to_path_buf(),
            file,
        })
    }

    /// Appends one record as one line.
    pub fn append(&mut self, r: &EpisodeRecord) -> Result<(), BatchError> {
        let mut line = serde_json::to_string(r).map_err(|e| BatchError::Io {
            path: self.path.display().to_string(),
            source: std::io::Error::other(e),
        })?;
        line.push('\n');
        self.file
            .write_all(line.as_bytes())
            .map_err(io_err(&self.path))?;
        self.file.flush().map_err(io_err(&self.path))
    }
}

/// Merges results files: deduplicated by key (first wins), sorted by key.
pub fn merge(inputs: &[PathBuf], out: &Path) -> Result<usize, BatchError> {
    let mut all: BTreeMap<String, EpisodeRecord> = BTreeMap::new();
    for p in inputs {
        for r in read_records(p)? {
            all.entry(r.key.clone()).or_insert(r);
        }
    }
    let tmp = out.with_extension("jsonl.partial");
    {
        if let Some(p) = out.parent() {
            std::fs::create_dir_all(p).map_err(io_err(p))?;
        }
        let mut f = std::io::BufWriter::new(std::fs::File::create(&tmp).map_err(io_err(&tmp))?);
        for r in all.values() {
            let line = serde_json::to_string(r).map_err(|e| BatchError::Io {
                path: tmp.display().to_string(),
                source: std::io::Error::other(e),
            })?;
            writeln!(f, "{line}").map_err(io_err(&tmp))?;
        }
        f.flush().map_err(io_err(&tmp))?;
    }
    std::fs::rename(&tmp, out).map_err(io_err(out))?;
    Ok(all.len())
}

/// Keys already present in a results file.
pub fn done_keys(path: &Path) -> Result<HashSet<String>, BatchError> {
    Ok(read_records(path)?.into_iter().map(|r| r.key).collect())
}

#[cfg(feature = "mujoco")]
pub use runner::{run_batch, run_job, RunOptions};

#[cfg(feature = "mujoco")]
mod runner {
    use super::*;
    use crate::episode::{self, Observer, StepView};
    use crate::filter::FilterKind;
    use std::collections::HashMap;
    use std::sync::Mutex;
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
        /// Show a progress bar.
        pub progress: bool,
    }

    struct Trajectory(Vec<[f32; 2]>);
    impl Observer for Trajectory {
        fn on_step(&mut self, v: &StepView<'_>) {
            if v.step.is_multiple_of(5) {
                self.0.push([v.state[0] as f32, v.state[1] as f32]);
            }
        }
    }

    /// Runs one job to a record (a setup failure is a failed record, not an error).
    pub fn run_job(
        spec: &BatchSpec,
        job: &Job,
        models: &HashMap<String, crate::sim::SharedModel>,
    ) -> EpisodeRecord {
        let t0 = Instant::now();
        let failed = |reason: String| EpisodeRecord {
            key: job.key(),
            cell: job.cell(),
            job: job.clone(),
            shift_w1: f64::NAN,
            metrics: Metrics {
                outcome: "failed".into(),
                reason,
                ..Default::default()
            },
            timing: Timing::default(),
            trajectory: None,
        };
        let scn = match job.scenario(spec) {
            Ok(s) => s,
            Err(e) => return failed(e),
        };
        let Some(kind) = FilterKind::parse(&job.filter) else {
            return failed(format!("unknown filter {}", job.filter));
        };
        let Some(shared) = models.get(&job.scenario) else {
            return failed("model not loaded".into());
        };
        let mut traj = Trajectory(Vec::new());
        let res = episode::run_episode(&scn, kind, &job.filter, shared, &mut traj);
        let s = match res {
            Ok(s) => s,
            Err(e) => return failed(e.to_string()),
        };
        let success = match s.outcome {
            episode::Outcome::Goal => true,
            episode::Outcome::Timeout => scn.goal.is_none(),
            _ => false,
        };
        EpisodeRecord {
            key: job.key(),
            cell: job.cell(),
            job: job.clone(),
            shift_w1: s.shift_w1,
            metrics: Metrics {
                outcome: s.outcome.as_str().to_owned(),
                reason: s.reason.clone(),
                success,
                steps: s.steps,
                min_clearance_m: s.min_clearance_m,
                max_p_violation: s.max_p_violation,
                mean_p_violation: s.mean_p_violation,
                frac_steps_above: if s.steps > 0 {
                    s.steps_violating as f64 / s.steps as f64
                } else {
                    0.0
                },
                collision_steps: s.collision_steps,
                time_to_goal_secs: s.time_to_goal_secs,
                tracking_rmse_m: s.tracking_rmse_m,
                path_length_m: s.path_length_m,
                control_effort: s.control_effort,
                relaxed_steps: s.relaxed_steps,
                fallback_steps: s.fallback_steps,
                risk_positive_steps: s.risk_positive_steps,
                realised_steps: s.realised_steps,
                realised_violations: s.realised_violations,
                realised_expected: s.realised_expected,
                realised_variance: s.realised_variance,
                trajectory_fingerprint: {
                    // FNV-1a over the bit patterns: stable across runs and machines.
                    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
                    for v in [
                        s.steps as u64,
                        s.path_length_m.to_bits(),
                        s.min_clearance_m.to_bits(),
                        s.control_effort.to_bits(),
                    ] {
                        for b in v.to_le_bytes() {
                            h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
                        }
                    }
                    h
                },
                premise_held: s.premise_held,
                premise_failed: s.premise_failed,
                theorem_violations: s.theorem_violations,
                violations_outside_premise: s.violations_outside_premise,
                premise_on_support_held: s.premise_on_support_held,
                support_bound_violations: s.support_bound_violations,
                mean_w1_to_samples: s
                    .mean_w1_to_samples
                    .is_finite()
                    .then_some(s.mean_w1_to_samples),
                max_w1_to_samples: (s.mean_w1_to_samples.is_finite())
                    .then_some(s.max_w1_to_samples),
            },
            timing: Timing {
                latency_p50_us: s.latency_p50_us,
                latency_p99_us: s.latency_p99_us,
                episode_ms: t0.elapsed().as_secs_f64() * 1e3,
            },
            trajectory: job.keep_trajectory.then_some(traj.0),
        }
    }

    /// Runs (or resumes) a batch; returns `(ran, skipped)`.
    pub fn run_batch(spec: &BatchSpec, opts: &RunOptions) -> Result<(usize, usize), BatchError> {
        let mut jobs = spec.jobs();
        if let Some((k, n)) = opts.shard {
            jobs = shard(jobs, k, n);
        }
        let done = done_keys(&opts.out)?;
        let total = jobs.len();
        jobs.retain(|j| !done.contains(&j.key()));
        let skipped = total - jobs.len();
        let mut models = HashMap::new();
        for s in &spec.scenarios {
            let scn = load_scenario(s, &spec.set)?;
            let m = episode::load_model(&scn).map_err(|e| BatchError::Spec {
                path: s.clone(),
                message: e.to_string(),
            })?;
            models.insert(s.clone(), m);
        }
        let writer = Mutex::new(ResultsWriter::open(&opts.out)?);
        let bar = if opts.progress {
            let b = indicatif::ProgressBar::new(jobs.len() as u64);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{bar:40} {pos}/{len} episodes · {per_sec} · ETA {eta}",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            b
        } else {
            indicatif::ProgressBar::hidden()
        };
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(opts.jobs.max(1))
            .build()
            .map_err(|e| BatchError::Io {
                path: "thread pool".into(),
                source: std::io::Error::other(e),
            })?;
        let first_err: Mutex<Option<BatchError>> = Mutex::new(None);
        pool.install(|| {
            use rayon::prelude::*;
            jobs.par_iter().for_each(|job| {
                let rec = run_job(spec, job, &models);
                if let Ok(mut w) = writer.lock() {
                    if let Err(e) = w.append(&rec) {
                        if let Ok(mut fe) = first_err.lock() {
                            fe.get_or_insert(e);
                        }
                    }
                }
                bar.inc(1);
            });
        });
        bar.finish_and_clear();
        if let Some(e) = first_err.into_inner().ok().flatten() {
            return Err(e);
        }
        Ok((jobs.len(), skipped))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SPEC: &str = r#"
name = "t"
scenarios = ["dubins"]
filters = ["cbf", "dr-cbf"]
measures = ["worst", "wasserstein-ball"]
epsilons = [0.0, 0.01]
shifts = [{ kind = "none" }, { kind = "mean", delta = 0.05 }]
seeds = 3
"#;

    #[test]
    fn grid_collapses_risk_dimensions_for_cbf() {
        let spec = BatchSpec::from_toml_str(SPEC, "t.toml").unwrap();
        let jobs = spec.jobs();
        // cbf: 1 × 1 × 2 shifts × 3 seeds = 6; dr-cbf: 2 measures × 2 ε × 2 × 3 = 24
        assert_eq!(jobs.len(), 30);
        let keys: HashSet<_> = jobs.iter().map(|j| j.key()).collect();
        assert_eq!(keys.len(), 30, "keys are unique");
    }

    #[test]
    fn shards_partition_the_grid() {
        let spec = BatchSpec::from_toml_str(SPEC, "t.toml").unwrap();
        let all: Vec<String> = spec.jobs().iter().map(|j| j.key()).collect();
        let mut union = Vec::new();
        for k in 1..=3 {
            union.extend(shard(spec.jobs(), k, 3).into_iter().map(|j| j.key()));
        }
        union.sort();
        let mut sorted = all.clone();
        sorted.sort();
        assert_eq!(union, sorted);
        assert!(
            parse_shard("0/3").is_err() && parse_shard("4/3").is_err() && parse_shard("x").is_err()
        );
        assert_eq!(parse_shard("2/3").unwrap(), (2, 3));
    }

    #[test]
    fn bad_batch_names_the_key() {
        let e = BatchSpec::from_toml_str(
            "name='x'\nscenarios=['dubins']\nfilters=['cbf']\nseeds=1\nsedes=2\n",
            "b.toml",
        )
        .unwrap_err();
        assert!(e.to_string().contains("sedes"), "{e}");
        let e = BatchSpec::from_toml_str(
            "name='x'\nscenarios=['dubins']\nfilters=['dr-cfb']\nseeds=1\n",
            "b.toml",
        )
        .unwrap_err();
        assert!(e.to_string().contains("dr-cfb"), "{e}");
    }

    #[test]
    fn shifts_have_the_stated_w1() {
        let nom = Noise::Gaussian {
            mean: 0.0,
            std: 0.1,
        };
        let m = Shift::Mean { delta: 0.03 }.apply(&nom).unwrap();
        assert!((nom.w1_distance(&m) - 0.03).abs() < 1e-6);
        let t = Shift::StudentT { dof: 4.0 }.apply(&nom).unwrap();
        assert!((t.std_dev() - 0.1).abs() < 1e-12);
        assert!(Shift::StudentT { dof: 2.0 }.apply(&nom).is_err());
    }

    #[test]
    fn torn_lines_are_ignored_and_resumed() {
        let dir = std::env::temp_dir().join(format!("drcbf-batch-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("r.jsonl");
        let spec = BatchSpec::from_toml_str(SPEC, "t.toml").unwrap();
        let job = spec.jobs()[0].clone();
        let rec = EpisodeRecord {
            key: job.key(),
            cell: job.cell(),
            job,
            shift_w1: 0.0,
            metrics: Metrics::default(),
            timing: Timing::default(),
            trajectory: None,
        };
        let mut w = ResultsWriter::open(&p).unwrap();
        w.append(&rec).unwrap();
        drop(w);
        // A killed writer leaves half a line.
        let mut f = std::fs::OpenOptions::new().append(true).open(&p).unwrap();
        f.write_all(b"{\"key\":\"half").unwrap();
        drop(f);
        assert_eq!(done_keys(&p).unwrap().len(), 1);
        let mut w = ResultsWriter::open(&p).unwrap();
        let mut rec2 = rec.clone();
        rec2.key.push('2');
        w.append(&rec2).unwrap();
        assert_eq!(done_keys(&p).unwrap().len(), 2);
        std::fs::remove_dir_all(&dir).ok();
    }

    fn spec_with(extra: &str) -> Result<BatchSpec, BatchError> {
        BatchSpec::from_toml_str(
            &format!("name='x'\nscenarios=['dubins']\nfilters=['cbf']\nseeds=2\n{extra}\n"),
            "b.toml",
        )
    }

    #[test]
    fn duplicate_grid_entries_are_rejected() {
        for (extra, key) in [
            ("alphas=[0.95, 0.9, 0.95]", "alphas"),
            ("epsilons=[0.01, 0.01]", "epsilons"),
            ("n_samples=[10, 10]", "n_samples"),
            ("shifts=[{kind='mean', delta=0.1}, {kind='mean', delta=0.1}]", "shifts"),
            ("measures=['worst', 'worst']", "measures"),
            ("samples=['true', 'true']", "samples"),
        ] {
            let e = spec_with(extra).expect_err(extra);
            assert!(e.to_string().contains(key), "{extra}: {e}");
        }
        // Two spellings of one filter are one filter.
        let e = BatchSpec::from_toml_str(
            "name='x'\nscenarios=['dubins', 'dubins']\nfilters=['cbf']\nseeds=1\n",
            "b.toml",
        )
        .expect_err("scenarios");
        assert!(e.to_string().contains("scenarios"), "{e}");
        let e = BatchSpec::from_toml_str(
            "name='x'\nscenarios=['dubins']\nfilters=['none', 'nominal']\nseeds=1\n",
            "b.toml",
        )
        .expect_err("filters");
        assert!(e.to_string().contains("filters"), "{e}");
    }

    #[test]
    fn huge_grids_and_seed_overflows_are_refused_before_planning() {
        // Checked arithmetically: `jobs()` is never called on these.
        let e = BatchSpec::from_toml_str(
            "name='x'\nscenarios=['dubins']\nfilters=['cbf']\nseeds=100000000\n",
            "b.toml",
        )
        .expect_err("cap");
        assert!(e.to_string().contains("max_jobs"), "{e}");
        let e = BatchSpec::from_toml_str(
            "name='x'\nscenarios=['dubins']\nfilters=['cbf']\nseeds=18446744073709551615\nalphas=[0.9, 0.95]\nmax_jobs=18446744073709551615\n",
            "b.toml",
        )
        .expect_err("overflow");
        assert!(e.to_string().contains("jobs"), "{e}");
        let ok = BatchSpec::from_toml_str(
            "name='x'\nscenarios=['dubins']\nfilters=['cbf']\nseeds=3\nmax_jobs=3\n",
            "b.toml",
        );
        assert!(ok.is_ok(), "{ok:?}");
        let e = spec_with("base_seed=9223372036854775807").expect_err("seed range");
        assert!(e.to_string().contains("base_seed"), "{e}");
    }

    #[test]
    fn names_must_be_one_plain_path_component() {
        for name in ["../../escape", "a/b", "", ".", "..", "/abs"] {
            let e = BatchSpec::from_toml_str(
                &format!("name='{name}'\nscenarios=['dubins']\nfilters=['cbf']\nseeds=1\n"),
                "b.toml",
            )
            .expect_err(name);
            assert!(e.to_string().contains("name"), "{name}: {e}");
        }
    }

    fn record(spec: &str, i: usize) -> EpisodeRecord {
        let spec = BatchSpec::from_toml_str(spec, "t.toml").unwrap();
        let job = spec.jobs()[i].clone();
        EpisodeRecord {
            key: job.key(),
            cell: job.cell(),
            job,
            shift_w1: 0.0,
            metrics: Metrics::default(),
            timing: Timing::default(),
            trajectory: None,
            ..serde_json::from_str::<EpisodeRecord>(RECORD_JSON).unwrap()
        }
    }

    /// A complete record as an older writer produced it.
    const RECORD_JSON: &str = r#"{"key":"k","cell":"c","job":{"scenario":"dubins","filter":"cbf","measure":"-","alpha":0.95,"epsilon":0.01,"n_samples":100,"shift":{"kind":"none"},"seed":0,"keep_trajectory":false},"shift_w1":0.0,"metrics":{"outcome":"goal","reason":"","success":true,"steps":1,"min_clearance_m":1.0,"max_p_violation":0.0,"mean_p_violation":0.0,"frac_steps_above":0.0,"collision_steps":0,"time_to_goal_secs":null,"tracking_rmse_m":null,"path_length_m":0.0,"control_effort":0.0,"relaxed_steps":0,"fallback_steps":0},"timing":{"latency_p50_us":1.0,"latency_p99_us":1.0,"episode_ms":1.0}}"#;

    fn scratch(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("drcbf-batch-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn non_finite_numbers_read_back() {
        let d = scratch("nonfinite");
        let p = d.join("r.jsonl");
        let mut r = record(SPEC, 0);
        r.shift_w1 = f64::NAN; // a failed set-up
        r.metrics.min_clearance_m = f64::NAN; // no obstacles
        r.metrics.max_p_violation = f64::INFINITY;
        r.timing.latency_p50_us = f64::NAN; // failure at step 0
        r.trajectory = Some(vec![[0.0, 1.0], [f32::NAN, f32::NEG_INFINITY]]);
        let line = serde_json::to_string(&r).unwrap();
        std::fs::write(&p, format!("{line}\n")).unwrap();
        let back = read_records(&p).unwrap();
        assert_eq!(back.len(), 1, "{line}");
        assert!(back[0].shift_w1.is_nan() && back[0].metrics.min_clearance_m.is_nan());
        assert_eq!(back[0].metrics.max_p_violation, f64::INFINITY);
        let t = back[0].trajectory.as_ref().unwrap();
        assert!(t[1][0].is_nan() && t[1][1] == f32::NEG_INFINITY);
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn a_torn_tail_inside_a_multibyte_character_is_ignored() {
        let d = scratch("utf8");
        let p = d.join("r.jsonl");
        let spec = "name='t'\nscenarios=['dubins']\nfilters=['cbf']\nseeds=2\nshifts=[{kind='scale', factor=1.5}]\n";
        let a = serde_json::to_string(&record(spec, 0)).unwrap();
        let b = serde_json::to_string(&record(spec, 1)).unwrap();
        let cut = b.find('×').unwrap() + 1; // inside the two-byte character
        let mut bytes = format!("{a}\n").into_bytes();
        bytes.extend_from_slice(&b.as_bytes()[..cut]);
        std::fs::write(&p, bytes).unwrap();
        assert_eq!(read_records(&p).unwrap().len(), 1);
        assert_eq!(done_keys(&p).unwrap().len(), 1);
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn corrupt_middle_lines_are_errors_naming_them() {
        let d = scratch("corrupt");
        let p = d.join("r.jsonl");
        let a = serde_json::to_string(&record(SPEC, 0)).unwrap();
        let b = serde_json::to_string(&record(SPEC, 1)).unwrap();
        std::fs::write(&p, format!("{a}\n{{\"key\":\"half\n{b}\nnot json\n{a}\n")).unwrap();
        let e = read_records(&p).expect_err("corrupt");
        assert!(e.to_string().contains("lines 2, 4"), "{e}");
        std::fs::remove_dir_all(&d).ok();
    }
}
