"""The 6-DOF vehicle model of the paper's eq. (2): M v' + C(v) v + D(v) v + g(eta) = tau.

The model is written in *coefficients*, each an expression of named *physical
parameters* (``m_T``, ``X_u``, ...).  A structure takes one of two forms per part:

- inertia, **lumped**: ``mass`` = the six diagonal entries of M = M_RB + M_A;
  or **general**: ``rigid_body`` (mass m, inertia I_o about the body origin as
  3 diagonal entries or a 3x3 matrix, CG r_g) and ``added_mass`` (6 diagonal
  entries of M_A), M = M_RB + M_A with Fossen's (2011) eq. (3.44)
  M_RB = [[m I, -m S(r_g)], [m S(r_g), I_o]];
- restoring, **lumped**: ``restoring`` = (W-B, x_gW-x_bB, y_gW-y_bB, z_gW-z_bB);
  or **general**: ``hydrostatics`` (weight W, buoyancy B, CB r_b; r_g from
  ``rigid_body``), which gives those four lumps.  Either way g(eta) is Fossen's
  ``gvect``, which depends on W, B, r_g, r_b only through the four lumps.

Damping is diagonal linear + quadratic per axis (``linear_damping``,
``quadratic_damping``); C(v) is Fossen's skew-symmetric ``m2c`` of the total M
(= C_RB(v) + C_A(v), C being linear in M; with r_g != 0 the off-diagonal blocks
of M_RB give the rigid-body coupling terms).  The default structure is ODIN's
lumped model (``shared/research/odin.md`` section 4, preset ``odin``); the
BlueROV2 presets use the general form (:mod:`regiontrack.vehicles`).  Any
subset of the parameters can be adapted; the regressor is derived for it and
its linearity checked (see :mod:`regiontrack.parameters`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from .expressions import parse_expression
from .kinematics import jacobian
from .vehicles import load_preset

__all__ = [
    "ODIN_PARAMETERS",
    "ODIN_STRUCTURE",
    "COEFFICIENT_LENGTHS",
    "GENERAL_PARTS",
    "VehicleModel",
    "physical_problems",
    "resolve_structure",
    "skew",
    "coriolis_matrix",
]

_ODIN = load_preset("odin")

#: ODIN defaults (SI), from the ``odin`` preset (``odin.md`` section 4.1).  Value, unit, meaning.
ODIN_PARAMETERS: dict[str, tuple[float, str, str]] = {
    name: (float(entry["value"]), entry["unit"], entry["meaning"]) for name, entry in _ODIN.parameters.items()
}

#: How the model coefficients are made of the physical parameters (expressions), ODIN's lumped form.
ODIN_STRUCTURE: dict[str, list[str]] = {key: list(_ODIN.structure[key]) for key in
                                        ("mass", "linear_damping", "quadratic_damping", "restoring")}

COEFFICIENT_LENGTHS = {"mass": 6, "linear_damping": 6, "quadratic_damping": 6, "restoring": 4}
#: the general form's parts (each replaces a lumped one: rigid_body + added_mass -> mass,
#: hydrostatics -> restoring)
GENERAL_PARTS = ("rigid_body", "added_mass", "hydrostatics")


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
    """6-DOF model (lumped or general structure, see the module docstring) as CasADi
    expressions of its physical parameters.

    Parameters
    ----------
    parameters : mapping of str to float
        Physical parameter values (SI), e.g. :data:`ODIN_PARAMETERS`.
    structure : mapping, optional
        Coefficient expressions: ``mass``, ``linear_damping``, ``quadratic_damping``,
        ``restoring`` (lists), or the general parts ``rigid_body`` ({mass, inertia,
        center_of_gravity}), ``added_mass`` (list of 6) and ``hydrostatics`` ({weight,
        buoyancy, center_of_buoyancy}) in place of ``mass`` and ``restoring``.  Parts
        left out (or None) default to :data:`ODIN_STRUCTURE`.
    """

    parameters: Mapping[str, float]
    structure: Mapping[str, Any] = field(default_factory=lambda: ODIN_STRUCTURE)

    def __post_init__(self):
        self.parameters = {k: float(v) for k, v in self.parameters.items()}
        self.structure = resolve_structure(self.structure)
        self.parameter_names = list(self.parameters)
        self.parameter_values = np.array([self.parameters[n] for n in self.parameter_names])

    @property
    def general_inertia(self) -> bool:
        """True when M is built from ``rigid_body`` and ``added_mass`` (else the lumped diagonal)."""
        return "rigid_body" in self.structure

    # ----------------------------------------------------------------- coefficients
    def _names(self, p) -> dict:
        return {name: p[i] for i, name in enumerate(self.parameter_names)}

    def coefficients(self, p) -> dict[str, ca.SX]:
        """The list-valued coefficients (``mass``/``added_mass``, damping, ``restoring``) as
        expressions of the parameter vector ``p`` (ordered as :attr:`parameter_names`)."""
        names = self._names(p)
        out = {}
        for key, entries in self.structure.items():
            if key in ("rigid_body", "hydrostatics"):
                continue
            out[key] = ca.vertcat(*[parse_expression(e, names) for e in entries])
        return out

    def _part(self, p, key: str) -> dict[str, ca.SX]:
        names = self._names(p)
        return {k: _expressions(v, names) for k, v in self.structure[key].items()}

    def rigid_body_mass_matrix(self, p):
        """M_RB = [[m I, -m S(r_g)], [m S(r_g), I_o]], Fossen (2011) eq. (3.44) (general form only)."""
        rb = self._part(p, "rigid_body")
        m, inertia, r_g = rb["mass"], rb["inertia"], rb["center_of_gravity"]
        I_o = ca.diag(inertia) if inertia.shape[1] == 1 else inertia
        return ca.vertcat(ca.horzcat(m * ca.SX.eye(3), -m * skew(r_g)), ca.horzcat(m * skew(r_g), I_o))

    def added_mass_matrix(self, p):
        """M_A = diag(added_mass) (general form; zero when ``added_mass`` is left out)."""
        if "added_mass" not in self.structure:
            return ca.SX.zeros(6, 6)
        return ca.diag(self.coefficients(p)["added_mass"])

    def mass_matrix(self, p):
        """M = M_RB + M_A, eq. (2): the lumped diagonal, or the general form's full matrix."""
        if not self.general_inertia:
            return ca.diag(self.coefficients(p)["mass"])
        return ca.sparsify(self.rigid_body_mass_matrix(p) + self.added_mass_matrix(p))

    def damping_matrix(self, p, v):
        """D(v) = diag(d_L,i + d_Q,i |v_i|)."""
        c = self.coefficients(p)
        return ca.diag(c["linear_damping"] + c["quadratic_damping"] * ca.fabs(v))

    def restoring_lumps(self, p):
        """(W-B, x_gW-x_bB, y_gW-y_bB, z_gW-z_bB): given (lumped) or from W, B, r_g, r_b (general)."""
        if "hydrostatics" not in self.structure:
            r = self.coefficients(p)["restoring"]
            return r[0], r[1], r[2], r[3]
        hs = self._part(p, "hydrostatics")
        W, B, r_b = hs["weight"], hs["buoyancy"], hs["center_of_buoyancy"]
        r_g = self._part(p, "rigid_body")["center_of_gravity"]
        return W - B, r_g[0] * W - r_b[0] * B, r_g[1] * W - r_b[1] * B, r_g[2] * W - r_b[2] * B

    def restoring_forces(self, p, eta):
        """g(eta) of Fossen's ``gvect`` with the lumps (W-B), (x_gW-x_bB), (y_gW-y_bB), (z_gW-z_bB)."""
        wb, xw, yw, zw = self.restoring_lumps(p)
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

    def forward_dynamics_in_current(self, p, eta, v, tau, nu_c, nu_c_dot, added_mass=None):
        """(eta', v') in an ocean current, Fossen (2011) eq. (10.1) with the relative velocity.

        M_RB v' + M_A v_r' + C_RB(v) v + C_A(v_r) v_r + D(v_r) v_r + g(eta) = tau,
        v_r = v - nu_c, v_r' = v' - nu_c', eta' = J(eta) v,

        where nu_c is the current in the body frame (6x1, zero angular part), nu_c' its
        rate along the motion, M_A = diag(added_mass) (default: the general structure's
        own M_A) and M_RB = M - M_A.  C_RB and C_A come from Fossen's ``m2c`` applied to
        M_RB and M_A separately; the rigid body sees the absolute velocity, the added mass
        and the damping the velocity relative to the water.  With nu_c = 0 this is
        :meth:`forward_dynamics` (C is linear in M), up to rounding.
        """
        M = self.mass_matrix(p)
        M_A = self.added_mass_matrix(p) if added_mass is None else ca.diag(ca.DM(added_mass))
        M_RB = M - M_A
        v_r = v - nu_c
        rhs = (tau - coriolis_matrix(M_RB, v) @ v - coriolis_matrix(M_A, v_r) @ v_r
               - self.damping_matrix(p, v_r) @ v_r - self.restoring_forces(p, eta) + M_A @ nu_c_dot)
        return jacobian(eta) @ v, ca.solve(M, rhs)


def _expressions(value, names) -> ca.SX:
    """An expression, a list of them (column) or a list of lists (matrix) as SX."""
    if isinstance(value, (list, tuple)):
        if value and isinstance(value[0], (list, tuple)):
            return ca.vertcat(*[ca.horzcat(*[parse_expression(e, names) for e in row]) for row in value])
        return ca.vertcat(*[parse_expression(e, names) for e in value])
    return parse_expression(value, names)


def resolve_structure(structure: Mapping[str, Any]) -> dict:
    """The structure with ODIN's lumped defaults for the parts it leaves out; checks its shape.

    Raises
    ------
    ValueError
        Naming the part: a wrong number of entries, or a lumped and a general part given
        for the same thing (``mass`` with ``rigid_body``, ``restoring`` with ``hydrostatics``).
    """
    given = {k: v for k, v in dict(structure).items() if v is not None}
    unknown = sorted(set(given) - set(COEFFICIENT_LENGTHS) - set(GENERAL_PARTS))
    if unknown:
        raise ValueError(f"vehicle.structure: unknown part(s) {unknown}")
    for lumped, general in (("mass", "rigid_body"), ("restoring", "hydrostatics")):
        if lumped in given and general in given:
            raise ValueError(f"vehicle.structure: give {lumped} (lumped) or {general} (general form), not both")
    for part in ("added_mass", "hydrostatics"):
        if part in given and "rigid_body" not in given:
            raise ValueError(f"vehicle.structure.{part} needs vehicle.structure.rigid_body (general form)")
    out: dict = {}
    for key, length in COEFFICIENT_LENGTHS.items():
        if key == "mass" and "rigid_body" in given or key == "restoring" and "hydrostatics" in given:
            continue
        out[key] = list(given.get(key, ODIN_STRUCTURE[key]))
        if len(out[key]) != length:
            raise ValueError(f"vehicle.structure.{key} needs {length} entries, got {len(out[key])}")
    if "rigid_body" in given:
        rb = dict(given["rigid_body"])
        rb.setdefault("center_of_gravity", [0.0, 0.0, 0.0])
        inertia = rb.get("inertia")
        square = isinstance(inertia, (list, tuple)) and inertia and isinstance(inertia[0], (list, tuple))
        if "mass" not in rb or inertia is None:
            raise ValueError("vehicle.structure.rigid_body needs mass and inertia")
        if not (len(inertia) == 3 and (not square or all(len(row) == 3 for row in inertia))):
            raise ValueError("vehicle.structure.rigid_body.inertia needs 3 entries (diagonal) or a 3x3 matrix")
        if len(rb["center_of_gravity"]) != 3:
            raise ValueError("vehicle.structure.rigid_body.center_of_gravity needs 3 entries")
        out["rigid_body"] = rb
    if "added_mass" in given:
        out["added_mass"] = list(given["added_mass"])
        if len(out["added_mass"]) != 6:
            raise ValueError(f"vehicle.structure.added_mass needs 6 entries, got {len(out['added_mass'])}")
    if "hydrostatics" in given:
        hs = dict(given["hydrostatics"])
        hs.setdefault("center_of_buoyancy", [0.0, 0.0, 0.0])
        if "weight" not in hs or "buoyancy" not in hs or len(hs["center_of_buoyancy"]) != 3:
            raise ValueError("vehicle.structure.hydrostatics needs weight, buoyancy and 3 center_of_buoyancy entries")
        out["hydrostatics"] = hs
    return out


def physical_problems(model: VehicleModel) -> list[str]:
    """What makes the model unphysical at its parameter values (empty if nothing): M not
    symmetric positive definite, a non-positive rigid-body mass, a negative added mass or
    damping coefficient.  (:class:`regiontrack.config.VehicleConfig` reports these for the
    general form.)"""
    p = ca.DM(model.parameter_values)
    problems = []
    M = np.array(ca.evalf(ca.densify(model.mass_matrix(p))))
    if not np.all(np.isfinite(M)):
        return [f"the mass matrix M is not finite at the parameter values: {M.tolist()}"]
    if not np.allclose(M, M.T, rtol=1e-12, atol=1e-12 * np.abs(M).max()):
        problems.append("the mass matrix M = M_RB + M_A is not symmetric (check rigid_body.inertia)")
    elif np.linalg.eigvalsh(0.5 * (M + M.T)).min() <= 0:
        problems.append(f"the mass matrix M = M_RB + M_A is not positive definite (eigenvalues "
                        f"{np.round(np.linalg.eigvalsh(0.5 * (M + M.T)), 6).tolist()})")
    c = {k: np.array(ca.evalf(v)).ravel() for k, v in model.coefficients(p).items()}
    if model.general_inertia:
        m = float(ca.evalf(model._part(p, "rigid_body")["mass"]))
        if not m > 0:
            problems.append(f"rigid_body.mass must be positive, got {m:g}")
        if "added_mass" in c and np.any(c["added_mass"] < 0):
            problems.append(f"added_mass entries must be >= 0 (positive magnitudes), got {c['added_mass'].tolist()}")
    for key in ("linear_damping", "quadratic_damping"):
        if np.any(c[key] < 0):
            problems.append(f"{key} entries must be >= 0 (D(v) dissipates), got {c[key].tolist()}")
    return problems
