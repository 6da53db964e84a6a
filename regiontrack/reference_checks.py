"""Checks of the expressions of t (eta_o(t), S(t)) and z (depth_factor) that cannot step over a pole.

Sampling alone misses a pole or a kink between two samples (``1/(t - 1.2345)``,
``tan(t)``, ``abs(t - c)``).  :func:`first_singularity` samples each expression
and its first derivative on a grid and then refines every interval on which the
cubic Hermite interpolant of (value, derivative) at its ends does not predict the
value at its midpoint: for a smooth function the misfit falls like w^4 as the
interval width w halves, so a few halvings settle it; at a pole or a jump the
misfit never falls and the refinement closes in on the point (to ~1e-10 of the
range).  Run on the derivative (with the second derivative), the same test finds
kinks.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from .expressions import parse_expression
from .kinematics import PITCH_LIMIT

__all__ = ["first_singularity", "expression_problems", "reference_pitch_problems", "depth_range"]

GRID = 2001          # samples over the range
RELATIVE_MISFIT = 1e-6
MAX_LEVELS = 60      # halvings: 65 s / 2000 / 2^60 is far below double resolution
MAX_INTERVALS = 20_000


def _evaluator(entry, name: str):
    """(values, d1, d2) of an expression of ``name`` at an array of points."""
    x = ca.SX.sym(name)
    expr = parse_expression(entry, {name: x})
    d1 = ca.jacobian(expr, x)
    fn = ca.Function("f", [x], [expr, d1, ca.jacobian(d1, x)])

    def evaluate(points: np.ndarray):
        with np.errstate(all="ignore"):
            out = fn.map(points.size)(points)
        return [np.array(v).ravel() for v in out]

    return evaluate


def _refine(evaluate, order: int, a, b, ga, gb, da, db):
    """Where the refinement of (value, derivative) pairs of order ``order`` (0: f, f'; 1: f', f'')
    settles on a point inside (a[0], b[-1]), or None when every interval is consistent."""
    lo, hi = float(a[0]), float(b[-1])
    resolution = 1e-10 * max(hi - lo, 1.0)
    for _ in range(MAX_LEVELS):
        w = b - a
        m = 0.5 * (a + b)
        values = evaluate(m)
        gm, dm = values[order], values[order + 1]
        predicted = 0.5 * (ga + gb) + w * (da - db) / 8.0
        with np.errstate(all="ignore"):
            scale = np.abs(ga) + np.abs(gb) + np.abs(gm) + w * (np.abs(da) + np.abs(db)) + 1e-12
            bad = ~(np.abs(gm - predicted) <= RELATIVE_MISFIT * scale) | ~np.isfinite(dm)
        if not bad.any():
            return None
        if not np.isfinite(gm[bad]).all():
            return float(m[bad][np.argmax(~np.isfinite(gm[bad]))])
        narrow = bad & (w <= resolution)
        # at the ends of the range a one-sided kink (abs(t) at t = 0) does not matter: drop those
        inner = narrow & (np.minimum(m - lo, hi - m) > 1e3 * resolution)
        if inner.any():
            return float(m[inner][0])
        bad &= ~narrow
        if not bad.any():
            return None
        if 2 * bad.sum() > MAX_INTERVALS:
            return None   # varies too fast to judge here; the sampled checks still apply
        a, b = np.r_[a[bad], m[bad]], np.r_[m[bad], b[bad]]
        ga, gb = np.r_[ga[bad], gm[bad]], np.r_[gm[bad], gb[bad]]
        da, db = np.r_[da[bad], dm[bad]], np.r_[dm[bad], db[bad]]
        order_idx = np.argsort(a, kind="stable")
        a, b, ga, gb, da, db = (v[order_idx] for v in (a, b, ga, gb, da, db))
    return None


def first_singularity(entry, lo: float, hi: float, name: str = "t") -> tuple[str, float] | None:
    """('value'|'derivative'|'second derivative'|'singular', where) for the first problem of
    the expression ``entry`` of ``name`` on [lo, hi], else None."""
    evaluate = _evaluator(entry, name)
    points = np.linspace(lo, hi, GRID)
    values = evaluate(points)
    for what, v in zip(("value", "derivative", "second derivative"), values):
        if not np.all(np.isfinite(v)):
            return what, float(points[int(np.argmax(~np.isfinite(v)))])
    for order in (0, 1):
        g, d = values[order], values[order + 1]
        at = _refine(evaluate, order, points[:-1], points[1:], g[:-1], g[1:], d[:-1], d[1:])
        if at is not None:
            return "singular", at
    return None


_WHAT = {
    "value": "the value is not finite",
    "derivative": "its derivative is not finite",
    "second derivative": "its second derivative is not finite",
    "singular": "it has a pole, a jump or a kink",
}


def expression_problems(entries, lo: float, hi: float, key: str, name: str = "t", unit: str = "s",
                        indexed: bool = True) -> list[tuple[str, str]]:
    """One (key path, reason) per expression in ``entries`` that is not smooth on [lo, hi] (keys
    ``key[i]``, or ``key`` for a single expression with ``indexed=False``)."""
    problems = []
    for i, entry in enumerate(entries):
        found = first_singularity(entry, lo, hi, name)
        if found is not None:
            what, at = found
            where = f"{key}[{i}]" if indexed else key
            problems.append((where, f"{_WHAT[what]} at {name} = {at:.6g} {unit} ({entry!r}); it must be "
                                    f"smooth over the whole range {name} = {lo:g}..{hi:g} {unit}"))
    return problems


def reference_pitch_problems(entry, duration: float) -> list[tuple[str, str]]:
    """The reference pitch theta_o(t) must stay away from +-90 deg over the run: (key path, reason)."""
    evaluate = _evaluator(entry, "t")
    times = np.linspace(0.0, duration, 20 * GRID)
    theta = evaluate(times)[0]
    cos = np.cos(theta)
    near = np.abs(cos) < math.cos(PITCH_LIMIT)
    crossed = np.r_[False, cos[:-1] * cos[1:] <= 0]
    hit = near | crossed
    if not hit.any():
        return []
    k = int(np.argmax(hit))
    return [("reference.eta_o[4]", f"the reference pitch reaches +-90 deg (theta_o = {theta[k]:.4g} rad at "
             f"t = {times[k]:.4g} s, {entry!r}), where the Euler-angle kinematics J2(eta) are singular; keep "
             "|theta_o| < pi/2 over the whole run")]


def depth_range(z_reference, z0: float, duration: float, margin: float = 50.0) -> tuple[float, float]:
    """Depths (m) a run may visit: the reference depth over the run and z(0), widened by ``margin``."""
    z = _evaluator(z_reference, "t")(np.linspace(0.0, duration, GRID))[0]
    return float(min(z.min(), z0)) - margin, float(max(z.max(), z0)) + margin
