//! What the Python callbacks (`callbacks.rs`) hand to Python and read back: the
//! reused argument arrays, results read into the caller's buffers with errors that
//! name the call, and the `drcbf._derive` helper objects.

use std::sync::Mutex;

use numpy::{PyArray1, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

use crate::arrays::{matrix, vector};

/// Bitwise equality of two float slices (a memo's key).
pub(crate) fn bits_eq(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(p, q)| p.to_bits() == q.to_bits())
}

/// The numpy array last handed to Python for an argument: handed again while its
/// contents equal the next argument (never written, so a callback that keeps it
/// keeps what it was given).
#[derive(Default)]
pub(crate) struct Arg(Mutex<Option<Py<PyArray1<f64>>>>);

impl Arg {
    pub(crate) fn get<'py>(&self, py: Python<'py>, v: &[f64]) -> Bound<'py, PyArray1<f64>> {
        let Ok(mut slot) = self.0.lock() else {
            return PyArray1::from_slice(py, v);
        };
        if let Some(a) = slot.as_ref() {
            let a = a.bind(py);
            // SAFETY: read with the GIL held and no Python code running meanwhile.
            if unsafe { a.as_slice() }.is_ok_and(|s| bits_eq(s, v)) {
                return a.clone();
            }
        }
        let a = PyArray1::from_slice(py, v);
        *slot = Some(a.clone().unbind());
        a
    }
}

/// Reads a callback's result of `shape` (row-major) into `out`; `what` names the
/// call in errors (`f()`, `eval()[1]`).
pub(crate) fn read_into(
    obj: &Bound<'_, PyAny>,
    what: &str,
    shape: &[usize],
    out: &mut [f64],
) -> PyResult<()> {
    let name = format!("{what}'s result");
    match *shape {
        [len] => {
            // The common case without a copy into a Vec first.
            if let Ok(a) = obj.cast::<PyArray1<f64>>() {
                // SAFETY: read with the GIL held and no Python code running meanwhile.
                if let Ok(s) = unsafe { a.as_slice() } {
                    if s.len() == len && s.iter().all(|v| v.is_finite()) {
                        out.copy_from_slice(s);
                        return Ok(());
                    }
                }
            }
            let v = vector(obj, &name)?;
            if v.len() != len {
                return Err(PyValueError::new_err(format!(
                    "{what} returned {} values, expected {len}",
                    v.len()
                )));
            }
            out.copy_from_slice(&v);
        }
        [rows, cols] => {
            let (v, r, c) = matrix(obj, &name)?;
            if (r, c) != (rows, cols) {
                return Err(PyValueError::new_err(format!(
                    "{what} returned shape ({r}, {c}), expected ({rows}, {cols})"
                )));
            }
            out.copy_from_slice(&v);
        }
        _ => {
            let kind = obj
                .getattr("dtype")
                .and_then(|d| d.getattr("kind"))
                .and_then(|k| k.extract::<String>());
            if kind.is_ok_and(|k| k == "c") {
                return Err(PyTypeError::new_err(format!(
                    "{name} must hold real numbers, got a complex array"
                )));
            }
            let a: PyReadonlyArrayDyn<'_, f64> = obj.extract().map_err(|_| {
                PyTypeError::new_err(format!("{name} must be a float64 array of shape {shape:?}"))
            })?;
            if a.shape() != shape {
                return Err(PyValueError::new_err(format!(
                    "{what} returned shape {:?}, expected {shape:?}",
                    a.shape()
                )));
            }
            for (o, v) in out.iter_mut().zip(a.as_array().iter()) {
                *o = *v;
            }
            if let Some(v) = out.iter().find(|v| !v.is_finite()) {
                return Err(PyValueError::new_err(format!("{name} holds {v}")));
            }
        }
    }
    Ok(())
}

/// The optional callable `name` of the Python helper object.
pub(crate) fn optional(helper: &Bound<'_, PyAny>, name: &str) -> PyResult<Option<Py<PyAny>>> {
    let a = helper.getattr(name)?;
    Ok(if a.is_none() { None } else { Some(a.unbind()) })
}

pub(crate) fn report_of(helper: &Bound<'_, PyAny>) -> PyResult<Vec<(String, String)>> {
    let mut v: Vec<(String, String)> = helper
        .getattr("derivatives")?
        .extract::<std::collections::BTreeMap<String, String>>()?
        .into_iter()
        .collect();
    v.sort();
    Ok(v)
}

/// `drcbf._derive.<class>(*args)`.
pub(crate) fn helper<'py>(
    py: Python<'py>,
    class: &str,
    args: impl pyo3::call::PyCallArgs<'py>,
) -> PyResult<Bound<'py, PyAny>> {
    py.import("drcbf._derive")?.getattr(class)?.call1(args)
}
