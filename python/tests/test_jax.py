"""drcbf.jax: the filter layer and the risk as JAX functions. Values against
``f.step`` and ``drcbf.risk``; ``jax.grad`` of losses (one step, and a 100-step
rollout of the unicycle written in jax.numpy) against central differences of the
same losses computed through ``f.step``; jit, vmap (one batched engine call),
and the refusals of wrong shapes and dtypes."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from typing import Any

import numpy as np
import pytest

import drcbf

# JAX is imported when this module's tests start, not when pytest collects it: with
# `jax` in sys.modules earlier tests' callback filters would derive with JAX, and
# test_gym's AsyncVectorEnv then forks a process with JAX's threads running.
jax: Any = None
jnp: Any = None
djax: Any = None


@pytest.fixture(autouse=True, scope="module")
def _jax_modules():
    global jax, jnp, djax
    import jax as jax_
    import jax.numpy as jnp_

    jax_.config.update("jax_enable_x64", True)
    import drcbf.jax as djax_

    jax, jnp, djax = jax_, jnp_, djax_

from _learn import (  # noqa: E402
    ACTIVE_U,
    ACTIVE_X,
    DT,
    GAIN,
    GOAL,
    OPEN_U,
    OPEN_X,
    STEPS,
    X0,
    dubins2,
    perturbed,
    fd_grad,
    rel_err,
    rollout_np,
    samples_of,
    step_u,
)


@pytest.fixture(scope="module")
def filt():
    return dubins2()


@pytest.fixture(scope="module")
def S(filt):
    return samples_of(filt)


def _run(code):
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=120)


def test_importing_drcbf_does_not_import_jax():
    r = _run("import sys, drcbf; print('jax' in sys.modules)")
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "False"


def test_drcbf_jax_without_jax_says_pip_install_jax():
    # sys.modules["jax"] = None makes `import jax` fail as if it were not installed.
    r = _run(
        """
        import sys
        sys.modules["jax"] = None
        import drcbf
        try:
            import drcbf.jax
        except ImportError as e:
            print("ImportError:", e)
        """
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("ImportError:") and "pip install jax" in r.stdout, r.stdout


def test_drcbf_torch_without_torch_says_pip_install_torch():
    # (Here, not in test_torch.py, which is skipped where torch is missing.)
    r = _run(
        """
        import sys
        sys.modules["torch"] = None
        import drcbf
        try:
            import drcbf.torch
        except ImportError as e:
            print("ImportError:", e)
        """
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("ImportError:") and "pip install torch" in r.stdout, r.stdout


# --- the layer's values ------------------------------------------------------


def test_layer_equals_step(filt, S):
    layer = djax.filter_layer(filt, samples=S)
    theta = filt.parameters
    for x, u in zip(np.vstack([ACTIVE_X, OPEN_X]), np.vstack([ACTIVE_U, OPEN_U])):
        want = filt.step(x, u, S)[0]
        got = np.asarray(layer(jnp.asarray(x), jnp.asarray(u)))
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-13)
        got = np.asarray(layer(jnp.asarray(x), jnp.asarray(u), jnp.asarray(theta)))
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-13)
    # The test points are what they claim: the rows are active, then not.
    assert all(any(filt.step(x, u, S)[1].active) for x, u in zip(ACTIVE_X, ACTIVE_U))
    assert not any(any(filt.step(x, u, S)[1].active) for x, u in zip(OPEN_X, OPEN_U))


def test_layer_at_other_parameters_equals_step_there_and_restores_the_filter(filt, S):
    layer = djax.filter_layer(filt, samples=S)
    theta = filt.parameters.copy()
    other = perturbed(filt)
    x, u = ACTIVE_X[0], ACTIVE_U[0]
    got = np.asarray(layer(jnp.asarray(x), jnp.asarray(u), jnp.asarray(other)))
    np.testing.assert_array_equal(filt.parameters, theta)
    want = step_u(filt, x, u, other, S)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-13)
    assert np.max(np.abs(want - filt.step(x, u, S)[0])) > 1e-3  # θ matters here


def test_batch_axis_vmap_and_jit_equal_the_loop(filt, S):
    layer = djax.filter_layer(filt, samples=S)
    X = np.vstack([ACTIVE_X, OPEN_X])
    U = np.vstack([ACTIVE_U, OPEN_U])
    want = np.stack([filt.step(x, u, S)[0] for x, u in zip(X, U)])
    batch = np.asarray(layer(jnp.asarray(X), jnp.asarray(U)))
    vm = np.asarray(jax.vmap(layer)(jnp.asarray(X), jnp.asarray(U)))
    jv = np.asarray(jax.jit(jax.vmap(layer))(jnp.asarray(X), jnp.asarray(U)))
    for got in (batch, vm, jv):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-13)
    # vmap over θ as well (rows grouped by θ on the host).
    thetas = np.stack([perturbed(filt, s) for s in (1.0, 1.2, 1.0, 0.8, 1.2)])
    got = np.asarray(jax.vmap(layer)(jnp.asarray(X), jnp.asarray(U), jnp.asarray(thetas)))
    want = np.stack([step_u(filt, x, u, th, S) for x, u, th in zip(X, U, thetas)])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-13)


class _Counting:
    """The filter with its step_batch calls counted (the real filter's numbers)."""

    def __init__(self, f):
        self._f = f
        self.calls = []

    def __getattr__(self, name):
        return getattr(self._f, name)

    def step_batch(self, X, *a, **kw):
        self.calls.append((np.shape(X)[0], kw.get("jacobians"), kw.get("theta")))
        return self._f.step_batch(X, *a, **kw)


def test_vmap_is_one_batched_call_forward_and_backward(filt, S):
    counted = _Counting(filt)
    layer = djax.filter_layer(counted, samples=S)
    X = jnp.asarray(np.vstack([ACTIVE_X, OPEN_X]))
    U = jnp.asarray(np.vstack([ACTIVE_U, OPEN_U]))
    jax.vmap(layer)(X, U).block_until_ready()
    assert [c[:2] for c in counted.calls] == [(5, False)]  # no Jacobians without a gradient
    counted.calls.clear()
    # Only x differentiated: the engine skips the θ columns (theta=False) ...
    g = jax.grad(lambda X: jnp.sum(jax.vmap(layer)(X, U) ** 2))(X)
    g.block_until_ready()
    assert counted.calls == [(5, True, False)]
    counted.calls.clear()
    # ... and computes them when θ is differentiated too; ∂/∂x is the same.
    th = jnp.asarray(filt.parameters)
    g2, _ = jax.grad(lambda X, th: jnp.sum(jax.vmap(layer, in_axes=(0, 0, None))(X, U, th) ** 2), argnums=(0, 1))(X, th)
    assert counted.calls == [(5, True, True)]
    np.testing.assert_array_equal(np.asarray(g), np.asarray(g2))


# --- derivatives ---------------------------------------------------------------


W = np.array([0.7, -1.3, 0.4])


def _loss_np(u):
    return float(W @ u + 0.5 * u @ u)


def _loss_jnp(u):
    return jnp.dot(jnp.asarray(W), u) + 0.5 * jnp.dot(u, u)


@pytest.mark.parametrize("k", range(len(ACTIVE_X) + len(OPEN_X)))
def test_grad_of_a_loss_through_one_step_equals_finite_differences(filt, S, k):
    x = np.vstack([ACTIVE_X, OPEN_X])[k]
    u = np.vstack([ACTIVE_U, OPEN_U])[k]
    th = filt.parameters.copy()
    layer = djax.filter_layer(filt, samples=S)
    gx, gu, gt = jax.grad(lambda a, b, c: _loss_jnp(layer(a, b, c)), argnums=(0, 1, 2))(
        jnp.asarray(x), jnp.asarray(u), jnp.asarray(th)
    )
    # Away from active-set changes: the same rows active at every difference point.
    act = tuple(filt.step(x, u, S)[1].active)
    fx = fd_grad(lambda z: _loss_np(step_u(filt, z, u, th, S)), x)
    fu = fd_grad(lambda z: _loss_np(step_u(filt, x, z, th, S)), u)
    ft = fd_grad(lambda z: _loss_np(step_u(filt, x, u, z, S)), th)
    for e in np.eye(3) * 1e-6:
        assert tuple(filt.step(x + e, u, S)[1].active) == act
    for got, want, name in ((gx, fx, "x"), (gu, fu, "u_nom"), (gt, ft, "theta")):
        assert rel_err(got, want) <= 1e-6, (name, np.asarray(got), want)
    if k < len(ACTIVE_X):
        # An active row: the state moves the input (a test that can fail).
        assert np.max(np.abs(fx)) > 1e-3 and np.max(np.abs(ft)) > 1e-6
    else:
        # Free: u = u_nom, so ∂L/∂u_nom is the loss's own gradient and x, θ do nothing.
        np.testing.assert_allclose(np.asarray(gu), W + u, atol=1e-9)
        assert np.max(np.abs(np.asarray(gx))) < 1e-9 and np.max(np.abs(np.asarray(gt))) < 1e-9


def _rollout_jnp(layer):
    def loss(x0, gain, theta):
        def body(x, _):
            c, s = jnp.cos(x[2]), jnp.sin(x[2])
            e = jnp.asarray(GOAL) - x[:2]
            u_nom = gain * jnp.array([c * e[0] + s * e[1], -s * e[0] + c * e[1], -x[2]])
            u = layer(x, u_nom, theta)
            # x_{k+1} = x_k + dt (f(x_k) + g(x_k) u_k): the unicycle, f = 0, g = R(θ).
            g = jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            x = x + DT * (jnp.zeros(3) + g @ u)
            return x, DT * jnp.sum((x[:2] - jnp.asarray(GOAL)) ** 2)

        _, costs = jax.lax.scan(body, x0, None, length=STEPS)
        return jnp.sum(costs)

    return loss


def test_grad_through_a_100_step_rollout_equals_finite_differences(filt, S):
    layer = djax.filter_layer(filt, samples=S)
    loss = _rollout_jnp(layer)
    gain = GAIN
    th = filt.parameters.copy()
    value, (gx, gg, gt) = jax.jit(jax.value_and_grad(loss, argnums=(0, 1, 2)))(
        jnp.asarray(X0), jnp.asarray(gain), jnp.asarray(th)
    )
    want, active = rollout_np(filt, X0, gain, th, S)
    assert abs(float(value) - want) <= 1e-10 * abs(want)
    # The rollout meets the obstacle: the row is active on some steps and not others.
    assert 5 <= sum(active) <= STEPS - 5, sum(active)
    fx = fd_grad(lambda z: rollout_np(filt, z, gain, th, S)[0], X0)
    fg = fd_grad(lambda z: rollout_np(filt, X0, z[0], th, S)[0], np.array([gain]))
    ft = fd_grad(lambda z: rollout_np(filt, X0, gain, z, S)[0], th)
    for got, fd, name in ((gx, fx, "x0"), (np.atleast_1d(gg), fg, "gain"), (gt, ft, "theta")):
        assert rel_err(got, fd) <= 1e-6, (name, np.asarray(got), fd)
    # Eager gives the same gradient as jit.
    ex = jax.grad(loss, argnums=2)(jnp.asarray(X0), jnp.asarray(gain), jnp.asarray(th))
    np.testing.assert_allclose(np.asarray(ex), np.asarray(gt), rtol=1e-12, atol=1e-14)


def test_vmap_of_grad_equals_the_per_row_grads(filt, S):
    layer = djax.filter_layer(filt, samples=S)
    X = jnp.asarray(ACTIVE_X)
    U = jnp.asarray(ACTIVE_U)
    g1 = jax.grad(lambda x, u: _loss_jnp(layer(x, u)))
    batched = jax.jit(jax.vmap(g1))(X, U)
    rows = jnp.stack([g1(x, u) for x, u in zip(X, U)])
    np.testing.assert_allclose(np.asarray(batched), np.asarray(rows), rtol=1e-12, atol=1e-14)


# --- refusals ---------------------------------------------------------------------


def test_wrong_shapes_and_dtypes_raise(filt, S):
    layer = djax.filter_layer(filt, samples=S)
    x, u = jnp.asarray(ACTIVE_X[0]), jnp.asarray(ACTIVE_U[0])
    with pytest.raises(ValueError, match=r"x must have shape \(\.\.\., 3\)"):
        layer(jnp.zeros(4), u)
    with pytest.raises(ValueError, match=r"u_nom must have shape \(\.\.\., 3\)"):
        layer(x, jnp.zeros(2))
    with pytest.raises(ValueError, match="theta must have shape"):
        layer(x, u, jnp.zeros(len(filt.parameters) + 1))
    with pytest.raises(ValueError, match="batch axes do not match"):
        layer(jnp.zeros((4, 3)), jnp.zeros((5, 3)))
    with pytest.raises(TypeError, match="x must be float64.*float32"):
        layer(np.zeros(3, dtype=np.float32), u)
    with pytest.raises(TypeError, match="u_nom must be float64.*int"):
        layer(x, np.zeros(3, dtype=np.int32))
    with pytest.raises(ValueError, match="one row per obstacle"):
        layer(x, u, samples=jnp.zeros((3, 100)))
    with pytest.raises(ValueError, match="one row per obstacle"):
        djax.filter_layer(filt, samples=np.zeros((1, 100)))
    # Under jit the checks run at trace time, with the same messages.
    with pytest.raises(ValueError, match=r"x must have shape"):
        jax.jit(layer)(jnp.zeros(2), u)
    # A CLF-objective filter makes its own nominal: no layer over u_nom.
    clf = drcbf.SafetyFilter.from_scenario("dubins")
    if hasattr(clf, "parameter_names"):
        with pytest.raises(ValueError, match="min-norm"):
            djax.filter_layer(clf)
    with pytest.raises(TypeError, match="step_batch"):
        djax.filter_layer(object())


def test_float32_with_x64_disabled_says_how_to_enable_it():
    r = _run(
        """
        import jax, jax.numpy as jnp
        import drcbf.jax as djax
        try:
            djax.risk(jnp.zeros(10), measure="cvar")
        except TypeError as e:
            print(e)
        """
    )
    assert r.returncode == 0, r.stderr
    assert "float32" in r.stdout and "jax_enable_x64" in r.stdout, r.stdout


# --- the risk ---------------------------------------------------------------------

RISK_CASES = [
    dict(measure="cvar", alpha=0.9),
    dict(measure="wasserstein-ball", alpha=0.95, epsilon=0.02),
    dict(measure="wasserstein-ball", alpha=0.9, epsilon=0.05, support=(-0.4, 0.4)),
    dict(measure="mean"),
    dict(measure="gaussian", alpha=0.95),
    dict(measure="wasserstein-penalty", alpha=0.9, support=(-0.4, 0.4), lam=0.5),
]


@pytest.mark.parametrize("case", RISK_CASES, ids=[c["measure"] + ("-support" if "support" in c else "") for c in RISK_CASES])
def test_risk_values_and_gradients(case):
    rng = np.random.default_rng(3)
    w = rng.normal(0.0, 0.1, size=40).clip(-0.39, 0.39)
    h = -0.05
    eps = case.pop("epsilon", 0.0)
    ref = drcbf.risk(w, epsilon=eps, h=h, **case)
    v = djax.risk(jnp.asarray(w), epsilon=eps, h=h, **case)
    assert float(v) == pytest.approx(ref.value, abs=1e-14)
    gw, gh, ge = jax.grad(lambda w, h, e: djax.risk(w, epsilon=e, h=h, **case), argnums=(0, 1, 2))(
        jnp.asarray(w), jnp.asarray(h), jnp.asarray(eps)
    )
    np.testing.assert_allclose(np.asarray(gw), ref.weights, atol=1e-14)
    assert float(ge) == pytest.approx(ref.d_epsilon, abs=1e-14)
    # Against differences of drcbf.risk (a ±1e-7 step stays inside the sample's
    # piece: the samples are distinct).
    fw = fd_grad(lambda z: drcbf.risk(z, epsilon=eps, h=h, **case).value, w, h=1e-7)
    assert np.max(np.abs(np.asarray(gw) - fw)) <= 1e-6
    fh = fd_grad(lambda z: drcbf.risk(w, epsilon=eps, h=float(z[0]), **case).value, np.array([h]), h=1e-7)
    assert float(gh) == pytest.approx(fh[0], abs=1e-6)
    if eps > 0:
        fe = fd_grad(lambda z: drcbf.risk(w, epsilon=float(z[0]), h=h, **case).value, np.array([eps]), h=1e-7)
        assert float(ge) == pytest.approx(fe[0], abs=1e-6)


def test_risk_batch_vmap_and_jit():
    rng = np.random.default_rng(4)
    W = rng.normal(0.0, 0.1, size=(6, 50))
    ref = drcbf.risk(W, measure="wasserstein-ball", alpha=0.95, epsilon=0.01)
    f = lambda w: djax.risk(w, measure="wasserstein-ball", alpha=0.95, epsilon=0.01)  # noqa: E731
    for got in (f(jnp.asarray(W)), jax.vmap(f)(jnp.asarray(W)), jax.jit(jax.vmap(f))(jnp.asarray(W))):
        np.testing.assert_allclose(np.asarray(got), ref.value, atol=1e-14)
    g = jax.jit(jax.grad(lambda w: jnp.sum(f(w))))(jnp.asarray(W))
    np.testing.assert_allclose(np.asarray(g), ref.weights, atol=1e-14)
    # Per-set h and ε under vmap: rows grouped on the host.
    hs = jnp.asarray(np.linspace(-0.3, 0.0, 6))
    es = jnp.asarray(np.array([0.0, 0.01, 0.0, 0.02, 0.01, 0.0]))
    got = jax.vmap(lambda w, h, e: djax.risk(w, measure="wasserstein-ball", epsilon=e, h=h))(jnp.asarray(W), hs, es)
    want = [drcbf.risk(W[i], measure="wasserstein-ball", epsilon=float(es[i]), h=float(hs[i])).value for i in range(6)]
    np.testing.assert_allclose(np.asarray(got), want, atol=1e-14)


def test_risk_refusals():
    with pytest.raises(ValueError, match="unknown measure"):
        djax.risk(jnp.zeros(5), measure="nope")
    with pytest.raises(ValueError, match="alpha"):
        djax.risk(jnp.zeros(5), measure="cvar", alpha=1.5)
    with pytest.raises(TypeError, match="samples must be float64"):
        djax.risk(np.zeros(5, dtype=np.float32))
    with pytest.raises(ValueError, match="must broadcast"):
        djax.risk(jnp.zeros((3, 5)), h=jnp.zeros(4))
    with pytest.raises(TypeError, match="alpha must be a real number"):
        djax.risk(jnp.zeros(5), alpha=jnp.asarray(0.9))
