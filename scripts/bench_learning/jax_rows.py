"""The risk rows of the QP in jax.numpy (shared by the qpax and cvxpylayers sides):
for state x, samples w (J, N) and risk weights π (J, N),

    c_jm = h_j(x) + w_jm,   R_j = Σ_m π_jm c_jm + Kε,   ∇R_j = Σ_m π_jm ∇h_j(x)
    a_j = ∇R_j·g(x),        b_j = −κ R_j

(the unicycle's f = 0, so the row has no ∇R·f term)."""
import jax.numpy as jnp

import common as C


def g_of(x):
    c, s = jnp.cos(x[..., 2]), jnp.sin(x[..., 2])
    z, o = jnp.zeros_like(c), jnp.ones_like(c)
    return jnp.stack(
        [jnp.stack([c, -s, z], -1), jnp.stack([s, c, z], -1), jnp.stack([z, z, o], -1)], -2
    )


def h_and_grad(x):
    """h_j(x, 0) (..., J) and ∇h_j (..., J, 3)."""
    d = x[..., None, :2] - jnp.asarray(C.CENTRES)
    h = jnp.asarray(C.RHO) ** 2 - jnp.sum(d * d, -1)
    grad = jnp.concatenate([-2.0 * d, jnp.zeros(d.shape[:-1] + (1,))], -1)
    return h, grad


def rows(x, w, pi):
    h, grad = h_and_grad(x)
    c = h[..., None] + w
    R = jnp.sum(pi * c, -1) + C.K * C.EPSILON
    grad_r = jnp.sum(pi, -1)[..., None] * grad
    a = jnp.einsum("...ji,...ik->...jk", grad_r, g_of(x))
    return a, -C.KAPPA * R
