"""Derivatives you need not write, for :class:`drcbf.SafetyFilter` over Python
callbacks: ``∂f/∂x`` (and ``∂g/∂x``) of the dynamics, ``∇h`` and ``∇²h`` of a
barrier, by JAX, complex step or central differences. The extension calls
:class:`Dynamics` and :class:`Barrier` once per callback object at
construction; the step then calls the callables they return (docs/python.md,
"Derivatives you need not write").

How each is derived (``derivatives=``):

- ``"jax"``: ``jax.jit(jax.jacfwd(f))``, ``jax.jit(jax.grad(h))``,
  ``jax.jit(jax.hessian(h))`` (fused: one compiled call gives ``f, g, ∂f/∂x`` and
  one gives ``h, ∇h, ∇²h``), in float64 (it turns on ``jax_enable_x64``). Exact up
  to rounding. The callables are traced once: attributes they read are frozen then.
- ``"complex-step"``: ``∂F/∂x_k = Im F(x + i s e_k) / s`` with ``s = 1e-20``: no
  subtraction, so first derivatives are exact to rounding (``O(s²)`` truncation,
  ~1e-16 relative). ``∇²h`` (and ``∂g/∂x``) then by central differences of that
  gradient with step ``ε^(1/3) max(1, |x_k|)`` (~1e-10 relative).
- ``"central"``: ``(F(x + δe_k) − F(x − δe_k)) / 2δ`` with ``δ = ε^(1/3) max(1,
  |x_k|)`` (ε = 2.2e-16, δ ≈ 6e-6: error ``O(δ²)`` + rounding ``ε/δ``, ~1e-10
  relative on smooth functions); ``∇²h`` by the four-point second difference with
  ``δ = ε^(1/4) max(1, |x_k|)`` (~1e-7 relative).
- ``"auto"`` (default): JAX when your code has imported jax and tracing the
  callable succeeds,
  else complex step when the callable takes complex input to complex output and its
  complex-step derivative agrees with central differences at a probe state, else
  central differences.
- ``"none"``: only what you wrote (a missing ``jac_f`` or ``gradient`` is an error,
  as is a missing ``hessian`` where the filter needs one).

Whatever you wrote (``jac_f``, ``gradient``, ``hessian``) wins over a derived one.
"""

from __future__ import annotations

import sys
import warnings
from typing import Any, Callable, Dict, List, Optional

import numpy as np

METHODS = ("auto", "jax", "complex-step", "central", "none")
EPS = float(np.finfo(float).eps)
CS_STEP = 1e-20


def _callable(obj: Any, name: str) -> Optional[Callable[..., Any]]:
    a = getattr(obj, name, None)
    return a if callable(a) else None


_X64_BEFORE: List[bool] = []


def _enable_jax(required: bool) -> Any:
    """jax with float64 on (derivatives to 1e-12 need it), or None. ``auto``
    (``required`` false) uses jax only when your code has imported it already:
    importing it is slow and has side effects (threads; ``os.fork`` warns)."""
    if not required and "jax" not in sys.modules:
        return None
    try:
        import jax
    except Exception:  # noqa: BLE001 - any import failure means "no jax"
        return None
    _X64_BEFORE.append(bool(getattr(jax.config, "jax_enable_x64", False)))
    jax.config.update("jax_enable_x64", True)
    return jax


def _restore_jax(jax: Any) -> None:
    """Puts jax_enable_x64 back after a callable failed to trace."""
    if _X64_BEFORE:
        jax.config.update("jax_enable_x64", _X64_BEFORE.pop())


def _probe(n: int) -> np.ndarray:
    """A generic state for tracing and consistency checks (no symmetric zeros)."""
    return np.linspace(0.31, 0.97, n) if n > 1 else np.array([0.43])


def _quiet(fn: Callable[[], Any]) -> Any:
    """fn() with warnings silenced (a probe must not warn), None on any exception."""
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            return fn()
    except Exception:  # noqa: BLE001 - a callable that cannot take the probe
        return None


# Finite differences and complex step over the state, for F(x) -> array of any shape.
def central_jacobian(F: Callable[[np.ndarray], Any], x: np.ndarray) -> np.ndarray:
    """∂F/∂x by central differences, δ = ε^(1/3) max(1, |x_k|); shape F.shape + (n,)."""
    x = np.asarray(x, dtype=float)
    cols = []
    for k in range(x.size):
        d = EPS ** (1.0 / 3.0) * max(1.0, abs(x[k]))
        xp, xm = x.copy(), x.copy()
        xp[k] += d
        xm[k] -= d
        cols.append((np.asarray(F(xp), dtype=float) - np.asarray(F(xm), dtype=float)) / (2.0 * d))
    return np.stack(cols, axis=-1)


def complex_jacobian(F: Callable[[np.ndarray], Any], x: np.ndarray) -> np.ndarray:
    """∂F/∂x by complex step, s = 1e-20; shape F.shape + (n,)."""
    x = np.asarray(x, dtype=float)
    cols = []
    for k in range(x.size):
        xc = x.astype(complex)
        xc[k] += 1j * CS_STEP
        cols.append(np.imag(np.asarray(F(xc))) / CS_STEP)
    return np.stack(cols, axis=-1)


def central_hessian(h: Callable[[np.ndarray], Any], x: np.ndarray) -> np.ndarray:
    """∇²h by the four-point second difference, δ = ε^(1/4) max(1, |x_k|)."""
    x = np.asarray(x, dtype=float)
    n = x.size
    d = EPS**0.25 * np.maximum(1.0, np.abs(x))
    H = np.empty((n, n))
    for j in range(n):
        for k in range(j, n):
            acc = 0.0
            for sj, sk, c in ((1, 1, 1.0), (1, -1, -1.0), (-1, 1, -1.0), (-1, -1, 1.0)):
                y = x.copy()
                y[j] += sj * d[j]
                y[k] += sk * d[k]
                acc += c * float(h(y))
            H[j, k] = H[k, j] = acc / (4.0 * d[j] * d[k])
    return H


def _complex_ok(F: Callable[[np.ndarray], Any], x0: np.ndarray) -> bool:
    """Whether F takes complex input to complex output consistently: its
    complex-step Jacobian at x0 agrees with central differences (a function through
    abs(), float() or a real-typed buffer fails this)."""

    def check() -> bool:
        xc = x0.astype(complex)
        xc[0] += 1j * CS_STEP
        y = np.asarray(F(xc))
        if not np.iscomplexobj(y):
            return False
        jc = complex_jacobian(F, x0)
        jd = central_jacobian(F, x0)
        return bool(np.all(np.isfinite(jc)) and np.all(np.abs(jc - jd) <= 1e-5 * (1.0 + np.abs(jd))))

    return bool(_quiet(check))


class Dynamics:
    """What the extension calls for a Python dynamics object."""

    def __init__(self, obj: Any, n: int, m: int, method: str) -> None:
        if method not in METHODS:
            raise ValueError(f"derivatives `{method}` (one of {', '.join(METHODS)})")
        f_, g_ = _callable(obj, "f"), _callable(obj, "g")
        if f_ is None or g_ is None:
            raise ValueError(f"dynamics needs a method `{'f' if f_ is None else 'g'}(x)`")
        self.f: Callable[[Any], Any] = f_
        self.g: Callable[[Any], Any] = g_
        user_jac = _callable(obj, "jac_f")
        #: The user's fused x -> (f, g, ∂f/∂x), or None.
        self.eval = _callable(obj, "eval")
        #: JAX's fused x -> concat(f, g.ravel(), (∂f/∂x).ravel()), or None; and
        #: the traceable function it compiles.
        self.flat: Optional[Callable[[Any], Any]] = None
        self.jax_flat: Optional[Callable[[Any], Any]] = None
        #: x -> (n, n, m) array, [i] = ∂g/∂x_i; None: the core's default.
        self.dg_dx: Optional[Callable[[Any], Any]] = None
        self.derivatives: Dict[str, str] = {}
        f, g = self.f, self.g
        x0 = _probe(n)
        if user_jac is not None:
            self.jac_f: Callable[[Any], Any] = user_jac
            self.derivatives["jac_f"] = "user"
            return
        if method == "none":
            raise ValueError("dynamics needs a method `jac_f(x)`")
        if method in ("auto", "jax") and self._try_jax(
            f, g, x0, user_eval=self.eval is not None, required=method == "jax"
        ):
            return
        if method == "jax":
            raise ValueError("derivatives = \"jax\": jax is not importable or f, g do not trace")
        if method in ("auto", "complex-step") and _complex_ok(f, x0):
            self.jac_f = lambda x: complex_jacobian(f, x)
            self.derivatives["jac_f"] = "complex-step"
            if _complex_ok(g, x0):
                self.dg_dx = lambda x: np.moveaxis(complex_jacobian(g, x), -1, 0)
                self.derivatives["dg_dx"] = "complex-step"
        elif method == "complex-step":
            raise ValueError("derivatives = \"complex-step\": f does not map complex input to complex output")
        else:
            self.jac_f = lambda x: central_jacobian(f, x)
            self.derivatives["jac_f"] = "central"

    def _try_jax(self, f: Any, g: Any, x0: np.ndarray, user_eval: bool, required: bool) -> bool:
        jax = _enable_jax(required)
        if jax is None:
            return False
        jnp = jax.numpy

        def flat(x: Any) -> Any:
            jf = jax.jacfwd(f)(x)
            return jnp.concatenate([jnp.ravel(f(x)), jnp.ravel(g(x)), jnp.ravel(jf)])

        fused = jax.jit(flat)
        self.jax_flat = flat
        jac = jax.jit(jax.jacfwd(f))
        dg = jax.jit(lambda x: jnp.moveaxis(jax.jacfwd(g)(x), -1, 0))
        if _quiet(lambda: np.asarray(fused(x0))) is None or _quiet(lambda: np.asarray(dg(x0))) is None:
            _restore_jax(jax)
            return False
        self.jac_f = lambda x: np.asarray(jac(x))
        self.derivatives["jac_f"] = "jax"
        self.dg_dx = lambda x: np.asarray(dg(x))
        self.derivatives["dg_dx"] = "jax"
        if not user_eval:
            self.flat = lambda x: np.asarray(fused(x))
        return True


class Barrier:
    """What the extension calls for a Python barrier: scalar value/gradient/hessian
    (x, w), optionally a fused (x, w) -> (h, ∇h, ∇²h) and vectorised forms over the
    samples W (N, noise_dim)."""

    def __init__(self, obj: Any, index: int, n: int, noise_dim: int, method: str) -> None:
        if method not in METHODS:
            raise ValueError(f"derivatives `{method}` (one of {', '.join(METHODS)})")
        value = _callable(obj, "value")
        if value is None:
            if callable(obj) and not hasattr(obj, "gradient"):
                value = obj
            else:
                raise ValueError(f"barrier {index} needs a method `value(x, w)`")
        self.vectorized = bool(getattr(obj, "vectorized", False))
        gradient, hessian = _callable(obj, "gradient"), _callable(obj, "hessian")
        self.derivatives: Dict[str, str] = {}
        #: JAX's (x, w) -> concat(h, ∇h, (∇²h).ravel()) in one call, or None; and
        #: the traceable function it compiles.
        self.flat: Optional[Callable[..., Any]] = None
        self.jax_flat: Optional[Callable[..., Any]] = None
        #: (x, W) -> (N,), (N, n), (N, n, n), or None (the extension loops).
        self.values: Optional[Callable[..., Any]] = None
        self.gradients: Optional[Callable[..., Any]] = None
        self.hessians: Optional[Callable[..., Any]] = None
        x0, w0 = _probe(n), np.zeros(noise_dim)
        scalar_value = value
        if self.vectorized:
            self.values, self.gradients, self.hessians = value, gradient, hessian
            v = value

            def scalar_value(x: Any, w: Any) -> Any:
                return np.asarray(v(x, np.reshape(w, (1, -1))))[0]

        if method == "none" and gradient is None:
            raise ValueError(f"barrier {index} needs a method `gradient(x, w)` (derivatives = \"none\")")
        self.value = value if not self.vectorized else scalar_value
        self.gradient: Optional[Callable[..., Any]] = None
        self.hessian: Optional[Callable[..., Any]] = None
        if self.vectorized:
            if gradient is not None:
                self.gradient = lambda x, w: np.asarray(gradient(x, np.reshape(w, (1, -1))))[0]
            if hessian is not None:
                self.hessian = lambda x, w: np.asarray(hessian(x, np.reshape(w, (1, -1))))[0]
        else:
            self.gradient, self.hessian = gradient, hessian
        if gradient is not None:
            self.derivatives["gradient"] = "user"
        if hessian is not None:
            self.derivatives["hessian"] = "user"
        if method == "none" or (gradient is not None and hessian is not None):
            return
        h = scalar_value
        if method in ("auto", "jax") and self._try_jax(value, x0, w0, gradient, hessian, method == "jax"):
            return
        if method == "jax":
            raise ValueError(f"barrier {index}: derivatives = \"jax\": jax is not importable or h does not trace")
        use_cs = method in ("auto", "complex-step") and _complex_ok(lambda x: h(x, w0), x0)
        if method == "complex-step" and not use_cs:
            raise ValueError(
                f"barrier {index}: derivatives = \"complex-step\": h does not map complex input to complex output"
            )
        if self.gradient is None:
            if use_cs:
                self.gradient = lambda x, w: complex_jacobian(lambda y: h(y, w), x)
                self.derivatives["gradient"] = "complex-step"
            else:
                self.gradient = lambda x, w: central_jacobian(lambda y: h(y, w), x)
                self.derivatives["gradient"] = "central"
        if self.hessian is None:
            grad = self.gradient
            if self.derivatives["gradient"] == "central":
                self.hessian = lambda x, w: central_hessian(lambda y: h(y, w), x)
                self.derivatives["hessian"] = "central"
            else:
                # Central differences of an exact (user) or complex-step gradient.
                self.hessian = lambda x, w: _sym(central_jacobian(lambda y: grad(y, w), x))
                self.derivatives["hessian"] = "central-of-gradient"

    def _try_jax(
        self, value: Any, x0: np.ndarray, w0: np.ndarray, gradient: Any, hessian: Any, required: bool
    ) -> bool:
        jax = _enable_jax(required)
        if jax is None:
            return False
        jnp = jax.numpy
        vec = self.vectorized

        def h(x: Any, w: Any) -> Any:
            return jnp.reshape(value(x, jnp.reshape(w, (1, -1)) if vec else w), ())

        grad, hess = jax.grad(h), jax.hessian(h)

        def flat(x: Any, w: Any) -> Any:
            return jnp.concatenate([jnp.reshape(h(x, w), (1,)), grad(x, w), jnp.ravel(hess(x, w))])

        fused = jax.jit(flat)
        if _quiet(lambda: np.asarray(fused(x0, w0))) is None:
            _restore_jax(jax)
            return False
        jg, jh = jax.jit(grad), jax.jit(hess)
        if gradient is None:
            self.gradient = lambda x, w: np.asarray(jg(x, w))
            self.derivatives["gradient"] = "jax"
        if hessian is None:
            self.hessian = lambda x, w: np.asarray(jh(x, w))
            self.derivatives["hessian"] = "jax"
        if gradient is None and hessian is None:
            self.flat = lambda x, w: np.asarray(fused(x, w))
            self.jax_flat = flat
            vals = jax.jit(jax.vmap(h, in_axes=(None, 0)))
            grads = jax.jit(jax.vmap(grad, in_axes=(None, 0)))
            hesss = jax.jit(jax.vmap(hess, in_axes=(None, 0)))
            self.values = lambda x, W: np.asarray(vals(x, W))
            self.gradients = lambda x, W: np.asarray(grads(x, W))
            self.hessians = lambda x, W: np.asarray(hesss(x, W))
        return True


def joint_step(dynamics: Dynamics, barriers: List[Barrier], noise_dims: List[int]) -> Any:
    """One compiled call per step for JAX dynamics and JAX barriers together:
    x -> concat(f, g, ∂f/∂x, then per barrier h, ∇h, ∇²h at w = 0), or None."""
    jax = sys.modules.get("jax")
    dflat = dynamics.jax_flat
    bflats = [b.jax_flat for b in barriers]
    if jax is None or dflat is None or not bflats or any(b is None for b in bflats):
        return None
    jnp = jax.numpy

    def step(x: Any) -> Any:
        parts = [dflat(x)]
        for b, d in zip(bflats, noise_dims):
            parts.append(b(x, jnp.zeros(d, dtype=jnp.float64)))  # type: ignore[misc]
        return jnp.concatenate(parts)

    compiled = jax.jit(step)
    return lambda x: np.asarray(compiled(x))


def _sym(H: np.ndarray) -> np.ndarray:
    return 0.5 * (H + H.T)


