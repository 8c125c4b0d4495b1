"""Pickling a SafetyFilter: the restored filter (and a deep copy) steps bit for
bit as the original from the point it was pickled — configuration and the
ChaCha8 stream's position, per-episode samples included — also in a spawned
child process."""

from __future__ import annotations

import copy
import multiprocessing
import pickle
import threading

import numpy as np
import pytest

import drcbf
from test_gym import Disc, SingleIntegrator, make_filter


def dubins(**kw):
    kw.setdefault("objective", "min-norm")
    return drcbf.SafetyFilter.from_scenario("dubins", **kw)


def trajectory(f, steps=50, seed=0):
    """States and nominals of a fixed rollout-like sequence (independent of the filter)."""
    rng = np.random.default_rng(seed)
    x = np.column_stack([rng.uniform(-1, 6, steps), rng.uniform(-1, 6, steps)])
    if f.state_dim > 2:
        x = np.column_stack([x, rng.uniform(-1, 1, (steps, f.state_dim - 2))])
    lo, hi = f.input_bounds
    return x, rng.uniform(lo, hi, (steps, f.input_dim))


def run(f, x, u):
    us, risks = [], []
    for xi, ui in zip(x, u):
        out, info = f.step(xi, ui)
        us.append(out)
        risks.append(info.risk)
    return np.array(us), np.array(risks)


@pytest.mark.parametrize("sampling", ["per-step", "per-episode"])
@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_round_trip_then_50_steps_equal(sampling, how):
    f = dubins(set={"filter.sampling": sampling, "filter.epsilon": 0.1 + 0.2}, seed=11)
    x, u = trajectory(f, 60)
    run(f, x[:10], u[:10])  # mid-episode: per-episode samples are drawn
    g = pickle.loads(pickle.dumps(f)) if how == "pickle" else copy.deepcopy(f)
    assert g is not f and isinstance(g, drcbf.SafetyFilter)
    assert repr(g) == repr(f) and g.counts == f.counts
    for j in range(len(f.obstacles)):
        assert np.array_equal(g.samples(j), f.samples(j))
    ua, ra = run(f, x[10:], u[10:])
    ub, rb = run(g, x[10:], u[10:])
    assert np.array_equal(ua, ub) and np.array_equal(ra, rb)
    # and the restored filter's batch equals the original's
    xb, ubn = trajectory(f, 30, seed=3)
    assert np.array_equal(f.step_batch(xb, ubn)[0], g.step_batch(xb, ubn)[0])


def test_the_seed_state_matters():
    """The comparison above can fail: a fresh filter of the same recipe differs."""
    f = dubins(seed=11)
    x, u = trajectory(f, 20)
    run(f, x[:5], u[:5])
    fresh = dubins(seed=11)
    _, ra = run(f, x[5:], u[5:])
    _, rb = run(fresh, x[5:], u[5:])
    assert not np.array_equal(ra, rb)


def test_the_scenario_is_resolved_with_its_overrides():
    f = dubins(kind="cbf", set={"filter.n_samples": 17})
    g = pickle.loads(pickle.dumps(f, protocol=2))
    assert (g.kind, g.n_samples, g.objective) == ("cbf", 17, "min-norm")


def test_a_custom_filter_pickles_with_its_objects():
    f = make_filter(Disc(0.3))
    x = np.random.default_rng(0).uniform(0.0, 2.0, (50, 2))
    u = np.tile([1.0, 0.0], (50, 1))
    run(f, x[:7], u[:7])
    g = pickle.loads(pickle.dumps(f))
    h = copy.deepcopy(f)
    ua, ra = run(f, x[7:], u[7:])
    for other in (g, h):
        ub, rb = run(other, x[7:], u[7:])
        assert np.array_equal(ua, ub) and np.array_equal(ra, rb)


def test_dict_barriers_and_the_noise_law_pickle():
    noise = drcbf.Noise.mixture(0.1, 0.3, -0.2, 0.7, 0.25)
    assert pickle.loads(pickle.dumps(noise)) == noise
    f = drcbf.SafetyFilter(
        SingleIntegrator(),
        iter([{"kind": "circle", "name": "disc", "centre": [1.0, 0.0], "radius": 0.3}]),  # an iterator: kept as a list
        noise=noise,
        sampling="per-episode",
        seed=4,
    )
    x = np.random.default_rng(1).uniform(0.0, 2.0, (20, 2))
    u = np.tile([1.0, 0.0], (20, 1))
    run(f, x[:3], u[:3])
    g = pickle.loads(pickle.dumps(f))
    assert np.array_equal(run(f, x[3:], u[3:])[0], run(g, x[3:], u[3:])[0])


def test_an_unpicklable_object_is_named():
    class Local(Disc):  # a local class: pickle cannot find it by name
        pass

    f = make_filter(Local(0.3))
    with pytest.raises((pickle.PicklingError, AttributeError, TypeError), match="Local"):
        pickle.dumps(f)


def test_an_unpicklable_attribute_is_named():
    d = Disc(0.3)
    d.lock = threading.Lock()
    f = make_filter(d)
    with pytest.raises(TypeError, match="lock"):
        pickle.dumps(f)


def _child(blob, x, u, queue):
    f = pickle.loads(blob)
    queue.put(run(f, x, u)[0])


def test_a_pickled_filter_steps_the_same_in_a_spawned_process():
    f = dubins(seed=21)
    x, u = trajectory(f, 40)
    run(f, x[:4], u[:4])
    blob = pickle.dumps(f)
    ctx = multiprocessing.get_context("spawn")
    queue = ctx.Queue()
    p = ctx.Process(target=_child, args=(blob, x[4:], u[4:], queue))
    p.start()
    child = queue.get(timeout=120)
    p.join(timeout=60)
    assert p.exitcode == 0
    assert np.array_equal(child, run(f, x[4:], u[4:])[0])


def test_a_bad_state_is_refused():
    f = dubins()
    fn, (state,) = f.__reduce__()
    assert fn is drcbf._restore_filter
    with pytest.raises(ValueError, match="format 99"):
        fn({**state, "format": 99})
    with pytest.raises(ValueError, match="32 bytes"):
        fn({**state, "rng": (b"abc", 0, 0)})
    with pytest.raises(ValueError, match="sampler state"):
        fn({**state, "samples": []})


@pytest.mark.parametrize("name", drcbf.SCENARIOS)
def test_every_scenario_round_trips_and_batches_like_the_loop(name):
    """Each built-in scenario (MJCF robots included): the pickled filter steps as
    the original, and a batch of perturbed initial states equals the loop."""
    f = drcbf.SafetyFilter.from_scenario(name, objective="min-norm")
    x0 = np.asarray(drcbf.scenario(name)["initial_state"], float)
    rng = np.random.default_rng(0)
    x = x0 + rng.normal(0.0, 0.05, (12, f.state_dim))
    lo, hi = f.input_bounds
    u = rng.uniform(lo, hi, (12, f.input_dim))
    f.step(x[0], u[0])
    g = pickle.loads(pickle.dumps(f))
    h = pickle.loads(pickle.dumps(f))
    assert (g.kind, g.obstacles, g.n_samples) == (f.kind, f.obstacles, f.n_samples)
    ua, ra = run(f, x, u)
    ub, rb = run(g, x, u)
    assert np.array_equal(ua, ub) and np.array_equal(ra, rb, equal_nan=True)
    uc, info = h.step_batch(x, u, threads=2)
    assert np.array_equal(uc, ua) and np.array_equal(info.risk, ra, equal_nan=True)


@pytest.mark.parametrize("file", ["point-mass.toml", "arm.toml", "inverted-pendulum.toml", "corridor.toml"])
def test_scenario_files_with_mjcf_models_round_trip(file):
    import pathlib

    tomllib = pytest.importorskip("tomllib")  # Python ≥ 3.11

    path = pathlib.Path(__file__).resolve().parents[2] / "scenarios" / file
    f = drcbf.SafetyFilter.from_scenario(str(path), objective="min-norm")
    x0 = np.asarray(tomllib.loads(path.read_text())["initial_state"], float)
    rng = np.random.default_rng(1)
    x = x0 + rng.normal(0.0, 0.01, (10, f.state_dim))
    lo, hi = f.input_bounds
    u = rng.uniform(lo, hi, (10, f.input_dim))
    f.step(x[0], u[0])
    g = pickle.loads(pickle.dumps(f))
    h = copy.deepcopy(f)
    ua, ra = run(f, x, u)
    assert np.array_equal(run(g, x, u)[0], ua)
    uc, info = h.step_batch(x, u, threads=2)
    assert np.array_equal(uc, ua) and np.array_equal(info.risk, ra, equal_nan=True)
