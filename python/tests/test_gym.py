"""drcbf.gym.SafetyFilterWrapper around a small pure-Python Gymnasium
environment: a point robot (ẋ = u) whose policy drives straight through a
disc. Unwrapped it enters the disc; wrapped it never does."""

from __future__ import annotations

import copy

import gymnasium
import gymnasium.vector
import gymnasium.wrappers
import numpy as np
import pytest
from gymnasium import spaces

import drcbf
from drcbf.gym import SafetyFilterVectorWrapper, SafetyFilterWrapper, env_dt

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
    env = SafetyFilterWrapper(PointRobot(), make_filter(Disc(RADIUS)), state_fn=lambda env, obs: obs, dt=DT)
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(np.zeros(2, dtype=np.float32))


# --- the time step -------------------------------------------------------------


class Integrator1D:
    state_dim = 1
    input_dim = 1
    input_bounds = ([-2.0], [2.0])

    def f(self, x):
        return np.zeros(1)

    def g(self, x):
        return np.eye(1)

    def jac_f(self, x):
        return np.zeros((1, 1))


class Below:
    """h(x, w) = x − 1 + w: keep x ≤ 1."""

    name = "below"

    def value(self, x, w):
        return x[0] - 1.0 + w[0]

    def gradient(self, x, w):
        return np.array([1.0])

    def hessian(self, x, w):
        return np.zeros((1, 1))


def filter_1d():
    # (measure cvar: the ball's support terms assume a planar position, a 1-D state has none)
    return drcbf.SafetyFilter(
        Integrator1D(), [Below()], measure="cvar", n_samples=20, noise=drcbf.Noise.gaussian(0.0, 0.01), seed=2
    )


def pendulum_speed(env, obs):
    return np.asarray(obs)[2:3]


def test_dt_is_read_from_the_environment_and_time_advances():
    env = SafetyFilterWrapper(gymnasium.make("Pendulum-v1"), filter_1d(), state_fn=pendulum_speed)
    assert env.dt == env.unwrapped.dt == 0.05
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.array([0.5], dtype=np.float32))
    assert env._t == pytest.approx(0.15)
    # an explicit dt wins
    assert SafetyFilterWrapper(gymnasium.make("Pendulum-v1"), filter_1d(), state_fn=pendulum_speed, dt=0.01).dt == 0.01


def test_dt_from_a_mujoco_model_and_frame_skip():
    mujoco = pytest.importorskip("mujoco")

    class Sim(PointRobot):
        frame_skip = 4

        def __init__(self):
            super().__init__()
            self.model = mujoco.MjModel.from_xml_string(
                '<mujoco><option timestep="0.0125"/><worldbody><body><joint type="slide"/>'
                '<geom size="0.1"/></body></worldbody></mujoco>'
            )

    assert env_dt(Sim()) == 0.05
    env = SafetyFilterWrapper(Sim(), make_filter(Disc(RADIUS)), state_fn=lambda env, obs: obs)
    assert env.dt == 0.05


def test_a_mujoco_gymnasium_environment():
    pytest.importorskip("mujoco")
    pytest.importorskip("imageio")  # gymnasium's MuJoCo environments import it
    base = gymnasium.make("InvertedPendulum-v5")
    env = SafetyFilterWrapper(base, filter_1d(), state_fn=lambda env, obs: obs[3:4])
    assert env.dt == base.unwrapped.dt == base.unwrapped.model.opt.timestep * base.unwrapped.frame_skip
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([1.0], dtype=np.float32))
    assert info["drcbf"]["status"] in ("optimal", "relaxed")


@pytest.mark.parametrize("dt", [None, 0.0, -0.1, float("nan")])
def test_a_missing_or_non_positive_dt_is_refused(dt):
    with pytest.raises(ValueError, match="dt="):
        SafetyFilterWrapper(PointRobot(), make_filter(Disc(RADIUS)), state_fn=lambda env, obs: obs, dt=dt)


# --- vector environments -------------------------------------------------------


def test_vector_wrapper_filters_all_sub_environments_in_one_batch():
    envs = gymnasium.vector.SyncVectorEnv([PointRobot, PointRobot, PointRobot])
    filt = make_filter(Disc(RADIUS))
    twin = copy.deepcopy(filt)
    wrapped = SafetyFilterVectorWrapper(envs, filt, state_fn=lambda env, obs: obs, dt=DT)
    obs, _ = wrapped.reset(seed=1)
    twin.reset(1)  # as the wrapper's reset(seed=1) did to its filter
    for k in range(40):
        actions = np.tile(policy(None), (3, 1))
        actions[1, 1] = 0.3  # a different nominal for one env
        x = obs.copy()
        obs, _, _, _, infos = wrapped.step(actions)
        r = infos["drcbf"]
        assert r["u_filtered"].shape == (3, 2) and r["risk"].shape == (3, 1) and r["status"].shape == (3,)
        np.testing.assert_allclose(r["t"], np.full(3, k * DT), rtol=1e-12)
        # the batch equals filtering each sub-environment's action in turn
        for i in range(3):
            u, info = twin.step(x[i], actions[i].astype(np.float64), t=r["t"][i])
            assert np.array_equal(r["u_filtered"][i], u)
            assert r["risk"][i, 0] == info.risk[0]
    # every sub-environment stayed out of the disc
    for env in envs.envs:
        assert np.linalg.norm(env.unwrapped.p - CENTRE) > RADIUS


def test_vector_time_restarts_after_the_autoreset():
    envs = gymnasium.vector.SyncVectorEnv(
        [lambda: gymnasium.wrappers.TimeLimit(PointRobot(), max_episode_steps=3)] * 2
    )
    wrapped = SafetyFilterVectorWrapper(envs, make_filter(Disc(RADIUS)), state_fn=lambda env, obs: obs, dt=DT)
    wrapped.reset(seed=0)
    ts = []
    for _ in range(6):
        _, _, _, trunc, infos = wrapped.step(np.zeros((2, 2)))
        ts.append(infos["drcbf"]["t"][0])
    # steps 1-3 at 0, DT, 2DT (truncated at 3); step 4 is the autoreset; then 0 again
    np.testing.assert_allclose(ts, [0.0, DT, 2 * DT, 3 * DT, 0.0, DT])


def test_async_vector_env_and_its_declared_dt():
    envs = gymnasium.vector.AsyncVectorEnv([lambda: gymnasium.make("Pendulum-v1")] * 2)
    try:
        wrapped = SafetyFilterVectorWrapper(envs, filter_1d(), state_fn=lambda env, obs: obs[:, 2:3])
        assert wrapped.dt == 0.05
        obs, _ = wrapped.reset(seed=3)
        _, _, _, _, infos = wrapped.step(np.full((2, 1), 1.5, dtype=np.float32))
        r = infos["drcbf"]
        assert r["u_filtered"].shape == (2, 1)
        assert np.all(r["u_filtered"][:, 0] <= 1.5)
    finally:
        envs.close()


def test_vector_wrapper_refusals():
    envs = gymnasium.vector.SyncVectorEnv([PointRobot])
    with pytest.raises(ValueError, match="declare no time step"):
        SafetyFilterVectorWrapper(envs, make_filter(Disc(RADIUS)), state_fn=lambda env, obs: obs)
    with pytest.raises(ValueError, match="single action space"):
        SafetyFilterVectorWrapper(envs, filter_1d(), state_fn=lambda env, obs: obs, dt=DT)
    wrapped = SafetyFilterVectorWrapper(envs, make_filter(Disc(RADIUS)), state_fn=lambda env, obs: obs, dt=DT)
    with pytest.raises(RuntimeError, match="call reset"):
        wrapped.step(np.zeros((1, 2)))
