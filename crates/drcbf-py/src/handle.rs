//! The Python `SafetyFilter`'s data — the core filter, a callback's pending
//! exception, the last step's output, what it was built from ([`Recipe`]) and
//! `step_batch`'s worker copies ([`Workers`]) — and the parts of a step the
//! methods (`filter.rs`), `step_batch` (`batch.rs`) and pickling share.

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use drcbf_core::filter::{FilterKind, FilterOutput, Objective, SafetyFilter as Core};
use drcbf_core::scenario::Scenario;
use drcbf_sim::SharedModel;

use crate::arrays::{check_finite, matrix, vector, vector_of};
use crate::callbacks::Pending;
use crate::errors::{no_panic, value_error, PyResultExt};

/// The names of the filter kinds.
#[pyfunction]
pub(crate) fn filter_kinds() -> Vec<&'static str> {
    FilterKind::NAMES
        .split(", ")
        .map(|s| s.split(' ').next().unwrap_or(s))
        .collect()
}

pub(crate) fn kind_of(name: &str) -> PyResult<FilterKind> {
    FilterKind::parse(name).ok_or_else(|| {
        value_error(format!(
            "unknown filter kind `{name}` (one of {})",
            FilterKind::NAMES
        ))
    })
}

/// A safety filter: each `step` maps the state (and a nominal input) to the input
/// closest to the nominal that keeps every obstacle's risk condition.
#[pyclass(module = "drcbf")]
pub(crate) struct SafetyFilter {
    pub(crate) inner: Core,
    pub(crate) pending: Pending,
    pub(crate) out: FilterOutput,
    /// What it was built from (pickling, `step_batch`'s worker copies).
    pub(crate) recipe: Recipe,
    /// `step_batch`'s worker copies and thread pool, built on first use.
    pub(crate) workers: Workers,
}

impl SafetyFilter {
    /// The filter of a resolved scenario (`from_scenario`, unpickling).
    pub(crate) fn of_scenario(py: Python<'_>, scn: Scenario, kind: FilterKind) -> PyResult<Self> {
        let (inner, shared) = no_panic(|| {
            py.detach(|| -> anyhow::Result<(Core, SharedModel)> {
                let shared = drcbf_sim::episode::load_model(&scn)?;
                let f = drcbf_sim::episode::build_filter(&scn, kind, &shared, scn.seed)?;
                Ok((f, shared))
            })
            .py()
        })?;
        Ok(SafetyFilter {
            inner,
            pending: Pending::default(),
            out: FilterOutput::default(),
            recipe: Recipe::Scenario {
                scn: Box::new(scn),
                kind,
                shared,
            },
            workers: Workers::default(),
        })
    }

    /// One filter step into `self.out`; returns the state it was given.
    pub(crate) fn run_step(
        &mut self,
        x: &Bound<'_, PyAny>,
        u_nom: Option<&Bound<'_, PyAny>>,
        samples: Option<&Bound<'_, PyAny>>,
        t: f64,
    ) -> PyResult<Vec<f64>> {
        let n = self.inner.model().state_dim();
        let m = self.inner.model().input_dim();
        let x = vector_of(x, "x", n)?;
        let u_nom = u_nom.map(|u| vector_of(u, "u_nom", m)).transpose()?;
        check_finite(&[t], "t")?;
        if u_nom.is_some() && matches!(self.inner.config().objective, Objective::Clf { .. }) {
            return Err(value_error(
                "this filter's objective is the scenario's CLF-QP, which makes its own nominal and would ignore u_nom: build it with objective=\"min-norm\" to filter your input",
            ));
        }
        let result = match samples {
            Some(s) => {
                let sets = self.samples_arg(s)?;
                let refs: Vec<&[f64]> = sets.iter().map(Vec::as_slice).collect();
                self.inner
                    .step_with_samples(t, &x, u_nom.as_deref(), &refs)
                    .map(|o| self.out = o)
            }
            None => self.inner.step_into(t, &x, u_nom.as_deref(), &mut self.out),
        };
        self.raise_pending()?;
        result.py()?;
        Ok(x)
    }

    pub(crate) fn raise_pending(&self) -> PyResult<()> {
        match self.pending.take() {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    /// The caller's samples: one 1-D set for a single obstacle, else a 2-D array
    /// (one row per obstacle) or a list of 1-D sets.
    pub(crate) fn samples_arg(&self, obj: &Bound<'_, PyAny>) -> PyResult<Vec<Vec<f64>>> {
        let j = self.inner.barriers().len();
        let is_2d = obj
            .getattr("ndim")
            .and_then(|d| d.extract::<usize>())
            .is_ok_and(|d| d == 2);
        if is_2d {
            let (v, r, c) = matrix(obj, "samples")?;
            if r != j {
                return Err(value_error(format!(
                    "samples has {r} rows, needs one per obstacle ({j})"
                )));
            }
            return Ok(v.chunks(c.max(1)).map(<[f64]>::to_vec).collect());
        }
        if let Ok(list) = obj.cast::<PyList>() {
            if list.len() == j
                && list.iter().all(|e| {
                    !e.is_instance_of::<pyo3::types::PyFloat>()
                        && !e.is_instance_of::<pyo3::types::PyInt>()
                })
            {
                return list
                    .iter()
                    .enumerate()
                    .map(|(i, e)| vector(&e, &format!("samples[{i}]")))
                    .collect();
            }
        }
        if j != 1 {
            return Err(value_error(format!(
                "samples: give one set per obstacle ({j}) as a 2-D array or a list"
            )));
        }
        Ok(vec![vector(obj, "samples")?])
    }
}

/// What a filter was built from: enough to build it again (for pickling and for
/// the worker copies of `step_batch`).
pub(crate) enum Recipe {
    /// `SafetyFilter.from_scenario`: the resolved scenario, the kind, and the
    /// loaded model (shared by the worker copies).
    Scenario {
        scn: Box<Scenario>,
        kind: FilterKind,
        shared: SharedModel,
    },
    /// `SafetyFilter(dynamics, barriers, **kwargs)`.
    Custom {
        dynamics: Py<PyAny>,
        barriers: Py<PyList>,
        kwargs: Py<PyDict>,
    },
}

impl Recipe {
    /// A fresh core filter of this recipe (`None` for the caller's Python
    /// objects: those run under the GIL, on the filter itself).
    pub(crate) fn build_core(&self) -> Option<anyhow::Result<Core>> {
        match self {
            Recipe::Scenario { scn, kind, shared } => Some(
                drcbf_sim::episode::build_filter(scn, *kind, shared, scn.seed).map_err(Into::into),
            ),
            Recipe::Custom { .. } => None,
        }
    }
}

/// `step_batch`'s worker copies of the filter and their thread pool (built on
/// first use, kept on the filter).
#[derive(Default)]
pub(crate) struct Workers {
    pub(crate) filters: Vec<Core>,
    pub(crate) pool: Option<(usize, rayon::ThreadPool)>,
}
