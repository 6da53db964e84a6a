"""The Lyapunov function of the theorem: V of eq. (20) and the right side of eq. (22).

    V = 1/2 s' M s + sum_i P_i(dEtaS) + 1/2 dTheta' Ld^-1 dTheta                    (eq. 20)
    V' = -s' Kv s - s' D(v) s - alpha dXi' dXi  (<= 0)                              (eq. 22)

with the true mass matrix M and damping D(v) of the plant, the region potentials P_i of
eq. (8) (the control law's ``potential``) and dTheta = theta_hat - theta_d.  With
region-scheduled damping Kv s is the law's Kv(eta, t) s (docs/energy_aware.md, eq. E5).
Tests check the identity dV/dt along the closed loop = the bound (no thrusters, no current).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .controller import ControlLaw, Gains

__all__ = ["LyapunovFunction", "lyapunov_function"]


@dataclass(frozen=True)
class LyapunovFunction:
    """The terms of eq. (20) and the bound of eq. (22) as expressions of the law's symbols."""

    kinetic: ca.SX       # 1/2 s' M s
    potential: ca.SX     # sum_i P_i
    parameter: ca.SX     # 1/2 dTheta' Ld^-1 dTheta
    V_dot_bound: ca.SX   # right side of eq. (22)

    @property
    def V(self) -> ca.SX:
        return self.kinetic + self.potential + self.parameter    # eq. (20)


def lyapunov_function(law: ControlLaw, gains: Gains, M_true, D_true, theta_true) -> LyapunovFunction:
    """V (eq. 20) and its bound (eq. 22) for the law with the plant's true M, D(v) and theta_d."""
    s = law.sliding
    d_theta = law.theta_hat - theta_true
    n_theta = law.theta_hat.numel()
    if isinstance(gains.Ld, ca.SX):
        Ld_inv = ca.diag(1 / ca.diag(gains.Ld))
    else:
        Ld_inv = ca.DM(np.linalg.inv(gains.Ld)) if n_theta else ca.DM(0, 0)
    Kv = gains.Kv if isinstance(gains.Kv, ca.SX) else ca.DM(gains.Kv)
    kinetic = 0.5 * s.T @ M_true @ s
    parameter = 0.5 * d_theta.T @ Ld_inv @ d_theta
    if law.damping is None:
        V_dot_bound = (-s.T @ Kv @ s - s.T @ D_true @ s
                       - gains.alpha * law.region_error.T @ law.region_error)             # eq. (22)
    else:   # the scheduled damping Kv(eta, t) s in place of Kv s
        V_dot_bound = (-s.T @ law.damping - s.T @ D_true @ s
                       - gains.alpha * law.region_error.T @ law.region_error)             # eq. (22), E5
    return LyapunovFunction(kinetic, law.potential, parameter, V_dot_bound)
