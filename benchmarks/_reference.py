"""Independent re-implementations of the region tracking law for derivative checks.

The toolkit (``regiontrack``) builds eqs. (5)-(18) of Li, Hou & Cheah (ICARCV
2010) as CasADi expressions and takes every derivative by automatic
differentiation.  This module writes the same quantities again, *without*
CasADi's differentiation, so that ``benchmarks/derivatives.py`` can judge the
toolkit's derivatives against something else:

- :class:`RegionTrackingLaw` is one implementation of eqs. (5), (9)-(12) and
  of the ODIN inverse dynamics / regressor (``odin.md`` 3.2-3.4, 4.2), generic
  over the number system (:class:`Arithmetic`):

  * ``FLOAT``   -- NumPy float64: the paper's hand-written formula (12), term
    by term, as a user would code it;
  * ``COMPLEX`` -- NumPy complex128: for complex-step differentiation (the
    positive part max(0, f) and |x| decide their branch on the real part);
  * ``MPMATH``  -- NumPy object arrays of ``mpmath.mpf``: the 50-digit
    reference (``mp.dps = 50``), evaluated exactly from the double inputs.

- :class:`ConfigTimeLaw` evaluates the config's reference eta_o(t) and scaling
  S(t) -- parsed with :func:`regiontrack.expressions.parse_expression` -- and
  their first two time derivatives in any of the three arithmetics, by
  translating the (symbolic) CasADi expression graph into plain Python
  (:func:`compile_sx_function`).  The time derivatives there are *symbolic*
  derivatives of t-only expressions, so their mpmath evaluation is exact; the
  benchmark checks them against :func:`mpmath.diff` anyway.
- :data:`PAPER_TIME_LAWS` are the same eta_o, S and derivatives written out by
  hand for the paper's two simulations (what a user of formula (12) would type).

Nothing here imports the toolkit's controller: only its config parser, its
region objects (to read their data) and its parameter names.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

import casadi as ca
import mpmath as mp
import numpy as np

from regiontrack import regions as rg
from regiontrack.expressions import parse_expression

__all__ = [
    "MP_DPS",
    "Arithmetic",
    "FLOAT",
    "COMPLEX",
    "MPMATH",
    "compile_sx_function",
    "TimeValues",
    "ConfigTimeLaw",
    "HandTimeLaw",
    "PAPER_TIME_LAWS",
    "RegionFunction",
    "region_functions",
    "RegionTrackingLaw",
    "ODIN_ADAPTED",
    "to_double_double",
    "mp_line_derivative",
]

#: Decimal digits of the mpmath reference.
MP_DPS = 50

#: The adapted parameters whose regressor columns ``odin.md`` 4.2 lists, in order.
ODIN_ADAPTED = ["m_T", "I_T", "d_Lt", "d_Qh", "d_Qz", "d_Lr", "d_Qr", "W_minus_B", "zgW_minus_zbB"]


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
        """Normwise relative error of the float64 (CasADi symbolic) eta_o', S' and eta_o'', S'' against mpmath at ``t``."""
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


# --------------------------------------------------------------------------- regions
@dataclass(frozen=True)
class RegionFunction:
    """One region function in the normal form used by every region type here.

    f(d) = sum_j mask_j ((d_j - center_j) / scale_j)^2 + linear . d - (radius^2 + offset)

    with kp its gain and ``limit`` the bounded-gradient cap (inf: the paper's
    quadratic potential, dXi uses max(0, f); else min(max(0, f), limit)).
    """

    mask: tuple
    center: tuple
    scale: tuple
    linear: tuple
    radius: float
    offset: float
    kp: float
    limit: float = math.inf


def _unit(index: Sequence[int], values: Sequence[float], fill: float) -> tuple:
    out = [fill] * 6
    for j, v in zip(index, values):
        out[j] = float(v)
    return tuple(out)


def region_functions(regions: Sequence[rg.Region]) -> list[RegionFunction]:
    """The region functions of the toolkit's region objects, in the toolkit's order.

    Only the data of the objects (indices, widths, centres, gains) is read;
    the functions are written again here.
    """
    out: list[RegionFunction] = []
    for region in regions:
        limits = list(region.limits()) if hasattr(region, "limits") else [math.inf] * region.size
        kps = list(region.gains())
        if isinstance(region, rg.Intersection):
            inner = region_functions(region.regions)
            out += [RegionFunction(**{**f.__dict__, "limit": lim}) for f, lim in zip(inner, limits)]
            continue
        if isinstance(region, rg.Box):
            items = [
                RegionFunction(_unit([j], [1], 0), _unit([j], [c], 0), (1.0,) * 6, (0.0,) * 6, b, 0.0, k, lim)
                for j, b, c, k, lim in zip(region.index, region.half_widths, region.center, kps, limits)
            ]
        elif isinstance(region, (rg.Sphere, rg.Cylinder)):
            n = len(region.index)
            items = [RegionFunction(_unit(region.index, [1] * n, 0), _unit(region.index, region.center, 0),
                                    (1.0,) * 6, (0.0,) * 6, float(region.radius), 0.0, kps[0], limits[0])]
        elif isinstance(region, rg.Ellipsoid):
            n = len(region.index)
            items = [RegionFunction(_unit(region.index, [1] * n, 0), _unit(region.index, region.center, 0),
                                    _unit(region.index, region.semi_axes, 1.0), (0.0,) * 6, 1.0, 0.0, kps[0],
                                    limits[0])]
        elif isinstance(region, rg.DepthBand):
            mid, half = 0.5 * (region.z_min + region.z_max), 0.5 * (region.z_max - region.z_min)
            items = [RegionFunction(_unit([2], [1], 0), _unit([2], [mid], 0), (1.0,) * 6, (0.0,) * 6, half, 0.0,
                                    kps[0], limits[0])]
        elif isinstance(region, rg.HalfSpace):
            items = [RegionFunction((0.0,) * 6, (0.0,) * 6, (1.0,) * 6,
                                    _unit(region.weights, region.weights.values(), 0), 0.0,
                                    float(region.offset), kps[0], limits[0])]
        else:
            raise NotImplementedError(f"no reference implementation for {type(region).__name__}")
        out += items
    return out


# --------------------------------------------------------------------------- the law
def _skew(a, A: Arithmetic) -> np.ndarray:
    return A.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])


def _blockdiag(a: np.ndarray, b: np.ndarray, A: Arithmetic) -> np.ndarray:
    out = A.zeros((6, 6))
    out[:3, :3] = a
    out[3:, 3:] = b
    return out


class RegionTrackingLaw:
    """Eqs. (5), (9)-(12) and the ODIN regressor in one arithmetic.

    Parameters
    ----------
    functions : list of RegionFunction
        The stacked region functions f_i (eq. 4).
    alpha : float
        The gain of eq. (11).
    time_law : ConfigTimeLaw or HandTimeLaw
        Supplies eta_o, S and their first two time derivatives.
    arithmetic : Arithmetic
        ``FLOAT`` (hand formula), ``COMPLEX`` (complex step) or ``MPMATH``
        (reference; call inside ``mp.workdps(MP_DPS)``).
    parameters : mapping of str to float, optional
        Known vehicle parameter values (for the known part y0 of the regressor).
    """

    def __init__(self, functions, alpha, time_law, arithmetic, parameters=None):
        self.A = arithmetic
        self.time_law = time_law
        self.functions = list(functions)
        self._float_data = {
            "mask": np.array([f.mask for f in functions], dtype=float),
            "center": np.array([f.center for f in functions], dtype=float),
            "scale": np.array([f.scale for f in functions], dtype=float),
            "linear": np.array([f.linear for f in functions], dtype=float),
            "radius": np.array([f.radius for f in functions], dtype=float),
            "offset": np.array([f.offset for f in functions], dtype=float),
            "kp": np.array([f.kp for f in functions], dtype=float),
        }
        self.limit = [f.limit for f in functions]
        self.alpha = float(alpha)
        self.parameters = dict(parameters or {})

    # ------------------------------------------------------------ data in this arithmetic
    def _data(self, key: str) -> np.ndarray:
        # converted on every call so that mpmath constants follow the working precision
        return self.A.array(self._float_data[key])

    # ------------------------------------------------------------ kinematics (odin.md 3.5)
    def rotation(self, eta) -> np.ndarray:
        """J1 = Rz(psi) Ry(theta) Rx(phi)."""
        A = self.A
        cf, sf, ct, st, cp, sp = A.cos(eta[3]), A.sin(eta[3]), A.cos(eta[4]), A.sin(eta[4]), A.cos(eta[5]), A.sin(eta[5])
        return A.array([
            [cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st],
            [sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf],
            [-st, ct * sf, ct * cf],
        ])

    def euler_rate(self, eta) -> np.ndarray:
        """J2 = T(Theta) (body rates -> Euler-angle rates)."""
        A = self.A
        cf, sf, ct, tt = A.cos(eta[3]), A.sin(eta[3]), A.cos(eta[4]), A.tan(eta[4])
        return A.array([[1, sf * tt, cf * tt], [0, cf, -sf], [0, sf / ct, cf / ct]])

    def euler_rate_inverse(self, eta) -> np.ndarray:
        """T^-1(Theta) in closed form."""
        A = self.A
        cf, sf, ct, st = A.cos(eta[3]), A.sin(eta[3]), A.cos(eta[4]), A.sin(eta[4])
        return A.array([[1, 0, -st], [0, cf, ct * sf], [0, -sf, ct * cf]])

    def J(self, eta) -> np.ndarray:
        return _blockdiag(self.rotation(eta), self.euler_rate(eta), self.A)

    def J_inv(self, eta) -> np.ndarray:
        return _blockdiag(self.rotation(eta).T, self.euler_rate_inverse(eta), self.A)

    def J_inv_dot(self, eta, v) -> np.ndarray:
        """d/dt J^-1(eta) along eta' = J v: (J1^T)' = -S(nu2) J1^T (as J1' = J1 S(nu2)), T^-1' by hand."""
        A = self.A
        euler_dot = self.euler_rate(eta) @ v[3:]
        fd, td = euler_dot[0], euler_dot[1]
        cf, sf, ct, st = A.cos(eta[3]), A.sin(eta[3]), A.cos(eta[4]), A.sin(eta[4])
        T_inv_dot = A.array([
            [0, 0, -ct * td],
            [0, -sf * fd, -st * td * sf + ct * cf * fd],
            [0, -cf * fd, -st * td * cf - ct * sf * fd],
        ])
        return _blockdiag(-_skew(v[3:], A) @ self.rotation(eta).T, T_inv_dot, A)

    # ------------------------------------------------------------ regions, eqs. (4), (9)-(10)
    def region(self, d) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """f_i(d), df_i/dd (rows) and the Hessian diagonals d^2 f_i/dd^2 (rows)."""
        mask, center, scale, linear = self._data("mask"), self._data("center"), self._data("scale"), self._data("linear")
        level = self._data("radius") ** 2 + self._data("offset")
        r = (d[None, :] - center) / scale
        f = np.sum(mask * r * r, axis=1) + linear @ d - level
        grad = 2 * mask * r / scale + linear
        hess = 2 * mask / (scale * scale)
        return f, grad, hess

    def _active(self, f) -> tuple[np.ndarray, np.ndarray]:
        """min(max(0, f_i), limit_i) and its derivative in f_i (0 or 1), branch on the real part."""
        value, slope = [], []
        for fi, lim in zip(f, self.limit):
            if np.real(fi) <= 0:
                value.append(0 * fi)
                slope.append(0)
            elif np.real(fi) >= lim:
                value.append(0 * fi + lim)
                slope.append(0)
            else:
                value.append(fi)
                slope.append(1)
        return self.A.array(value), self.A.array(slope)

    def scaled_error(self, t, eta) -> np.ndarray:
        """dEtaS = S(t) (eta - eta_o(t)), eq. (5)."""
        tv = self.time_law(t, self.A)
        return tv.S @ (self.A.array(eta) - tv.eta_o)

    def region_error(self, t, eta) -> np.ndarray:
        """dXi = sum_i kp_i max(0, f_i) (df_i/d dEtaS)^T, eq. (10)."""
        f, grad, _ = self.region(self.scaled_error(t, eta))
        value, _ = self._active(f)
        return grad.T @ (self._data("kp") * value)

    # ------------------------------------------------------------ eqs. (11)-(12)
    def reference_velocity(self, t, eta) -> np.ndarray:
        """v_r = J^-1 (eta_o' - S^-1 S' dEta) - alpha J^-1 S^-1 dXi, eq. (11)."""
        A = self.A
        tv = self.time_law(t, A)
        eta = A.array(eta)
        d_eta = eta - tv.eta_o
        S_inv = A.inv(tv.S)
        f, grad, _ = self.region(tv.S @ d_eta)
        value, _ = self._active(f)
        dxi = grad.T @ (self._data("kp") * value)
        J_inv = self.J_inv(eta)
        return J_inv @ (tv.eta_o_dot - S_inv @ tv.S_dot @ d_eta) - self.alpha * J_inv @ S_inv @ dxi

    def derivatives(self, t, eta, v) -> dict[str, np.ndarray]:
        """Formula (12) term by term: v_r, v_r', dXi, dXi' at (t, eta, v).

        v_r' = (J^-1)' A + J^-1 A' with A = eta_o' - S^-1 S' dEta - alpha S^-1 dXi and
        A' = eta_o'' - ((S^-1)' S' + S^-1 S'') dEta - S^-1 S' dEta' - alpha ((S^-1)' dXi + S^-1 dXi'),
        (S^-1)' = -S^-1 S' S^-1, dEta' = J v - eta_o',
        dXi' = sum_i kp_i [ 1(f_i > 0) (grad_i . dEtaS') grad_i + max(0, f_i) H_i dEtaS' ],
        dEtaS' = S' dEta + S dEta'.
        """
        A = self.A
        tv = self.time_law(t, A)
        eta, v = A.array(eta), A.array(v)
        kp = self._data("kp")
        d_eta = eta - tv.eta_o
        d_eta_dot = self.J(eta) @ v - tv.eta_o_dot
        S_inv = A.inv(tv.S)
        S_inv_dot = -S_inv @ tv.S_dot @ S_inv
        d = tv.S @ d_eta
        d_dot = tv.S_dot @ d_eta + tv.S @ d_eta_dot
        f, grad, hess = self.region(d)
        value, slope = self._active(f)
        dxi = grad.T @ (kp * value)
        f_dot = grad @ d_dot
        dxi_dot = grad.T @ (kp * slope * f_dot) + (hess * d_dot[None, :]).T @ (kp * value)
        a = tv.eta_o_dot - S_inv @ tv.S_dot @ d_eta - self.alpha * S_inv @ dxi
        a_dot = (tv.eta_o_ddot - (S_inv_dot @ tv.S_dot + S_inv @ tv.S_ddot) @ d_eta - S_inv @ tv.S_dot @ d_eta_dot
                 - self.alpha * (S_inv_dot @ dxi + S_inv @ dxi_dot))
        J_inv = self.J_inv(eta)
        return {
            "vr": J_inv @ a,
            "vr_dot": self.J_inv_dot(eta, v) @ a + J_inv @ a_dot,
            "dxi": dxi,
            "dxi_dot": dxi_dot,
            "f": f,
            "f_dot": f_dot,
        }

    # ------------------------------------------------------------ ODIN dynamics (odin.md 3.2-3.4, 4.2)
    def inverse_dynamics(self, theta: Mapping[str, object], eta, v, vr, ar) -> np.ndarray:
        """M ar + C(v) vr + D(v) vr + g(eta) for the ODIN structure, C from Fossen's m2c.

        ``theta`` maps adapted parameter names to values (any arithmetic); the
        other parameters are taken from :attr:`parameters`.
        """
        A = self.A
        p = {**{k: A.scalar(val) for k, val in self.parameters.items()}, **theta}
        eta, v, vr, ar = (A.array(x) for x in (eta, v, vr, ar))
        mass = A.array([p["m_T"]] * 3 + [p["I_T"]] * 3)
        lin = A.array([p["d_Lt"]] * 3 + [p["d_Lr"]] * 3)
        quad = A.array([p["d_Qh"], p["d_Qh"], p["d_Qz"], p["d_Qr"], p["d_Qr"], p["d_Qr"]])
        a1, a2 = mass[:3] * v[:3], mass[3:] * v[3:]
        Z = A.zeros((3, 3))
        C = np.block([[Z, -_skew(a1, A)], [-_skew(a1, A), -_skew(a2, A)]])
        D = lin + quad * A.array([A.fabs(x) for x in v])
        cf, sf, ct, st = A.cos(eta[3]), A.sin(eta[3]), A.cos(eta[4]), A.sin(eta[4])
        wb, xw, yw, zw = p["W_minus_B"], p["xgW_minus_xbB"], p["ygW_minus_ybB"], p["zgW_minus_zbB"]
        g = A.array([wb * st, -wb * ct * sf, -wb * ct * cf, -yw * ct * cf + zw * ct * sf, zw * st + xw * ct * cf,
                     -xw * ct * sf - yw * st])
        return mass * ar + C @ vr + D * vr + g

    def regressor(self, eta, v, vr, ar) -> np.ndarray:
        """Yd (6x9) from the column list of ``odin.md`` 4.2, theta_d = :data:`ODIN_ADAPTED`."""
        A = self.A
        eta, v, vr, ar = (A.array(x) for x in (eta, v, vr, ar))
        u, vv, w, p, q, r = v
        ur, vr_, wr, pr, qr, rr = vr
        au = A.fabs
        cf, sf, ct, st = A.cos(eta[3]), A.sin(eta[3]), A.cos(eta[4]), A.sin(eta[4])
        z = 0 * u
        cols = [
            [ar[0] + qr * w - rr * vv, ar[1] + rr * u - pr * w, ar[2] + pr * vv - qr * u,
             vr_ * w - wr * vv, wr * u - ur * w, ur * vv - vr_ * u],
            [z, z, z, ar[3] + qr * r - rr * q, ar[4] + rr * p - pr * r, ar[5] + pr * q - qr * p],
            [ur, vr_, wr, z, z, z],
            [au(u) * ur, au(vv) * vr_, z, z, z, z],
            [z, z, au(w) * wr, z, z, z],
            [z, z, z, pr, qr, rr],
            [z, z, z, au(p) * pr, au(q) * qr, au(r) * rr],
            [st, -ct * sf, -ct * cf, z, z, z],
            [z, z, z, ct * sf, st, z],
        ]
        return A.array(cols).T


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
