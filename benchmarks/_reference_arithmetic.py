"""The number systems of the independent reference: float64, complex128 (complex step) and 50-digit mpmath.

:class:`Arithmetic` bundles one number system's scalar functions and array
constructor, so :class:`_reference.RegionTrackingLaw` is written once and
evaluated in any of them; :func:`compile_sx_function` translates a CasADi SX
graph (only the config's t-only reference expressions) into plain Python over
an arithmetic; :func:`to_double_double` and :func:`mp_line_derivative` are the
mpmath helpers the derivative benchmark compares against.

Nothing here imports the toolkit's controller or its derivatives.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import casadi as ca
import mpmath as mp
import numpy as np

__all__ = ["MP_DPS", "Arithmetic", "FLOAT", "COMPLEX", "MPMATH", "NUMPY_NAMESPACE", "MPMATH_NAMESPACE",
           "compile_sx_function", "to_double_double", "mp_line_derivative"]

#: Decimal digits of the mpmath reference.
MP_DPS = 50


# --------------------------------------------------------------------------- arithmetic
def _complex_abs(x):
    """|x| with the branch chosen on the real part: analytic, so complex-step safe."""
    return x if np.real(x) >= 0 else -x


def _complex_fmax(a, b):
    """max(a, b) with the branch chosen on the real parts (complex-step safe)."""
    return a if np.real(a) >= np.real(b) else b


def _complex_fmin(a, b):
    """min(a, b) with the branch chosen on the real parts (complex-step safe)."""
    return a if np.real(a) <= np.real(b) else b


def _mp_array(values) -> np.ndarray:
    """An object array of ``mpf`` (exact conversion of floats)."""
    arr = np.asarray(values, dtype=object)
    return np.frompyfunc(mp.mpf, 1, 1)(arr) if arr.size else arr


def _mp_inv(matrix: np.ndarray) -> np.ndarray:
    return _mp_array(mp.inverse(mp.matrix(matrix.tolist())).tolist())


@dataclass(frozen=True)
class Arithmetic:
    """The scalar functions and array constructor of one number system.

    Attributes
    ----------
    name : str
    array : callable
        Values (nested sequences) -> NumPy array in this arithmetic.
    sin, cos, tan, fabs : callable
        Scalar functions; ``fabs`` decides its branch on the real part.
    inv : callable
        Inverse of a square matrix.
    scalar : callable
        A Python float -> a number of this arithmetic (exact).
    """

    name: str
    array: Callable[[object], np.ndarray]
    sin: Callable
    cos: Callable
    tan: Callable
    fabs: Callable
    inv: Callable[[np.ndarray], np.ndarray]
    scalar: Callable

    def zeros(self, shape) -> np.ndarray:
        return self.array(np.zeros(shape))


FLOAT = Arithmetic("float64", lambda x: np.asarray(x, dtype=float), np.sin, np.cos, np.tan, np.abs, np.linalg.inv,
                   float)
COMPLEX = Arithmetic("complex128", lambda x: np.asarray(x, dtype=complex), np.sin, np.cos, np.tan, _complex_abs,
                     np.linalg.inv, complex)
MPMATH = Arithmetic("mpmath", _mp_array, mp.sin, mp.cos, mp.tan, mp.fabs, _mp_inv, mp.mpf)


def to_double_double(values) -> tuple[np.ndarray, np.ndarray]:
    """Split mpmath values into (hi, lo) float64 arrays with hi + lo ~ value to ~1e-32.

    The error of a double result x against the reference is then formed as
    ``(x - hi) - lo``, without rounding the reference to double first.
    """
    arr = np.asarray(values, dtype=object)
    hi = np.array([float(x) for x in arr.ravel()], dtype=float).reshape(arr.shape)
    lo = np.array([float(x - mp.mpf(h)) for x, h in zip(arr.ravel(), hi.ravel())], dtype=float).reshape(arr.shape)
    return hi, lo


# --------------------------------------------------------------------------- SX -> Python
_UNARY = {
    ca.OP_ASSIGN: "{0}",
    ca.OP_NEG: "(-{0})",
    ca.OP_SQ: "({0} * {0})",
    ca.OP_TWICE: "(2 * {0})",
    ca.OP_INV: "(1 / {0})",
    ca.OP_EXP: "exp({0})",
    ca.OP_LOG: "log({0})",
    ca.OP_SQRT: "sqrt({0})",
    ca.OP_SIN: "sin({0})",
    ca.OP_COS: "cos({0})",
    ca.OP_TAN: "tan({0})",
    ca.OP_TANH: "tanh({0})",
    ca.OP_FABS: "fabs({0})",
}
_BINARY = {
    ca.OP_ADD: "({0} + {1})",
    ca.OP_SUB: "({0} - {1})",
    ca.OP_MUL: "({0} * {1})",
    ca.OP_DIV: "({0} / {1})",
    ca.OP_POW: "({0} ** {1})",
    ca.OP_CONSTPOW: "({0} ** {1})",
    ca.OP_FMAX: "fmax({0}, {1})",
    ca.OP_FMIN: "fmin({0}, {1})",
}

NUMPY_NAMESPACE = dict(exp=np.exp, log=np.log, sqrt=np.sqrt, sin=np.sin, cos=np.cos, tan=np.tan, tanh=np.tanh,
                       fabs=_complex_abs, fmax=_complex_fmax, fmin=_complex_fmin, const=float, zero=0.0)
MPMATH_NAMESPACE = dict(exp=mp.exp, log=mp.log, sqrt=mp.sqrt, sin=mp.sin, cos=mp.cos, tan=mp.tan, tanh=mp.tanh,
                        fabs=mp.fabs, fmax=max, fmin=min, const=mp.mpf, zero=mp.mpf(0))


def compile_sx_function(fn: ca.Function, namespace: Mapping[str, object]) -> Callable:
    """Translate an SX Function into a plain Python function over any arithmetic.

    Parameters
    ----------
    fn : casadi.Function
        An SX function with dense outputs, built from the whitelisted
        operations of :mod:`regiontrack.expressions`.
    namespace : mapping
        The scalar functions (``sin``, ``fmax`` ...), ``const`` (float -> number)
        and ``zero`` of the target arithmetic, e.g. :data:`MPMATH_NAMESPACE`.

    Returns
    -------
    callable
        ``g(inputs) -> list of output lists``; ``inputs`` is a sequence with one
        sequence of nonzeros per input of ``fn``.
    """
    for i in range(fn.n_out()):
        if not fn.sparsity_out(i).is_dense():
            raise ValueError(f"output {i} of {fn.name()} is sparse; densify it first")
    sizes = ", ".join(f"[zero] * {fn.nnz_out(i)}" for i in range(fn.n_out()))
    lines = ["def generated(args):", f"    out = [{sizes}]"]
    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        o = fn.instruction_output(k)
        i = fn.instruction_input(k)
        if op == ca.OP_CONST:
            lines.append(f"    w{o[0]} = const({fn.instruction_constant(k)!r})")
        elif op == ca.OP_INPUT:
            lines.append(f"    w{o[0]} = args[{i[0]}][{i[1]}]")
        elif op == ca.OP_OUTPUT:
            lines.append(f"    out[{o[0]}][{o[1]}] = w{i[0]}")
        elif op in _UNARY:
            lines.append(f"    w{o[0]} = " + _UNARY[op].format(f"w{i[0]}"))
        elif op in _BINARY:
            lines.append(f"    w{o[0]} = " + _BINARY[op].format(f"w{i[0]}", f"w{i[1]}"))
        else:
            raise NotImplementedError(f"CasADi operation {op} is not translated")
    lines.append("    return out")
    scope = dict(namespace)
    exec(compile("\n".join(lines), f"<sx:{fn.name()}>", "exec"), scope)  # our own generated code only
    return scope["generated"]


# --------------------------------------------------------------------------- mpmath helpers
def mp_line_derivative(fun: Callable, t, eta, direction) -> np.ndarray:
    """d/dh fun(t + h, eta + h direction) at h = 0 by :func:`mpmath.diff` (per component, cached)."""
    cache: dict = {}

    def g(h):
        key = (h, mp.mp.prec)
        if key not in cache:
            cache[key] = fun(t + h, eta + h * direction)
        return cache[key]

    n = len(g(mp.mpf(0)))
    return MPMATH.array([mp.diff(lambda h, k=k: g(h)[k], 0) for k in range(n)])
