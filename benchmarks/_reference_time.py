"""The reference's time laws: eta_o(t), S(t) and their first two time derivatives, independently of the controller.

:class:`ConfigTimeLaw` evaluates a config's reference expressions (parsed with
:func:`regiontrack.expressions.parse_expression`) in float64, complex128 or
mpmath by translating the t-only CasADi graph into plain Python;
:data:`PAPER_TIME_LAWS` are the paper's two simulations written out by hand.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import casadi as ca
import mpmath as mp
import numpy as np
from _reference_arithmetic import (  # benchmarks/ is on sys.path, as for this module
    FLOAT,
    MP_DPS,
    MPMATH,
    MPMATH_NAMESPACE,
    NUMPY_NAMESPACE,
    Arithmetic,
    compile_sx_function,
)

from regiontrack.expressions import parse_expression

__all__ = ["TimeValues", "ConfigTimeLaw", "HandTimeLaw", "PAPER_TIME_LAWS"]


# --------------------------------------------------------------------------- time laws
@dataclass
class TimeValues:
    """eta_o and S with their first two time derivatives at one instant."""

    eta_o: np.ndarray
    eta_o_dot: np.ndarray
    eta_o_ddot: np.ndarray
    S: np.ndarray
    S_dot: np.ndarray
    S_ddot: np.ndarray


class ConfigTimeLaw:
    """eta_o(t), S(t) of a config and their first two time derivatives.

    The config's strings are parsed with the toolkit's parser and the CasADi
    expression graph is translated to plain Python (:func:`compile_sx_function`).

    - In float64 and complex128 the derivatives are CasADi's symbolic
      derivatives of these t-only expressions (what the toolkit uses too);
      note that CasADi folds constants in double (d^2/dt^2 sin(0.1 t) carries
      fl(0.1 * 0.1)).
    - In mpmath they are taken by :func:`mpmath.diffs` of the translated
      *values* at the working precision, so the reference never inherits a
      double-rounded constant.

    Parameters
    ----------
    reference
        ``config.reference`` (``eta_o`` and ``scaling`` expression strings).
    """

    def __init__(self, reference):
        t = ca.SX.sym("t")
        eta_o = [parse_expression(e, {"t": t}) for e in reference.eta_o]
        scaling = reference.scaling
        if isinstance(scaling[0], list):
            S = [[parse_expression(e, {"t": t}) for e in row] for row in scaling]
        else:
            diag = [parse_expression(e, {"t": t}) for e in scaling]
            S = [[diag[i] if i == j else ca.SX(0) for j in range(6)] for i in range(6)]
        entries = ca.vertcat(*eta_o, *[S[i][j] for i in range(6) for j in range(6)])  # S row-major
        first = ca.jacobian(entries, t)
        second = ca.jacobian(first, t)
        values = ca.Function("time_values", [t], [ca.densify(entries)])
        everything = ca.Function("time_law", [t], [ca.densify(ca.vertcat(entries, first, second))])
        self.constant = [bool(entries[k].is_constant()) for k in range(entries.numel())]
        self._numpy_all = compile_sx_function(everything, NUMPY_NAMESPACE)
        self._mp_values = compile_sx_function(values, MPMATH_NAMESPACE)

    @staticmethod
    def _split(flat: Sequence, arithmetic: Arithmetic) -> TimeValues:
        raw = arithmetic.array(list(flat))
        block = [raw[k * 42:(k + 1) * 42] for k in range(3)]
        return TimeValues(block[0][:6], block[1][:6], block[2][:6],
                          block[0][6:].reshape(6, 6), block[1][6:].reshape(6, 6), block[2][6:].reshape(6, 6))

    def __call__(self, t, arithmetic: Arithmetic) -> TimeValues:
        """eta_o, S and their first two time derivatives at ``t`` in ``arithmetic``."""
        if arithmetic is not MPMATH:
            return self._split(self._numpy_all([[t]])[0], arithmetic)
        t = mp.mpf(t)
        values = self._mp_values([[t]])[0]
        first, second = [mp.mpf(0)] * 42, [mp.mpf(0)] * 42
        for k in range(42):
            if not self.constant[k]:
                _, first[k], second[k] = mp.diffs(lambda s, k=k: self._mp_values([[s]])[0][k], t, 2)
        return self._split(list(values) + first + second, MPMATH)

    def float_derivative_error(self, t: float) -> float:
        """Normwise relative error of the float64 (CasADi symbolic) eta_o', S' and eta_o'', S''
        against mpmath at ``t``."""
        got = self(float(t), FLOAT)
        with mp.workdps(MP_DPS):
            ref = self(t, MPMATH)
            worst = 0.0
            for which in ("dot", "ddot"):
                g, r = _flat(got, which), _flat(ref, which)
                num = mp.sqrt(mp.fsum((mp.mpf(float(x)) - y) ** 2 for x, y in zip(g, r)))
                den = mp.sqrt(mp.fsum(y ** 2 for y in r))
                worst = max(worst, float(num / den) if den > mp.mpf(10) ** (-40) else float(num))
        return worst


def _flat(values: TimeValues, which: str) -> list:
    eta, S = (values.eta_o_dot, values.S_dot) if which == "dot" else (values.eta_o_ddot, values.S_ddot)
    return list(eta) + list(S.ravel())


@dataclass(frozen=True)
class HandTimeLaw:
    """eta_o, S and their derivatives written out by hand (float64 only)."""

    name: str
    formula: Callable[[float], TimeValues]

    def __call__(self, t, arithmetic: Arithmetic = FLOAT) -> TimeValues:
        if arithmetic is not FLOAT:
            raise TypeError("the hand-written time laws are float64 only")
        return self.formula(float(t))


def _cube_time_law(t: float) -> TimeValues:
    """Paper sim 1: x_o = 5 + sin(0.1 t), y_o = -2 + cos(0.1 t), z_o = 3 + 0.05 t, S = I."""
    w = 0.1
    s, c = math.sin(w * t), math.cos(w * t)
    z6 = np.zeros((6, 6))
    return TimeValues(
        eta_o=np.array([5 + s, -2 + c, 3 + 0.05 * t, 0, 0, 0]),
        eta_o_dot=np.array([w * c, -w * s, 0.05, 0, 0, 0]),
        eta_o_ddot=np.array([-w * w * s, -w * w * c, 0, 0, 0, 0]),
        S=np.eye(6), S_dot=z6, S_ddot=z6.copy(),
    )


def _pipe_time_law(t: float) -> TimeValues:
    """Paper sim 2: x_o = 5 - 0.1 t, y_o = -2, z_o = 3, S1 = (1 + 0.1 t) I_3, S2 = I."""
    return TimeValues(
        eta_o=np.array([5 - 0.1 * t, -2, 3, 0, 0, 0]),
        eta_o_dot=np.array([-0.1, 0, 0, 0, 0, 0]),
        eta_o_ddot=np.zeros(6),
        S=np.diag([1 + 0.1 * t] * 3 + [1.0] * 3),
        S_dot=np.diag([0.1] * 3 + [0.0] * 3),
        S_ddot=np.zeros((6, 6)),
    )


#: Hand-written time laws of the paper's two simulations, by config name.
PAPER_TIME_LAWS = {
    "paper_cube": HandTimeLaw("paper_cube", _cube_time_law),
    "paper_pipe": HandTimeLaw("paper_pipe", _pipe_time_law),
}
