//! Rust errors as Python exceptions, with the command line's one-line message.
//!
//! Files → `OSError` (`FileNotFoundError`, `PermissionError` where they fit); bad
//! values, scenarios, models that do not fit them and batch definitions →
//! `ValueError`; a solver or simulation that gave up → `RuntimeError`.

use pyo3::exceptions::{
    PyFileNotFoundError, PyOSError, PyPermissionError, PyRuntimeError, PyValueError,
};
use pyo3::PyErr;

use drcbf_core::batch::BatchError;
use drcbf_core::error::ParamError;
use drcbf_core::filter::FilterError;
use drcbf_core::fsio::OutputError;
use drcbf_core::risk::RiskError;
use drcbf_core::scenario::ScenarioError;
use drcbf_lab::LabError;
use drcbf_sim::episode::EpisodeError;
use drcbf_sim::SimError;

/// The exception for `e`, its message the CLI's one line.
pub(crate) fn to_py(e: anyhow::Error) -> PyErr {
    let e = unwrap_lab(e);
    let msg = drcbf_lab::one_line(e.as_ref());
    for cause in e.chain() {
        if cause.is::<OutputError>()
            || matches!(
                cause.downcast_ref::<BatchError>(),
                Some(BatchError::Locked { .. })
            )
        {
            if let Some(io) = e.chain().find_map(|c| c.downcast_ref::<std::io::Error>()) {
                if io.kind() == std::io::ErrorKind::PermissionDenied {
                    return PyPermissionError::new_err(msg);
                }
            }
            return PyOSError::new_err(msg);
        }
        if let Some(io) = cause.downcast_ref::<std::io::Error>() {
            return match io.kind() {
                std::io::ErrorKind::NotFound => PyFileNotFoundError::new_err(msg),
                std::io::ErrorKind::PermissionDenied => PyPermissionError::new_err(msg),
                _ => PyOSError::new_err(msg),
            };
        }
    }
    let bad_value = e.chain().any(|c| {
        c.is::<ParamError>()
            || c.is::<ScenarioError>()
            || c.is::<RiskError>()
            || c.downcast_ref::<SimError>().is_some_and(sim_bad_value)
            || c.downcast_ref::<EpisodeError>().is_some_and(|e| match e {
                // Transparent wrappers: their inner error is not in the chain.
                EpisodeError::Sim(s) => sim_bad_value(s),
                EpisodeError::Filter(f) => filter_bad_value(f),
                EpisodeError::Mismatch(_) => true,
                EpisodeError::Interrupted => false,
            })
            || matches!(
                c.downcast_ref::<BatchError>(),
                Some(
                    BatchError::Spec { .. }
                        | BatchError::Scenario(_)
                        | BatchError::Shard(_)
                        | BatchError::Merge(_)
                        | BatchError::Cell { .. }
                        | BatchError::Unreadable { .. }
                )
            )
            || c.downcast_ref::<FilterError>()
                .is_some_and(filter_bad_value)
            || c.downcast_ref::<LabError>().is_some_and(lab_bad_value)
    });
    if bad_value {
        PyValueError::new_err(msg)
    } else {
        PyRuntimeError::new_err(msg)
    }
}

/// The error a transparent [`LabError`] wraps, as itself: its type (a scenario's,
/// a batch's, a file's) decides the exception.
fn unwrap_lab(e: anyhow::Error) -> anyhow::Error {
    match e.downcast::<LabError>() {
        Ok(LabError::Scenario(s)) => s.into(),
        Ok(LabError::Output(o)) => o.into(),
        Ok(LabError::Batch(b)) => b.into(),
        Ok(LabError::Episode(x)) => x.into(),
        Ok(LabError::Io(i)) => i.into(),
        Ok(other) => anyhow::Error::new(other),
        Err(e) => e,
    }
}

/// An application error caused by the input (a name, a parameter, a request the
/// scenario cannot serve).
fn lab_bad_value(e: &LabError) -> bool {
    matches!(
        e,
        LabError::BothScenarioSources
            | LabError::NoScenario
            | LabError::UnknownController { .. }
            | LabError::DuplicateController { .. }
            | LabError::Parameter { .. }
            | LabError::Unsupported(_)
    )
}

/// A physics-layer error caused by the input (a model or scenario that does not fit).
fn sim_bad_value(e: &SimError) -> bool {
    matches!(
        e,
        SimError::Load { .. }
            | SimError::Missing { .. }
            | SimError::Invalid { .. }
            | SimError::UnknownRobot { .. }
            | SimError::WrongKind { .. }
            | SimError::Length { .. }
            | SimError::Period { .. }
            | SimError::BadObstacle { .. }
            | SimError::MissingObstacleFrame { .. }
            | SimError::Params(_)
    )
}

/// A filter error caused by the input (its settings, a non-finite state, a bad
/// risk parameter).
fn filter_bad_value(e: &FilterError) -> bool {
    matches!(
        e,
        FilterError::InvalidConfig { .. }
            | FilterError::NonFiniteState { .. }
            | FilterError::EmptyInputBounds { .. }
            | FilterError::InvalidParameter { .. }
    ) || std::error::Error::source(e).is_some_and(|s| s.is::<RiskError>())
}

/// A `ValueError` with `msg`.
pub(crate) fn value_error(msg: impl Into<String>) -> PyErr {
    PyValueError::new_err(msg.into())
}

/// `Result<T, E>` into a Python result, through [`to_py`].
pub(crate) trait PyResultExt<T> {
    fn py(self) -> pyo3::PyResult<T>;
}

impl<T, E: Into<anyhow::Error>> PyResultExt<T> for Result<T, E> {
    fn py(self) -> pyo3::PyResult<T> {
        self.map_err(|e| to_py(e.into()))
    }
}

/// The message of a caught panic, as a `RuntimeError` that says it is a bug.
pub(crate) fn panic_error(payload: &(dyn std::any::Any + Send)) -> PyErr {
    let msg = payload
        .downcast_ref::<&str>()
        .map(|s| (*s).to_owned())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".to_owned());
    PyRuntimeError::new_err(format!(
        "internal error (a bug in drcbf; please report it with the call that caused it): {msg}"
    ))
}

/// Runs `f`, turning a Rust panic into a `RuntimeError` instead of pyo3's
/// `PanicException` (a `BaseException` that `except Exception` would not catch).
pub(crate) fn no_panic<T>(f: impl FnOnce() -> pyo3::PyResult<T>) -> pyo3::PyResult<T> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f))
        .unwrap_or_else(|p| Err(panic_error(&*p)))
}
