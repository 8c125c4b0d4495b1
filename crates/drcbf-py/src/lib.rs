//! The native module of the Python package `drcbf` (`drcbf._drcbf`).
//!
//! A thin layer over the library crates: numpy arrays in and out, errors as Python
//! exceptions carrying the command line's one-line message, the GIL released
//! around long work (a batch of risk evaluations, episodes, batches), Ctrl-C
//! honoured between steps. The Python package (`python/drcbf`) wraps these
//! functions with keyword defaults, docstrings and type stubs; this module is not
//! meant to be imported directly.

mod arrays;
mod batch;
mod callargs;
mod callbacks;
mod errors;
mod filter;
mod handle;
mod noise;
mod pickling;
mod recording;
mod risk;
mod run;
mod sensitivity;
mod step_info;

use pyo3::prelude::*;

/// The filter of a pickled state (what `SafetyFilter.__reduce__` hands pickle,
/// through `drcbf._restore_filter`).
#[pyfunction]
#[pyo3(name = "_restore_filter")]
fn restore_filter<'py>(
    state: &Bound<'py, pyo3::types::PyDict>,
) -> PyResult<Bound<'py, filter::SafetyFilter>> {
    pickling::restore(state)
}

#[pymodule]
fn _drcbf(m: &Bound<'_, PyModule>) -> PyResult<()> {
    drcbf_sim::keep_mujoco_log_off_disk();
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(risk::risk, m)?)?;
    m.add_function(wrap_pyfunction!(risk::measures, m)?)?;
    m.add_class::<noise::Noise>()?;
    m.add_function(wrap_pyfunction!(noise::w1_to_samples, m)?)?;
    m.add_function(wrap_pyfunction!(noise::dkw_radius, m)?)?;
    m.add_function(wrap_pyfunction!(noise::calibrate, m)?)?;
    m.add_function(wrap_pyfunction!(noise::calibrate_samples, m)?)?;
    m.add_function(wrap_pyfunction!(recording::read_recording, m)?)?;
    m.add_class::<filter::SafetyFilter>()?;
    m.add_class::<step_info::StepInfo>()?;
    m.add_class::<batch::BatchInfo>()?;
    m.add_function(wrap_pyfunction!(restore_filter, m)?)?;
    m.add_function(wrap_pyfunction!(handle::filter_kinds, m)?)?;
    m.add_function(wrap_pyfunction!(run::run, m)?)?;
    m.add_function(wrap_pyfunction!(run::batch, m)?)?;
    m.add_function(wrap_pyfunction!(run::scenario_toml, m)?)?;
    m.add_function(wrap_pyfunction!(run::scenario_names, m)?)?;
    m.add_function(wrap_pyfunction!(run::results_columns, m)?)?;
    Ok(())
}
