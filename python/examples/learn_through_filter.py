"""Learning through the DR-CBF: gradient descent (JAX) on the nominal controller's
gain and the filter's barrier gain κ₁, through the filter, so that the Dubins car
of the `dubins` scenario reaches its goal sooner while staying safe.

The robot (the unicycle: x_{k+1} = x_k + dt g(x_k) u_k, g = R(θ), body-frame
velocities) drives from (0, 0) to (3, 3) past a circular obstacle whose rim is
noisy (h = ρ² − ‖r − c‖² + w, w ~ N(0, 0.1²)). The nominal is a proportional
controller toward the goal with gain k; the DR-CBF (the worst-case CVaR over a
Wasserstein ball, N = 100 samples drawn once for the episode, the min-norm QP with
the input box) filters it. The loss is the time integral of the distance to the
goal over 8 s — lower means there sooner — differentiated through 400 filter
steps by drcbf.jax's layer (exact Jacobians of the filtered input).

After every step of gradient descent the episode is replayed with the filter's
own `step` (no JAX) and every step with a risk R > 0 (the filter's condition
broken, on its samples) is counted; the script exits non-zero unless the loss fell
and that count stayed 0. It prints the loss per iteration and saves a loss plot
(with matplotlib; else it says it skipped it) to $LEARN_PLOT or the temp folder.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import numpy as np

try:
    import jax
    import jax.numpy as jnp
except ImportError:
    print("learn_through_filter: needs JAX (pip install jax); nothing to learn without it")
    sys.exit(0)

jax.config.update("jax_enable_x64", True)

import drcbf  # noqa: E402
import drcbf.jax  # noqa: E402

DT = 0.02
STEPS = 400
GOAL = np.array([3.0, 3.0])
X0 = np.array([0.0, 0.0, 0.0])
ITERATIONS = 30
LEARNING_RATE = 0.15

f = drcbf.SafetyFilter.from_scenario(
    "dubins",
    kind="dr-cbf",
    objective="min-norm",
    set={"filter.measure": "wasserstein-ball", "filter.sampling": "per-episode", "filter.gains": [[1.0, 1.0]]},
)
f.step(X0, np.zeros(3))  # the episode's draw of samples
S = np.stack([np.asarray(f.samples(k)) for k in range(len(f.obstacles))])
names = list(f.parameter_names)
K1 = [i for i, n in enumerate(names) if n.startswith("k1[")]
BASE = np.asarray(f.parameters, dtype=np.float64)
layer = drcbf.jax.filter_layer(f, samples=S)


def nominal(x, gain):
    c, s = jnp.cos(x[2]), jnp.sin(x[2])
    e = jnp.asarray(GOAL) - x[:2]
    return gain * jnp.array([c * e[0] + s * e[1], -s * e[0] + c * e[1], -x[2]])


def unpack(params):
    """(nominal gain, θ of the filter): both gains positive through exp."""
    gain = jnp.exp(params[0])
    theta = jnp.asarray(BASE).at[jnp.asarray(K1)].set(jnp.exp(params[1]))
    return gain, theta


def loss(params):
    gain, theta = unpack(params)

    def body(x, _):
        u = layer(x, nominal(x, gain), theta)
        c, s = jnp.cos(x[2]), jnp.sin(x[2])
        g = jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        x = x + DT * (g @ u)  # f(x) = 0 for the unicycle
        return x, DT * jnp.sqrt(jnp.sum((x[:2] - jnp.asarray(GOAL)) ** 2) + 1e-6)

    _, cost = jax.lax.scan(body, jnp.asarray(X0), None, length=STEPS)
    return jnp.sum(cost)


def replay(params):
    """The episode through f.step alone: (steps with R > 0, time to within 0.1 m of the goal, closest rim distance)."""
    gain, theta = (np.asarray(v) for v in unpack(jnp.asarray(params)))
    own = np.array(f.parameters, copy=True)
    f.set_parameters(theta)
    try:
        x = X0.copy()
        violations, reached, clearance = 0, None, np.inf
        for k in range(STEPS):
            c, s = np.cos(x[2]), np.sin(x[2])
            e = GOAL - x[:2]
            u_nom = gain * np.array([c * e[0] + s * e[1], -s * e[0] + c * e[1], -x[2]])
            u, info = f.step(x, u_nom, S)
            violations += int(np.any(np.asarray(info.risk) > 0.0))
            clearance = min(clearance, float(np.sqrt(max(0.25 - info.h[0], 0.0)) - 0.5))
            x = x + DT * np.array([c * u[0] - s * u[1], s * u[0] + c * u[1], u[2]])
            if reached is None and np.linalg.norm(x[:2] - GOAL) < 0.1:
                reached = (k + 1) * DT
        return violations, reached, clearance
    finally:
        f.set_parameters(own)


def main() -> int:
    t0 = time.perf_counter()
    value_and_grad = jax.jit(jax.value_and_grad(loss))
    params = jnp.array([np.log(0.3), np.log(1.0)])  # a slow nominal, the paper's κ₁ = 1
    losses, violations = [], []
    m = jnp.zeros(2)
    v = jnp.zeros(2)
    for it in range(ITERATIONS + 1):
        value, grad = value_and_grad(params)
        viol, reached, clearance = replay(params)
        losses.append(float(value))
        violations.append(viol)
        gain, theta = unpack(params)
        print(
            f"iteration {it:2d}: loss {float(value):8.4f}  nominal gain {float(gain):6.3f}  "
            f"κ₁ {float(theta[K1[0]]):6.3f}  goal reached at {'–' if reached is None else f'{reached:.2f} s'}  "
            f"closest to the rim {clearance:.3f} m  steps with R > 0: {viol}"
        )
        if it == ITERATIONS:
            break
        # Adam on the two log-gains.
        m = 0.9 * m + 0.1 * grad
        v = 0.999 * v + 0.001 * grad**2
        mh = m / (1 - 0.9 ** (it + 1))
        vh = v / (1 - 0.999 ** (it + 1))
        params = params - LEARNING_RATE * mh / (jnp.sqrt(vh) + 1e-12)
    took = time.perf_counter() - t0
    print(f"loss {losses[0]:.4f} -> {losses[-1]:.4f} in {ITERATIONS} iterations ({took:.1f} s); "
          f"steps with R > 0 in every episode: {max(violations)}")
    plot(losses)
    ok = True
    if not losses[-1] < 0.9 * losses[0]:
        print("FAILED: the loss did not fall by 10 %", file=sys.stderr)
        ok = False
    if max(violations) != 0:
        print("FAILED: some episode had steps with R > 0", file=sys.stderr)
        ok = False
    return 0 if ok else 1


def plot(losses):
    path = os.environ.get("LEARN_PLOT") or os.path.join(tempfile.gettempdir(), "drcbf_learn_through_filter_loss.png")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("no matplotlib: the loss plot is skipped (pip install matplotlib)")
        return
    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.plot(range(len(losses)), losses, marker="o")
    ax.set_xlabel("iteration")
    ax.set_ylabel("∫ distance to goal dt [m·s]")
    ax.set_title("Learning through the DR-CBF (dubins)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    print(f"loss plot: {path}")


if __name__ == "__main__":
    sys.exit(main())
