//! Monte-Carlo batches: a grid of scenarios × filters × risk parameters × true-noise
//! shifts × seeds, run in parallel, one JSON line per episode, resumable, shardable.
//!
//! * **Deterministic.** The job list is the grid in a fixed order; every episode is
//!   seeded by its own seed, so results never depend on `--jobs` or on order.
//! * **Checked before work.** The grid size is computed before anything is
//!   allocated and refused past [`DEFAULT_MAX_JOBS`] (`max_jobs` raises it);
//!   duplicate grid entries and names that are not one plain path component are
//!   refused; every cell's scenario is resolved (and, in the runner, its filter
//!   built) before the first episode, so one bad cell stops the batch at planning.
//! * **Crash-safe.** Each finished episode is appended as one line and flushed; a
//!   killed batch keeps them, and the same command resumes. A torn last line is
//!   cut off (its episode re-run); an unreadable line elsewhere is an error for
//!   `report` and `merge` and a warning for a resume, never skipped silently.
//! * **Identified.** Every record carries an [`Identity`]: hashes of the batch
//!   definition (name, `set`, `base_seed`, record format), of the scenario as
//!   resolved with `set`, and of the full resolved job. A resume skips only
//!   records of identical jobs; an edited batch or scenario file re-runs.
//! * **One writer.** The results file is locked exclusively while a batch
//!   appends to it; a second batch (or a merge onto it) is refused.
//! * **Shards.** `--shard k/n` keeps job `i` iff `i mod n = k − 1`; `merge` combines
//!   shard outputs of one batch (same name and identity; duplicates dropped and
//!   counted, conflicting ones refused), sorted by key.

#[cfg(feature = "cli")]
pub mod report;

use std::collections::{BTreeMap, HashSet};
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::filter::{FilterKind, SampleSource};
use crate::noise::Noise;
use crate::outcome::Outcome;
use crate::scenario::{MeasureName, Mismatch, Scenario, ScenarioError};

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
fn line_list(lines: &[usize]) -> String {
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

/// Non-finite numbers in records, written so that every record reads back:
/// NaN is `null` (read back as NaN: the quantity is undefined for the episode,
/// e.g. no obstacle so no clearance, a failed set-up so no shift distance, no
/// step so no latency), `+∞`/`−∞` are the strings `"inf"`/`"-inf"`. Plain JSON
/// numbers are read as usual (serde_json alone writes every non-finite as `null`
/// and then refuses to read it into an `f64`).
pub mod nonfinite {
    use serde::{de, Deserializer, Serializer};

    /// Writes finite numbers as numbers, NaN as `null`, ±∞ as `"inf"`/`"-inf"`.
    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() {
            s.serialize_f64(*v)
        } else if v.is_nan() {
            s.serialize_none()
        } else if *v > 0.0 {
            s.serialize_str("inf")
        } else {
            s.serialize_str("-inf")
        }
    }

    struct V;
    impl<'de> de::Visitor<'de> for V {
        type Value = f64;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a number, null (NaN), \"inf\" or \"-inf\"")
        }
        fn visit_f64<E: de::Error>(self, v: f64) -> Result<f64, E> {
            Ok(v)
        }
        fn visit_i64<E: de::Error>(self, v: i64) -> Result<f64, E> {
            Ok(v as f64)
        }
        fn visit_u64<E: de::Error>(self, v: u64) -> Result<f64, E> {
            Ok(v as f64)
        }
        fn visit_unit<E: de::Error>(self) -> Result<f64, E> {
            Ok(f64::NAN)
        }
        fn visit_none<E: de::Error>(self) -> Result<f64, E> {
            Ok(f64::NAN)
        }
        fn visit_some<D: Deserializer<'de>>(self, d: D) -> Result<f64, D::Error> {
            d.deserialize_any(V)
        }
        fn visit_str<E: de::Error>(self, v: &str) -> Result<f64, E> {
            match v {
                "inf" | "+inf" => Ok(f64::INFINITY),
                "-inf" => Ok(f64::NEG_INFINITY),
                "nan" | "NaN" => Ok(f64::NAN),
                _ => Err(E::invalid_value(de::Unexpected::Str(v), &self)),
            }
        }
    }

    /// Reads what [`serialize`] writes.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        d.deserialize_any(V)
    }

    /// A number written with [`serialize`] (for arrays of them).
    #[derive(Debug, Clone, Copy)]
    pub struct Num(pub f64);
    impl serde::Serialize for Num {
        fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
            serialize(&self.0, s)
        }
    }
    impl<'de> serde::Deserialize<'de> for Num {
        fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            deserialize(d).map(Num)
        }
    }

    /// An optional trajectory of `f32` points, each coordinate as in [`serialize`]
    /// (a trajectory that ran into a non-finite state keeps its last points).
    pub mod trajectory {
        use super::Num;
        use serde::{Deserialize, Deserializer, Serialize, Serializer};

        /// Writes the points.
        pub fn serialize<S: Serializer>(
            v: &Option<Vec<[f32; 2]>>,
            s: S,
        ) -> Result<S::Ok, S::Error> {
            v.as_ref()
                .map(|t| {
                    t.iter()
                        .map(|p| [Num(f64::from(p[0])), Num(f64::from(p[1]))])
                        .collect::<Vec<_>>()
                })
                .serialize(s)
        }

        /// Reads them.
        pub fn deserialize<'de, D: Deserializer<'de>>(
            d: D,
        ) -> Result<Option<Vec<[f32; 2]>>, D::Error> {
            let v: Option<Vec<[Num; 2]>> = Option::deserialize(d)?;
            Ok(v.map(|t| t.iter().map(|p| [p[0].0 as f32, p[1].0 as f32]).collect()))
        }
    }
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
    /// The true noise is the nominal. A struct variant, not a unit one: serde's
    /// `deny_unknown_fields` ignores extra keys of a unit variant in an
    /// internally tagged enum, so `{ kind = "none", delta = 0.1 }` was accepted.
    None {},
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
            Shift::None {} => "none".into(),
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
                Shift::None {} => Ok(nominal.clone()),
                _ => Err("shifts are defined against a Gaussian controller_noise".into()),
            };
        };
        let n = match *self {
            Shift::None {} => nominal.clone(),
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
    pub filters: Vec<FilterKind>,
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
    /// `[mismatch]` levels: each entry replaces the scenario's own `mismatch` table
    /// for its cells (`{}`, the default, keeps the scenario's own).
    #[serde(default = "default_mismatches")]
    pub mismatches: Vec<Mismatch>,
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
    /// The largest grid (jobs) this batch may plan; [`DEFAULT_MAX_JOBS`] when
    /// absent. A guard against typos such as `seeds = 100000000`, which would
    /// otherwise exhaust memory while planning.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_jobs: Option<u64>,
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
    vec![Shift::None {}]
}
fn default_sources() -> Vec<SampleSource> {
    vec![SampleSource::Nominal]
}
fn default_mismatches() -> Vec<Mismatch> {
    vec![Mismatch::default()]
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
    pub filter: FilterKind,
    /// Measure (`None`, written `-`, for filters without a risk layer).
    #[serde(with = "measure_or_dash")]
    pub measure: Option<MeasureName>,
    /// α.
    #[serde(with = "nonfinite")]
    pub alpha: f64,
    /// ε.
    #[serde(with = "nonfinite")]
    pub epsilon: f64,
    /// N_s.
    pub n_samples: usize,
    /// Shift.
    pub shift: Shift,
    /// Where the controller's samples come from.
    #[serde(default)]
    pub samples: SampleSource,
    /// The `[mismatch]` level (none: the scenario's own); absent in records written
    /// before the axis.
    #[serde(default, skip_serializing_if = "Mismatch::is_none")]
    pub mismatch: Mismatch,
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
        // Likewise no mismatch keeps the keys of records written before that axis.
        let mismatch = if self.mismatch.is_none() {
            String::new()
        } else {
            format!("|mismatch={}", mismatch_label(&self.mismatch))
        };
        format!(
            "{}|{}|{}|a={}|e={}|n={}|{}{source}{mismatch}",
            self.scenario,
            self.filter.as_str(),
            measure_or_dash::label(self.measure),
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

    /// The scenario of this job: the batch's `set` overrides applied to its
    /// scenario, then the job's own settings and shift.
    pub fn scenario(&self, spec: &BatchSpec) -> Result<Scenario, String> {
        let mut s = load_scenario(&self.scenario, &spec.set).map_err(|e| e.to_string())?;
        self.apply(&mut s)?;
        s.validate().map_err(|e| e.to_string())?;
        Ok(s)
    }

    /// Writes the job's filter, risk parameters, sample source, seed, shift and
    /// mismatch level into `s` (a filter without a risk layer keeps the
    /// scenario's measure, ε and N).
    fn apply(&self, s: &mut Scenario) -> Result<(), String> {
        s.filter.kind = self.filter;
        if let Some(m) = self.measure {
            s.filter.measure = m;
            s.filter.epsilon = crate::scenario::Epsilon::Value(self.epsilon);
            s.filter.n_samples = self.n_samples;
        }
        s.filter.alpha = self.alpha;
        s.filter.samples = self.samples;
        s.seed = self.seed;
        s.true_noise = self.shift.apply(&s.controller_noise)?;
        if !self.mismatch.is_none() {
            s.mismatch = self.mismatch.clone();
        }
        Ok(())
    }
}

/// Serde of [`Job::measure`]: a measure's name, or `-` for none (as records have
/// always spelled it).
pub(crate) mod measure_or_dash {
    use crate::scenario::MeasureName;
    use serde::{de::Error as _, Deserialize, Deserializer, Serializer};

    /// The measure's name, or `-`.
    pub fn label(m: Option<MeasureName>) -> &'static str {
        m.map_or("-", |m| m.as_str())
    }

    /// Writes [`label`].
    pub fn serialize<S: Serializer>(m: &Option<MeasureName>, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(label(*m))
    }

    /// Reads a measure's name, or `-`.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<MeasureName>, D::Error> {
        let s = String::deserialize(d)?;
        if s == "-" {
            return Ok(None);
        }
        MeasureName::parse(&s)
            .map(Some)
            .ok_or_else(|| D::Error::custom(format!("unknown measure `{s}`")))
    }
}

/// What a record was computed from, as hashes (64-bit FNV-1a, hex): records of
/// one batch definition share `batch_name` and `batch`; a resume reuses a record
/// only when its `job` hash equals the planned job's.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Identity {
    /// Record format ([`RECORD_FORMAT`]); 0 for records written before identities.
    pub format: u32,
    /// The batch's `name`.
    pub batch_name: String,
    /// Hash of the batch definition all its jobs share: `name`, `set`,
    /// `base_seed` and the record format (the grid lists are not in it, so a
    /// grown grid keeps it).
    pub batch: String,
    /// Hash of the scenario's full content as resolved with `set` (not its
    /// name), and of its MJCF file when it names one.
    pub scenario: String,
    /// Hash of the full resolved job: `batch`, the cell, the seed and the
    /// scenario exactly as the episode runs it (after every override and shift).
    pub job: String,
}

/// A job of the plan.
#[derive(Debug, Clone)]
pub struct PlannedJob {
    /// The job.
    pub job: Job,
    /// Its [`Identity::job`] hash (kept as a number: a plan may hold 10⁶ jobs).
    pub job_hash: u64,
}

/// The planned jobs of a batch, with what their identities share.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The jobs, in grid order.
    pub jobs: Vec<PlannedJob>,
    batch_name: String,
    batch: String,
    scenarios: BTreeMap<String, String>,
}

impl Plan {
    /// The identity a record of `j` carries.
    pub fn identity(&self, j: &PlannedJob) -> Identity {
        Identity {
            format: RECORD_FORMAT,
            batch_name: self.batch_name.clone(),
            batch: self.batch.clone(),
            scenario: self
                .scenarios
                .get(&j.job.scenario)
                .cloned()
                .unwrap_or_default(),
            job: format!("{:016x}", j.job_hash),
        }
    }
}

/// An [`Identity::job`] hash as written, or `None` (older records have none).
#[cfg(all(feature = "mujoco", feature = "cli"))]
fn parse_job_hash(s: &str) -> Option<u64> {
    (s.len() == 16)
        .then(|| u64::from_str_radix(s, 16).ok())
        .flatten()
}

/// 64-bit FNV-1a over parts, each followed by a separator byte.
#[derive(Clone, Copy)]
struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
    fn part(mut self, bytes: &[u8]) -> Self {
        for &b in bytes.iter().chain(std::iter::once(&0xff)) {
            self.0 = (self.0 ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
        self
    }
    fn hex(self) -> String {
        format!("{:016x}", self.0)
    }
}

fn scenario_bytes(s: &Scenario) -> Result<Vec<u8>, String> {
    serde_json::to_vec(s).map_err(|e| format!("cannot serialise the scenario: {e}"))
}

/// The scenario's content and, for an MJCF file (not `builtin:`), the file's
/// bytes: an edited model is a different scenario.
fn scenario_hash(s: &Scenario) -> Result<String, String> {
    let mut h = Fnv::new().part(&scenario_bytes(s)?);
    if !s.model.starts_with("builtin:") {
        let model = std::fs::read(&s.model).map_err(|e| format!("model `{}`: {e}", s.model))?;
        h = h.part(&model);
    }
    Ok(h.hex())
}

/// A built-in name or a file.
pub fn load_scenario(name: &str, overrides: &[String]) -> Result<Scenario, ScenarioError> {
    if crate::scenario::BUILTINS.iter().any(|(n, _)| *n == name) {
        Scenario::builtin(name, overrides)
    } else {
        Scenario::from_file(Path::new(name), overrides)
    }
}

fn uses_risk(filter: FilterKind) -> bool {
    !matches!(filter, FilterKind::Cbf | FilterKind::None)
}

/// One normal path component: not empty, no separator, not `.` or `..`.
fn is_plain_name(name: &str) -> bool {
    let mut c = Path::new(name).components();
    matches!(
        (c.next(), c.next()),
        (Some(std::path::Component::Normal(n)), None) if n == std::ffi::OsStr::new(name)
    ) && !name.contains(['/', '\\', '\0'])
}

/// A `[mismatch]` level as its non-default knobs, `key=value` joined by `,` in key
/// order (`none` when there are none): the batch's cell label of that level.
pub fn mismatch_label(m: &Mismatch) -> String {
    let (Ok(serde_json::Value::Object(set)), Ok(serde_json::Value::Object(base))) = (
        serde_json::to_value(m),
        serde_json::to_value(Mismatch::default()),
    ) else {
        return format!("{m:?}");
    };
    let parts: Vec<String> = set
        .iter()
        .filter(|(k, v)| base.get(*k) != Some(*v))
        .map(|(k, v)| format!("{k}={v}"))
        .collect();
    if parts.is_empty() {
        "none".to_owned()
    } else {
        parts.join(",")
    }
}

/// The key of a job's MuJoCo model in the runner: its scenario and mismatch level.
#[cfg(all(feature = "mujoco", feature = "cli"))]
fn model_key(job: &Job) -> String {
    format!("{}|{}", job.scenario, mismatch_label(&job.mismatch))
}

/// Refuses a list with a repeated entry, naming it.
fn check_unique(key: &str, items: impl Iterator<Item = String>) -> Result<(), String> {
    let mut seen = HashSet::new();
    for it in items {
        if !seen.insert(it.clone()) {
            return Err(format!(
                "`{key}` lists `{it}` twice: a repeated entry would run the same episodes twice"
            ));
        }
    }
    Ok(())
}

impl BatchSpec {
    /// Number of jobs of the grid (`None` on overflow), computed without
    /// building it.
    pub fn job_count(&self) -> Option<u64> {
        let per_filter = |f: FilterKind| -> Option<u64> {
            let mut n = self.alphas.len() as u64;
            if uses_risk(f) {
                n = n
                    .checked_mul(self.measures.len() as u64)?
                    .checked_mul(self.epsilons.len() as u64)?
                    .checked_mul(self.n_samples.len() as u64)?;
            }
            n.checked_mul(self.shifts.len() as u64)?
                .checked_mul(self.samples.len() as u64)?
                .checked_mul(self.mismatches.len() as u64)?
                .checked_mul(self.seeds)
        };
        let mut total: u64 = 0;
        for &f in &self.filters {
            total = total.checked_add(per_filter(f)?)?;
        }
        total.checked_mul(self.scenarios.len() as u64)
    }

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
            || spec.samples.is_empty()
            || spec.mismatches.is_empty()
        {
            return Err(bad(
                "`measures`, `alphas`, `epsilons`, `n_samples`, `shifts`, `samples`, `mismatches` must not be empty"
                    .into(),
            ));
        }
        if !is_plain_name(&spec.name) {
            return Err(bad(format!(
                "`name` = {:?} must be one plain file name (it names the folder results/<name>/): no `/`, not `.` or `..`, not empty",
                spec.name
            )));
        }
        // A repeated grid entry would run (and count) the same episodes twice.
        check_unique("scenarios", spec.scenarios.iter().cloned())
            .and_then(|_| {
                check_unique(
                    "filters",
                    spec.filters.iter().map(|f| f.as_str().to_owned()),
                )
            })
            .and_then(|_| {
                check_unique(
                    "measures",
                    spec.measures.iter().map(|m| m.as_str().to_owned()),
                )
            })
            .and_then(|_| check_unique("alphas", spec.alphas.iter().map(|a| format!("{a}"))))
            .and_then(|_| check_unique("epsilons", spec.epsilons.iter().map(|e| format!("{e}"))))
            .and_then(|_| check_unique("n_samples", spec.n_samples.iter().map(|n| n.to_string())))
            .and_then(|_| check_unique("shifts", spec.shifts.iter().map(Shift::label)))
            .and_then(|_| {
                check_unique(
                    "samples",
                    spec.samples.iter().map(|s| s.as_str().to_owned()),
                )
            })
            .and_then(|_| check_unique("mismatches", spec.mismatches.iter().map(mismatch_label)))
            .map_err(bad)?;
        let cap = spec.max_jobs.unwrap_or(DEFAULT_MAX_JOBS);
        match spec.job_count() {
            None => {
                return Err(bad(format!(
                    "the grid has more than {} jobs (`seeds` = {})",
                    u64::MAX,
                    spec.seeds
                )))
            }
            Some(n) if n > cap => {
                return Err(bad(format!(
                    "the grid has {n} jobs, more than the cap of {cap}: reduce `seeds` or the lists, or raise the cap with `max_jobs = {n}`"
                )))
            }
            Some(_) => {}
        }
        // Seeds reach the scenario as TOML integers (i64).
        if spec
            .base_seed
            .checked_add(spec.seeds - 1)
            .is_none_or(|last| last > i64::MAX as u64)
        {
            return Err(bad(format!(
                "`base_seed` = {} with `seeds` = {}: the last seed exceeds {}",
                spec.base_seed,
                spec.seeds,
                i64::MAX
            )));
        }
        // Every scenario must load, and every shift apply to it.
        for s in &spec.scenarios {
            let scn =
                load_scenario(s, &spec.set).map_err(|e| bad(format!("scenario `{s}`: {e}")))?;
            for sh in &spec.shifts {
                sh.apply(&scn.controller_noise)
                    .map_err(|e| bad(format!("`shifts` {}: {e}", sh.label())))?;
            }
            for m in spec.mismatches.iter().filter(|m| !m.is_none()) {
                let mut with = scn.clone();
                with.mismatch = m.clone();
                with.validate().map_err(|e| {
                    bad(format!(
                        "`mismatches` {} on scenario `{s}`: {e}",
                        mismatch_label(m)
                    ))
                })?;
            }
        }
        Ok(spec)
    }

    /// Hash of the batch definition shared by all its jobs ([`Identity::batch`]).
    pub fn batch_hash(&self) -> String {
        let mut h = Fnv::new()
            .part(&RECORD_FORMAT.to_le_bytes())
            .part(self.name.as_bytes())
            .part(&self.base_seed.to_le_bytes());
        for o in &self.set {
            h = h.part(o.as_bytes());
        }
        h.hex()
    }

    /// The job list with identities. Every cell's scenario is resolved (its
    /// overrides, filter settings and shift applied and validated) and passed to
    /// `check` once, with the cell's first seed, before any episode runs: a bad
    /// cell fails the plan with an error naming it.
    pub fn plan_with(
        &self,
        check: &mut dyn FnMut(&Job, &Scenario) -> Result<(), String>,
    ) -> Result<Plan, BatchError> {
        let batch = self.batch_hash();
        let mut scenario_hashes = BTreeMap::new();
        for s in &self.scenarios {
            let scn = load_scenario(s, &self.set)?;
            let h = scenario_hash(&scn).map_err(|m| BatchError::Spec {
                path: s.clone(),
                message: m,
            })?;
            scenario_hashes.insert(s.clone(), h);
        }
        let jobs = self.jobs();
        let mut out = Vec::with_capacity(jobs.len());
        // The seed is the innermost loop of the grid: a cell's jobs are adjacent.
        let mut current: Option<(String, Fnv)> = None;
        for job in jobs {
            let cell = job.cell();
            let cell_hash = match &current {
                Some((c, h)) if *c == cell => *h,
                _ => {
                    let bad = |message: String| BatchError::Cell {
                        cell: cell.clone(),
                        message,
                    };
                    let mut scn = job.scenario(self).map_err(bad)?;
                    check(&job, &scn).map_err(bad)?;
                    // The seed enters the job hash on its own.
                    scn.seed = 0;
                    let h = Fnv::new()
                        .part(batch.as_bytes())
                        .part(cell.as_bytes())
                        .part(
                            scenario_hashes
                                .get(&job.scenario)
                                .map_or(&[][..], |h: &String| h.as_bytes()),
                        )
                        .part(&scenario_bytes(&scn).map_err(bad)?);
                    current = Some((cell.clone(), h));
                    h
                }
            };
            let job_hash = cell_hash.part(&job.seed.to_le_bytes()).0;
            out.push(PlannedJob { job, job_hash });
        }
        Ok(Plan {
            jobs: out,
            batch_name: self.name.clone(),
            batch,
            scenarios: scenario_hashes,
        })
    }

    /// [`plan_with`](Self::plan_with) without an extra check.
    pub fn plan(&self) -> Result<Plan, BatchError> {
        self.plan_with(&mut |_, _| Ok(()))
    }

    /// The full job list in its fixed order.
    pub fn jobs(&self) -> Vec<Job> {
        let mut out = Vec::new();
        for scenario in &self.scenarios {
            for &filter in &self.filters {
                let risk = uses_risk(filter);
                let measures: Vec<Option<MeasureName>> = if risk {
                    self.measures.iter().copied().map(Some).collect()
                } else {
                    vec![None]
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
                for &measure in &measures {
                    for &alpha in &self.alphas {
                        for &epsilon in &eps {
                            for &n_samples in &ns {
                                for shift in &self.shifts {
                                    for &samples in &self.samples {
                                        for mismatch in &self.mismatches {
                                            for i in 0..self.seeds {
                                                out.push(Job {
                                                    scenario: scenario.clone(),
                                                    filter,
                                                    measure,
                                                    alpha,
                                                    epsilon,
                                                    n_samples,
                                                    shift: shift.clone(),
                                                    samples,
                                                    mismatch: mismatch.clone(),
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
pub fn shard<T>(jobs: Vec<T>, k: usize, n: usize) -> Vec<T> {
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
    /// What the record was computed from; default (format 0) in older records.
    #[serde(default)]
    pub identity: Identity,
    /// W1 distance of the true noise to the nominal (`null`/NaN: the set-up
    /// failed before it was known).
    #[serde(with = "nonfinite")]
    pub shift_w1: f64,
    /// Metrics (see [`crate::episode::EpisodeSummary`]); `timing` holds the
    /// machine-dependent ones.
    pub metrics: Metrics,
    /// Latencies (machine dependent, excluded from determinism checks).
    pub timing: Timing,
    /// Downsampled planar trajectory, when kept.
    #[serde(default, with = "nonfinite::trajectory")]
    pub trajectory: Option<Vec<[f32; 2]>>,
    /// The scene the episode ran in, as reports draw it (with its trajectory;
    /// absent in records written before scenes were recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scene: Option<Scene>,
}

/// What a report draws of an episode's world, written into its record so a
/// report never reloads a scenario or a model (which may have changed since).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    /// Obstacles as discs in the plane: nominal centre and radius \[m\].
    pub obstacles: Vec<SceneObstacle>,
    /// Half-width of the noisy band drawn around each obstacle: twice the
    /// controller noise's standard deviation \[m\].
    #[serde(with = "nonfinite")]
    pub noise_band_m: f64,
    /// Radius of the robot's collision geometry \[m\] (obstacles are drawn grown by it).
    #[serde(with = "nonfinite")]
    pub robot_radius_m: f64,
    /// Initial position `(x, y)`.
    pub start: [f64; 2],
    /// Goal position, if the scenario has one.
    pub goal: Option<[f64; 2]>,
    /// The reference circle, if the scenario tracks one.
    pub reference: Option<crate::control::CircularReference>,
}

/// One obstacle of a [`Scene`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneObstacle {
    /// Name.
    pub name: String,
    /// Nominal centre `(x, y)` \[m\].
    pub centre: [f64; 2],
    /// Nominal radius \[m\].
    pub radius_m: f64,
}

impl Scene {
    /// The scene of `scn` for a robot of collision radius `robot_radius_m`
    /// (obstacles whose barrier does not build are left out, as they were never run).
    pub fn of(scn: &Scenario, robot_radius_m: f64) -> Self {
        Scene {
            obstacles: scn
                .obstacles
                .iter()
                .filter_map(|o| {
                    let (centre, radius_m) = crate::barrier::disc(o.build().ok()?.as_ref())?;
                    Some(SceneObstacle {
                        name: o.name().to_owned(),
                        centre,
                        radius_m,
                    })
                })
                .collect(),
            noise_band_m: 2.0 * scn.controller_noise.std_dev(),
            robot_radius_m,
            start: [
                scn.initial_state.first().copied().unwrap_or(f64::NAN),
                scn.initial_state.get(1).copied().unwrap_or(f64::NAN),
            ],
            goal: scn.goal.as_ref().map(|g| [g.state[0], g.state[1]]),
            reference: scn.reference,
        }
    }
}

/// Declares [`Metrics`]: the fields of the first list have the name, type and
/// meaning of the [`crate::episode::EpisodeSummary`] field they are copied from
/// (the copy is generated, so a field is named once); the second list is
/// computed from the summary by [`Metrics::from_summary`].
macro_rules! metrics {
    (
        copied { $( $(#[$cm:meta])* $cf:ident : $ct:ty, )* }
        derived { $( $(#[$dm:meta])* $df:ident : $dt:ty, )* }
    ) => {
        /// Deterministic per-episode metrics.
        #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
        pub struct Metrics {
            $( $(#[$cm])* pub $cf: $ct, )*
            $( $(#[$dm])* pub $df: $dt, )*
        }

        #[cfg(feature = "mujoco")]
        impl Metrics {
            /// The summary's fields of the first list, and the derived ones.
            fn with_derived(s: &crate::episode::EpisodeSummary, d: Derived) -> Self {
                Self {
                    $( $cf: s.$cf.clone(), )*
                    $( $df: d.$df, )*
                }
            }
        }

        /// The computed fields of [`Metrics`].
        #[cfg(feature = "mujoco")]
        struct Derived {
            $( $df: $dt, )*
        }
    };
}

metrics! {
    copied {
        /// goal | timeout | collision | failed
        outcome: Outcome,
        /// Why.
        reason: String,
        /// Steps.
        steps: usize,
        /// Minimum clearance \[m\] (`null`/NaN: no obstacle, or no step).
        #[serde(with = "nonfinite")]
        min_clearance_m: f64,
        /// Max over steps of the true violation probability (`null`/NaN: no step
        /// or no obstacle).
        #[serde(with = "nonfinite")]
        max_p_violation: f64,
        /// Mean over steps (`null`/NaN as above).
        #[serde(with = "nonfinite")]
        mean_p_violation: f64,
        /// Steps in contact.
        collision_steps: usize,
        /// Time to goal \[s\].
        time_to_goal_secs: Option<f64>,
        /// Tracking RMSE \[m\].
        tracking_rmse_m: Option<f64>,
        /// Path length \[m\].
        #[serde(with = "nonfinite")]
        path_length_m: f64,
        /// Control effort.
        #[serde(with = "nonfinite")]
        control_effort: f64,
        /// Relaxed-QP steps.
        relaxed_steps: u64,
        /// Fallback steps.
        fallback_steps: u64,
        /// Steps where the filter's own R(x) > 0 (fresh samples re-estimate it).
        #[serde(default)]
        risk_positive_steps: usize,
        /// Obstacle-steps where the premise of the DR guarantee held
        /// ([`crate::episode::PremiseStep`]).
        #[serde(default)]
        premise_held: usize,
        /// Obstacle-steps where it failed.
        #[serde(default)]
        premise_failed: usize,
        /// Obstacle-steps with the premise held and P_true > 1 − α (must be 0).
        #[serde(default)]
        theorem_violations: usize,
        /// Obstacle-steps with the premise failed and P_true > 1 − α.
        #[serde(default)]
        violations_outside_premise: usize,
        /// Obstacle-steps where the premise on the support held (the world's law
        /// clamped onto the declared support within ε of the samples, R ≤ 0).
        #[serde(default)]
        premise_on_support_held: usize,
        /// Obstacle-steps with it held and P_true > 1 − α + P(w ∉ support) (must be 0).
        #[serde(default)]
        support_bound_violations: usize,
        /// Obstacle-steps measured against realised geometry (`world.realize`).
        #[serde(default)]
        realised_steps: usize,
        /// Physical violations among them (MuJoCo's signed distance < 0).
        #[serde(default)]
        realised_violations: usize,
        /// `Σ P_true` over them (expected physical violations).
        #[serde(default, with = "nonfinite")]
        realised_expected: f64,
        /// `Σ P_true(1 − P_true)` over them.
        #[serde(default, with = "nonfinite")]
        realised_variance: f64,
    }
    derived {
        /// Success: goal reached (go-to-goal) or full run without collision (tracking).
        success: bool,
        /// Fraction of steps with P_true > 1 − α.
        #[serde(with = "nonfinite")]
        frac_steps_above: f64,
        /// Mean W1 between the world's law and the controller's samples (`None` when
        /// not evaluated, e.g. 2-D noise).
        #[serde(default)]
        mean_w1_to_samples: Option<f64>,
        /// Largest of them.
        #[serde(default)]
        max_w1_to_samples: Option<f64>,
        /// A fingerprint of the trajectory (steps, path length, clearance, effort, bit
        /// for bit): episodes with equal fingerprints drove the same path, e.g. the same
        /// seed re-scored under another shift when the samples come from the nominal
        /// model. The report counts distinct ones and puts intervals over them only.
        #[serde(default)]
        trajectory_fingerprint: u64,
    }
}

#[cfg(feature = "mujoco")]
impl Metrics {
    /// The metrics of an episode whose scenario declares a goal or not
    /// (`has_goal`: a timeout is then no success).
    pub fn from_summary(s: &crate::episode::EpisodeSummary, has_goal: bool) -> Self {
        use crate::episode::Outcome;
        let success = match s.outcome {
            Outcome::Goal => true,
            Outcome::Timeout => !has_goal,
            _ => false,
        };
        // FNV-1a over the bit patterns: stable across runs and machines.
        let mut fingerprint: u64 = 0xcbf2_9ce4_8422_2325;
        for v in [
            s.steps as u64,
            s.path_length_m.to_bits(),
            s.min_clearance_m.to_bits(),
            s.control_effort.to_bits(),
        ] {
            for b in v.to_le_bytes() {
                fingerprint = (fingerprint ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
            }
        }
        let w1 = s.mean_w1_to_samples.is_finite();
        Self::with_derived(
            s,
            Derived {
                success,
                frac_steps_above: if s.steps > 0 {
                    s.steps_violating as f64 / s.steps as f64
                } else {
                    0.0
                },
                trajectory_fingerprint: fingerprint,
                mean_w1_to_samples: w1.then_some(s.mean_w1_to_samples),
                max_w1_to_samples: w1.then_some(s.max_w1_to_samples),
            },
        )
    }
}

/// Machine-dependent numbers.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct Timing {
    /// Filter latency p50 \[µs\] (`null`/NaN: no filter step ran).
    #[serde(with = "nonfinite")]
    pub latency_p50_us: f64,
    /// Filter latency p99 \[µs\] (`null`/NaN as above).
    #[serde(with = "nonfinite")]
    pub latency_p99_us: f64,
    /// Wall time of the whole episode \[ms\].
    #[serde(with = "nonfinite")]
    pub episode_ms: f64,
}

/// What reading a results file found.
#[derive(Debug, Default)]
pub struct ReadOutcome {
    /// The records, in file order.
    pub records: Vec<EpisodeRecord>,
    /// 1-based numbers of complete lines that are not records.
    pub unreadable: Vec<usize>,
    /// Bytes of an unterminated last line that is not a record (a write cut
    /// short by a kill): ignored, its episode counts as not done.
    pub torn_tail: usize,
    /// Bytes up to the end of the last record or complete line: what remains
    /// once the torn tail is cut off.
    pub valid_len: u64,
}

/// Parses the bytes of a results file, line by line. Bytes, not text: a torn
/// tail may end inside a multi-byte character.
pub fn parse_results(bytes: &[u8]) -> ReadOutcome {
    let mut out = ReadOutcome::default();
    let mut start = 0;
    let mut lineno = 0;
    while start < bytes.len() {
        lineno += 1;
        let (end, next) = match bytes[start..].iter().position(|&b| b == b'\n') {
            Some(i) => (start + i, start + i + 1),
            None => (bytes.len(), bytes.len()),
        };
        let terminated = next > end;
        let line = bytes[start..end].trim_ascii();
        if !line.is_empty() {
            match serde_json::from_slice::<EpisodeRecord>(line) {
                Ok(r) => out.records.push(r),
                Err(_) if !terminated => {
                    out.torn_tail = end - start;
                    break;
                }
                Err(_) => out.unreadable.push(lineno),
            }
        }
        start = next;
        out.valid_len = start as u64;
    }
    out
}

/// Reads and parses a results file (a missing file is an error).
pub fn read_results(path: &Path) -> Result<ReadOutcome, BatchError> {
    let bytes = std::fs::read(path).map_err(io_err(path))?;
    Ok(parse_results(&bytes))
}

/// The records of a results file: a missing file has none, a torn last line is
/// ignored, any other line that is not a record is an error naming it.
pub fn read_records(path: &Path) -> Result<Vec<EpisodeRecord>, BatchError> {
    let r = match read_results(path) {
        Ok(r) => r,
        Err(BatchError::Io { source, .. }) if source.kind() == std::io::ErrorKind::NotFound => {
            return Ok(vec![])
        }
        Err(e) => return Err(e),
    };
    if !r.unreadable.is_empty() {
        return Err(BatchError::Unreadable {
            path: path.display().to_string(),
            lines: r.unreadable,
        });
    }
    Ok(r.records)
}

/// The last record of each key, in file order, and how many earlier ones it
/// superseded (a resume after an edit appends a new record beside the old one).
pub fn latest_by_key(records: Vec<EpisodeRecord>) -> (Vec<EpisodeRecord>, usize) {
    let mut last: std::collections::HashMap<String, usize> = std::collections::HashMap::new();
    for (i, r) in records.iter().enumerate() {
        last.insert(r.key.clone(), i);
    }
    let n = records.len();
    let kept: Vec<EpisodeRecord> = records
        .into_iter()
        .enumerate()
        .filter(|(i, r)| last.get(&r.key) == Some(i))
        .map(|(_, r)| r)
        .collect();
    let superseded = n - kept.len();
    (kept, superseded)
}

/// The process holding a `flock` on `file`, from the kernel's lock table.
fn lock_holder(file: &std::fs::File) -> Option<u32> {
    use std::os::unix::fs::MetadataExt;
    let ino = file.metadata().ok()?.ino();
    let table = std::fs::read_to_string("/proc/locks").ok()?;
    table.lines().find_map(|l| {
        // "1: FLOCK  ADVISORY  WRITE 1234 08:01:5678 0 EOF"
        let f: Vec<&str> = l.split_whitespace().collect();
        let inode = f.get(5)?.rsplit(':').next()?.parse::<u64>().ok()?;
        (f.get(1) == Some(&"FLOCK") && inode == ino)
            .then(|| f.get(4)?.parse().ok())
            .flatten()
    })
}

/// Takes the exclusive lock of a results file, or names who holds it.
fn lock_exclusive(file: &std::fs::File, path: &Path) -> Result<(), BatchError> {
    match file.try_lock() {
        Ok(()) => Ok(()),
        Err(std::fs::TryLockError::WouldBlock) => Err(BatchError::Locked {
            path: path.display().to_string(),
            holder: lock_holder(file),
        }),
        Err(std::fs::TryLockError::Error(e)) => Err(io_err(path)(e)),
    }
}

/// Appends lines to the results file, one flushed write per record. The file is
/// locked exclusively while the writer lives (the lock ends with the process, so
/// a killed batch leaves none behind).
pub struct ResultsWriter {
    path: PathBuf,
    file: std::fs::File,
}

impl ResultsWriter {
    /// Opens `path` for appending (a symbolic link is followed; a device, FIFO or
    /// folder is refused), takes its lock, reads what it holds, and cuts off a
    /// torn last line so that the next record starts on a line of its own.
    pub fn open(path: &Path) -> Result<(Self, ReadOutcome), BatchError> {
        use std::io::Read;
        let target = crate::fsio::resolve_output(path)?;
        if let Some(p) = target.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(p).map_err(io_err(p))?;
        }
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .append(true)
            .create(true)
            .open(&target)
            .map_err(io_err(path))?;
        lock_exclusive(&file, path)?;
        let mut bytes = Vec::new();
        file.read_to_end(&mut bytes).map_err(io_err(path))?;
        let read = parse_results(&bytes);
        let valid = read.valid_len as usize;
        if valid < bytes.len() {
            file.set_len(read.valid_len).map_err(io_err(path))?;
        }
        if valid > 0 && bytes[valid - 1] != b'\n' {
            file.write_all(b"\n").map_err(io_err(path))?;
        }
        Ok((
            Self {
                path: path.to_path_buf(),
                file,
            },
            read,
        ))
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
}

/// Merges the results files of one batch's shards into `out` (sorted by key,
/// written atomically). Refused: no inputs, a missing or empty input, an input
/// with unreadable lines, inputs of different batches (name or [`Identity`]),
/// the same scenario name with different content, the same key with different
/// job identities, and an `out` that a running batch holds locked.
pub fn merge(inputs: &[PathBuf], out: &Path) -> Result<MergeOutcome, BatchError> {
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
    let mut all: BTreeMap<String, (EpisodeRecord, usize)> = BTreeMap::new();
    let mut batch: Option<(String, String, usize)> = None;
    let mut scenarios: BTreeMap<String, (String, usize)> = BTreeMap::new();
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
            let id = &rec.identity;
            match &batch {
                None => batch = Some((id.batch_name.clone(), id.batch.clone(), i)),
                Some((name, hash, j)) if *name != id.batch_name || *hash != id.batch => {
                    let why = if *name != id.batch_name {
                        format!("batch `{name}` and batch `{}`", id.batch_name)
                    } else {
                        format!(
                            "batch `{name}` with different `set`, `base_seed` or record format (identity {hash} and {})",
                            id.batch
                        )
                    };
                    return fail(format!(
                        "{} and {} hold different batches ({why}): merge the shards of one batch definition",
                        inputs[*j].display(),
                        p.display()
                    ));
                }
                Some(_) => {}
            }
            match scenarios.get(&rec.job.scenario) {
                None => {
                    scenarios.insert(rec.job.scenario.clone(), (id.scenario.clone(), i));
                }
                Some((h, j)) if *h != id.scenario => {
                    return fail(format!(
                        "{} and {} ran different contents of scenario `{}`",
                        inputs[*j].display(),
                        p.display(),
                        rec.job.scenario
                    ));
                }
                Some(_) => {}
            }
            match all.get(&rec.key) {
                None => {
                    all.insert(rec.key.clone(), (rec, i));
                }
                Some((old, j)) if old.identity.job != rec.identity.job => {
                    return fail(format!(
                        "{} and {} hold different jobs under one key `{}`",
                        inputs[*j].display(),
                        p.display(),
                        rec.key
                    ));
                }
                Some(_) => outcome.duplicates += 1,
            }
        }
    }
    let mut f = std::io::BufWriter::new(crate::fsio::AtomicFile::create(&target)?);
    for (r, _) in all.values() {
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
    outcome.episodes = all.len();
    Ok(outcome)
}

/// Keys already present in a results file.
pub fn done_keys(path: &Path) -> Result<HashSet<String>, BatchError> {
    Ok(read_records(path)?.into_iter().map(|r| r.key).collect())
}

#[cfg(all(feature = "mujoco", feature = "cli"))]
pub use runner::{run_batch, run_job, BatchOutcome, RunOptions};

#[cfg(all(feature = "mujoco", feature = "cli"))]
mod runner {
    use super::*;
    use crate::episode::{self, Observer, StepView};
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
    }

    /// Runs one job to a record (a setup failure is a failed record, not an error).
    pub fn run_job(
        spec: &BatchSpec,
        plan: &Plan,
        planned: &PlannedJob,
        models: &HashMap<String, crate::sim::SharedModel>,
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
                .then(|| Scene::of(&scn, shared.robot_radius_m())),
        }
    }

    /// Runs (or resumes) a batch. Planning comes first and touches no file:
    /// every cell's scenario is resolved and its filter built, so a bad cell is
    /// an error naming it before any episode runs. Then the results file is
    /// locked, read, and every job whose identical record it holds is skipped.
    pub fn run_batch(spec: &BatchSpec, opts: &RunOptions) -> Result<BatchOutcome, BatchError> {
        // One MuJoCo model per scenario and mismatch level: mass, inertia, servo
        // gains, rotor lag, friction and drag are edits of the model itself.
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
        let mut plan = spec.plan_with(&mut |job, scn| {
            let shared = models
                .get(&model_key(job))
                .ok_or_else(|| "model not loaded".to_owned())?;
            episode::build_filter(scn, job.filter, shared, scn.seed)
                .map(drop)
                .map_err(|e| e.to_string())
        })?;
        let mut jobs = std::mem::take(&mut plan.jobs);
        if let Some((k, n)) = opts.shard {
            jobs = shard(jobs, k, n);
        }
        let (writer, read) = ResultsWriter::open(&opts.out)?;
        let mut outcome = BatchOutcome {
            torn_tail: read.torn_tail,
            unreadable: read.unreadable,
            ..Default::default()
        };
        // Key → job hashes the file holds (`None`: a record without identity).
        let mut held: HashMap<String, Vec<Option<u64>>> = HashMap::new();
        for r in read.records {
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
        let writer = Mutex::new(writer);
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
        let failed = std::sync::atomic::AtomicUsize::new(0);
        pool.install(|| {
            use rayon::prelude::*;
            jobs.par_iter().for_each(|job| {
                let rec = run_job(spec, &plan, job, &models);
                if rec.metrics.outcome == Outcome::Failed {
                    failed.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                }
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
        outcome.ran = jobs.len();
        outcome.failed = failed.into_inner();
        Ok(outcome)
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

    const PINNED: [&str; 5] = [
        "dubins|cbf|-|a=0.95|e=0|n=100|none|seed=0=e436a507b2194a85",
        "dubins|dr-cbf|worst|a=0.95|e=0|n=100|none|seed=1=059a81e9010adb77",
        "dubins|dr-cbf|worst|a=0.95|e=0.01|n=100|none|seed=2=9cb32b234310f8b4",
        "dubins|dr-cbf|wasserstein-ball|a=0.95|e=0|n=100|mean+0.05|seed=0=6bd7ed30b226c99c",
        "dubins|dr-cbf|wasserstein-ball|a=0.95|e=0.01|n=100|mean+0.05|seed=1=9966ee395e9c7541",
    ];
    #[test]
    fn job_hashes_do_not_depend_on_how_the_job_is_typed() {
        // Pinned from the plan of records written before jobs were typed (the
        // filter and measure as strings, the scenario built from override strings):
        // the same inputs must keep their identities, or every resume re-runs.
        let spec = BatchSpec::from_toml_str(SPEC, "t.toml").unwrap();
        let plan = spec.plan().unwrap();
        let got: Vec<String> = plan
            .jobs
            .iter()
            .step_by(7)
            .map(|j| format!("{}={:016x}", j.job.key(), j.job_hash))
            .collect();
        assert_eq!(got, PINNED);
    }

    #[test]
    fn grid_collapses_risk_dimensions_for_cbf() {
        let spec = BatchSpec::from_toml_str(SPEC, "t.toml").unwrap();
        let jobs = spec.jobs();
        // cbf: 1 × 1 × 2 shifts × 3 seeds = 6; dr-cbf: 2 measures × 2 ε × 2 × 3 = 24
        assert_eq!(jobs.len(), 30);
        assert_eq!(spec.job_count(), Some(30), "counted without building");
        let keys: HashSet<_> = jobs.iter().map(|j| j.key()).collect();
        assert_eq!(keys.len(), 30, "keys are unique");
    }

    #[test]
    fn a_shift_with_a_key_it_does_not_have_is_rejected() {
        let base = "name = \"s\"\nscenarios = [\"dubins\"]\nfilters = [\"cbf\"]\nseeds = 1\n";
        for shift in [
            "{ kind = \"none\", delta = 0.1 }",
            "{ kind = \"scale\", factor = 2.0, delta = 0.1 }",
        ] {
            let text = format!("{base}shifts = [{shift}]\n");
            let e = BatchSpec::from_toml_str(&text, "t.toml").expect_err(shift);
            assert!(e.to_string().contains("delta"), "{shift}: {e}");
        }
        let ok = format!("{base}shifts = [{{ kind = \"none\" }}]\n");
        assert_eq!(
            BatchSpec::from_toml_str(&ok, "t.toml")
                .expect("none")
                .shifts,
            [Shift::None {}]
        );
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
            identity: Identity::default(),
            shift_w1: 0.0,
            metrics: Metrics::default(),
            timing: Timing::default(),
            trajectory: None,
            scene: None,
        };
        let (mut w, _) = ResultsWriter::open(&p).unwrap();
        w.append(&rec).unwrap();
        drop(w);
        // A killed writer leaves half a line.
        let mut f = std::fs::OpenOptions::new().append(true).open(&p).unwrap();
        f.write_all(b"{\"key\":\"half").unwrap();
        drop(f);
        assert_eq!(done_keys(&p).unwrap().len(), 1);
        let (mut w, read) = ResultsWriter::open(&p).unwrap();
        assert_eq!(read.torn_tail, "{\"key\":\"half".len());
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
            (
                "shifts=[{kind='mean', delta=0.1}, {kind='mean', delta=0.1}]",
                "shifts",
            ),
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
            "name='x'\nscenarios=['dubins']\nfilters=['cbf']\nseeds=9223372036854775807\nalphas=[0.9, 0.95, 0.99]\nmax_jobs=9223372036854775807\n",
            "b.toml",
        )
        .expect_err("overflow");
        assert!(e.to_string().contains("jobs"), "{e}");
        let ok = BatchSpec::from_toml_str(
            "name='x'\nscenarios=['dubins']\nfilters=['cbf']\nseeds=3\nmax_jobs=3\n",
            "b.toml",
        )
        .expect("3 jobs under a cap of 3");
        assert_eq!(ok.job_count(), Some(3));
        assert_eq!(ok.jobs().len(), 3);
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
            scene: None,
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

    #[test]
    fn identities_follow_the_definition_not_the_grid_size() {
        let plan = |extra: &str| {
            let seeds = if extra.contains("seeds=") {
                ""
            } else {
                "seeds=2\n"
            };
            let spec = BatchSpec::from_toml_str(
                &format!("name='x'\nscenarios=['dubins']\nfilters=['cbf']\n{seeds}{extra}\n"),
                "b.toml",
            )
            .unwrap();
            let p = spec.plan().unwrap();
            let ids: Vec<Identity> = p.jobs.iter().map(|j| p.identity(j)).collect();
            ids
        };
        let a = plan("");
        // More seeds: the first two jobs keep their identities.
        let b = plan("seeds=3");
        assert_eq!(a[..], b[..2]);
        // Edited overrides: every hash but the format changes.
        let c = plan("set=['duration_secs=5.0']");
        assert_ne!(a[0].batch, c[0].batch);
        assert_ne!(a[0].scenario, c[0].scenario);
        assert_ne!(a[0].job, c[0].job);
        // Another base seed: the job of seed 1 is not the same job.
        let d = plan("base_seed=1\nseeds=1");
        assert_ne!(a[1].job, d[0].job);
        assert_eq!(a[0].format, RECORD_FORMAT);
        assert_ne!(a[0].job, a[1].job);
    }
}
