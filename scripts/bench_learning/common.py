"""Shared pieces of scripts/bench-learning: the problem (plain numpy), timing and
reporting helpers. Each side (drcbf, cvxpylayers, qpax) runs in its own process
and imports only its own stack.

The problem: a batch of B = 1000 DR-CBF filter steps of a dubins-like robot — the
unicycle (state (x, y, θ), body-frame input (v_x, v_y, ω), f = 0, g = R(θ)), two
circle obstacles with the constraint h_j = ρ_j² − ‖r − c_j‖² + w (additive noise,
N = 100 samples per obstacle and row), the risk the worst-case CVaR over the
type-1 Wasserstein ball (α = 0.95, ε = 0.01, no support: R_j = CVaR_α(h_j + w) + Kε,
K = 1/(1 − α)), and the min-norm QP with the input box

    min ‖u − u_nom‖²   s.t.  ∇R_j·g(x) u ≤ −κ R_j  (j = 1, 2),   u_lo ≤ u ≤ u_hi

(∇R_j = Σ_m π_jm ∇h_j(x, w_m), π the risk weights). Forward: u* for every row;
backward: the VJP vᵀ∂u*/∂x and vᵀ∂u*/∂u_nom for a fixed random cotangent v.
"""
import json
import os
import pathlib
import platform
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent.parent
OUT = ROOT / "target" / "drcbf-bench"

BATCH = 1000
N = 100
ALPHA = 0.95
EPSILON = 0.01
K = 1.0 / (1.0 - ALPHA)
KAPPA = 4.0
NOISE_STD = 0.1
ROBOT_RADIUS = 0.1  # the unicycle's MJCF chassis radius, added to each obstacle's
# (name, centre, physical radius): as python/tests/_learn.py's filter.
OBSTACLES = [
    ("obstacle_0", np.array([1.6, 1.4]), 0.4),
    ("obstacle_1", np.array([2.5, 2.6]), 0.3),
]
RHO = np.array([r + ROBOT_RADIUS for _, _, r in OBSTACLES])
CENTRES = np.stack([c for _, c, _ in OBSTACLES])
U_LO = np.array([-2.0, -2.0, -3.0])
U_HI = np.array([2.0, 2.0, 3.0])
GOAL = np.array([3.0, 3.0])
SEED = 20261225


def scenario_dict(drcbf):
    """drcbf's filter of this problem: the built-in dubins scenario with the two
    obstacles, the ball, N, κ and the min-norm objective."""
    d = drcbf.scenario("dubins")
    d["obstacles"] = [
        {"kind": "circle", "name": name, "centre": c.tolist(), "radius": float(r)} for name, c, r in OBSTACLES
    ]
    d["filter"].update(
        kind="dr-cbf", measure="wasserstein-ball", alpha=ALPHA, epsilon=EPSILON, n_samples=N,
        sampling="per-episode", gains=[[KAPPA, 1.0]] * len(OBSTACLES),
    )
    d["controller_noise"] = {"kind": "gaussian", "mean": 0.0, "std": NOISE_STD}
    d["qp"]["objective"] = "min-norm"
    return d


def problem():
    """The batch: states X (B, 3) with both risks below 0 (the QP feasible),
    nominal inputs U (B, 3) toward the goal, samples W (B, 2, N), cotangent V (B, 3)."""
    rng = np.random.default_rng(SEED)
    xs = []
    while len(xs) < BATCH:
        p = rng.uniform([0.3, 0.3], [3.0, 3.0])
        d = np.linalg.norm(p - CENTRES, axis=1)
        # 0.5 m beyond each rim at most, and clear of R > 0 (CVaR + Kε ≈ 0.41 here).
        if np.all(d**2 > RHO**2 + 0.5) and np.any(d < RHO + 0.6):
            xs.append([p[0], p[1], rng.uniform(-np.pi, np.pi)])
    X = np.array(xs)
    U = np.empty((BATCH, 3))
    for i, x in enumerate(X):
        c, s = np.cos(x[2]), np.sin(x[2])
        e = GOAL - x[:2]
        e = 1.8 * e / max(np.linalg.norm(e), 1e-9)
        U[i] = [c * e[0] + s * e[1], -s * e[0] + c * e[1], rng.uniform(-1.0, 1.0)]
    W = rng.normal(0.0, NOISE_STD, size=(BATCH, len(OBSTACLES), N))
    V = rng.normal(size=(BATCH, 3))
    return X, U, W, V


def risk_weights(W):
    """The CVaR weights π of h + w (translation equivariant: those of w), (B, J, N):
    1/k on the k = (1 − α)N largest samples (k = 5 here, integral)."""
    k = int(round((1.0 - ALPHA) * N))
    idx = np.argsort(-W, axis=-1)[..., :k]
    pi = np.zeros_like(W)
    np.put_along_axis(pi, idx, 1.0 / k, axis=-1)
    return pi


def machine():
    model = platform.processor() or "unknown CPU"
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{os.cpu_count()} cores, {model}"


def cpu_seconds():
    import resource

    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def timed(fn, repeats):
    """Wall (ns) and CPU (s) of each of ``repeats`` calls of fn(); returns the last result."""
    walls, cpus, out = [], [], None
    for _ in range(repeats):
        c0, t0 = cpu_seconds(), time.perf_counter_ns()
        out = fn()
        walls.append(time.perf_counter_ns() - t0)
        cpus.append(cpu_seconds() - c0)
    return out, walls, cpus


def save_result(out, u, vjp_x, vjp_u, extra):
    """The side's figures to ``out`` (JSON) and its arrays beside it (.npz)."""
    out = pathlib.Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez(out.with_suffix(".npz"), u=u, vjp_x=vjp_x, vjp_u=vjp_u)
    write_json(out, extra)


def write_json(path, obj):
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(obj, indent=2))


def fmt_ns(ns):
    if ns is None:
        return "–"
    if ns < 1e3:
        return f"{ns:.0f} ns"
    if ns < 1e6:
        return f"{ns / 1e3:.2f} µs"
    if ns < 1e9:
        return f"{ns / 1e6:.2f} ms"
    return f"{ns / 1e9:.2f} s"
