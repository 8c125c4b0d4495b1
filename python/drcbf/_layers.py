"""The host side of drcbf.jax and drcbf.torch (numpy only): one batched filter
call at per-row parameters, and one batched risk call at per-row h and ε.

Rows that share θ (or h and ε) go to the engine together — usually all of them,
in one ``step_batch`` (one ``drcbf.risk``) call.
"""

from __future__ import annotations

import math
import threading
from typing import Any, List, Optional, Sequence, Tuple

import numpy as np

from . import _drcbf

_LOCKS: "dict[int, threading.Lock]" = {}
_LOCKS_GUARD = threading.Lock()


def _lock_of(f: Any) -> threading.Lock:
    """One lock per filter object: a step sets the filter's parameters, so two
    threads must not interleave on one filter."""
    with _LOCKS_GUARD:
        return _LOCKS.setdefault(id(f), threading.Lock())


def _groups(keys: np.ndarray) -> List[Tuple[np.ndarray, Any]]:
    """``(key, rows)`` for each distinct row of ``keys`` (b, k)."""
    b = keys.shape[0]
    if b == 0:
        return []
    if keys.shape[1] == 0 or np.all(keys == keys[:1]):
        return [(keys[0], slice(None))]
    uniq, inv = np.unique(keys, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    return [(uniq[k], np.flatnonzero(inv == k)) for k in range(len(uniq))]


def check_filter(f: Any) -> None:
    for attr in ("step_batch", "parameter_names", "parameters", "set_parameters"):
        if not hasattr(f, attr):
            raise TypeError(
                f"a filter layer needs a drcbf.SafetyFilter with `{attr}` (got {type(f).__name__}); "
                "this drcbf is too old for its layers"
            )
    if getattr(f, "objective", "min-norm") != "min-norm":
        raise ValueError(
            "a filter layer needs a filter with the min-norm objective (the input closest to u_nom); "
            "build it with objective=\"min-norm\""
        )


def filter_step(f: Any, x, u, th, s, t: float, jacobians: bool, theta: bool = True):
    """``u`` (and with ``jacobians`` ``∂u/∂x``, ``∂u/∂u_nom``, ``∂u/∂θ``) for arrays
    of shape lead + (n,), lead + (m,) and lead + (p,) or (p,) [, lead + (J, K) or
    (J, K)]; ``lead`` may be several axes. θ is set on ``f`` for the call and the
    filter's own parameters restored afterwards. ``theta=False``: no ``∂u/∂θ``
    (the engine skips those columns; zeros are returned in their place)."""
    n, m = int(f.state_dim), int(f.input_dim)
    p = len(f.parameter_names)
    x = np.asarray(x, dtype=np.float64)
    lead = x.shape[:-1]
    b = int(math.prod(lead))
    X = x.reshape(b, n)
    U = np.broadcast_to(np.asarray(u, dtype=np.float64), lead + (m,)).reshape(b, m)
    TH = np.broadcast_to(np.asarray(th, dtype=np.float64), lead + (p,)).reshape(b, p)
    S = None
    if s is not None:
        s = np.asarray(s, dtype=np.float64)
        S = np.broadcast_to(s, lead + s.shape[-2:]).reshape((b,) + s.shape[-2:])
    out_u = np.empty((b, m))
    rows_j = b if jacobians else 0
    jx = np.empty((rows_j, m, n))
    ju = np.empty((rows_j, m, m))
    jt = np.empty((rows_j, m, p)) if theta else np.zeros((rows_j, m, p))
    with _lock_of(f):
        before = np.array(f.parameters, dtype=np.float64, copy=True)
        try:
            for theta_row, rows in _groups(TH):
                if p:
                    f.set_parameters(np.ascontiguousarray(theta_row))
                uu, info = f.step_batch(
                    np.ascontiguousarray(X[rows]),
                    np.ascontiguousarray(U[rows]),
                    None if S is None else np.ascontiguousarray(S[rows]),
                    t=t,
                    jacobians=jacobians,
                    theta=theta,
                )
                out_u[rows] = uu
                if jacobians:
                    jx[rows] = info.du_dx
                    ju[rows] = info.du_dunom
                    if theta:
                        jt[rows] = np.asarray(info.du_dtheta).reshape(-1, m, p)
        finally:
            if p:
                f.set_parameters(before)
    if not jacobians:
        return out_u.reshape(lead + (m,))
    return (
        out_u.reshape(lead + (m,)),
        jx.reshape(lead + (m, n)),
        ju.reshape(lead + (m, m)),
        jt.reshape(lead + (m, p)),
    )


class RiskSpec:
    """The static arguments of :func:`drcbf.risk`, checked once."""

    def __init__(self, n: int, measure: str, alpha: Any, support: Any, lam: Any,
                 weights: Optional[Sequence[float]], path: str, delta: Any, probe_epsilon: float = 0.0):
        self.n = n
        self.measure = measure
        self.alpha = static_real(alpha, "alpha")
        self.lam = static_real(lam, "lam")
        self.delta = static_real(delta, "delta")
        self.support = None if support is None else (static_real(support[0], "support"), static_real(support[1], "support"))
        self.weights = None if weights is None else np.asarray(weights, dtype=np.float64)
        if self.weights is not None and self.weights.shape != (n,):
            raise ValueError(f"weights must have shape ({n},), got {self.weights.shape}")
        self.path = path
        mid = 0.0 if self.support is None else 0.5 * (self.support[0] + self.support[1])
        # A bad measure name, α, λ, support or path is a plain error here.
        _drcbf.risk(np.full(n, mid), measure, self.alpha, probe_epsilon, self.support, self.lam, 0.0,
                    path, self.weights, self.delta)

    def __call__(self, w, hh, eps, jacobians: bool):
        """R (and π, ∂R/∂ε) for samples lead + (N,), h and ε of shape lead (or scalars)."""
        n = self.n
        w = np.asarray(w, dtype=np.float64)
        lead = w.shape[:-1]
        b = int(math.prod(lead))
        W = w.reshape(b, n)
        H = np.broadcast_to(np.asarray(hh, dtype=np.float64), lead).reshape(b)
        E = np.broadcast_to(np.asarray(eps, dtype=np.float64), lead).reshape(b)
        val = np.empty(b)
        pi = np.empty((b, n))
        de = np.empty(b)
        for (h0, e0), rows in _groups(np.stack([H, E], axis=1)):
            r = _drcbf.risk(np.ascontiguousarray(W[rows]), self.measure, self.alpha, float(e0), self.support,
                            self.lam, float(h0), self.path, self.weights, self.delta)
            val[rows] = r[0]
            pi[rows] = r[1]
            de[rows] = r[2]
        if not jacobians:
            return val.reshape(lead)
        return val.reshape(lead), pi.reshape(lead + (n,)), de.reshape(lead)


def static_real(x: Any, name: str) -> float:
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a real number (static), got {type(x).__name__} {x!r}")
    return float(x)
