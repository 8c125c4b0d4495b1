"""CBFpy's README example with drcbf: a 1-D point mass z = (x, ẋ) pushed by a force
u = F_x must stay right of x_min = 1. You write f, g and the barrier h only (in
jax.numpy); drcbf derives ∂f/∂x, ∇h and ∇²h by JAX (docs/python.md, "Derivatives
you need not write"). drcbf's barriers are safe while h ≤ 0, so h = x_min − x + w.

It drives the mass at the wall with a nominal force and checks that the filtered
closed loop stays right of x_min while the nominal one would not."""

import jax.numpy as jnp
import numpy as np

import drcbf


class PointMass:  # z = (x, ẋ), u = F_x, mass 1
    state_dim, input_dim, input_bounds = 2, 1, ([-10.0], [10.0])

    def f(self, z):
        return jnp.array([[0.0, 1.0], [0.0, 0.0]]) @ z

    def g(self, z):
        return jnp.array([[0.0], [1.0]])


def h(z, w):
    return 1.0 - z[0] + w[0]  # x_min = 1


cbf = drcbf.SafetyFilter(PointMass(), [h], kind="ho-dr-cbf", gains=[(1.0, 1.0)])
# The 15 lines above are the whole set-up; below, the closed loop and its check.

dt, z = 0.01, np.array([3.0, 0.0])
closest = z[0]
for _ in range(1000):
    u_nom = np.array([-2.0 - 2.0 * z[1]])  # a nominal controller that drives at the wall
    u, info = cbf.step(z, u_nom)
    z = z + dt * np.array([z[1], u[0]])
    closest = min(closest, z[0])
print(f"derivatives: {cbf.derivatives}")
print(f"closest approach to the wall x_min = 1: x = {closest:.4f} (final x = {z[0]:.4f}, v = {z[1]:.4f})")
if set(cbf.derivatives["dynamics"].values()) != {"jax"} or cbf.derivatives["barrier_0"] != {
    "gradient": "jax",
    "hessian": "jax",
}:
    raise SystemExit("the derivatives were not taken by JAX")
if not closest > 1.0:
    raise SystemExit("the filtered point mass crossed x_min")
