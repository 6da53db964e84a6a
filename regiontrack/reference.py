"""The reference of eq. (5): t -> (eta_o(t), S(t)), parsed once from the config's ``reference``.

eta_o(t) is the common reference point of every region (the config's six expressions of t,
or a waypoint path, :mod:`regiontrack.waypoints`) and S(t) the scaling of the region error
dEtaS = S(t) (eta - eta_o(t)): six expressions (a diagonal) or a 6 x 6 matrix of them.  The
control law (:mod:`regiontrack.system`), the config's checks of S(t), the plots and the
energy study all use :func:`reference_function` (or its expressions) instead of re-parsing.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .expressions import parse_expression
from .waypoints import waypoint_reference

__all__ = ["reference_expressions", "scaling_expression", "reference_function", "scaling_function",
           "sample_reference", "sample_scaling"]


def scaling_expression(scaling, t: ca.SX) -> ca.SX:
    """S(t) (6 x 6) from ``reference.scaling``: six expressions (the diagonal) or six rows of six."""
    if isinstance(scaling[0], list):
        return ca.vertcat(*[ca.horzcat(*[parse_expression(e, {"t": t}) for e in row]) for row in scaling])
    return ca.diag(ca.vertcat(*[parse_expression(e, {"t": t}) for e in scaling]))


def reference_expressions(reference, t: ca.SX) -> tuple[ca.SX, ca.SX]:
    """(eta_o (6 x 1), S (6 x 6)) as expressions of the symbol ``t`` for a ``reference`` section."""
    if getattr(reference, "waypoints", None) is not None:
        eta_o = waypoint_reference(t, reference.waypoints.times, reference.waypoints.poses)
    else:
        eta_o = ca.vertcat(*[parse_expression(e, {"t": t}) for e in reference.eta_o])
    return eta_o, scaling_expression(reference.scaling, t)


def reference_function(reference) -> ca.Function:
    """``reference``: t -> (eta_o, S), the one Function of the reference of eq. (5)."""
    t = ca.SX.sym("t")
    eta_o, S = reference_expressions(reference, t)
    return ca.Function("reference", [t], [eta_o, ca.densify(S)], ["t"], ["eta_o", "S"])


def sample_reference(reference, t) -> tuple[np.ndarray, np.ndarray]:
    """eta_o(t) (n, 6) and S(t) (n, 6, 6) at the sample times ``t`` (n,)."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    eta_o, S = reference_function(reference).map(len(t))(t)
    return np.array(eta_o).T, np.array(S).reshape(6, len(t), 6).transpose(1, 0, 2)


def scaling_function(scaling) -> ca.Function:
    """``S``: t -> S(t) (6 x 6, dense) from ``reference.scaling`` alone."""
    t = ca.SX.sym("t")
    return ca.Function("S", [t], [ca.densify(scaling_expression(scaling, t))], ["t"], ["S"])


def sample_scaling(scaling, t) -> np.ndarray:
    """S(t) (n, 6, 6) at the sample times ``t`` (n,) from ``reference.scaling`` alone."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    return np.array(scaling_function(scaling).map(len(t))(t)).reshape(6, len(t), 6).transpose(1, 0, 2)
