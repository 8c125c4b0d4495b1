"""TEMPORARY: the batched-step / Jacobian contract of SafetyFilter, emulated
around the real filter until that API lands on main (then this file goes).

``ContractFilter(make, theta0, names)`` wraps ``make(theta) -> drcbf.SafetyFilter``
and offers what drcbf.jax and drcbf.torch call: ``step_batch(X, U, S, *, t,
jacobians)`` (a Python loop over ``step``), Jacobians by central differences
around ``step`` with fixed samples, and ``parameters`` / ``set_parameters``
(rebuilding the filter). Nothing here is faked: every number comes from the
real engine; only the derivatives are differences instead of exact ones.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

FD_STEP = 1e-6


class ContractFilter:
    def __init__(self, make, theta0, names):
        self._make = make
        self._theta = np.array(theta0, dtype=np.float64)
        self.parameter_names = list(names)
        self._f = make(self._theta)
        self._cache = {}

    def __getattr__(self, name):  # state_dim, input_dim, obstacles, objective, ...
        return getattr(self._f, name)

    @property
    def parameters(self):
        return self._theta.copy()

    def set_parameters(self, theta):
        theta = np.asarray(theta, dtype=np.float64)
        if theta.shape != self._theta.shape:
            raise ValueError(f"theta must have shape {self._theta.shape}")
        if not np.array_equal(theta, self._theta):
            self._theta = theta.copy()
            self._f = self._filter_at(self._theta)

    def _filter_at(self, theta):
        key = theta.tobytes()
        if key not in self._cache:
            if len(self._cache) > 64:
                self._cache.clear()
            self._cache[key] = self._make(theta.copy())
        return self._cache[key]

    def step(self, x, u_nom, samples=None, *, t=0.0, jacobians=False):
        u, info = self._f.step(x, u_nom, samples, t=t)
        if not jacobians:
            return u, info
        jx, ju, jt = self._jac(self._f, np.asarray(x, float), np.asarray(u_nom, float), samples, t)
        return u, SimpleNamespace(du_dx=jx, du_dunom=ju, du_dtheta=jt, sensitivity_flags=[], status=info.status)

    def _jac(self, f, x, u, s, t):
        def at(ff, xx, uu):
            return ff.step(xx, uu, s, t=t)[0]

        n, m, p = x.size, u.size, self._theta.size
        jx = np.empty((m, n))
        for i in range(n):
            e = np.zeros(n)
            e[i] = FD_STEP
            jx[:, i] = (at(f, x + e, u) - at(f, x - e, u)) / (2 * FD_STEP)
        ju = np.empty((m, m))
        for i in range(m):
            e = np.zeros(m)
            e[i] = FD_STEP
            ju[:, i] = (at(f, x, u + e) - at(f, x, u - e)) / (2 * FD_STEP)
        jt = np.empty((m, p))
        for i in range(p):
            e = np.zeros(p)
            e[i] = FD_STEP
            jt[:, i] = (at(self._filter_at(self._theta + e), x, u) - at(self._filter_at(self._theta - e), x, u)) / (2 * FD_STEP)
        return jx, ju, jt

    def step_batch(self, X, U_nom=None, samples=None, *, t=0.0, jacobians=False):
        X = np.asarray(X, dtype=np.float64)
        U_nom = np.asarray(U_nom, dtype=np.float64)
        b = X.shape[0]
        m = self._f.input_dim
        U = np.empty((b, m))
        jx, ju, jt = [], [], []
        for k in range(b):
            s = None if samples is None else samples[k]
            uk, info = self.step(X[k], U_nom[k], s, t=t, jacobians=jacobians)
            U[k] = uk
            if jacobians:
                jx.append(info.du_dx)
                ju.append(info.du_dunom)
                jt.append(info.du_dtheta)
        if not jacobians:
            return U, SimpleNamespace()
        return U, SimpleNamespace(
            du_dx=np.array(jx).reshape(b, m, -1),
            du_dunom=np.array(ju).reshape(b, m, m),
            du_dtheta=np.array(jt).reshape(b, m, self._theta.size),
            sensitivity_flags=[[] for _ in range(b)],
        )
