"""The derivatives of the filtered input from Python: ``step(..., jacobians=True)``
and ``step_batch(..., jacobians=True)`` against central differences of u*, the
batch against the loop bit for bit, θ by name (set, refused, pickled)."""

import pickle

import numpy as np
import pytest

import drcbf


def _filter(kind="dr-cbf", scenario="dubins", measure="wasserstein-ball"):
    # With a measure that has an ε (dubins' own, `worst`, has none); cbf has none.
    ball = [f'filter.measure="{measure}"', "filter.epsilon=0.05"]
    return drcbf.SafetyFilter.from_scenario(
        scenario, kind=kind, objective="min-norm", set=None if kind == "cbf" else ball
    )


def _active_states(f, rng, want=6, tries=3000):
    """States near an obstacle where a barrier row is active and the QP optimal:
    the position beside an obstacle's disc, the rest of the state and the
    nominal drawn at random (for the wheeled robots the nominal drives at it)."""
    n, m = f.state_dim, f.input_dim
    names, theta = f.parameter_names, f.parameters
    discs = [
        (np.array([theta[names.index(f"{o}.centre.{a}")] for a in "xy"]), theta[names.index(f"{o}.radius")])
        for o in f.obstacles
    ]
    f.step(np.zeros(n), np.zeros(m))
    samples = np.stack([f.samples(j) for j in range(len(f.obstacles))])
    lo, hi = f.input_bounds
    found = []
    for _ in range(tries):
        c, r = discs[rng.integers(len(discs))]
        a = rng.uniform(-np.pi, np.pi)
        x = np.zeros(n)
        x[:2] = c + rng.uniform(1.1, 1.6) * r * np.array([np.cos(a), np.sin(a)])
        x[2:] = rng.uniform(-1.0, 1.0, n - 2)
        u = rng.uniform(lo, hi)
        if n == 3:
            u[:2] = -rng.uniform(0.5, 1.0) * hi[:2] * np.array([np.cos(a), np.sin(a)])
        try:
            _, info = f.step(x, u, samples)
        except ValueError:
            continue
        if info.status == "optimal" and any(info.active):
            found.append((x, u))
            if len(found) == want:
                break
    return found, samples


def _fd(fun, v, i, h):
    e = np.zeros_like(v)
    e[i] = h
    return (fun(v + e) - fun(v - e)) / (2 * h)


def _check_columns(jac, fun, v, worst, h0=1e-6):
    """Each column of ``jac`` against central differences of ``fun`` at ``v``;
    columns whose differences at h and h/2 disagree (an active-set change within
    h) are skipped. Returns the number of columns checked."""
    checked = 0
    for i in range(v.size):
        h = h0 * max(1.0, abs(v[i]))
        d1, d2 = _fd(fun, v, i, h), _fd(fun, v, i, h / 2)
        if np.max(np.abs(d1 - d2)) > 1e-7 * max(1.0, np.max(np.abs(d1))):
            continue
        err = np.max(np.abs(jac[:, i] - d2)) / max(1.0, np.max(np.abs(d2)))
        worst.append(err)
        checked += 1
    return checked


COMBOS = [
    ("dubins", "cbf", None),
    ("dubins", "dr-cbf", "wasserstein-ball"),
    ("dubins", "dr-cbf", "cvar"),
    ("dubins", "dr-cbf", "gaussian"),
    ("dubins", "cvar-cbc", "wasserstein-ball"),
    ("diffdrive", "cbf", None),
    ("diffdrive", "dr-cbf", "wasserstein-ball"),
    ("diffdrive", "cvar-cbc", "cvar"),
    ("quadcopter", "cbf", None),
    ("quadcopter", "ho-dr-cbf", "wasserstein-ball"),
    ("quadcopter", "ho-dr-cbf-approx", "cvar"),
    ("quadcopter", "cvar-cbc", "wasserstein-ball"),
]


@pytest.mark.parametrize("scenario,kind,measure", COMBOS)
def test_step_jacobians_match_finite_differences(scenario, kind, measure):
    """Every column of the three Jacobians against central differences of u* on
    the built-in robots (MJCF models: their x columns are differenced data)."""
    f = _filter(kind, scenario, measure or "worst")
    rng = np.random.default_rng(3)
    states, samples = _active_states(f, rng)
    assert len(states) >= 4, f"only {len(states)} active states found"
    worst = []
    checked = 0
    for x, u in states:
        _, info = f.step(x, u, samples, jacobians=True)
        n, m = f.state_dim, f.input_dim
        assert info.du_dx.shape == (m, n) and info.du_dunom.shape == (m, m)
        assert info.du_dtheta.shape == (m, len(f.parameter_names))
        flags = info.sensitivity_flags
        assert set(flags["x_columns"]) <= {"exact", "central", "forward"}
        def u_of_x(xx):
            return f.step(xx, u, samples)[0]
        def u_of_unom(uu):
            return f.step(x, uu, samples)[0]
        theta0 = f.parameters.copy()
        def u_of_theta(th):
            f.set_parameters(th)
            try:
                return f.step(x, u, samples)[0]
            finally:
                f.set_parameters(theta0)
        checked += _check_columns(info.du_dx, u_of_x, x, worst)
        checked += _check_columns(info.du_dunom, u_of_unom, u, worst)
        checked += _check_columns(info.du_dtheta, u_of_theta, theta0, worst)
    assert checked >= 20, checked
    print(f"{scenario} {kind} {measure}: {checked} columns, worst relative error {max(worst):.2e}")
    assert max(worst) <= 1e-6


def test_a_planted_wrong_jacobian_is_caught():
    # The check above must fail on a Jacobian with one entry off.
    f = _filter("dr-cbf")
    states, samples = _active_states(f, np.random.default_rng(3), want=1)
    x, u = states[0]
    _, info = f.step(x, u, samples, jacobians=True)
    bad = info.du_dx.copy()
    bad[0, 0] += 1e-3
    worst = []
    _check_columns(bad, lambda xx: f.step(xx, u, samples)[0], x, worst)
    assert max(worst) > 1e-6


@pytest.mark.parametrize("threads", [1, 2])
def test_batch_jacobians_equal_the_loop(threads):
    f = _filter("dr-cbf")
    rng = np.random.default_rng(5)
    b = 40
    states = [_active_states(f, rng, want=1)[0] for _ in range(b // 2)]
    n, m = f.state_dim, f.input_dim
    x = np.concatenate([np.stack([s[0][0] for s in states if s]), rng.uniform(-1, 3, (b // 2, n))])
    u = np.concatenate([np.stack([s[0][1] for s in states if s]), rng.uniform(-1, 1, (b // 2, m))])
    b = len(x)
    g = pickle.loads(pickle.dumps(f))
    ub, info = f.step_batch(x, u, threads=threads, jacobians=True)
    assert info.du_dx.shape == (b, m, n)
    assert info.du_dtheta.shape == (b, m, len(f.parameter_names))
    assert any(i.any() for i in info.active)
    for i in range(b):
        ui, si = g.step(x[i], u[i], jacobians=True)
        assert np.array_equal(ub[i], ui)
        assert np.array_equal(info.du_dx[i], si.du_dx)
        assert np.array_equal(info.du_dunom[i], si.du_dunom)
        assert np.array_equal(info.du_dtheta[i], si.du_dtheta)
        assert info.sensitivity_flags[i] == si.sensitivity_flags
        assert np.array_equal(info[i].du_dx, si.du_dx)


def test_jacobians_only_when_asked():
    f = _filter("dr-cbf")
    n, m = f.state_dim, f.input_dim
    _, info = f.step(np.zeros(n), np.ones(m))
    assert info.du_dx is None and info.sensitivity_flags is None
    _, binfo = f.step_batch(np.zeros((2, n)), np.ones((2, m)))
    assert binfo.du_dx is None and binfo.sensitivity_flags is None


def test_parameters_by_name_set_refused_and_pickled():
    f = _filter("dr-cbf")
    names = f.parameter_names
    assert names[0] == "epsilon" and any(n.startswith("k1[") for n in names)
    theta = f.parameters
    assert theta.shape == (len(names),)
    with pytest.raises(ValueError, match="theta"):
        f.set_parameters(theta[:-1])
    bad = theta.copy()
    bad[0] = -1.0
    with pytest.raises(ValueError):
        f.set_parameters(bad)
    assert np.array_equal(f.parameters, theta)
    new = theta.copy()
    new[0] = 2 * theta[0] + 0.01
    f.set_parameters(new)
    g = pickle.loads(pickle.dumps(f))
    assert np.array_equal(g.parameters, new)
    x, u = np.array([1.0, 1.0, 0.5]), np.array([1.0, 0.2, 0.0])
    assert np.array_equal(f.step(x, u)[0], g.step(x, u)[0])


def test_the_batch_uses_the_parameters_set():
    # The worker copies must answer with the filter's current θ, not the recipe's.
    f = _filter("dr-cbf")
    g = _filter("dr-cbf")
    rng = np.random.default_rng(9)
    x = np.column_stack([rng.uniform(0, 3, 16), rng.uniform(0, 3, 16), rng.uniform(-3, 3, 16)])
    u = np.column_stack([np.full(16, 1.5), np.zeros(16), np.zeros(16)])
    f.step_batch(x, u, threads=2)  # workers built with the recipe's θ
    theta = f.parameters.copy()
    theta[0] = 0.2
    f.set_parameters(theta)
    g.set_parameters(theta)
    g.step_batch(x, u, threads=2)
    f.reset(4)
    g.reset(4)
    uf, _ = f.step_batch(x, u, threads=2)
    ug = np.stack([g.step(x[i], u[i])[0] for i in range(16)])
    assert np.array_equal(uf, ug)


def test_no_step_yet_is_an_error():
    f = _filter("dr-cbf")
    g = pickle.loads(pickle.dumps(f))
    # jacobians on a step always follow that step: the only way to ask without a
    # step is a failing one, which raises its own error first.
    with pytest.raises(ValueError):
        g.step(np.array([np.nan, 0.0, 0.0]), np.zeros(3), jacobians=True)


def test_theta_false_skips_only_du_dtheta():
    f = _filter("dr-cbf")
    states, samples = _active_states(f, np.random.default_rng(3), want=3)
    x = np.stack([s[0] for s in states])
    u = np.stack([s[1] for s in states])
    _, full = f.step_batch(x, u, samples=np.stack([samples] * len(x)), jacobians=True)
    _, lean = f.step_batch(x, u, samples=np.stack([samples] * len(x)), jacobians=True, theta=False)
    assert lean.du_dtheta is None and full.du_dtheta is not None
    assert np.array_equal(lean.du_dx, full.du_dx) and np.array_equal(lean.du_dunom, full.du_dunom)
    _, one = f.step(x[0], u[0], samples, jacobians=True, theta=False)
    assert one.du_dtheta is None and np.array_equal(one.du_dx, full.du_dx[0])
