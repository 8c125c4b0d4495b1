//! The caller's own dynamics and barriers, written in Python, behind the core's
//! `ControlAffine` and `Barrier` traits.
//!
//! The traits return plain values, so an exception raised by a callback (or a
//! result of the wrong shape) is kept aside, the call answers NaN — which the
//! filter refuses as non-finite — and the step raises the kept exception itself.
//!
//! Derivatives the caller did not write (`∂f/∂x`, `∂g/∂x`, `∇h`, `∇²h`) come from
//! `drcbf._derive` (JAX, complex step or central differences, chosen at
//! construction). What a step costs is the number of calls into Python, so:
//! - within one step (from the dynamics' evaluation, which starts it, to the next)
//!   a barrier answers a repeated `(x, w)` from its last call (the filter asks for
//!   `h(x, 0)`, `∇h(x, 0)`, `∇²h(x, 0)` in several places); the callbacks are taken
//!   to be pure functions;
//! - a JAX-derived barrier gives `h, ∇h, ∇²h` in one compiled call, JAX-derived
//!   dynamics `f, g, ∂f/∂x` in one, and a user's `eval(x) -> (f, g, jac_f)` is one;
//! - a vectorised barrier (`vectorized = True`, or JAX-derived) gets all N samples
//!   `W` (N, noise_dim) in one call where the filter needs every sample;
//! - the state array handed to Python is reused while its contents equal the next
//!   state (it is never written: a changed state is a new array).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use nalgebra::{DMatrix, DVector};
use numpy::{PyArray1, PyArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use drcbf_core::barrier::{Barrier, NoiseEntry};
use drcbf_core::dynamics::ControlAffine;

use crate::arrays::vector;
use crate::callargs::{bits_eq, helper, optional, read_into, report_of, Arg};

/// What the Python callbacks of one filter share: the first exception one raised
/// since the last [`Pending::take`], the step counter (the dynamics' evaluation
/// starts a step and ends the barriers' memo of the last one) and the report of
/// how each derivative is obtained.
#[derive(Clone, Default)]
pub(crate) struct Pending {
    err: Arc<Mutex<Option<PyErr>>>,
    epoch: Arc<AtomicU64>,
    report: Arc<Mutex<Vec<Report>>>,
    /// The JAX-derived barriers (helper, memo, noise_dim), for the joint call.
    jax_barriers: Arc<Mutex<Vec<JaxBarrier>>>,
}

/// A callback's name and its `(derivative, method)` pairs.
type Report = (String, Vec<(String, String)>);

/// A step, the state, and `∂g/∂x_i` for every i (`[i][r][c]`, row-major).
type DgMemo = (u64, Vec<f64>, Vec<f64>);

/// A JAX-derived barrier as the dynamics' joint call sees it.
struct JaxBarrier {
    helper: Py<PyAny>,
    memo: Arc<Mutex<Memo>>,
    noise_dim: usize,
}

/// One compiled call per step giving `f, g, ∂f/∂x` and every JAX barrier's `h, ∇h,
/// ∇²h` at `(x, 0)` (`drcbf._derive.joint_step`).
struct Joint {
    call: Py<PyAny>,
    memos: Vec<(Arc<Mutex<Memo>>, usize)>,
    buf: Vec<f64>,
}

impl Pending {
    fn keep(&self, e: PyErr) {
        if let Ok(mut slot) = self.err.lock() {
            slot.get_or_insert(e);
        }
    }

    /// The kept exception, if any (and forgets it).
    pub(crate) fn take(&self) -> Option<PyErr> {
        self.err.lock().ok().and_then(|mut s| s.take())
    }

    fn epoch(&self) -> u64 {
        self.epoch.load(Ordering::Relaxed)
    }

    fn next_step(&self) {
        self.epoch.fetch_add(1, Ordering::Relaxed);
    }

    fn report(&self, who: &str, derivatives: Vec<(String, String)>) {
        if let Ok(mut r) = self.report.lock() {
            r.push((who.to_owned(), derivatives));
        }
    }

    /// `{callback: {derivative: method}}`: `dynamics` and each Python barrier's
    /// name, each derivative `user`, `jax`, `complex-step`, `central` or
    /// `central-of-gradient`.
    pub(crate) fn derivatives<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let out = PyDict::new(py);
        if let Ok(r) = self.report.lock() {
            for (who, items) in r.iter() {
                let d = PyDict::new(py);
                for (k, v) in items {
                    d.set_item(k, v)?;
                }
                out.set_item(who, d)?;
            }
        }
        Ok(out)
    }
}

/// `ẋ = f(x) + g(x) u` from a Python object with `f(x)`, `g(x)` and (unless
/// derived) `jac_f(x)`, and the input box read once at construction.
pub(crate) struct PyDynamics {
    f: Py<PyAny>,
    g: Py<PyAny>,
    jac_f: Py<PyAny>,
    /// The user's `eval(x) -> (f, g, jac_f)`.
    eval: Option<Py<PyAny>>,
    /// JAX's `x -> concat(f, g.ravel(), jac_f.ravel())`.
    flat: Option<Py<PyAny>>,
    /// `x -> (n, n, m)`, `[i] = ∂g/∂x_i`.
    dg_dx: Option<Py<PyAny>>,
    dg_exact: bool,
    /// The last `∂g/∂x` (all i) and its state and step.
    dg_memo: Mutex<Option<DgMemo>>,
    n: usize,
    m: usize,
    lo: Vec<f64>,
    hi: Vec<f64>,
    arg: Arg,
    buf: Mutex<Vec<f64>>,
    helper: Py<PyAny>,
    /// Built at the first step (the barriers are registered by then); `None`
    /// inside: no joint call.
    joint: Mutex<Option<Option<Joint>>>,
    pending: Pending,
}

impl PyDynamics {
    /// Reads `state_dim`, `input_dim` and `input_bounds` (attributes or methods);
    /// `derivatives` picks how a missing `jac_f` is derived (`drcbf._derive`).
    pub(crate) fn new(
        obj: &Bound<'_, PyAny>,
        pending: Pending,
        derivatives: &str,
    ) -> PyResult<Self> {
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
        let required: &[&str] = if derivatives == "none" {
            &["f", "g", "jac_f"]
        } else {
            &["f", "g"]
        };
        for method in required {
            if !obj.getattr(*method).is_ok_and(|a| a.is_callable()) {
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
        let h = helper(obj.py(), "Dynamics", (obj, n, m, derivatives))?;
        let report = report_of(&h)?;
        let dg_exact = report.iter().any(|(k, v)| k == "dg_dx" && v == "jax");
        pending.report("dynamics", report);
        Ok(Self {
            f: h.getattr("f")?.unbind(),
            g: h.getattr("g")?.unbind(),
            jac_f: h.getattr("jac_f")?.unbind(),
            eval: optional(&h, "eval")?,
            flat: optional(&h, "flat")?,
            dg_dx: optional(&h, "dg_dx")?,
            dg_exact,
            dg_memo: Mutex::new(None),
            n,
            m,
            lo,
            hi,
            arg: Arg::default(),
            buf: Mutex::new(vec![0.0; n + n * m + n * n]),
            helper: h.unbind(),
            joint: Mutex::new(None),
            pending,
        })
    }

    /// The joint call of JAX dynamics and JAX barriers, if both are.
    fn build_joint(&self) -> Option<Joint> {
        self.flat.as_ref()?;
        let reg = self.pending.jax_barriers.lock().ok()?;
        if reg.is_empty() {
            return None;
        }
        Python::attach(|py| -> Option<Joint> {
            let helpers: Vec<Bound<'_, PyAny>> =
                reg.iter().map(|b| b.helper.bind(py).clone()).collect();
            let dims: Vec<usize> = reg.iter().map(|b| b.noise_dim).collect();
            let call = py
                .import("drcbf._derive")
                .and_then(|m| m.getattr("joint_step"))
                .and_then(|f| f.call1((self.helper.bind(py), helpers, dims)))
                .ok()?;
            if call.is_none() {
                return None;
            }
            let (n, m) = (self.n, self.m);
            let len = n + n * m + n * n + reg.len() * (1 + n + n * n);
            Some(Joint {
                call: call.unbind(),
                memos: reg.iter().map(|b| (b.memo.clone(), b.noise_dim)).collect(),
                buf: vec![0.0; len],
            })
        })
    }

    /// The step's one joint call, when there is one: fills `f`, `g`, `jf` and the
    /// barriers' memos; false without one.
    fn joint_into(
        &self,
        x: &[f64],
        f: &mut DVector<f64>,
        g: &mut DMatrix<f64>,
        jf: &mut DMatrix<f64>,
    ) -> bool {
        let Ok(mut slot) = self.joint.lock() else {
            return false;
        };
        if slot.is_none() {
            *slot = Some(self.build_joint());
        }
        let Some(Some(joint)) = slot.as_mut() else {
            return false;
        };
        let (n, m) = (self.n, self.m);
        let len = joint.buf.len();
        self.call_into(
            &joint.call,
            "f, g, jac_f and the barriers (jax)",
            x,
            &[len],
            &mut joint.buf,
        );
        let buf = &joint.buf;
        f.copy_from_slice(&buf[..n]);
        for r in 0..n {
            for c in 0..m {
                g[(r, c)] = buf[n + r * m + c];
            }
            for c in 0..n {
                jf[(r, c)] = buf[n + n * m + r * n + c];
            }
        }
        let epoch = self.pending.epoch();
        let mut at = n + n * m + n * n;
        for (memo, d) in &joint.memos {
            if let Ok(mut mm) = memo.lock() {
                mm.epoch = epoch;
                mm.x.clear();
                mm.x.extend_from_slice(x);
                mm.w.clear();
                mm.w.resize(*d, 0.0);
                mm.value = Some(buf[at]);
                mm.grad = Some(buf[at + 1..at + 1 + n].to_vec());
                mm.hess = Some(buf[at + 1 + n..at + 1 + n + n * n].to_vec());
            }
            at += 1 + n + n * n;
        }
        true
    }

    /// `call(x)` read as `shape` into `out`, or NaN (the error kept).
    fn call_into(&self, call: &Py<PyAny>, what: &str, x: &[f64], shape: &[usize], out: &mut [f64]) {
        let r = Python::attach(|py| -> PyResult<()> {
            let res = call.bind(py).call1((self.arg.get(py, x),))?;
            read_into(&res, what, shape, out)
        });
        if let Err(e) = r {
            self.pending.keep(e);
            out.fill(f64::NAN);
        }
    }

    /// The user's `eval(x)`: a tuple `(f, g, jac_f)` into `out` (f, then g and
    /// jac_f row-major).
    fn call_eval(&self, eval: &Py<PyAny>, x: &[f64], out: &mut [f64]) {
        let (n, m) = (self.n, self.m);
        let r = Python::attach(|py| -> PyResult<()> {
            let res = eval.bind(py).call1((self.arg.get(py, x),))?;
            let (f, g, j): (Bound<'_, PyAny>, Bound<'_, PyAny>, Bound<'_, PyAny>) =
                res.extract().map_err(|_| {
                    PyTypeError::new_err("eval() must return a tuple (f, g, jac_f)")
                })?;
            let (of, rest) = out.split_at_mut(n);
            let (og, oj) = rest.split_at_mut(n * m);
            read_into(&f, "eval()[0]", &[n], of)?;
            read_into(&g, "eval()[1]", &[n, m], og)?;
            read_into(&j, "eval()[2]", &[n, n], oj)
        });
        if let Err(e) = r {
            self.pending.keep(e);
            out.fill(f64::NAN);
        }
    }

    fn matrix_of(
        &self,
        call: &Py<PyAny>,
        what: &str,
        x: &[f64],
        rows: usize,
        cols: usize,
    ) -> DMatrix<f64> {
        let mut v = vec![0.0; rows * cols];
        self.call_into(call, what, x, &[rows, cols], &mut v);
        DMatrix::from_row_slice(rows, cols, &v)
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
        let mut v = vec![0.0; self.n];
        self.call_into(&self.f, "f()", x.as_slice(), &[self.n], &mut v);
        DVector::from_vec(v)
    }
    fn g(&self, x: &DVector<f64>) -> DMatrix<f64> {
        self.matrix_of(&self.g, "g()", x.as_slice(), self.n, self.m)
    }
    fn jac_f(&self, x: &DVector<f64>) -> DMatrix<f64> {
        self.matrix_of(&self.jac_f, "jac_f()", x.as_slice(), self.n, self.n)
    }
    fn input_bounds(&self) -> (DVector<f64>, DVector<f64>) {
        (
            DVector::from_vec(self.lo.clone()),
            DVector::from_vec(self.hi.clone()),
        )
    }
    fn input_bounds_at(&self, _x: &DVector<f64>, lo: &mut DVector<f64>, hi: &mut DVector<f64>) {
        lo.copy_from_slice(&self.lo);
        hi.copy_from_slice(&self.hi);
    }
    fn eval_into(
        &self,
        x: &DVector<f64>,
        f: &mut DVector<f64>,
        g: &mut DMatrix<f64>,
        jf: &mut DMatrix<f64>,
    ) {
        // A new step: the barriers' memo of the last one is void.
        self.pending.next_step();
        if self.joint_into(x.as_slice(), f, g, jf) {
            return;
        }
        let (n, m) = (self.n, self.m);
        let fused = if let Some(flat) = &self.flat {
            Some((flat, true))
        } else {
            self.eval.as_ref().map(|e| (e, false))
        };
        let Some((call, is_flat)) = fused else {
            f.copy_from(&ControlAffine::f(self, x));
            g.copy_from(&ControlAffine::g(self, x));
            jf.copy_from(&ControlAffine::jac_f(self, x));
            return;
        };
        let Ok(mut buf) = self.buf.lock() else {
            f.fill(f64::NAN);
            return;
        };
        if is_flat {
            self.call_into(
                call,
                "f, g, jac_f (jax)",
                x.as_slice(),
                &[n + n * m + n * n],
                &mut buf,
            );
        } else {
            self.call_eval(call, x.as_slice(), &mut buf);
        }
        f.copy_from_slice(&buf[..n]);
        for r in 0..n {
            for c in 0..m {
                g[(r, c)] = buf[n + r * m + c];
            }
            for c in 0..n {
                jf[(r, c)] = buf[n + n * m + r * n + c];
            }
        }
    }
    fn dg_dx_into(&self, x: &DVector<f64>, i: usize, dg: &mut DMatrix<f64>) {
        let (n, m) = (self.n, self.m);
        let Some(call) = &self.dg_dx else {
            // The trait's default: central differences of g.
            let h = f64::EPSILON.cbrt() * x[i].abs().max(1.0);
            let mut xp = x.clone();
            xp[i] = x[i] + h;
            let gp = ControlAffine::g(self, &xp);
            xp[i] = x[i] - h;
            let gm = ControlAffine::g(self, &xp);
            dg.copy_from(&((gp - gm) / (2.0 * h)));
            return;
        };
        let epoch = self.pending.epoch();
        let Ok(mut memo) = self.dg_memo.lock() else {
            dg.fill(f64::NAN);
            return;
        };
        let fresh = memo
            .as_ref()
            .is_some_and(|(e, mx, _)| *e == epoch && bits_eq(mx, x.as_slice()));
        if !fresh {
            let mut all = vec![0.0; n * n * m];
            self.call_into(call, "dg_dx (derived)", x.as_slice(), &[n, n, m], &mut all);
            *memo = Some((epoch, x.as_slice().to_vec(), all));
        }
        if let Some((_, _, all)) = memo.as_ref() {
            for r in 0..n {
                for c in 0..m {
                    dg[(r, c)] = all[i * n * m + r * m + c];
                }
            }
        }
    }
    fn dg_dx_exact(&self) -> bool {
        self.dg_exact
    }
}

/// The last `(x, w)` a barrier was asked at in this step, and what it answered.
#[derive(Default)]
struct Memo {
    epoch: u64,
    x: Vec<f64>,
    w: Vec<f64>,
    value: Option<f64>,
    grad: Option<Vec<f64>>,
    hess: Option<Vec<f64>>,
}

/// `h(x, w)` (safe while `h ≤ 0`) from a Python object with `value(x, w)` (or a
/// plain callable `h(x, w)`), and `gradient(x, w)` (∂h/∂x), `hessian(x, w)`
/// (∂²h/∂x²) where written (else derived), `name`, `noise_dim`, `noise_entry` and
/// `vectorized`.
pub(crate) struct PyBarrier {
    value: Py<PyAny>,
    gradient: Option<Py<PyAny>>,
    hessian: Option<Py<PyAny>>,
    /// JAX's `(x, w) -> concat(h, ∇h, ∇²h.ravel())`.
    flat: Option<Py<PyAny>>,
    values: Option<Py<PyAny>>,
    gradients: Option<Py<PyAny>>,
    name: String,
    noise_dim: usize,
    n: usize,
    entry: NoiseEntry,
    memo: Arc<Mutex<Memo>>,
    arg: Arg,
    warg: Arg,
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
    /// Whether it has a Hessian (written or derived).
    pub(crate) fn has_hessian(&self) -> bool {
        self.hessian.is_some()
    }

    /// Reads `name` (default `barrier_J`), `noise_dim` (default 1) and
    /// `noise_entry` (`"additive"`, the default: `h(x, w) = h(x, 0) + w`; or
    /// `"general"`); `derivatives` picks how missing derivatives are derived.
    pub(crate) fn new(
        obj: &Bound<'_, PyAny>,
        index: usize,
        state_dim: usize,
        pending: Pending,
        derivatives: &str,
    ) -> PyResult<Self> {
        let has = |m: &str| obj.getattr(m).is_ok_and(|a| a.is_callable());
        if !has("value") && (has("gradient") || !obj.is_callable()) {
            return Err(PyValueError::new_err(format!(
                "barrier {index} needs a method `value(x, w)`"
            )));
        }
        if derivatives == "none" && !has("gradient") {
            return Err(PyValueError::new_err(format!(
                "barrier {index} needs a method `gradient(x, w)`"
            )));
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
        let h = helper(
            obj.py(),
            "Barrier",
            (obj, index, state_dim, noise_dim, derivatives),
        )?;
        pending.report(&name, report_of(&h)?);
        let memo = Arc::new(Mutex::new(Memo::default()));
        if !h.getattr("jax_flat")?.is_none() {
            if let Ok(mut reg) = pending.jax_barriers.lock() {
                reg.push(JaxBarrier {
                    helper: h.clone().unbind(),
                    memo: memo.clone(),
                    noise_dim,
                });
            }
        }
        Ok(Self {
            value: h.getattr("value")?.unbind(),
            gradient: optional(&h, "gradient")?,
            hessian: optional(&h, "hessian")?,
            flat: optional(&h, "flat")?,
            values: optional(&h, "values")?,
            gradients: optional(&h, "gradients")?,
            name,
            noise_dim,
            n: state_dim,
            entry,
            memo,
            arg: Arg::default(),
            warg: Arg::default(),
            pending,
        })
    }

    /// The memo's answer at `(x, w)` in this step, if any (`pick` reads it).
    fn memo<T>(&self, x: &[f64], w: &[f64], pick: impl FnOnce(&Memo) -> Option<T>) -> Option<T> {
        let m = self.memo.lock().ok()?;
        if m.epoch == self.pending.epoch() && bits_eq(&m.x, x) && bits_eq(&m.w, w) {
            pick(&m)
        } else {
            None
        }
    }

    /// Stores into the memo at `(x, w)` (resetting it for a new point).
    fn remember(&self, x: &[f64], w: &[f64], put: impl FnOnce(&mut Memo)) {
        let Ok(mut m) = self.memo.lock() else { return };
        let epoch = self.pending.epoch();
        if !(m.epoch == epoch && bits_eq(&m.x, x) && bits_eq(&m.w, w)) {
            m.epoch = epoch;
            m.x.clear();
            m.x.extend_from_slice(x);
            m.w.clear();
            m.w.extend_from_slice(w);
            m.value = None;
            m.grad = None;
            m.hess = None;
        }
        put(&mut m);
    }

    /// JAX's fused `h, ∇h, ∇²h` at `(x, w)` into the memo.
    fn fused(&self, flat: &Py<PyAny>, x: &[f64], w: &[f64]) {
        let n = self.n;
        let mut out = vec![0.0; 1 + n + n * n];
        let r = Python::attach(|py| -> PyResult<()> {
            let res = flat
                .bind(py)
                .call1((self.arg.get(py, x), self.warg.get(py, w)))?;
            read_into(&res, "h, ∇h, ∇²h (jax)", &[1 + n + n * n], &mut out)
        });
        if let Err(e) = r {
            self.pending.keep(e);
            out.fill(f64::NAN);
        }
        self.remember(x, w, |m| {
            m.value = Some(out[0]);
            m.grad = Some(out[1..1 + n].to_vec());
            m.hess = Some(out[1 + n..].to_vec());
        });
    }

    /// `method(x, w)` read as `shape` into `out`, or NaN (the error kept).
    fn call_into(
        &self,
        call: &Py<PyAny>,
        what: &str,
        x: &[f64],
        w: &[f64],
        shape: &[usize],
        out: &mut [f64],
    ) {
        let r = Python::attach(|py| -> PyResult<()> {
            let res = call
                .bind(py)
                .call1((self.arg.get(py, x), self.warg.get(py, w)))?;
            read_into(&res, what, shape, out)
        });
        if let Err(e) = r {
            self.pending.keep(e);
            out.fill(f64::NAN);
        }
    }

    /// `call(x, W)` over all samples (W of shape (N, noise_dim)) read as `shape`.
    fn call_batch(
        &self,
        call: &Py<PyAny>,
        what: &str,
        x: &[f64],
        ws: &[f64],
        shape: &[usize],
        out: &mut [f64],
    ) {
        let (d, ns) = (self.noise_dim, shape[0]);
        let r = Python::attach(|py| -> PyResult<()> {
            let w = PyArray1::from_slice(py, ws).reshape([ns, d])?;
            let res = call.bind(py).call1((self.arg.get(py, x), w))?;
            read_into(&res, what, shape, out)
        });
        if let Err(e) = r {
            self.pending.keep(e);
            out.fill(f64::NAN);
        }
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
        if let Some(v) = self.memo(x, w, |m| m.value) {
            return v;
        }
        if let Some(flat) = &self.flat {
            self.fused(flat, x, w);
            return self.memo(x, w, |m| m.value).unwrap_or(f64::NAN);
        }
        let r = Python::attach(|py| -> PyResult<f64> {
            let res = self
                .value
                .bind(py)
                .call1((self.arg.get(py, x), self.warg.get(py, w)))?;
            res.extract::<f64>().map_err(|_| {
                PyTypeError::new_err(format!(
                    "value()'s result must be a real number, got {}",
                    res.get_type()
                        .name()
                        .map_or_else(|_| "?".to_owned(), |n| n.to_string())
                ))
            })
        });
        let v = r.unwrap_or_else(|e| {
            self.pending.keep(e);
            f64::NAN
        });
        self.remember(x, w, |m| m.value = Some(v));
        v
    }
    fn gradient(&self, x: &[f64], w: &[f64], grad: &mut [f64]) {
        if self
            .memo(x, w, |m| m.grad.as_ref().map(|g| grad.copy_from_slice(g)))
            .is_some()
        {
            return;
        }
        if let Some(flat) = &self.flat {
            self.fused(flat, x, w);
            if self
                .memo(x, w, |m| m.grad.as_ref().map(|g| grad.copy_from_slice(g)))
                .is_none()
            {
                grad.fill(f64::NAN);
            }
            return;
        }
        match &self.gradient {
            Some(call) => self.call_into(call, "gradient()", x, w, &[self.n], grad),
            None => grad.fill(f64::NAN),
        }
        self.remember(x, w, |m| m.grad = Some(grad.to_vec()));
    }
    fn hessian(&self, x: &[f64], w: &[f64], hess: &mut [f64]) {
        if self
            .memo(x, w, |m| m.hess.as_ref().map(|h| hess.copy_from_slice(h)))
            .is_some()
        {
            return;
        }
        if let Some(flat) = &self.flat {
            self.fused(flat, x, w);
            if self
                .memo(x, w, |m| m.hess.as_ref().map(|h| hess.copy_from_slice(h)))
                .is_none()
            {
                hess.fill(f64::NAN);
            }
            return;
        }
        let n = self.n;
        match &self.hessian {
            Some(call) => self.call_into(call, "hessian()", x, w, &[n, n], hess),
            // Unused by first-order rows; `SafetyFilter::new` refuses a barrier
            // without one where the filter needs it (relative degree 2).
            None => hess.fill(0.0),
        }
        self.remember(x, w, |m| m.hess = Some(hess.to_vec()));
    }
    fn noise_entry(&self, _x: &[f64]) -> NoiseEntry {
        self.entry
    }
    fn values_into(&self, x: &[f64], ws: &[f64], out: &mut [f64]) {
        match &self.values {
            Some(call) => self.call_batch(call, "value() (vectorised)", x, ws, &[out.len()], out),
            None => {
                let d = self.noise_dim;
                for (o, w) in out.iter_mut().zip(ws.chunks_exact(d)) {
                    *o = self.value(x, w);
                }
            }
        }
    }
    fn gradients_into(&self, x: &[f64], ws: &[f64], out: &mut [f64]) {
        let (d, n) = (self.noise_dim, self.n);
        match &self.gradients {
            Some(call) => {
                let ns = out.len() / n.max(1);
                self.call_batch(call, "gradient() (vectorised)", x, ws, &[ns, n], out);
            }
            None => {
                for (o, w) in out.chunks_exact_mut(n.max(1)).zip(ws.chunks_exact(d)) {
                    self.gradient(x, w, o);
                }
            }
        }
    }
    fn batched(&self) -> bool {
        self.gradients.is_some()
    }
}
