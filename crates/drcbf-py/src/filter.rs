//! `SafetyFilter`: a drcbf filter in front of the caller's controller — built
//! from a scenario (its robot's model and obstacles) or from the caller's own
//! dynamics and barriers — and what one step reports (`StepInfo`).

use std::time::Instant;

use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use drcbf_core::barrier::{Barrier, BarrierSpec};
use drcbf_core::filter::{
    FilterConfig, FilterKind, FilterOutput, FilterSensitivity, Gains, Objective,
    SafetyFilter as Core, SampleRefresh,
};

use crate::arrays::{array1, array2, vector_of};
use crate::callbacks::{Pending, PyBarrier, PyDynamics};
use crate::errors::{no_panic, value_error, PyResultExt};
pub(crate) use crate::handle::SafetyFilter;
use crate::handle::{kind_of, Recipe, Workers};
use crate::noise::Noise;
use crate::risk::measure_of;
use crate::run::{scenario_of, Overrides};
use crate::step_info::StepInfo;

#[pymethods]
impl SafetyFilter {
    /// A filter over your own dynamics and barriers.
    #[new]
    #[pyo3(signature = (
        dynamics, barriers, *, kind = "dr-cbf", measure = "wasserstein-ball", alpha = 0.95,
        epsilon = 0.01, n_samples = 100, noise = None, gains = None, support = None, lam = 1.0,
        sampling = "per-step", slack_penalty = None, seed = 1, delta = 0.05,
        derivatives = "auto"
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        dynamics: &Bound<'_, PyAny>,
        barriers: &Bound<'_, PyAny>,
        kind: &str,
        measure: &str,
        alpha: f64,
        epsilon: f64,
        n_samples: usize,
        noise: Option<Bound<'_, Noise>>,
        gains: Option<Vec<(f64, f64)>>,
        support: Option<(f64, f64)>,
        lam: f64,
        sampling: &str,
        slack_penalty: Option<f64>,
        seed: u64,
        delta: f64,
        derivatives: &str,
    ) -> PyResult<Self> {
        if !["auto", "jax", "complex-step", "central", "none"].contains(&derivatives) {
            return Err(value_error(format!(
                "derivatives `{derivatives}` (auto, jax, complex-step, central or none)"
            )));
        }
        let pending = Pending::default();
        let model = PyDynamics::new(dynamics, pending.clone(), derivatives)?;
        let n = drcbf_core::dynamics::ControlAffine::state_dim(&model);
        let mut built: Vec<Box<dyn Barrier>> = Vec::new();
        let mut without_hessian: Vec<String> = Vec::new();
        let given = PyList::empty(barriers.py());
        for (i, b) in barriers.try_iter()?.enumerate() {
            let b = b?;
            given.append(&b)?;
            if b.is_instance_of::<PyDict>() {
                let text: String = b
                    .py()
                    .import("json")?
                    .call_method1("dumps", (&b,))?
                    .extract()?;
                let spec: BarrierSpec = serde_json::from_str(&text)
                    .map_err(|e| value_error(format!("barriers[{i}]: {e}")))?;
                built.push(spec.build().py()?);
            } else {
                let pb = PyBarrier::new(&b, i, n, pending.clone(), derivatives)?;
                if !pb.has_hessian() {
                    without_hessian.push(pb.name().to_owned());
                }
                built.push(Box::new(pb));
            }
        }
        if built.is_empty() {
            return Err(value_error("barriers: give at least one barrier"));
        }
        let noise_obj = noise.clone();
        let gains_arg = gains.clone();
        let sampling_arg = sampling.to_owned();
        let sampling: SampleRefresh = serde_json::from_value(serde_json::Value::String(
            sampling.to_owned(),
        ))
        .map_err(|_| value_error(format!("sampling `{sampling}` (per-step or per-episode)")))?;
        let defaults = FilterConfig::default();
        let gains = gains
            .unwrap_or_else(|| vec![(1.0, 1.0)])
            .into_iter()
            .map(|(k1, k2)| Gains { k1, k2 })
            .collect();
        let cfg = FilterConfig {
            kind: kind_of(kind)?,
            measure: measure_of(measure, alpha, lam, epsilon, delta, support)?,
            n_samples,
            sampling,
            noise: noise.map_or(defaults.noise.clone(), |n| n.get().law.clone()),
            gains,
            objective: Objective::MinNorm,
            slack_penalty: slack_penalty.unwrap_or(defaults.slack_penalty),
            seed,
            ..defaults
        };
        let kw = PyDict::new(dynamics.py());
        kw.set_item("kind", kind)?;
        kw.set_item("measure", measure)?;
        kw.set_item("alpha", alpha)?;
        kw.set_item("epsilon", epsilon)?;
        kw.set_item("n_samples", n_samples)?;
        kw.set_item("noise", noise_obj)?;
        kw.set_item("gains", gains_arg)?;
        kw.set_item("support", support)?;
        kw.set_item("lam", lam)?;
        kw.set_item("sampling", sampling_arg)?;
        kw.set_item("slack_penalty", slack_penalty)?;
        kw.set_item("seed", seed)?;
        kw.set_item("delta", delta)?;
        kw.set_item("derivatives", derivatives)?;
        let recipe = Recipe::Custom {
            dynamics: dynamics.clone().unbind(),
            barriers: given.unbind(),
            kwargs: kw.unbind(),
        };
        let kind = cfg.kind;
        let built = no_panic(|| Ok(Core::new(cfg, Box::new(model), built)))?;
        // A callback's own exception explains a failure best.
        if let Some(e) = pending.take() {
            return Err(e);
        }
        let needs_hessian = match &built {
            Ok(f) => {
                f.relative_degree() == 2
                    || matches!(kind, FilterKind::HoDrCbfExact | FilterKind::HoDrCbfApprox)
            }
            Err(_) => true,
        };
        if needs_hessian {
            if let Some(name) = without_hessian.first() {
                return Err(value_error(format!(
                    "barrier `{name}` has no method `hessian(x, w)`, which this filter needs (relative degree 2, a high-order kind, or ∇h·g = 0 at the probe states)"
                )));
            }
        }
        Ok(SafetyFilter {
            inner: built.py()?,
            pending,
            out: FilterOutput::default(),
            recipe,
            workers: Workers::default(),
        })
    }

    /// How each derivative of the Python callbacks is obtained: `{"dynamics":
    /// {"jac_f": ...}, "<barrier>": {"gradient": ..., "hessian": ...}}`, each
    /// `user`, `jax`, `complex-step`, `central` or `central-of-gradient` (empty
    /// for a scenario's filter).
    #[getter]
    fn derivatives<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.pending.derivatives(py)
    }

    /// The filter of a scenario's robot and obstacles (`scenario`: a built-in
    /// name, a TOML file, or a dict), of `kind` (default: the scenario's own), with
    /// the QP `objective` `min-norm` (closest to the caller's `u_nom`) or `clf` (the
    /// scenario's CLF-QP, which makes its own nominal); default: the scenario's.
    #[staticmethod]
    #[pyo3(signature = (scenario, *, kind = None, set = None, seed = None, objective = None))]
    fn from_scenario(
        scenario: &Bound<'_, PyAny>,
        kind: Option<&str>,
        set: Option<&Bound<'_, PyAny>>,
        seed: Option<u64>,
        objective: Option<&str>,
    ) -> PyResult<Self> {
        let mut overrides = Overrides::from_py(set)?;
        if let Some(s) = seed {
            overrides.0.push(format!("seed={s}"));
        }
        match objective {
            None => {}
            Some(o @ ("min-norm" | "clf")) => overrides.0.push(format!("qp.objective=\"{o}\"")),
            Some(o) => {
                return Err(value_error(format!(
                    "objective `{o}` (min-norm: closest to your u_nom; clf: the scenario's CLF-QP)"
                )))
            }
        }
        let scn = scenario_of(scenario, &overrides.0)?;
        let kind = match kind {
            Some(k) => kind_of(k)?,
            None => scn.filter.kind,
        };
        SafetyFilter::of_scenario(scenario.py(), scn, kind)
    }

    /// One step: `(u, info)` for state `x` at time `t` (seconds), with the
    /// nominal input `u_nom` (required unless the filter's objective is the CLF)
    /// and, optionally, the caller's noise `samples` instead of the filter's own
    /// draws. `weights=True` adds the risk weights π per obstacle to `info`;
    /// `jacobians=True` adds `info.du_dx` `(m, n)`, `info.du_dunom` `(m, m)`,
    /// `info.du_dtheta` `(m, p)` (θ in the order of `parameter_names`) and
    /// `info.sensitivity_flags` (docs/derivatives.md); `theta=False` skips
    /// `du_dtheta` (None), which is cheaper.
    #[pyo3(signature = (x, u_nom = None, samples = None, *, t = 0.0, weights = false, jacobians = false, theta = true))]
    #[allow(clippy::too_many_arguments)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        u_nom: Option<&Bound<'py, PyAny>>,
        samples: Option<&Bound<'py, PyAny>>,
        t: f64,
        weights: bool,
        jacobians: bool,
        theta: bool,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, StepInfo)> {
        let x = no_panic(|| self.run_step(x, u_nom, samples, t))?;
        let sens = if jacobians {
            let mut s = FilterSensitivity {
                skip_theta: !theta,
                ..FilterSensitivity::default()
            };
            let s = no_panic(|| self.inner.sensitivity_into(&mut s).py().map(|()| s));
            self.raise_pending()?;
            Some(Box::new(s?))
        } else {
            None
        };
        let weights = if weights {
            let j = self.inner.barriers().len();
            let mut all = Vec::with_capacity(j);
            for k in 0..j {
                all.push(self.inner.risk_weights_at(k, &x).py()?);
            }
            self.raise_pending()?;
            Some(all)
        } else {
            None
        };
        let info = StepInfo {
            out: self.out.clone(),
            weights,
            sens,
        };
        Ok((PyArray1::from_slice(py, &self.out.u), info))
    }

    /// One step returning only the input `u` (the lean call of a control loop:
    /// no diagnostics object is built; `last_info` has them on demand). Arguments
    /// as for `step`.
    #[pyo3(signature = (x, u_nom = None, samples = None, *, t = 0.0))]
    fn filter<'py>(
        &mut self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        u_nom: Option<&Bound<'py, PyAny>>,
        samples: Option<&Bound<'py, PyAny>>,
        t: f64,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        no_panic(|| self.run_step(x, u_nom, samples, t))?;
        Ok(PyArray1::from_slice(py, &self.out.u))
    }

    /// The diagnostics of the last step (`step` or `filter`), without weights.
    #[getter]
    fn last_info(&self) -> StepInfo {
        StepInfo {
            out: self.out.clone(),
            weights: None,
            sens: None,
        }
    }

    /// `n` steps at the same `x` and `u_nom`, each timed inside Rust around the
    /// filter's step (ns): the cost of the step without the Python call.
    #[pyo3(signature = (x, u_nom = None, n = 1000))]
    fn time_steps<'py>(
        &mut self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        u_nom: Option<&Bound<'py, PyAny>>,
        n: usize,
    ) -> PyResult<Bound<'py, PyArray1<i64>>> {
        let dim = self.inner.model().state_dim();
        let m = self.inner.model().input_dim();
        let x = vector_of(x, "x", dim)?;
        let u_nom = u_nom.map(|u| vector_of(u, "u_nom", m)).transpose()?;
        let mut times = Vec::with_capacity(n.min(10_000_000));
        for k in 0..n {
            let t0 = Instant::now();
            let r = self
                .inner
                .step_into(k as f64 * 0.01, &x, u_nom.as_deref(), &mut self.out);
            times.push(t0.elapsed().as_nanos() as i64);
            self.raise_pending()?;
            r.py()?;
            if k % 4096 == 4095 {
                py.check_signals()?;
            }
        }
        Ok(PyArray1::from_vec(py, times))
    }

    /// `(R, ∇R, ∇²R)` of obstacle `obstacle` at `x` on the current samples (what
    /// the `dr-cbf` row uses), for checking gradients by finite differences.
    #[pyo3(signature = (x, obstacle = 0))]
    fn risk_at<'py>(
        &mut self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        obstacle: usize,
    ) -> PyResult<(f64, Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let n = self.inner.model().state_dim();
        let x = vector_of(x, "x", n)?;
        let r = self.inner.risk_at(obstacle, &x);
        self.raise_pending()?;
        let (v, g, h) = r.py()?;
        let hess: Vec<f64> = (0..n)
            .flat_map(|i| (0..n).map(move |k| (i, k)))
            .map(|(i, k)| h[(i, k)])
            .collect();
        Ok((
            v,
            array1(py, g.as_slice().to_vec()).into_any(),
            array2(py, hess, n, n)?.into_any(),
        ))
    }

    /// `(U, info)` for B states at once: `x` `(B, n)`, `u_nom` `(B, m)` (None for
    /// the CLF objective), `samples` a `(B, J, N·noise_dim)` array or a list of B
    /// per-row arguments as `step` takes them (None: the filter's own draws), `t`
    /// a scalar or `(B,)` (None: 0). `U` is `(B, m)` float64, `info` a `BatchInfo`.
    ///
    /// Equal bit for bit to `[f.step(x[i], u_nom[i], samples[i], t=t[i]) for i in
    /// range(B)]`, the filter's state afterwards included (sampler position,
    /// `last_info` = the last row's, `counts`): the rows' samples are drawn in row
    /// order from the filter's own sampler, then a scenario filter solves the rows
    /// in parallel with the GIL released on `threads` worker copies (default: the
    /// cores; the answers do not depend on it). A filter over Python callbacks
    /// needs the GIL for each callback and runs the batch sequentially. A bad
    /// array is a ValueError before any step; a failing row raises with `row i`
    /// in the message (or, for a callback's own exception, in a note).
    /// `jacobians=True` adds each row's derivatives, stacked: `info.du_dx`
    /// `(B, m, n)`, `info.du_dunom` `(B, m, m)`, `info.du_dtheta` `(B, m, p)` and
    /// `info.sensitivity_flags` (a list of B dicts), as `step(..., jacobians=True)`;
    /// `theta=False` skips `du_dtheta`.
    #[pyo3(signature = (x, u_nom = None, samples = None, *, t = None, threads = None, jacobians = false, theta = true))]
    #[allow(clippy::too_many_arguments)]
    fn step_batch<'py>(
        &mut self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        u_nom: Option<&Bound<'py, PyAny>>,
        samples: Option<&Bound<'py, PyAny>>,
        t: Option<&Bound<'py, PyAny>>,
        threads: Option<usize>,
        jacobians: bool,
        theta: bool,
    ) -> PyResult<(Bound<'py, PyAny>, crate::batch::BatchInfo)> {
        let zero = 0.0f64.into_pyobject(py)?.into_any();
        let wants = crate::batch::RowWants { jacobians, theta };
        let t = t.unwrap_or(&zero);
        crate::batch::step_batch(self, py, x, u_nom, samples, t, threads, wants)
    }

    /// The names of the parameters θ the Jacobians `du_dtheta` differentiate in,
    /// in their order: `epsilon` (or `lambda`), the gains `k1[o]` (`k2[o]` at
    /// relative degree 2), each obstacle's geometry (`o.centre.x`, `o.radius`, …),
    /// the CLF weights, `slack_penalty` (docs/derivatives.md).
    #[getter]
    fn parameter_names(&self) -> Vec<String> {
        self.inner.parameter_names()
    }
    /// The current values of θ, `(p,)`.
    #[getter]
    fn parameters<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        array1(py, self.inner.parameters())
    }
    /// Sets θ (all `p` values, in the order of `parameter_names`); a bad value
    /// (wrong length, not finite, out of its domain) is a ValueError naming it
    /// and changes nothing.
    fn set_parameters(&mut self, theta: &Bound<'_, PyAny>) -> PyResult<()> {
        let p = self.inner.parameter_names().len();
        let theta = vector_of(theta, "theta", p)?;
        no_panic(|| self.inner.set_parameters(&theta).py())
    }

    /// Steps that needed the relaxed QP and steps that fell back, so far.
    #[getter]
    fn counts(&self) -> (u64, u64) {
        self.inner.counts()
    }

    fn __reduce__<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, pyo3::types::PyTuple>)> {
        crate::pickling::reduce(self, py)
    }

    /// Reseeds the filter's sampler and forgets per-episode samples.
    fn reset(&mut self, seed: u64) {
        self.inner.reset(seed);
    }

    /// The current noise samples of `obstacle` (`N × noise_dim`, flat).
    #[pyo3(signature = (obstacle = 0))]
    fn samples<'py>(
        &self,
        py: Python<'py>,
        obstacle: usize,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let j = self.inner.barriers().len();
        if obstacle >= j {
            return Err(value_error(format!(
                "obstacle = {obstacle}: only {j} obstacles"
            )));
        }
        Ok(array1(py, self.inner.samples(obstacle).to_vec()))
    }

    /// The relative degree of the barriers, derived from the model (1 or 2).
    #[getter]
    fn relative_degree(&self) -> u8 {
        self.inner.relative_degree()
    }
    /// Dimension of the state.
    #[getter]
    fn state_dim(&self) -> usize {
        self.inner.model().state_dim()
    }
    /// Dimension of the input.
    #[getter]
    fn input_dim(&self) -> usize {
        self.inner.model().input_dim()
    }
    /// The filter's kind.
    #[getter]
    fn kind(&self) -> &'static str {
        self.inner.config().kind.as_str()
    }
    /// The QP objective: `min-norm` (closest to `u_nom`) or `clf`.
    #[getter]
    fn objective(&self) -> &'static str {
        match self.inner.config().objective {
            Objective::Clf { .. } => "clf",
            Objective::MinNorm => "min-norm",
        }
    }
    /// Samples per obstacle and step.
    #[getter]
    fn n_samples(&self) -> usize {
        self.inner.config().n_samples
    }
    /// The obstacles' names, in the order of the per-obstacle arrays.
    #[getter]
    fn obstacles(&self) -> Vec<String> {
        self.inner
            .barriers()
            .iter()
            .map(|b| b.name().to_owned())
            .collect()
    }
    /// `(lo, hi)` of the input box.
    #[getter]
    fn input_bounds<'py>(
        &self,
        py: Python<'py>,
    ) -> (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>) {
        let (lo, hi) = self.inner.model().input_bounds();
        (
            array1(py, lo.as_slice().to_vec()),
            array1(py, hi.as_slice().to_vec()),
        )
    }

    fn __repr__(&self) -> String {
        format!(
            "SafetyFilter(kind={:?}, obstacles={:?}, state_dim={}, input_dim={}, relative_degree={})",
            self.kind(),
            self.obstacles(),
            self.state_dim(),
            self.input_dim(),
            self.relative_degree()
        )
    }
}
