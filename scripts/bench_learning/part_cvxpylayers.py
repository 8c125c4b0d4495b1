"""cvxpylayers' side of scripts/bench-learning: the paper's stack, the risk LP and
the control QP as two cvxpylayers layers (JAX interface, diffcp/SCS), batched.

    python part_cvxpylayers.py OUT.json REPEATS

The risk layer is the LP of the worst-case CVaR over the W1 ball without support
(docs/math.md, "The ball on the line") in its dual form, whose solution is the
weights π the QP row needs (the primal's solution (λ, η, s) gives the value but
not π, and a row built from ∇ of a layer's value would need second derivatives
through the layer, which cvxpylayers does not give):

    R = Kε + max_π  Σ_m π_m c_m   s.t.  Σ_m π_m = 1,  0 ≤ π_m ≤ 1/((1 − α)N)

for c_m = h_j(x) + w_jm, one LP per obstacle and row (2 000 in one batched call).
The rows a_j = (Σ π_jm ∇h_j)·g(x), b_j = −κ(π_j·c_j + Kε) in jax.numpy, then the
QP layer min ‖u − u_nom‖² s.t. a u ≤ b, u_lo ≤ u ≤ u_hi (1 000 in one call), and
jax.vjp of the whole pipeline (x, u_nom) → u* with the cotangent v.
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

import cvxpy as cp  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
from cvxpylayers.jax import CvxpyLayer  # noqa: E402


def risk_layer():
    c = cp.Parameter(C.N)
    pi = cp.Variable(C.N)
    cap = 1.0 / ((1.0 - C.ALPHA) * C.N)
    prob = cp.Problem(cp.Maximize(c @ pi), [cp.sum(pi) == 1, pi >= 0, pi <= cap])
    assert prob.is_dpp()
    return CvxpyLayer(prob, parameters=[c], variables=[pi])


def qp_layer():
    j = len(C.OBSTACLES)
    u_nom = cp.Parameter(3)
    a = cp.Parameter((j, 3))
    b = cp.Parameter(j)
    u = cp.Variable(3)
    prob = cp.Problem(cp.Minimize(cp.sum_squares(u - u_nom)), [a @ u <= b, u >= C.U_LO, u <= C.U_HI])
    assert prob.is_dpp()
    return CvxpyLayer(prob, parameters=[u_nom, a, b], variables=[u])


def main():
    out, repeats = sys.argv[1], int(sys.argv[2])
    X, U, W, V = C.problem()
    B, J, N = W.shape
    rl, ql = risk_layer(), qp_layer()

    def pipeline(x, u_nom, w):
        h, _ = jax_rows.h_and_grad(x)
        c = h[..., None] + w
        (pi,) = rl(c.reshape(-1, N))
        pi = pi.reshape(c.shape)
        a, b = jax_rows.rows(x, w, pi)
        (u,) = ql(u_nom, a, b)
        return u

    def forward_backward(x, u_nom, w, v):
        u, vjp = jax.vjp(lambda x, un: pipeline(x, un, w), x, u_nom)
        gx, gu = vjp(v)
        return np.asarray(u), np.asarray(gx), np.asarray(gu)

    args = tuple(jnp.asarray(a) for a in (X, U, W, V))
    forward_backward(*(a[:4] for a in args))  # warm-up: tracing, diffcp's first calls
    (u, gx, gu), walls, cpus = C.timed(lambda: forward_backward(*args), repeats)
    import diffcp  # noqa: E402

    C.save_result(out, u, gx, gu, {
        "side": "cvxpylayers",
        "batch": C.BATCH,
        "repeats": repeats,
        "wall_ns": walls,
        "median_wall_ns": float(np.median(walls)),
        "cpu_s": cpus,
        "finite": bool(np.isfinite(u).all() and np.isfinite(gx).all()),
        "lps_per_batch": int(B * J),
        "diffcp_threads": os.cpu_count(),
        "solver": "diffcp default (SCS, default tolerances), derivative mode lsqr; LP and QP layers, each one batched call",
        "versions": {p: md.version(p) for p in ("cvxpy", "cvxpylayers", "diffcp", "scs", "jax", "jaxlib", "numpy")},
        "diffcp_file": diffcp.__file__,
    })


if __name__ == "__main__":
    main()
