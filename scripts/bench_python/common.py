"""Shared pieces of scripts/bench-python: the problem data, timing and reporting helpers.

Everything here is plain numpy, so each benchmark part (drcbf, CBFpy, cvxpylayers)
runs in its own process and imports only its own stack.
"""
import json
import os
import pathlib
import platform
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent.parent
OUT = ROOT / "target" / "drcbf-bench"

# drcbf's `dubins` scenario (crates/drcbf-core/scenarios/dubins.toml, models/unicycle.xml):
# unicycle state (x, y, θ), body-frame input (v_x, v_y, ω) with the MJCF ctrlrange box.
OBSTACLE_CENTRE = np.array([1.6, 1.4])
OBSTACLE_RADIUS = 0.4
ROBOT_RADIUS = 0.1  # the MJCF chassis radius, added to the obstacle's
RHO = OBSTACLE_RADIUS + ROBOT_RADIUS
KAPPA1 = 4.0
U_LO = np.array([-2.0, -2.0, -3.0])
U_HI = np.array([2.0, 2.0, 3.0])

# The timed state and nominal input: 0.75 m from the obstacle's centre, driving at it,
# so the barrier row is active (the filter changes the input) in every timed step.
X_TEST = np.array([1.0, 0.95, 0.3])
U_NOM = np.array([1.5, 1.5, 0.0])

# Risk batch (figure 3).
RISK_BATCH = 1000
RISK_N = 100
RISK_ALPHA = 0.95
RISK_EPSILON = 0.01
RISK_SEED = 20240501


def risk_samples():
    """The (1000, 100) batch of sample sets: per set a barrier value h0 ~ U(-0.5, 0)
    plus the scenario's additive noise N(0, 0.1²), the same in every process."""
    rng = np.random.default_rng(RISK_SEED)
    h0 = rng.uniform(-0.5, 0.0, size=(RISK_BATCH, 1))
    return h0 + rng.normal(0.0, 0.1, size=(RISK_BATCH, RISK_N))


def rot_g(theta):
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def reference_cbf_input(x, u_nom):
    """The vanilla CBF QP min ‖u − u_nom‖² s.t. ∇h·g u ≤ −κ₁h, U_LO ≤ u ≤ U_HI, solved
    exactly in numpy (one half-space and a box: bisection on the row's multiplier).
    Used only to check that each library solved the QP it was given. Returns (u, μ),
    μ the row's multiplier (0 when the row is inactive)."""
    d = x[:2] - OBSTACLE_CENTRE
    h = RHO**2 - d @ d
    a = np.concatenate([-2.0 * d, [0.0]]) @ rot_g(x[2])
    b = -KAPPA1 * h

    def u_of(mu):
        return np.clip(u_nom - 0.5 * mu * a, U_LO, U_HI)

    if a @ u_of(0.0) <= b:
        return u_of(0.0), 0.0
    lo, hi = 0.0, 1.0
    while a @ u_of(hi) > b:
        hi *= 2.0
        if hi > 1e12:
            raise RuntimeError("reference CBF QP infeasible")
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if a @ u_of(mid) > b:
            lo = mid
        else:
            hi = mid
    return u_of(hi), hi


def closed_form_risk(S, alpha, epsilon):
    """CVaR_α + ε/(1 − α) per row of S and its weights ∂R/∂c (uniform p, βN integral only)."""
    n = S.shape[1]
    k = (1.0 - alpha) * n
    kk = int(round(k))
    if abs(k - kk) > 1e-9 or kk < 1:
        raise ValueError("closed_form_risk handles integral (1 − α)N only")
    idx = np.argsort(-S, axis=1)[:, :kk]
    w = np.zeros_like(S)
    np.put_along_axis(w, idx, 1.0 / kk, axis=1)
    return (w * S).sum(axis=1) + epsilon / (1.0 - alpha), w


def percentiles_ns(samples_ns):
    a = np.asarray(samples_ns, dtype=np.float64)
    return {
        "n": int(a.size),
        "p50_ns": float(np.percentile(a, 50)),
        "p99_ns": float(np.percentile(a, 99)),
        "mean_ns": float(a.mean()),
    }


def time_calls(fn, calls, warmup):
    """Per-call durations (ns) of fn() by time.perf_counter_ns around each call."""
    for _ in range(warmup):
        fn()
    out = np.empty(calls, dtype=np.int64)
    pc = time.perf_counter_ns
    for i in range(calls):
        t0 = pc()
        fn()
        out[i] = pc() - t0
    return out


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
