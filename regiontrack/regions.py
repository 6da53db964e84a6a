"""Region functions f_i(dEtaS) of eqs. (4)-(7).

Every region is a set {dEtaS : f_i(dEtaS) <= 0 for all its i} in the scaled
error dEtaS = S(t) (eta - eta_o(t)) (eq. 5), so all regions share the common
reference point eta_o (the condition under which eq. 22 holds).  Each region
contributes one or more scalar functions with continuous first derivatives,
and each function has its own gain k_pi (eq. 8).  The desired region is the
intersection of all of them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import ClassVar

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
    "REGION_CLASSES",
    "ShrinkError",
    "interior_point",
    "unit_of",
]

#: Names of the six components of eta (and of dEtaS).
COORDINATES = ("x", "y", "z", "phi", "theta", "psi")
#: Their units.
POSE_UNITS = ("m", "m", "m", "rad", "rad", "rad")


def coordinate_index(name: str) -> int:
    """Index of a coordinate name in eta."""
    try:
        return COORDINATES.index(name)
    except ValueError:
        raise ValueError(f"unknown coordinate {name!r} (use one of {', '.join(COORDINATES)})") from None


def unit_of(coordinate: str) -> str:
    """The unit of a coordinate of eta (m or rad)."""
    return POSE_UNITS[coordinate_index(coordinate)]


def _common_unit(coordinates) -> str:
    """The unit shared by all ``coordinates`` ('' when they mix m and rad)."""
    units = {unit_of(c) for c in coordinates}
    return units.pop() if len(units) == 1 else ""


class ShrinkError(ValueError):
    """A region the point tracker cannot shrink; ``where`` is the key path below the region's own."""

    def __init__(self, where: str, message: str):
        super().__init__(message)
        self.where = where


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

    #: the config's ``type`` of this region (``regions[i].type``)
    kind: ClassVar[str]
    #: a bound on the share of its bounding box (:meth:`bounds`) the region fills, kept when both
    #: grow by r: vol(K + B(r)) <= box_fill vol(box grown by r); 1 holds for every region, pi/6 for
    #: ellipsoids and spheres (used by the fleet's packing limit)
    box_fill: ClassVar[float] = 1.0
    kp: float | Sequence[float]   # one gain per function, or one for all (each type says which)
    potential_limit: float | None = None

    def functions(self, d: ca.SX) -> list[ca.SX]:  # pragma: no cover - interface
        """The f_i(dEtaS) of this region, each <= 0 inside."""
        raise NotImplementedError

    def labels(self, path: str) -> list[tuple[str, str, str]]:
        """(label, unit of f_i, unit of |df_i/d eta|) per function; ``path`` is the entry's key path."""
        return [(f"{path} ({self.kind})", *self._units())]

    def _units(self) -> tuple[str, str]:  # pragma: no cover - interface
        raise NotImplementedError

    def bounds(self) -> list[tuple[str, float, float]]:
        """(coordinate, lower, upper) of dEtaS the region confines on its own (+-inf: one-sided)."""
        return []

    def leaves(self) -> list[Region]:
        """The regions this one is made of (itself unless it is an intersection)."""
        return [self]

    def distance_form(self) -> list[tuple[list[int], list[float], float]] | None:
        """Per function, (indices I, centre c, r) such that f_i = |d_I - c|^2 - r^2 (a constant
        Hessian 2 I on I), or None when some function is not of that form."""
        return None

    def point(self, size: float, transition: float, limit: float | None = None) -> Region:
        """The point tracker's region: this one shrunk to its centre (see :mod:`regiontrack.baselines`).

        Its functions keep their shape at size ``size`` (eps); the potential turns linear at
        ``transition`` (delta) past the shrunk boundary and the gain is rescaled so that the
        far-field gradient is this region's.  ``limit``: an enclosing intersection's potential limit.
        """
        limit = self.potential_limit or limit
        if limit is None:
            raise ShrinkError(".potential_limit", "controller.type point needs a potential_limit on every "
                                                  "region: it fixes the far-field gradient 2 kp L d that "
                                                  "the point tracker keeps")
        eps, delta = float(size), float(transition)
        return self._shrunk(eps, delta, limit, (eps + delta) ** 2 - eps**2)

    def _shrunk(self, eps: float, delta: float, limit: float, box_limit: float) -> Region:
        """f' = |d - c|^2 - eps^2 with L' = box_limit and kp' = kp L / L' (overridden where it differs)."""
        raise ShrinkError("", f"controller.type point cannot shrink a {self.kind.replace('_', '-')} to a point "
                              "(it has no centre); use a box, sphere, ellipsoid, cylinder or depth band")

    def gains(self) -> list[float]:
        """k_pi of each function, in the order of :meth:`functions`."""
        kp = self.kp
        return [float(kp)] if isinstance(kp, (int, float)) else list(kp)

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

    kind = "box"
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

    def labels(self, path):
        return [(f"{path}.{c}", f"{unit_of(c)}^2", unit_of(c)) for c in self.coordinates]

    def bounds(self):
        return [(c, m - b, m + b) for c, b, m in zip(self.coordinates, self.half_widths, self.center)]

    def distance_form(self):
        return [([j], [c], b) for j, b, c in zip(self.index, self.half_widths, self.center)]

    def _shrunk(self, eps, delta, limit, box_limit):
        return _with_limit(Box(self.coordinates, [eps] * len(self.index), [k * limit / box_limit for k in self.kp],
                               self.center), box_limit)


@dataclass
class Ellipsoid(Region):
    """sum_j ((d_j - c_j) / a_j)^2 - 1 <= 0 over the chosen coordinates."""

    kind = "ellipsoid"
    box_fill = math.pi / 6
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

    def _units(self):
        u = _common_unit(self.coordinates)
        return "1", f"1/{u}" if u else ""

    def bounds(self):
        return [(c, m - a, m + a) for c, a, m in zip(self.coordinates, self.semi_axes, self.center)]

    def _shrunk(self, eps, delta, limit, box_limit):
        c = eps / max(self.semi_axes)     # the semi-axes scaled by c: the largest is eps
        ell_limit = ((eps + delta) / eps) ** 2 - 1
        return _with_limit(Ellipsoid([c * a for a in self.semi_axes], self.kp[0] * limit * c**2 / ell_limit,
                                     self.coordinates, self.center), ell_limit)


@dataclass
class Sphere(Region):
    """sum_j (d_j - c_j)^2 - R^2 <= 0 (the paper's simulation 2, eq. before Fig. 9)."""

    kind = "sphere"
    box_fill = math.pi / 6
    radius: float
    kp: float
    coordinates: Sequence[str] = ("x", "y", "z")
    center: Sequence[float] | None = None

    def __post_init__(self):
        self.index, self.center = _coordinates_and_center(self.coordinates, self.center)
        self.kp = [_number(self.kp)]

    def functions(self, d):
        return [_squared_distance(d, self.index, self.center) - _number(self.radius) ** 2]

    def _units(self):
        u = _common_unit(self.coordinates)
        return f"{u}^2" if u else "", u

    def bounds(self):
        return [(c, m - self.radius, m + self.radius) for c, m in zip(self.coordinates, self.center)]

    def distance_form(self):
        return [(list(self.index), list(self.center), self.radius)]

    def _shrunk(self, eps, delta, limit, box_limit):
        return _with_limit(Sphere(eps, self.kp[0] * limit / box_limit, self.coordinates, self.center), box_limit)


@dataclass
class Cylinder(Region):
    """An infinite circular cylinder (a pipe) about a position axis through ``center``.

    f = sum over the two other position coordinates of (d_j - c_j)^2 - R^2.
    """

    kind = "cylinder"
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

    def _units(self):
        return "m^2", "m"

    def bounds(self):
        return [(COORDINATES[j], m - self.radius, m + self.radius) for j, m in zip(self.index, self.center)]

    def distance_form(self):
        return [(list(self.index), list(self.center), self.radius)]

    def _shrunk(self, eps, delta, limit, box_limit):
        return _with_limit(Cylinder(self.axis, eps, self.kp[0] * limit / box_limit, self.center), box_limit)


@dataclass
class DepthBand(Region):
    """z_min <= d_z <= z_max, as the single C^1 function (d_z - mid)^2 - half^2."""

    kind = "depth_band"
    z_min: float
    z_max: float
    kp: float

    def __post_init__(self):
        self.kp = [_number(self.kp)]

    def functions(self, d):
        mid = 0.5 * (self.z_min + self.z_max)
        half = 0.5 * (self.z_max - self.z_min)
        return [(d[2] - mid) ** 2 - half**2]

    def _units(self):
        return "m^2", "m"

    def bounds(self):
        return [("z", self.z_min, self.z_max)]

    def distance_form(self):
        return [([2], [0.5 * (self.z_min + self.z_max)], 0.5 * (self.z_max - self.z_min))]

    def _shrunk(self, eps, delta, limit, box_limit):
        mid = 0.5 * (self.z_min + self.z_max)
        return _with_limit(DepthBand(mid - eps, mid + eps, self.kp[0] * limit / box_limit), box_limit)


@dataclass
class HalfSpace(Region):
    """n . d - offset <= 0, with ``normal`` given per coordinate."""

    kind = "half_space"
    normal: dict
    offset: float
    kp: float

    def __post_init__(self):
        self.weights = {coordinate_index(k): _number(v) for k, v in self.normal.items()}
        self.kp = [_number(self.kp)]

    def functions(self, d):
        return [sum(w * d[j] for j, w in self.weights.items()) - _number(self.offset)]

    def _units(self):
        return _common_unit(self.normal), "1"

    def bounds(self):
        nonzero = {c: n for c, n in self.normal.items() if n != 0}
        if len(nonzero) != 1:
            return []
        (c, n), = nonzero.items()          # n_j d_j <= offset: a one-sided bound
        return [(c, -np.inf, self.offset / n) if n > 0 else (c, self.offset / n, np.inf)]

    def point(self, size, transition, limit=None):
        return self._shrunk(size, transition, limit, limit)     # no centre: the base class says so


@dataclass
class Intersection(Region):
    """All of ``regions`` at once: the concatenation of their functions."""

    kind = "intersection"
    regions: Sequence[Region] = field(default_factory=list)

    def functions(self, d):
        return [f for r in self.regions for f in r.functions(d)]

    def gains(self):
        return [k for r in self.regions for k in r.gains()]

    def limits(self):
        if self.potential_limit is not None:
            return [_number(self.potential_limit)] * self.size
        return [x for r in self.regions for x in r.limits()]

    def labels(self, path):
        return [label for j, r in enumerate(self.regions) for label in r.labels(f"{path}.regions[{j}]")]

    def bounds(self):
        return [b for r in self.regions for b in r.bounds()]

    def leaves(self):
        return [leaf for r in self.regions for leaf in r.leaves()]

    def distance_form(self):
        forms = [r.distance_form() for r in self.regions]
        return None if any(f is None for f in forms) else [term for f in forms if f is not None for term in f]

    def point(self, size, transition, limit=None):
        """Each part shrunk (with this intersection's potential limit where it has none); they
        need a common centre, else the build finds no common interior."""
        limit = self.potential_limit or limit
        parts = []
        for j, r in enumerate(self.regions):
            try:
                parts.append(r.point(size, transition, limit))
            except ShrinkError as exc:
                raise ShrinkError(f".regions[{j}]{exc.where}", str(exc)) from None
        return Intersection(parts)


def interior_point(regions: Sequence[Region]) -> np.ndarray | None:
    """A dEtaS strictly inside every function of ``regions`` (all f_i < 0), or None: the
    minimum over d of max_i f_i(d), as min gamma s.t. f_i(d) <= gamma (SLSQP on the epigraph)."""
    from scipy.optimize import minimize

    d = ca.SX.sym("d", 6)
    f = ca.vertcat(*[fi for r in regions for fi in r.functions(d)])
    f_fn = ca.Function("f", [d], [f, ca.jacobian(f, d)])
    n = f.numel()

    def objective(z):
        return z[6], np.r_[np.zeros(6), 1.0]

    def constraint(z):  # gamma - f_i(d) >= 0
        return z[6] - np.array(f_fn(z[:6])[0]).ravel()

    def constraint_jac(z):
        J = np.array(f_fn(z[:6])[1])
        return np.hstack([-J, np.ones((n, 1))])

    z0 = np.r_[np.zeros(6), float(np.max(np.array(f_fn(np.zeros(6))[0]))) + 1.0]
    result = minimize(objective, z0, jac=True, method="SLSQP",
                      constraints=[{"type": "ineq", "fun": constraint, "jac": constraint_jac}],
                      bounds=[(-1e3, 1e3)] * 6 + [(None, None)], options={"maxiter": 200})
    values = np.array(f_fn(result.x[:6])[0]).ravel()
    return result.x[:6] if np.all(values < 0) else None


def _with_limit(region: Region, limit: float) -> Region:
    region.potential_limit = limit
    return region


#: every region class, by the config's ``type``
REGION_CLASSES: dict[str, type[Region]] = {
    cls.kind: cls for cls in (Box, Sphere, Ellipsoid, Cylinder, DepthBand, HalfSpace, Intersection)}
