//! The derivatives of the filtered input as numpy arrays: `jacobians=True` on
//! `step` and `step_batch` (the core's `SafetyFilter::sensitivity_into` after the
//! row's step), and the filter's parameters θ by name.
//!
//! Per step: `du_dx` `(m, n)`, `du_dunom` `(m, m)`, `du_dtheta` `(m, p)` with θ in
//! the order of `SafetyFilter.parameter_names`; a batch stacks them `(B, …)`.
//! What each column is, and the degenerate cases the flags name:
//! `docs/derivatives.md`.

use numpy::ndarray::Array3;
use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use drcbf_core::filter::{ColumnSource, FilterSensitivity};

use crate::arrays::array2;
use crate::errors::value_error;

/// A row-major copy of a matrix.
fn rows_of(a: &nalgebra::DMatrix<f64>) -> Vec<f64> {
    let (r, c) = a.shape();
    (0..r)
        .flat_map(|i| (0..c).map(move |k| (i, k)))
        .map(|(i, k)| a[(i, k)])
        .collect()
}

fn source(s: &ColumnSource) -> &'static str {
    match s {
        ColumnSource::Exact => "exact",
        ColumnSource::Central => "central",
        ColumnSource::Forward => "forward",
    }
}

/// The three Jacobians of one step as 2-D arrays.
pub(crate) fn arrays<'py>(
    py: Python<'py>,
    s: &FilterSensitivity,
) -> PyResult<[Bound<'py, PyAny>; 3]> {
    let one = |a: &nalgebra::DMatrix<f64>| -> PyResult<Bound<'py, PyAny>> {
        Ok(array2(py, rows_of(a), a.nrows(), a.ncols())?.into_any())
    };
    Ok([one(&s.du_dx)?, one(&s.du_dunom)?, one(&s.du_dtheta)?])
}

/// One of the three Jacobians (`which` 0, 1, 2) of every row, stacked `(B, r, c)`.
pub(crate) fn stacked<'py>(
    py: Python<'py>,
    rows: &[&FilterSensitivity],
    which: usize,
    shape: (usize, usize),
) -> PyResult<Bound<'py, PyAny>> {
    let pick = |s: &'_ FilterSensitivity| match which {
        0 => rows_of(&s.du_dx),
        1 => rows_of(&s.du_dunom),
        _ => rows_of(&s.du_dtheta),
    };
    let flat: Vec<f64> = rows.iter().flat_map(|s| pick(s)).collect();
    let a = Array3::from_shape_vec((rows.len(), shape.0, shape.1), flat)
        .map_err(|e| value_error(format!("stacking the Jacobians: {e}")))?;
    Ok(a.into_pyarray(py).into_any())
}

/// The flags of one step as a dict: `weakly_active_rows`, `relaxed`, `fallback`,
/// `box_active`, `nonunique_var`, `unfiltered`, `free_variables`, and per column
/// of `du_dx` / `du_dtheta` how its QP data derivative was obtained (`exact`,
/// `central`, `forward`).
pub(crate) fn flags<'py>(py: Python<'py>, s: &FilterSensitivity) -> PyResult<Bound<'py, PyDict>> {
    let f = &s.flags;
    let d = PyDict::new(py);
    d.set_item("weakly_active_rows", f.weakly_active_rows)?;
    d.set_item("relaxed", f.relaxed)?;
    d.set_item("fallback", f.fallback)?;
    d.set_item("box_active", f.box_active)?;
    d.set_item("nonunique_var", f.nonunique_var)?;
    d.set_item("unfiltered", f.unfiltered)?;
    d.set_item("free_variables", f.free_variables)?;
    let cols = |v: &[ColumnSource]| v.iter().map(source).collect::<Vec<_>>();
    d.set_item("x_columns", cols(&f.x_columns))?;
    d.set_item("theta_columns", cols(&f.theta_columns))?;
    Ok(d)
}
