"""SafetyFilter.step_batch against the per-state loop, bit for bit: the inputs,
every diagnostic, and the filter's state afterwards (its sampler, last_info,
counts), for 1 and 2 worker threads, per-step and per-episode sampling, the
filter's own draws and the caller's samples, scenario and callback filters."""

from __future__ import annotations

import time

import numpy as np
import pytest

import drcbf

PER_OBSTACLE = ("risk", "h", "slack", "condition", "row_value", "var")


def dubins(**kw):
    kw.setdefault("objective", "min-norm")
    return drcbf.SafetyFilter.from_scenario("dubins", **kw)


def states(f, b, seed=0):
    """B states spread over the scenario's arena (some near or inside obstacles)."""
    rng = np.random.default_rng(seed)
    x = np.zeros((b, f.state_dim))
    x[:, 0] = rng.uniform(-1.0, 6.0, b)
    x[:, 1] = rng.uniform(-1.0, 6.0, b)
    if f.state_dim > 2:
        x[:, 2:] = rng.uniform(-1.0, 1.0, (b, f.state_dim - 2))
    return x


def nominals(f, b, seed=1):
    lo, hi = f.input_bounds
    return np.random.default_rng(seed).uniform(lo, hi, (b, f.input_dim))


def loop(f, x, u=None, samples=None, t=None):
    us, infos = [], []
    for i in range(len(x)):
        ui, info = f.step(
            x[i],
            None if u is None else u[i],
            None if samples is None else samples[i],
            t=0.0 if t is None else float(np.broadcast_to(t, (len(x),))[i]),
        )
        us.append(ui)
        infos.append(info)
    return np.array(us), infos


def without_times(d):
    return {k: v for k, v in d.items() if "time" not in k}


def assert_same(u_loop, infos, u_batch, info):
    assert u_batch.dtype == np.float64 and u_batch.shape == u_loop.shape
    assert np.array_equal(u_batch, u_loop)
    assert len(info) == len(infos)
    for name in PER_OBSTACLE:
        want = np.array([getattr(i, name) for i in infos])
        got = getattr(info, name)
        assert got.shape == want.shape, name
        assert np.array_equal(got, want, equal_nan=True), name
    assert np.array_equal(info.active, np.array([i.active for i in infos]))
    assert info.active.dtype == bool
    assert list(info.status) == [i.status for i in infos]
    assert list(info.reason) == [i.reason for i in infos]
    assert np.array_equal(info.max_slack, [i.max_slack for i in infos])
    assert np.array_equal(info.delta, [i.delta for i in infos])
    assert np.array_equal(info.qp_iterations, [i.qp_iterations for i in infos])
    assert np.array_equal(info.u_nom, np.array([i.u_nom for i in infos]))
    assert np.array_equal(info.u, u_loop)
    assert info.obstacles == infos[0].obstacles
    for k in (0, len(infos) // 2, -1):
        assert without_times(info[k].to_dict()) == without_times(infos[k].to_dict())
    d = info.to_dict()
    assert np.array_equal(d["risk"], info.risk) and d["status"] == list(info.status)


def assert_same_state(a, b, x_next, u_next):
    """The two filters are in the same state: last_info, counts, samples, and the next steps."""
    assert without_times(a.last_info.to_dict()) == without_times(b.last_info.to_dict())
    assert a.counts == b.counts
    for j in range(len(a.obstacles)):
        assert np.array_equal(a.samples(j), b.samples(j))
    for k in range(3):
        ua, ia = a.step(x_next[k], None if u_next is None else u_next[k])
        ub, ib = b.step(x_next[k], None if u_next is None else u_next[k])
        assert np.array_equal(ua, ub)
        assert np.array_equal(ia.risk, ib.risk)


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("sampling", ["per-step", "per-episode"])
def test_batch_equals_the_loop(threads, sampling):
    set_ = {"filter.sampling": sampling}
    a, b = dubins(set=set_, seed=5), dubins(set=set_, seed=5)
    x, u = states(a, 96), nominals(a, 96)
    a.step(x[0], u[0])  # some history first: the batch continues it
    b.step(x[0], u[0])
    u_loop, infos = loop(a, x, u)
    u_batch, info = b.step_batch(x, u, threads=threads)
    assert_same(u_loop, infos, u_batch, info)
    assert_same_state(a, b, states(a, 3, seed=9), nominals(a, 3, seed=9))
    # a second batch on the same workers continues the same way
    x2, u2 = states(a, 40, seed=3), nominals(a, 40, seed=3)
    u_loop, infos = loop(a, x2, u2)
    u_batch, info = b.step_batch(x2, u2, threads=threads)
    assert_same(u_loop, infos, u_batch, info)


def test_results_do_not_depend_on_the_thread_count():
    x = states(dubins(), 50)
    u = nominals(dubins(), 50)
    one = dubins().step_batch(x, u, threads=1)
    two = dubins().step_batch(x, u, threads=2)
    three = dubins().step_batch(x, u, threads=3)
    assert np.array_equal(one[0], two[0]) and np.array_equal(one[0], three[0])
    assert np.array_equal(one[1].risk, two[1].risk)


def test_the_batch_exercises_more_than_optimal_rows():
    """The comparison is not vacuous: the filter changes inputs, some rows relax."""
    f = dubins()
    x, u = states(f, 300), nominals(f, 300)
    u_f, info = f.step_batch(x, u)
    assert not np.array_equal(u_f, u)
    assert (info.active.any(axis=1)).sum() > 0


@pytest.mark.parametrize(
    "kind, set_",
    [("cbf", None), ("dr-cbf", None), ("cvar-cbc", {"filter.measure": "cvar"}), ("none", None)],
)
def test_kinds_and_the_clf_objective(kind, set_):
    a = drcbf.SafetyFilter.from_scenario("dubins", kind=kind, seed=2, set=set_)
    b = drcbf.SafetyFilter.from_scenario("dubins", kind=kind, seed=2, set=set_)
    assert a.objective == "clf"
    x = states(a, 30, seed=4)
    u_loop, infos = loop(a, x, None, t=np.arange(30) * 0.1)
    u_batch, info = b.step_batch(x, t=np.arange(30) * 0.1)
    assert_same(u_loop, infos, u_batch, info)
    assert_same_state(a, b, states(a, 3, seed=8), None)


def test_the_callers_samples():
    a, b = dubins(), dubins()
    j, n_s = len(a.obstacles), a.n_samples
    x, u = states(a, 20), nominals(a, 20)
    s = np.random.default_rng(7).normal(0.0, 0.05, (20, j, n_s))
    u_loop, infos = loop(a, x, u, samples=s)
    u_batch, info = b.step_batch(x, u, s, threads=2)
    assert_same(u_loop, infos, u_batch, info)
    assert_same_state(a, b, states(a, 3, seed=9), nominals(a, 3, seed=9))
    # a list of per-row arguments as `step` takes them
    c = dubins()
    u_list, _ = c.step_batch(x, u, [list(row) for row in s])
    assert np.array_equal(u_list, u_loop)


def test_a_callback_filter_runs_sequentially_and_equals_the_loop():
    from test_gym import Disc, make_filter

    a, b = make_filter(Disc(0.3)), make_filter(Disc(0.3))
    rng = np.random.default_rng(0)
    x = rng.uniform(0.0, 2.0, (25, 2))
    u = np.tile([1.0, 0.0], (25, 1))
    u_loop, infos = loop(a, x, u)
    u_batch, info = b.step_batch(x, u, threads=2)
    assert_same(u_loop, infos, u_batch, info)
    assert_same_state(a, b, x[:3], u[:3])


def test_a_callback_error_names_the_row():
    from test_gym import Disc, make_filter

    class Bad(Disc):
        calls = 0

        def value(self, x, w):
            if x[0] > 10.0:
                raise ZeroDivisionError("boom")
            return super().value(x, w)

    f = make_filter(Bad(0.3))
    x = np.zeros((5, 2))
    x[3, 0] = 11.0
    with pytest.raises(ZeroDivisionError) as e:
        f.step_batch(x, np.zeros((5, 2)))
    assert "row 3" in "".join(getattr(e.value, "__notes__", []))


def test_bad_arguments():
    f = dubins()
    n, m = f.state_dim, f.input_dim
    x = states(f, 4)
    x[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"X\[2, 1\] = NaN is not finite"):
        f.step_batch(x, np.zeros((4, m)))
    with pytest.raises(ValueError, match="X has 1 columns"):
        f.step_batch(np.zeros((4, 1)), np.zeros((4, m)))
    with pytest.raises(ValueError, match=r"U_nom has shape \(3, %d\), needs \(4, %d\)" % (m, m)):
        f.step_batch(np.zeros((4, n)), np.zeros((3, m)))
    with pytest.raises(ValueError, match="U_nom is required"):
        f.step_batch(np.zeros((4, n)))
    with pytest.raises(ValueError, match="CLF-QP"):
        drcbf.SafetyFilter.from_scenario("dubins").step_batch(np.zeros((4, n)), np.zeros((4, m)))
    with pytest.raises(ValueError, match="t"):
        f.step_batch(np.zeros((4, n)), np.zeros((4, m)), t=np.zeros(3))
    with pytest.raises(ValueError, match="threads = 0"):
        f.step_batch(np.zeros((4, n)), np.zeros((4, m)), threads=0)
    with pytest.raises(ValueError, match="samples has 2 rows"):
        f.step_batch(np.zeros((4, n)), np.zeros((4, m)), np.zeros((2, len(f.obstacles), f.n_samples)))
    good = np.zeros((len(f.obstacles), f.n_samples))
    with pytest.raises(ValueError, match=r"row 2: .*needs N × noise_dim = 100 values"):
        f.step_batch(
            np.zeros((4, n)), np.zeros((4, m)), [good, good, np.zeros((len(f.obstacles), 3)), good]
        )
    assert f.last_info.status != "unfiltered"  # rows 0 and 1 ran, as in the loop
    f = dubins()
    # an absurd batch is refused from its shape, before anything is copied
    huge = np.broadcast_to(np.zeros(n), (10**8, n))
    with pytest.raises(ValueError, match="split"):
        f.step_batch(huge, np.broadcast_to(np.zeros(m), (10**8, m)))
    # nothing above stepped the filter
    assert f.counts == (0, 0) and f.last_info.status == "unfiltered"


def test_empty_batch_and_row_access():
    f = dubins()
    u, info = f.step_batch(np.zeros((0, f.state_dim)), np.zeros((0, f.input_dim)))
    assert u.shape == (0, f.input_dim) and len(info) == 0
    x, un = states(f, 3), nominals(f, 3)
    u, info = f.step_batch(x, un)
    assert isinstance(info[-1], drcbf.StepInfo)
    with pytest.raises(IndexError):
        info[3]
    assert "BatchInfo(rows=3" in repr(info)


def test_timing_against_the_loop(capsys):
    """Reports step_batch vs the loop for B = 1000 (debug build: no speed assertion)."""
    a, b = dubins(), dubins()
    x, u = states(a, 1000), nominals(a, 1000)
    t0 = time.perf_counter()
    loop(a, x, u)
    t_loop = time.perf_counter() - t0
    t0 = time.perf_counter()
    b.step_batch(x, u)
    t_batch = time.perf_counter() - t0
    with capsys.disabled():
        print(f"\nB=1000 dubins: loop {t_loop * 1e3:.1f} ms, step_batch {t_batch * 1e3:.1f} ms")


@pytest.mark.parametrize("reuse", [True, False])
def test_clarabel_for_every_qp(reuse):
    """A reused Clarabel solver keeps the scaling of its first problem (history):
    such rows run on the filter itself, and still equal the loop."""
    set_ = {"filter.qp_solver": "clarabel", "filter.reuse_solver": reuse}
    a, b = dubins(set=set_), dubins(set=set_)
    x, u = states(a, 40), nominals(a, 40)
    a.step(x[5], u[5])
    b.step(x[5], u[5])
    u_loop, infos = loop(a, x, u)
    u_batch, info = b.step_batch(x, u, threads=2)
    assert_same(u_loop, infos, u_batch, info)
    assert_same_state(a, b, states(a, 3, seed=9), nominals(a, 3, seed=9))


@pytest.mark.parametrize("sampling", ["per-step", "per-episode"])
@pytest.mark.parametrize("redo_from", [0, 1, 17, 39])
@pytest.mark.parametrize("given", [False, True])
def test_the_sequential_finish_from_any_row(monkeypatch, sampling, redo_from, given):
    """From the first row a worker cannot answer history-free (a Clarabel solve, a
    failure), the batch finishes on the filter itself from the sampler state the
    loop had there; a debug build's test seam forces that from a chosen row."""
    monkeypatch.setenv("DRCBF_TEST_BATCH_REDO_FROM", str(redo_from))
    set_ = {"filter.sampling": sampling}
    a, b = dubins(set=set_, seed=3), dubins(set=set_, seed=3)
    x, u = states(a, 40, seed=5), nominals(a, 40, seed=5)
    s = np.random.default_rng(2).normal(0.0, 0.05, (40, len(a.obstacles), a.n_samples)) if given else None
    u_loop, infos = loop(a, x, u, samples=s)
    u_batch, info = b.step_batch(x, u, s, threads=2)
    assert_same(u_loop, infos, u_batch, info)
    assert_same_state(a, b, states(a, 3, seed=9), nominals(a, 3, seed=9))
