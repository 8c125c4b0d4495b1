"""Figure 3, cvxpylayers' side: the worst-case CVaR over the type-1 Wasserstein ball
around N samples (no support), as a cvxpy LP wrapped in cvxpylayers' JAX CvxpyLayer;
value and its gradient w.r.t. the samples for a batch of 1000 sample sets, in one
batched layer call (diffcp solves the batch on a thread pool). Own process.

    python part_cvxpylayers.py OUT.json REPEATS

The LP is drcbf's (docs/math.md, "The ball on the line"; Mohajerin Esfahani & Kuhn 2018
dual with λ free), for samples c_1..c_N with weights p_m = 1/N, K = 1/(1 − α), radius ε:

    min  λ ε + η + Σ_m p_m s_m   s.t.  s_m ≥ 0,  s_m ≥ K (c_m − η),  λ ≥ K,  λ ≥ 0

whose value is CVaR_α(P̂) + K ε; ∂value/∂c_m is what drcbf returns as `weights`.
"""
import os

os.environ.setdefault("JAX_ENABLE_X64", "1")  # float64, as drcbf
os.environ.setdefault("JAX_PLATFORMS", "cpu")

import importlib.metadata as md
import resource
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common as C  # noqa: E402

import cvxpy as cp  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
from cvxpylayers.jax import CvxpyLayer  # noqa: E402


def build_layer(n, alpha, epsilon):
    k = 1.0 / (1.0 - alpha)
    c = cp.Parameter(n)
    lam = cp.Variable()
    eta = cp.Variable()
    s = cp.Variable(n)
    objective = cp.Minimize(lam * epsilon + eta + cp.sum(s) / n)
    constraints = [s >= 0, s >= k * (c - eta), lam >= k, lam >= 0]
    prob = cp.Problem(objective, constraints)
    assert prob.is_dpp()
    layer = CvxpyLayer(prob, parameters=[c], variables=[lam, eta, s])
    return layer


def cpu_seconds():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def main():
    out, repeats = sys.argv[1], int(sys.argv[2])
    S = jnp.asarray(C.risk_samples())
    n = S.shape[1]
    layer = build_layer(n, C.RISK_ALPHA, C.RISK_EPSILON)

    def values(batch):
        lam, eta, s = layer(batch)
        return lam * C.RISK_EPSILON + eta + jnp.mean(s, axis=-1)

    def value_and_grad(batch):
        # Sets are independent, so the gradient of the sum is each set's own gradient.
        v, vjp = jax.vjp(values, batch)
        (g,) = vjp(jnp.ones_like(v))
        return v, g

    # Warm-up on a small batch (tracing, diffcp's first calls).
    value_and_grad(S[:4])
    walls, cpus = [], []
    for _ in range(repeats):
        c0, t0 = cpu_seconds(), time.perf_counter_ns()
        v, g = value_and_grad(S)
        v = np.asarray(v)
        g = np.asarray(g)
        walls.append(time.perf_counter_ns() - t0)
        cpus.append(cpu_seconds() - c0)

    closed, w = C.closed_form_risk(np.asarray(S), C.RISK_ALPHA, C.RISK_EPSILON)
    gd = np.abs(g - w).max(axis=1)
    np.save(C.OUT / "python-cvxpylayers-values.npy", v)
    np.save(C.OUT / "python-cvxpylayers-grads.npy", g)
    import diffcp  # noqa: E402
    C.write_json(out, {
        "batch": int(S.shape[0]),
        "n": int(n),
        "batched": True,
        "diffcp_threads": os.cpu_count(),
        "repeats": repeats,
        "wall_ns": walls,
        "median_wall_ns": float(np.median(walls)),
        "cpu_s": cpus,
        "max_abs_value_diff_vs_closed_form": float(np.max(np.abs(v - closed))),
        "max_abs_grad_diff_vs_closed_form": float(gd.max()),
        "sets_grad_diff_above_1e-6": int((gd > 1e-6).sum()),
        "grad_sum_range": [float(g.sum(axis=1).min()), float(g.sum(axis=1).max())],
        "solver": "diffcp default (SCS, default tolerances), derivative mode lsqr",
        "versions": {p: md.version(p) for p in
                     ("cvxpy", "cvxpylayers", "diffcp", "scs", "jax", "jaxlib", "numpy")},
        "diffcp_file": diffcp.__file__,
    })


if __name__ == "__main__":
    main()
