"""The barrier classes of drcbf.barriers against the Rust barriers they stand for:
a half-plane, a state bound and a circle given as classes filter like their dicts,
keep a double integrator on the safe side, pickle, and refuse bad arguments."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

import drcbf
from drcbf.barriers import Box, Circle, Geometry, HalfPlane, JointLimit, StateBound


class PlanarDoubleIntegrator:
    """x = (px, py, vx, vy), ẍ = u, |u_i| ≤ 2."""

    state_dim, input_dim = 4, 2
    input_bounds = (np.array([-2.0, -2.0]), np.array([2.0, 2.0]))

    def f(self, x):
        return np.array([x[2], x[3], 0.0, 0.0])

    def g(self, x):
        return np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])

    def jac_f(self, x):
        j = np.zeros((4, 4))
        j[0, 2] = j[1, 3] = 1.0
        return j


def test_classes_are_the_dicts_of_their_kinds():
    wall = HalfPlane("top", normal=np.array([0.0, 2.0]), offset=0.5)
    assert wall == {"kind": "half-plane", "name": "top", "normal": [0.0, 2.0], "offset": 0.5}
    assert repr(wall) == "HalfPlane(name='top', normal=[0.0, 2.0], offset=0.5)"
    assert StateBound("x", 0, max=1.0) == {"kind": "state-bound", "name": "x", "index": 0, "max": 1.0}
    assert JointLimit("hinge", "hinge") == {"kind": "joint-limit", "name": "hinge", "joint": "hinge"}
    g = Geometry("post", "all", 0.02, shape="capsule", from_=[1, 0, 0], to=[1, 0, 1], radius=0.05)
    assert g["from"] == [1.0, 0.0, 0.0] and g["robot_geoms"] == "all"
    for b in (wall, StateBound("v", 2, min=-1, max=1), g, Circle("o", (1, 2), 0.3)):
        assert pickle.loads(pickle.dumps(b)) == b


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: HalfPlane("w", [0.0, 0.0], 1.0), "normal must not be zero"),
        (lambda: HalfPlane("w", [0.0, 1.0, 0.0, 0.0], 1.0), "normal must have 2 or 3 entries"),
        (lambda: HalfPlane("w", [np.nan, 1.0], 1.0), "normal must be finite"),
        (lambda: StateBound("b", 0), "give min, max or both"),
        (lambda: StateBound("b", 0, min=1.0, max=0.5), "must be below max"),
        (lambda: StateBound("b", -1, max=1.0), "index must be"),
        (lambda: Circle("", [0, 0], 1.0), "name must be"),
    ],
)
def test_bad_arguments_are_value_errors(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_a_python_robot_between_walls_and_under_a_speed_bound_stays_inside():
    # The corridor |y| ≤ 0.5 as two half-planes and |vx| ≤ 1 as a state bound; the
    # nominal pushes up and right, hard. The vanilla CBF at relative degree 2 for the
    # walls cannot share a filter with the speed bound (degree 1), so two filters.
    walls = [HalfPlane("top", [0.0, 1.0], 0.5), HalfPlane("bottom", [0.0, -1.0], 0.5)]
    f = drcbf.SafetyFilter(PlanarDoubleIntegrator(), walls, kind="cbf", gains=[(2.0, 2.0)])
    assert f.relative_degree == 2 and f.obstacles == ["top", "bottom"]
    x, dt = np.array([0.0, 0.0, 0.5, 0.0]), 0.01
    top = 0.0
    for _ in range(600):
        u, info = f.step(x, np.array([1.0, 2.0]))
        x = x + dt * np.array([x[2], x[3], u[0], u[1]])
        top = max(top, x[1])
    assert top <= 0.5 + 1e-3, top
    assert top > 0.45, top  # it did press against the wall
    speed = drcbf.SafetyFilter(
        PlanarDoubleIntegrator(), [StateBound("vx", 2, min=-1.0, max=1.0)], kind="cbf", gains=[(5.0, 5.0)]
    )
    assert speed.relative_degree == 1
    x = np.array([0.0, 0.0, 0.0, 0.0])
    fastest = 0.0
    for _ in range(400):
        u, _ = speed.step(x, np.array([2.0, 0.0]))
        x = x + dt * np.array([x[2], x[3], u[0], u[1]])
        fastest = max(fastest, x[2])
    assert 0.95 < fastest <= 1.0 + 1e-3, fastest
    # Both degrees in one filter: refused, saying which rows differ.
    with pytest.raises(ValueError, match="relative degree"):
        drcbf.SafetyFilter(PlanarDoubleIntegrator(), walls + [StateBound("vx", 2, max=1.0)], kind="cbf")


def test_a_state_bound_past_the_state_is_refused_naming_it():
    with pytest.raises(ValueError, match="index"):
        drcbf.SafetyFilter(PlanarDoubleIntegrator(), [StateBound("far", 9, max=1.0)], kind="cbf")


def test_a_python_robot_goes_around_a_box():
    # ẍ = u in the plane past a rotated box kept 0.1 m away: the vanilla CBF at
    # relative degree 2 keeps the distance while the nominal pushes through it.
    crate = Box("crate", centre=[1.0, 0.05], half_sizes=[0.2, 0.3], yaw=0.3, radius=0.1)
    f = drcbf.SafetyFilter(PlanarDoubleIntegrator(), [crate], kind="cbf", gains=[(3.0, 3.0)])
    x, dt, nearest = np.array([0.0, 0.0, 0.0, 0.0]), 0.01, np.inf
    c, s = np.cos(0.3), np.sin(0.3)
    for _ in range(500):
        u, _ = f.step(x, np.array([1.0 - x[2], -x[3]]) * 2.0)
        x = x + dt * np.array([x[2], x[3], u[0], u[1]])
        q = np.array([[c, s], [-s, c]]) @ (x[:2] - np.array([1.0, 0.05]))
        e = np.maximum(np.abs(q) - np.array([0.2, 0.3]), 0.0)
        nearest = min(nearest, float(np.hypot(*e)))
    assert x[0] > 1.5, x  # it got past
    assert nearest >= 0.1 - 2e-3, nearest
    with pytest.raises(ValueError, match="radius"):
        drcbf.SafetyFilter(PlanarDoubleIntegrator(), [Box("b", [1.0, 0.0], [0.2, 0.2])], kind="cbf")


class Integrator1D:
    """ẋ = u on the line: a one-entry state."""

    state_dim = 1
    input_dim = 1
    input_bounds = (np.array([-2.0]), np.array([2.0]))

    def f(self, x):
        return np.zeros(1)

    def g(self, x):
        return np.ones((1, 1))

    def jac_f(self, x):
        return np.zeros((1, 1))


@pytest.mark.parametrize("measure", ["wasserstein-ball", "cvar", "gaussian"])
def test_a_one_entry_state_under_every_measure(measure):
    # The ball's support terms once read a second state entry that a 1-D state
    # does not have (a panic); the bound keeps x ≤ 1 under each measure.
    f = drcbf.SafetyFilter(
        Integrator1D(), [StateBound("wall", 0, max=1.0)], kind="dr-cbf", measure=measure, epsilon=0.05
    )
    u, info = f.step(np.array([0.9]), np.array([2.0]))
    assert np.isfinite(info.risk).all() and info.status == "optimal"
    assert u[0] < 2.0 and info.condition[0] <= 1e-9
