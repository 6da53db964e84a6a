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

The number systems live in ``_reference_arithmetic.py`` and the time laws in
``_reference_time.py``; their names are re-exported here, so ``import
_reference as ref`` gives the whole oracle.

Nothing here imports the toolkit's controller: only its config parser, its
region objects (to read their data) and its parameter names.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from _reference_arithmetic import (  # benchmarks/ is on sys.path, as for this module
    COMPLEX,
    FLOAT,
    MP_DPS,
    MPMATH,
    Arithmetic,
    compile_sx_function,
    mp_line_derivative,
    to_double_double,
)
from _reference_time import PAPER_TIME_LAWS, ConfigTimeLaw, HandTimeLaw, TimeValues

from regiontrack import regions as rg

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

#: The adapted parameters whose regressor columns ``odin.md`` 4.2 lists, in order.
ODIN_ADAPTED = ["m_T", "I_T", "d_Lt", "d_Qh", "d_Qz", "d_Lr", "d_Qr", "W_minus_B", "zgW_minus_zbB"]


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
        cf, sf = A.cos(eta[3]), A.sin(eta[3])
        ct, st = A.cos(eta[4]), A.sin(eta[4])
        cp, sp = A.cos(eta[5]), A.sin(eta[5])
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
        mask, center = self._data("mask"), self._data("center")
        scale, linear = self._data("scale"), self._data("linear")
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
