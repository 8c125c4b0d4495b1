//! Arguments as vectors and matrices of finite floats, and results as numpy
//! arrays. A float64 array is read in place (any strides); lists, tuples and
//! arrays of other numeric dtypes are copied into float64; anything else, a wrong
//! number of dimensions, or a NaN or infinity is refused with an exception naming
//! the argument.

use numpy::ndarray::Array2;
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;

use crate::errors::value_error;

/// The number of dimensions of a numpy array (`None` for other objects).
fn ndim(obj: &Bound<'_, PyAny>) -> Option<usize> {
    obj.getattr("ndim").ok()?.extract::<usize>().ok()
}

/// A numpy array (or scalar) of complex numbers is refused: extracting its
/// elements as floats would drop their imaginary parts (numpy only warns).
fn refuse_complex(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<()> {
    let kind = obj
        .getattr("dtype")
        .and_then(|d| d.getattr("kind"))
        .and_then(|k| k.extract::<String>());
    if kind.is_ok_and(|k| k == "c") {
        return Err(PyTypeError::new_err(format!(
            "{name} must hold real numbers, got a complex array"
        )));
    }
    Ok(())
}

/// `obj` as a 1-D vector of finite floats.
pub(crate) fn vector(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<f64>> {
    let v: Vec<f64> = if let Ok(a) = obj.cast::<PyArray1<f64>>() {
        // SAFETY: the slice is copied at once with the GIL held and no Python code
        // runs in between, so nothing can write the array while it is read (this
        // skips rust-numpy's borrow registry, the larger part of a small call's cost).
        match unsafe { a.as_slice() } {
            Ok(s) => s.to_vec(),
            Err(_) => a.readonly().as_array().iter().copied().collect(),
        }
    } else if let Ok(a) = obj.extract::<PyReadonlyArray1<'_, f64>>() {
        a.as_array().iter().copied().collect()
    } else {
        refuse_complex(obj, name)?;
        if let Some(d) = ndim(obj) {
            if d != 1 {
                return Err(value_error(format!(
                    "{name} must be a 1-D array, got {d} dimensions"
                )));
            }
        }
        obj.extract::<Vec<f64>>().map_err(|_| {
            PyTypeError::new_err(format!(
                "{name} must be a 1-D array of numbers, got {}",
                type_name(obj)
            ))
        })?
    };
    check_finite(&v, name)?;
    Ok(v)
}

/// `obj` as a vector of exactly `len` finite floats.
pub(crate) fn vector_of(obj: &Bound<'_, PyAny>, name: &str, len: usize) -> PyResult<Vec<f64>> {
    let v = vector(obj, name)?;
    if v.len() != len {
        return Err(value_error(format!(
            "{name} has {} entries, needs {len}",
            v.len()
        )));
    }
    Ok(v)
}

/// `obj` as a row-major matrix of finite floats: `(values, rows, cols)`.
pub(crate) fn matrix(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<(Vec<f64>, usize, usize)> {
    let (v, r, c) = if let Ok(a) = obj.extract::<PyReadonlyArray2<'_, f64>>() {
        let shape = a.shape();
        let (r, c) = (shape[0], shape[1]);
        // Row-major whatever the memory order (a Fortran-ordered array's slice is
        // column-major).
        let v: Vec<f64> = match a.as_slice() {
            Ok(s) if a.is_c_contiguous() => s.to_vec(),
            _ => a.as_array().iter().copied().collect(),
        };
        (v, r, c)
    } else {
        refuse_complex(obj, name)?;
        if let Some(d) = ndim(obj) {
            if d != 2 {
                return Err(value_error(format!(
                    "{name} must be a 2-D array, got {d} dimensions"
                )));
            }
        }
        let rows: Vec<Vec<f64>> = obj.extract().map_err(|_| {
            PyTypeError::new_err(format!(
                "{name} must be a 2-D array of numbers, got {}",
                type_name(obj)
            ))
        })?;
        let c = rows.first().map_or(0, Vec::len);
        if let Some((i, row)) = rows.iter().enumerate().find(|(_, row)| row.len() != c) {
            return Err(value_error(format!(
                "{name}: row {i} has {} entries, row 0 has {c}",
                row.len()
            )));
        }
        let r = rows.len();
        (rows.concat(), r, c)
    };
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(value_error(format!(
            "{name}[{}, {}] = {} is not finite",
            i / c.max(1),
            i % c.max(1),
            v[i]
        )));
    }
    Ok((v, r, c))
}

/// Refuses a NaN or infinity, naming the first one.
pub(crate) fn check_finite(v: &[f64], name: &str) -> PyResult<()> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(value_error(format!("{name}[{i}] = {} is not finite", v[i]))),
        None => Ok(()),
    }
}

fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "an object".to_owned())
}

/// A 1-D numpy array of `v`.
pub(crate) fn array1<'py>(py: Python<'py>, v: Vec<f64>) -> Bound<'py, PyArray1<f64>> {
    v.into_pyarray(py)
}

/// A `rows × cols` numpy array of the row-major `v`.
pub(crate) fn array2<'py>(
    py: Python<'py>,
    v: Vec<f64>,
    rows: usize,
    cols: usize,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    Array2::from_shape_vec((rows, cols), v)
        .map(|a| a.into_pyarray(py))
        .map_err(|e| value_error(format!("array of shape ({rows}, {cols}): {e}")))
}
