"""Kinematics of the paper's eq. (1): eta' = J(eta) v with zyx Euler angles.

J(eta) = blockdiag(J1, J2): J1 rotates body-frame linear velocity into the
earth frame (Fossen's ``Rzyx``), J2 maps body rates to Euler-angle rates
(Fossen's ``Tzyx``), which is singular at theta = +-pi/2.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = [
    "rotation_matrix",
    "euler_rate_matrix",
    "euler_rate_matrix_inverse",
    "jacobian",
    "jacobian_inverse",
    "pitch_singularity_margin",
    "EulerSingularityError",
    "check_pitch",
    "PITCH_LIMIT",
]

#: |theta| beyond which the Euler-angle form is treated as singular (rad):
#: cos(theta) < 1e-3, where J2 has entries over 1000.
PITCH_LIMIT = float(np.arccos(1e-3))


class EulerSingularityError(ValueError):
    """The pitch angle is at (or too close to) the Euler-angle singularity."""


def rotation_matrix(phi, theta, psi):
    """J1 = Rz(psi) Ry(theta) Rx(phi): body -> earth rotation (zyx)."""
    cphi, sphi = ca.cos(phi), ca.sin(phi)
    cth, sth = ca.cos(theta), ca.sin(theta)
    cpsi, spsi = ca.cos(psi), ca.sin(psi)
    return ca.vertcat(
        ca.horzcat(cpsi * cth, -spsi * cphi + cpsi * sth * sphi, spsi * sphi + cpsi * cphi * sth),
        ca.horzcat(spsi * cth, cpsi * cphi + sphi * sth * spsi, -cpsi * sphi + sth * spsi * cphi),
        ca.horzcat(-sth, cth * sphi, cth * cphi),
    )


def euler_rate_matrix(phi, theta):
    """J2 = T(Theta): body rates [p q r] -> Euler-angle rates (singular at cos(theta)=0)."""
    cphi, sphi = ca.cos(phi), ca.sin(phi)
    cth, tth = ca.cos(theta), ca.tan(theta)
    return ca.vertcat(
        ca.horzcat(1, sphi * tth, cphi * tth),
        ca.horzcat(0, cphi, -sphi),
        ca.horzcat(0, sphi / cth, cphi / cth),
    )


def euler_rate_matrix_inverse(phi, theta):
    """T^-1(Theta) in closed form: Euler-angle rates -> body rates."""
    cphi, sphi = ca.cos(phi), ca.sin(phi)
    cth, sth = ca.cos(theta), ca.sin(theta)
    return ca.vertcat(
        ca.horzcat(1, 0, -sth),
        ca.horzcat(0, cphi, cth * sphi),
        ca.horzcat(0, -sphi, cth * cphi),
    )


def _blockdiag(a, b):
    return ca.vertcat(ca.horzcat(a, ca.SX.zeros(3, 3)), ca.horzcat(ca.SX.zeros(3, 3), b))


def jacobian(eta):
    """J(eta) of eq. (1), a 6x6 SX."""
    phi, theta, psi = eta[3], eta[4], eta[5]
    return _blockdiag(rotation_matrix(phi, theta, psi), euler_rate_matrix(phi, theta))


def jacobian_inverse(eta):
    """J^-1(eta) = blockdiag(J1^T, T^-1) in closed form (no numeric inverse)."""
    phi, theta, psi = eta[3], eta[4], eta[5]
    return _blockdiag(rotation_matrix(phi, theta, psi).T, euler_rate_matrix_inverse(phi, theta))


def pitch_singularity_margin(eta):
    """cos(theta): how far the attitude is from the Euler singularity (0 = singular)."""
    return ca.cos(eta[4])


def check_pitch(theta: float, where: str = "eta[4] (theta)") -> None:
    """Raise :class:`EulerSingularityError` if |theta| is too close to pi/2."""
    if not np.isfinite(theta) or abs(np.cos(theta)) < np.cos(PITCH_LIMIT):
        raise EulerSingularityError(
            f"{where} = {theta:.6g} rad is at the Euler-angle singularity "
            f"(|cos(theta)| = {abs(np.cos(theta)):.2e} < {np.cos(PITCH_LIMIT):.0e}); "
            "J2(eta) is singular at theta = +-pi/2. Choose a pitch away from +-90 deg."
        )
