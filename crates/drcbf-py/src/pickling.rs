//! Pickling a `SafetyFilter`: what it was built from (its recipe) and where its
//! own sampling stands (the ChaCha8 stream's position, the current samples, the
//! per-episode flag), so that a restored filter steps bit for bit as the original
//! from that point on. `copy.deepcopy` goes through the same `__reduce__`.
//!
//! The state is a plain dict of Python values: for a `from_scenario` filter the
//! resolved scenario as TOML text (every override applied; TOML's floats round
//! trip exactly) and the kind; for a filter over the caller's dynamics and
//! barriers those objects and the constructor's keyword arguments (pickle
//! raises its own error naming whatever in them is not picklable). The restored
//! filter's `last_info` is empty until its first step.

use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyTuple};

use drcbf_core::filter::{FilterOutput, RngState, SamplerState};
use drcbf_core::scenario::Scenario;

use crate::errors::{no_panic, value_error, PyResultExt};
use crate::handle::{kind_of, Recipe, SafetyFilter};

/// The pickled state's format (bumped when its keys change).
const FORMAT: u32 = 1;

fn f64_bytes(v: &[f64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn bytes_f64(b: &[u8], what: &str) -> PyResult<Vec<f64>> {
    if !b.len().is_multiple_of(8) {
        return Err(value_error(format!(
            "pickled filter state: `{what}` is not a whole number of floats"
        )));
    }
    Ok(b.chunks_exact(8)
        .map(|c| {
            let mut a = [0u8; 8];
            a.copy_from_slice(c);
            f64::from_le_bytes(a)
        })
        .collect())
}

/// `__reduce__`: `(drcbf._restore_filter, (state,))`.
pub(crate) fn reduce<'py>(
    f: &SafetyFilter,
    py: Python<'py>,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
    let state = PyDict::new(py);
    state.set_item("format", FORMAT)?;
    match &f.recipe {
        Recipe::Scenario { scn, kind, .. } => {
            let text = toml::to_string(scn.as_ref())
                .map_err(|e| value_error(format!("pickling the filter's scenario: {e}")))?;
            state.set_item("recipe", "scenario")?;
            state.set_item("scenario", text)?;
            state.set_item("kind", kind.as_str())?;
        }
        Recipe::Custom {
            dynamics,
            barriers,
            kwargs,
        } => {
            state.set_item("recipe", "custom")?;
            state.set_item("dynamics", dynamics.bind(py))?;
            state.set_item("barriers", barriers.bind(py))?;
            state.set_item("kwargs", kwargs.bind(py))?;
        }
    }
    let s = f.inner.sampler_state();
    let rng = (PyBytes::new(py, &s.rng.seed), s.rng.stream, s.rng.word_pos);
    state.set_item("rng", rng)?;
    let samples: Vec<Bound<'py, PyBytes>> = s
        .samples
        .iter()
        .map(|v| PyBytes::new(py, &f64_bytes(v)))
        .collect();
    state.set_item("samples", samples)?;
    state.set_item("drawn", s.drawn)?;
    state.set_item("counts", f.inner.counts())?;
    // θ as `set_parameters` left it (the recipe builds the configured values).
    state.set_item(
        "parameters",
        PyBytes::new(py, &f64_bytes(&f.inner.parameters())),
    )?;
    let restore = py.import("drcbf")?.getattr("_restore_filter")?;
    Ok((restore, PyTuple::new(py, [state])?))
}

fn item<'py>(state: &Bound<'py, PyDict>, key: &str) -> PyResult<Bound<'py, PyAny>> {
    state
        .get_item(key)?
        .ok_or_else(|| value_error(format!("pickled filter state: no `{key}`")))
}

/// The filter of a pickled state (`drcbf._restore_filter`).
pub(crate) fn restore<'py>(state: &Bound<'py, PyDict>) -> PyResult<Bound<'py, SafetyFilter>> {
    let py = state.py();
    let format: u32 = item(state, "format")?.extract()?;
    if format != FORMAT {
        return Err(value_error(format!(
            "pickled filter state of format {format}: this drcbf reads format {FORMAT}"
        )));
    }
    let recipe: String = item(state, "recipe")?.extract()?;
    let built: Bound<'py, SafetyFilter> = match recipe.as_str() {
        "scenario" => {
            let text: String = item(state, "scenario")?.extract()?;
            let kind = kind_of(&item(state, "kind")?.extract::<String>()?)?;
            let scn: Scenario = toml::from_str(&text)
                .map_err(|e| value_error(format!("pickled filter state: scenario: {e}")))?;
            Bound::new(py, SafetyFilter::of_scenario(py, scn, kind)?)?
        }
        "custom" => {
            let class = py.get_type::<SafetyFilter>();
            let kwargs = item(state, "kwargs")?;
            let kwargs = kwargs.cast::<PyDict>()?;
            let built = class.call(
                (item(state, "dynamics")?, item(state, "barriers")?),
                Some(kwargs),
            )?;
            built.cast_into::<SafetyFilter>()?
        }
        other => {
            return Err(value_error(format!(
                "pickled filter state: unknown recipe `{other}`"
            )))
        }
    };
    let (seed, stream, word_pos): (Vec<u8>, u64, u128) = item(state, "rng")?.extract()?;
    let seed: [u8; 32] = seed
        .try_into()
        .map_err(|_| value_error("pickled filter state: the RNG key is not 32 bytes"))?;
    let samples: Vec<Vec<u8>> = item(state, "samples")?.extract()?;
    let samples = samples
        .iter()
        .map(|b| bytes_f64(b, "samples"))
        .collect::<PyResult<Vec<_>>>()?;
    let sampler = SamplerState {
        rng: RngState {
            seed,
            stream,
            word_pos,
        },
        samples,
        drawn: item(state, "drawn")?.extract()?,
    };
    let (relaxed, fallback): (u64, u64) = item(state, "counts")?.extract()?;
    let theta = match state.get_item("parameters")? {
        Some(b) => Some(bytes_f64(&b.extract::<Vec<u8>>()?, "parameters")?),
        None => None,
    };
    let mut f = built.borrow_mut();
    no_panic(|| {
        if let Some(theta) = &theta {
            if *theta != f.inner.parameters() {
                f.inner.set_parameters(theta).py()?;
            }
        }
        f.inner.set_sampler_state(&sampler).py()?;
        let (r0, f0) = f.inner.counts();
        f.inner
            .add_counts(relaxed.saturating_sub(r0), fallback.saturating_sub(f0));
        Ok(())
    })?;
    f.out = FilterOutput::default();
    drop(f);
    Ok(built)
}
