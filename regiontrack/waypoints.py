"""The reference eta_o(t) through waypoints: a natural cubic spline, symbolic in times and poses.

Why this interpolant: v_r' (eq. 12) differentiates v_r, which holds eta_o', so the law needs
eta_o'' to exist and be continuous.  The natural cubic spline is the C^2 interpolant of least
curvature (min of the integral of |eta_o''|^2); it has eta_o'' = 0 at the end knots, so
continuing along the end tangents before the first and after the last time keeps eta_o C^2 on
the whole real line.  (A quintic Hermite would need velocities and accelerations at every knot,
which a user rarely has.)  eta_o''' jumps at the knots, which nothing in the law uses.

Everything is a CasADi expression of t *and* of the knot data, so the times and poses can be
runtime parameters (``parameters: [reference.waypoints]``) and AD gives eta_o' and eta_o''.
The second derivatives at the knots come from the tridiagonal system of the spline, solved by
the Thomas algorithm written out symbolically (O(n) operations, no pivoting needed: the
matrix is strictly diagonally dominant for increasing times).
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca

__all__ = ["natural_cubic_spline", "waypoint_reference"]


def _knot_curvatures(times: Sequence, values: Sequence) -> list:
    """Second derivatives M_0..M_n of the natural cubic spline (M_0 = M_n = 0)."""
    n = len(times) - 1
    h = [times[k + 1] - times[k] for k in range(n)]
    if n < 2:
        return [0.0] * (n + 1)
    slope = [(values[k + 1] - values[k]) / h[k] for k in range(n)]
    # rows k = 1..n-1: h[k-1] M[k-1] + 2 (h[k-1] + h[k]) M[k] + h[k] M[k+1] = 6 (slope[k] - slope[k-1])
    diag = [2 * (h[k - 1] + h[k]) for k in range(1, n)]
    rhs = [6 * (slope[k] - slope[k - 1]) for k in range(1, n)]
    lower = [h[k - 1] for k in range(1, n)]
    upper = [h[k] for k in range(1, n)]
    m = n - 1
    c, d = [0.0] * m, [0.0] * m        # forward sweep
    c[0], d[0] = upper[0] / diag[0], rhs[0] / diag[0]
    for i in range(1, m):
        denom = diag[i] - lower[i] * c[i - 1]
        c[i] = upper[i] / denom
        d[i] = (rhs[i] - lower[i] * d[i - 1]) / denom
    inner = [0.0] * m                  # back substitution
    inner[-1] = d[-1]
    for i in range(m - 2, -1, -1):
        inner[i] = d[i] - c[i] * inner[i + 1]
    return [0.0, *inner, 0.0]


def natural_cubic_spline(t, times: Sequence, values: Sequence):
    """The natural cubic spline through (times[k], values[k]) at t, with linear continuation.

    ``t``, ``times`` and ``values`` may be CasADi expressions or numbers; the result is an
    expression of all of them (piecewise, selected with ``if_else``).
    """
    n = len(times) - 1
    M = _knot_curvatures(times, values)
    h = [times[k + 1] - times[k] for k in range(n)]

    def segment(k):
        a, b = times[k + 1] - t, t - times[k]
        return (M[k] * a**3 / (6 * h[k]) + M[k + 1] * b**3 / (6 * h[k])
                + (values[k] / h[k] - M[k] * h[k] / 6) * a + (values[k + 1] / h[k] - M[k + 1] * h[k] / 6) * b)

    start_slope = (values[1] - values[0]) / h[0] - h[0] * (2 * M[0] + M[1]) / 6
    end_slope = (values[n] - values[n - 1]) / h[-1] + h[-1] * (M[n - 1] + 2 * M[n]) / 6
    # right to left: after the end, then segments n-1..0, then before the start
    value = values[n] + end_slope * (t - times[n])
    for k in range(n - 1, -1, -1):
        value = ca.if_else(t < times[k + 1], segment(k), value)
    return ca.if_else(t < times[0], values[0] + start_slope * (t - times[0]), value)


def waypoint_reference(t, times: Sequence, poses: Sequence[Sequence]) -> ca.SX:
    """eta_o(t) (6x1) through ``poses`` (one [x y z phi theta psi] per time)."""
    return ca.vertcat(*[natural_cubic_spline(t, times, [pose[j] for pose in poses]) for j in range(6)])
