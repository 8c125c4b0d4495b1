//! Scenarios as the caller names them, episodes in MuJoCo with their per-step
//! arrays, batches, and results files read back.
//!
//! Long work runs on a worker thread with the GIL released; the calling thread
//! checks for Ctrl-C every 50 ms and, on one, asks the worker to stop (between
//! steps of an episode, between jobs of a batch) before raising it.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyString};

use drcbf_core::batch::{self as core_batch, BatchSpec};
use drcbf_core::scenario::{Scenario, BUILTINS};
use drcbf_lab::runner::Progress;
use drcbf_record::RecordSink;
use drcbf_sim::episode::{Observer, StepView};

use crate::arrays::{array1, array2};
use crate::errors::{to_py, value_error, PyResultExt};

/// `KEY=VALUE` assignments (TOML values), from a dict or a list of strings.
pub(crate) struct Overrides(pub(crate) Vec<String>);

impl Overrides {
    pub(crate) fn from_py(set: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let Some(set) = set else {
            return Ok(Overrides(Vec::new()));
        };
        if let Ok(d) = set.cast::<PyDict>() {
            let mut out = Vec::new();
            for (k, v) in d.iter() {
                let key: String = k.extract()?;
                let json: String = set
                    .py()
                    .import("json")?
                    .call_method1("dumps", (v,))?
                    .extract()?;
                let value: serde_json::Value = serde_json::from_str(&json)
                    .map_err(|e| value_error(format!("set[{key:?}]: {e}")))?;
                out.push(format!("{key}={}", toml_value(&value, &key)?));
            }
            return Ok(Overrides(out));
        }
        let list: Vec<String> = set.extract().map_err(|_| {
            value_error("set must be a dict {key: value} or a list of \"key=value\" strings")
        })?;
        Ok(Overrides(list))
    }
}

/// A JSON value as a TOML value literal.
fn toml_value(v: &serde_json::Value, key: &str) -> PyResult<String> {
    if v.is_null() {
        return Err(value_error(format!(
            "set[{key:?}] = None: TOML has no null"
        )));
    }
    let t = toml::Value::try_from(v).map_err(|e| value_error(format!("set[{key:?}]: {e}")))?;
    Ok(t.to_string())
}

/// A JSON document (a Python dict) as TOML text.
fn toml_text(py: Python<'_>, obj: &Bound<'_, PyAny>, what: &str) -> PyResult<String> {
    let json: String = py
        .import("json")?
        .call_method1("dumps", (obj,))?
        .extract()?;
    let value: serde_json::Value =
        serde_json::from_str(&json).map_err(|e| value_error(format!("{what}: {e}")))?;
    let table = toml::Value::try_from(&value)
        .map_err(|e| value_error(format!("{what}: {e} (a dict of TOML values, no None)")))?;
    if !table.is_table() {
        return Err(value_error(format!("{what} must be a dict")));
    }
    toml::to_string(&table).map_err(|e| value_error(format!("{what}: {e}")))
}

/// A file path or a name, from a str or an `os.PathLike`.
fn path_or_name(obj: &Bound<'_, PyAny>) -> PyResult<String> {
    let s = obj
        .py()
        .import("os")?
        .call_method1("fspath", (obj,))
        .map_err(|_| value_error("expected a built-in name, a path or a dict"))?;
    s.extract()
}

/// The scenario the caller names: a built-in name, a TOML file, or a dict.
pub(crate) fn scenario_of(obj: &Bound<'_, PyAny>, overrides: &[String]) -> PyResult<Scenario> {
    Ok(scenario_and_file(obj, overrides)?.0)
}

/// [`scenario_of`] with the scenario's file, when it came from one (an output must
/// not replace it).
fn scenario_and_file(
    obj: &Bound<'_, PyAny>,
    overrides: &[String],
) -> PyResult<(Scenario, Option<PathBuf>)> {
    if obj.is_instance_of::<PyDict>() {
        let text = toml_text(obj.py(), obj, "scenario")?;
        return Ok((
            Scenario::from_toml_str(&text, "<dict>", overrides).py()?,
            None,
        ));
    }
    let s = path_or_name(obj)?;
    let is_name = BUILTINS.iter().any(|(n, _)| *n == s);
    let looks_like_path =
        s.contains('/') || s.ends_with(".toml") || !obj.is_instance_of::<PyString>();
    if is_name || !looks_like_path {
        Ok((
            drcbf_lab::front::load_scenario(Some(&s), None, overrides).py()?,
            None,
        ))
    } else {
        let file = PathBuf::from(&s);
        let scn = drcbf_lab::front::load_scenario(None, Some(&file), overrides).py()?;
        Ok((scn, Some(file)))
    }
}

/// The names of the built-in scenarios.
#[pyfunction]
pub(crate) fn scenario_names() -> Vec<&'static str> {
    BUILTINS.iter().map(|(n, _)| *n).collect()
}

/// The TOML text of a built-in scenario.
#[pyfunction]
pub(crate) fn scenario_toml(name: &str) -> PyResult<&'static str> {
    BUILTINS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, t)| *t)
        .ok_or_else(|| {
            value_error(format!(
                "unknown scenario `{name}` (one of {})",
                scenario_names().join(", ")
            ))
        })
}

/// The per-step arrays of one episode.
#[derive(Default)]
struct Trace {
    label: String,
    steps: usize,
    n: usize,
    m: usize,
    j: usize,
    time: Vec<f64>,
    state: Vec<f64>,
    guarded_point: Vec<f64>,
    u: Vec<f64>,
    u_nom: Vec<f64>,
    status: Vec<f64>,
    risk: Vec<f64>,
    h: Vec<f64>,
    p_true: Vec<f64>,
    clearance: Vec<f64>,
    slack: Vec<f64>,
    w1: Vec<f64>,
    premise: Vec<bool>,
    theorem_violated: Vec<bool>,
}

/// Collects every episode's per-step arrays; stops the loop when `stop` is set.
struct Traces {
    keep: bool,
    traces: Vec<Trace>,
    stop: Arc<AtomicBool>,
}

impl Observer for Traces {
    fn on_start(&mut self, controller: &str, _plant: &drcbf_sim::Plant) {
        self.traces.push(Trace {
            label: controller.to_owned(),
            ..Trace::default()
        });
    }
    fn on_step(&mut self, v: &StepView<'_>) {
        if !self.keep {
            return;
        }
        let Some(t) = self.traces.last_mut() else {
            return;
        };
        let d = v.diag;
        t.steps += 1;
        t.n = v.state.len();
        t.m = d.u.len();
        t.j = d.obstacles.len();
        t.time.push(v.time_secs);
        t.state.extend_from_slice(v.state);
        t.guarded_point.extend_from_slice(&v.guarded_point);
        t.u.extend_from_slice(&d.u);
        // The nominal has the input's length, or is empty for `none`'s steps.
        if d.u_nom.len() == d.u.len() {
            t.u_nom.extend_from_slice(&d.u_nom);
        } else {
            t.u_nom.extend(std::iter::repeat_n(f64::NAN, d.u.len()));
        }
        t.status
            .push(d.status.as_ref().map_or(-1.0, |s| f64::from(s.code())));
        for (k, o) in d.obstacles.iter().enumerate() {
            t.risk.push(o.risk);
            t.h.push(o.h);
            t.slack.push(o.slack);
            t.p_true.push(v.p_true.get(k).copied().unwrap_or(f64::NAN));
            t.clearance
                .push(v.clearance.get(k).copied().unwrap_or(f64::NAN));
            let p = v.premise.get(k).copied().unwrap_or_default();
            t.w1.push(p.w1_to_samples);
            t.premise.push(p.holds);
            t.theorem_violated.push(p.theorem_violated);
        }
    }
    fn interrupted(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }
}

impl Trace {
    fn into_dict<'py>(self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let (s, n, m, j) = (self.steps, self.n, self.m, self.j);
        d.set_item("time", array1(py, self.time))?;
        d.set_item("state", array2(py, self.state, s, n)?)?;
        d.set_item("guarded_point", array2(py, self.guarded_point, s, 3)?)?;
        d.set_item("u", array2(py, self.u, s, m)?)?;
        d.set_item("u_nom", array2(py, self.u_nom, s, m)?)?;
        d.set_item("status", array1(py, self.status))?;
        d.set_item("risk", array2(py, self.risk, s, j)?)?;
        d.set_item("h", array2(py, self.h, s, j)?)?;
        d.set_item("p_true", array2(py, self.p_true, s, j)?)?;
        d.set_item("clearance", array2(py, self.clearance, s, j)?)?;
        d.set_item("slack", array2(py, self.slack, s, j)?)?;
        d.set_item("w1_to_samples", array2(py, self.w1, s, j)?)?;
        let bools = |v: Vec<bool>| -> PyResult<Bound<'py, PyAny>> {
            PyArray1::from_vec(py, v)
                .reshape([s, j])
                .map(Bound::into_any)
        };
        d.set_item("premise", bools(self.premise)?)?;
        d.set_item("theorem_violated", bools(self.theorem_violated)?)?;
        Ok(d)
    }
}

/// Runs `work` on a worker thread with the GIL released, checking for Ctrl-C
/// every 50 ms; on one, sets `stop`, waits for the worker, and raises it.
fn interruptible<T: Send>(
    py: Python<'_>,
    stop: &Arc<AtomicBool>,
    work: impl FnOnce() -> T + Send,
) -> PyResult<T> {
    py.detach(|| {
        std::thread::scope(|scope| {
            let worker = scope.spawn(work);
            let mut interrupt: Option<PyErr> = None;
            while !worker.is_finished() {
                std::thread::sleep(Duration::from_millis(50));
                if interrupt.is_none() {
                    if let Err(e) = Python::attach(|py| py.check_signals()) {
                        stop.store(true, Ordering::Relaxed);
                        interrupt = Some(e);
                    }
                }
            }
            let out = worker.join().map_err(|p| crate::errors::panic_error(&*p));
            match interrupt {
                Some(e) => Err(e),
                None => out,
            }
        })
    })
}

/// Runs the scenario's episodes (one per controller of `compare`, else the
/// scenario's filter): `(summary JSON, [(label, per-step arrays)])`. The arrays
/// are `time`, `state`, `guarded_point` (steps × 3: the world position of the
/// point the barriers act on), `u`, `u_nom`, `status`, and per obstacle `risk`,
/// `h`, `p_true`, `clearance`, `slack`, `w1_to_samples`, `premise`,
/// `theorem_violated`.
#[pyfunction]
#[pyo3(signature = (scenario, compare, seed, save, set, steps))]
pub(crate) fn run<'py>(
    py: Python<'py>,
    scenario: &Bound<'py, PyAny>,
    compare: Vec<String>,
    seed: Option<u64>,
    save: Option<PathBuf>,
    set: Option<&Bound<'py, PyAny>>,
    steps: bool,
) -> PyResult<(String, Bound<'py, PyList>)> {
    let mut overrides = Overrides::from_py(set)?;
    if let Some(s) = seed {
        overrides.0.push(format!("seed={s}"));
    }
    let (scn, file) = scenario_and_file(scenario, &overrides.0)?;
    let kinds = drcbf_lab::front::controllers(&compare, &scn)
        .map_err(|e| value_error(drcbf_lab::one_line(&e)))?;
    if let Some(p) = &save {
        drcbf_core::fsio::check_distinct(&[("save", p.as_path())]).py()?;
        // `save=` naming the scenario file or its model would replace the input.
        for (name, input) in drcbf_lab::front::input_files(file.as_deref(), &scn) {
            let name = if name == "--config" { "scenario" } else { name };
            drcbf_core::fsio::check_distinct(&[(name, input.as_path()), ("save", p.as_path())])
                .py()?;
        }
        drcbf_core::fsio::probe_output(p).py()?;
    }
    let stop = Arc::new(AtomicBool::new(false));
    let worker_stop = stop.clone();
    let result = interruptible(
        py,
        &stop,
        move || -> anyhow::Result<(String, Vec<Trace>)> {
            let shared = drcbf_sim::episode::load_model(&scn)?;
            let mut recorder = save
                .clone()
                .map(|p| drcbf_lab::recording::open(&scn, &shared, RecordSink::Save(p)))
                .transpose()?;
            if let Some(r) = recorder.as_mut() {
                let labels: Vec<String> = kinds.iter().map(|(_, l)| l.clone()).collect();
                r.start(&labels, None)?;
            }
            let mut traces = Traces {
                keep: steps,
                traces: Vec::new(),
                stop: worker_stop,
            };
            let (summaries, failure) = {
                let mut both = Both(
                    recorder.as_mut().map(|r| r as &mut dyn Observer),
                    &mut traces,
                );
                drcbf_lab::front::run_episodes(&scn, &kinds, &shared, &mut both)
            };
            let summary = drcbf_lab::front::summary_json(&scn, &summaries, failure.as_ref());
            if let Some(r) = recorder {
                if failure.is_some() {
                    r.abandon();
                } else {
                    r.finish()?;
                }
            }
            if let Some(e) = failure {
                let e = anyhow::Error::new(e);
                if e.chain().any(|c| {
                    matches!(
                        c.downcast_ref::<drcbf_sim::episode::EpisodeError>(),
                        Some(drcbf_sim::episode::EpisodeError::Interrupted)
                    )
                }) {
                    return Err(e);
                }
                // Incomplete, but the finished episodes are results: the summary says so.
                let mut traces = traces.traces;
                traces.truncate(summaries.len());
                return Ok((serde_json::to_string(&summary)?, traces));
            }
            Ok((serde_json::to_string(&summary)?, traces.traces))
        },
    )?;
    let (summary, traces) = result.map_err(to_py)?;
    let out = PyList::empty(py);
    for t in traces {
        let label = t.label.clone();
        out.append((label, t.into_dict(py)?))?;
    }
    Ok((summary, out))
}

/// The recorder (if any) and the traces, in turn.
struct Both<'a>(Option<&'a mut dyn Observer>, &'a mut Traces);

impl Observer for Both<'_> {
    fn on_start(&mut self, c: &str, p: &drcbf_sim::Plant) {
        if let Some(o) = self.0.as_mut() {
            o.on_start(c, p);
        }
        self.1.on_start(c, p);
    }
    fn on_step(&mut self, v: &StepView<'_>) {
        if let Some(o) = self.0.as_mut() {
            o.on_step(v);
        }
        self.1.on_step(v);
    }
    fn on_end(&mut self, c: &str, s: &drcbf_sim::episode::EpisodeSummary) {
        if let Some(o) = self.0.as_mut() {
            o.on_end(c, s);
        }
        self.1.on_end(c, s);
    }
    fn interrupted(&self) -> bool {
        self.1.interrupted()
    }
}

/// Runs (or resumes) a batch: the runner's outcome as JSON, the results file and
/// the report folder (None when not written).
#[pyfunction]
#[pyo3(signature = (spec, jobs, shard, out, report))]
pub(crate) fn batch<'py>(
    py: Python<'py>,
    spec: &Bound<'py, PyAny>,
    jobs: Option<usize>,
    shard: Option<(usize, usize)>,
    out: Option<PathBuf>,
    report: bool,
) -> PyResult<(String, PathBuf, Option<PathBuf>)> {
    let (spec, source) = if spec.is_instance_of::<PyDict>() {
        let text = toml_text(py, spec, "batch")?;
        (BatchSpec::from_toml_str(&text, "<dict>").py()?, None)
    } else {
        let p = PathBuf::from(path_or_name(spec)?);
        (BatchSpec::from_file(&p).py()?, Some(p))
    };
    if let Some((k, n)) = shard {
        core_batch::parse_shard(&format!("{k}/{n}")).py()?;
    }
    let out = match (out, shard) {
        (Some(o), _) => o,
        (None, Some((k, n))) => {
            PathBuf::from(format!("results/{}/episodes.{k}-of-{n}.jsonl", spec.name))
        }
        (None, None) => PathBuf::from(format!("results/{}/episodes.jsonl", spec.name)),
    };
    if let Some(src) = &source {
        drcbf_core::fsio::check_distinct(&[("the batch file", src.as_path()), ("out", &out)])
            .py()?;
    }
    let jobs = match jobs {
        Some(0) => return Err(value_error("jobs must be ≥ 1")),
        Some(j) => j,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let stop = Arc::new(AtomicBool::new(false));
    let opts = drcbf_lab::runner::RunOptions {
        jobs,
        shard,
        out: out.clone(),
        cancel: Some(stop.clone()),
    };
    let write_report = report && shard.is_none();
    let done = interruptible(
        py,
        &stop,
        move || -> anyhow::Result<(String, Option<PathBuf>)> {
            let o = drcbf_lab::runner::run_batch_with(&spec, &opts, &Notes)?;
            let summary = serde_json::json!({
                "name": spec.name,
                "ran": o.ran,
                "failed": o.failed,
                "skipped": o.skipped,
                "stale": o.stale,
                "foreign": o.foreign,
                "torn_tail": o.torn_tail,
                "unreadable": o.unreadable,
                "cancelled": o.cancelled,
            });
            let dir = if write_report && !o.cancelled {
                let dir = opts
                    .out
                    .parent()
                    .map(|p| p.join("report"))
                    .unwrap_or_else(|| PathBuf::from("report"));
                let hash = spec.batch_hash();
                let keys = spec.jobs().iter().map(|j| j.key()).collect();
                drcbf_lab::report::write_report(
                    &opts.out,
                    &dir,
                    drcbf_lab::report::Definitions::Grid {
                        batch: &hash,
                        keys: &keys,
                    },
                )?;
                Some(dir)
            } else {
                None
            };
            Ok((summary.to_string(), dir))
        },
    )?;
    let (summary, dir) = done.map_err(to_py)?;
    Ok((summary, out, dir))
}

/// A batch's plan notes (a cell skipped, and why) on standard error, as the
/// command line shows them; no progress bar.
struct Notes;
impl Progress for Notes {
    fn note(&self, text: &str) {
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), "note: {text}");
    }
}

/// The records of a results file as columns: `{name: [values]}` as JSON, nested
/// fields flattened with dots (`metrics.min_clearance_m`), the trajectory and
/// scene left out.
#[pyfunction]
pub(crate) fn results_columns(py: Python<'_>, path: PathBuf) -> PyResult<String> {
    // A missing file is an error (as `drcbf report` says), not an empty table.
    if let Err(e) = std::fs::File::open(&path) {
        return Err(to_py(
            anyhow::Error::new(e).context(path.display().to_string()),
        ));
    }
    let text = py
        .detach(|| -> anyhow::Result<String> {
            let records = core_batch::read_records(&path)?;
            let mut cols: std::collections::BTreeMap<String, Vec<serde_json::Value>> =
                std::collections::BTreeMap::new();
            for (i, r) in records.iter().enumerate() {
                let mut v = serde_json::to_value(r)?;
                if let Some(o) = v.as_object_mut() {
                    o.remove("trajectory");
                    o.remove("scene");
                }
                let mut flat = Vec::new();
                flatten("", &v, &mut flat);
                for (k, val) in flat {
                    let col = cols.entry(k).or_default();
                    col.resize(i, serde_json::Value::Null);
                    col.push(val);
                }
            }
            for col in cols.values_mut() {
                col.resize(records.len(), serde_json::Value::Null);
            }
            Ok(serde_json::to_string(&cols)?)
        })
        .map_err(to_py)?;
    Ok(text)
}

fn flatten(prefix: &str, v: &serde_json::Value, out: &mut Vec<(String, serde_json::Value)>) {
    match v {
        serde_json::Value::Object(o) => {
            for (k, x) in o {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&key, x, out);
            }
        }
        other => out.push((prefix.to_owned(), other.clone())),
    }
}
