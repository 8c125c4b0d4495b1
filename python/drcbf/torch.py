"""The safety filter and the risk measures as differentiable PyTorch functions.

    import torch, drcbf, drcbf.torch
    f = drcbf.SafetyFilter.from_scenario("dubins", kind="dr-cbf", objective="min-norm")
    layer = drcbf.torch.filter_layer(f, samples=S)       # S: fixed noise, one row per obstacle
    u = layer(x, u_nom, theta)                           # float64 tensors (..., n), (..., m), (p,)
    loss(u).backward()                                   # x.grad, u_nom.grad, theta.grad

Each call is one batched engine call (``SafetyFilter.step_batch``) on the CPU; a
``torch.autograd.Function`` asks it for the exact Jacobians of the filtered input
only when a gradient is needed, keeps them for the backward pass, and contracts
the incoming gradient with them (a VJP; docs/derivatives.md defines them). Double
backward is not supported. Tensors must be float64 (CPU; CUDA tensors are moved
to the CPU for the call and the results moved back).

PyTorch is not a dependency of drcbf: ``pip install torch``.
"""

from __future__ import annotations

from typing import Any, Optional, Sequence, Tuple

try:
    import torch
except ImportError as e:  # pragma: no cover - exercised in a subprocess by the tests
    raise ImportError("drcbf.torch needs PyTorch, which drcbf does not install: pip install torch") from e

import numpy as np

from . import _layers

__all__ = ["FilterLayer", "filter_layer", "risk"]


def _tensor(x: Any, name: str) -> "torch.Tensor":
    if not isinstance(x, torch.Tensor):
        a = np.asarray(x)
        if a.dtype.kind in "iu" and isinstance(x, (list, tuple, int, float)):
            a = a.astype(np.float64)
        if a.dtype != np.float64:
            raise TypeError(f"{name} must be float64 (drcbf computes in float64), got {a.dtype}")
        return torch.from_numpy(np.array(a, dtype=np.float64))
    if x.dtype != torch.float64:
        raise TypeError(f"{name} must be a float64 tensor (drcbf computes in float64), got {x.dtype}: use .double()")
    return x


def _np(t: "torch.Tensor") -> np.ndarray:
    return t.detach().cpu().numpy()


class _FilterFn(torch.autograd.Function):
    @staticmethod
    def forward(ctx, layer, x, u, th, s):  # type: ignore[override]
        need = ctx.needs_input_grad[1:4]
        jac = any(need)
        # ∂u/∂θ only when θ needs a gradient.
        out = _layers.filter_step(layer.filter, _np(x), _np(u), _np(th), None if s is None else _np(s), layer.t, jac,
                                  bool(need[2]))
        dev = x.device
        if not jac:
            return torch.from_numpy(out).to(dev)
        u_, jx, ju, jt = out
        ctx.save_for_backward(*(torch.from_numpy(a).to(dev) for a in (jx, ju, jt)))
        return torch.from_numpy(u_).to(dev)

    @staticmethod
    def backward(ctx, g):  # type: ignore[override]
        jx, ju, jt = ctx.saved_tensors
        ct = lambda jac: torch.einsum("...i,...ij->...j", g, jac)  # noqa: E731
        nx, nu, nt = ctx.needs_input_grad[1:4]
        return None, ct(jx) if nx else None, ct(ju) if nu else None, ct(jt) if nt else None, None


class FilterLayer:
    """A :class:`drcbf.SafetyFilter` as a differentiable torch function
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
        self.samples = None if samples is None else self._check_samples(_tensor(samples, "samples"), "samples", True)

    def _check_samples(self, s: "torch.Tensor", name: str, fixed: bool) -> "torch.Tensor":
        j = self.n_obstacles
        if s.ndim == 1 and j == 1:
            s = s[None, :]
        if s.ndim < 2 or s.shape[-2] != j or s.shape[-1] == 0:
            raise ValueError(
                f"{name} must have shape (..., {j}, N·noise_dim): one row per obstacle ({j}), got {tuple(s.shape)}"
            )
        if fixed and s.ndim != 2:
            raise ValueError(f"{name} given to filter_layer must be 2-D ({j}, N·noise_dim), got {tuple(s.shape)}")
        return s.detach()

    def __call__(self, x: Any, u_nom: Any, theta: Any = None, samples: Any = None) -> "torch.Tensor":
        """The filtered input (``(..., m)``) for ``x`` ``(..., n)``, ``u_nom``
        ``(..., m)``, ``theta`` ``(p,)`` or ``(..., p)`` (default: the filter's current
        parameters, a constant) and ``samples`` ``(J, K)`` or ``(..., J, K)``
        (default: the layer's; never differentiated)."""
        n, m, p = self.state_dim, self.input_dim, len(self.parameter_names)
        x = _tensor(x, "x")
        if x.ndim < 1 or x.shape[-1] != n:
            raise ValueError(f"x must have shape (..., {n}) (the state), got {tuple(x.shape)}")
        u = _tensor(u_nom, "u_nom")
        if u.ndim < 1 or u.shape[-1] != m:
            raise ValueError(f"u_nom must have shape (..., {m}) (the input), got {tuple(u.shape)}")
        th = (
            torch.from_numpy(np.array(self.filter.parameters, dtype=np.float64)).to(x.device)
            if theta is None
            else _tensor(theta, "theta")
        )
        if th.ndim < 1 or th.shape[-1] != p:
            raise ValueError(
                f"theta must have shape (..., {p}) (the filter's parameters {self.parameter_names}), got {tuple(th.shape)}"
            )
        s = self.samples if samples is None else self._check_samples(_tensor(samples, "samples"), "samples", False)
        lead = tuple(x.shape[:-1])
        try:
            u = u.expand(lead + (m,))
            th = th.expand(lead + (p,))
            if s is not None:
                s = s.expand(lead + tuple(s.shape[-2:]))
        except RuntimeError:
            raise ValueError(
                f"batch axes do not match: x {tuple(x.shape)}, u_nom {tuple(u.shape)}, theta {tuple(th.shape)}"
                " (u_nom, theta and samples broadcast to the leading axes of x)"
            ) from None
        return _FilterFn.apply(self, x, u, th, s)

    def __repr__(self) -> str:
        return f"drcbf.torch.FilterLayer({self.filter!r}, parameters={self.parameter_names})"


def filter_layer(filter: Any, samples: Any = None, *, t: float = 0.0) -> FilterLayer:
    """``filter`` (a :class:`drcbf.SafetyFilter` with the min-norm objective) as a
    differentiable torch function ``u = layer(x, u_nom, theta=None, samples=None)``;
    the arguments are :func:`drcbf.jax.filter_layer`'s."""
    return FilterLayer(filter, samples, t=t)


class _RiskFn(torch.autograd.Function):
    @staticmethod
    def forward(ctx, spec, w, hh, eps):  # type: ignore[override]
        jac = any(ctx.needs_input_grad[1:4])
        out = spec(_np(w), _np(hh), _np(eps), jac)
        if not jac:
            return torch.from_numpy(np.asarray(out, dtype=np.float64)).to(w.device)
        v, pi, de = out
        ctx.save_for_backward(torch.from_numpy(pi).to(w.device), torch.from_numpy(np.asarray(de)).to(w.device))
        return torch.from_numpy(np.asarray(v, dtype=np.float64)).to(w.device)

    @staticmethod
    def backward(ctx, g):  # type: ignore[override]
        pi, de = ctx.saved_tensors
        nw, nh, ne = ctx.needs_input_grad[1:4]
        return None, g[..., None] * pi if nw else None, g if nh else None, g * de if ne else None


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
) -> "torch.Tensor":
    """:func:`drcbf.risk`'s value for ``samples`` ``(..., N)``, differentiable
    w.r.t. ``samples`` (π), ``h`` (1) and ``epsilon`` (∂R/∂ε), as
    :func:`drcbf.jax.risk`."""
    w = _tensor(samples, "samples")
    if w.ndim < 1 or w.shape[-1] == 0:
        raise ValueError(f"samples must have shape (..., N) with N ≥ 1, got {tuple(w.shape)}")
    lead = tuple(w.shape[:-1])
    hh = _tensor(h, "h")
    eps = _tensor(epsilon, "epsilon")
    try:
        hh = hh.expand(lead)
        eps = eps.expand(lead)
    except RuntimeError:
        raise ValueError(f"h {tuple(hh.shape)} and epsilon {tuple(eps.shape)} must broadcast to the sets' shape {lead}") from None
    probe = float(eps.detach().reshape(-1)[0]) if eps.numel() else 0.0
    spec = _layers.RiskSpec(int(w.shape[-1]), measure, alpha, support, lam, weights, path, delta, probe)
    return _RiskFn.apply(spec, w, hh, eps)
