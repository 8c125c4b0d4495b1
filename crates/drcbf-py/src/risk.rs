//! `risk`: a measure on the caller's samples (one set or a batch of sets), with
//! the sensitivities the filter uses.

use numpy::PyArray1;
use pyo3::prelude::*;

use drcbf_core::risk::{EvalPath, Measure, RiskEngine, RiskEstimate, RiskInput};
use drcbf_core::scenario::MeasureName;

use crate::arrays::{array1, array2, matrix, vector};
use crate::errors::{value_error, PyResultExt};

/// The measure of `name` with its parameters (the command line's `--measure`).
pub(crate) fn measure_of(
    name: &str,
    alpha: f64,
    lam: f64,
    epsilon: f64,
    delta: f64,
    support: Option<(f64, f64)>,
) -> PyResult<Measure> {
    let m = MeasureName::parse(name).ok_or_else(|| {
        value_error(format!(
            "unknown measure `{name}` (one of {})",
            MeasureName::ALL.map(|m| m.as_str()).join(", ")
        ))
    })?;
    let sup = support.map(|(lo, hi)| [lo, hi]);
    // What the measure does not read is checked too, as the CLI does.
    if let Some((p, v, range)) = m.unused_out_of_range(alpha, lam, epsilon, delta, sup) {
        let p = if p == "lambda" { "lam" } else { p };
        let (shown, verb) = match (p, sup) {
            ("support", Some([lo, hi])) => (format!("({lo}, {hi})"), "must be"),
            _ => (format!("{v:?}"), "must lie in"),
        };
        return Err(value_error(format!(
            "{p} = {shown} {verb} {range} (checked although `{}` does not use it)",
            m.as_str()
        )));
    }
    let measure = m
        .build(alpha, lam, epsilon, delta, sup)
        .map_err(value_error)?;
    // The parameters are checked by the risk layer: one evaluation on a sample
    // inside the support finds a bad α, ε, λ or support before any step.
    let w = [support.map_or(0.0, |(lo, hi)| 0.5 * (lo + hi))];
    // (Validation only: an order statistic needs more samples than this probe.)
    if w[0].is_finite() {
        drcbf_core::risk::validate(&measure, &RiskInput::new(&w).with_noise(&w)).py()?;
    }
    Ok(measure)
}

/// The names of the measures.
#[pyfunction]
pub(crate) fn measures() -> Vec<&'static str> {
    MeasureName::ALL.map(|m| m.as_str()).to_vec()
}

type RiskTuple<'py> = (
    Bound<'py, PyAny>,
    Bound<'py, PyAny>,
    Bound<'py, PyAny>,
    Bound<'py, PyAny>,
    Bound<'py, PyAny>,
);

/// `(value, weights, d_epsilon, var, nonunique)` of the measure on `samples` (the
/// noise `w_m`; the constraint values are `c_m = h + w_m`). A 2-D array is a batch:
/// one set per row, evaluated with the GIL released.
#[pyfunction]
#[pyo3(signature = (samples, measure, alpha, epsilon, support, lam, h, path, weights, delta))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn risk<'py>(
    py: Python<'py>,
    samples: &Bound<'py, PyAny>,
    measure: &str,
    alpha: f64,
    epsilon: f64,
    support: Option<(f64, f64)>,
    lam: f64,
    h: f64,
    path: &str,
    weights: Option<&Bound<'py, PyAny>>,
    delta: f64,
) -> PyResult<RiskTuple<'py>> {
    let m = measure_of(measure, alpha, lam, epsilon, delta, support)?;
    if !h.is_finite() {
        return Err(value_error(format!("h = {h} must be finite")));
    }
    let path: EvalPath = path.parse().map_err(value_error)?;
    let two_d = samples
        .getattr("ndim")
        .and_then(|d| d.extract::<usize>())
        .is_ok_and(|d| d == 2);
    let (w, rows, cols) = if two_d {
        matrix(samples, "samples")?
    } else {
        let v = vector(samples, "samples")?;
        let n = v.len();
        (v, 1, n)
    };
    if cols == 0 {
        return Err(value_error("samples: no samples (N = 0)"));
    }
    let p = weights.map(|o| vector(o, "weights")).transpose()?;
    if let Some(p) = &p {
        if p.len() != cols {
            return Err(value_error(format!(
                "weights has {} entries, samples {cols} per set",
                p.len()
            )));
        }
    }
    let ests: Vec<RiskEstimate> = crate::errors::no_panic(|| {
        py.detach(|| {
            let mut engine = RiskEngine::new();
            let mut c = vec![0.0; cols];
            w.chunks(cols)
                .map(|set| {
                    c.iter_mut().zip(set).for_each(|(ci, wi)| *ci = h + wi);
                    let mut input = RiskInput::new(&c).with_noise(set);
                    if let Some(p) = &p {
                        input = input.with_weights(p);
                    }
                    engine.estimate(&m, &input, path)
                })
                .collect::<Result<Vec<_>, _>>()
        })
        .py()
    })?;
    if !two_d {
        let e = &ests[0];
        return Ok((
            e.value.into_pyobject(py)?.into_any(),
            array1(py, e.pi.clone()).into_any(),
            e.d_radius.into_pyobject(py)?.into_any(),
            e.var.unwrap_or(f64::NAN).into_pyobject(py)?.into_any(),
            pyo3::types::PyBool::new(py, e.nonunique)
                .to_owned()
                .into_any(),
        ));
    }
    let value: Vec<f64> = ests.iter().map(|e| e.value).collect();
    let d_eps: Vec<f64> = ests.iter().map(|e| e.d_radius).collect();
    let var: Vec<f64> = ests.iter().map(|e| e.var.unwrap_or(f64::NAN)).collect();
    let nonunique: Vec<bool> = ests.iter().map(|e| e.nonunique).collect();
    let pi: Vec<f64> = ests.iter().flat_map(|e| e.pi.iter().copied()).collect();
    Ok((
        array1(py, value).into_any(),
        array2(py, pi, rows, cols)?.into_any(),
        array1(py, d_eps).into_any(),
        array1(py, var).into_any(),
        PyArray1::from_vec(py, nonunique).into_any(),
    ))
}
