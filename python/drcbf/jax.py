"""The safety filter and the risk measures as differentiable JAX functions.

    import jax, jax.numpy as jnp
    jax.config.update("jax_enable_x64", True)      # drcbf computes in float64
    import drcbf, drcbf.jax

    f = drcbf.SafetyFilter.from_scenario("dubins", kind="dr-cbf", objective="min-norm")
    layer = drcbf.jax.filter_layer(f, samples=S)     # S: fixed noise, one row per obstacle
    u = layer(x, u_nom, theta)                       # = f.step(x, u_nom, samples=S) at θ
    jax.grad(lambda th: loss(layer(x, u_nom, th)))(theta)

Both functions call the Rust engine on the host through ``jax.pure_callback``, so
they work eagerly and under ``jax.jit``; ``jax.vmap`` (and an explicit leading
batch axis) becomes **one** batched call (``SafetyFilter.step_batch``,
``drcbf.risk`` on a 2-D array). Derivatives are ``jax.custom_vjp`` rules: the
forward pass asks the engine for the exact Jacobians of the filtered input
(``∂u/∂x``, ``∂u/∂u_nom``, ``∂u/∂θ``; docs/derivatives.md says how they are
defined) and keeps them as residuals; the backward pass contracts the cotangent
with them. Forward-mode (``jax.jvp``, ``jax.jacfwd``) is not defined, as for any
``custom_vjp`` function: use ``jax.jacrev``.

The filter's parameters θ are ``f.parameter_names`` (``epsilon``, ``k1[obstacle]``,
obstacle geometry, …); the layer sets them for its call and restores the
filter's own afterwards. The noise samples are data, held fixed: no gradient
flows into them (give ``samples=`` for a deterministic layer, or build the filter
with ``sampling="per-episode"``; without either, each call draws new samples and
the function changes from call to call).

JAX is not a dependency of drcbf: ``pip install jax`` (the CPU wheel is enough).
"""

from __future__ import annotations

from functools import partial
from typing import Any, Optional, Sequence, Tuple

try:
    import jax
    import jax.numpy as jnp
except ImportError as e:  # pragma: no cover - exercised in a subprocess by the tests
    raise ImportError(
        "drcbf.jax needs JAX, which drcbf does not install: pip install jax "
        "(the CPU wheel is enough)"
    ) from e

import numpy as np
from jax.custom_derivatives import SymbolicZero

from . import _layers

__all__ = ["FilterLayer", "filter_layer", "risk"]

_F64 = np.dtype(np.float64)


def _need_x64(name: str, dtype) -> TypeError:
    hint = ""
    if jnp.zeros(()).dtype != _F64:  # float64 not enabled
        hint = (
            "; JAX makes float32 arrays unless float64 is enabled: "
            "jax.config.update(\"jax_enable_x64\", True) (or JAX_ENABLE_X64=1) before creating arrays"
        )
    return TypeError(f"{name} must be float64 (drcbf computes in float64), got {dtype}{hint}")


def _as_f64(x: Any, name: str):
    """``x`` as a JAX array of dtype float64, refusing any other dtype (no silent
    casts: a float32 or integer array is a TypeError saying how to fix it)."""
    if isinstance(x, (float, int)) and not isinstance(x, bool):
        x = np.float64(x)
    elif isinstance(x, (list, tuple)):
        x = np.asarray(x)
        if x.dtype.kind in "iu":
            x = x.astype(np.float64)
    dtype = getattr(x, "dtype", None)
    if dtype is None:
        raise TypeError(f"{name} must be an array of float64, got {type(x).__name__}")
    if np.dtype(dtype) != _F64:
        raise _need_x64(name, dtype)
    a = jnp.asarray(x)
    if a.dtype != _F64:  # a float64 numpy array with x64 disabled
        raise _need_x64(name, a.dtype)
    return a


def _lead(shape: Tuple[int, ...], trailing: int) -> Tuple[int, ...]:
    return tuple(shape[: len(shape) - trailing])


class FilterLayer:
    """A :class:`drcbf.SafetyFilter` as a differentiable JAX function
    ``u = layer(x, u_nom, theta=None, samples=None)``; see :func:`filter_layer`."""

    def __init__(self, filter: Any, samples: Any = None, *, t: float = 0.0):
        _layers.check_filter(filter)
        if isinstance(t, bool) or not isinstance(t, (int, float, np.integer, np.floating)):
            raise TypeError(f"t must be a real number (seconds), got {type(t).__name__}")
        self.filter = filter
        self.t = float(t)
        self.state_dim = int(filter.state_dim)
        self.input_dim = int(filter.input_dim)
        self.parameter_names = list(filter.parameter_names)
        self.n_obstacles = len(filter.obstacles)
        self.samples = None if samples is None else self._check_samples(np.asarray(samples), "samples", fixed=True)
        self._apply = self._build()

    # -- argument checks -----------------------------------------------------

    def _check_samples(self, s: Any, name: str, fixed: bool):
        if getattr(s, "dtype", None) is None or np.dtype(s.dtype) != _F64:
            raise _need_x64(name, getattr(s, "dtype", type(s).__name__))
        j = self.n_obstacles
        if s.ndim == 1 and j == 1:
            s = s[None, :]
        if s.ndim < 2 or s.shape[-2] != j or s.shape[-1] == 0:
            raise ValueError(
                f"{name} must have shape (..., {j}, N·noise_dim): one row per obstacle ({j}), got {tuple(s.shape)}"
            )
        if fixed and s.ndim != 2:
            raise ValueError(f"{name} given to filter_layer must be 2-D ({j}, N·noise_dim), got {tuple(s.shape)}")
        return s

    def _build(self):
        n, m, p = self.state_dim, self.input_dim, len(self.parameter_names)
        f64 = jnp.float64

        def shapes(x, jac, with_theta):
            lead = _lead(x.shape, 1)
            u = jax.ShapeDtypeStruct(lead + (m,), f64)
            if not jac:
                return u
            out = (u, jax.ShapeDtypeStruct(lead + (m, n), f64), jax.ShapeDtypeStruct(lead + (m, m), f64))
            return out + ((jax.ShapeDtypeStruct(lead + (m, p), f64),) if with_theta else ())

        def call(jac, with_theta, x, u, th, s):
            args = (x, u, th) if s is None else (x, u, th, s)
            host = partial(_host_step, self.filter, self.t, jac, with_theta)
            return jax.pure_callback(host, shapes(x, jac, with_theta), *args, vmap_method="broadcast_all")

        @jax.custom_vjp
        def apply(x, u, th, s):
            return call(False, False, x, u, th, s)

        def fwd(x, u, th, s):
            # symbolic_zeros: each array comes as (value, perturbed); ∂u/∂θ is
            # computed only when θ is differentiated.
            val = lambda a: None if a is None else a.value  # noqa: E731
            with_theta = bool(th.perturbed)
            out = call(True, with_theta, val(x), val(u), val(th), val(s))
            jt = out[3] if with_theta else None
            return out[0], (out[1], out[2], jt, val(s))

        def bwd(res, g):
            jx, ju, jt, s = res
            lead = jx.shape[:-2]
            if isinstance(g, SymbolicZero):
                g = jnp.zeros(lead + (m,))
            ct = lambda jac: jnp.einsum("...i,...ij->...j", g, jac)  # noqa: E731
            ct_th = ct(jt) if jt is not None else jnp.zeros(lead + (p,))
            return ct(jx), ct(ju), ct_th, None if s is None else jnp.zeros_like(s)

        apply.defvjp(fwd, bwd, symbolic_zeros=True)
        return apply

    # -- the call ------------------------------------------------------------

    def __call__(self, x: Any, u_nom: Any, theta: Any = None, samples: Any = None):
        """The filtered input ``u`` (shape ``(..., m)``) for states ``x``
        ``(..., n)``, nominal inputs ``u_nom`` ``(..., m)``, parameters ``theta``
        ``(p,)`` or ``(..., p)`` (default: the filter's current ``f.parameters``,
        a constant) and noise ``samples`` ``(J, K)`` or ``(..., J, K)`` (default:
        the layer's). Differentiable w.r.t. ``x``, ``u_nom`` and ``theta``."""
        n, m, p = self.state_dim, self.input_dim, len(self.parameter_names)
        x = _as_f64(x, "x")
        if x.ndim < 1 or x.shape[-1] != n:
            raise ValueError(f"x must have shape (..., {n}) (the state), got {tuple(x.shape)}")
        lead = _lead(x.shape, 1)
        u = _as_f64(u_nom, "u_nom")
        if u.ndim < 1 or u.shape[-1] != m:
            raise ValueError(f"u_nom must have shape (..., {m}) (the input), got {tuple(u.shape)}")
        if theta is None:
            th = jnp.asarray(np.asarray(self.filter.parameters, dtype=np.float64))
            if th.dtype != _F64:
                raise _need_x64("theta", th.dtype)
        else:
            th = _as_f64(theta, "theta")
        if th.ndim < 1 or th.shape[-1] != p:
            raise ValueError(
                f"theta must have shape (..., {p}) (the filter's parameters {self.parameter_names}), got {tuple(th.shape)}"
            )
        s = None
        if samples is not None:
            s = self._check_samples(_as_f64(samples, "samples"), "samples", fixed=False)
        elif self.samples is not None:
            s = jnp.asarray(self.samples)
        try:
            u = jnp.broadcast_to(u, lead + (m,))
            th = jnp.broadcast_to(th, lead + (p,))
            if s is not None:
                s = jax.lax.stop_gradient(jnp.broadcast_to(s, lead + tuple(s.shape[-2:])))
        except ValueError:
            raise ValueError(
                f"batch axes do not match: x {tuple(x.shape)}, u_nom {tuple(u.shape)}, theta {tuple(th.shape)}"
                + ("" if s is None else f", samples {tuple(s.shape)}")
                + " (u_nom, theta and samples broadcast to the leading axes of x)"
            ) from None
        return self._apply(x, u, th, s)

    def __repr__(self) -> str:
        return (
            f"FilterLayer({self.filter!r}, parameters={self.parameter_names}, "
            f"samples={'fixed' if self.samples is not None else 'the filter’s'})"
        )


def filter_layer(filter: Any, samples: Any = None, *, t: float = 0.0) -> FilterLayer:
    """``filter`` (a :class:`drcbf.SafetyFilter` with the min-norm objective) as a
    differentiable JAX function ``u = layer(x, u_nom, theta=None, samples=None)``.

    Args:
        filter: the filter; the layer sets its parameters for each call and restores
            them afterwards (the filter's other state — its sampler — is its own).
        samples: fixed noise samples, ``(J, N·noise_dim)``, one row per obstacle, used
            by every call that gives none (``None``: the filter's own draws).
        t: the time [s] passed to the filter's step.

    The layer equals ``filter.step(x, u_nom, samples=samples)`` at ``theta``; its VJP
    contracts the cotangent with the engine's exact Jacobians. Inputs must be
    float64 (enable ``jax_enable_x64``); shapes are checked against the filter.
    """
    return FilterLayer(filter, samples, t=t)


# --- the risk ----------------------------------------------------------------


def risk(
    samples: Any,
    measure: str = "cvar",
    alpha: float = 0.95,
    epsilon: Any = 0.0,
    support: Optional[Tuple[float, float]] = None,
    lam: float = 1.0,
    *,
    h: Any = 0.0,
    weights: Optional[Sequence[float]] = None,
    path: str = "closed-form",
    delta: float = 0.05,
):
    """:func:`drcbf.risk`'s value as a differentiable JAX function.

    ``R = ρ(h + samples)`` for ``samples`` of shape ``(..., N)`` (one set per row of
    the leading axes; ``vmap`` and a batch are one engine call), differentiable
    w.r.t. ``samples`` (``∂R/∂w_m = π_m``, the weights), ``epsilon`` (``∂R/∂ε``)
    and ``h`` (``∂R/∂h = 1``: every measure here is translation equivariant).
    ``h`` and ``epsilon`` are scalars or arrays of the leading shape. The other
    arguments are :func:`drcbf.risk`'s, static. Returns an array of the leading
    shape (a scalar for one set).
    """
    w = _as_f64(samples, "samples")
    if w.ndim < 1 or w.shape[-1] == 0:
        raise ValueError(f"samples must have shape (..., N) with N ≥ 1, got {tuple(w.shape)}")
    lead = _lead(w.shape, 1)
    n = w.shape[-1]
    hh = _as_f64(h, "h")
    eps = _as_f64(epsilon, "epsilon")
    try:
        hh = jnp.broadcast_to(hh, lead)
        eps = jnp.broadcast_to(eps, lead)
    except ValueError:
        raise ValueError(
            f"h {tuple(hh.shape)} and epsilon {tuple(eps.shape)} must broadcast to the sets' shape {lead}"
        ) from None
    probe_eps = 0.0
    if not isinstance(eps, jax.core.Tracer) and eps.size:
        probe_eps = float(np.asarray(eps).reshape(-1)[0])
    spec = _layers.RiskSpec(n, measure, alpha, support, lam, weights, path, delta, probe_eps)

    def host(jac, w, hh, eps):
        return spec(w, hh, eps, jac)

    def call(jac, w, hh, eps):
        lead_ = _lead(w.shape, 1)
        out = jax.ShapeDtypeStruct(lead_, jnp.float64)
        shapes = out if not jac else (out, jax.ShapeDtypeStruct(lead_ + (n,), jnp.float64), out)
        return jax.pure_callback(partial(host, jac), shapes, w, hh, eps, vmap_method="broadcast_all")

    @jax.custom_vjp
    def value(w, hh, eps):
        return call(False, w, hh, eps)

    def fwd(w, hh, eps):
        v, pi, de = call(True, w, hh, eps)
        return v, (pi, de)

    def bwd(res, g):
        pi, de = res
        return g[..., None] * pi, g, g * de

    value.defvjp(fwd, bwd)
    return value(w, hh, eps)


def _host_step(f, t, jac, with_theta, x, u, th, s=None):
    out = _layers.filter_step(f, x, u, th, s, t, jac, with_theta)
    return out if not jac or with_theta else out[:3]
