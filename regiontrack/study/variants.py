"""The task-config transforms of the energy studies: region family, currents, excursions.

Shared by ``regiontrack study energy`` (:mod:`regiontrack.study.energy`) and the paper-law
study ``benchmarks/energy.py``.  All act on resolved config dicts (``Config.model_dump()``).

- :func:`position_region`, :func:`region_size`, :func:`transition`, :func:`with_region_size`:
  the task's position region (the cube's xyz box, the pipe's sphere) and the family of its
  sizes b with the same far-field gradient kp L and the same transition delta past the boundary;
- :func:`far_field_stiffness`: K = 2 kp L per coordinate (the point tracker's stiffness);
- :func:`current_section`: a current of speed U in a seeded horizontal direction plus a
  Gauss-Markov part (std ``fraction`` U per horizontal axis);
- :func:`excursions`: per region size b, "outside by more than the tolerance" flags and the
  position distance outside, for any controller's results.
"""

from __future__ import annotations

import copy
import math

import numpy as np

__all__ = ["position_region", "check_base", "region_size", "transition", "with_region_size",
           "far_field_stiffness", "current_section", "integral", "scaling_diagonal", "excursions",
           "GM_FRACTION", "GM_TIME_CONSTANT", "TOLERANCE"]

TOLERANCE = 0.01          # m or rad past the task region's boundary
GM_FRACTION = 0.25        # Gauss-Markov std per horizontal axis, fraction of U
GM_TIME_CONSTANT = 30.0   # s


def position_region(cfg: dict) -> dict:
    """The first region acting on position (the cube's xyz box, the pipe's sphere)."""
    for region in cfg["regions"]:
        if region["type"] == "sphere" or (region["type"] == "box" and set(region["coordinates"]) <= {"x", "y", "z"}):
            if region.get("potential_limit") is None:
                raise ValueError("the study needs a potential_limit on the position region (it fixes the "
                                 "far-field gradient shared by the region family and the point tracker)")
            return region
    raise ValueError("the study needs a position box (coordinates within x, y, z) or sphere region")


def check_base(cfg: dict, path) -> None:
    """What the study needs of a config: a position box/sphere with a potential_limit, other regions
    being boxes (attitude), and thrusters (for the thrust metrics)."""
    region = position_region(cfg)
    others = [r for r in cfg["regions"] if r is not region]
    if any(r["type"] != "box" or r.get("potential_limit") is None for r in others):
        raise SystemExit(f"{path}: besides the position region, the study handles boxes with a potential_limit only")
    if cfg["plant"]["thrusters"] is None:
        raise SystemExit(f"{path}: the study needs plant.thrusters (the energy proxy is computed from the thrusts)")


def region_size(cfg: dict) -> float:
    r = position_region(cfg)
    return float(r["radius"]) if r["type"] == "sphere" else float(max(r["half_widths"]))


def transition(cfg: dict) -> float:
    """delta: the distance past the position region's boundary where its potential turns linear."""
    r = position_region(cfg)
    b0, L0 = region_size(cfg), float(r["potential_limit"])
    return math.sqrt(b0**2 + L0) - b0


def with_region_size(cfg: dict, size: float, delta: float | None = None) -> dict:
    """The task's position region at size b with the same far-field gradient (kp L) and the same
    distance delta past the boundary at which the potential turns linear (or the given delta)."""
    cfg = copy.deepcopy(cfg)
    r = position_region(cfg)
    L0 = float(r["potential_limit"])
    delta = transition(cfg) if delta is None else delta
    L = (size + delta) ** 2 - size**2
    if r["type"] == "sphere":
        r["radius"] = size
        r["kp"] = float(r["kp"]) * L0 / L
    else:
        r["half_widths"] = [size] * len(r["coordinates"])
        kp = np.broadcast_to(np.atleast_1d(np.asarray(r["kp"], dtype=float)), (len(r["coordinates"]),))
        r["kp"] = [float(k) * L0 / L for k in kp]
    r["potential_limit"] = L
    return cfg


def far_field_stiffness(cfg: dict) -> np.ndarray:
    """K_j = 2 kp L per coordinate (x y z phi theta psi) of the config's regions."""
    K = np.zeros(6)
    index = {c: i for i, c in enumerate(["x", "y", "z", "phi", "theta", "psi"])}
    for r in cfg["regions"]:
        coords = r.get("coordinates", ["x", "y", "z"])
        kp = np.broadcast_to(np.atleast_1d(np.asarray(r["kp"], dtype=float)), (len(coords),))
        for c, k in zip(coords, kp):
            K[index[c]] = 2 * k * float(r["potential_limit"])
    return K


def current_section(cfg: dict, speed: float, seed: int, fraction: float = GM_FRACTION,
                    time_constant: float = GM_TIME_CONSTANT) -> dict:
    current = copy.deepcopy(cfg["plant"]["current"] or {"velocity": [0.0, 0.0, 0.0], "depth_factor": 1.0})
    azimuth = np.random.default_rng(1000 + seed).uniform(0, 2 * np.pi)
    current["velocity"] = [speed * math.cos(azimuth), speed * math.sin(azimuth), 0.0]
    gm = current.get("gauss_markov") or {}
    gm.update(sigma=[fraction * speed, fraction * speed, 0.0], time_constant=time_constant,
              seed=int(seed))
    current["gauss_markov"] = gm if speed > 0 else None
    return current


def integral(t, y):
    """Trapezoidal integral of samples y(t)."""
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t))) if len(t) > 1 else 0.0


def scaling_diagonal(cfg: dict, t: np.ndarray) -> np.ndarray:
    """Diagonal of S(t) at the sample times, (len(t), 6)."""
    from regiontrack.reference import sample_scaling

    return np.diagonal(sample_scaling(cfg["reference"]["scaling"], t), axis1=1, axis2=2)


def excursions(base: dict, results, sizes, tolerance: float = TOLERANCE
               ) -> tuple[dict[float, np.ndarray], dict[float, np.ndarray]]:
    """Per region size b of the task's region family: flags "outside by more than ``tolerance``" (the
    position region of size b, distance in m, or the attitude box, in rad) and the position
    distance outside (m, negative inside), for any controller."""
    d = results.eta - results.outputs["eta_o"]
    S = scaling_diagonal(base, results.t)
    region = position_region(base)
    attitude = [r for r in base["regions"] if r is not region]
    att_out = np.zeros(len(d), dtype=bool)
    index = {c: i for i, c in enumerate(["x", "y", "z", "phi", "theta", "psi"])}
    for r in attitude:
        for c, hw in zip(r["coordinates"], r["half_widths"]):
            j = index[c]
            att_out |= (np.abs(S[:, j] * d[:, j]) - hw) / S[:, j] > tolerance
    flags, distance = {}, {}
    for b in sizes:
        if region["type"] == "sphere":
            scale = S[:, 0]   # isotropic position scaling (the pipe's 1 + 0.1 t)
            pos = (np.linalg.norm(S[:, :3] * d[:, :3], axis=1) - b) / scale
        else:
            pos = np.max((np.abs(S[:, :3] * d[:, :3]) - b) / S[:, :3], axis=1)
        flags[b] = (pos > tolerance) | att_out
        distance[b] = pos
    return flags, distance
