"""Models for test_derived_derivatives.py, written once over an array module `xp`
(numpy or jax.numpy) so that numpy, complex step and JAX see the same functions,
with their analytic derivatives. Run as a script (`python _derived_models.py`) it
imports jax, checks the JAX path and prints the worst errors as JSON: JAX stays out
of the pytest process (its fork hook warns in the tests that fork)."""

from __future__ import annotations

import json
import sys

import numpy as np

RHO, CENTRE, LOOK = 0.5, (1.6, 1.4), 0.2


def models(xp):
    class DoubleIntegrator:
        """ẋ = (v, 0) + (0, I) u, state (pₓ, p_y, vₓ, v_y)."""

        state_dim, input_dim = 4, 2
        input_bounds = ([-2.0, -2.0], [2.0, 2.0])

        def f(self, x):
            return xp.array([x[2], x[3], 0.0 * x[0], 0.0 * x[0]])

        def g(self, x):
            return xp.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])

    class Unicycle:
        """State (pₓ, p_y, θ, v), input (ω, a): ẋ = (v cos θ, v sin θ, ω, a)."""

        state_dim, input_dim = 4, 2
        input_bounds = ([-3.0, -2.0], [3.0, 2.0])

        def f(self, x):
            return xp.array([x[3] * xp.cos(x[2]), x[3] * xp.sin(x[2]), 0.0 * x[0], 0.0 * x[0]])

        def g(self, x):
            return xp.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])

    def circle(x, w):
        """ρ² − ‖p − c‖² + w (safe while ≤ 0)."""
        return RHO**2 - (x[0] - CENTRE[0]) ** 2 - (x[1] - CENTRE[1]) ** 2 + w[0]

    def look_ahead(x, w):
        """The circle seen from p + ℓ(cos θ, sin θ): curved in θ."""
        qx = x[0] + LOOK * xp.cos(x[2]) - CENTRE[0]
        qy = x[1] + LOOK * xp.sin(x[2]) - CENTRE[1]
        return RHO**2 - qx**2 - qy**2 + w[0]

    return DoubleIntegrator, Unicycle, circle, look_ahead


def look_ahead_np(x, w):
    return models(np)[3](x, w)


def jac_double_integrator(x):
    j = np.zeros((4, 4))
    j[0, 2] = j[1, 3] = 1.0
    return j


def jac_unicycle(x):
    j = np.zeros((4, 4))
    c, s = np.cos(x[2]), np.sin(x[2])
    j[0, 2], j[0, 3] = -x[3] * s, c
    j[1, 2], j[1, 3] = x[3] * c, s
    return j


def grad_circle(x, w):
    return np.array([-2.0 * (x[0] - CENTRE[0]), -2.0 * (x[1] - CENTRE[1]), 0.0, 0.0])


def hess_circle(x, w):
    return np.diag([-2.0, -2.0, 0.0, 0.0])


def _q(x):
    c, s = np.cos(x[2]), np.sin(x[2])
    return np.array([x[0] + LOOK * c - CENTRE[0], x[1] + LOOK * s - CENTRE[1]]), c, s


def grad_look_ahead(x, w):
    q, c, s = _q(x)
    t = LOOK * np.array([-s, c])
    return np.array([-2.0 * q[0], -2.0 * q[1], -2.0 * q @ t, 0.0])


def hess_look_ahead(x, w):
    q, c, s = _q(x)
    t = LOOK * np.array([-s, c])
    H = np.zeros((4, 4))
    H[0, 0] = H[1, 1] = -2.0
    H[0, 2] = H[2, 0] = -2.0 * t[0]
    H[1, 2] = H[2, 1] = -2.0 * t[1]
    H[2, 2] = -2.0 * (LOOK**2 - LOOK * (q[0] * c + q[1] * s))
    return H


def states(k=20, seed=3):
    rng = np.random.default_rng(seed)
    return [np.array([rng.uniform(-1, 3), rng.uniform(-1, 3), rng.uniform(-3, 3), rng.uniform(-2, 2)])
            for _ in range(k)]


def rel(a, b):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))


def worst_errors(xp, method):
    """Worst relative error of ∂f/∂x, ∇h, ∇²h by `method` over the test states,
    per quantity, on the double integrator and the unicycle."""
    from drcbf import _derive

    DI, Uni, circle, look = models(xp)
    w = np.zeros(1)
    out = {"jac_f": 0.0, "gradient": 0.0, "hessian": 0.0}
    used = set()
    for dyn, jac, h, grad, hess in ((DI(), jac_double_integrator, circle, grad_circle, hess_circle),
                                    (Uni(), jac_unicycle, look, grad_look_ahead, hess_look_ahead)):
        D = _derive.Dynamics(dyn, 4, 2, method)
        B = _derive.Barrier(h, 0, 4, 1, method)
        used |= set(D.derivatives.values()) | set(B.derivatives.values())
        for x in states():
            out["jac_f"] = max(out["jac_f"], rel(D.jac_f(x), jac(x)))
            out["gradient"] = max(out["gradient"], rel(B.gradient(x, w), grad(x, w)))
            out["hessian"] = max(out["hessian"], rel(B.hessian(x, w), hess(x, w)))
    out["methods"] = sorted(used)
    return out


class Written:
    """A barrier with its hand-written derivatives."""

    name = "o"

    def __init__(self, h, grad, hess):
        self.value, self.gradient, self.hessian = h, grad, hess


FILTER_KW = dict(measure="wasserstein-ball", alpha=0.9, epsilon=0.02, n_samples=50, seed=5)


def step_gap(xp, method, kind, which="unicycle"):
    """max |u_derived − u_written| over closed-loop steps of a filter built from h
    only against one with hand-written derivatives (same samples)."""
    import drcbf

    DI, Uni, circle, look = models(xp)
    if which == "unicycle":
        dyn, h, grad, hess, jac = Uni(), look, grad_look_ahead, hess_look_ahead, jac_unicycle
        x0, u_nom = np.array([0.8, 0.7, 0.6, 0.8]), np.array([0.0, 1.0])
    else:
        dyn, h, grad, hess, jac = DI(), circle, grad_circle, hess_circle, jac_double_integrator
        x0, u_nom = np.array([0.6, 0.5, 0.7, 0.7]), np.array([1.0, 1.0])

    class WrittenDyn(type(dyn)):
        def jac_f(self, x):
            return jac(x)

    derived = drcbf.SafetyFilter(dyn, [h], kind=kind, derivatives=method, **FILTER_KW)
    written = drcbf.SafetyFilter(WrittenDyn(), [Written(h, grad, hess)], kind=kind,
                                 derivatives="none", **FILTER_KW)
    gap, x = 0.0, x0.copy()
    for _ in range(15):
        u1, _ = derived.step(x, u_nom)
        u2, _ = written.step(x, u_nom)
        gap = max(gap, float(np.max(np.abs(np.asarray(u1) - np.asarray(u2)))))
        x = x + 0.05 * (np.asarray(dyn.f(x), dtype=float) + np.asarray(dyn.g(x), dtype=float) @ np.asarray(u2))
    return gap, derived.derivatives


if __name__ == "__main__":
    import jax  # noqa: F401 - imported first, as a JAX user's script does
    import jax.numpy as jnp

    res = {"errors": worst_errors(jnp, "jax")}
    for kind, which in (("dr-cbf", "unicycle"), ("ho-dr-cbf", "double-integrator")):
        gap, used = step_gap(jnp, "auto", kind, which)
        res[f"step_gap_{kind}"] = gap
        res[f"derivatives_{kind}"] = used
    json.dump(res, sys.stdout)
