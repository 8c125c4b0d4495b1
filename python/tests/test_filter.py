"""SafetyFilter from the built-in scenarios and from dict barriers: one step per
scenario, the risk weights, ∇R and ∇²R against finite differences, the caller's
own samples, and the in-Rust step timer."""

from __future__ import annotations

import numpy as np
import pytest

import drcbf


def initial(name):
    return np.asarray(drcbf.scenario(name)["initial_state"], float)


@pytest.mark.parametrize("name", drcbf.SCENARIOS)
def test_every_scenario_steps_once(name):
    f = drcbf.SafetyFilter.from_scenario(name)
    spec = drcbf.scenario(name)
    assert f.kind == spec["filter"]["kind"]
    assert f.n_samples == spec["filter"]["n_samples"]
    assert f.obstacles == [o["name"] for o in spec["obstacles"]]
    assert f.state_dim == len(spec["initial_state"])
    lo, hi = f.input_bounds
    assert lo.shape == hi.shape == (f.input_dim,) and (lo <= hi).all()
    assert f.relative_degree == (2 if f.kind.startswith("ho-") else 1)
    x = initial(name)
    # A CLF-objective filter (dubins) makes its own nominal and refuses one.
    u_nom = np.clip(np.zeros(f.input_dim), lo, hi) if f.objective == "min-norm" else None
    u, info = f.step(x, u_nom)
    assert u.shape == (f.input_dim,) and np.isfinite(u).all()
    assert (u >= lo - 1e-9).all() and (u <= hi + 1e-9).all(), (u, lo, hi)
    np.testing.assert_array_equal(info.u, u)
    assert info.status in ("optimal", "relaxed", "fallback")
    j = len(f.obstacles)
    for field in ("risk", "h", "slack", "condition", "var", "row_value"):
        assert getattr(info, field).shape == (j,), field
    assert np.isfinite(info.risk).all() and np.isfinite(info.h).all()
    assert info.obstacles == f.obstacles
    assert len(info.active) == j
    assert info.weights is None
    d = info.to_dict()
    assert d["u"] == u.tolist()
    assert [o["name"] for o in d["obstacles"]] == f.obstacles
    assert [o["risk"] for o in d["obstacles"]] == info.risk.tolist()


def test_kind_and_seed_of_from_scenario():
    f = drcbf.SafetyFilter.from_scenario("dubins", kind="cbf")
    assert f.kind == "cbf"
    x = np.array([0.9, 0.7, 0.6])
    u, info = f.step(x)
    # the vanilla CBF's row is on h(x, 0); `risk` is still reported on the
    # step's samples (the scenario's measure, the sample maximum), for comparison
    assert info.row_value[0] == info.h[0]
    assert info.risk[0] == pytest.approx(info.h[0] + f.samples().max(), abs=1e-12)
    assert info.condition[0] <= 1e-9
    a = drcbf.SafetyFilter.from_scenario("dubins", seed=9)
    b = drcbf.SafetyFilter.from_scenario("dubins", seed=9)
    c = drcbf.SafetyFilter.from_scenario("dubins", seed=10)
    ra, rb, rc = (g.step(x)[1].risk[0] for g in (a, b, c))
    assert ra == rb != rc


def test_reset_reproduces_the_samples():
    f = drcbf.SafetyFilter.from_scenario("dubins")
    x = np.array([0.9, 0.7, 0.6])
    f.reset(5)
    a = [f.step(x)[1].risk[0] for _ in range(3)]
    s_a = f.samples().copy()
    f.reset(5)
    b = [f.step(x)[1].risk[0] for _ in range(3)]
    assert a == b and len(set(a)) == 3  # per-step samples differ, reset repeats them
    np.testing.assert_array_equal(f.samples(), s_a)


def test_dubins_weights_sum_to_one():
    f = drcbf.SafetyFilter.from_scenario("dubins", kind="dr-cbf", set={"filter.measure": "wasserstein-ball"})
    x = np.array([0.9, 0.7, 0.6])
    u, info = f.step(x, weights=True)
    (pi,) = info.weights
    assert pi.shape == (f.n_samples,)
    assert pi.sum() == pytest.approx(1.0, abs=1e-12)
    assert (pi >= 0).all()
    # α = 0.95, N = 100: the tail is the 5 largest samples, 1/5 each
    s = f.samples()
    top = np.argsort(s)[-5:]
    np.testing.assert_allclose(pi[top], 0.2, atol=1e-12)
    assert np.count_nonzero(pi) == 5
    # and the filter's risk is drcbf.risk of its own samples, bit for bit
    r = drcbf.risk(s, measure="wasserstein-ball", alpha=0.95, epsilon=0.01, h=info.h[0])
    assert info.risk[0] == r.value
    np.testing.assert_array_equal(pi, r.weights)
    assert info.to_dict()["weights"][0] == pi.tolist()


def test_dubins_scenario_measure_worst_is_one_hot():
    f = drcbf.SafetyFilter.from_scenario("dubins")
    x = np.array([0.9, 0.7, 0.6])
    _, info = f.step(x, weights=True)
    (pi,) = info.weights
    s = f.samples()
    assert pi[np.argmax(s)] == 1.0 and pi.sum() == 1.0
    assert info.risk[0] == pytest.approx(info.h[0] + s.max(), abs=1e-12)


def fd_gradient(fn, x, d=1e-6):
    x = np.asarray(x, float)
    g = []
    for i in range(len(x)):
        e = np.zeros_like(x)
        e[i] = d
        g.append((fn(x + e) - fn(x - e)) / (2 * d))
    return np.array(g)


class SingleIntegrator:
    """ẋ = u in the plane, |u_i| ≤ 1."""

    state_dim = 2
    input_dim = 2
    input_bounds = ([-1.0, -1.0], [1.0, 1.0])

    def f(self, x):
        return np.zeros(2)

    def g(self, x):
        return np.eye(2)

    def jac_f(self, x):
        return np.zeros((2, 2))


RISK_AT_CASES = {
    "dubins": (
        lambda: drcbf.SafetyFilter.from_scenario("dubins", set={"filter.measure": "wasserstein-ball"}),
        [0.9, 0.7, 0.6],
        1e-6,
        1e-5,
    ),
    # scaled noise σ(x)ξ: ∇R has the ∇σ terms
    "noisy-rim": (
        lambda: drcbf.SafetyFilter(
            SingleIntegrator(),
            [{"kind": "noisy-rim", "name": "r", "centre": [1.0, 0.2], "radius": 0.3, "sigma0": 0.05, "sigma1": 0.2, "band": 0.1}],
            measure="wasserstein-ball",
            alpha=0.9,
            epsilon=0.02,
            n_samples=50,
            noise=drcbf.Noise.gaussian(0.0, 0.1),
        ),
        [0.55, 0.1],
        1e-6,
        1e-5,
    ),
    # the uncertain centre's SOCP (Clarabel): gradient from its duals, Hessian from
    # the reduced KKT system; both as exact as the interior-point solution (the
    # finite-difference Jacobian of ∇R is itself asymmetric by ~2e-4 here)
    "uncertain-centre": (
        lambda: drcbf.SafetyFilter(
            SingleIntegrator(),
            [{"kind": "uncertain-centre", "name": "c", "centre": [1.0, 0.2], "radius": 0.3}],
            measure="wasserstein-ball",
            alpha=0.9,
            epsilon=0.02,
            n_samples=50,
            noise=drcbf.Noise.gaussian(0.0, 0.1),
        ),
        [0.55, 0.1],
        1e-5,
        5e-4,
    ),
}


@pytest.mark.parametrize("case", sorted(RISK_AT_CASES))
def test_risk_at_gradient_and_hessian_by_finite_differences(case):
    make, x, rtol, hess_atol = RISK_AT_CASES[case]
    f = make()
    x = np.asarray(x, float)
    _, info = f.step(x, None if f.state_dim == 3 else [0.5, 0.0])
    r, g, h = f.risk_at(x)
    assert r == info.risk[0]  # the step's samples
    assert g.shape == (f.state_dim,) and h.shape == (f.state_dim, f.state_dim)
    fd = fd_gradient(lambda y: f.risk_at(y)[0], x)
    np.testing.assert_allclose(g, fd, rtol=rtol, atol=1e-7)
    fdh = np.array([fd_gradient(lambda y: f.risk_at(y)[1][i], x, 1e-4) for i in range(len(x))])
    np.testing.assert_allclose(h, fdh, rtol=1e-5, atol=hess_atol)
    np.testing.assert_allclose(h, h.T, atol=1e-9)
    # risk_at does not draw: the samples stay those of the step
    assert f.risk_at(x)[0] == r


def test_explicit_samples_set_the_risk():
    f = drcbf.SafetyFilter.from_scenario("dubins", set={"filter.measure": "wasserstein-ball"})
    x = np.array([0.9, 0.7, 0.6])
    n, alpha, eps = f.n_samples, 0.95, 0.01
    _, zero = f.step(x, samples=np.zeros(n))
    h = zero.h[0]
    # CVaR of zeros is 0: the ball adds ε/(1 − α)
    assert zero.risk[0] == pytest.approx(h + eps / (1 - alpha), abs=1e-12)
    np.testing.assert_array_equal(f.samples(), np.zeros(n))
    _, shifted = f.step(x, samples=np.full(n, 0.1))
    assert shifted.risk[0] == pytest.approx(zero.risk[0] + 0.1, abs=1e-12)
    w = np.linspace(-0.2, 0.3, n)
    _, spread = f.step(x, samples=list(w))
    assert spread.risk[0] == drcbf.risk(w, measure="wasserstein-ball", alpha=alpha, epsilon=eps, h=h).value
    # samples raise the risk, and the filter pushes harder away from the obstacle
    assert spread.risk[0] > shifted.risk[0] > zero.risk[0]
    with pytest.raises(ValueError, match="needs N × noise_dim = 100 values"):
        f.step(x, samples=np.zeros(7))


def test_explicit_samples_per_obstacle():
    f = drcbf.SafetyFilter.from_scenario("quadcopter")
    x = initial("quadcopter")
    u_nom = np.array([5.0, 5.0])
    j, n = len(f.obstacles), f.n_samples
    s = np.outer(np.arange(j) * 0.1, np.ones(n))  # row k: every sample 0.1·k
    _, a = f.step(x, u_nom, samples=s)
    _, b = f.step(x, u_nom, samples=[row for row in s])
    np.testing.assert_array_equal(a.risk, b.risk)
    for k in range(j):
        np.testing.assert_array_equal(f.samples(k), s[k])
    _, z = f.step(x, u_nom, samples=np.zeros((j, n)))
    np.testing.assert_allclose(a.risk - z.risk, np.arange(j) * 0.1, atol=1e-12)
    with pytest.raises(ValueError, match=r"samples has 3 rows, needs one per obstacle \(4\)"):
        f.step(x, u_nom, samples=np.zeros((3, n)))
    with pytest.raises(ValueError, match="one set per obstacle"):
        f.step(x, u_nom, samples=np.zeros(n))


def test_explicit_samples_fortran_ordered():
    # Was a bug: as for drcbf.risk, a 2-D F-contiguous samples array (here the transpose
    # of an (N, J) array) is read in memory order: obstacle k gets a mix of the
    # columns instead of row k.
    f = drcbf.SafetyFilter.from_scenario("quadcopter")
    x = initial("quadcopter")
    u_nom = np.array([5.0, 5.0])
    j, n = len(f.obstacles), f.n_samples
    s = np.outer(np.arange(j) * 0.1, np.ones(n))
    _, a = f.step(x, u_nom, samples=s)
    _, b = f.step(x, u_nom, samples=np.ascontiguousarray(s.T).T)
    np.testing.assert_array_equal(b.risk, a.risk)


def test_a_clf_filter_refuses_a_nominal_it_would_ignore():
    # Was a bug: the dubins scenario's QP objective is the CLF toward its goal, which
    # makes its own nominal; step(x, u_nom) ignored u_nom without a word. It now
    # refuses one, and objective="min-norm" filters the caller's input.
    f = drcbf.SafetyFilter.from_scenario("dubins")
    assert f.objective == "clf"
    x = np.array([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match='objective="min-norm"'):
        f.step(x, [0.5, 0.5, 0.0])
    u, _ = f.step(x)
    assert np.isfinite(u).all()
    g = drcbf.SafetyFilter.from_scenario("dubins", objective="min-norm")
    assert g.objective == "min-norm"
    results = []
    for u_nom in ([0.5, 0.5, 0.0], [-1.0, 0.0, 1.0]):
        u, info = g.step(x, u_nom)
        results.append(u)
        np.testing.assert_array_equal(info.u_nom, u_nom)
    assert not np.array_equal(results[0], results[1])
    with pytest.raises(ValueError, match="objective `gradient`"):
        drcbf.SafetyFilter.from_scenario("dubins", objective="gradient")


def test_min_norm_dubins_passes_a_safe_nominal_through():
    f = drcbf.SafetyFilter.from_scenario("dubins", set={"qp.objective": "min-norm"})
    x = np.array([0.0, 0.0, 0.0])
    for u_nom in ([0.5, 0.5, 0.0], [-1.0, 0.0, 1.0]):
        u, info = f.step(x, u_nom)
        np.testing.assert_allclose(u, u_nom, atol=1e-9)
        assert info.status == "optimal" and (info.slack == 0).all()
    with pytest.raises(ValueError, match="u_nom"):
        f.step(x)


def test_time_steps():
    f = drcbf.SafetyFilter.from_scenario("dubins")
    t = f.time_steps(np.array([0.9, 0.7, 0.6]), None, 25)
    assert t.shape == (25,) and t.dtype == np.int64
    assert (t > 0).all()
    assert t.max() < 10**9  # nanoseconds: no step takes a second
    assert f.time_steps([0.9, 0.7, 0.6], n=0).shape == (0,)


def test_repr():
    f = drcbf.SafetyFilter.from_scenario("dubins")
    assert repr(f) == 'SafetyFilter(kind="dr-cbf", obstacles=["obstacle_0"], state_dim=3, input_dim=3, relative_degree=1)'
    _, info = f.step([0.9, 0.7, 0.6])
    assert repr(info).startswith('StepInfo(status="optimal", risk=[')


def test_lean_filter_call_equals_step():
    # `filter` is `step` without building the diagnostics object: same input, and
    # `last_info` holds what `step` would have returned.
    a = drcbf.SafetyFilter.from_scenario("dubins", objective="min-norm", seed=3)
    b = drcbf.SafetyFilter.from_scenario("dubins", objective="min-norm", seed=3)
    x, u_nom = np.array([1.0, 0.8, 0.5]), np.array([1.0, 1.0, 0.0])
    for k in range(5):
        u_step, info = a.step(x, u_nom, t=0.01 * k)
        u_lean = b.filter(x, u_nom, t=0.01 * k)
        np.testing.assert_array_equal(u_lean, u_step)
        last = b.last_info
        np.testing.assert_array_equal(last.risk, info.risk)
        assert last.status == info.status and last.weights is None
    with pytest.raises(ValueError, match="x has 2 entries, needs 3"):
        b.filter([0.0, 0.0], u_nom)


def test_a_filter_steps_from_any_thread_and_refuses_two_at_once():
    # It was bound to its creator's thread: a step from another raised
    # PanicException ("SafetyFilter is unsendable"), a BaseException that
    # `except Exception` let through.
    import threading

    x = np.array([0.9, 0.7, 0.6])
    here = drcbf.SafetyFilter.from_scenario("dubins", seed=4)
    there = drcbf.SafetyFilter.from_scenario("dubins", seed=4)
    want = [here.step(x)[0] for _ in range(3)]
    got, errors = [], []

    def work():
        try:
            got.extend(there.step(x)[0] for _ in range(3))
        except BaseException as e:  # noqa: BLE001 - the test reports any
            errors.append(e)

    t = threading.Thread(target=work)
    t.start()
    t.join()
    assert not errors, errors
    for a, b in zip(want, got):
        np.testing.assert_array_equal(a, b)

    # A step from inside a callback of the same filter's own step is a second
    # borrow: a RuntimeError (an Exception), not a crash.
    class Dyn:
        state_dim, input_dim = 2, 1
        input_bounds = (np.array([-1.0]), np.array([1.0]))

        def f(self, x):
            if self.reenter:
                self.reenter = False
                self.filt.step(np.zeros(2), np.zeros(1))
            return np.array([x[1], 0.0])

        def g(self, x):
            return np.array([[0.0], [1.0]])

        def jac_f(self, x):
            return np.array([[0.0, 1.0], [0.0, 0.0]])

    d = Dyn()
    d.reenter = False
    circle = {"kind": "circle", "name": "o", "centre": [2.0, 0.0], "radius": 0.5}
    d.filt = drcbf.SafetyFilter(d, [circle], kind="cbf", gains=[(1.0, 1.0)])
    d.reenter = True
    with pytest.raises(RuntimeError):
        d.filt.step(np.zeros(2), np.zeros(1))
def test_half_plane_and_state_bound_dicts():
    # Walls and bounds arrive as dicts, as scenario files spell them (issue 36):
    # h = n̂·p − b + w (the normal normalised) and h = x_i − max + w.
    f = drcbf.SafetyFilter(
        SingleIntegrator(),
        [
            {"kind": "half-plane", "name": "wall", "normal": [0.0, 2.0], "offset": 0.5},
            {"kind": "state-bound", "name": "x_max", "index": 0, "max": 1.0},
        ],
        kind="cbf",
        n_samples=10,
        noise=drcbf.Noise.gaussian(0.0, 0.01),
    )
    assert f.obstacles == ["wall", "x_max"]
    assert f.relative_degree == 1
    x = np.array([0.2, 0.3])
    _, info = f.step(x, [0.0, 0.0])
    np.testing.assert_allclose(info.h, [0.3 - 0.5, 0.2 - 1.0], atol=1e-12)
    # A nominal straight into the wall is cut to what the barrier allows.
    u, _ = f.step(np.array([0.0, 0.49]), [0.0, 1.0])
    assert u[1] < 1.0


def test_bad_bound_dicts_are_refused_naming_the_value():
    with pytest.raises(ValueError, match="obstacle.normal"):
        drcbf.SafetyFilter(SingleIntegrator(), [{"kind": "half-plane", "name": "w", "normal": [0.0, 0.0], "offset": 0.5}])
    # An index past the dynamics' state (2 entries) is refused at build.
    with pytest.raises(ValueError, match=r"index 5 .*2 entries"):
        drcbf.SafetyFilter(SingleIntegrator(), [{"kind": "state-bound", "name": "far", "index": 5, "max": 1.0}])
    with pytest.raises(ValueError, match="MJCF"):
        drcbf.SafetyFilter(SingleIntegrator(), [{"kind": "joint-limit", "name": "j", "joint": "hinge"}])
