"""drcbf's side of scripts/bench-learning: the batch of filter steps with exact
Jacobians in one call, and the VJP.

    python part_drcbf.py OUT.json REPEATS

``f.step_batch(X, U, W, jacobians=True)`` (the filter of common.scenario_dict: the
same robot, obstacles, measure, N, κ and QP as the peers', the samples given per
row) returns u* and ∂u*/∂x, ∂u*/∂u_nom; the VJP is the cotangent contracted with
them (numpy einsum), inside the timing. Also timed: the forward alone
(jacobians=False), the Jacobians with all of ∂u*/∂θ as well (theta=True), and
the same forward + backward through drcbf.jax's layer
(jax.vjp of jax.vmap(layer): one step_batch call with the Jacobians, plus JAX's
dispatch) when JAX is installed.
"""
import os

os.environ.setdefault("JAX_ENABLE_X64", "1")
os.environ.setdefault("JAX_PLATFORMS", "cpu")

import importlib.metadata as md
import mmap
import sys

import numpy as np

sys.dont_write_bytecode = True  # no __pycache__ in scripts/
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common as C  # noqa: E402

import drcbf  # noqa: E402


def debug_assertions(path):
    """Whether drcbf-core was compiled with debug assertions (a dev-profile build):
    the message of its `debug_assert!` in filter/qp.rs (`set_a`) is then in the
    binary. (Core's `precondition_check` symbols, which scripts/bench-python looks
    for, are also in the release wheel: its opt-level-0 dependencies emit them.)"""
    with open(path, "rb") as fh, mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as mm:
        return mm.find(b"is outside the pattern") != -1


def main():
    out, repeats = sys.argv[1], int(sys.argv[2])
    X, U, W, V = C.problem()
    f = drcbf.SafetyFilter.from_scenario(C.scenario_dict(drcbf))
    assert f.obstacles == [name for name, _, _ in C.OBSTACLES] and f.n_samples == C.N

    def forward_backward():
        # The peers differentiate w.r.t. x and u_nom only: so does this call
        # (theta=False: the engine skips the ∂u*/∂θ columns).
        u, info = f.step_batch(X, U, W, jacobians=True, theta=False)
        gx = np.einsum("bi,bij->bj", V, info.du_dx)
        gu = np.einsum("bi,bij->bj", V, info.du_dunom)
        return u, gx, gu, info

    def forward():
        return f.step_batch(X, U, W)[0]

    def with_theta():
        return f.step_batch(X, U, W, jacobians=True)[0]

    forward_backward()
    (u, gx, gu, info), walls, cpus = C.timed(forward_backward, repeats)
    _, fwalls, _ = C.timed(forward, repeats)
    _, twalls, _ = C.timed(with_theta, repeats)
    flags = info.sensitivity_flags or []
    # Rows per degenerate case of the Jacobians (docs/derivatives.md).
    flagged = {key: int(sum(1 for fl in flags if fl.get(key))) for key in
               ("weakly_active_rows", "relaxed", "fallback", "box_active", "nonunique_var", "unfiltered")}
    sources = sorted({str(c) for fl in flags for c in fl.get("x_columns", [])})
    status = getattr(info, "status", None)
    res = {
        "side": "drcbf",
        "batch": C.BATCH,
        "repeats": repeats,
        "wall_ns": walls,
        "median_wall_ns": float(np.median(walls)),
        "cpu_s": cpus,
        "forward_median_wall_ns": float(np.median(fwalls)),
        "with_theta_median_wall_ns": float(np.median(twalls)),
        "n_parameters": len(f.parameter_names),
        "finite": bool(np.isfinite(u).all() and np.isfinite(gx).all()),
        "rows_flagged": flagged,
        "x_column_sources": sources,
        "status_counts": None if status is None else {str(k): int(v) for k, v in zip(*np.unique(np.asarray(status), return_counts=True))},
        "active_rows": None,
        "versions": {"drcbf": md.version("drcbf"), "numpy": md.version("numpy")},
        "extension": drcbf._drcbf.__file__,
        "extension_debug_assertions": debug_assertions(drcbf._drcbf.__file__),
    }
    # Which rows the filter changed (active barrier rows): from the one-step API.
    res["active_rows"] = int(sum(any(f.step(x, un, w)[1].active) for x, un, w in zip(X, U, W)))
    # The VJP against central differences of f.step (h = 1e-6) on the first 100
    # rows, skipping rows whose active set changes within ±h.
    h, rels, skipped = 1e-6, [], 0
    for i in range(100):
        cols = []
        same = True
        act = tuple(f.step(X[i], U[i], W[i])[1].active)
        for which in ("x", "u"):
            for k in range(3):
                e = np.zeros(3)
                e[k] = h
                arg = (lambda d: (X[i] + d, U[i])) if which == "x" else (lambda d: (X[i], U[i] + d))
                up, ip = f.step(*arg(e), W[i])
                dn, idn = f.step(*arg(-e), W[i])
                same &= tuple(ip.active) == act == tuple(idn.active)
                cols.append(V[i] @ (up - dn) / (2 * h))
        if not same:
            skipped += 1
            continue
        fd = np.array(cols)
        ex = np.concatenate([gx[i], gu[i]])
        rels.append(np.max(np.abs(ex - fd)) / max(np.max(np.abs(fd)), 1e-9))
    res["vjp_vs_central_differences"] = {"rows": len(rels), "skipped": skipped,
                                         "max_rel": float(max(rels)), "median_rel": float(np.median(rels))}
    try:
        import jax
        import jax.numpy as jnp

        import drcbf.jax as djax
    except ImportError:
        res["jax_layer"] = None
    else:
        layer = djax.filter_layer(f)

        def through_layer():
            uu, vjp = jax.vjp(jax.vmap(lambda x, un, w: layer(x, un, samples=w), in_axes=(0, 0, 0)),
                              jnp.asarray(X), jnp.asarray(U), jnp.asarray(W))
            ox, ou, _ = vjp(jnp.asarray(V))
            return np.asarray(uu), np.asarray(ox), np.asarray(ou)

        through_layer()
        (lu, lx, lu_), lwalls, _ = C.timed(through_layer, repeats)
        res["jax_layer"] = {
            "median_wall_ns": float(np.median(lwalls)),
            "max_abs_diff_u": float(np.max(np.abs(lu - u))),
            "max_abs_diff_vjp": float(max(np.max(np.abs(lx - gx)), np.max(np.abs(lu_ - gu)))),
            "versions": {p: md.version(p) for p in ("jax", "jaxlib")},
        }
    C.save_result(out, u, gx, gu, res)


if __name__ == "__main__":
    main()
