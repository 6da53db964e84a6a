"""Region functions f_i(dEtaS) of eqs. (4)-(7).

Every region is a set {dEtaS : f_i(dEtaS) <= 0 for all its i} in the scaled
error dEtaS = S(t) (eta - eta_o(t)) (eq. 5), so all regions share the common
reference point eta_o (the condition under which eq. 22 holds).  Each region
contributes one or more scalar functions with continuous first derivatives,
and each function has its own gain k_pi (eq. 8).  The desired region is the
intersection of all of them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import casadi as ca
import numpy as np

__all__ = [
    "COORDINATES",
    "coordinate_index",
    "Region",
    "Box",
    "Sphere",
    "Ellipsoid",
    "Cylinder",
    "DepthBand",
    "HalfSpace",
    "Intersection",
]

#: Names of the six components of eta (and of dEtaS).
COORDINATES = ("x", "y", "z", "phi", "theta", "psi")


def coordinate_index(name: str) -> int:
    """Index of a coordinate name in eta."""
    try:
        return COORDINATES.index(name)
    except ValueError:
        raise ValueError(f"unknown coordinate {name!r} (use one of {', '.join(COORDINATES)})") from None


def _number(value):
    """float(value), except that a runtime parameter (casadi SX) stays symbolic."""
    return value if isinstance(value, ca.SX) else float(value)


def _as_list(value, n, what):
    if isinstance(value, ca.SX) or (isinstance(value, (list, tuple)) and any(isinstance(v, ca.SX) for v in value)):
        values = [value] if isinstance(value, ca.SX) else list(value)   # runtime parameters: stay symbolic
        values = values * n if len(values) == 1 else values
        if len(values) != n:
            raise ValueError(f"{what} needs {n} entries")
        return [_number(v) for v in values]
    values = list(np.broadcast_to(np.asarray(value, dtype=float), (n,)))
    if len(values) != n:
        raise ValueError(f"{what} needs {n} entries")
    return [float(v) for v in values]


def _coordinates_and_center(coordinates, center):
    """Indices of the named coordinates in eta, and the centre (default 0) with one entry each."""
    index = [coordinate_index(c) for c in coordinates]
    return index, _as_list(0.0 if center is None else center, len(index), "center")


def _squared_distance(d, index, center):
    """sum_j (d_j - c_j)^2 over the coordinates ``index``."""
    return ca.sum1(ca.vertcat(*[(d[j] - c) ** 2 for j, c in zip(index, center)]))


class Region:
    """Base class: a region is a list of scalar functions of dEtaS with gains.

    ``potential_limit`` (optional, per region) selects the bounded-gradient
    potential: P_i = k_pi/2 max(0, f_i)^2 up to f_i = limit and linear beyond
    (C^1), so dXi uses min(max(0, f_i), limit) instead of max(0, f_i).
    """

    kp: list[float]
    potential_limit: float | None = None

    def functions(self, d: ca.SX) -> list[ca.SX]:  # pragma: no cover - interface
        """The f_i(dEtaS) of this region, each <= 0 inside."""
        raise NotImplementedError

    def gains(self) -> list[float]:
        """k_pi of each function, in the order of :meth:`functions`."""
        return list(self.kp)

    def limits(self) -> list[float]:
        """The potential limit of each function (inf: the paper's quadratic potential)."""
        limit = float("inf") if self.potential_limit is None else _number(self.potential_limit)
        return [limit] * self.size

    @property
    def size(self) -> int:
        return len(self.gains())


@dataclass
class Box(Region):
    """(d_j - c_j)^2 - b_j^2 <= 0 for each chosen coordinate j (eqs. 6-7).

    One function per coordinate, as in the paper's simulation 1.
    """

    coordinates: Sequence[str]
    half_widths: Sequence[float]
    kp: Sequence[float]
    center: Sequence[float] | None = None

    def __post_init__(self):
        n = len(self.coordinates)
        self.index, self.center = _coordinates_and_center(self.coordinates, self.center)
        self.half_widths = _as_list(self.half_widths, n, "half_widths")
        self.kp = _as_list(self.kp, n, "kp")

    def functions(self, d):
        return [(d[j] - c) ** 2 - b**2 for j, b, c in zip(self.index, self.half_widths, self.center)]


@dataclass
class Ellipsoid(Region):
    """sum_j ((d_j - c_j) / a_j)^2 - 1 <= 0 over the chosen coordinates."""

    semi_axes: Sequence[float]
    kp: float
    coordinates: Sequence[str] = ("x", "y", "z")
    center: Sequence[float] | None = None

    def __post_init__(self):
        self.index, self.center = _coordinates_and_center(self.coordinates, self.center)
        self.semi_axes = _as_list(self.semi_axes, len(self.index), "semi_axes")
        self.kp = [_number(self.kp)]

    def functions(self, d):
        terms = [((d[j] - c) / a) ** 2 for j, a, c in zip(self.index, self.semi_axes, self.center)]
        return [ca.sum1(ca.vertcat(*terms)) - 1]


@dataclass
class Sphere(Region):
    """sum_j (d_j - c_j)^2 - R^2 <= 0 (the paper's simulation 2, eq. before Fig. 9)."""

    radius: float
    kp: float
    coordinates: Sequence[str] = ("x", "y", "z")
    center: Sequence[float] | None = None

    def __post_init__(self):
        self.index, self.center = _coordinates_and_center(self.coordinates, self.center)
        self.kp = [_number(self.kp)]

    def functions(self, d):
        return [_squared_distance(d, self.index, self.center) - _number(self.radius) ** 2]


@dataclass
class Cylinder(Region):
    """An infinite circular cylinder (a pipe) about a position axis through ``center``.

    f = sum over the two other position coordinates of (d_j - c_j)^2 - R^2.
    """

    axis: str
    radius: float
    kp: float
    center: Sequence[float] | None = None  # the two coordinates across the axis

    def __post_init__(self):
        if self.axis not in ("x", "y", "z"):
            raise ValueError(f"cylinder axis must be x, y or z, got {self.axis!r}")
        self.index = [j for j in range(3) if COORDINATES[j] != self.axis]
        self.center = _as_list(0.0 if self.center is None else self.center, 2, "center")
        self.kp = [_number(self.kp)]

    def functions(self, d):
        return [_squared_distance(d, self.index, self.center) - _number(self.radius) ** 2]


@dataclass
class DepthBand(Region):
    """z_min <= d_z <= z_max, as the single C^1 function (d_z - mid)^2 - half^2."""

    z_min: float
    z_max: float
    kp: float

    def __post_init__(self):
        self.kp = [_number(self.kp)]

    def functions(self, d):
        mid = 0.5 * (self.z_min + self.z_max)
        half = 0.5 * (self.z_max - self.z_min)
        return [(d[2] - mid) ** 2 - half**2]


@dataclass
class HalfSpace(Region):
    """n . d - offset <= 0, with ``normal`` given per coordinate."""

    normal: dict
    offset: float
    kp: float

    def __post_init__(self):
        self.weights = {coordinate_index(k): _number(v) for k, v in self.normal.items()}
        self.kp = [_number(self.kp)]

    def functions(self, d):
        return [sum(w * d[j] for j, w in self.weights.items()) - _number(self.offset)]


@dataclass
class Intersection(Region):
    """All of ``regions`` at once: the concatenation of their functions."""

    regions: Sequence[Region] = field(default_factory=list)

    def functions(self, d):
        return [f for r in self.regions for f in r.functions(d)]

    def gains(self):
        return [k for r in self.regions for k in r.gains()]

    def limits(self):
        if self.potential_limit is not None:
            return [_number(self.potential_limit)] * self.size
        return [x for r in self.regions for x in r.limits()]
