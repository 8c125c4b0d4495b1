//! The caller's own dynamics and barriers, written in Python, behind the core's
//! `ControlAffine` and `Barrier` traits.
//!
//! The traits return plain values, so an exception raised by a callback (or a
//! result of the wrong shape) is kept aside, the call answers NaN — which the
//! filter refuses as non-finite — and the step raises the kept exception itself.

use std::sync::{Arc, Mutex};

use nalgebra::{DMatrix, DVector};
use numpy::PyArray1;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use drcbf_core::barrier::{Barrier, NoiseEntry};
use drcbf_core::dynamics::ControlAffine;

use crate::arrays::{matrix, vector};

/// The first exception a callback raised since the last [`Pending::take`].
#[derive(Clone, Default)]
pub(crate) struct Pending(Arc<Mutex<Option<PyErr>>>);

impl Pending {
    fn keep(&self, e: PyErr) {
        if let Ok(mut slot) = self.0.lock() {
            slot.get_or_insert(e);
        }
    }

    /// The kept exception, if any (and forgets it).
    pub(crate) fn take(&self) -> Option<PyErr> {
        self.0.lock().ok().and_then(|mut s| s.take())
    }
}

/// Calls `obj.method(*args)` and reads a vector of `len` entries.
fn call_vector(
    py: Python<'_>,
    obj: &Py<PyAny>,
    method: &str,
    args: &[&[f64]],
    len: usize,
) -> PyResult<Vec<f64>> {
    let args: Vec<Bound<'_, PyArray1<f64>>> =
        args.iter().map(|a| PyArray1::from_slice(py, a)).collect();
    let out = obj
        .bind(py)
        .call_method1(method, pyo3::types::PyTuple::new(py, args)?)?;
    let v = vector(&out, &format!("{method}()'s result"))?;
    if v.len() != len {
        return Err(PyValueError::new_err(format!(
            "{method}() returned {} values, expected {len}",
            v.len()
        )));
    }
    Ok(v)
}

/// Calls `obj.method(*args)` and reads a `rows × cols` matrix (row-major).
fn call_matrix(
    py: Python<'_>,
    obj: &Py<PyAny>,
    method: &str,
    args: &[&[f64]],
    rows: usize,
    cols: usize,
) -> PyResult<Vec<f64>> {
    let args: Vec<Bound<'_, PyArray1<f64>>> =
        args.iter().map(|a| PyArray1::from_slice(py, a)).collect();
    let out = obj
        .bind(py)
        .call_method1(method, pyo3::types::PyTuple::new(py, args)?)?;
    let (v, r, c) = matrix(&out, &format!("{method}()'s result"))?;
    if (r, c) != (rows, cols) {
        return Err(PyValueError::new_err(format!(
            "{method}() returned shape ({r}, {c}), expected ({rows}, {cols})"
        )));
    }
    Ok(v)
}

/// `ẋ = f(x) + g(x) u` from a Python object with `f(x)`, `g(x)`, `jac_f(x)`, and
/// the input box read once at construction.
pub(crate) struct PyDynamics {
    obj: Py<PyAny>,
    n: usize,
    m: usize,
    lo: Vec<f64>,
    hi: Vec<f64>,
    pending: Pending,
}

impl PyDynamics {
    /// Reads `state_dim`, `input_dim` and `input_bounds` (attributes or methods).
    pub(crate) fn new(obj: &Bound<'_, PyAny>, pending: Pending) -> PyResult<Self> {
        let attr = |name: &str| -> PyResult<Bound<'_, PyAny>> {
            let a = obj
                .getattr(name)
                .map_err(|_| PyValueError::new_err(format!("dynamics has no `{name}`")))?;
            if a.is_callable() {
                a.call0()
            } else {
                Ok(a)
            }
        };
        for method in ["f", "g", "jac_f"] {
            if !obj.getattr(method).is_ok_and(|a| a.is_callable()) {
                return Err(PyValueError::new_err(format!(
                    "dynamics needs a method `{method}(x)`"
                )));
            }
        }
        let n: usize = attr("state_dim")?.extract()?;
        let m: usize = attr("input_dim")?.extract()?;
        let (lo, hi): (Bound<'_, PyAny>, Bound<'_, PyAny>) = attr("input_bounds")?.extract()?;
        let lo = vector(&lo, "input_bounds[0]")?;
        let hi = vector(&hi, "input_bounds[1]")?;
        if n == 0 || m == 0 || lo.len() != m || hi.len() != m {
            return Err(PyValueError::new_err(format!(
                "dynamics: state_dim = {n}, input_dim = {m} (both ≥ 1) and input_bounds of {m} entries each, got {} and {}",
                lo.len(),
                hi.len()
            )));
        }
        if let Some(i) = (0..m).find(|&i| lo[i] > hi[i]) {
            return Err(PyValueError::new_err(format!(
                "input_bounds: lo[{i}] = {} > hi[{i}] = {}",
                lo[i], hi[i]
            )));
        }
        Ok(Self {
            obj: obj.clone().unbind(),
            n,
            m,
            lo,
            hi,
            pending,
        })
    }

    fn vector_or_nan(&self, method: &str, x: &[f64], len: usize) -> Vec<f64> {
        Python::attach(|py| call_vector(py, &self.obj, method, &[x], len)).unwrap_or_else(|e| {
            self.pending.keep(e);
            vec![f64::NAN; len]
        })
    }

    fn matrix_or_nan(&self, method: &str, x: &[f64], rows: usize, cols: usize) -> DMatrix<f64> {
        match Python::attach(|py| call_matrix(py, &self.obj, method, &[x], rows, cols)) {
            Ok(v) => DMatrix::from_row_slice(rows, cols, &v),
            Err(e) => {
                self.pending.keep(e);
                DMatrix::from_element(rows, cols, f64::NAN)
            }
        }
    }
}

impl ControlAffine for PyDynamics {
    fn state_dim(&self) -> usize {
        self.n
    }
    fn input_dim(&self) -> usize {
        self.m
    }
    fn f(&self, x: &DVector<f64>) -> DVector<f64> {
        DVector::from_vec(self.vector_or_nan("f", x.as_slice(), self.n))
    }
    fn g(&self, x: &DVector<f64>) -> DMatrix<f64> {
        self.matrix_or_nan("g", x.as_slice(), self.n, self.m)
    }
    fn jac_f(&self, x: &DVector<f64>) -> DMatrix<f64> {
        self.matrix_or_nan("jac_f", x.as_slice(), self.n, self.n)
    }
    fn input_bounds(&self) -> (DVector<f64>, DVector<f64>) {
        (
            DVector::from_vec(self.lo.clone()),
            DVector::from_vec(self.hi.clone()),
        )
    }
}

/// `h(x, w)` (safe while `h ≤ 0`) from a Python object with `value(x, w)`,
/// `gradient(x, w)` (∂h/∂x) and `hessian(x, w)` (∂²h/∂x², needed by the
/// high-order filters), `name`, `noise_dim` and `noise_entry`.
pub(crate) struct PyBarrier {
    obj: Py<PyAny>,
    name: String,
    noise_dim: usize,
    n: usize,
    entry: NoiseEntry,
    has_hessian: bool,
    pending: Pending,
}

impl std::fmt::Debug for PyBarrier {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PyBarrier")
            .field("name", &self.name)
            .finish()
    }
}

impl PyBarrier {
    /// Whether the object has a `hessian(x, w)` method.
    pub(crate) fn has_hessian(&self) -> bool {
        self.has_hessian
    }

    /// Reads `name` (default `barrier_J`), `noise_dim` (default 1) and
    /// `noise_entry` (`"additive"`, the default: `h(x, w) = h(x, 0) + w`; or
    /// `"general"`).
    pub(crate) fn new(
        obj: &Bound<'_, PyAny>,
        index: usize,
        state_dim: usize,
        pending: Pending,
    ) -> PyResult<Self> {
        for method in ["value", "gradient"] {
            if !obj.getattr(method).is_ok_and(|a| a.is_callable()) {
                return Err(PyValueError::new_err(format!(
                    "barrier {index} needs a method `{method}(x, w)`"
                )));
            }
        }
        let name: String = match obj.getattr("name") {
            Ok(n) => n.extract()?,
            Err(_) => format!("barrier_{index}"),
        };
        let noise_dim: usize = match obj.getattr("noise_dim") {
            Ok(d) => d.extract()?,
            Err(_) => 1,
        };
        let entry_name: String = match obj.getattr("noise_entry") {
            Ok(e) => e.extract()?,
            Err(_) => "additive".to_owned(),
        };
        let entry = match entry_name.as_str() {
            "additive" if noise_dim == 1 => NoiseEntry::Additive,
            "additive" => {
                return Err(PyValueError::new_err(format!(
                    "barrier `{name}`: additive noise is one-dimensional (noise_dim = {noise_dim}); say noise_entry = \"general\""
                )))
            }
            "general" => NoiseEntry::General,
            other => {
                return Err(PyValueError::new_err(format!(
                    "barrier `{name}`: noise_entry `{other}` (additive or general)"
                )))
            }
        };
        if noise_dim == 0 {
            return Err(PyValueError::new_err(format!(
                "barrier `{name}`: noise_dim must be ≥ 1"
            )));
        }
        let has_hessian = obj.getattr("hessian").is_ok_and(|a| a.is_callable());
        Ok(Self {
            obj: obj.clone().unbind(),
            name,
            noise_dim,
            n: state_dim,
            entry,
            has_hessian,
            pending,
        })
    }
}

impl Barrier for PyBarrier {
    fn name(&self) -> &str {
        &self.name
    }
    fn noise_dim(&self) -> usize {
        self.noise_dim
    }
    fn value(&self, x: &[f64], w: &[f64]) -> f64 {
        let r = Python::attach(|py| -> PyResult<f64> {
            let (xa, wa) = (PyArray1::from_slice(py, x), PyArray1::from_slice(py, w));
            let v: f64 = self
                .obj
                .bind(py)
                .call_method1("value", (xa, wa))?
                .extract()?;
            Ok(v)
        });
        r.unwrap_or_else(|e| {
            self.pending.keep(e);
            f64::NAN
        })
    }
    fn gradient(&self, x: &[f64], w: &[f64], grad: &mut [f64]) {
        match Python::attach(|py| call_vector(py, &self.obj, "gradient", &[x, w], self.n)) {
            Ok(v) => grad.copy_from_slice(&v),
            Err(e) => {
                self.pending.keep(e);
                grad.fill(f64::NAN);
            }
        }
    }
    fn hessian(&self, x: &[f64], w: &[f64], hess: &mut [f64]) {
        if !self.has_hessian {
            // Unused by first-order rows; `SafetyFilter::new` refuses a barrier
            // without one where the filter needs it (relative degree 2).
            hess.fill(0.0);
            return;
        }
        let n = self.n;
        match Python::attach(|py| call_matrix(py, &self.obj, "hessian", &[x, w], n, n)) {
            Ok(v) => hess.copy_from_slice(&v),
            Err(e) => {
                self.pending.keep(e);
                hess.fill(f64::NAN);
            }
        }
    }
    fn noise_entry(&self, _x: &[f64]) -> NoiseEntry {
        self.entry
    }
}
