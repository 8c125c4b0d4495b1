"""drcbf.torch: the filter layer and the risk as torch autograd functions. Skipped
where PyTorch is not installed (CI: torch from PyPI is several GB); run by hand in
a venv with torch (docs/learning.md says how). Values against ``f.step`` and
``drcbf.risk``; ``torch.autograd.gradcheck`` (float64 central differences of the
layer against its VJP) one step and batched; a 100-step rollout's gradient
against differences through ``f.step``; the refusals."""

from __future__ import annotations

import numpy as np
import pytest

import drcbf

from _learn import (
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


torch = pytest.importorskip("torch")
import drcbf.torch as dtorch  # noqa: E402


@pytest.fixture(scope="module")
def filt():
    return dubins2()


@pytest.fixture(scope="module")
def S(filt):
    return samples_of(filt)


def T(a, grad=False):
    return torch.tensor(np.asarray(a, dtype=np.float64), dtype=torch.float64, requires_grad=grad)


def test_layer_equals_step_one_row_and_batched(filt, S):
    layer = dtorch.filter_layer(filt, samples=S)
    X = np.vstack([ACTIVE_X, OPEN_X])
    U = np.vstack([ACTIVE_U, OPEN_U])
    want = np.stack([filt.step(x, u, S)[0] for x, u in zip(X, U)])
    rows = np.stack([layer(T(x), T(u)).numpy() for x, u in zip(X, U)])
    batch = layer(T(X), T(U)).numpy()
    for got in (rows, batch):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-13)
    other = perturbed(filt)
    got = layer(T(X[0]), T(U[0]), T(other)).detach().numpy()
    np.testing.assert_allclose(got, step_u(filt, X[0], U[0], other, S), rtol=0, atol=1e-13)


@pytest.mark.parametrize("k", range(len(ACTIVE_X)))
def test_gradcheck_one_active_step(filt, S, k):
    layer = dtorch.filter_layer(filt, samples=S)
    args = (T(ACTIVE_X[k], True), T(ACTIVE_U[k], True), T(filt.parameters, True))
    # gradcheck: every column of the VJP-built Jacobian against central differences
    # of the layer's forward (f.step) with eps = 1e-6, in float64.
    assert torch.autograd.gradcheck(lambda x, u, th: layer(x, u, th), args, eps=1e-6, atol=1e-7, rtol=1e-6)


def test_gradcheck_a_batch_with_per_row_parameters(filt, S):
    layer = dtorch.filter_layer(filt, samples=S)
    thetas = np.stack([perturbed(filt, s) for s in (1.0, 1.1, 0.9)])
    args = (T(ACTIVE_X, True), T(ACTIVE_U, True), T(thetas, True))
    assert torch.autograd.gradcheck(lambda x, u, th: layer(x, u, th), args, eps=1e-6, atol=1e-7, rtol=1e-6)


def test_grad_through_a_100_step_rollout_equals_finite_differences(filt, S):
    layer = dtorch.filter_layer(filt, samples=S)
    x0, gain, th = T(X0, True), T(GAIN, True), T(filt.parameters, True)
    goal = T(GOAL)
    x = x0
    loss = torch.zeros((), dtype=torch.float64)
    for _ in range(STEPS):
        c, s = torch.cos(x[2]), torch.sin(x[2])
        e = goal - x[:2]
        u_nom = gain * torch.stack([c * e[0] + s * e[1], -s * e[0] + c * e[1], -x[2]])
        u = layer(x, u_nom, th)
        x = x + DT * torch.stack([c * u[0] - s * u[1], s * u[0] + c * u[1], u[2]])
        loss = loss + DT * torch.sum((x[:2] - goal) ** 2)
    loss.backward()
    want, active = rollout_np(filt, X0, GAIN, filt.parameters, S)
    assert abs(float(loss.detach()) - want) <= 1e-10 * abs(want)
    assert 5 <= sum(active) <= STEPS - 5
    fx = fd_grad(lambda z: rollout_np(filt, z, GAIN, filt.parameters, S)[0], X0)
    fg = fd_grad(lambda z: rollout_np(filt, X0, z[0], filt.parameters, S)[0], np.array([GAIN]))
    ft = fd_grad(lambda z: rollout_np(filt, X0, GAIN, z, S)[0], filt.parameters)
    assert rel_err(x0.grad.numpy(), fx) <= 1e-6
    assert rel_err(np.atleast_1d(gain.grad.numpy()), fg) <= 1e-6
    assert rel_err(th.grad.numpy(), ft) <= 1e-6


def test_refusals(filt, S):
    layer = dtorch.filter_layer(filt, samples=S)
    x, u = T(ACTIVE_X[0]), T(ACTIVE_U[0])
    with pytest.raises(TypeError, match="float64.*double"):
        layer(x.float(), u)
    with pytest.raises(ValueError, match=r"x must have shape \(\.\.\., 3\)"):
        layer(T(np.zeros(4)), u)
    with pytest.raises(ValueError, match="theta must have shape"):
        layer(x, u, T(np.zeros(len(filt.parameters) + 1)))
    with pytest.raises(ValueError, match="batch axes do not match"):
        layer(T(np.zeros((4, 3))), T(np.zeros((5, 3))))
    with pytest.raises(ValueError, match="one row per obstacle"):
        layer(x, u, samples=T(np.zeros((3, 100))))


@pytest.mark.parametrize("measure,kw", [("cvar", {"alpha": 0.9}), ("wasserstein-ball", {"epsilon": 0.02}),
                                        ("wasserstein-ball", {"epsilon": 0.05, "support": (-0.4, 0.4)})])
def test_risk_gradcheck(measure, kw):
    rng = np.random.default_rng(5)
    W = rng.normal(0.0, 0.1, size=(3, 30)).clip(-0.39, 0.39)
    eps = kw.pop("epsilon", 0.0)
    ref = drcbf.risk(W, measure=measure, epsilon=eps, h=-0.1, **kw)
    w = T(W, True)
    v = dtorch.risk(w, measure=measure, epsilon=eps, h=-0.1, **kw)
    np.testing.assert_allclose(v.detach().numpy(), ref.value, atol=1e-14)
    v.sum().backward()
    np.testing.assert_allclose(w.grad.numpy(), ref.weights, atol=1e-14)
    # ε is differenced only where it is positive (ε − 1e-7 < 0 is refused).
    args = (T(W, True), T(-0.1, True), T(eps, eps > 0))
    fn = lambda w, h, e: dtorch.risk(w, measure=measure, epsilon=e, h=h, **kw)  # noqa: E731
    assert torch.autograd.gradcheck(fn, args, eps=1e-7, atol=1e-6, rtol=1e-6)
