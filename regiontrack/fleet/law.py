"""The group region law: N vehicles, one region, a pair potential (docs/fleet.md, eqs. G1-G9).

Region-based shape control (Cheah, Hou & Slotine, Automatica 2009) on the full 6-DOF
models of this toolkit.  Every vehicle i runs the single-vehicle law of
:mod:`regiontrack.controller` on the common region, plus the pair term

    W = sum_{(i,j) in E} Q_ij,  Q_ij = k/2 max(0, r^2 - |p_i - p_j|^2)^2        (G1)
    rho_i = dW/d eta_i   (positions only; AD)                                  (G2)
    dRho_i = S^-T rho_i                                                        (G3)

in the reference velocity and the control

    v_ri = J_i^-1 (eta_o' - S^-1 S' dEta_i) - J_i^-1 S^-1 (alpha dXi_i + gamma dRho_i)   (G4)
    tau_i = -J_i^T S^T (dXi_i + (gamma/alpha) dRho_i) - Kv s_i + Y_i theta_hat_i          (G5)
    theta_hat_i' = -Ld Y_i^T s_i                                                         (G6)

so that with  V = sum_i (s_i'M_i s_i/2 + P_i + dTheta_i'Ld^-1 dTheta_i/2) + (gamma/alpha) W   (G7)

    V' = -sum_i s_i'(Kv + D_i) s_i - alpha sum_i |dXi_i + (gamma/alpha) dRho_i|^2
         - (gamma/alpha) sum_i rho_i' S^-1 S' dEta_i                                     (G8)

(the derivation is in docs/fleet.md).  v_ri depends on the neighbours' positions, so
v_ri' = sum_j (dv_ri/d eta_j) eta_j' + dv_ri/dt needs the neighbours' velocities: it is
one forward-mode AD sweep over the whole group (``jtimes``), exact.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..controller import Gains, time_derivative
from ..kinematics import jacobian, jacobian_inverse
from ..model import VehicleModel
from ..parameters import ParameterSplit, regressor

__all__ = ["FleetVehicle", "PairTerm", "GroupLaw", "pair_potential", "build_group_law", "group_lyapunov"]


@dataclass
class FleetVehicle:
    """One member of the group: its plant model, adapted/known split and hull radius (m)."""

    model: VehicleModel
    split: ParameterSplit
    hull_radius: float
    name: str = ""


@dataclass
class PairTerm:
    """The pair potential's data (eq. G1): r, r_N, k and the interacting pairs E (i < j)."""

    min_distance: float
    neighbour_radius: float
    gain: float
    pairs: list[tuple[int, int]]


def pair_potential(positions: Sequence[ca.SX], term: PairTerm) -> tuple[ca.SX, ca.SX]:
    """(W, |p_i - p_j| per pair) of eq. (G1) for earth-frame positions p_i.

    Q_ij is cut off beyond the neighbour radius r_N >= r; Q_ij and its gradient are
    already zero for |p_i - p_j| >= r, so the cut-off changes nothing and W stays C^1.
    """
    r2, rn2 = term.min_distance ** 2, term.neighbour_radius ** 2
    W = ca.SX(0)
    distances = []
    for i, j in term.pairs:
        d = positions[i] - positions[j]
        d2 = ca.sumsqr(d)
        gap = ca.fmax(0, r2 - d2)                                        # max(0, g_ij)
        W += ca.if_else(d2 < rn2, 0.5 * term.gain * gap**2, 0)           # eq. (G1)
        distances.append(ca.sqrt(d2))
    return W, ca.vertcat(*distances) if distances else ca.SX(0, 1)


def _inverse(S: ca.SX) -> ca.SX:
    if S.sparsity().is_diag():
        return ca.diag(1 / ca.diag(S))
    return ca.inv(S)


@dataclass
class GroupLaw:
    """Symbols and expressions of the group closed loop; lists hold one entry per vehicle."""

    t: ca.SX
    eta: list[ca.SX]
    v: list[ca.SX]
    theta_hat: list[ca.SX]
    eta_o: ca.SX
    S: ca.SX
    weight: float                       # gamma / alpha, the weight of W in V (eq. G7)
    d_eta: list[ca.SX]
    region_error: list[ca.SX]           # dXi_i
    potential: list[ca.SX]              # P_i
    pair_potential: ca.SX               # W
    pair_gradient: list[ca.SX]          # rho_i = dW/d eta_i
    pair_error: list[ca.SX]             # dRho_i = S^-T rho_i
    pair_distance: ca.SX                # |p_i - p_j| per pair
    reference_velocity: list[ca.SX]
    reference_acceleration: list[ca.SX]
    sliding: list[ca.SX]
    Yd: list[ca.SX]
    y0: list[ca.SX]
    tau: list[ca.SX]
    theta_hat_dot: list[ca.SX]
    shrink_work: ca.SX                  # sum_i rho_i' S^-1 S' dEta_i (eq. G8)

    @property
    def count(self) -> int:
        return len(self.eta)


def build_group_law(vehicles: Sequence[FleetVehicle], region: ca.Function, eta_o: ca.SX, S: ca.SX,
                    t: ca.SX, gains: Gains, gamma: float, pairs: PairTerm) -> GroupLaw:
    """Eqs. (G1)-(G6) for the vehicles on the common region.

    Parameters
    ----------
    region : casadi.Function
        ``(t, eta) -> (d_eta, dxi, P, ...)``: eqs. (5), (8), (10) of one vehicle on the
        common region (the single-vehicle law's, so every region type works).
    eta_o, S : casadi.SX
        The reference eta_o(t) (6x1) and scaling S(t) (6x6), expressions of ``t``.
    gamma : float
        The pair term's gain in v_r (eq. G4); W enters V with weight gamma / alpha.
    """
    n = len(vehicles)
    eta = [ca.SX.sym(f"eta_{i}", 6) for i in range(n)]
    v = [ca.SX.sym(f"v_{i}", 6) for i in range(n)]
    theta_hat = [ca.SX.sym(f"theta_hat_{i}", veh.split.theta.numel()) for i, veh in enumerate(vehicles)]
    alpha = gains.alpha
    weight = gamma / alpha

    eta_o_dot = time_derivative(eta_o, t)
    S_dot = time_derivative(S, t)
    S_inv = _inverse(S)

    regional = [region(t, e) for e in eta]
    d_eta = [r[0] for r in regional]                                  # eq. (5)
    region_error = [r[1] for r in regional]                           # eq. (10)
    potential = [r[2] for r in regional]                              # eq. (8)

    W, distances = pair_potential([e[:3] for e in eta], pairs)        # eq. (G1)
    eta_all = ca.vertcat(*eta)
    grad_W = ca.gradient(W, eta_all) if pairs.pairs else ca.SX.zeros(6 * n)
    rho = [grad_W[6 * i:6 * i + 6] for i in range(n)]                 # eq. (G2)
    pair_error = [S_inv.T @ r for r in rho]                           # eq. (G3)

    Js = [jacobian(e) for e in eta]
    reference_velocity = []
    for i in range(n):
        J_inv = jacobian_inverse(eta[i])
        reference_velocity.append(J_inv @ (eta_o_dot - S_inv @ S_dot @ d_eta[i])
                                  - J_inv @ S_inv @ (alpha * region_error[i] + gamma * pair_error[i]))  # (G4)
    # v_r' along the group flow: d/dt v_r(t, eta_1..N) with eta_j' = J_j v_j (one forward sweep)
    vr_all = ca.vertcat(*reference_velocity)
    eta_dot_all = ca.vertcat(*[J @ vi for J, vi in zip(Js, v)])
    ar_all = ca.jtimes(vr_all, ca.vertcat(eta_all, t), ca.vertcat(eta_dot_all, 1))   # eq. (12) for the group
    reference_acceleration = [ar_all[6 * i:6 * i + 6] for i in range(n)]

    Kv, Ld = ca.DM(gains.Kv), ca.DM(gains.Ld)
    sliding, Yds, y0s, taus, rates = [], [], [], [], []
    for i, veh in enumerate(vehicles):
        s = v[i] - reference_velocity[i]                              # eq. (13)
        vr_sym, ar_sym = ca.SX.sym("vr", 6), ca.SX.sym("vr_dot", 6)
        Yd_sym, y0_sym = regressor(veh.model.inverse_dynamics(veh.split.full, eta[i], v[i], vr_sym, ar_sym),
                                   veh.split)
        Yd, y0 = ca.substitute([Yd_sym, y0_sym], [vr_sym, ar_sym],
                               [ca.densify(reference_velocity[i]), ca.densify(reference_acceleration[i])])
        tau = (-Js[i].T @ S.T @ (region_error[i] + weight * pair_error[i])
               - Kv @ s + Yd @ theta_hat[i] + y0)                     # eq. (G5)
        sliding.append(s)
        Yds.append(Yd)
        y0s.append(y0)
        taus.append(tau)
        rates.append(-Ld @ Yd.T @ s)                                  # eq. (G6)

    shrink_work = sum((rho[i].T @ S_inv @ S_dot @ d_eta[i] for i in range(n)), ca.SX(0))

    return GroupLaw(
        t=t, eta=eta, v=v, theta_hat=theta_hat, eta_o=eta_o, S=S, weight=weight, d_eta=d_eta,
        region_error=region_error, potential=potential, pair_potential=W, pair_gradient=rho,
        pair_error=pair_error, pair_distance=distances, reference_velocity=reference_velocity,
        reference_acceleration=reference_acceleration, sliding=sliding, Yd=Yds, y0=y0s, tau=taus,
        theta_hat_dot=rates, shrink_work=shrink_work,
    )


def group_lyapunov(law: GroupLaw, vehicles: Sequence[FleetVehicle], gains: Gains) -> dict[str, ca.SX]:
    """V of eq. (G7) (with the true M_i and theta_i of each plant), its terms, and the right side of (G8)."""
    kinetic, param = ca.SX(0), ca.SX(0)
    dissipation = ca.SX(0)
    Kv = ca.DM(gains.Kv)
    Ld_inv = ca.DM(np.linalg.inv(gains.Ld)) if gains.Ld.size else ca.DM(0, 0)
    for i, veh in enumerate(vehicles):
        p_true = ca.DM(veh.model.parameter_values)
        s = law.sliding[i]
        kinetic += 0.5 * s.T @ veh.model.mass_matrix(p_true) @ s
        d_theta = law.theta_hat[i] - ca.DM(veh.split.true_values)
        if veh.split.names:
            param += 0.5 * d_theta.T @ Ld_inv @ d_theta
        combined = law.region_error[i] + law.weight * law.pair_error[i]
        dissipation += (s.T @ Kv @ s + s.T @ veh.model.damping_matrix(p_true, law.v[i]) @ s
                        + gains.alpha * combined.T @ combined)
    region = sum(law.potential, ca.SX(0))
    pair = law.weight * law.pair_potential
    V = kinetic + region + param + pair                                 # eq. (G7)
    V_dot = -dissipation - law.weight * law.shrink_work                 # eq. (G8)
    return {"V": V, "V_dot_bound": V_dot, "V_kinetic": kinetic, "V_potential": region,
            "V_parameter": param, "V_pair": pair, "shrink_work": law.weight * law.shrink_work}
