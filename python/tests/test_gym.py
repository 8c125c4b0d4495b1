"""drcbf.gym.SafetyFilterWrapper around a small pure-Python Gymnasium
environment: a point robot (ẋ = u) whose policy drives straight through a
disc. Unwrapped it enters the disc; wrapped it never does."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium import spaces

import drcbf
from drcbf.gym import SafetyFilterWrapper

CENTRE = np.array([1.0, 0.0])
RADIUS = 0.3
DT = 0.05


class PointRobot(gymnasium.Env):
    """A planar single integrator: observation = position, action = velocity in
    [-1, 1]², Euler steps of DT. The episode ends at the goal (2, 0.05)."""

    metadata = {"render_modes": []}

    def __init__(self, action_dim=2):
        self.observation_space = spaces.Box(-5.0, 5.0, shape=(2,), dtype=np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(action_dim,), dtype=np.float32)
        self.p = np.zeros(2)
        self.received = []

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.p = np.array([0.0, 0.05])
        self.received = []
        return self.p.copy(), {}

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        self.received.append(a.copy())
        self.p = self.p + DT * np.clip(a, -1.0, 1.0)
        dist = np.linalg.norm(self.p - CENTRE)
        terminated = bool(np.linalg.norm(self.p - np.array([2.0, 0.05])) < 0.05)
        return self.p.copy(), -dist, terminated, False, {"distance": dist}


def policy(obs):
    """Straight at the goal, full speed along x: through the disc."""
    return np.array([1.0, 0.0], dtype=np.float32)


class SingleIntegrator:
    state_dim = 2
    input_dim = 2
    input_bounds = ([-1.0, -1.0], [1.0, 1.0])

    def f(self, x):
        return np.zeros(2)

    def g(self, x):
        return np.eye(2)

    def jac_f(self, x):
        return np.zeros((2, 2))


class Disc:
    """h(x, w) = ρ² − ‖p − c‖² + w, a Python barrier object."""

    name = "disc"

    def __init__(self, radius):
        self.r = radius

    def value(self, x, w):
        d = x - CENTRE
        return self.r**2 - d @ d + w[0]

    def gradient(self, x, w):
        return -2.0 * (x - CENTRE)

    def hessian(self, x, w):
        return -2.0 * np.eye(2)


def make_filter(barrier):
    return drcbf.SafetyFilter(
        SingleIntegrator(),
        [barrier],
        kind="dr-cbf",
        measure="wasserstein-ball",
        alpha=0.95,
        epsilon=0.005,
        n_samples=50,
        noise=drcbf.Noise.gaussian(0.0, 0.01),
        gains=[(2.0, 1.0)],
        seed=3,
    )


def rollout(env, steps=120):
    obs, _ = env.reset(seed=1)
    dists, infos = [np.linalg.norm(obs - CENTRE)], []
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        dists.append(np.linalg.norm(obs - CENTRE))
        infos.append(info)
        if terminated or truncated:
            break
    return np.array(dists), infos


def test_unfiltered_policy_enters_the_disc():
    dists, _ = rollout(PointRobot())
    assert dists.min() < RADIUS


@pytest.mark.parametrize(
    "barrier",
    [Disc(RADIUS), {"kind": "circle", "name": "disc", "centre": CENTRE.tolist(), "radius": RADIUS}],
    ids=["python-object", "dict"],
)
def test_wrapped_policy_never_enters_the_disc(barrier):
    base = PointRobot()
    env = SafetyFilterWrapper(base, make_filter(barrier), state_fn=lambda env, obs: obs, dt=DT)
    dists, infos = rollout(env)
    assert dists.min() > RADIUS, dists.min()
    # it did not just stop: it went around and reached the goal side
    assert base.p[0] > CENTRE[0] + RADIUS
    report = infos[0]["drcbf"]
    assert set(report) == {"u_nominal", "u_filtered", "risk", "h", "slack", "status", "max_slack", "obstacles", "p_true"}
    assert report["obstacles"] == ["disc"]
    assert report["p_true"] is None
    assert infos[0]["distance"] == pytest.approx(dists[1])  # the env's own info is kept
    for info, received in zip(infos, base.received):
        r = info["drcbf"]
        np.testing.assert_array_equal(r["u_nominal"], [1.0, 0.0])
        # the environment got the filtered action (cast to its float32 Box)
        np.testing.assert_array_equal(received, r["u_filtered"].astype(np.float32))
        assert r["status"] in ("optimal", "relaxed")
        assert r["risk"].shape == r["h"].shape == r["slack"].shape == (1,)
    # the filter acted: somewhere the action was not the policy's
    assert any(not np.allclose(i["drcbf"]["u_filtered"], [1.0, 0.0]) for i in infos)


def test_samples_and_p_true_functions():
    base = PointRobot()
    filt = make_filter(Disc(RADIUS))
    seen = []

    def samples_fn(env, obs):
        s = np.linspace(-0.02, 0.03, 50)
        seen.append(s)
        return s

    def p_true_fn(env, obs, u):
        return [0.0]

    env = SafetyFilterWrapper(base, filt, state_fn=lambda env, obs: obs, samples_fn=samples_fn, p_true_fn=p_true_fn, dt=DT)
    obs, _ = env.reset(seed=1)
    h = Disc(RADIUS).value(obs, [0.0])
    obs2, _, _, _, info = env.step(policy(obs))
    r = info["drcbf"]
    np.testing.assert_array_equal(r["p_true"], [0.0])
    want = drcbf.risk(seen[0], measure="wasserstein-ball", alpha=0.95, epsilon=0.005, h=h).value
    assert r["risk"][0] == pytest.approx(want, abs=1e-12)
    np.testing.assert_array_equal(filt.samples(), seen[0])


def test_reset_seed_reseeds_the_filter():
    env = SafetyFilterWrapper(PointRobot(), make_filter(Disc(RADIUS)), state_fn=lambda env, obs: obs, dt=DT)
    _, a = rollout(env, steps=30)
    _, b = rollout(env, steps=30)  # reset(seed=1) again
    assert [i["drcbf"]["risk"][0] for i in a] == [i["drcbf"]["risk"][0] for i in b]


def test_wrong_action_space_dimension():
    with pytest.raises(ValueError, match=r"1-D Box of the filter's input dimension \(2\)"):
        SafetyFilterWrapper(PointRobot(action_dim=3), make_filter(Disc(RADIUS)), state_fn=lambda env, obs: obs)


def test_wrong_filter_and_step_before_reset():
    with pytest.raises(TypeError, match="filter must be a drcbf.SafetyFilter"):
        SafetyFilterWrapper(PointRobot(), object(), state_fn=lambda env, obs: obs)
    env = SafetyFilterWrapper(PointRobot(), make_filter(Disc(RADIUS)), state_fn=lambda env, obs: obs)
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(np.zeros(2, dtype=np.float32))
