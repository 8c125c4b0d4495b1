"""qpax's side of scripts/bench-learning: the same QP, given the same risk rows.

    python part_qpax.py OUT.json REPEATS

The risk weights π are given (computed once in numpy from the samples: the CVaR
weights, which drcbf's closed form also returns), so qpax's time is the QP and
the rows only. Per row: the rows a(x), b(x) in jax.numpy (π fixed), the QP
min ½uᵀ(2I)u − 2u_nomᵀu s.t. [a; I; −I] u ≤ [b; u_hi; −u_lo] by
qpax.solve_qp_primal (its defaults: PDIP to solver_tol 1e-5, derivative of the
relaxed QP at target_kappa 1e-3), and the VJP vᵀ∂u*/∂(x, u_nom) through both;
the batch as jax.jit(jax.vmap(forward+backward)). The first (compiling) call is
excluded from the timing.
"""
import os

os.environ.setdefault("JAX_ENABLE_X64", "1")
os.environ.setdefault("JAX_PLATFORMS", "cpu")

import importlib.metadata as md
import sys

import numpy as np

sys.dont_write_bytecode = True  # no __pycache__ in scripts/
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common as C  # noqa: E402
import jax_rows  # noqa: E402

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import qpax  # noqa: E402


def solve(x, u_nom, w, pi):
    a, b = jax_rows.rows(x, w, pi)
    G = jnp.concatenate([a, jnp.eye(3), -jnp.eye(3)], 0)
    h = jnp.concatenate([b, jnp.asarray(C.U_HI), -jnp.asarray(C.U_LO)])
    Q = 2.0 * jnp.eye(3)
    return qpax.solve_qp_primal(Q, -2.0 * u_nom, jnp.zeros((0, 3)), jnp.zeros(0), G, h)


def forward_backward(x, u_nom, w, pi, v):
    u, vjp = jax.vjp(lambda x, un: solve(x, un, w, pi), x, u_nom)
    gx, gu = vjp(v)
    return u, gx, gu


def main():
    out, repeats = sys.argv[1], int(sys.argv[2])
    X, U, W, V = C.problem()
    PI = C.risk_weights(W)
    fb = jax.jit(jax.vmap(forward_backward))
    args = tuple(jnp.asarray(a) for a in (X, U, W, PI, V))
    c0 = C.cpu_seconds()
    import time

    t0 = time.perf_counter_ns()
    first = [np.asarray(o) for o in fb(*args)]
    compile_ns = time.perf_counter_ns() - t0

    def call():
        return [np.asarray(o) for o in jax.block_until_ready(fb(*args))]

    (u, gx, gu), walls, cpus = C.timed(call, repeats)
    assert all(np.array_equal(a, b) for a, b in zip(first, (u, gx, gu)))
    C.save_result(out, u, gx, gu, {
        "side": "qpax",
        "batch": C.BATCH,
        "repeats": repeats,
        "wall_ns": walls,
        "median_wall_ns": float(np.median(walls)),
        "cpu_s": cpus,
        "first_call_ns": compile_ns,
        "finite": bool(np.isfinite(u).all() and np.isfinite(gx).all()),
        "solver": "qpax.solve_qp_primal defaults (backend 'e', solver_tol 1e-5, target_kappa 1e-3); risk weights given",
        "versions": {p: md.version(p) for p in ("qpax", "jax", "jaxlib", "numpy")},
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
    })


if __name__ == "__main__":
    main()
