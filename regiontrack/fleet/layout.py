"""Start positions of a group (``fleet.initial``) and its interaction graph (``fleet.neighbours``)."""

from __future__ import annotations

import math

import numpy as np

from ..config import Config, ConfigError

__all__ = ["initial_positions", "interaction_pairs", "vehicle_eta"]


def _grid(n: int, spacing: float) -> np.ndarray:
    """n points of a near-cubic grid with the given spacing, centred on the origin."""
    side = max(1, math.ceil(round(n ** (1 / 3), 9)))
    cells = [(i % side, (i // side) % side, i // side**2) for i in range(n)]
    points = np.array(cells, dtype=float) * spacing
    return points - points.mean(axis=0)


def _random(n: int, extent: float, min_distance: float, seed: int) -> np.ndarray:
    """n points uniform in the cube [-extent, extent]^3, pairwise at least min_distance apart."""
    rng = np.random.default_rng(seed)
    points: list[np.ndarray] = []
    for _ in range(200 * n):
        p = rng.uniform(-extent, extent, 3)
        if all(np.linalg.norm(p - q) >= min_distance for q in points):
            points.append(p)
            if len(points) == n:
                return np.array(points)
    raise ConfigError([("fleet.initial.extent",
                        f"could not place {n} vehicles at least {min_distance} m apart in a cube of half-width "
                        f"{extent} m; make the cube larger")])


def initial_positions(cfg: Config) -> np.ndarray:
    """(N, 3) earth-frame start positions: per-vehicle eta wins, else the layout."""
    fleet = cfg.fleet
    if fleet is None:
        raise ValueError("initial_positions needs a config with a fleet block")
    n = fleet.size
    center = np.asarray(fleet.initial.center if fleet.initial.center is not None
                        else cfg.initial_state.eta_values()[:3], dtype=float)
    spacing = fleet.initial.spacing or 1.5 * fleet.min_distance
    layout = fleet.initial.layout
    if layout == "grid":
        positions = center + _grid(n, spacing)
    elif layout == "random":
        extent = fleet.initial.extent or spacing * n ** (1 / 3)
        positions = center + _random(n, extent, fleet.min_distance, fleet.initial.seed)
    else:
        positions = (np.asarray(fleet.initial.positions, dtype=float) if fleet.initial.positions is not None
                     else np.zeros((n, 3)))
    for i, vehicle in enumerate(fleet.vehicles or []):
        if vehicle.eta is not None:
            positions[i] = vehicle_eta(vehicle)[:3]
    return positions


def vehicle_eta(vehicle) -> np.ndarray:
    """eta(0) of a ``fleet.vehicles`` entry that gives one."""
    from ..config import _evaluate_constant

    return np.array([_evaluate_constant(e) for e in vehicle.eta])


def interaction_pairs(positions: np.ndarray, neighbours) -> list[tuple[int, int]]:
    """The pairs (i < j) with a pair potential: all, or each vehicle's k nearest at t = 0 (symmetrised)."""
    n = len(positions)
    if neighbours == "all" or neighbours >= n - 1:
        return [(i, j) for i in range(n) for j in range(i + 1, n)]
    distance = np.linalg.norm(positions[:, None, :] - positions[None, :, :], axis=2)
    np.fill_diagonal(distance, np.inf)
    pairs = set()
    for i in range(n):
        for j in np.argsort(distance[i], kind="stable")[:neighbours]:
            pairs.add((min(i, int(j)), max(i, int(j))))
    return sorted(pairs)
