"""The adaptive region tracking controller, eqs. (8)-(22), as CasADi expressions.

All derivatives come from automatic differentiation:
- df_i/d dEtaS as the Jacobian of the region functions;
- eta_o', eta_o'', S' from the expressions of t;
- v_r' = (dv_r/d eta) J(eta) v + dv_r/dt (eq. 12), exact, depending on (t, eta, v) only;
- Yd as the Jacobian of eq. (16) in the adapted parameters.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .damping import DampingSchedule
from .kinematics import jacobian, jacobian_inverse
from .model import VehicleModel
from .parameters import ParameterSplit, regressor
from .parametric import column, is_symbolic
from .regions import Region

__all__ = ["time_derivative", "Gains", "ControlLaw", "build_control_law"]


def time_derivative(expression: ca.SX, t: ca.SX) -> ca.SX:
    """d expression / dt of a (matrix) expression of the scalar t, by AD."""
    rows, cols = expression.shape
    return ca.reshape(ca.jacobian(ca.vec(expression), t), rows, cols)


@dataclass
class Gains:
    """Controller gains: k_p per region function (eq. 8), Kv (17), Ld (18), alpha (11)."""

    Kv: np.ndarray
    Ld: np.ndarray
    alpha: float


@dataclass
class ControlLaw:
    """Symbols and expressions of the closed loop, all in (t, eta, v, theta_hat)."""

    t: ca.SX
    eta: ca.SX
    v: ca.SX
    theta_hat: ca.SX
    eta_o: ca.SX
    eta_o_dot: ca.SX
    S: ca.SX
    d_eta: ca.SX
    d_eta_scaled: ca.SX
    f: ca.SX
    grad_f: ca.SX
    region_error: ca.SX
    potential: ca.SX
    reference_velocity: ca.SX
    reference_acceleration: ca.SX
    sliding: ca.SX
    Yd: ca.SX
    y0: ca.SX
    tau: ca.SX
    theta_hat_dot: ca.SX
    #: with a damping schedule: the blend w (0 deep inside, 1 outside) and the damping force
    #: Kv(eta, t) s that tau subtracts (docs/energy_aware.md); None for the paper's constant Kv
    blend: ca.SX | None = None
    damping: ca.SX | None = None
    #: internal states of the controller (e.g. the super-twisting integral), appended to x last
    state: ca.SX | None = None
    state_dot: ca.SX | None = None


def _inverse(S: ca.SX) -> ca.SX:
    if S.sparsity().is_diag():
        return ca.diag(1 / ca.diag(S))
    return ca.inv(S)


def build_control_law(
    model: VehicleModel,
    split: ParameterSplit,
    regions: Sequence[Region],
    eta_o: ca.SX,
    S: ca.SX,
    t: ca.SX,
    gains: Gains,
    schedule: DampingSchedule | None = None,
) -> ControlLaw:
    """Build eqs. (5), (8)-(13), (16)-(18) for the given model, regions and reference.

    Parameters
    ----------
    model, split
        The vehicle and its adapted/known parameter split.
    regions
        The regions; their functions are stacked in order (eq. 4).
    eta_o : casadi.SX (6x1)
        The common reference point eta_o(t), an expression of ``t``.
    S : casadi.SX (6x6)
        The scaling S(t) (eq. 5), nonsingular, an expression of ``t``.
    t : casadi.SX
        The time symbol of ``eta_o`` and ``S``.
    gains : Gains
    schedule : DampingSchedule, optional
        Region-scheduled damping Kv(eta, t) in place of the constant Kv of eq. (17).
    """
    eta = ca.SX.sym("eta", 6)
    v = ca.SX.sym("v", 6)
    theta_hat = ca.SX.sym("theta_hat", split.theta.numel())

    eta_o_dot = time_derivative(eta_o, t)
    S_dot = time_derivative(S, t)
    S_inv = _inverse(S)

    d_eta = eta - eta_o                     # eq. (5)
    d_eta_scaled = S @ d_eta

    f, grad_f, potential, region_error = _region_error(regions, d_eta_scaled)
    J = jacobian(eta)
    J_inv = jacobian_inverse(eta)
    reference_velocity, reference_acceleration, sliding = _reference_velocity(
        J, J_inv, eta, v, t, eta_o_dot, S_inv, S_dot, d_eta, region_error, gains.alpha)
    Yd, y0 = _regressor_at_reference(model, split, eta, v, reference_velocity, reference_acceleration)
    tau, theta_hat_dot, blend, damping = _control_and_adaptation(
        J, S, region_error, sliding, Yd, y0, theta_hat, gains, schedule, f, grad_f)

    return ControlLaw(
        t=t, eta=eta, v=v, theta_hat=theta_hat, eta_o=eta_o, eta_o_dot=eta_o_dot, S=S,
        d_eta=d_eta, d_eta_scaled=d_eta_scaled, f=f, grad_f=grad_f, region_error=region_error,
        potential=potential, reference_velocity=reference_velocity,
        reference_acceleration=reference_acceleration, sliding=sliding, Yd=Yd, y0=y0,
        tau=tau, theta_hat_dot=theta_hat_dot, blend=blend, damping=damping,
    )


def _region_error(regions: Sequence[Region], d_eta_scaled: ca.SX):
    """(f, df/d dEtaS, P, dXi) at dEtaS: the stacked region functions (eq. 4), the potential (8)
    and the region error dXi = (dP/d dEtaS)^T (eqs. 9-10), gradients by AD."""
    d = ca.SX.sym("dEtaS", 6)
    f_of_d = ca.vertcat(*[fi for region in regions for fi in region.functions(d)])
    kp = column([k for region in regions for k in region.gains()])
    grad_of_d = ca.jacobian(f_of_d, d)      # df_i/d dEtaS, one row per f_i
    f, grad_f = ca.substitute([f_of_d, grad_of_d], [d], [d_eta_scaled])

    positive = ca.fmax(0, f)
    limits = [x for region in regions for x in region.limits()]
    if not any(is_symbolic(x) for x in limits) and all(np.isinf(limits)):
        active = positive
        potential = 0.5 * ca.sum1(kp * positive**2)                     # eq. (8)
    else:  # bounded-gradient shape: quadratic in f up to the limit, linear beyond (still C^1)
        limit = column([x if is_symbolic(x) or np.isfinite(x) else 1e300 for x in limits])
        active = ca.fmin(positive, limit)
        potential = 0.5 * ca.sum1(kp * (active**2 + 2 * limit * ca.fmax(0, f - limit)))
    region_error = grad_f.T @ (kp * active)                             # eq. (10)
    return f, grad_f, potential, region_error


def _reference_velocity(J, J_inv, eta, v, t, eta_o_dot, S_inv, S_dot, d_eta, region_error, alpha):
    """(v_r, v_r', s) of eqs. (11)-(13) with J = J(eta) of eq. (1); v_r' by AD in (t, eta) along eta' = J v."""
    reference_velocity = (J_inv @ (eta_o_dot - S_inv @ S_dot @ d_eta)
                          - alpha * J_inv @ S_inv @ region_error)  # (11)
    reference_acceleration = ca.jacobian(reference_velocity, eta) @ (J @ v) + ca.jacobian(reference_velocity, t)  # (12)
    sliding = v - reference_velocity                     # eq. (13)
    return reference_velocity, reference_acceleration, sliding


def _regressor_at_reference(model: VehicleModel, split: ParameterSplit, eta, v, reference_velocity,
                            reference_acceleration):
    """(Yd, y0) of eq. (16) at v_r, v_r': Yd theta_d + y0 = M v_r' + C(v) v_r + D(v) v_r + g(eta)."""
    vr_sym = ca.SX.sym("vr", 6)
    ar_sym = ca.SX.sym("vr_dot", 6)
    Yd_sym, y0_sym = regressor(model.inverse_dynamics(split.full, eta, v, vr_sym, ar_sym), split)
    # densify: v_r has structural zeros when no region, reference or scaling term acts on some
    # coordinates (e.g. a cylinder only, eta_o angles constant), and substitute needs equal sparsity
    Yd, y0 = ca.substitute([Yd_sym, y0_sym], [vr_sym, ar_sym],
                           [ca.densify(reference_velocity), ca.densify(reference_acceleration)])
    return Yd, y0


def _control_and_adaptation(J, S, region_error, sliding, Yd, y0, theta_hat, gains: Gains,
                            schedule: DampingSchedule | None, f, grad_f):
    """(tau, theta_hat', blend, damping force) of eqs. (17)-(18); with a damping schedule Kv(eta, t)
    in place of the constant Kv (blend and damping are None without one)."""
    Kv = gains.Kv if isinstance(gains.Kv, ca.SX) else ca.DM(gains.Kv)   # SX: runtime parameters
    Ld = gains.Ld if isinstance(gains.Ld, ca.SX) else ca.DM(gains.Ld)
    blend = damping = None
    if schedule is None:
        tau = -J.T @ S.T @ region_error - Kv @ sliding + Yd @ theta_hat + y0   # eq. (17)
    else:
        blend, damping = schedule.damping(gains.Kv, sliding, f, grad_f @ S)
        tau = -J.T @ S.T @ region_error - damping + Yd @ theta_hat + y0      # eq. (17) with Kv(eta, t)
    theta_hat_dot = -Ld @ Yd.T @ sliding                                    # eq. (18)
    return tau, theta_hat_dot, blend, damping
