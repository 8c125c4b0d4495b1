"""Your own dynamics and barrier, filtered by the high-order DR-CBF.

The Python port of the Rust example `examples/wall_double_integrator.rs`, with
the same numbers. A planar double integrator ẍ = u (state (pₓ, p_y, vₓ, v_y),
|u| ≤ 2 m/s²) is pushed by its nominal controller towards pₓ = 3 through a wall
at pₓ = 1 whose position is uncertain: h(x, w) = pₓ − (1 − w) ≤ 0 with
w ~ N(0, 0.05²) (the wall may be closer). The model is a plain Python object
with f, g, ∂f/∂x and the input box; the barrier one with value, gradient and
Hessian. The filter derives the relative degree itself (∇h·g = 0 but
∇(L_f h)·g ≠ 0, so 2) and is `ho-dr-cbf`, the exact high-order DR-CBF on the
worst-case CVaR over a W1 ball. The closed loop is integrated with RK4; the
robot stops short of the wall by the risk's margin — the noise's upper tail
(CVaR₀.₉₅ of N(0, 0.05²) ≈ 0.10 m) plus the ball's ε/(1 − α) = 0.2 m — and
the slack the class-K gains leave: closest approach 0.3020 m, as in Rust.

Run: python wall_double_integrator.py   (exits 1 if the wall is approached
closer than 0.25 m)
"""

import sys

import numpy as np

import drcbf


class DoubleIntegrator:
    """ẋ = (v, 0) + (0, I) u."""

    state_dim = 4
    input_dim = 2
    input_bounds = ([-2.0, -2.0], [2.0, 2.0])

    def f(self, x):
        return np.array([x[2], x[3], 0.0, 0.0])

    def g(self, x):
        g = np.zeros((4, 2))
        g[2, 0] = 1.0
        g[3, 1] = 1.0
        return g

    def jac_f(self, x):
        j = np.zeros((4, 4))
        j[0, 2] = 1.0
        j[1, 3] = 1.0
        return j


class Wall:
    """h(x, w) = pₓ − (wall − w): safe while h ≤ 0. The noise enters additively."""

    name = "wall"
    noise_dim = 1
    noise_entry = "additive"

    def __init__(self, at_m):
        self.at_m = at_m

    def value(self, x, w):
        return x[0] - (self.at_m - w[0])

    def gradient(self, x, w):
        return np.array([1.0, 0.0, 0.0, 0.0])

    def hessian(self, x, w):
        return np.zeros((4, 4))


def rk4_step(model, x, u, dt):
    """One RK4 step of ẋ = f(x) + g(x)u (drcbf::dynamics::rk4_step, same order)."""

    def xdot(y):
        return model.f(y) + model.g(y) @ u

    k1 = xdot(x)
    k2 = xdot(x + k1 * (0.5 * dt))
    k3 = xdot(x + k2 * (0.5 * dt))
    k4 = xdot(x + k3 * dt)
    return x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0)


def main():
    model = DoubleIntegrator()
    filt = drcbf.SafetyFilter(
        model,
        [Wall(1.0)],
        kind="ho-dr-cbf",
        measure="wasserstein-ball",
        alpha=0.95,
        epsilon=0.01,
        n_samples=200,
        noise=drcbf.Noise.gaussian(0.0, 0.05),
        gains=[(2.0, 2.0)],
        seed=7,
    )
    assert filt.relative_degree == 2, "derived from ∇h·g = 0, ∇(L_f h)·g ≠ 0"
    dt = 0.01
    x = np.zeros(4)
    closest = np.inf
    for k in range(600):
        # Nominal: a PD pull to pₓ = 3 (through the wall), p_y = 0.
        u_nom = np.array([2.0 * (3.0 - x[0]) - 2.0 * x[2], -2.0 * x[1] - 2.0 * x[3]])
        u, _info = filt.step(x, u_nom, t=k * dt)
        x = rk4_step(model, x, u, dt)
        closest = min(closest, 1.0 - x[0])
    print(
        "double integrator vs uncertain wall (ho-dr-cbf, α = 0.95, ε = 0.01, N = 200, seed 7): "
        f"closest approach {closest:.4f} m, final pₓ = {x[0]:.4f} m"
    )
    # The filter keeps the worst-case CVaR ≤ 0: the robot must stay short of the
    # nominal wall by at least that margin, ≈ 0.30 m.
    if not np.isfinite(closest) or closest <= 0.25:
        print(f"the wall was approached to {closest} m", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
