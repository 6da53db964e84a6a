"""Sliding-mode point-tracking baselines: boundary-layer SMC and super-twisting SMC.

Both act on the sliding surface of the adaptive point tracker (``controller.type:
point``, :mod:`regiontrack.baselines`): the regions shrunk to their centres, so

    s = v - v_r,   v_r = J^-1 (eta_o' - alpha K S d_eta)  (far field; quartic within ~2 mm of the centre)

and on s = 0 the vehicle approaches the reference exactly as the point tracker's
reference velocity prescribes (same approach time by construction, the switching
gains only decide how hard s is held at 0).  The equivalent control is the
inverse dynamics with the *nominal* parameters (the config's vehicle, i.e. exact
in still water, favourable to the baselines, as for PD + g); the current is the
unknown disturbance the switching term must reject.  No adaptation: theta_hat' = 0.

``smc`` -- conventional SMC with a boundary layer (Slotine & Li 1991, ch. 7.2; Fossen 2011, 12.x):

    tau = M v_r' + C(v) v_r + D(v) v_r + g(eta) - Kv s - K sat(s / phi)                         (SM1)

``stsmc`` -- super-twisting (Levant 1993; Moreno & Osorio 2012), per component:

    tau = M v_r' + C(v) v_r + D(v) v_r + g(eta) - Kv s - k1 |s|^1/2 sign(s) + z,  z' = -k2 sign(s)  (SM2)

with sign(s) regularised over the layer phi as s / sqrt(s^2 + phi^2) and
|s|^1/2 sign(s) as s / (s^2 + phi^2)^1/4 (smooth, equal to the ideal terms for
|s| >> phi).  z (6 states, z(0) = 0) is appended to the state after everything else.

Why the layers: the ideal switching terms are discontinuous (SMC) or non-Lipschitz
(STSMC), which fixed-step RK4 at h = 1 ms cannot integrate to its order; inside the
layer the terms are linear with gains K/phi, k1/sqrt(phi), k2/phi, whose time
constants (e.g. m / (Kv + K/phi)) must be many steps long.  :func:`layer_time_constants` gives
them; the study checks the energy metrics at h and h/2 (benchmarks/results/energy.md).
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np

from .controller import ControlLaw

__all__ = ["saturation", "smooth_sign", "smooth_sqrt_sign", "sliding_mode_law", "layer_time_constants"]


def saturation(s: ca.SX, layer) -> ca.SX:
    """sat(s / phi) per component (the boundary layer of SM1)."""
    return ca.fmin(ca.fmax(s / ca.DM(layer), -1), 1)


def smooth_sign(s: ca.SX, layer) -> ca.SX:
    """s / sqrt(s^2 + phi^2): sign(s) for |s| >> phi, slope 1/phi at 0."""
    return s / ca.sqrt(s**2 + ca.DM(layer) ** 2)


def smooth_sqrt_sign(s: ca.SX, layer) -> ca.SX:
    """s / (s^2 + phi^2)^(1/4): |s|^1/2 sign(s) for |s| >> phi, slope phi^-1/2 at 0."""
    return s / (s**2 + ca.DM(layer) ** 2) ** 0.25


def _six(value) -> np.ndarray:
    return np.broadcast_to(np.atleast_1d(np.asarray(value, dtype=float)), (6,)).copy()


def sliding_mode_law(law: ControlLaw, theta_nominal, kind: str, Kv, gain, layer,
                     integral_gain=None) -> ControlLaw:
    """``law`` (the point tracker's) with tau of eq. SM1 (``kind='smc'``) or SM2 (``'stsmc'``).

    ``theta_nominal`` replaces theta_hat in the equivalent control Yd theta + y0.
    """
    s = law.sliding
    equivalent = law.Yd @ ca.DM(np.asarray(theta_nominal, dtype=float)) + law.y0
    damping = ca.DM(_six(Kv)) * s
    phi, K = _six(layer), _six(gain)
    no_adaptation = ca.SX.zeros(law.theta_hat.numel())
    if kind == "smc":
        tau = equivalent - damping - ca.DM(K) * saturation(s, phi)                        # eq. (SM1)
        return dataclasses.replace(law, tau=tau, theta_hat_dot=no_adaptation)
    if kind == "stsmc":
        z = ca.SX.sym("z", 6)
        k2 = _six(integral_gain)
        tau = equivalent - damping - ca.DM(K) * smooth_sqrt_sign(s, phi) + z               # eq. (SM2)
        z_dot = -ca.DM(k2) * smooth_sign(s, phi)
        return dataclasses.replace(law, tau=tau, theta_hat_dot=no_adaptation, state=z, state_dot=z_dot)
    raise ValueError(f"unknown sliding-mode controller {kind!r}")


def layer_time_constants(kind: str, mass, Kv, gain, layer, integral_gain=None) -> dict[str, np.ndarray]:
    """Time constants (s) of the closed loop linearised inside the layer, per component.

    smc: m / (Kv + K / phi); stsmc: m / (Kv + k1 / sqrt(phi)) for the proportional part and the
    period 2 pi sqrt(m phi / k2) of the oscillation the integral term alone would give.  They must
    be many RK4 steps long for the layer to be resolved.
    """
    m, kv, phi, K = _six(mass), _six(Kv), _six(layer), _six(gain)
    if kind == "smc":
        return {"proportional": m / (kv + K / phi)}
    k2 = _six(integral_gain)
    return {"proportional": m / (kv + K / np.sqrt(phi)), "integral_period": 2 * np.pi * np.sqrt(m * phi / k2)}
