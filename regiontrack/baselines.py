"""Baselines on the same plant and config machinery: adaptive point tracking and PD + g.

``controller.type: point`` -- conventional adaptive (Slotine-Li) point tracking
-------------------------------------------------------------------------------
The region tracking law itself with every region shrunk to its centre and a
quadratic potential, by :meth:`regiontrack.regions.Region.point` (:func:`point_regions`).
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

import dataclasses

import casadi as ca
import numpy as np

from .config import MAX_MAGNITUDE, Config, ConfigError
from .controller import ControlLaw
from .kinematics import jacobian
from .model import VehicleModel
from .regions import Region, ShrinkError

__all__ = ["point_regions", "pd_gravity_law"]


def point_regions(cfg: Config) -> list[Region]:
    """The regions of the point tracker: every region of ``cfg`` shrunk to its centre
    (:meth:`regiontrack.regions.Region.point`; see the module docstring)."""
    point = cfg.controller.point
    out = []
    for i, entry in enumerate(cfg.regions):
        try:
            out.append(entry.to_region().point(point.size, point.transition))
        except ShrinkError as exc:
            raise ConfigError([(f"regions[{i}]{exc.where}", str(exc))]) from None
    too_large = [(label, k) for i, region in enumerate(out)
                 for (label, _, _), k in zip(region.labels(f"regions[{i}]"), region.gains())
                 if not 0 < k <= MAX_MAGNITUDE]
    if too_large:   # e.g. a derived kp beyond any finite bound for a tiny point.size
        raise ConfigError([("controller.point", f"the derived point tracker is invalid at {label}: its gain kp = "
                                                f"{k:g} exceeds {MAX_MAGNITUDE:g} (point.size = {point.size:g}, "
                                                f"point.transition = {point.transition:g}; larger ones give "
                                                "smaller derived gains)") for label, k in too_large[:3]])
    return out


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
