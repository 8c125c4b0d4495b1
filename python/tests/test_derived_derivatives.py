"""Derivatives the caller need not write (drcbf._derive): ∂f/∂x, ∇h and ∇²h by
central differences, complex step and JAX against the analytic ones on a double
integrator and a unicycle with circle barriers (worst errors printed), a filter
from h only against one with hand-written derivatives, and what the user wrote
winning over what would be derived."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import drcbf
import _derived_models as M

HERE = Path(__file__).resolve().parent

# Worst relative error (|derived − analytic| / max(1, |analytic|)) allowed per path.
BOUNDS = {
    # measured: 4e-11, 5e-11, 3e-8
    "central": {"jac_f": 1e-9, "gradient": 1e-9, "hessian": 1e-7},
    # measured: 2e-16, 2e-16, 4e-11 (∇²h: central differences of the gradient)
    "complex-step": {"jac_f": 1e-14, "gradient": 1e-14, "hessian": 1e-9},
    # measured: 0, 2e-16, 1e-16
    "jax": {"jac_f": 1e-14, "gradient": 1e-14, "hessian": 1e-14},
}


@pytest.mark.parametrize("method", ["central", "complex-step"])
def test_derived_derivatives_against_analytic(method):
    err = M.worst_errors(np, method)
    print(f"\n{method}: worst relative errors {err}")
    assert err["methods"] == sorted({method, "central" if method == "central" else "central-of-gradient"})
    for k, bound in BOUNDS[method].items():
        assert err[k] <= bound, (k, err[k])
    # The bounds are not vacuous: central differences are not exact.
    if method == "central":
        assert err["gradient"] > 1e-14


def test_auto_without_jax_imported_is_complex_step_for_numpy_callables():
    from drcbf import _derive

    DI, Uni, circle, look = M.models(np)
    if "jax" in sys.modules:
        pytest.skip("jax is imported in this process")
    assert _derive.Barrier(look, 0, 4, 1, "auto").derivatives == {
        "gradient": "complex-step", "hessian": "central-of-gradient"}
    assert _derive.Dynamics(Uni(), 4, 2, "auto").derivatives["jac_f"] == "complex-step"

    # Through abs() the complex step is wrong: auto falls back to central differences.
    def through_abs(x, w):
        return M.RHO**2 - abs(x[0] - 1.0) ** 3 + w[0]

    assert _derive.Barrier(through_abs, 0, 4, 1, "auto").derivatives["gradient"] == "central"
    with pytest.raises(ValueError, match="complex-step"):
        _derive.Barrier(through_abs, 0, 4, 1, "complex-step")


@pytest.mark.parametrize("method,tol", [("central", 1e-6), ("complex-step", 1e-9)])
@pytest.mark.parametrize("kind,which", [("dr-cbf", "unicycle"), ("ho-dr-cbf", "double-integrator")])
def test_filter_from_h_only_steps_as_the_written_one(method, tol, kind, which):
    gap, used = M.step_gap(np, method, kind, which)
    print(f"\n{method} {kind} {which}: max |u_derived − u_written| = {gap:.3e}; {used}")
    assert used["dynamics"]["jac_f"] == method
    assert gap <= tol


def test_jax_path_in_its_own_process():
    pytest.importorskip("jax")
    r = subprocess.run([sys.executable, str(HERE / "_derived_models.py")], capture_output=True,
                       text=True, timeout=300, cwd=HERE)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    print(f"\njax: {res}")
    assert res["errors"]["methods"] == ["jax"]
    for k, bound in BOUNDS["jax"].items():
        assert res["errors"][k] <= bound, (k, res["errors"][k])
    for kind in ("dr-cbf", "ho-dr-cbf"):
        assert res[f"step_gap_{kind}"] <= 1e-10
        assert res[f"derivatives_{kind}"]["barrier_0"]["gradient"] == "jax"
        assert res[f"derivatives_{kind}"]["dynamics"]["jac_f"] == "jax"


def test_user_written_derivatives_win():
    DI, Uni, circle, look = M.models(np)

    class Planted(M.Written):
        """The look-ahead barrier with a gradient that is twice the true one."""

    planted = Planted(look, lambda x, w: 2.0 * M.grad_look_ahead(x, w), None)
    kw = dict(kind="dr-cbf", noise=drcbf.Noise.gaussian(0.0, 0.01), **M.FILTER_KW)
    f = drcbf.SafetyFilter(Uni(), [planted], derivatives="complex-step", **kw)
    assert f.derivatives["o"] == {"gradient": "user", "hessian": "central-of-gradient"}
    true = drcbf.SafetyFilter(Uni(), [look], derivatives="complex-step", **kw)
    # Slow, near the obstacle, turning towards it: the row is active, not saturated.
    x, u_nom = np.array([1.0, 0.9, 0.5, 0.05]), np.array([3.0, 0.0])
    (u_p, i_p), (u_t, i_t) = f.step(x, u_nom), true.step(x, u_nom)
    assert i_p.status == i_t.status == "optimal"
    # The planted gradient is the one used: the input differs from the true one's.
    assert np.max(np.abs(np.asarray(u_p) - np.asarray(u_t))) > 1e-3


def test_the_derivatives_keyword():
    DI, Uni, circle, look = M.models(np)
    with pytest.raises(ValueError, match=r"^derivatives `exact`"):
        drcbf.SafetyFilter(Uni(), [look], derivatives="exact")
    with pytest.raises(ValueError, match=r"needs a method `jac_f\(x\)`"):
        drcbf.SafetyFilter(Uni(), [look], derivatives="none")
    f = drcbf.SafetyFilter(Uni(), [look], derivatives="central")
    assert f.derivatives == {"dynamics": {"jac_f": "central"},
                             "barrier_0": {"gradient": "central", "hessian": "central"}}


def test_vectorized_barrier_is_called_once_for_all_samples():
    # General noise: the risk path needs every sample's h; a vectorised barrier gets
    # them in one call, W of shape (N, noise_dim).
    calls = []

    class Vec:
        name, noise_dim, noise_entry, vectorized = "v", 2, "general", True

        def value(self, x, W):
            calls.append(np.shape(W))
            qx = x[0] + M.LOOK * np.cos(x[2]) - 1.6 + W[:, 0]
            qy = x[1] + M.LOOK * np.sin(x[2]) - 1.4 + W[:, 1]
            return M.RHO**2 - qx**2 - qy**2

    class Scalar(Vec):
        vectorized = False

        def value(self, x, w):
            qx = x[0] + M.LOOK * np.cos(x[2]) - 1.6 + w[0]
            qy = x[1] + M.LOOK * np.sin(x[2]) - 1.4 + w[1]
            return M.RHO**2 - qx**2 - qy**2

    DI, Uni, circle, look = M.models(np)
    kw = dict(kind="dr-cbf", measure="cvar", alpha=0.9, n_samples=40, seed=2,
              noise=drcbf.Noise.gaussian(0.0, 0.05), derivatives="complex-step")
    fv = drcbf.SafetyFilter(Uni(), [Vec()], **kw)
    fs = drcbf.SafetyFilter(Uni(), [Scalar()], **kw)
    x, u_nom = np.array([1.0, 0.95, 0.6, 0.5]), np.array([0.0, 1.0])
    calls.clear()
    uv, iv = fv.step(x, u_nom)
    assert (40, 2) in calls
    us, _ = fs.step(x, u_nom)
    assert np.allclose(uv, us, rtol=0, atol=1e-9), (uv, us)


def test_wrong_shape_from_a_vectorized_barrier_names_the_method():
    class Bad:
        name, noise_dim, noise_entry, vectorized = "v", 1, "general", True

        def value(self, x, W):
            return np.full(3, M.look_ahead_np(x, W[0]))

    DI, Uni, circle, look = M.models(np)
    with pytest.raises(ValueError, match=r"value\(\) \(vectorised\) returned 3 values"):
        flt = drcbf.SafetyFilter(Uni(), [Bad()], kind="dr-cbf", measure="cvar", n_samples=10,
                                 derivatives="central")
        flt.step(np.array([1.0, 0.95, 0.6, 0.5]), np.array([0.0, 1.0]))
