"""Type stubs of drcbf's native module (PyO3). Use it through ``drcbf``."""

from __future__ import annotations

from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union, final

import numpy as np
import numpy.typing as npt

__all__ = [
    "__version__",
    "risk",
    "measures",
    "Noise",
    "w1_to_samples",
    "dkw_radius",
    "calibrate",
    "calibrate_samples",
    "read_recording",
    "SafetyFilter",
    "StepInfo",
    "BatchInfo",
    "filter_kinds",
    "_restore_filter",
    "run",
    "batch",
    "scenario_toml",
    "scenario_names",
    "results_columns",
]

__version__: str

_ArrayLike = npt.ArrayLike
_FloatArray = npt.NDArray[np.float64]

@final
class Noise:
    """A scalar noise law, seeded sampling and its distribution functions."""

    @staticmethod
    def from_json(text: str) -> Noise: ...
    @staticmethod
    def gaussian(mean: float = 0.0, std: float = 1.0) -> Noise:
        """Gaussian N(mean, std²) (``std`` is the standard deviation)."""
    @staticmethod
    def laplace(mean: float = 0.0, scale: float = 1.0) -> Noise:
        """Laplace with location ``mean`` and scale b (std = √2·b)."""
    @staticmethod
    def student_t(dof: float, mean: float = 0.0, scale: float = 1.0) -> Noise:
        """Student-t with ``dof`` degrees of freedom, location and scale."""
    @staticmethod
    def uniform(lo: float, hi: float) -> Noise:
        """Uniform on [lo, hi]."""
    @staticmethod
    def mixture(mean1: float, std1: float, mean2: float, std2: float, weight: float) -> Noise:
        """Two Gaussians; with probability ``weight`` the second."""
    def to_json(self) -> str: ...
    def to_dict(self) -> Dict[str, Any]:
        """The law as the scenario's table (``{"kind": "gaussian", "mean": 0.0, "std": 0.1}``)."""
    def sample(self, n: int, seed: int = 1) -> _FloatArray:
        """``n`` seeded draws (at most 10⁸)."""
    def cdf(self, t: Union[float, _ArrayLike]) -> Union[float, _FloatArray]: ...
    def sf(self, t: Union[float, _ArrayLike]) -> Union[float, _FloatArray]: ...
    def pdf(self, t: Union[float, _ArrayLike]) -> Union[float, _FloatArray]: ...
    def quantile(self, u: Union[float, _ArrayLike]) -> Union[float, _FloatArray]: ...
    def w1(self, other: Noise) -> float:
        """Exact type-1 Wasserstein distance to ``other``."""
    @property
    def mean(self) -> float: ...
    @property
    def std(self) -> float: ...
    @property
    def kind(self) -> str: ...

@final
class StepInfo:
    """What one filter step reports; per-obstacle values in the order of ``obstacles``."""

    @property
    def status(self) -> str:
        """``optimal``, ``relaxed``, ``fallback`` or ``unfiltered``."""
    @property
    def reason(self) -> str: ...
    @property
    def u(self) -> _FloatArray: ...
    @property
    def u_nom(self) -> _FloatArray: ...
    @property
    def risk(self) -> _FloatArray:
        """R(x) per obstacle on the step's samples (≤ 0: the risk condition holds)."""
    @property
    def h(self) -> _FloatArray: ...
    @property
    def row_value(self) -> _FloatArray: ...
    @property
    def var(self) -> _FloatArray: ...
    @property
    def condition(self) -> _FloatArray: ...
    @property
    def slack(self) -> _FloatArray: ...
    @property
    def active(self) -> List[bool]: ...
    @property
    def weights(self) -> Optional[List[_FloatArray]]:
        """π per obstacle when the step was called with ``weights=True``."""
    @property
    def obstacles(self) -> List[str]: ...
    @property
    def du_dx(self) -> Optional[_FloatArray]:
        """(m, n) ∂u*/∂x of a ``step(..., jacobians=True)`` (else None)."""
    @property
    def du_dunom(self) -> Optional[_FloatArray]:
        """(m, m) ∂u*/∂u_nom (zero for the CLF objective)."""
    @property
    def du_dtheta(self) -> Optional[_FloatArray]:
        """(m, p) ∂u*/∂θ, θ in the order of ``SafetyFilter.parameter_names``."""
    @property
    def sensitivity_flags(self) -> Optional[Dict[str, Any]]:
        """Degenerate cases and per-column sources of the Jacobians."""
    @property
    def max_slack(self) -> float: ...
    @property
    def delta(self) -> float: ...
    @property
    def qp_iterations(self) -> int: ...
    def to_dict(self) -> Dict[str, Any]: ...

@final
class BatchInfo:
    """What ``SafetyFilter.step_batch`` reports: per-row arrays with a leading
    batch axis B; per-obstacle arrays are (B, J) in the order of ``obstacles``.
    ``info[i]`` is row i's ``StepInfo``; ``len(info)`` is B."""

    def __len__(self) -> int: ...
    def __getitem__(self, i: int, /) -> StepInfo: ...
    @property
    def status(self) -> List[str]:
        """Per row: ``optimal``, ``relaxed``, ``fallback`` or ``unfiltered``."""
    @property
    def reason(self) -> List[str]: ...
    @property
    def u(self) -> _FloatArray:
        """(B, m) filtered inputs."""
    @property
    def u_nom(self) -> _FloatArray: ...
    @property
    def risk(self) -> _FloatArray:
        """(B, J) R(x) per row and obstacle."""
    @property
    def h(self) -> _FloatArray: ...
    @property
    def row_value(self) -> _FloatArray: ...
    @property
    def var(self) -> _FloatArray: ...
    @property
    def condition(self) -> _FloatArray: ...
    @property
    def slack(self) -> _FloatArray: ...
    @property
    def active(self) -> npt.NDArray[np.bool_]:
        """(B, J) whether each QP row was active."""
    @property
    def du_dx(self) -> Optional[_FloatArray]:
        """(B, m, n) ∂u*/∂x per row (``jacobians=True``; else None)."""
    @property
    def du_dunom(self) -> Optional[_FloatArray]:
        """(B, m, m) ∂u*/∂u_nom per row."""
    @property
    def du_dtheta(self) -> Optional[_FloatArray]:
        """(B, m, p) ∂u*/∂θ per row."""
    @property
    def sensitivity_flags(self) -> Optional[List[Dict[str, Any]]]:
        """Per row, the flags of ``StepInfo.sensitivity_flags``."""
    @property
    def max_slack(self) -> _FloatArray: ...
    @property
    def delta(self) -> _FloatArray: ...
    @property
    def qp_iterations(self) -> npt.NDArray[np.int64]: ...
    @property
    def obstacles(self) -> List[str]: ...
    def to_dict(self) -> Dict[str, Any]: ...

@final
class SafetyFilter:
    """A safety filter: ``step(x, u_nom)`` → the input closest to ``u_nom`` that
    keeps every obstacle's risk condition (relaxed by slacks when infeasible)."""

    def __new__(
        cls,
        dynamics: Any,
        barriers: Sequence[Any],
        *,
        kind: str = "dr-cbf",
        measure: str = "wasserstein-ball",
        alpha: float = 0.95,
        epsilon: float = 0.01,
        n_samples: int = 100,
        noise: Optional[Noise] = None,
        gains: Optional[Sequence[Tuple[float, float]]] = None,
        support: Optional[Tuple[float, float]] = None,
        lam: float = 1.0,
        sampling: str = "per-step",
        slack_penalty: Optional[float] = None,
        seed: int = 1,
        delta: float = 0.05,
        derivatives: str = "auto",
    ) -> SafetyFilter:
        """A filter over your own dynamics and barriers.

        ``dynamics``: an object with ``state_dim``, ``input_dim``, ``input_bounds``
        (``(lo, hi)`` arrays) and methods ``f(x)`` (n,), ``g(x)`` (n, m),
        ``jac_f(x)`` (n, n) — ẋ = f(x) + g(x)u. Each barrier: an object with
        ``name``, ``noise_dim`` (1), ``noise_entry`` (``"additive"``: h(x, w) =
        h(x, 0) + w, or ``"general"``) and methods ``value(x, w)``,
        ``gradient(x, w)`` (n,), ``hessian(x, w)`` (n, n; needed at relative degree
        2) — safe while h ≤ 0 — or a dict of a built-in barrier
        (``{"kind": "circle", "name": ..., "centre": [x, y], "radius": r}``,
        ``{"kind": "half-plane", "name": ..., "normal": [nx, ny], "offset": b}``,
        ``{"kind": "state-bound", "name": ..., "index": i, "min": lo, "max": hi}``). The
        relative degree (1 or 2) is derived from ∇h·g and ∇(L_f h)·g.

        ``jac_f``, ``gradient`` and ``hessian`` may be left out (a barrier may then
        be a plain function ``h(x, w)``): ``derivatives`` (``"auto"``, ``"jax"``,
        ``"complex-step"``, ``"central"`` or ``"none"``) derives them — auto: JAX
        when your code imported jax and the callable traces (exact to rounding),
        else complex step (step 1e-20, first derivatives to rounding; ∇²h by central
        differences of that gradient, ~1e-10), else central differences (step
        ε^(1/3)·max(1, |x_k|), ~1e-10; ∇²h with ε^(1/4), ~1e-7). What you wrote
        wins; ``derivatives`` (the property) reports what is used. Optional speed-ups:
        a dynamics ``eval(x) -> (f, g, jac_f)``, a barrier ``vectorized = True``
        (its methods take W of shape (N, noise_dim)); see docs/python-callbacks.md.
        """
    @property
    def derivatives(self) -> Dict[str, Dict[str, str]]:
        """How each derivative of the Python callbacks is obtained, per callback:
        ``{"dynamics": {"jac_f": ...}, "<barrier>": {"gradient": ..., "hessian":
        ...}}``, each ``user``, ``jax``, ``complex-step``, ``central`` or
        ``central-of-gradient`` (empty for a scenario's filter)."""
    @staticmethod
    def from_scenario(
        scenario: Union[str, Any, Mapping[str, Any]],
        *,
        kind: Optional[str] = None,
        set: Optional[Union[Mapping[str, Any], Sequence[str]]] = None,
        seed: Optional[int] = None,
        objective: Optional[str] = None,
    ) -> SafetyFilter:
        """The filter of a scenario's robot model and obstacles (a built-in name,
        a TOML file or a dict), of ``kind`` (default: the scenario's), with the QP
        ``objective`` ``"min-norm"`` (closest to your ``u_nom``) or ``"clf"`` (the
        scenario's CLF-QP, which makes its own nominal; ``step`` then refuses a
        ``u_nom``). Default: the scenario's (``clf`` for dubins)."""
    def step(
        self,
        x: _ArrayLike,
        u_nom: Optional[_ArrayLike] = None,
        samples: Optional[Any] = None,
        *,
        t: float = 0.0,
        weights: bool = False,
        jacobians: bool = False,
        theta: bool = True,
    ) -> Tuple[_FloatArray, StepInfo]:
        """One step at state ``x`` (time ``t`` [s]); ``samples``: your noise
        samples (one set per obstacle, N·noise_dim values) instead of the filter's
        own draws; ``jacobians=True``: ∂u*/∂x, ∂u*/∂u_nom, ∂u*/∂θ on ``info``."""
    def filter(
        self, x: _ArrayLike, u_nom: Optional[_ArrayLike] = None, samples: Optional[Any] = None, *, t: float = 0.0
    ) -> _FloatArray:
        """One step returning only ``u`` (the lean call of a control loop);
        ``last_info`` holds the step's diagnostics."""
    def step_batch(
        self,
        x: _ArrayLike,
        u_nom: Optional[_ArrayLike] = None,
        samples: Optional[Any] = None,
        *,
        t: Optional[Union[float, _ArrayLike]] = None,
        threads: Optional[int] = None,
        jacobians: bool = False,
        theta: bool = True,
    ) -> Tuple[_FloatArray, BatchInfo]:
        """B steps at once: ``x`` (B, n), ``u_nom`` (B, m) (None for the CLF
        objective), ``samples`` (B, J, N·noise_dim) or a list of B per-row
        arguments as ``step`` takes them (None: the filter's own draws), ``t`` a
        scalar or (B,) (None: 0) → ``(U (B, m), BatchInfo)``. Equal bit for bit to
        ``[f.step(x[i], u_nom[i], samples[i], t=t[i]) for i in range(B)]``, the
        filter's state afterwards included; a scenario filter solves the rows in
        parallel on ``threads`` worker copies (default: the cores), a filter over
        Python callbacks sequentially (they need the GIL)."""
    @property
    def parameter_names(self) -> List[str]:
        """The parameters θ of ``du_dtheta``, in order (docs/derivatives.md)."""
    @property
    def parameters(self) -> _FloatArray:
        """The current θ, (p,)."""
    def set_parameters(self, theta: _ArrayLike) -> None:
        """Sets all of θ; a bad value is a ValueError and changes nothing."""
    @property
    def counts(self) -> Tuple[int, int]:
        """(steps that needed the relaxed QP, steps that fell back) so far."""
    @property
    def last_info(self) -> StepInfo:
        """The diagnostics of the last ``step``, ``filter`` or ``step_batch`` row."""
    def time_steps(self, x: _ArrayLike, u_nom: Optional[_ArrayLike] = None, n: int = 1000) -> npt.NDArray[np.int64]:
        """``n`` steps timed inside Rust [ns each]."""
    def risk_at(self, x: _ArrayLike, obstacle: int = 0) -> Tuple[float, _FloatArray, _FloatArray]:
        """(R, ∇R, ∇²R) of ``obstacle`` at ``x`` on the current samples."""
    def reset(self, seed: int) -> None: ...
    def samples(self, obstacle: int = 0) -> _FloatArray: ...
    @property
    def relative_degree(self) -> int: ...
    @property
    def state_dim(self) -> int: ...
    @property
    def input_dim(self) -> int: ...
    @property
    def kind(self) -> str: ...
    @property
    def n_samples(self) -> int: ...
    @property
    def objective(self) -> str: ...
    @property
    def obstacles(self) -> List[str]: ...
    @property
    def input_bounds(self) -> Tuple[_FloatArray, _FloatArray]: ...

def _restore_filter(state: Dict[str, Any]) -> SafetyFilter:
    """The filter of a pickled state (``SafetyFilter.__reduce__``)."""

def measures() -> List[str]: ...
def filter_kinds() -> List[str]: ...
def scenario_names() -> List[str]: ...
def scenario_toml(name: str) -> str: ...
def risk(
    samples: _FloatArray,
    measure: str,
    alpha: float,
    epsilon: float,
    support: Optional[Tuple[float, float]],
    lam: float,
    h: float,
    path: str,
    weights: Optional[_FloatArray],
    delta: float,
) -> Tuple[Any, Any, Any, Any, Any]: ...
def w1_to_samples(law: Noise, samples: _FloatArray, support: Optional[Tuple[float, float]] = None) -> float: ...
def dkw_radius(n: int, confidence: float, support: Tuple[float, float]) -> float: ...
def calibrate(
    law: Noise, n: int, confidence: float, support: Optional[Tuple[float, float]], reps: int, seed: int
) -> Dict[str, Any]: ...
def calibrate_samples(
    samples: _FloatArray,
    n: List[int],
    confidence: List[float],
    support: Optional[Tuple[float, float]],
    reps: int,
    seed: int,
) -> Dict[str, Any]: ...
def read_recording(path: str) -> Dict[str, Any]: ...
def run(
    scenario: Any,
    compare: List[str],
    seed: Optional[int],
    save: Optional[str],
    set: Any,
    steps: bool,
) -> Tuple[str, List[Tuple[str, Dict[str, np.ndarray]]]]:
    """The summary JSON and, per controller, its per-step arrays: ``time`` (T,),
    ``state`` (T, n), ``guarded_point`` (T, 3) (the world position of the point
    the barriers act on), ``u``, ``u_nom`` (T, m), ``status`` (T,), and per
    obstacle (T, J) ``risk``, ``h``, ``p_true``, ``clearance``, ``slack``,
    ``w1_to_samples``, ``premise``, ``theorem_violated``."""
    ...
def batch(
    spec: Any, jobs: Optional[int], shard: Optional[Tuple[int, int]], out: Optional[str], report: bool
) -> Tuple[str, str, Optional[str]]: ...
def results_columns(path: str) -> str: ...
