"""Adapted parameters and the regressor of eqs. (3) and (16).

Yd(eta, v, v_r, v_r') theta_d + y0 = M v_r' + C(v) v_r + D(v) v_r + g(eta).
Yd is not written by hand: it is the Jacobian of the right side in the
adapted parameters theta_d, which is exact because the right side is linear
in them.  That linearity is checked at build time (the Hessian in theta_d must
be structurally zero); y0 is the part that does not depend on theta_d.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .model import VehicleModel

__all__ = ["DEFAULT_ADAPTED", "NonlinearParametrizationError", "ParameterSplit", "split_parameters", "regressor"]

#: The 9-parameter theta_d of ``odin.md`` section 4.2.
DEFAULT_ADAPTED = ["m_T", "I_T", "d_Lt", "d_Qh", "d_Qz", "d_Lr", "d_Qr", "W_minus_B", "zgW_minus_zbB"]


class NonlinearParametrizationError(ValueError):
    """The dynamics are not linear in the chosen adapted parameters (Property 4 fails)."""


@dataclass
class ParameterSplit:
    """The full parameter vector p as adapted symbols theta plus known constants.

    Attributes
    ----------
    names : list of str
        Adapted parameter names (the order of theta).
    theta : casadi.SX
        Symbols of the adapted parameters.
    full : casadi.SX
        The full parameter vector of :class:`VehicleModel`, with theta inserted.
    true_values : numpy.ndarray
        Plant values of the adapted parameters.
    """

    names: list[str]
    theta: ca.SX
    full: ca.SX
    true_values: np.ndarray


def split_parameters(model: VehicleModel, adapted: Sequence[str]) -> ParameterSplit:
    """Make symbols for the adapted parameters; fix all others at their values."""
    adapted = list(adapted)
    unknown = [n for n in adapted if n not in model.parameters]
    if unknown:
        raise ValueError(
            f"adapted parameter(s) {unknown} are not vehicle parameters (known: {model.parameter_names})"
        )
    if len(set(adapted)) != len(adapted):
        raise ValueError(f"adapted parameters {adapted} name a parameter twice")
    theta = ca.SX.sym("theta", len(adapted))
    entries = []
    for name in model.parameter_names:
        entries.append(theta[adapted.index(name)] if name in adapted else ca.SX(model.parameters[name]))
    full = ca.vertcat(*entries) if entries else ca.SX(0, 1)
    true_values = np.array([model.parameters[n] for n in adapted], dtype=float)
    return ParameterSplit(adapted, theta, full, true_values)


def regressor(expression: ca.SX, split: ParameterSplit) -> tuple[ca.SX, ca.SX]:
    """Yd = d expression / d theta and y0 = expression at theta = 0.

    Raises
    ------
    NonlinearParametrizationError
        If ``expression`` is not linear in theta (its Hessian is not
        structurally zero), naming the parameters involved.
    """
    theta = split.theta
    if theta.numel() == 0:
        return ca.SX(expression.numel(), 0), expression
    Yd = ca.jacobian(expression, theta)
    second = ca.jacobian(ca.vec(Yd), theta)
    if second.nnz() > 0:
        _, cols = second.sparsity().get_triplet()
        involved = sorted({split.names[c] for c in cols})
        raise NonlinearParametrizationError(
            "the dynamics M v_r' + C v_r + D v_r + g are not linear in the adapted parameters "
            f"(nonzero second derivative in {involved}); Property 4 (eq. 3) needs a parametrization "
            "that is linear in theta_d: adapt a lumped coefficient instead of its factors"
        )
    y0 = ca.substitute(expression, theta, ca.DM.zeros(theta.numel()))
    return Yd, y0
