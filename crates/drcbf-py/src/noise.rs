//! Noise laws, the exact W1 from a law to samples, the DKW radius, and the
//! calibration of ε.

use pyo3::prelude::*;
use pyo3::types::PyDict;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use drcbf_core::noise::Noise as Law;
use drcbf_core::{calibration, premise};

use crate::arrays::{array1, vector};
use crate::errors::{value_error, PyResultExt};

/// A law as pickled (TOML needs a table at the top).
#[derive(serde::Serialize, serde::Deserialize)]
struct Pickled {
    law: Law,
}

/// The most draws one call makes (800 MB of floats): a larger request is a typo.
const MAX_DRAWS: usize = 100_000_000;

/// A scalar noise law (Gaussian, Laplace, Student-t, uniform, two-Gaussian
/// mixture): sampled with a seed, its CDF, survival function, density and
/// quantile vectorised over numpy arrays.
#[pyclass(module = "drcbf", frozen, eq)]
#[derive(Clone, PartialEq)]
pub(crate) struct Noise {
    pub(crate) law: Law,
}

impl Noise {
    fn checked(law: Law) -> PyResult<Self> {
        law.validate().py()?;
        Ok(Self { law })
    }

    /// `f` applied to a float or elementwise to an array.
    fn map<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        name: &str,
        f: impl Fn(&Law, f64) -> f64,
    ) -> PyResult<Bound<'py, PyAny>> {
        if let Ok(t) = x.extract::<f64>() {
            return Ok(f(&self.law, t).into_pyobject(py)?.into_any());
        }
        let v = vector(x, name)?;
        Ok(array1(py, v.into_iter().map(|t| f(&self.law, t)).collect()).into_any())
    }
}

#[pymethods]
impl Noise {
    /// A law from its JSON description (the scenario's `[true_noise]` table).
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Self> {
        let law: Law =
            serde_json::from_str(text).map_err(|e| value_error(format!("noise law: {e}")))?;
        Self::checked(law)
    }

    /// Gaussian `N(mean, std²)`.
    #[staticmethod]
    #[pyo3(signature = (mean = 0.0, std = 1.0))]
    fn gaussian(mean: f64, std: f64) -> PyResult<Self> {
        Self::checked(Law::Gaussian { mean, std })
    }

    /// Laplace with location `mean` and scale `b` (std = √2·b).
    #[staticmethod]
    #[pyo3(signature = (mean = 0.0, scale = 1.0))]
    fn laplace(mean: f64, scale: f64) -> PyResult<Self> {
        Self::checked(Law::Laplace { mean, scale })
    }

    /// Student-t with `dof` degrees of freedom, location and scale.
    #[staticmethod]
    #[pyo3(signature = (dof, mean = 0.0, scale = 1.0))]
    fn student_t(dof: f64, mean: f64, scale: f64) -> PyResult<Self> {
        Self::checked(Law::StudentT { mean, scale, dof })
    }

    /// Uniform on `[lo, hi]`.
    #[staticmethod]
    fn uniform(lo: f64, hi: f64) -> PyResult<Self> {
        Self::checked(Law::Uniform { lo, hi })
    }

    /// Two Gaussians: with probability `weight` the second.
    #[staticmethod]
    fn mixture(mean1: f64, std1: f64, mean2: f64, std2: f64, weight: f64) -> PyResult<Self> {
        Self::checked(Law::Mixture {
            mean1,
            std1,
            mean2,
            std2,
            weight,
        })
    }

    /// The law as JSON (what `from_json` reads).
    fn to_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.law).map_err(|e| value_error(e.to_string()))
    }

    /// The law as a dict (the scenario's table).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        py.import("json")?.call_method1("loads", (self.to_json()?,))
    }

    /// `n` draws, seeded (the same stream as the filter's sampler for that seed).
    #[pyo3(signature = (n, seed = 1))]
    fn sample<'py>(&self, py: Python<'py>, n: usize, seed: u64) -> PyResult<Bound<'py, PyAny>> {
        if n > MAX_DRAWS {
            return Err(value_error(format!(
                "n = {n}: at most {MAX_DRAWS} draws per call"
            )));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut out = vec![0.0; n];
        self.law.fill(&mut rng, &mut out);
        Ok(array1(py, out).into_any())
    }

    /// `P(w ≤ t)`.
    fn cdf<'py>(&self, py: Python<'py>, t: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        self.map(py, t, "t", Law::cdf)
    }

    /// `P(w > t)`, accurate in the far tail.
    fn sf<'py>(&self, py: Python<'py>, t: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        self.map(py, t, "t", Law::sf)
    }

    /// The density at `t`.
    fn pdf<'py>(&self, py: Python<'py>, t: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        self.map(py, t, "t", Law::pdf)
    }

    /// The `u`-quantile, `0 < u < 1`.
    fn quantile<'py>(&self, py: Python<'py>, u: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let check = |v: f64| -> PyResult<()> {
            if (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err(value_error(format!("quantile: u = {v} must lie in [0, 1]")))
            }
        };
        if let Ok(v) = u.extract::<f64>() {
            check(v)?;
        } else {
            vector(u, "u")?.into_iter().try_for_each(check)?;
        }
        self.map(py, u, "u", Law::quantile)
    }

    /// The mean (NaN where it does not exist: Student-t with ν ≤ 1).
    #[getter]
    fn mean(&self) -> f64 {
        self.law.mean().unwrap_or(f64::NAN)
    }

    /// The standard deviation (infinite for Student-t with ν ≤ 2).
    #[getter]
    fn std(&self) -> f64 {
        self.law.std_dev()
    }

    /// The law's kind (`gaussian`, `laplace`, `student-t`, `uniform`, `mixture`, …).
    #[getter]
    fn kind<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.to_dict(py)?.get_item("kind")
    }

    /// Exact type-1 Wasserstein distance to another law (closed forms and
    /// quadrature, as the shift report uses).
    fn w1(&self, other: &Noise) -> f64 {
        self.law.w1_distance(&other.law)
    }

    /// Pickling: the law as TOML text (its floats round trip exactly), rebuilt
    /// by `drcbf._restore_noise`.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
        let text = toml::to_string(&Pickled {
            law: self.law.clone(),
        })
        .map_err(|e| value_error(format!("pickling the noise law: {e}")))?;
        Ok((py.import("drcbf")?.getattr("_restore_noise")?, (text,)))
    }

    /// The law of `Noise.__reduce__`'s text.
    #[staticmethod]
    fn _from_toml(text: &str) -> PyResult<Self> {
        let p: Pickled =
            toml::from_str(text).map_err(|e| value_error(format!("pickled noise law: {e}")))?;
        Self::checked(p.law)
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let d = self.to_dict(py)?;
        let d = d.cast::<PyDict>()?;
        let mut parts = Vec::new();
        for (k, v) in d.iter() {
            if k.extract::<String>()? != "kind" {
                parts.push(format!("{}={}", k.str()?, v.repr()?));
            }
        }
        Ok(format!(
            "Noise.{}({})",
            self.kind(py)?.str()?.to_string().replace('-', "_"),
            parts.join(", ")
        ))
    }
}

/// Exact W1 between `law` and the empirical law of `samples` (with `support`,
/// the law clamped onto it, samples inside it).
#[pyfunction]
#[pyo3(signature = (law, samples, support = None))]
pub(crate) fn w1_to_samples(
    py: Python<'_>,
    law: &Noise,
    samples: &Bound<'_, PyAny>,
    support: Option<(f64, f64)>,
) -> PyResult<f64> {
    let s = vector(samples, "samples")?;
    if s.is_empty() {
        return Err(value_error("samples: no samples (N = 0)"));
    }
    if let Some((lo, hi)) = support {
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(value_error(format!(
                "support = ({lo}, {hi}): needs finite lo < hi"
            )));
        }
        if let Some(i) = s.iter().position(|w| !(lo..=hi).contains(w)) {
            return Err(value_error(format!(
                "samples[{i}] = {} lies outside the support [{lo}, {hi}]",
                s[i]
            )));
        }
    }
    let mut scratch = Vec::new();
    let law = law.law.clone();
    Ok(py.detach(|| match support {
        Some(sup) => premise::w1_clamped_to_empirical(&law, &s, sup, &mut scratch),
        None => premise::w1_to_empirical(&law, &s, &mut scratch),
    }))
}

/// The DKW radius `D·sqrt(ln(2/β)/(2N))`, `D = hi − lo`, `β = 1 − confidence`.
#[pyfunction]
#[pyo3(signature = (n, confidence, support))]
pub(crate) fn dkw_radius(n: usize, confidence: f64, support: (f64, f64)) -> PyResult<f64> {
    let (lo, hi) = support;
    if !(confidence > 0.0 && confidence < 1.0) {
        return Err(value_error(format!(
            "confidence = {confidence}: must be in (0, 1)"
        )));
    }
    if n == 0 || !(lo.is_finite() && hi.is_finite() && lo < hi) {
        return Err(value_error(format!(
            "needs n ≥ 1 and a finite support lo < hi, got n = {n}, support = ({lo}, {hi})"
        )));
    }
    Ok(premise::dkw_epsilon(hi - lo, n, 1.0 - confidence))
}

/// ε for N samples: the measured `confidence`-quantile of W1(law, P̂_N) over
/// `reps` seeded sets and the DKW radius, as a dict.
#[pyfunction]
#[pyo3(signature = (law, n, confidence, support, reps, seed))]
pub(crate) fn calibrate<'py>(
    py: Python<'py>,
    law: &Noise,
    n: usize,
    confidence: f64,
    support: Option<(f64, f64)>,
    reps: usize,
    seed: u64,
) -> PyResult<Bound<'py, PyAny>> {
    if n == 0 || reps == 0 {
        return Err(value_error(format!(
            "needs n ≥ 1 and reps ≥ 1, got n = {n}, reps = {reps}"
        )));
    }
    if !(confidence > 0.0 && confidence < 1.0) {
        return Err(value_error(format!(
            "confidence = {confidence}: must be in (0, 1)"
        )));
    }
    if n.saturating_mul(reps) > MAX_DRAWS {
        return Err(value_error(format!(
            "n × reps = {n} × {reps}: at most 10⁸ draws"
        )));
    }
    let law = law.law.clone();
    let row = py.detach(|| calibration::calibrate(&law, n, confidence, support, reps, seed));
    let text = serde_json::to_string(&row).map_err(|e| value_error(e.to_string()))?;
    py.import("json")?.call_method1("loads", (text,))
}

/// ε from the user's own noise samples: the DKW radius of the declared support (or
/// of the data's range, said so) and the bootstrap quantile, per N and confidence,
/// as a dict.
#[pyfunction]
#[pyo3(signature = (samples, n, confidence, support, reps, seed))]
pub(crate) fn calibrate_samples<'py>(
    py: Python<'py>,
    samples: &Bound<'py, PyAny>,
    n: Vec<usize>,
    confidence: Vec<f64>,
    support: Option<(f64, f64)>,
    reps: usize,
    seed: u64,
) -> PyResult<Bound<'py, PyAny>> {
    let data = vector(samples, "samples")?;
    let draws = n.iter().sum::<usize>().saturating_mul(reps);
    if draws > MAX_DRAWS {
        return Err(value_error(format!(
            "sum(n) × reps = {draws}: at most 10⁸ draws"
        )));
    }
    let c = py
        .detach(|| calibration::calibrate_from_samples(&data, &n, &confidence, support, reps, seed))
        .map_err(|e| value_error(format!("samples: {e}")))?;
    let text = serde_json::to_string(&c).map_err(|e| value_error(e.to_string()))?;
    py.import("json")?.call_method1("loads", (text,))
}
