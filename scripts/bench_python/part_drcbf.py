"""Figures 1–4, drcbf's side, from the installed `drcbf` package. Own process (jax is
imported only for the last figure, the JAX-traced callbacks).

    python part_drcbf.py OUT.json CALLS RISK_REPEATS
"""
import importlib.metadata as md
import os
import resource
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common as C  # noqa: E402

import drcbf  # noqa: E402

DR_SET = {"filter.measure": "wasserstein-ball", "filter.n_samples": 100,
          "qp.objective": "min-norm"}
WARMUP = 1000


def step_stats(f, calls):
    """Python-timed f.step beside Rust-timed f.time_steps on the same filter."""
    x, u = C.X_TEST.copy(), C.U_NOM.copy()
    py = C.time_calls(lambda: f.step(x, u), calls, WARMUP)
    # The lean call (the input only, no diagnostics object), as CBFpy's returns.
    lean = C.time_calls(lambda: f.filter(x, u), calls, WARMUP)
    rust = np.asarray(f.time_steps(x, u, calls), dtype=np.int64)
    # The crossing alone: a call that converts x and u_nom and returns an empty array.
    cross = C.time_calls(lambda: f.time_steps(x, u, 0), calls, WARMUP)
    if rust.shape != (calls,):
        raise RuntimeError(f"time_steps returned shape {rust.shape}, expected ({calls},)")
    return {"python": C.percentiles_ns(py), "lean": C.percentiles_ns(lean),
            "rust": C.percentiles_ns(rust),
            "crossing": C.percentiles_ns(cross)}


class PyUnicycle:
    """The paper's unicycle as a Python dynamics object (numpy in/out)."""
    state_dim = 3
    input_dim = 3
    input_bounds = (C.U_LO.copy(), C.U_HI.copy())

    def f(self, x):
        return np.zeros(3)

    def g(self, x):
        return C.rot_g(x[2])

    def jac_f(self, x):
        return np.zeros((3, 3))


class PyUnicycleEval(PyUnicycle):
    """The same with the fused `eval(x) -> (f, g, jac_f)`: one call for the three."""

    def eval(self, x):
        return np.zeros(3), C.rot_g(x[2]), np.zeros((3, 3))


class PyCircle:
    """The dubins obstacle's barrier h(x, w) = ρ² − ‖r − c‖² + w (safe while h ≤ 0)."""
    noise_dim = 1
    noise_entry = "additive"

    def __init__(self, name="obstacle_0", centre=C.OBSTACLE_CENTRE):
        self.name, self.centre = name, np.asarray(centre, dtype=float)

    def value(self, x, w):
        d = np.asarray(x)[:2] - self.centre
        return C.RHO**2 - d @ d + float(np.sum(w))

    def gradient(self, x, w):
        d = np.asarray(x)[:2] - self.centre
        return np.array([-2.0 * d[0], -2.0 * d[1], 0.0])

    def hessian(self, x, w):
        return np.diag([-2.0, -2.0, 0.0])


# The callback figures' second obstacle: off the timed state's path (its row is
# inactive), so the input equals the built-in one-obstacle filter's.
SECOND_CENTRE = np.array([-1.5, 2.5])


def callback_filter(dynamics, barriers):
    return drcbf.SafetyFilter(dynamics=dynamics, barriers=barriers, kind="dr-cbf",
                              measure="wasserstein-ball", alpha=0.95, epsilon=0.01,
                              n_samples=100, noise=drcbf.Noise.gaussian(0.0, 0.1),
                              gains=[(4.0, 1.0)], seed=1)


def jax_callback_filter():
    """Dynamics f, g and barriers h(x, w) only, in jax.numpy: ∂f/∂x, ∇h, ∇²h by JAX."""
    import jax  # noqa: F401 - the user's script imports jax
    import jax.numpy as jnp

    class JaxUnicycle:
        state_dim, input_dim = 3, 3
        input_bounds = (C.U_LO.copy(), C.U_HI.copy())

        def f(self, x):
            return jnp.zeros(3)

        def g(self, x):
            c, s = jnp.cos(x[2]), jnp.sin(x[2])
            return jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def circle(centre):
        def h(x, w):
            return C.RHO**2 - jnp.sum((x[:2] - jnp.asarray(centre)) ** 2) + w[0]
        return h

    f = callback_filter(JaxUnicycle(), [circle(C.OBSTACLE_CENTRE), circle(SECOND_CENTRE)])
    if set(f.derivatives["dynamics"].values()) != {"jax"}:
        raise RuntimeError(f"the JAX callbacks were not traced: {f.derivatives}")
    return f


def debug_assertions(path):
    """Whether the extension module was compiled as a dev-profile build: its code then
    checks integer overflow, so its symbol table names core's
    `panic_const_add_overflow`, which the `wheel` profile of `pip install ./python`
    (release, overflow checks off in every crate) does not carry. (Core's
    `precondition_check`s, the former test, are also left in by the wheel profile's
    unoptimised crates — drcbf-lab, drcbf-record and the "*" dependencies — since
    commit 55af7ad, so they no longer tell the profiles apart.)"""
    import mmap
    with open(path, "rb") as fh, mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as mm:
        return mm.find(b"panic_const_add_overflow") != -1


def cpu_seconds():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def main():
    out, calls, risk_repeats = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    res = {"versions": {"drcbf": md.version("drcbf"), "numpy": md.version("numpy")},
           "drcbf_file": drcbf.__file__,
           "extension": drcbf._drcbf.__file__,
           "extension_debug_assertions": debug_assertions(drcbf._drcbf.__file__)}

    # 1. DR-CBF step, built-in dubins.
    f = drcbf.SafetyFilter.from_scenario("dubins", kind="dr-cbf", set=DR_SET, seed=1)
    u, _ = f.step(C.X_TEST, C.U_NOM)
    res["dr_cbf"] = step_stats(f, calls)
    res["dr_cbf"]["u"] = np.asarray(u).tolist()

    # 2. Vanilla CBF step, same problem. Its row uses h(x, 0) only; the samples feed
    # just the observed-risk diagnostic, so the CBF-to-CBF comparison draws N = 1
    # (CBFpy computes no risk). The step at the scenario's N = 100 is reported too.
    fc = drcbf.SafetyFilter.from_scenario("dubins", kind="cbf",
                                          set={"qp.objective": "min-norm", "filter.n_samples": 1},
                                          seed=1)
    u, _ = fc.step(C.X_TEST, C.U_NOM)
    res["cbf"] = step_stats(fc, calls)
    f100 = drcbf.SafetyFilter.from_scenario("dubins", kind="cbf",
                                            set={"qp.objective": "min-norm"}, seed=1)
    u100, _ = f100.step(C.X_TEST, C.U_NOM)
    res["cbf_n100"] = step_stats(f100, calls)
    if not np.array_equal(np.asarray(u), np.asarray(u100)):
        raise RuntimeError(f"the CBF input depends on N: {u} vs {u100}")
    res["cbf"]["u"] = np.asarray(u).tolist()
    ref, _ = C.reference_cbf_input(C.X_TEST, C.U_NOM)
    res["cbf"]["max_abs_diff_vs_reference"] = float(np.max(np.abs(np.asarray(u) - ref)))

    # 3. Risk with gradients on 1000 sample sets.
    S = C.risk_samples()
    kw = dict(measure="wasserstein-ball", alpha=C.RISK_ALPHA, epsilon=C.RISK_EPSILON,
              support=None)
    r = drcbf.risk(S, **kw)
    for _ in range(2):
        drcbf.risk(S, **kw)
    walls, cpus = [], []
    for _ in range(risk_repeats):
        c0, t0 = cpu_seconds(), time.perf_counter_ns()
        r = drcbf.risk(S, **kw)
        walls.append(time.perf_counter_ns() - t0)
        cpus.append(cpu_seconds() - c0)
    value = np.asarray(r.value)
    weights = np.asarray(r.weights)
    if value.shape != (S.shape[0],) or weights.shape != S.shape:
        raise RuntimeError(f"risk shapes {value.shape}, {weights.shape} for S {S.shape}")
    np.save(C.OUT / "python-drcbf-values.npy", value)
    np.save(C.OUT / "python-drcbf-weights.npy", weights)
    closed, w = C.closed_form_risk(S, C.RISK_ALPHA, C.RISK_EPSILON)
    res["risk"] = {"max_abs_value_diff_vs_closed_form": float(np.max(np.abs(value - closed))),
                   "max_abs_weight_diff_vs_closed_form": float(np.max(np.abs(weights - w))),
                   "repeats": risk_repeats, "wall_ns": walls,
                   "median_wall_ns": float(np.median(walls)), "cpu_s": cpus}

    # 3b. The same batch on drcbf's program path (its LP on Clarabel, duals as weights).
    rp = drcbf.risk(S, path="program", **kw)
    walls = []
    for _ in range(max(1, risk_repeats // 4)):
        t0 = time.perf_counter_ns()
        rp = drcbf.risk(S, path="program", **kw)
        walls.append(time.perf_counter_ns() - t0)
    res["risk_program"] = {
        "median_wall_ns": float(np.median(walls)), "repeats": len(walls),
        "max_abs_value_diff_vs_closed_form": float(np.max(np.abs(np.asarray(rp.value) - closed))),
        "max_abs_weight_diff_vs_closed_form": float(np.max(np.abs(np.asarray(rp.weights) - w))),
    }

    # 4. DR-CBF step with Python-callback dynamics and two barriers: hand-written
    # numpy derivatives (f, g, jac_f as three methods; then fused into `eval`), and
    # f, g, h only in jax.numpy with the derivatives by JAX.
    two = [PyCircle(), PyCircle("obstacle_1", SECOND_CENTRE)]
    cases = [("callback", lambda: callback_filter(PyUnicycle(), two)),
             ("callback_eval", lambda: callback_filter(PyUnicycleEval(), two)),
             ("callback_jax", jax_callback_filter)]
    for key, build in cases:
        fp = build()
        u, _ = fp.step(C.X_TEST, C.U_NOM)
        res[key] = step_stats(fp, calls)
        res[key]["u"] = np.asarray(u).tolist()
        res[key]["derivatives"] = fp.derivatives
    import jax
    res["versions"]["jax"] = jax.__version__
    C.write_json(out, res)


if __name__ == "__main__":
    main()
