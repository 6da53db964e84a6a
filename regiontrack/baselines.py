"""Baselines on the same plant and config machinery: adaptive point tracking and PD + g.

``controller.type: point`` -- conventional adaptive (Slotine-Li) point tracking
-------------------------------------------------------------------------------
The region tracking law itself with every region shrunk to its centre and a
quadratic potential, as a *config transform* (:func:`point_tracking_config`).
Each region function keeps its shape but gets size eps (``controller.point.size``)
and the bounded-gradient potential with the limit L' reached at a distance
delta (``controller.point.transition``) past the shrunk boundary; its gain is
rescaled so that the far-field gradient is the region's:

    box / sphere / cylinder / depth band:  f' = |d|^2 - eps^2,  L' = (eps + delta)^2 - eps^2,
                                            kp' = kp L / L'
    ellipsoid (semi-axes scaled by c = eps / a_max):  L' = ((eps + delta)/eps)^2 - 1,  kp' = kp L c^2 / L'

Beyond |d| = eps + delta the potential is kp L (|d|^2 - eps^2) + const, i.e.
P = K/2 |d|^2 with the region's far-field stiffness K = 2 kp L, so
dXi = K d (for a box, per coordinate) and the law is Slotine-Li's
v_r = J^-1 (eta_o' - alpha K S d_eta), tau = -J^T S K d - Kv s + Yd theta_hat,
theta_hat' = -Ld Yd^T s, up to a ball of radius eps + delta (1e-3 + 1e-3 m by
default) where the potential is quartic.  Because it is the same law,
everything proved and tested for region tracking (the Lyapunov identity,
v_r' by AD) holds for it.  Every region needs a ``potential_limit`` (it fixes
the far-field gradient); half-spaces have no centre and are rejected.  The
shrunk regions must still overlap: the parts of an intersection need a common
centre (else the build reports that the regions have no common interior).

``controller.type: pd`` -- PD plus gravity/buoyancy compensation (the paper's ref. [6], Fossen)
-----------------------------------------------------------------------------------------------
    tau = g(eta) - J(eta)^T (Kp (eta - eta_o(t)) + Kd eta'),   eta' = J(eta) v,

a setpoint regulator applied to the moving point eta_o(t) (no feedforward of
eta_o'), with g computed from the nominal vehicle parameters (the config's
``vehicle.parameters``, i.e. exact compensation -- favourable to the baseline).
No adaptation: theta_hat' = 0.  The region functions are still evaluated
(outputs ``f``, ``dxi``, ``P``) so the time outside the task region can be
measured, but they do not enter tau.
"""

from __future__ import annotations

import copy
import dataclasses

import casadi as ca
import numpy as np
from pydantic import ValidationError

from .config import Config, ConfigError, format_validation_error
from .controller import ControlLaw
from .kinematics import jacobian
from .model import VehicleModel

__all__ = ["point_tracking_config", "point_region_entries", "pd_gravity_law"]


def _kp_list(entry: dict, n: int) -> list[float]:
    kp = entry["kp"]
    return [float(k) for k in np.broadcast_to(np.atleast_1d(np.asarray(kp, dtype=float)), (n,))]


def point_region_entries(entries: list[dict], size: float, transition: float,
                         inherited_limit: float | None = None, path: str = "regions") -> list[dict]:
    """The region config entries of the point tracker (see the module docstring)."""
    out = []
    eps, delta = float(size), float(transition)
    box_limit = (eps + delta) ** 2 - eps**2
    for i, entry in enumerate(entries):
        entry = copy.deepcopy(entry)
        where = f"{path}[{i}]"
        kind = entry["type"]
        limit = entry.get("potential_limit") or inherited_limit
        if kind == "intersection":
            entry["regions"] = point_region_entries(entry["regions"], size, transition, limit,
                                                    f"{where}.regions")
            entry["potential_limit"] = None
            out.append(entry)
            continue
        if kind == "half_space":
            raise ConfigError([(where, "controller.type point cannot shrink a half-space to a point "
                                       "(it has no centre); use a box, sphere, ellipsoid, cylinder or depth band")])
        if limit is None:
            raise ConfigError([(f"{where}.potential_limit",
                                "controller.type point needs a potential_limit on every region: it fixes the "
                                "far-field gradient 2 kp L d that the point tracker keeps")])
        if kind == "box":
            n = len(entry["coordinates"])
            entry["half_widths"] = [eps] * n
            entry["kp"] = [k * limit / box_limit for k in _kp_list(entry, n)]
            entry["potential_limit"] = box_limit
        elif kind in ("sphere", "cylinder"):
            entry["radius"] = eps
            entry["kp"] = float(entry["kp"]) * limit / box_limit
            entry["potential_limit"] = box_limit
        elif kind == "depth_band":
            mid = 0.5 * (entry["z_min"] + entry["z_max"])
            entry["z_min"], entry["z_max"] = mid - eps, mid + eps
            entry["kp"] = float(entry["kp"]) * limit / box_limit
            entry["potential_limit"] = box_limit
        elif kind == "ellipsoid":
            c = eps / max(entry["semi_axes"])
            entry["semi_axes"] = [c * a for a in entry["semi_axes"]]
            ell_limit = ((eps + delta) / eps) ** 2 - 1
            entry["kp"] = float(entry["kp"]) * limit * c**2 / ell_limit
            entry["potential_limit"] = ell_limit
        else:  # pragma: no cover - the schema forbids it
            raise ConfigError([(where, f"unknown region type {kind!r}")])
        out.append(entry)
    return out


def point_tracking_config(cfg: Config) -> Config:
    """The config of the point tracker: ``cfg`` with every region shrunk to its centre.

    The result has ``controller.type: region`` (it *is* the region law on tiny regions).
    """
    data = cfg.model_dump()
    point = cfg.controller.point
    data["regions"] = point_region_entries(data["regions"], point.size, point.transition)
    data["controller"]["type"] = "region"
    data["controller"]["sliding_mode"] = None   # smc / stsmc build on this surface; the switching is theirs
    try:
        return Config.model_validate(data)
    except ValidationError as exc:   # e.g. a derived kp beyond any finite bound for a tiny point.size
        raise ConfigError([("controller.point", f"the derived point tracker is invalid at {path}: {reason} "
                                                f"(point.size = {point.size:g}, point.transition = "
                                                f"{point.transition:g}; larger ones give smaller derived gains)")
                           for path, reason in format_validation_error(exc)[:3]]) from None


def pd_gravity_law(law: ControlLaw, model: VehicleModel, p_nominal, Kp, Kd) -> ControlLaw:
    """``law`` with tau = g(eta) - J^T (Kp (eta - eta_o) + Kd J v) and theta_hat' = 0."""
    eta, v = law.eta, law.v
    J = jacobian(eta)
    g = model.restoring_forces(p_nominal if isinstance(p_nominal, ca.SX) else ca.DM(p_nominal), eta)
    tau = g - J.T @ (_gain_matrix(Kp) @ (eta - law.eta_o) + _gain_matrix(Kd) @ (J @ v))
    return dataclasses.replace(law, tau=tau, theta_hat_dot=ca.SX.zeros(law.theta_hat.numel()))


def _gain_matrix(gains):
    """diag(gains) as ca.DM, or ca.SX when some are runtime parameters."""
    if any(isinstance(k, ca.SX) for k in gains):
        return ca.diag(ca.vertcat(*gains))
    return ca.DM(np.diag(gains))
