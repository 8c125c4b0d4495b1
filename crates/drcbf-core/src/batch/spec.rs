//! The batch file, its grid and its plan: jobs in a fixed order, checked before work; shards.

use super::*;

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
    /// First seed: 1 by default, the built-in scenarios' seed and `drcbf run`'s, so
    /// a batch's first episode of a cell is the one `drcbf run` shows.
    #[serde(default = "default_base_seed")]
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

pub(super) fn default_measures() -> Vec<MeasureName> {
    vec![MeasureName::Worst]
}
pub(super) fn default_alphas() -> Vec<f64> {
    vec![0.95]
}
pub(super) fn default_eps() -> Vec<f64> {
    vec![0.01]
}
pub(super) fn default_ns() -> Vec<usize> {
    vec![100]
}
pub(super) fn default_shifts() -> Vec<Shift> {
    vec![Shift::None {}]
}
pub(super) fn default_sources() -> Vec<SampleSource> {
    vec![SampleSource::Nominal]
}
pub(super) fn default_mismatches() -> Vec<Mismatch> {
    vec![Mismatch::default()]
}
pub(super) fn default_base_seed() -> u64 {
    1
}
pub(super) fn default_traj() -> u64 {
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
        // The nominal source keeps the keys of records written before the axis, and
        // `world` keeps its old spelling `true` in keys, so records written before the
        // rename are still this job's (not a second cell of the same episodes).
        let source = match self.samples {
            SampleSource::Nominal => String::new(),
            SampleSource::World => "|samples=true".to_owned(),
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
        if let Some(a) = self.shift.adversary() {
            s.world.adversary = Some(a);
        }
        if !self.mismatch.is_none() {
            s.mismatch = self.mismatch.clone();
        }
        Ok(())
    }
}

/// Serde of [`Job::measure`]: a measure's name, or `-` for none (as records have
/// always spelled it).
pub mod measure_or_dash {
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

impl BatchSpec {
    /// Number of jobs of the grid (`None` on overflow), computed without
    /// building it.
    pub fn job_count(&self) -> Option<u64> {
        // Measures without a ball run once per cell, not once per ε.
        let ball = self.measures.iter().filter(|m| uses_epsilon(**m)).count() as u64;
        let measure_eps = (self.measures.len() as u64 - ball)
            .checked_add(ball.checked_mul(self.epsilons.len() as u64)?)?;
        let per_filter = |f: FilterKind| -> Option<u64> {
            let mut n = self.alphas.len() as u64;
            if uses_risk(f) {
                n = n
                    .checked_mul(measure_eps)?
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
        let text = crate::inputs::read_capped_text(path, crate::inputs::MAX_TEXT_INPUT_BYTES)
            .map_err(io_err(path))?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Parses and checks batch TOML.
    pub fn from_toml_str(text: &str, source: &str) -> Result<Self, BatchError> {
        let mut spec: BatchSpec = toml::from_str(text).map_err(|e| BatchError::Spec {
            path: source.to_owned(),
            message: e.to_string().trim().replace('\n', " "),
        })?;
        let bad = |m: String| BatchError::Spec {
            path: source.to_owned(),
            message: m,
        };
        spec.check_values().map_err(bad)?;
        // −0.0 and 0.0 are one grid entry (and one cell key): `e=-0` would run the
        // episodes of `e=0` again.
        for e in &mut spec.epsilons {
            *e += 0.0;
        }
        for a in &mut spec.alphas {
            *a += 0.0;
        }
        spec.shifts = spec.shifts.iter().map(Shift::normalised).collect();
        check_set_against_axes(&spec).map_err(bad)?;
        if !is_plain_name(&spec.name) {
            return Err(bad(format!(
                "`name` = {:?} must be one plain file name (it names the folder results/<name>/): no `/`, not `.` or `..`, not empty",
                spec.name
            )));
        }
        spec.check_unique_entries().map_err(bad)?;
        spec.check_job_count().map_err(bad)?;
        spec.check_scenarios().map_err(bad)?;
        Ok(spec)
    }

    /// The lists are not empty and their values in range.
    fn check_values(&self) -> Result<(), String> {
        if self.scenarios.is_empty() {
            return Err("`scenarios` is empty".into());
        }
        if self.filters.is_empty() {
            return Err("`filters` is empty".into());
        }
        if self.seeds == 0 {
            return Err("`seeds` must be ≥ 1".into());
        }
        for a in &self.alphas {
            if !(*a > 0.0 && *a < 1.0) {
                return Err(format!("`alphas`: {a} is not in (0, 1)"));
            }
        }
        for e in &self.epsilons {
            if !(e.is_finite() && *e >= 0.0) {
                return Err(format!("`epsilons`: {e} must be ≥ 0"));
            }
        }
        if self.n_samples.contains(&0) {
            return Err("`n_samples`: 0 is not allowed".into());
        }
        if self.measures.is_empty()
            || self.alphas.is_empty()
            || self.epsilons.is_empty()
            || self.n_samples.is_empty()
            || self.shifts.is_empty()
            || self.samples.is_empty()
            || self.mismatches.is_empty()
        {
            return Err(
                "`measures`, `alphas`, `epsilons`, `n_samples`, `shifts`, `samples`, `mismatches` must not be empty"
                    .into(),
            );
        }
        Ok(())
    }

    /// No grid entry is repeated: it would run (and count) the same episodes twice.
    fn check_unique_entries(&self) -> Result<(), String> {
        check_unique("scenarios", self.scenarios.iter().cloned())
            .and_then(|_| {
                check_unique(
                    "filters",
                    self.filters.iter().map(|f| f.as_str().to_owned()),
                )
            })
            .and_then(|_| {
                check_unique(
                    "measures",
                    self.measures.iter().map(|m| m.as_str().to_owned()),
                )
            })
            .and_then(|_| check_unique("alphas", self.alphas.iter().map(|a| format!("{a}"))))
            .and_then(|_| check_unique("epsilons", self.epsilons.iter().map(|e| format!("{e}"))))
            .and_then(|_| check_unique("n_samples", self.n_samples.iter().map(|n| n.to_string())))
            // By what the world plays: `none`, `mean` by 0 and `scale` by 1 are one.
            .and_then(|_| check_unique("shifts", self.shifts.iter().map(Shift::played_label)))
            .and_then(|_| {
                check_unique(
                    "samples",
                    self.samples.iter().map(|s| s.as_str().to_owned()),
                )
            })
            .and_then(|_| check_unique("mismatches", self.mismatches.iter().map(mismatch_label)))
    }

    /// The grid's job count is within the cap and the machine's memory, and its
    /// seeds within TOML's integers.
    fn check_job_count(&self) -> Result<(), String> {
        let cap = self.max_jobs.unwrap_or(DEFAULT_MAX_JOBS);
        match self.job_count() {
            None => {
                return Err(format!(
                    "the grid has more than {} jobs (`seeds` = {})",
                    u64::MAX,
                    self.seeds
                ))
            }
            Some(n) if n > cap => {
                return Err(format!(
                    "the grid has {n} jobs, more than the cap of {cap}: reduce `seeds` or the lists, or raise the cap with `max_jobs = {n}`"
                ))
            }
            Some(n) => {
                // A raised cap is still bounded by the machine: the plan holds every
                // job (twice while it is built) with its key.
                let longest = self.scenarios.iter().map(String::len).max().unwrap_or(0);
                let per_job = (std::mem::size_of::<PlannedJob>() + 2 * longest + 160) as u64;
                let bytes = n.saturating_mul(2 * per_job);
                if let Err(budget) = crate::memory::check(bytes) {
                    return Err(format!(
                        "the grid has {n} jobs, whose plan would need about {} of memory, more than the {} available: reduce `seeds` or the lists",
                        crate::memory::human(bytes),
                        crate::memory::human(budget)
                    ));
                }
            }
        }
        // Seeds reach the scenario as TOML integers (i64).
        if self
            .base_seed
            .checked_add(self.seeds - 1)
            .is_none_or(|last| last > i64::MAX as u64)
        {
            return Err(format!(
                "`base_seed` = {} with `seeds` = {}: the last seed exceeds {}",
                self.base_seed,
                self.seeds,
                i64::MAX
            ));
        }
        Ok(())
    }

    /// Every scenario loads, and every shift and mismatch applies to it.
    fn check_scenarios(&self) -> Result<(), String> {
        // Two entries that resolve to one scenario (`scn.toml` and `./scn.toml`, or a built-in and
        // its dump) would run the same episodes twice under two names.
        let mut seen: BTreeMap<String, &str> = BTreeMap::new();
        for s in &self.scenarios {
            let scn = load_scenario(s, &self.set).map_err(|e| format!("scenario `{s}`: {e}"))?;
            let hash = scenario_hash(&scn).map_err(|e| format!("scenario `{s}`: {e}"))?;
            if let Some(first) = seen.insert(hash, s) {
                return Err(format!(
                    "`scenarios` lists `{first}` and `{s}`, which resolve to the same scenario: a repeated entry would run the same episodes twice"
                ));
            }
            for sh in &self.shifts {
                sh.apply(&scn.controller_noise)
                    .map_err(|e| format!("`shifts` {}: {e}", sh.label()))?;
            }
            for m in self.mismatches.iter().filter(|m| !m.is_none()) {
                let mut with = scn.clone();
                with.mismatch = m.clone();
                with.validate().map_err(|e| {
                    format!("`mismatches` {} on scenario `{s}`: {e}", mismatch_label(m))
                })?;
            }
        }
        Ok(())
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
        let mut skipped = Vec::new();
        let mut skipping: Option<String> = None;
        for job in jobs {
            let cell = job.cell();
            if skipping.as_ref() == Some(&cell) {
                continue;
            }
            let cell_hash = match &current {
                Some((c, h)) if *c == cell => *h,
                _ => {
                    let bad = |message: String| BatchError::Cell {
                        cell: cell.clone(),
                        message,
                    };
                    let mut scn = job.scenario(self).map_err(bad)?;
                    // An order statistic with too few samples promises nothing:
                    // the grid's other N still run, and the plan says which cell
                    // was left out.
                    // cvar-cbc reads α (and ε) from cvar or the ball only: a grid
                    // crossing it with the other measures runs those with it alone.
                    let cbc_reads = |m: Option<MeasureName>| {
                        matches!(m, Some(MeasureName::Cvar | MeasureName::WassersteinBall))
                    };
                    // Only when the grid has a measure it reads: else the cell
                    // fails the plan below, as a mistake.
                    if job.filter == crate::filter::FilterKind::CvarCbc
                        && !cbc_reads(job.measure)
                        && self.measures.iter().any(|m| cbc_reads(Some(*m)))
                    {
                        skipped.push(format!(
                            "{cell}: cvar-cbc takes its α from cvar or wasserstein-ball only, not run"
                        ));
                        skipping = Some(cell);
                        continue;
                    }
                    if let Some(needed) = crate::risk::baselines::min_samples(&scn.measure()) {
                        // Only when another N of the grid runs: else the cell fails
                        // the plan below with the least N.
                        let some_n_runs = self.n_samples.iter().any(|&n| n >= needed);
                        if scn.filter.n_samples < needed && some_n_runs {
                            skipped.push(format!(
                                "{cell}: `{}` needs N ≥ {needed} at α = {}, not run",
                                scn.filter.measure.as_str(),
                                scn.filter.alpha
                            ));
                            skipping = Some(cell);
                            continue;
                        }
                    }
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
            skipped,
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
                    // ε is read by the ball only: other measures run once, not once
                    // per ε with identical episodes.
                    let eps = match measure {
                        Some(m) if !uses_epsilon(m) => vec![self.epsilons[0]],
                        _ => eps.clone(),
                    };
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

/// Refuses a `set` entry whose key a grid axis writes in every job (the axis
/// would silently win): `filter.kind`, `filter.alpha`, `filter.samples`, `seed`,
/// `true_noise`; `filter.measure`, `filter.epsilon`, `filter.n_samples` when a
/// filter with a risk layer is in the grid; `mismatch` when `mismatches` lists a
/// level. The whole `filter` table is refused for the same reason.
fn check_set_against_axes(spec: &BatchSpec) -> Result<(), String> {
    let risk = spec.filters.iter().any(|&f| uses_risk(f));
    let mismatch = spec.mismatches.iter().any(|m| !m.is_none());
    let axes: &[(&str, &str, bool)] = &[
        (
            "filter",
            "filters, alphas, samples (and measures, epsilons, n_samples)",
            true,
        ),
        ("filter.kind", "filters", true),
        ("filter.alpha", "alphas", true),
        ("filter.samples", "samples", true),
        ("filter.measure", "measures", risk),
        ("filter.epsilon", "epsilons", risk),
        ("filter.n_samples", "n_samples", risk),
        ("seed", "seeds and base_seed", true),
        ("true_noise", "shifts (applied to controller_noise)", true),
        ("mismatch", "mismatches", mismatch),
    ];
    for entry in &spec.set {
        let key = entry
            .split_once('=')
            .map_or(entry.as_str(), |(k, _)| k)
            .trim();
        for &(axis, by, applies) in axes {
            let hit = key == axis || (axis != "filter" && key.starts_with(&format!("{axis}.")));
            if applies && hit {
                return Err(format!(
                    "`set` entry `{entry}` would be overridden in every job by the grid's `{by}`: give the value there instead"
                ));
            }
        }
    }
    Ok(())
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
