"""drcbf: distributionally robust safety filters, judged in MuJoCo physics.

A safety filter maps a state ``x`` and a nominal input ``u_nom`` to the input
closest to ``u_nom`` that keeps, for every obstacle, a risk of its constraint
``h(x, w) ≤ 0`` (safe while ``h ≤ 0``) non-positive: the empirical or worst-case
CVaR over a type-1 Wasserstein ball of radius ε around the noise samples (the
DR-CBF), the vanilla CBF on ``h(x, 0)``, the CVaR of the barrier condition, and
high-order forms. The engine is Rust (Clarabel for the convex programs, exact
gradients); this package calls it with numpy arrays in and out.

Main entry points:

- :func:`risk` — a risk measure of your own samples, with its weights π (∂R/∂c_m)
  and ∂R/∂ε, for one set or a batch of sets.
- :class:`Noise`, :func:`w1_to_samples`, :func:`dkw_radius`, :func:`calibrate`,
  :func:`calibrate_samples` — noise laws and the radius ε (also from your own data).
- :class:`SafetyFilter` — a filter from a scenario or from your own dynamics and
  barriers (Python objects); ``step(x, u_nom)`` → ``(u, info)``.
- :func:`run` — a scenario's episodes in MuJoCo: summaries (the fields of
  ``drcbf run --summary``) and per-step arrays.
- :func:`batch`, :func:`read_results` — Monte-Carlo batches and their records.
- :mod:`drcbf.gym` — a Gymnasium wrapper that filters each action.
- :mod:`drcbf.jax`, :mod:`drcbf.torch` — the filter and the risk as differentiable
  JAX / PyTorch functions (optional: they need ``jax`` / ``torch``).
- :mod:`drcbf.barriers` — the built-in barriers as classes (``HalfPlane``,
  ``StateBound``, ``Geometry``, …): the dicts ``barriers`` and scenarios take.

Errors are Python exceptions with the command line's one-line message:
``ValueError`` for bad values, scenarios and batch files, ``OSError`` (and its
subclasses) for files, ``RuntimeError`` when a solver or simulation gives up.
"""

from __future__ import annotations

import json
import os
import warnings
from typing import Any, Dict, Iterable, List, Mapping, NamedTuple, Optional, Sequence, Tuple, Union

import numpy as np

from . import _drcbf, barriers
from ._drcbf import BatchInfo, Noise, SafetyFilter, StepInfo, __version__


def _restore_filter(state):
    """Unpickles a :class:`SafetyFilter` (the callable its ``__reduce__`` names)."""
    return _drcbf._restore_filter(state)


def _restore_noise(text):
    """Unpickles a :class:`Noise` (the callable its ``__reduce__`` names)."""
    return Noise._from_toml(text)


__all__ = [
    "MEASURES",
    "FILTERS",
    "SCENARIOS",
    "RiskResult",
    "Noise",
    "SafetyFilter",
    "StepInfo",
    "BatchInfo",
    "Episode",
    "RunResult",
    "BatchResult",
    "risk",
    "w1_to_samples",
    "dkw_radius",
    "calibrate",
    "calibrate_samples",
    "read_recording",
    "scenario",
    "run",
    "batch",
    "read_results",
    "__version__",
]

#: Names of the risk measures (``measure=``).
MEASURES: Tuple[str, ...] = tuple(_drcbf.measures())
#: Names of the filter kinds (``kind=``, ``compare=``).
FILTERS: Tuple[str, ...] = tuple(_drcbf.filter_kinds())
#: Names of the built-in scenarios.
SCENARIOS: Tuple[str, ...] = tuple(_drcbf.scenario_names())

ScenarioLike = Union[str, "os.PathLike[str]", Mapping[str, Any]]
Overrides = Optional[Union[Mapping[str, Any], Sequence[str]]]


class RiskResult(NamedTuple):
    """A risk value with its sensitivities.

    For one sample set (1-D ``samples``) the fields are scalars and a 1-D
    ``weights``; for a batch (2-D ``samples``, one set per row) they are arrays
    with one entry (row) per set.
    """

    #: R = ρ(c_1..c_N), c_m = h + w_m.
    value: Any
    #: π_m = ∂R/∂c_m, in the order of the samples (non-negative, summing to 1
    #: for the CVaR forms).
    weights: np.ndarray
    #: ∂R/∂ε (0 where no radius enters).
    d_epsilon: Any
    #: The VaR η at the optimum where the measure has one (NaN otherwise).
    var: Any
    #: π (or η) is not unique: a tie at the VaR; π is one valid subgradient.
    nonunique: Any


def risk(
    samples: Any,
    measure: str = "cvar",
    alpha: float = 0.95,
    epsilon: float = 0.0,
    support: Optional[Tuple[float, float]] = None,
    lam: float = 1.0,
    *,
    h: float = 0.0,
    weights: Any = None,
    path: str = "closed-form",
    delta: float = 0.05,
) -> RiskResult:
    """The risk measure of ``h + samples`` with its weights and ∂R/∂ε.

    Args:
        samples: noise samples ``w_m``: a 1-D array (one set of N) or a 2-D array
            (a batch, one set per row, evaluated with the GIL released).
        measure: one of :data:`MEASURES`: ``mean``, ``worst`` (the sample
            maximum), ``cvar`` (the empirical upper CVaR at level ``alpha``),
            ``wasserstein-ball`` (the worst-case CVaR over the type-1 Wasserstein
            ball of radius ``epsilon``), ``wasserstein-penalty`` and
            ``paper-case2`` (which need ``support``), and the field's baselines
            ``gaussian`` (mean + Φ⁻¹(α)·std), ``moment`` (Cantelli: mean +
            sqrt(α/(1−α))·std), ``conformal`` (the ⌈(N+1)α⌉-th smallest sample)
            and ``sample-var`` (the order statistic that bounds the α-quantile
            with probability ≥ 1 − ``delta``), closed forms only.
        alpha: the CVaR level in (0, 1) (``0.95``: the mean of the worst 5 %).
        epsilon: the Wasserstein radius ε ≥ 0, in the units of the samples.
        support: ``(lo, hi)`` bounds of the noise, or None.
        lam: the penalty weight λ of ``wasserstein-penalty`` and ``paper-case2``.
        h: the noise-free constraint value added to every sample.
        weights: probability weights of the samples (default uniform).
        path: ``closed-form`` (exact closed forms where they exist) or
            ``program`` (the convex program on Clarabel).
        delta: δ ∈ (0, 1) of ``sample-var``.

    Returns:
        :class:`RiskResult` ``(value, weights, d_epsilon, var, nonunique)``.

    Example:
        >>> r = drcbf.risk([0.1, 0.2, 0.3], measure="cvar", alpha=0.5)
        >>> round(r.value, 4), r.weights.round(4).tolist()   # (0.3 + ½·0.2) / 1.5
        (0.2667, [0.0, 0.3333, 0.6667])
    """
    arr = _float_array(samples, "samples", (1, 2))
    w = None if weights is None else _float_array(weights, "weights", (1,))
    return RiskResult(*_drcbf.risk(arr, measure, _real(alpha, "alpha"), _real(epsilon, "epsilon"), _pair(support, "support"), _real(lam, "lam"), _real(h, "h"), path, w, _real(delta, "delta")))


def w1_to_samples(law: Noise, samples: Any, support: Optional[Tuple[float, float]] = None) -> float:
    """The exact type-1 Wasserstein distance between ``law`` and the empirical
    law of ``samples`` (with ``support``: the law clamped onto it).

    This is the premise of the distributionally robust guarantee: the filter's
    promise holds for the world's law when ``w1_to_samples(world, samples) ≤ ε``.
    """
    return _drcbf.w1_to_samples(law, _float_array(samples, "samples", (1,)), _pair(support, "support"))


def dkw_radius(n: int, confidence: float = 0.95, support: Tuple[float, float] = (-1.0, 1.0)) -> float:
    """The radius ε = D·sqrt(ln(2/β)/(2N)), D = hi − lo, β = 1 − confidence.

    For N samples of any law on ``support``, ``W1(P, P̂_N) ≤ ε`` with probability
    at least ``confidence`` (Dvoretzky–Kiefer–Wolfowitz with ``W1 ≤ D·sup|F̂ − F|``).
    """
    pair = _pair(support, "support")
    if pair is None:
        raise ValueError("support: give (lo, hi)")
    return _drcbf.dkw_radius(_count(n, "n"), _real(confidence, "confidence"), pair)


def calibrate(
    law: Noise,
    n: int,
    confidence: float = 0.95,
    support: Optional[Tuple[float, float]] = None,
    reps: int = 1000,
    seed: int = 1,
) -> Dict[str, Any]:
    """ε for ``n`` samples of ``law``: the measured ``confidence``-quantile of
    W1(law, P̂_n) over ``reps`` seeded sample sets (``measured``), its median, and
    the DKW radius for ``support`` (``dkw``, None without a support).
    """
    return _drcbf.calibrate(
        law, _count(n, "n"), _real(confidence, "confidence"), _pair(support, "support"), _count(reps, "reps"), _count(seed, "seed")
    )


def calibrate_samples(
    samples: Any,
    n: Union[int, Sequence[int]] = (10, 100, 1000),
    confidence: Union[float, Sequence[float]] = (0.9, 0.95, 0.99),
    support: Optional[Tuple[float, float]] = None,
    reps: int = 2000,
    seed: int = 1,
) -> Dict[str, Any]:
    """ε from your own noise samples, for the filter's ``n`` samples per step.

    Returns a dict: ``m`` (how many values), ``support`` and ``support_estimated``
    (``support`` declared, or the data's range), ``rows``: per ``n`` and
    ``confidence``, ``dkw`` (with probability ≥ confidence, W1(P, P̂_n) ≤ ε for every
    law on the support: a finite-sample bound) and ``bootstrap`` (the confidence
    quantile of W1 between the data and n values resampled from it: an estimate,
    low when the data are few or miss the tails), with ``bootstrap_median``.
    Raises ValueError for fewer than 2 samples, a non-finite one, one outside the
    declared support, or equal samples without a support.
    """
    ns = [_count(n, "n")] if isinstance(n, (int, np.integer)) else [_count(v, "n") for v in n]
    cs = (
        [_real(confidence, "confidence")]
        if isinstance(confidence, (float, int, np.floating, np.integer))
        else [_real(v, "confidence") for v in confidence]
    )
    return _drcbf.calibrate_samples(samples, ns, cs, _pair(support, "support"), _count(reps, "reps"), _count(seed, "seed"))


def read_recording(path: Union[str, "os.PathLike[str]"]) -> Dict[str, Any]:
    """A ``.rrd`` recording (``run(save=...)``, ``drcbf run --save``) read back.

    Returns a dict: ``series`` maps each plot entity (``plots/dr-cbf/h/obstacle_0``,
    ``plots/cbf/u/0``, ``plots/dr-cbf/premise/w1/obstacle_0``, …) to ``(t, v)``, two
    float arrays of simulated time [s] and value; ``events`` maps each event log
    (``events/dr-cbf``) to its texts; ``legend`` is the legend document (markdown);
    ``views`` the names of the blueprint's views. Raises RuntimeError for a file
    that is not a Rerun recording.
    """
    return _drcbf.read_recording(os.fspath(path))


def scenario(name: str) -> Dict[str, Any]:
    """The built-in scenario ``name`` (one of :data:`SCENARIOS`) as a dict, to
    edit and pass to :func:`run` or :meth:`SafetyFilter.from_scenario`."""
    text = _drcbf.scenario_toml(name)
    try:
        import tomllib  # Python ≥ 3.11
    except ImportError:  # pragma: no cover - Python 3.9/3.10
        raise RuntimeError("drcbf.scenario needs Python ≥ 3.11 (tomllib); pass the name instead") from None
    return tomllib.loads(text)


class Episode(NamedTuple):
    """One controller's episode of :func:`run`."""

    #: The controller's label (its filter kind).
    controller: str
    #: Its summary: the fields of ``drcbf run --summary``'s ``controllers`` entry.
    summary: Dict[str, Any]
    #: Per-step arrays: ``time`` (T,) [s]; ``state`` (T, n); ``guarded_point``
    #: (T, 3) [m], the world position ``[x, y, z]`` of the point the barriers act
    #: on (an MJCF robot's site; a built-in robot's planar position on its plane
    #: of motion: ``z = 0`` on the ground, ``y = 0`` for the quadcopter); ``u``,
    #: ``u_nom`` (T, m); ``status`` (T,) (0 optimal, 1 relaxed, 2 fallback, −1 none);
    #: per obstacle (T, J): ``risk`` (R on the step's samples), ``h`` (h(x, 0)),
    #: ``p_true`` (the world's violation probability), ``clearance`` [m],
    #: ``slack``, ``w1_to_samples``, ``premise`` and ``theorem_violated`` (bool).
    steps: Dict[str, np.ndarray]


class RunResult:
    """What :func:`run` returns: the summary document and the episodes.

    ``result.summary`` is the JSON document ``drcbf run --summary`` writes (as a
    dict); ``result["dr-cbf"]`` (or ``result.episodes[i]``) an :class:`Episode`.
    """

    def __init__(self, summary: Dict[str, Any], episodes: List[Episode]):
        self.summary = summary
        self.episodes = episodes

    @property
    def complete(self) -> bool:
        """Whether every episode ran to its end."""
        return bool(self.summary.get("complete"))

    def __getitem__(self, controller: Union[str, int]) -> Episode:
        if isinstance(controller, int):
            return self.episodes[controller]
        for e in self.episodes:
            if e.controller == controller:
                return e
        raise KeyError(f"no episode of controller {controller!r} (ran: {[e.controller for e in self.episodes]})")

    def __iter__(self):
        return iter(self.episodes)

    def __len__(self) -> int:
        return len(self.episodes)

    def __repr__(self) -> str:
        return f"RunResult(scenario={self.summary.get('scenario')!r}, seed={self.summary.get('seed')}, controllers={[e.controller for e in self.episodes]}, complete={self.complete})"


def run(
    scenario: ScenarioLike,
    compare: Optional[Sequence[str]] = None,
    seed: Optional[int] = None,
    save: Optional[Union[str, "os.PathLike[str]"]] = None,
    set: Overrides = None,
    steps: bool = True,
) -> RunResult:
    """Runs a scenario's episodes in MuJoCo, one per controller.

    Args:
        scenario: a built-in name (:data:`SCENARIOS`), a TOML file, or a dict.
        compare: filter kinds to run side by side (default: the scenario's own).
        seed: the scenario's seed (default: its ``seed``, 1 for the built-ins).
        save: write the Rerun recording to this ``.rrd`` file.
        set: overrides, ``{"filter.alpha": 0.9}`` or ``["filter.alpha=0.9"]``.
        steps: collect the per-step arrays (False: summaries only).

    Returns:
        :class:`RunResult`. An episode that failed leaves the result incomplete
        (``complete`` False, ``summary["error"]`` says why) with the episodes that
        finished; a run that cannot start raises.
    """
    summary, traces = _drcbf.run(
        _scenario_arg(scenario), list(compare or []), seed, _path(save), _overrides(set), bool(steps)
    )
    doc = json.loads(summary)
    by_label = dict(traces)
    episodes = [
        Episode(c["controller"], c, by_label.get(c["controller"], {}) if steps else {}) for c in doc["controllers"]
    ]
    blind = next((c["collisions_by_distance"] for c in doc["controllers"] if c.get("collisions_by_distance")), None)
    if blind:
        # As `drcbf run` warns: a 0 in collision_steps then comes from distances.
        warnings.warn(
            f"{doc.get('scenario', scenario)}: MuJoCo's contacts cannot see the robot touch an obstacle "
            f"({blind}); collisions are counted where mj_geomDistance finds a robot geom inside one",
            RuntimeWarning,
            stacklevel=2,
        )
    return RunResult(doc, episodes)


class BatchResult(NamedTuple):
    """What :func:`batch` did."""

    #: Episodes run now, failed, skipped (already in the file), stale (re-run),
    #: foreign records, and whether Ctrl-C stopped it.
    outcome: Dict[str, Any]
    #: The results file (JSON lines, one record per episode).
    results: str
    #: The report folder (None for a shard or ``report=False``).
    report: Optional[str]


def batch(
    spec: ScenarioLike,
    jobs: Optional[int] = None,
    shard: Optional[Tuple[int, int]] = None,
    out: Optional[Union[str, "os.PathLike[str]"]] = None,
    report: bool = True,
) -> BatchResult:
    """Runs (or resumes) a Monte-Carlo batch, as ``drcbf batch``.

    Args:
        spec: a batch TOML file or a dict of the same tables.
        jobs: worker threads (default: all cores); results do not depend on it.
        shard: ``(k, n)``: run the k-th of n shards.
        out: the results file (default ``results/<name>/episodes.jsonl``).
        report: write the report beside the results (not for a shard).

    Ctrl-C stops the batch between episodes: the records written so far are
    kept, and running the same batch again resumes from them.
    """
    if shard is not None:
        shard = (int(shard[0]), int(shard[1]))
    summary, results, report_dir = _drcbf.batch(_scenario_arg(spec), jobs, shard, _path(out), bool(report))
    return BatchResult(json.loads(summary), os.fspath(results), None if report_dir is None else os.fspath(report_dir))


def read_results(path: Union[str, "os.PathLike[str]"], *, dataframe: Optional[bool] = None):
    """The records of a results file as columns.

    Nested fields are flattened with dots (``job.filter``,
    ``metrics.min_clearance_m``, ``timing.filter_p50_us``); integers become int64
    (or uint64) arrays, other numbers float arrays (a missing value is NaN),
    booleans bool arrays, the rest object arrays.
    Returns a dict of numpy arrays, or a ``pandas.DataFrame`` when pandas is
    installed (``dataframe=False`` forces the dict; ``True`` requires pandas).
    """
    cols = json.loads(_drcbf.results_columns(os.fspath(path)))
    arrays = {k: _column(v) for k, v in cols.items()}
    if dataframe is False:
        return arrays
    try:
        import pandas as pd
    except ImportError:
        if dataframe:
            raise
        return arrays
    return pd.DataFrame(arrays)


# --- argument helpers -------------------------------------------------------


def _float_array(x: Any, name: str, ndims: Iterable[int]) -> np.ndarray:
    """``x`` as a float64 array of one of ``ndims`` dimensions (copied when it is
    not float64 already); refuses complex, strings and objects."""
    a = np.asarray(x)
    if a.dtype.kind not in "fiub":
        raise TypeError(f"{name} must be an array of real numbers, got dtype {a.dtype}")
    ndims = tuple(ndims)
    if a.ndim not in ndims:
        want = " or ".join(f"{d}-D" for d in ndims)
        raise ValueError(f"{name} must be {want}, got shape {a.shape}")
    return np.asarray(a, dtype=np.float64)


def _real(x: Any, name: str) -> float:
    """``x`` as a float: a Python or numpy real number (``'0.5'``, complex and
    booleans are refused: ``float('0.5')`` had taken a string)."""
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a real number, got {type(x).__name__} {x!r}")
    return float(x)


def _count(x: Any, name: str) -> int:
    """``x`` as an int: a Python or numpy integer (no strings, floats or booleans)."""
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, np.integer)):
        raise TypeError(f"{name} must be an integer, got {type(x).__name__} {x!r}")
    return int(x)


def _pair(p: Any, name: str) -> Optional[Tuple[float, float]]:
    if p is None:
        return None
    try:
        lo, hi = p
        return _real(lo, name), _real(hi, name)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be (lo, hi), got {p!r}") from None


def _path(p: Any) -> Optional[str]:
    return None if p is None else os.fspath(p)


def _scenario_arg(s: Any) -> Any:
    if isinstance(s, Mapping):
        return dict(s)
    if isinstance(s, (str, os.PathLike)):
        return s
    raise TypeError(f"expected a scenario name, a path or a dict, got {type(s).__name__}")


def _overrides(set_: Overrides) -> Any:
    if set_ is None:
        return None
    if isinstance(set_, Mapping):
        return dict(set_)
    if isinstance(set_, str):
        return [set_]
    return [str(s) for s in set_]


def _column(values: List[Any]) -> np.ndarray:
    present = [v for v in values if v is not None]
    if not present:
        # No record has the field (e.g. a path metric of a goal scenario): no value.
        return np.full(len(values), np.nan)
    if all(isinstance(v, bool) for v in present) and len(present) == len(values):
        return np.array(values, dtype=bool)
    if all(isinstance(v, int) and not isinstance(v, bool) for v in present) and len(present) == len(values):
        # Integers exactly (seeds, counts, 64-bit fingerprints), not through float64.
        for dtype in (np.int64, np.uint64):
            try:
                return np.array(values, dtype=dtype)
            except OverflowError:
                continue
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
        return np.array([np.nan if v is None else v for v in values], dtype=np.float64)
    out = np.empty(len(values), dtype=object)
    out[:] = values
    return out
