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

The reference t -> (eta_o(t), S(t)) is parsed once, by the one reference of eq. (5)
(:func:`regiontrack.reference.reference_expressions`), and each config expression is
judged on the entry of eta_o or S it sets (:func:`reference_problems`), differentiated
twice in t by AD; other expressions (the current's depth factor of z) one by one
(:func:`expression_problems`).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from .expressions import parse_expression
from .kinematics import PITCH_LIMIT
from .reference import reference_expressions

__all__ = ["first_singularity", "expression_problems", "reference_problems", "reference_pitch_problems",
           "depth_range"]

GRID = 2001          # samples over the range
RELATIVE_MISFIT = 1e-6
MAX_LEVELS = 60      # halvings: 65 s / 2000 / 2^60 is far below double resolution
MAX_INTERVALS = 20_000


def _evaluator(entry, name: str):
    """(values, d1, d2) of an expression of ``name`` at an array of points."""
    x = ca.SX.sym(name)
    return _derivatives(x, parse_expression(entry, {name: x}))


def _derivatives(x: ca.SX, expr: ca.SX):
    """evaluate(points) -> [values, d1, d2] of the scalar ``expr`` of the scalar ``x``, each (points,)."""
    d1 = ca.jacobian(expr, x)
    fn = ca.Function("f", [x], [expr, d1, ca.jacobian(d1, x)])

    def evaluate(points: np.ndarray):
        with np.errstate(all="ignore"):
            out = fn.map(points.size)(points)
        return [np.array(v).ravel() for v in out]

    return evaluate


def _reference_entries(reference) -> tuple[ca.SX, list[ca.SX]]:
    """(t, the 6 entries of eta_o(t) and the 36 of S(t) row by row) of the reference of eq. (5)."""
    t = ca.SX.sym("t")
    eta_o, S = reference_expressions(reference, t)
    S = ca.densify(S)
    return t, [eta_o[i] for i in range(6)] + [S[i, j] for i in range(6) for j in range(6)]


def _sample(t: ca.SX, expr: ca.SX, points: np.ndarray) -> np.ndarray:
    """Values of the scalar ``expr`` of ``t`` at ``points``."""
    with np.errstate(all="ignore"):
        return np.array(ca.Function("f", [t], [expr]).map(points.size)(points)).ravel()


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
    return _first_singularity(_evaluator(entry, name), lo, hi)


def _first_singularity(evaluate, lo: float, hi: float) -> tuple[str, float] | None:
    """As :func:`first_singularity`, for an evaluator of one expression (:func:`_derivatives`)."""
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
            problems.append(_problem(f"{key}[{i}]" if indexed else key, entry, found, name, unit, lo, hi))
    return problems


def _problem(where: str, entry, found: tuple[str, float], name: str, unit: str, lo: float, hi: float):
    what, at = found
    return (where, f"{_WHAT[what]} at {name} = {at:.6g} {unit} ({entry!r}); it must be "
                   f"smooth over the whole range {name} = {lo:g}..{hi:g} {unit}")


def reference_problems(reference, duration: float, part: str) -> list[tuple[str, str]]:
    """One (key path, reason) per expression of ``reference.eta_o`` (``part="eta_o"``; none for a
    waypoint path, C^2 by construction) or ``reference.scaling`` (``part="scaling"``: the six of the
    diagonal, or the 36 of the matrix row by row) that is not smooth over the run, judged on the
    entry of eta_o(t) or S(t) it sets."""
    if part == "eta_o":
        entries = [] if reference.eta_o is None else [(f"reference.eta_o[{i}]", e, i)
                                                      for i, e in enumerate(reference.eta_o)]
    elif isinstance(reference.scaling[0], list):
        entries = [(f"reference.scaling[{6 * i + j}]", e, 6 + 6 * i + j)
                   for i, row in enumerate(reference.scaling) for j, e in enumerate(row)]
    else:
        entries = [(f"reference.scaling[{i}]", e, 6 + 7 * i) for i, e in enumerate(reference.scaling)]
    if not entries:
        return []
    t, expressions = _reference_entries(reference)
    problems = []
    for where, entry, k in entries:
        found = _first_singularity(_derivatives(t, expressions[k]), 0.0, duration)
        if found is not None:
            problems.append(_problem(where, entry, found, "t", "s", 0.0, duration))
    return problems


def reference_pitch_problems(reference, duration: float) -> list[tuple[str, str]]:
    """The reference pitch theta_o(t) must stay away from +-90 deg over the run: (key path, reason)."""
    times = np.linspace(0.0, duration, 20 * GRID)
    t, expressions = _reference_entries(reference)
    theta = _sample(t, expressions[4], times)
    cos = np.cos(theta)
    near = np.abs(cos) < math.cos(PITCH_LIMIT)
    crossed = np.r_[False, cos[:-1] * cos[1:] <= 0]
    hit = near | crossed
    if not hit.any():
        return []
    k = int(np.argmax(hit))
    what = repr(reference.eta_o[4]) if reference.eta_o is not None else "the waypoint path"
    return [("reference.eta_o[4]", f"the reference pitch reaches +-90 deg (theta_o = {theta[k]:.4g} rad at "
             f"t = {times[k]:.4g} s, {what}), where the Euler-angle kinematics J2(eta) are singular; keep "
             "|theta_o| < pi/2 over the whole run")]


def depth_range(reference, z0: float, duration: float, margin: float = 50.0) -> tuple[float, float]:
    """Depths (m) a run may visit: the reference depth over the run and z(0), widened by ``margin``."""
    t, expressions = _reference_entries(reference)
    z = _sample(t, expressions[2], np.linspace(0.0, duration, GRID))
    return float(min(z.min(), z0)) - margin, float(max(z.max(), z0)) + margin
