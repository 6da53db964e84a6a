"""The packing limit: can the region hold N vehicles pairwise r apart? (``regiontrack validate``)

The group argument that every vehicle ends inside assumes the region can hold N points
pairwise at least r apart.  Balls of radius r/2 around such points are disjoint and lie in
the region grown by r/2, so

    N (pi/6) r^3 <= delta * vol(K + B(r/2)),

with delta the packing density.  Every region that bounds x, y and z on both sides on its own
(also a part of an intersection, which can only be smaller) lies in its bounding box
(:meth:`~regiontrack.regions.Region.bounds`), and K + B(r/2) fills at most
:attr:`~regiontrack.regions.Region.box_fill` of that box grown by r/2 (1 for a box, pi/6 for a
sphere or an ellipsoid); that volume bounds the capacity.  delta =
pi/sqrt(18) ~ 0.7405 (Kepler, proved by Hales) is the bound for large N; a few balls in a
small container can be packed a little denser, so the check is a warning, not an error.
Only a per-coordinate (diagonal) scaling S(t) is judged; the check is made at every
sample of S(t) over the run.
"""

from __future__ import annotations

import math

import numpy as np

from ..config import Config
from ..reference import sample_scaling

__all__ = ["KEPLER_DENSITY", "region_capacity", "packing_warnings"]

KEPLER_DENSITY = math.pi / math.sqrt(18)


def _bounded_shapes(config: Config):
    """(box fill, half-widths in x, y, z, label) of every region (or part of one) that bounds x, y and z."""
    for i, entry in enumerate(config.regions):
        region = entry.to_region()
        leaves = region.leaves()
        for j, leaf in enumerate(leaves):
            extent = {c: (lo, hi) for c, lo, hi in leaf.bounds()}
            if all(c in extent and np.all(np.isfinite(extent[c])) for c in "xyz"):
                # "sphere 0": the type and the index among the config's regions (or the intersection's parts)
                label = f"{leaf.kind} {i if leaf is region else j}"
                yield leaf.box_fill, np.array([(extent[c][1] - extent[c][0]) / 2 for c in "xyz"]), label


def region_capacity(box_fill: float, half_widths: np.ndarray, min_distance: float,
                    density: float = KEPLER_DENSITY) -> float:
    """Upper bound on how many points pairwise ``min_distance`` apart fit in a region of these half-widths
    (in eta units) that fills ``box_fill`` of its bounding box (:attr:`regiontrack.regions.Region.box_fill`)."""
    grown = np.asarray(half_widths) + min_distance / 2
    return density * box_fill * 8 * np.prod(grown) / (math.pi / 6 * min_distance**3)


def packing_warnings(config: Config, samples: int = 201) -> list[str]:
    """Warnings for regions that cannot hold ``fleet`` vehicles ``min_distance`` apart at some time."""
    fleet = config.fleet
    if fleet is None or isinstance(config.reference.scaling[0], list):
        return []
    t = np.linspace(0.0, config.simulation.duration, samples)
    S = np.abs(np.diagonal(sample_scaling(config.reference.scaling, t), axis1=1, axis2=2))[:, :3]
    n, r = fleet.size, fleet.min_distance
    warnings = []
    for fill, half, label in _bounded_shapes(config):
        capacity = np.array([region_capacity(fill, half / s, r) for s in S])
        k = int(np.argmin(capacity))
        if capacity[k] < n:
            warnings.append(
                f"regions: {label} can hold at most ~{capacity[k]:.1f} vehicles {r:g} m apart at t = {t[k]:.3g} s "
                f"(half-widths {np.round(half / S[k], 3).tolist()} m, packing density {KEPLER_DENSITY:.4f}), "
                f"fewer than fleet.count = {n}: some vehicles will stay outside (the packing limit, docs/fleet.md)")
    return warnings
