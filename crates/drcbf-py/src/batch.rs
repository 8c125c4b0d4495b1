//! `SafetyFilter.step_batch`: B states in one call, equal bit for bit to the loop
//! `[f.step(X[i], U[i]) for i in range(B)]` — inputs, diagnostics, and the
//! filter's state afterwards (its sampler's position, `last_info`, the relaxed
//! and fallback counts).
//!
//! How: the B rows' samples are drawn first, in row order, from the filter's own
//! sampler (what the loop's steps would draw, per step or per episode); then the
//! rows are solved in parallel (rayon, GIL released) on worker copies of the
//! filter built from its recipe, each worker a contiguous run of rows. A row's
//! answer depends only on its state, nominal and samples — unless its QP went to
//! Clarabel, whose reused solver keeps the scaling of the first problem it saw
//! (history), or the step failed: from the first such row on, the batch is
//! finished on the filter itself, sequentially, from the sampler state the loop
//! would have had there. So the answers never depend on the thread count.
//! Filters over Python callbacks need the GIL for every callback and run the
//! whole batch sequentially on the filter.
//!
//! Extension point: what a row yields besides its [`FilterOutput`] goes in
//! [`RowResult`], asked for by [`RowWants`] and computed in [`row_result`] (the
//! one place both the workers and the sequential path call, right after the
//! row's step on the filter that took it); `BatchInfo` then stacks it.

use numpy::{PyArray1, PyArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use drcbf_core::filter::{
    FilterOutput, FilterSensitivity, FilterStatus, Objective, QpSolver, SafetyFilter as Core,
    SamplerState,
};

use crate::arrays::{array1, array2, matrix, vector_of};
use crate::errors::{no_panic, value_error, PyResultExt};
use crate::handle::SafetyFilter;
use crate::step_info::StepInfo;

/// The most sample values one batch may hold (1 GiB of floats), and the most rows.
const MAX_SAMPLE_VALUES: usize = 1 << 27;
const MAX_ROWS: usize = 10_000_000;
/// The most worker threads a batch may ask for.
const MAX_THREADS: usize = 256;

/// What a batch asks of each row besides its step.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct RowWants {
    /// The sensitivities ∂u*/∂x, ∂u*/∂u_nom, ∂u*/∂θ (`jacobians=True`).
    pub(crate) jacobians: bool,
    /// With them, ∂u*/∂θ too (`theta=True`).
    pub(crate) theta: bool,
}

/// One row's answer: the step's output and the extras [`RowWants`] asked for.
#[derive(Debug, Clone, Default)]
pub(crate) struct RowResult {
    pub(crate) out: FilterOutput,
    pub(crate) sens: Option<Box<FilterSensitivity>>,
}

/// One row's inputs.
struct Row<'a> {
    x: &'a [f64],
    u: Option<&'a [f64]>,
    t: f64,
    /// The row's samples per obstacle (the filter's own draws or the caller's).
    samples: Vec<&'a [f64]>,
}

/// The row's step on `f` with its samples, then its extras ([`row_result`]).
fn solve_row(f: &mut Core, row: &Row<'_>, wants: RowWants) -> anyhow::Result<RowResult> {
    let out = f.step_with_samples(row.t, row.x, row.u, &row.samples)?;
    row_result(f, row, wants, out)
}

/// A row's result from its step's output on `f` (the filter that just stepped,
/// its workspace still holding the step): where the extras of `wants` are
/// computed, for the workers and the sequential path alike.
fn row_result(
    f: &mut Core,
    _row: &Row<'_>,
    wants: RowWants,
    out: FilterOutput,
) -> anyhow::Result<RowResult> {
    let sens = if wants.jacobians {
        let mut s = Box::new(FilterSensitivity {
            skip_theta: !wants.theta,
            ..FilterSensitivity::default()
        });
        f.sensitivity_into(&mut s)?;
        Some(s)
    } else {
        None
    };
    Ok(RowResult { out, sens })
}

/// Whether a worker's answer is the loop's: no Clarabel solve (its reused solver
/// carries history) and no failure.
fn history_free(f: &Core, handed_before: u64, r: &RowResult) -> bool {
    f.qp_handed_over() == handed_before && r.out.diagnostics.qp_solver != Some(QpSolver::Clarabel)
}

/// A test seam of debug builds: `DRCBF_TEST_BATCH_REDO_FROM=k` treats the
/// workers' rows from `k` on as not history-free, so that the tests reach the
/// sequential finish from a chosen row (release builds: never).
fn forced_redo_from() -> Option<usize> {
    if cfg!(debug_assertions) {
        std::env::var("DRCBF_TEST_BATCH_REDO_FROM")
            .ok()
            .and_then(|v| v.parse().ok())
    } else {
        None
    }
}

/// The batch's arguments as arrays.
struct Inputs {
    b: usize,
    n: usize,
    m: usize,
    x: Vec<f64>,
    u: Option<Vec<f64>>,
    t: Vec<f64>,
    /// The caller's samples: per row, per obstacle.
    given: Option<Vec<Vec<Vec<f64>>>>,
}

fn inputs(
    f: &SafetyFilter,
    x: &Bound<'_, PyAny>,
    u_nom: Option<&Bound<'_, PyAny>>,
    samples: Option<&Bound<'_, PyAny>>,
    t: &Bound<'_, PyAny>,
) -> PyResult<Inputs> {
    let n = f.inner.model().state_dim();
    let m = f.inner.model().input_dim();
    let per_row: usize = (0..f.inner.barriers().len())
        .map(|j| f.inner.samples(j).len())
        .sum();
    // The batch's size from the array's shape, before anything is copied.
    if let Ok(shape) = x.getattr("shape").and_then(|s| s.extract::<Vec<usize>>()) {
        if let Some(&rows) = shape.first() {
            check_size(rows, per_row)?;
        }
    }
    let (xv, b, c) = matrix(x, "X")?;
    if c != n {
        return Err(value_error(format!(
            "X has {c} columns, needs the state dimension {n} (shape (B, {n}))"
        )));
    }
    check_size(b, per_row)?;
    let clf = matches!(f.inner.config().objective, Objective::Clf { .. });
    let u = match u_nom {
        Some(_) if clf => return Err(value_error(
            "this filter's objective is the scenario's CLF-QP, which makes its own nominal and would ignore U_nom: build it with objective=\"min-norm\" to filter your inputs",
        )),
        Some(u) => {
            let (uv, r, c) = matrix(u, "U_nom")?;
            if r != b || c != m {
                return Err(value_error(format!(
                    "U_nom has shape ({r}, {c}), needs ({b}, {m}): one nominal input per row of X"
                )));
            }
            Some(uv)
        }
        None if clf => None,
        None => {
            return Err(value_error(format!(
                "U_nom is required for the min-norm objective: an array of shape ({b}, {m})"
            )))
        }
    };
    let tv = if let Ok(s) = t.extract::<f64>() {
        vec![s; b]
    } else {
        vector_of(t, "t", b)?
    };
    if let Some(i) = tv.iter().position(|v| !v.is_finite()) {
        return Err(value_error(format!("t[{i}] = {} is not finite", tv[i])));
    }
    let given = samples.map(|s| given_samples(f, s, b)).transpose()?;
    Ok(Inputs {
        b,
        n,
        m,
        x: xv,
        u,
        t: tv,
        given,
    })
}

/// Refuses a batch of `b` rows of `per_row` sample values each that would not
/// fit the bounds.
fn check_size(b: usize, per_row: usize) -> PyResult<()> {
    if b > MAX_ROWS {
        return Err(value_error(format!(
            "X has {b} rows: at most {MAX_ROWS} per step_batch (split the batch)"
        )));
    }
    if b.checked_mul(per_row).is_none_or(|v| v > MAX_SAMPLE_VALUES) {
        return Err(value_error(format!(
            "a batch of {b} rows needs {b} × {per_row} sample values, more than {MAX_SAMPLE_VALUES}: split it into batches of at most {} rows",
            MAX_SAMPLE_VALUES / per_row.max(1)
        )));
    }
    Ok(())
}

/// The caller's samples: a `(B, J, N·noise_dim)` array, or a sequence of B
/// per-row arguments of the forms `step` takes.
fn given_samples(f: &SafetyFilter, s: &Bound<'_, PyAny>, b: usize) -> PyResult<Vec<Vec<Vec<f64>>>> {
    let is_3d = s
        .getattr("ndim")
        .and_then(|d| d.extract::<usize>())
        .is_ok_and(|d| d == 3);
    let len = s.len().map_err(|_| {
        value_error("samples: a (B, J, N·noise_dim) array or a list of B per-row sample sets")
    })?;
    if len != b {
        return Err(value_error(format!(
            "samples has {len} rows, X has {b}: one set per row"
        )));
    }
    let mut rows = Vec::with_capacity(b);
    for i in 0..b {
        let item = s.get_item(i)?;
        let sets = f.samples_arg(&item).map_err(|e| row_error(s.py(), i, e))?;
        if is_3d && sets.len() != f.inner.barriers().len() {
            return Err(value_error(format!(
                "samples[{i}]: one set per obstacle ({})",
                f.inner.barriers().len()
            )));
        }
        rows.push(sets);
    }
    Ok(rows)
}

/// `e` as the error of row `i`: a ValueError names the row in its message,
/// another exception keeps its type and gets a note.
fn row_error(py: Python<'_>, i: usize, e: PyErr) -> PyErr {
    if e.is_instance_of::<PyValueError>(py) {
        let new = PyValueError::new_err(format!("row {i}: {}", e.value(py)));
        new.set_cause(py, Some(e));
        return new;
    }
    let _ = e
        .value(py)
        .call_method1("add_note", (format!("in step_batch, row {i}"),));
    e
}

/// `step_batch`: `(U, BatchInfo)`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn step_batch<'py>(
    f: &mut SafetyFilter,
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    u_nom: Option<&Bound<'py, PyAny>>,
    samples: Option<&Bound<'py, PyAny>>,
    t: &Bound<'py, PyAny>,
    threads: Option<usize>,
    wants: RowWants,
) -> PyResult<(Bound<'py, PyAny>, BatchInfo)> {
    if let Some(k) = threads {
        if k == 0 || k > MAX_THREADS {
            return Err(value_error(format!(
                "threads = {k}: give 1 to {MAX_THREADS} (or None: rayon's default)"
            )));
        }
    }
    let inp = inputs(f, x, u_nom, samples, t)?;
    let results = no_panic(|| run(f, py, &inp, threads, wants))?;
    let b = inp.b;
    let m = inp.m;
    let mut u = Vec::with_capacity(b * m);
    for r in &results {
        u.extend_from_slice(&r.out.u);
    }
    let u = array2(py, u, b, m)?.into_any();
    Ok((
        u,
        BatchInfo {
            rows: results,
            m,
            n: inp.n,
            p: f.inner.parameter_names().len(),
            obstacles: f
                .inner
                .barriers()
                .iter()
                .map(|bar| bar.name().to_owned())
                .collect(),
        },
    ))
}

/// The batch's rows, solved: in parallel where the answers are history-free,
/// else (and from the first row that is not) on the filter itself.
fn run(
    f: &mut SafetyFilter,
    py: Python<'_>,
    inp: &Inputs,
    threads: Option<usize>,
    wants: RowWants,
) -> PyResult<Vec<RowResult>> {
    let b = inp.b;
    let (n, m) = (inp.n, inp.m);
    let state0 = f.inner.sampler_state();
    // The filter's own draws, in row order (flat per row, obstacle after obstacle).
    let mut rngs = Vec::new();
    let mut drawn: Vec<f64> = Vec::new();
    let lens: Vec<usize> = state0.samples.iter().map(Vec::len).collect();
    let per_row: usize = lens.iter().sum();
    let parallel = f.recipe.build_core().is_some()
        && !(f.inner.config().qp_solver == QpSolver::Clarabel && f.inner.config().reuse_solver)
        && b > 1;
    if inp.given.is_none() && parallel {
        rngs.reserve(b);
        drawn.reserve(b * per_row);
        for _ in 0..b {
            rngs.push(f.inner.sampler_rng_state());
            for s in f.inner.draw_step_samples() {
                drawn.extend_from_slice(s);
            }
        }
    }
    let row = |i: usize| {
        let samples = match &inp.given {
            Some(g) => g[i].iter().map(Vec::as_slice).collect(),
            // Not drawn ahead: the sequential path's own steps draw them.
            None if drawn.len() < (i + 1) * per_row => Vec::new(),
            None => {
                let mut off = i * per_row;
                lens.iter()
                    .map(|&l| {
                        let s = &drawn[off..off + l];
                        off += l;
                        s
                    })
                    .collect()
            }
        };
        Row {
            x: &inp.x[i * n..(i + 1) * n],
            u: inp.u.as_ref().map(|u| &u[i * m..(i + 1) * m]),
            t: inp.t[i],
            samples,
        }
    };
    let mut results: Vec<Option<RowResult>> = vec![None; b];
    let mut last_samples = None;
    if parallel {
        let threads = threads
            .unwrap_or_else(rayon::current_num_threads)
            .clamp(1, MAX_THREADS)
            .min(b);
        last_samples = solve_parallel(f, py, threads, &row, &mut results, wants)?;
    }
    let first_missing = results.iter().position(Option::is_none).unwrap_or(b);
    let (relaxed, fallback) =
        results[..first_missing]
            .iter()
            .flatten()
            .fold((0, 0), |(r, fb), res| match res.out.diagnostics.status {
                Some(FilterStatus::Relaxed { .. }) => (r + 1, fb),
                Some(FilterStatus::Fallback { .. }) => (r, fb + 1),
                _ => (r, fb),
            });
    f.inner.add_counts(relaxed, fallback);
    if first_missing == b {
        // Every row from the workers: the filter's samples and last output as
        // after the loop's last step.
        if let Some(g) = &inp.given {
            // The caller's samples of the last row, clamped as the filter would:
            // the worker that solved it holds them.
            let s = SamplerState {
                rng: state0.rng,
                samples: last_samples.unwrap_or_else(|| g[b - 1].clone()),
                drawn: true,
            };
            f.inner.set_sampler_state(&s).py()?;
        }
        if let Some(Some(r)) = results.last() {
            f.out = r.out.clone();
        }
        return Ok(results.into_iter().flatten().collect());
    }
    // From `first_missing` on, sequentially on the filter, from the sampler state
    // the loop would have had before that row.
    let k = first_missing;
    if let Some(Some(r)) = k.checked_sub(1).map(|i| &results[i]) {
        f.out = r.out.clone();
    }
    if parallel && k > 0 {
        let before = if inp.given.is_none() {
            SamplerState {
                rng: rngs[k],
                samples: split(&drawn[(k - 1) * per_row..k * per_row], &lens),
                drawn: true,
            }
        } else {
            state0.clone()
        };
        f.inner.set_sampler_state(&before).py()?;
    } else if parallel {
        f.inner.set_sampler_state(&state0).py()?;
    }
    for (i, slot) in results.iter_mut().enumerate().skip(k) {
        let r = row(i);
        let got = match &inp.given {
            Some(_) => solve_row(&mut f.inner, &r, wants),
            None => match f.inner.step_into(r.t, r.x, r.u, &mut f.out) {
                Ok(()) => row_result(&mut f.inner, &r, wants, f.out.clone()),
                Err(e) => Err(e.into()),
            },
        };
        if let Some(e) = f.pending.take() {
            return Err(row_error(py, i, e));
        }
        let got = got.py().map_err(|e| row_error(py, i, e))?;
        if inp.given.is_some() {
            f.out = got.out.clone();
        }
        *slot = Some(got);
        if i % 256 == 255 {
            py.check_signals()?;
        }
    }
    Ok(results.into_iter().flatten().collect())
}

fn split(flat: &[f64], lens: &[usize]) -> Vec<Vec<f64>> {
    let mut off = 0;
    lens.iter()
        .map(|&l| {
            let v = flat[off..off + l].to_vec();
            off += l;
            v
        })
        .collect()
}

/// The rows on `threads` worker copies, each a contiguous run of rows; a slot
/// stays `None` from a worker's first row that is not history-free on. Returns
/// the last row's samples as the filter holds them after its step (clamped
/// into a declared support), when that row was solved.
fn solve_parallel<'a>(
    f: &mut SafetyFilter,
    py: Python<'_>,
    threads: usize,
    row: &(dyn Fn(usize) -> Row<'a> + Sync),
    results: &mut [Option<RowResult>],
    wants: RowWants,
) -> PyResult<Option<Vec<Vec<f64>>>> {
    use rayon::prelude::*;
    let b = results.len();
    let recipe = &f.recipe;
    let workers = &mut f.workers;
    // The workers answer with the filter's current θ (`set_parameters`).
    let theta = f.inner.parameters();
    py.detach(|| -> anyhow::Result<()> {
        while workers.filters.len() < threads {
            match recipe.build_core() {
                Some(core) => workers.filters.push(core?),
                None => anyhow::bail!("this filter has no recipe for worker copies"),
            }
        }
        for w in workers.filters.iter_mut() {
            if w.parameters() != theta {
                w.set_parameters(&theta)?;
            }
        }
        if workers.pool.as_ref().is_none_or(|(k, _)| *k != threads) {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()?;
            workers.pool = Some((threads, pool));
        }
        Ok(())
    })
    .py()?;
    let Some((_, pool)) = workers.pool.as_ref() else {
        return Ok(None);
    };
    let chunk = b.div_ceil(threads);
    let filters = &mut workers.filters[..threads];
    let mut broken = vec![false; threads];
    py.detach(|| {
        pool.install(|| {
            filters
                .par_iter_mut()
                .zip(results.par_chunks_mut(chunk))
                .zip(broken.par_iter_mut())
                .enumerate()
                .for_each(|(w, ((filt, slots), broken))| {
                    for (k, slot) in slots.iter_mut().enumerate() {
                        let r = row(w * chunk + k);
                        let before = filt.qp_handed_over();
                        let got = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                            solve_row(filt, &r, wants)
                        }));
                        let forced = forced_redo_from().is_some_and(|from| w * chunk + k >= from);
                        match got {
                            Ok(Ok(res)) if !forced && history_free(filt, before, &res) => {
                                *slot = Some(res)
                            }
                            Ok(_) => break,
                            Err(_) => {
                                *broken = true;
                                break;
                            }
                        }
                    }
                })
        })
    });
    let last = results
        .last()
        .is_some_and(Option::is_some)
        .then(|| workers.filters[(b - 1) / chunk].sampler_state().samples);
    // A worker that panicked may hold a half-written state: build it again.
    for (i, &bad) in broken.iter().enumerate().rev() {
        if bad {
            workers.filters.remove(i);
        }
    }
    Ok(last)
}

/// What `step_batch` reports: per-row arrays with a leading batch axis
/// (per-obstacle arrays `(B, J)` in the order of `obstacles`); `info[i]` is row
/// i's `StepInfo`.
#[pyclass(module = "drcbf", frozen)]
pub(crate) struct BatchInfo {
    /// Each row's result (its step's output, and the extras asked for).
    rows: Vec<RowResult>,
    m: usize,
    n: usize,
    /// Parameters θ (the columns of `du_dtheta`).
    p: usize,
    obstacles: Vec<String>,
}

fn status_of(o: &FilterOutput) -> &'static str {
    match o.diagnostics.status {
        Some(FilterStatus::Optimal) => "optimal",
        Some(FilterStatus::Relaxed { .. }) => "relaxed",
        Some(FilterStatus::Fallback { .. }) => "fallback",
        Some(FilterStatus::Unfiltered) | None => "unfiltered",
    }
}

impl BatchInfo {
    fn outs(&self) -> impl Iterator<Item = &FilterOutput> {
        self.rows.iter().map(|r| &r.out)
    }

    fn per_obstacle<'py>(
        &self,
        py: Python<'py>,
        f: impl Fn(&drcbf_core::filter::ObstacleDiagnostics) -> f64,
    ) -> PyResult<Bound<'py, PyAny>> {
        let j = self.obstacles.len();
        let v: Vec<f64> = self
            .outs()
            .flat_map(|o| o.diagnostics.obstacles.iter().map(&f))
            .collect();
        Ok(array2(py, v, self.rows.len(), j)?.into_any())
    }

    /// One of the stacked Jacobians (0: x, 1: u_nom, 2: θ); None unless asked.
    fn jacobian<'py>(&self, py: Python<'py>, which: usize) -> PyResult<Option<Bound<'py, PyAny>>> {
        let rows: Option<Vec<&FilterSensitivity>> =
            self.rows.iter().map(|r| r.sens.as_deref()).collect();
        let cols = [self.n, self.m, self.p][which.min(2)];
        match rows {
            Some(rows) if which == 2 && rows.iter().any(|s| s.skip_theta) => Ok(None),
            Some(rows) if !self.rows.is_empty() => Ok(Some(crate::sensitivity::stacked(
                py,
                &rows,
                which,
                (self.m, cols),
            )?)),
            _ => Ok(None),
        }
    }

    fn per_row<'py>(&self, py: Python<'py>, f: impl Fn(&FilterOutput) -> f64) -> Bound<'py, PyAny> {
        array1(py, self.outs().map(f).collect()).into_any()
    }

    fn inputs<'py>(
        &self,
        py: Python<'py>,
        f: impl Fn(&FilterOutput) -> &[f64],
    ) -> PyResult<Bound<'py, PyAny>> {
        let v: Vec<f64> = self.outs().flat_map(|o| f(o).iter().copied()).collect();
        Ok(array2(py, v, self.rows.len(), self.m)?.into_any())
    }
}

#[pymethods]
impl BatchInfo {
    /// Rows in the batch.
    fn __len__(&self) -> usize {
        self.rows.len()
    }
    /// Row `i`'s `StepInfo` (negative indices count from the end).
    fn __getitem__(&self, i: isize) -> PyResult<StepInfo> {
        let b = self.rows.len() as isize;
        let k = if i < 0 { i + b } else { i };
        if k < 0 || k >= b {
            return Err(pyo3::exceptions::PyIndexError::new_err(format!(
                "row {i} of a batch of {b}"
            )));
        }
        let r = &self.rows[k as usize];
        Ok(StepInfo::of(r.out.clone(), r.sens.clone()))
    }
    /// Each row's status: `optimal`, `relaxed`, `fallback` or `unfiltered`.
    #[getter]
    fn status(&self) -> Vec<&'static str> {
        self.outs().map(status_of).collect()
    }
    /// Why each row fell back (empty otherwise).
    #[getter]
    fn reason(&self) -> Vec<String> {
        self.outs()
            .map(|o| match &o.diagnostics.status {
                Some(FilterStatus::Fallback { reason }) => reason.clone(),
                _ => String::new(),
            })
            .collect()
    }
    /// The filtered inputs `(B, m)`.
    #[getter]
    fn u<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.inputs(py, |o| &o.u)
    }
    /// The nominal inputs the filter used `(B, m)`.
    #[getter]
    fn u_nom<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.inputs(py, |o| &o.diagnostics.u_nom)
    }
    /// The risk `R(x)` per row and obstacle `(B, J)`.
    #[getter]
    fn risk<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.per_obstacle(py, |o| o.risk)
    }
    /// The noise-free barrier value `h(x, 0)` `(B, J)`.
    #[getter]
    fn h<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.per_obstacle(py, |o| o.h)
    }
    /// The value each QP row keeps ≤ 0 where it is not `risk` (NaN otherwise) `(B, J)`.
    #[getter]
    fn row_value<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.per_obstacle(py, |o| o.row_value.unwrap_or(f64::NAN))
    }
    /// The VaR η where defined (NaN otherwise) `(B, J)`.
    #[getter]
    fn var<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.per_obstacle(py, |o| o.var.unwrap_or(f64::NAN))
    }
    /// The barrier condition at the chosen input `(B, J)`.
    #[getter]
    fn condition<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.per_obstacle(py, |o| o.condition)
    }
    /// The slack each row used `(B, J)`.
    #[getter]
    fn slack<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.per_obstacle(py, |o| o.slack)
    }
    /// Whether each QP row was active `(B, J)`, bool.
    #[getter]
    fn active<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v: Vec<bool> = self
            .outs()
            .flat_map(|o| o.diagnostics.obstacles.iter().map(|d| d.active))
            .collect();
        Ok(PyArray1::from_vec(py, v)
            .reshape([self.rows.len(), self.obstacles.len()])?
            .into_any())
    }
    /// The largest slack of each relaxed row (0 otherwise) `(B,)`.
    #[getter]
    fn max_slack<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        self.per_row(py, |o| match o.diagnostics.status {
            Some(FilterStatus::Relaxed { max_slack }) => max_slack,
            _ => 0.0,
        })
    }
    /// The CLF relaxation δ per row `(B,)`.
    #[getter]
    fn delta<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        self.per_row(py, |o| o.diagnostics.delta)
    }
    /// QP iterations per row `(B,)`, int64.
    #[getter]
    fn qp_iterations<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        let v: Vec<i64> = self
            .outs()
            .map(|o| i64::from(o.diagnostics.qp_iterations))
            .collect();
        PyArray1::from_vec(py, v).into_any()
    }
    /// The obstacles' names (the columns of the per-obstacle arrays).
    /// `∂u*/∂x` per row, `(B, m, n)` (`jacobians=True`; else None).
    #[getter]
    fn du_dx<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.jacobian(py, 0)
    }
    /// `∂u*/∂u_nom` per row, `(B, m, m)`.
    #[getter]
    fn du_dunom<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.jacobian(py, 1)
    }
    /// `∂u*/∂θ` per row, `(B, m, p)`, θ in the order of `SafetyFilter.parameter_names`.
    #[getter]
    fn du_dtheta<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.jacobian(py, 2)
    }
    /// Each row's sensitivity flags (a list of dicts; None without `jacobians=True`).
    #[getter]
    fn sensitivity_flags<'py>(&self, py: Python<'py>) -> PyResult<Option<Vec<Bound<'py, PyDict>>>> {
        self.rows
            .iter()
            .map(|r| {
                r.sens
                    .as_deref()
                    .map(|s| crate::sensitivity::flags(py, s))
                    .transpose()
            })
            .collect::<PyResult<Option<Vec<_>>>>()
    }
    #[getter]
    fn obstacles(&self) -> Vec<String> {
        self.obstacles.clone()
    }

    /// Everything as a dict of arrays (and lists of strings).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("status", self.status())?;
        d.set_item("reason", self.reason())?;
        d.set_item("u", self.u(py)?)?;
        d.set_item("u_nom", self.u_nom(py)?)?;
        d.set_item("risk", self.risk(py)?)?;
        d.set_item("h", self.h(py)?)?;
        d.set_item("row_value", self.row_value(py)?)?;
        d.set_item("var", self.var(py)?)?;
        d.set_item("condition", self.condition(py)?)?;
        d.set_item("slack", self.slack(py)?)?;
        d.set_item("active", self.active(py)?)?;
        d.set_item("max_slack", self.max_slack(py))?;
        d.set_item("delta", self.delta(py))?;
        d.set_item("qp_iterations", self.qp_iterations(py))?;
        d.set_item("obstacles", PyList::new(py, &self.obstacles)?)?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        let count = |s: &str| self.outs().filter(|o| status_of(o) == s).count();
        format!(
            "BatchInfo(rows={}, optimal={}, relaxed={}, fallback={}, obstacles={:?})",
            self.rows.len(),
            count("optimal"),
            count("relaxed"),
            count("fallback"),
            self.obstacles
        )
    }
}
