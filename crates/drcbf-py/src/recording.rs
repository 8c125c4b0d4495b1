//! Reading a `.rrd` recording back from Python: its scalar series as arrays, its
//! event logs, its legend and its views (through `drcbf_record::readback`, Rerun's
//! own decoder).

use std::path::PathBuf;

use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};

use crate::errors::to_py;

/// The contents of the `.rrd` file at `path`: `series` (entity → `(times [s],
/// values)`, the plots of every controller), `events` (entity → texts), `legend`
/// (the legend document, or None) and `views` (the blueprint's view names).
#[pyfunction]
pub(crate) fn read_recording<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let c = py
        .detach(|| drcbf_record::readback::read_rrd_file(&path))
        .map_err(|e| to_py(anyhow::Error::new(e)))?;
    let out = PyDict::new(py);
    let series = PyDict::new(py);
    for (entity, points) in c.scalars {
        let (t, v): (Vec<f64>, Vec<f64>) = points.into_iter().unzip();
        let pair = PyTuple::new(
            py,
            [t.into_pyarray(py).into_any(), v.into_pyarray(py).into_any()],
        )?;
        series.set_item(entity.trim_start_matches('/'), pair)?;
    }
    out.set_item("series", series)?;
    let events = PyDict::new(py);
    for (entity, texts) in c.event_text {
        events.set_item(entity.trim_start_matches('/'), PyList::new(py, texts)?)?;
    }
    out.set_item("events", events)?;
    let legend = c
        .static_text
        .iter()
        .find(|((e, comp), _)| {
            e.trim_start_matches('/')
                == drcbf_record::paths::legend()
                    .to_string()
                    .trim_start_matches('/')
                && comp == "TextDocument:text"
        })
        .and_then(|(_, v)| v.first().cloned());
    out.set_item("legend", legend)?;
    let views: Vec<String> = c
        .blueprint
        .as_ref()
        .map(|b| {
            b.values("ViewBlueprint:display_name")
                .into_iter()
                .map(str::to_owned)
                .collect()
        })
        .unwrap_or_default();
    out.set_item("views", views)?;
    Ok(out)
}
