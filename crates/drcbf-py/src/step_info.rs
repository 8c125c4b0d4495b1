//! `StepInfo`: what one filter step reports to Python (diagnostics, weights,
//! and the Jacobians of a `jacobians=True` step).

use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use drcbf_core::filter::{FilterOutput, FilterSensitivity, FilterStatus};

use crate::arrays::array1;
use crate::errors::value_error;

/// What one filter step reports; per-obstacle values are numpy arrays in the
/// order of `SafetyFilter.obstacles`.
#[pyclass(module = "drcbf", frozen)]
pub(crate) struct StepInfo {
    pub(crate) out: FilterOutput,
    pub(crate) weights: Option<Vec<Vec<f64>>>,
    pub(crate) sens: Option<Box<FilterSensitivity>>,
}

impl StepInfo {
    /// The report of a step's output (no weights).
    pub(crate) fn of(out: FilterOutput, sens: Option<Box<FilterSensitivity>>) -> Self {
        StepInfo {
            out,
            weights: None,
            sens,
        }
    }

    fn jacobian<'py>(&self, py: Python<'py>, which: usize) -> PyResult<Option<Bound<'py, PyAny>>> {
        match self.sens.as_deref() {
            Some(s) if which == 2 && s.skip_theta => Ok(None),
            Some(s) => {
                let [a, b, c] = crate::sensitivity::arrays(py, s)?;
                Ok(Some(match which {
                    0 => a,
                    1 => b,
                    _ => c,
                }))
            }
            None => Ok(None),
        }
    }

    fn per_obstacle<'py>(
        &self,
        py: Python<'py>,
        f: impl Fn(&drcbf_core::filter::ObstacleDiagnostics) -> f64,
    ) -> Bound<'py, PyArray1<f64>> {
        array1(py, self.out.diagnostics.obstacles.iter().map(f).collect())
    }
}

#[pymethods]
impl StepInfo {
    /// `optimal` (the hard QP), `relaxed` (slacks on the barrier rows),
    /// `fallback` (no QP answer: the nominal clamped) or `unfiltered`.
    #[getter]
    fn status(&self) -> &'static str {
        match self.out.diagnostics.status {
            Some(FilterStatus::Optimal) => "optimal",
            Some(FilterStatus::Relaxed { .. }) => "relaxed",
            Some(FilterStatus::Fallback { .. }) => "fallback",
            Some(FilterStatus::Unfiltered) | None => "unfiltered",
        }
    }
    /// Why the step fell back (empty otherwise).
    #[getter]
    fn reason(&self) -> String {
        match &self.out.diagnostics.status {
            Some(FilterStatus::Fallback { reason }) => reason.clone(),
            _ => String::new(),
        }
    }
    /// The filtered input.
    #[getter]
    fn u<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        array1(py, self.out.u.clone())
    }
    /// The nominal input the filter used.
    #[getter]
    fn u_nom<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        array1(py, self.out.diagnostics.u_nom.clone())
    }
    /// The risk `R(x)` per obstacle on the step's samples (≤ 0: the risk condition holds).
    #[getter]
    fn risk<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.per_obstacle(py, |o| o.risk)
    }
    /// The noise-free barrier value `h(x, 0)` per obstacle.
    #[getter]
    fn h<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.per_obstacle(py, |o| o.h)
    }
    /// The value the QP row keeps ≤ 0 where it is not `risk` (NaN otherwise).
    #[getter]
    fn row_value<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.per_obstacle(py, |o| o.row_value.unwrap_or(f64::NAN))
    }
    /// The VaR η of the risk program where defined (NaN otherwise).
    #[getter]
    fn var<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.per_obstacle(py, |o| o.var.unwrap_or(f64::NAN))
    }
    /// The barrier condition at the chosen input per obstacle (≤ 0 when kept).
    #[getter]
    fn condition<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.per_obstacle(py, |o| o.condition)
    }
    /// The slack each row used (0 unless `status` is `relaxed`).
    #[getter]
    fn slack<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.per_obstacle(py, |o| o.slack)
    }
    /// Whether each row was active (positive dual).
    #[getter]
    fn active(&self) -> Vec<bool> {
        self.out
            .diagnostics
            .obstacles
            .iter()
            .map(|o| o.active)
            .collect()
    }
    /// The risk weights π per obstacle (`step(..., weights=True)`; else None).
    #[getter]
    fn weights<'py>(&self, py: Python<'py>) -> Option<Vec<Bound<'py, PyArray1<f64>>>> {
        self.weights
            .as_ref()
            .map(|w| w.iter().map(|p| array1(py, p.clone())).collect())
    }
    /// The obstacles' names.
    #[getter]
    fn obstacles(&self) -> Vec<String> {
        self.out
            .diagnostics
            .obstacles
            .iter()
            .map(|o| o.name.clone())
            .collect()
    }
    /// `∂u*/∂x` `(m, n)` of a `step(..., jacobians=True)` (else None).
    #[getter]
    fn du_dx<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.jacobian(py, 0)
    }
    /// `∂u*/∂u_nom` `(m, m)` (zero for the CLF objective, which makes its own nominal).
    #[getter]
    fn du_dunom<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.jacobian(py, 1)
    }
    /// `∂u*/∂θ` `(m, p)`, θ in the order of `SafetyFilter.parameter_names`.
    #[getter]
    fn du_dtheta<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.jacobian(py, 2)
    }
    /// What is degenerate about the Jacobians and how each column was obtained
    /// (a dict; None without `jacobians=True`; docs/derivatives.md).
    #[getter]
    fn sensitivity_flags<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        self.sens
            .as_deref()
            .map(|s| crate::sensitivity::flags(py, s))
            .transpose()
    }
    /// The largest slack of a relaxed step (0 otherwise).
    #[getter]
    fn max_slack(&self) -> f64 {
        match self.out.diagnostics.status {
            Some(FilterStatus::Relaxed { max_slack }) => max_slack,
            _ => 0.0,
        }
    }
    /// The CLF relaxation δ (0 for the min-norm objective).
    #[getter]
    fn delta(&self) -> f64 {
        self.out.diagnostics.delta
    }
    /// QP iterations of the step.
    #[getter]
    fn qp_iterations(&self) -> u32 {
        self.out.diagnostics.qp_iterations
    }

    /// Everything as a dict (the `--steps` log's per-step fields).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let text =
            serde_json::to_string(&self.out.diagnostics).map_err(|e| value_error(e.to_string()))?;
        let d = py.import("json")?.call_method1("loads", (text,))?;
        if let Some(w) = &self.weights {
            d.set_item("weights", w.clone())?;
        }
        Ok(d)
    }

    fn __repr__(&self) -> String {
        let risk: Vec<String> = self
            .out
            .diagnostics
            .obstacles
            .iter()
            .map(|o| format!("{:.4}", o.risk))
            .collect();
        format!(
            "StepInfo(status={:?}, risk=[{}], max_slack={})",
            self.status(),
            risk.join(", "),
            self.max_slack()
        )
    }
}
