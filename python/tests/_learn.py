"""What the layer tests (test_jax.py, test_torch.py) share: the dubins-like filter
(the unicycle, two circles, N = 100, the Wasserstein-ball CVaR, the min-norm QP
with the input box, one per-episode draw of samples), points where the barrier
rows are active and inactive, and finite differences of a loss through
``f.step`` (the filter's own step: nothing of the layers)."""

from __future__ import annotations

import numpy as np

import drcbf

OBSTACLES = [
    {"kind": "circle", "name": "obstacle_0", "centre": [1.6, 1.4], "radius": 0.4},
    {"kind": "circle", "name": "obstacle_1", "centre": [2.5, 2.6], "radius": 0.3},
]


def scenario(epsilon=0.01, k1=(4.0, 4.0)):
    d = drcbf.scenario("dubins")
    d["obstacles"] = [dict(o) for o in OBSTACLES]
    d["filter"].update(
        measure="wasserstein-ball",
        sampling="per-episode",
        epsilon=float(epsilon),
        gains=[[float(k), 1.0] for k in k1],
    )
    d["qp"]["objective"] = "min-norm"
    return d


def build(theta=None):
    """The filter at θ = (ε, κ₁ of obstacle 0, κ₁ of obstacle 1) (the defaults
    without θ)."""
    if theta is None:
        return drcbf.SafetyFilter.from_scenario(scenario())
    return drcbf.SafetyFilter.from_scenario(scenario(theta[0], theta[1:]))


def dubins2():
    """The filter the layer tests differentiate through."""
    return build()


def samples_of(f):
    """The filter's per-episode draw (made by its first step)."""
    f.step(np.zeros(f.state_dim), np.zeros(f.input_dim))
    return np.stack([np.asarray(f.samples(k)) for k in range(len(f.obstacles))])


# States 0.6–0.9 m from obstacle 0's centre driving at it (row active), and in the
# open (inactive); with nominal inputs inside the box.
ACTIVE_X = np.array([[1.0, 0.95, 0.3], [1.05, 0.9, -0.4], [1.9, 0.75, 1.2]])
ACTIVE_U = np.array([[1.5, 1.5, 0.0], [1.2, 1.6, 0.5], [-0.2, 1.4, -0.3]])
OPEN_X = np.array([[0.0, 0.0, 0.0], [0.3, 2.5, 0.7]])
OPEN_U = np.array([[0.5, 0.2, 0.1], [0.4, -0.3, 0.2]])


def perturbed(f, scale=1.3):
    """θ with ε and the gains scaled (the obstacles' geometry kept)."""
    th = np.array(f.parameters, dtype=np.float64, copy=True)
    for i, name in enumerate(f.parameter_names):
        if name == "epsilon" or name.startswith(("k1[", "k2[")):
            th[i] *= scale
    return th


def fd_grad(fun, z, h=1e-6):
    """Central differences of a scalar function of a 1-D array."""
    z = np.asarray(z, dtype=np.float64)
    g = np.empty_like(z)
    for i in range(z.size):
        e = np.zeros_like(z)
        e[i] = h
        g[i] = (fun(z + e) - fun(z - e)) / (2 * h)
    return g


def step_u(f, x, u, theta, samples):
    """``f.step``'s input at θ (f's parameters restored afterwards)."""
    before = np.array(f.parameters, copy=True)
    f.set_parameters(np.asarray(theta, dtype=np.float64))
    try:
        return np.asarray(f.step(np.asarray(x), np.asarray(u), samples)[0])
    finally:
        f.set_parameters(before)


def rel_err(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-12))


# The rollout of the tests: x_{k+1} = x_k + dt (f(x_k) + g(x_k) u_k), the unicycle's
# f = 0 and g = R(θ) (body-frame velocities), a proportional nominal toward the goal
# in the body frame, the loss the time-weighted distance to the goal.
DT = 0.02
STEPS = 100
GOAL = np.array([3.0, 3.0])
X0 = np.array([0.0, 0.0, 0.0])
GAIN = 0.6


def nominal_np(x, gain):
    c, s = np.cos(x[2]), np.sin(x[2])
    e = GOAL - x[:2]
    return np.array([gain * (c * e[0] + s * e[1]), gain * (-s * e[0] + c * e[1]), -gain * x[2]])


def rollout_np(f, x0, gain, theta, samples, steps=STEPS):
    """The loss and the per-step active flags, through ``f.step`` at θ."""
    before = np.array(f.parameters, copy=True)
    f.set_parameters(np.asarray(theta, dtype=np.float64))
    try:
        x = np.array(x0, dtype=np.float64)
        loss = 0.0
        active = []
        for _ in range(steps):
            u, info = f.step(x, nominal_np(x, gain), samples)
            active.append(bool(np.any(info.active)) if hasattr(info, "active") else None)
            c, s = np.cos(x[2]), np.sin(x[2])
            x = x + DT * np.array([c * u[0] - s * u[1], s * u[0] + c * u[1], u[2]])
            loss += DT * float(np.sum((x[:2] - GOAL) ** 2))
        return loss, active
    finally:
        f.set_parameters(before)
