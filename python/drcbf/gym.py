"""A Gymnasium wrapper that passes every action through a drcbf safety filter.

    from drcbf.gym import SafetyFilterWrapper
    env = SafetyFilterWrapper(env, filt, state_fn=lambda env, obs: obs[:4])
    obs, reward, terminated, truncated, info = env.step(policy_action)
    info["drcbf"]["risk"]      # R per obstacle at the state the filter read

The wrapped environment receives the filtered action; the policy's action is the
filter's nominal input. ``state_fn(env, obs)`` gives the filter's state from the
last observation (and the environment, for simulators whose observation is not
the full state). Gymnasium is not a dependency of drcbf; importing this module
requires it (``pip install gymnasium``).
"""

from __future__ import annotations

from typing import Any, Callable, Dict, Optional, SupportsFloat, Tuple

import gymnasium
import numpy as np

from ._drcbf import SafetyFilter

__all__ = ["SafetyFilterWrapper"]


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
        dt: the environment's time step [s], passed to the filter as time.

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
        dt: float = 0.0,
    ):
        super().__init__(env)
        if not isinstance(filter, SafetyFilter):
            raise TypeError(f"filter must be a drcbf.SafetyFilter, got {type(filter).__name__}")
        space = env.action_space
        shape = getattr(space, "shape", None)
        if shape is None or len(shape) != 1 or shape[0] != filter.input_dim:
            raise ValueError(
                f"the action space {space} must be a 1-D Box of the filter's input dimension ({filter.input_dim})"
            )
        if filter.objective != "min-norm":
            raise ValueError(
                f"the filter's objective is {filter.objective!r}, which ignores the policy's action: "
                "build it with objective='min-norm' (SafetyFilter.from_scenario(..., objective='min-norm'))"
            )
        self.filter = filter
        self.state_fn = state_fn
        self.samples_fn = samples_fn
        self.p_true_fn = p_true_fn
        self.dt = float(dt)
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
