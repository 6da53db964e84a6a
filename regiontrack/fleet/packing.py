"""The packing limit: can the region hold N vehicles pairwise r apart? (``regiontrack validate``)

The group argument that every vehicle ends inside assumes the region can hold N points
pairwise at least r apart.  Balls of radius r/2 around such points are disjoint and lie in
the region grown by r/2, so

    N (pi/6) r^3 <= delta * vol(K + B(r/2)),

with delta the packing density.  For boxes, spheres and ellipsoids on x, y, z (any of them,
also inside an intersection, which can only be smaller), K + B(r/2) lies inside the box or
ellipsoid with every half-width grown by r/2; its volume bounds the capacity.  delta =
pi/sqrt(18) ~ 0.7405 (Kepler, proved by Hales) is the bound for large N; a few balls in a
small container can be packed a little denser, so the check is a warning, not an error.
Only a per-coordinate (diagonal) scaling S(t) is judged; the check is made at every
sample of S(t) over the run.
"""

from __future__ import annotations

import math

import numpy as np

from ..config import Config

__all__ = ["KEPLER_DENSITY", "region_capacity", "packing_warnings"]

KEPLER_DENSITY = math.pi / math.sqrt(18)


def _bounded_shapes(entries):
    """(kind, half-widths in x, y, z, label) of every box/sphere/ellipsoid that bounds x, y and z."""
    for i, r in enumerate(entries):
        if r.type == "intersection":
            yield from _bounded_shapes(r.regions)
        elif r.type == "box" and {"x", "y", "z"} <= set(r.coordinates):
            half = dict(zip(r.coordinates, r.half_widths))
            yield "box", np.array([half[c] for c in "xyz"]), f"box {i}"
        elif r.type == "sphere" and set(r.coordinates) == {"x", "y", "z"}:
            yield "ellipsoid", np.full(3, r.radius), f"sphere {i}"
        elif r.type == "ellipsoid" and set(r.coordinates) == {"x", "y", "z"}:
            axes = dict(zip(r.coordinates, r.semi_axes))
            yield "ellipsoid", np.array([axes[c] for c in "xyz"]), f"ellipsoid {i}"


def region_capacity(kind: str, half_widths: np.ndarray, min_distance: float,
                    density: float = KEPLER_DENSITY) -> float:
    """Upper bound on how many points pairwise ``min_distance`` apart fit in the shape (in eta units)."""
    grown = np.asarray(half_widths) + min_distance / 2
    volume = 8 * np.prod(grown) if kind == "box" else 4 / 3 * math.pi * np.prod(grown)
    return density * volume / (math.pi / 6 * min_distance**3)


def packing_warnings(config: Config, samples: int = 201) -> list[str]:
    """Warnings for regions that cannot hold ``fleet`` vehicles ``min_distance`` apart at some time."""
    fleet = config.fleet
    if fleet is None or isinstance(config.reference.scaling[0], list):
        return []
    from ..plotting import _scaling_diagonal

    t = np.linspace(0.0, config.simulation.duration, samples)
    S = np.abs(_scaling_diagonal(config, t))[:, :3]
    n, r = fleet.size, fleet.min_distance
    warnings = []
    for kind, half, label in _bounded_shapes(config.regions):
        capacity = np.array([region_capacity(kind, half / s, r) for s in S])
        k = int(np.argmin(capacity))
        if capacity[k] < n:
            warnings.append(
                f"regions: {label} can hold at most ~{capacity[k]:.1f} vehicles {r:g} m apart at t = {t[k]:.3g} s "
                f"(half-widths {np.round(half / S[k], 3).tolist()} m, packing density {KEPLER_DENSITY:.4f}), "
                f"fewer than fleet.count = {n}: some vehicles will stay outside (the packing limit, docs/fleet.md)")
    return warnings
