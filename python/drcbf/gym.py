"""Gymnasium wrappers that pass every action through a drcbf safety filter.

    from drcbf.gym import SafetyFilterWrapper
    env = SafetyFilterWrapper(env, filt, state_fn=lambda env, obs: obs[:4])
    obs, reward, terminated, truncated, info = env.step(policy_action)
    info["drcbf"]["risk"]      # R per obstacle at the state the filter read

    from drcbf.gym import SafetyFilterVectorWrapper
    envs = SafetyFilterVectorWrapper(gymnasium.vector.SyncVectorEnv([...]), filt, state_fn)
    obs, rewards, terminations, truncations, infos = envs.step(policy_actions)
    infos["drcbf"]["risk"]     # (num_envs, J): one step_batch per step

The filter's time advances by the environment's time step ``dt``, read from the
environment where it says it: ``env.unwrapped.dt`` (every MuJoCo environment:
``model.opt.timestep × frame_skip``; also classic control's Pendulum), else
``env.unwrapped.model.opt.timestep × env.unwrapped.frame_skip`` (a MuJoCo model
without the ``dt`` property; ``frame_skip`` 1 when absent), else
``env.unwrapped.tau`` (CartPole and friends). An explicit ``dt=`` wins. The
rendering rate ``metadata["render_fps"]`` is not a time step and is not used. An
environment with none of these needs ``dt=`` (a ``ValueError`` says so; so does a
``dt`` that is not a positive number).

The wrapped environment receives the filtered action; the policy's action is the
filter's nominal input. ``state_fn(env, obs)`` gives the filter's state from the
last observation (and the environment, for simulators whose observation is not
the full state). Gymnasium is not a dependency of drcbf; importing this module
requires it (``pip install gymnasium``).
"""

from __future__ import annotations

import math
from typing import Any, Callable, Dict, Optional, SupportsFloat, Tuple

import gymnasium
import gymnasium.vector
import numpy as np

from ._drcbf import SafetyFilter

__all__ = ["SafetyFilterWrapper", "SafetyFilterVectorWrapper", "env_dt"]

_DT_HELP = (
    "pass the environment's time step in seconds as dt= (the wrapper reads env.unwrapped.dt, "
    "env.unwrapped.model.opt.timestep × frame_skip or env.unwrapped.tau where the environment has them)"
)


def _checked_dt(dt: Any, source: str) -> float:
    try:
        value = float(dt)
    except (TypeError, ValueError):
        raise ValueError(f"{source} = {dt!r} is not a time step: {_DT_HELP}") from None
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{source} = {value} is not a positive time step: {_DT_HELP}")
    return value


def env_dt(env: gymnasium.Env) -> Optional[float]:
    """The time step [s] ``env`` declares (see the module's docstring), or None."""
    u = getattr(env, "unwrapped", env)
    dt = getattr(u, "dt", None)
    if dt is not None:
        return _checked_dt(dt, "env.unwrapped.dt")
    timestep = getattr(getattr(getattr(u, "model", None), "opt", None), "timestep", None)
    if timestep is not None:
        return _checked_dt(float(timestep) * getattr(u, "frame_skip", 1), "env.unwrapped.model.opt.timestep × frame_skip")
    tau = getattr(u, "tau", None)
    if tau is not None:
        return _checked_dt(tau, "env.unwrapped.tau")
    return None


def _check_filter(filter: Any, input_shape: Any, space: Any, input_dim_of: str = "action space") -> None:
    if not isinstance(filter, SafetyFilter):
        raise TypeError(f"filter must be a drcbf.SafetyFilter, got {type(filter).__name__}")
    if input_shape is None or len(input_shape) != 1 or input_shape[0] != filter.input_dim:
        raise ValueError(
            f"the {input_dim_of} {space} must be a 1-D Box of the filter's input dimension ({filter.input_dim})"
        )
    if filter.objective != "min-norm":
        raise ValueError(
            f"the filter's objective is {filter.objective!r}, which ignores the policy's action: "
            "build it with objective='min-norm' (SafetyFilter.from_scenario(..., objective='min-norm'))"
        )


class SafetyFilterWrapper(gymnasium.Wrapper):
    """Filters each action of ``env`` through ``filter`` before ``env.step``.

    Args:
        env: any Gymnasium environment with a continuous (Box) action space of the
            filter's input dimension.
        filter: a :class:`drcbf.SafetyFilter` whose input is the action, with the
            ``min-norm`` objective (the input closest to the policy's action).
        state_fn: ``state_fn(env, obs) -> x``, the filter's state from the last
            observation.
        samples_fn: optional ``samples_fn(env, obs) -> samples``: noise samples the
            robot observed (else the filter draws from its own noise model).
        p_true_fn: optional ``p_true_fn(env, obs, u) -> array``: the world's true
            violation probability per obstacle, reported as ``info["drcbf"]["p_true"]``
            when the environment knows it.
        dt: the environment's time step [s]: the filter's time advances by it each
            step. Default: the one the environment declares (``env.unwrapped.dt``,
            ``model.opt.timestep × frame_skip``, ``tau``); an environment without
            one needs it (``ValueError``), as does a ``dt`` that is not positive.

    ``info["drcbf"]`` holds, for each step: ``u_nominal`` (the policy's action),
    ``u_filtered`` (what the environment got), ``risk``, ``h``, ``slack`` (per
    obstacle), ``status`` (``optimal``, ``relaxed``, ``fallback``), ``max_slack``,
    ``obstacles`` and ``p_true`` (None unless ``p_true_fn`` is given).
    """

    def __init__(
        self,
        env: gymnasium.Env,
        filter: SafetyFilter,
        state_fn: Callable[[gymnasium.Env, Any], Any],
        *,
        samples_fn: Optional[Callable[[gymnasium.Env, Any], Any]] = None,
        p_true_fn: Optional[Callable[[gymnasium.Env, Any, np.ndarray], Any]] = None,
        dt: Optional[float] = None,
    ):
        super().__init__(env)
        space = env.action_space
        _check_filter(filter, getattr(space, "shape", None), space)
        if dt is None:
            dt = env_dt(env)
            if dt is None:
                raise ValueError(f"{type(env.unwrapped).__name__} declares no time step: {_DT_HELP}")
        self.filter = filter
        self.state_fn = state_fn
        self.samples_fn = samples_fn
        self.p_true_fn = p_true_fn
        self.dt = _checked_dt(dt, "dt")
        self._obs: Any = None
        self._t = 0.0

    def reset(self, *, seed: Optional[int] = None, options: Optional[Dict[str, Any]] = None):
        obs, info = self.env.reset(seed=seed, options=options)
        if seed is not None:
            self.filter.reset(seed)
        self._obs = obs
        self._t = 0.0
        return obs, info

    def step(self, action: Any) -> Tuple[Any, SupportsFloat, bool, bool, Dict[str, Any]]:
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        x = np.asarray(self.state_fn(self.env, self._obs), dtype=np.float64)
        u_nom = np.asarray(action, dtype=np.float64)
        samples = None if self.samples_fn is None else self.samples_fn(self.env, self._obs)
        u, info = self.filter.step(x, u_nom, samples, t=self._t)
        report = {
            "u_nominal": u_nom,
            "u_filtered": u,
            "risk": info.risk,
            "h": info.h,
            "slack": info.slack,
            "status": info.status,
            "max_slack": info.max_slack,
            "obstacles": info.obstacles,
            "p_true": None if self.p_true_fn is None else np.asarray(self.p_true_fn(self.env, self._obs, u)),
        }
        action_out = u.astype(getattr(self.env.action_space, "dtype", np.float64), copy=False)
        obs, reward, terminated, truncated, env_info = self.env.step(action_out)
        self._obs = obs
        self._t += self.dt
        env_info = dict(env_info)
        env_info["drcbf"] = report
        return obs, reward, terminated, truncated, env_info


class SafetyFilterVectorWrapper(gymnasium.vector.VectorWrapper):
    """Filters the actions of every sub-environment of a Gymnasium ``VectorEnv``
    (``SyncVectorEnv``, ``AsyncVectorEnv``) in **one**
    :meth:`SafetyFilter.step_batch` call per step (solved in parallel for a
    scenario filter; equal to filtering each sub-environment's action in turn).

    Args:
        env: a vector environment whose single action space is a 1-D Box of the
            filter's input dimension.
        filter: a :class:`drcbf.SafetyFilter` with the ``min-norm`` objective.
        state_fn: ``state_fn(env, obs) -> X``, the filter's states ``(num_envs, n)``
            from the batched observation.
        samples_fn: optional ``samples_fn(env, obs) -> samples`` of shape
            ``(num_envs, J, N·noise_dim)`` (else the filter draws its own).
        dt: the sub-environments' time step [s]; default: what they declare
            (``get_attr("dt")``, else ``get_attr("tau")``), else a ``ValueError``.
        threads: worker threads of ``step_batch`` (default: rayon's, the cores).

    Each sub-environment's time restarts at 0 when it resets (after the autoreset
    step, in ``next-step`` autoreset mode). ``infos["drcbf"]`` holds arrays with a
    leading env axis: ``u_nominal``, ``u_filtered`` ``(num_envs, m)``, ``risk``,
    ``h``, ``slack`` ``(num_envs, J)``, ``status`` (str array), ``max_slack``,
    ``t`` ``(num_envs,)``, and ``obstacles``.
    """

    def __init__(
        self,
        env: gymnasium.vector.VectorEnv,
        filter: SafetyFilter,
        state_fn: Callable[[gymnasium.vector.VectorEnv, Any], Any],
        *,
        samples_fn: Optional[Callable[[gymnasium.vector.VectorEnv, Any], Any]] = None,
        dt: Optional[float] = None,
        threads: Optional[int] = None,
    ):
        super().__init__(env)
        space = env.single_action_space
        _check_filter(filter, getattr(space, "shape", None), space, "single action space")
        if dt is None:
            dt = self._declared_dt(env)
        self.filter = filter
        self.state_fn = state_fn
        self.samples_fn = samples_fn
        self.threads = threads
        self.dt = _checked_dt(dt, "dt")
        self._obs: Any = None
        self._t = np.zeros(env.num_envs)
        self._resetting = np.zeros(env.num_envs, dtype=bool)

    @staticmethod
    def _declared_dt(env: gymnasium.vector.VectorEnv) -> float:
        get_attr = getattr(env, "get_attr", None)
        if get_attr is None:
            raise ValueError(f"{type(env).__name__} has no get_attr to read the sub-environments' time step: {_DT_HELP}")
        for name in ("dt", "tau"):
            try:
                values = get_attr(name)
            except AttributeError:
                continue
            values = [float(v) for v in values]
            if len(set(values)) != 1:
                raise ValueError(f"the sub-environments' {name} differ ({values}): {_DT_HELP}")
            return _checked_dt(values[0], f"the sub-environments' {name}")
        raise ValueError(f"the sub-environments declare no time step: {_DT_HELP}")

    def reset(self, *, seed: Any = None, options: Optional[Dict[str, Any]] = None):
        obs, info = self.env.reset(seed=seed, options=options)
        if seed is not None:
            first = seed[0] if isinstance(seed, (list, tuple)) else seed
            if first is not None:
                self.filter.reset(int(first))
        mask = None if options is None else options.get("reset_mask")
        if mask is None:
            self._t[:] = 0.0
            self._resetting[:] = False
        else:
            self._t[np.asarray(mask, dtype=bool)] = 0.0
        self._obs = obs
        return obs, info

    def step(self, actions: Any):
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        x = np.asarray(self.state_fn(self.env, self._obs), dtype=np.float64)
        u_nom = np.asarray(actions, dtype=np.float64)
        samples = None if self.samples_fn is None else self.samples_fn(self.env, self._obs)
        t = self._t.copy()
        u, info = self.filter.step_batch(x, u_nom, samples, t=t, threads=self.threads)
        report = {
            "u_nominal": u_nom,
            "u_filtered": u,
            "risk": info.risk,
            "h": info.h,
            "slack": info.slack,
            "status": np.array(info.status),
            "max_slack": info.max_slack,
            "t": t,
            "obstacles": info.obstacles,
        }
        action_out = u.astype(getattr(self.env.single_action_space, "dtype", np.float64), copy=False)
        obs, rewards, terminations, truncations, infos = self.env.step(action_out)
        done = np.logical_or(terminations, truncations)
        self._t += self.dt
        mode = self.env.metadata.get("autoreset_mode")
        if getattr(mode, "value", mode) == "NextStep":
            # This step reset the sub-environments done at the last one.
            self._t[self._resetting] = 0.0
            self._resetting = done
        elif getattr(mode, "value", mode) == "SameStep":
            self._t[done] = 0.0
        self._obs = obs
        infos = dict(infos)
        infos["drcbf"] = report
        return obs, rewards, terminations, truncations, infos
