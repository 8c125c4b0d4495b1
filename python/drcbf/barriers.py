"""The built-in barriers as classes: each is the dict a scenario's ``[[obstacles]]``
entry or :class:`drcbf.SafetyFilter`'s ``barriers`` list takes (``{"kind": ...}``),
built with named arguments, numpy arrays turned into floats, and checked for the
obvious (lengths, finiteness) before Rust checks the rest.

Safe while ``h ≤ 0``; ``w`` is the noise sample; ``p`` the robot's position (the
state's ``x[0], x[1]`` for the built-in robots, an MJCF robot's guarded point in
world coordinates). One entry is one row of the filter's QP. The math of each is in
``docs/math.md`` (the safety constraint) and ``docs/mjcf.md`` (MJCF robots).

>>> import drcbf
>>> from drcbf.barriers import HalfPlane
>>> wall = HalfPlane("top", normal=[0.0, 1.0], offset=0.5)   # keep y ≤ 0.5
>>> wall["kind"]
'half-plane'

Each class is a ``dict`` (so it pickles, compares and serialises as one) with a
readable ``repr``.
"""

from __future__ import annotations

import math
from typing import Any, Dict, Optional, Sequence, Union

import numpy as np

__all__ = [
    "Circle",
    "NoisyRim",
    "UncertainCentre",
    "Sphere",
    "HalfPlane",
    "Box",
    "StateBound",
    "JointLimit",
    "Geometry",
]


def _vector(name: str, value: Any, lengths: Sequence[int]) -> list:
    a = np.asarray(value, dtype=float)
    if a.ndim != 1 or a.shape[0] not in lengths:
        want = " or ".join(str(n) for n in lengths)
        raise ValueError(f"{name} must have {want} entries, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} must be finite, got {a.tolist()}")
    return [float(v) for v in a]


def _number(name: str, value: Any) -> float:
    if isinstance(value, (str, bytes)) or not np.isscalar(value) and np.ndim(value) != 0:
        raise TypeError(f"{name} must be a number, got {type(value).__name__}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v}")
    return v


class _Barrier(dict):
    """A barrier entry: a dict with its ``kind`` first."""

    kind = ""

    def __init__(self, name: str, **fields: Any) -> None:
        if not isinstance(name, str) or not name:
            raise ValueError(f"name must be a non-empty string, got {name!r}")
        super().__init__(kind=self.kind, name=name)
        self.update({k: v for k, v in fields.items() if v is not None})

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.items() if k != "kind")
        return f"{type(self).__name__}({args})"

    @property
    def name(self) -> str:
        """The obstacle's name (diagnostics, recordings, summaries)."""
        return str(self["name"])


class Circle(_Barrier):
    """``h = ρ² − ‖p − c‖² + w``: outside a disc, additive noise (the paper's)."""

    kind = "circle"

    def __init__(self, name: str, centre: Any, radius: float) -> None:
        super().__init__(name, centre=_vector("centre", centre, [2]), radius=_number("radius", radius))


class NoisyRim(_Barrier):
    """``h = ρ² − ‖p − c‖² + σ(x) ξ``, ``σ = σ₀ + σ₁ exp(−(‖p − c‖ − ρ)²/(2b²))``: the
    noise is strongest on the rim."""

    kind = "noisy-rim"

    def __init__(
        self, name: str, centre: Any, radius: float, sigma0: float, sigma1: float, band: float
    ) -> None:
        super().__init__(
            name,
            centre=_vector("centre", centre, [2]),
            radius=_number("radius", radius),
            sigma0=_number("sigma0", sigma0),
            sigma1=_number("sigma1", sigma1),
            band=_number("band", band),
        )


class UncertainCentre(_Barrier):
    """``h = ρ² − ‖p − (c + w)‖²``, ``w ∈ ℝ²``: a disc whose centre is uncertain."""

    kind = "uncertain-centre"

    def __init__(self, name: str, centre: Any, radius: float) -> None:
        super().__init__(name, centre=_vector("centre", centre, [2]), radius=_number("radius", radius))


class Sphere(_Barrier):
    """``h = ρ² − ‖p − c‖² + w`` with ``p, c ∈ ℝ³`` (an MJCF robot's point)."""

    kind = "sphere"

    def __init__(self, name: str, centre: Any, radius: float) -> None:
        super().__init__(name, centre=_vector("centre", centre, [3]), radius=_number("radius", radius))


class HalfPlane(_Barrier):
    """A wall: unsafe where ``n̂·p > b``, ``h = n̂·p − b + w`` (metres). ``normal``
    points into the unsafe side (2 entries for a planar position, 3 for an MJCF
    robot's point in space; normalised by drcbf). A corridor is two of them."""

    kind = "half-plane"

    def __init__(self, name: str, normal: Any, offset: float) -> None:
        n = _vector("normal", normal, [2, 3])
        if not any(n):
            raise ValueError("normal must not be zero")
        super().__init__(name, normal=n, offset=_number("offset", offset))


class Box(_Barrier):
    """A rectangle in the plane: ``h = ρ² − d(p)² + w``, ``d`` the distance from ``p``
    to the rectangle of ``centre``, ``half_sizes`` (along its own axes) and ``yaw``
    (rad), ``ρ = radius`` the distance kept (built-in robots add their own radius;
    for your own robot give ``radius > 0``: with 0 the barrier has no gradient on the
    box)."""

    kind = "box"

    def __init__(self, name: str, centre: Any, half_sizes: Any, yaw: float = 0.0, radius: float = 0.0) -> None:
        super().__init__(
            name,
            centre=_vector("centre", centre, [2]),
            half_sizes=_vector("half_sizes", half_sizes, [2]),
            yaw=_number("yaw", yaw),
            radius=_number("radius", radius),
        )


class StateBound(_Barrier):
    """Bounds on the state coordinate ``x[index]``: ``h = x_i − max + w`` or
    ``min − x_i + w`` with one bound, one smooth row ``((x_i − m)² − r²)/(2r) + w``
    (``m``, ``r`` the interval's centre and half-width) with both. Not a geometric
    obstacle: the robot's radius is not added."""

    kind = "state-bound"

    def __init__(self, name: str, index: int, min: Optional[float] = None, max: Optional[float] = None) -> None:
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or index < 0:
            raise ValueError(f"index must be a state coordinate (an integer ≥ 0), got {index!r}")
        lo = None if min is None else _number("min", min)
        hi = None if max is None else _number("max", max)
        if lo is None and hi is None:
            raise ValueError("give min, max or both")
        if lo is not None and hi is not None and not lo < hi:
            raise ValueError(f"min ({lo}) must be below max ({hi})")
        super().__init__(name, index=int(index), min=lo, max=hi)


class JointLimit(_Barrier):
    """An MJCF robot's joint limit: a :class:`StateBound` on the hinge's or slide's
    ``qpos`` entry (its ``qvel`` entry with ``velocity=True``), the bounds from the
    joint's MJCF ``range`` unless ``min`` / ``max`` are given."""

    kind = "joint-limit"

    def __init__(
        self,
        name: str,
        joint: str,
        min: Optional[float] = None,
        max: Optional[float] = None,
        velocity: bool = False,
    ) -> None:
        if not isinstance(joint, str) or not joint:
            raise ValueError(f"joint must be a joint's name, got {joint!r}")
        super().__init__(
            name,
            joint=joint,
            min=None if min is None else _number("min", min),
            max=None if max is None else _number("max", max),
            velocity=bool(velocity) or None,
        )


class Geometry(_Barrier):
    """``h = margin − d(q) + w`` with ``d`` MuJoCo's signed distance between the
    robot's geoms (a list of names, or ``"all"``: the nearest of them) and an
    obstacle geom: one of the MJCF's own (``obstacle_geom``) or a ``shape`` drcbf
    places (``"sphere"``: centre, radius; ``"capsule"``: from, to, radius;
    ``"box"``: centre, half_sizes, yaw or quat). MJCF robots only."""

    kind = "geometry"

    def __init__(
        self,
        name: str,
        robot_geoms: Union[str, Sequence[str]],
        margin: float = 0.0,
        *,
        obstacle_geom: Optional[str] = None,
        shape: Optional[str] = None,
        centre: Any = None,
        radius: Optional[float] = None,
        from_: Any = None,
        to: Any = None,
        half_sizes: Any = None,
        yaw: Optional[float] = None,
        quat: Any = None,
    ) -> None:
        geoms: Union[str, list] = robot_geoms if isinstance(robot_geoms, str) else [str(g) for g in robot_geoms]
        fields: Dict[str, Any] = {
            "robot_geoms": geoms,
            "margin": _number("margin", margin),
            "obstacle_geom": obstacle_geom,
            "shape": shape,
            "centre": None if centre is None else _vector("centre", centre, [3]),
            "radius": None if radius is None else _number("radius", radius),
            "from": None if from_ is None else _vector("from_", from_, [3]),
            "to": None if to is None else _vector("to", to, [3]),
            "half_sizes": None if half_sizes is None else _vector("half_sizes", half_sizes, [3]),
            "yaw": None if yaw is None else _number("yaw", yaw),
            "quat": None if quat is None else _vector("quat", quat, [4]),
        }
        super().__init__(name, **fields)
