"""The ODIN vehicle model of the paper's eq. (2): M v' + C(v) v + D(v) v + g(eta) = tau.

The model is written in *coefficients* (the diagonal of M, linear and quadratic
damping per axis, four lumped restoring terms), and each coefficient is an
expression of named *physical parameters* (``m_T``, ``d_Lt``, ...).  The
default structure is the ODIN model of ``shared/research/odin.md`` section 4:
a sphere with isotropic translational mass and rotational inertia, diagonal
linear + quadratic damping with a separate heave drag, and its CG below its CB.
A config can rename or re-lump the parameters with its own expressions
(``mass: ["m + m_A", ...]``); the regressor is derived for whatever set is
adapted (see :mod:`regiontrack.parameters`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

import casadi as ca
import numpy as np

from .expressions import parse_expression
from .kinematics import jacobian

__all__ = [
    "ODIN_PARAMETERS",
    "ODIN_STRUCTURE",
    "COEFFICIENT_LENGTHS",
    "VehicleModel",
    "skew",
    "coriolis_matrix",
]

#: ODIN defaults (SI), from ``odin.md`` section 4.1.  Value, unit, meaning.
ODIN_PARAMETERS: dict[str, tuple[float, str, str]] = {
    "m_T": (190.46, "kg", "rigid-body mass 125 kg + added mass 65.46 kg, each translational axis"),
    "I_T": (6.20, "kg m^2", "rigid-body inertia 0.5 m a^2 (+ 0 added), each rotational axis"),
    "d_Lt": (25.0, "N s/m", "linear translational damping -X_u = -Y_v = -Z_w"),
    "d_Qh": (94.0, "N s^2/m^2", "quadratic surge/sway damping, 1/2 rho C_d pi a^2 with C_d = 0.6"),
    "d_Qz": (125.0, "N s^2/m^2", "quadratic heave damping, C_d = 0.8"),
    "d_Lr": (5.0, "N m s/rad", "linear rotational damping -K_p = -M_q = -N_r"),
    "d_Qr": (3.0, "N m s^2/rad^2", "quadratic rotational damping"),
    "W_minus_B": (-9.81, "N", "net weight W - B (1 kgf positively buoyant)"),
    "xgW_minus_xbB": (0.0, "N m", "x_g W - x_b B"),
    "ygW_minus_ybB": (0.0, "N m", "y_g W - y_b B"),
    "zgW_minus_zbB": (61.31, "N m", "z_g W - z_b B, righting moment (z_g = 0.05 m below CB)"),
}

#: How the model coefficients are made of the physical parameters (expressions).
ODIN_STRUCTURE: dict[str, list[str]] = {
    "mass": ["m_T", "m_T", "m_T", "I_T", "I_T", "I_T"],
    "linear_damping": ["d_Lt", "d_Lt", "d_Lt", "d_Lr", "d_Lr", "d_Lr"],
    "quadratic_damping": ["d_Qh", "d_Qh", "d_Qz", "d_Qr", "d_Qr", "d_Qr"],
    "restoring": ["W_minus_B", "xgW_minus_xbB", "ygW_minus_ybB", "zgW_minus_zbB"],
}

COEFFICIENT_LENGTHS = {"mass": 6, "linear_damping": 6, "quadratic_damping": 6, "restoring": 4}


def skew(a):
    """S(a) with S(a) b = a x b."""
    return ca.vertcat(
        ca.horzcat(0, -a[2], a[1]),
        ca.horzcat(a[2], 0, -a[0]),
        ca.horzcat(-a[1], a[0], 0),
    )


def coriolis_matrix(M, v):
    """C(v) in the skew-symmetric form of Fossen's ``m2c`` (C = -C^T for every v).

    With M = [[M11, M12], [M21, M22]] (symmetrised), a1 = M11 v1 + M12 v2 and
    a2 = M21 v1 + M22 v2: C = [[0, -S(a1)], [-S(a1), -S(a2)]].
    """
    M = 0.5 * (M + M.T)
    v1, v2 = v[0:3], v[3:6]
    a1 = M[0:3, 0:3] @ v1 + M[0:3, 3:6] @ v2
    a2 = M[3:6, 0:3] @ v1 + M[3:6, 3:6] @ v2
    S1, S2 = skew(a1), skew(a2)
    Z = ca.SX.zeros(3, 3)
    return ca.vertcat(ca.horzcat(Z, -S1), ca.horzcat(-S1, -S2))


@dataclass
class VehicleModel:
    """ODIN-structured 6-DOF model as CasADi expressions of its physical parameters.

    Parameters
    ----------
    parameters : mapping of str to float
        Physical parameter values (SI), e.g. :data:`ODIN_PARAMETERS`.
    structure : mapping of str to list of str, optional
        Coefficient expressions; defaults to :data:`ODIN_STRUCTURE`.
    """

    parameters: Mapping[str, float]
    structure: Mapping[str, Sequence[str | float]] = field(default_factory=lambda: ODIN_STRUCTURE)

    def __post_init__(self):
        self.parameters = {k: float(v) for k, v in self.parameters.items()}
        merged = dict(ODIN_STRUCTURE)
        merged.update({k: list(v) for k, v in self.structure.items()})
        self.structure = merged
        for key, length in COEFFICIENT_LENGTHS.items():
            if len(self.structure[key]) != length:
                raise ValueError(f"vehicle.structure.{key} needs {length} entries, got {len(self.structure[key])}")
        self.parameter_names = list(self.parameters)
        self.parameter_values = np.array([self.parameters[n] for n in self.parameter_names])

    # ----------------------------------------------------------------- coefficients
    def coefficients(self, p) -> dict[str, ca.SX]:
        """Model coefficients as expressions of the parameter vector ``p`` (ordered as
        :attr:`parameter_names`)."""
        names = {name: p[i] for i, name in enumerate(self.parameter_names)}
        out = {}
        for key, entries in self.structure.items():
            out[key] = ca.vertcat(*[parse_expression(e, names) for e in entries])
        return out

    def mass_matrix(self, p):
        """M = M_RB + M_A (diagonal here), eq. (2)."""
        return ca.diag(self.coefficients(p)["mass"])

    def damping_matrix(self, p, v):
        """D(v) = diag(d_L,i + d_Q,i |v_i|)."""
        c = self.coefficients(p)
        return ca.diag(c["linear_damping"] + c["quadratic_damping"] * ca.fabs(v))

    def restoring_forces(self, p, eta):
        """g(eta) of Fossen's ``gvect`` with the lumps (W-B), (x_gW-x_bB), (y_gW-y_bB), (z_gW-z_bB)."""
        r = self.coefficients(p)["restoring"]
        wb, xw, yw, zw = r[0], r[1], r[2], r[3]
        phi, theta = eta[3], eta[4]
        sphi, cphi, sth, cth = ca.sin(phi), ca.cos(phi), ca.sin(theta), ca.cos(theta)
        return ca.vertcat(
            wb * sth,
            -wb * cth * sphi,
            -wb * cth * cphi,
            -yw * cth * cphi + zw * cth * sphi,
            zw * sth + xw * cth * cphi,
            -xw * cth * sphi - yw * sth,
        )

    def coriolis_matrix(self, p, v):
        """C(v), skew-symmetric (C = C_RB + C_A from the total M)."""
        return coriolis_matrix(self.mass_matrix(p), v)

    def inverse_dynamics(self, p, eta, v, v_r, a_r):
        """M a_r + C(v) v_r + D(v) v_r + g(eta): left side of eq. (16) (and of (2) with v_r = v)."""
        return (
            self.mass_matrix(p) @ a_r
            + self.coriolis_matrix(p, v) @ v_r
            + self.damping_matrix(p, v) @ v_r
            + self.restoring_forces(p, eta)
        )

    def forward_dynamics(self, p, eta, v, tau):
        """(eta', v') from eqs. (1)-(2): eta' = J v, v' = M^-1 (tau - C v - D v - g)."""
        M = self.mass_matrix(p)
        rhs = tau - self.coriolis_matrix(p, v) @ v - self.damping_matrix(p, v) @ v - self.restoring_forces(p, eta)
        return jacobian(eta) @ v, ca.solve(M, rhs)

    def forward_dynamics_in_current(self, p, eta, v, tau, nu_c, nu_c_dot, added_mass):
        """(eta', v') in an ocean current, Fossen (2011) eq. (10.1) with the relative velocity.

        M_RB v' + M_A v_r' + C_RB(v) v + C_A(v_r) v_r + D(v_r) v_r + g(eta) = tau,
        v_r = v - nu_c, v_r' = v' - nu_c', eta' = J(eta) v,

        where nu_c is the current in the body frame (6x1, zero angular part), nu_c' its
        rate along the motion, M_A = diag(added_mass) and M_RB = M - M_A.  C_RB and
        C_A come from Fossen's ``m2c`` applied to M_RB and M_A separately; the rigid
        body sees the absolute velocity, the added mass and the damping the velocity
        relative to the water.  With nu_c = 0 this is :meth:`forward_dynamics` (C is
        linear in M), up to rounding.
        """
        M = self.mass_matrix(p)
        M_A = ca.diag(ca.DM(added_mass))
        M_RB = M - M_A
        v_r = v - nu_c
        rhs = (tau - coriolis_matrix(M_RB, v) @ v - coriolis_matrix(M_A, v_r) @ v_r
               - self.damping_matrix(p, v_r) @ v_r - self.restoring_forces(p, eta) + M_A @ nu_c_dot)
        return jacobian(eta) @ v, ca.solve(M, rhs)
