"""Thrusters: layout, allocation (pseudo-inverse or saturation-aware), per-thruster asymmetric
saturation, dead band, first-order lag.

A thruster j at position r_j (body frame, m) pushing along the unit vector d_j
contributes the column [d_j; r_j x d_j] of the 6 x n allocation matrix B_t, and
tau = B_t f for the thrust vector f (N).  ODIN's default layout
(``odin.md`` 4.1, a proposal, not published data) has four horizontal
thrusters on the equator at azimuths 45, 135, 225, 315 deg pushing
tangentially and four vertical ones at 0, 90, 180, 270 deg pushing along +z,
all at the lever arm R_t = 0.40 m; its B_t is the 6 x 8 matrix of odin.md.

The plant receives what the thrusters can produce:

    f_cmd = clip(B_t^+ tau_cmd, -f_max, f_max)        (minimum-norm allocation, then saturation)
    tau   = B_t f                                      f = f_cmd, or with a lag T:  f' = (f_cmd - f) / T

The clip is ``fmin``/``fmax`` (no smoothing), so an unsaturated command is
reproduced exactly: B_t B_t^+ tau = tau since B_t has full row rank.  With a
lag, f is part of the state (appended after theta_hat); it starts at 0 and
stays within the limits because the lag is a convex combination of f and a
clipped command.

Limits may be asymmetric per thruster, -reverse_limit_j <= f_j <= limit_j (a T200 at
16 V pushes about +50 N forward and -40 N in reverse).  A dead band delta_j models the
ESC's zero-thrust band around the neutral command: the thruster produces
f - clip(f, -delta, delta) (nothing for |f| <= delta, continuous outside).

An optional thrust curve F(u) = sum_k c_k u^k (thrust in N for the normalised ESC
command u in [-1, 1]) models the thruster's static map.  Compensated (the default),
the command is u = F^-1(f), found by 40 bisection steps on [-1, 1] (a CasADi
expression; a root exists because the limits lie within [F(-1), F(1)], so F(u) = f to
2^-40 of the command range); uncompensated, the command is the linear guess
u = f / F(1) (f >= 0) or f / -F(-1) and the thruster makes F(u), an actuator
nonlinearity the controller does not know.

Saturation-aware allocation (``allocation: saturation_aware``) solves the box-bounded
weighted least-squares problem

    min_f  1/2 (B_t f - tau)' (B_t B_t')^-1 (B_t f - tau)   s.t.  lower <= f <= upper

by a fixed number K of projected-gradient steps, so that it is a CasADi expression
(a solver call such as scipy's lsq_linear cannot run inside the compiled loop).  In
the metric (B_t B_t')^-1 the Hessian B_t^+ B_t is an orthogonal projector: its
largest eigenvalue is 1, the step 1/L = 1 is exact, and a step is

    f_{k+1} = clip(f_k + B_t^+ (tau - B_t f_k)),   f_0 = B_t^+ tau,

i.e. alternating projections onto {B_t f = tau} and the box.  The first step is
today's pseudo-inverse + clip; every further step can only lower the objective (a
projected-gradient step with step 1/L is monotone), and the null space of B_t is used
to pull saturated thrusters back while others take over.  When B_t^+ tau is within
the bounds it is returned unchanged (bit for bit the pseudo-inverse).  With K = 20, on
random saturating demands for the BlueROV2 Heavy layout, the objective is within 1e-4 of
scipy's ``lsq_linear`` optimum, measured as a fraction of what it gains over
pseudo-inverse + clip (median 1e-13; tests/test_allocation.py).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

__all__ = ["odin_layout", "allocation_matrix", "ThrusterModel"]


def odin_layout(lever_arm: float = 0.40) -> tuple[np.ndarray, np.ndarray]:
    """(positions, directions), each 8 x 3, of ODIN's thrusters (odin.md 4.1)."""
    positions, directions = [], []
    for azimuth in np.deg2rad([45.0, 135.0, 225.0, 315.0]):       # horizontal 1-4
        positions.append(lever_arm * np.array([np.cos(azimuth), np.sin(azimuth), 0.0]))
        directions.append(np.array([-np.sin(azimuth), np.cos(azimuth), 0.0]))
    for azimuth in np.deg2rad([0.0, 90.0, 180.0, 270.0]):          # vertical 5-8
        positions.append(lever_arm * np.array([np.cos(azimuth), np.sin(azimuth), 0.0]))
        directions.append(np.array([0.0, 0.0, 1.0]))
    return np.array(positions), np.array(directions)


def allocation_matrix(positions, directions) -> np.ndarray:
    """B_t (6 x n): column j is [d_j; r_j x d_j] with d_j normalised."""
    positions = np.asarray(positions, dtype=float)
    directions = np.asarray(directions, dtype=float)
    if positions.shape != directions.shape or positions.ndim != 2 or positions.shape[1] != 3:
        raise ValueError("positions and directions must both be n x 3")
    norms = np.linalg.norm(directions, axis=1)
    if np.any(norms == 0):
        raise ValueError("a thruster direction is zero")
    d = directions / norms[:, None]
    return np.vstack([d.T, np.cross(positions, d).T])


@dataclass
class ThrusterModel:
    """The thrusters as CasADi expressions.

    Parameters
    ----------
    B : (6, n) array
        Allocation matrix; must have rank 6 (every generalised force reachable).
    limit : float or n floats
        f_j <= limit_j (N), and f_j >= -limit_j unless ``reverse_limit`` is given.
    time_constant : float, optional
        First-order lag (s); none: the thrust follows the command instantly.
    reverse_limit : float or n floats, optional
        f_j >= -reverse_limit_j (N); default: ``limit`` (symmetric).
    dead_band : float or n floats, optional
        Thrust magnitude (N) of the ESC dead band; default none.
    allocation : {"pseudo_inverse", "saturation_aware"}
        B_t^+ tau then clip, or the bounded least squares of the module docstring.
    iterations : int
        Projected-gradient steps of ``saturation_aware``.
    """

    B: np.ndarray
    limit: float | Sequence[float] = 60.0
    time_constant: float | None = None
    reverse_limit: float | Sequence[float] | None = None
    dead_band: float | Sequence[float] | None = None
    allocation: str = "pseudo_inverse"
    iterations: int = 20
    thrust_curve: Sequence[float] | None = None
    curve_compensated: bool = True
    B_pinv: np.ndarray = field(init=False, repr=False)

    #: bisection steps of the thrust-curve inversion
    CURVE_STEPS = 40

    def __post_init__(self):
        self.B = np.asarray(self.B, dtype=float)
        if self.B.shape[0] != 6 or np.linalg.matrix_rank(self.B) < 6:
            raise ValueError(f"the allocation matrix must be 6 x n of rank 6 (got {self.B.shape}, rank "
                             f"{np.linalg.matrix_rank(self.B)}): some generalised forces are unreachable")
        if self.allocation not in ("pseudo_inverse", "saturation_aware"):
            raise ValueError(f"unknown allocation {self.allocation!r}")
        self.B_pinv = np.linalg.pinv(self.B)
        self.limit = self._per_thruster(self.limit)
        self.symmetric = self.reverse_limit is None
        self.reverse_limit = self.limit.copy() if self.symmetric else self._per_thruster(self.reverse_limit)
        self.dead_band = None if self.dead_band is None else self._per_thruster(self.dead_band)
        if self.thrust_curve is not None:
            self.thrust_curve = [float(c) for c in self.thrust_curve]
            top, bottom = self.curve(1.0), self.curve(-1.0)
            if np.any(self.upper > top) or np.any(self.lower < bottom):
                raise ValueError(f"the thrust limits exceed what the thrust curve reaches at full command "
                                 f"[F(-1), F(1)] = [{bottom:.4g}, {top:.4g}] N")

    def curve(self, u):
        """F(u) = sum_k c_k u^k, k = 1..K (N)."""
        return sum(c * u ** (k + 1) for k, c in enumerate(self.thrust_curve))

    def curve_command(self, f) -> ca.SX | ca.DM:
        """The normalised command u for a thrust f: F^-1(f) by bisection (compensated) or the
        linear guess f / F(+-1) (uncompensated)."""
        top, bottom = self.curve(1.0), self.curve(-1.0)
        if not self.curve_compensated:
            return ca.if_else(f >= 0, f / top, f / -bottom)
        lo, hi = -ca.DM.ones(self.n), ca.DM.ones(self.n)
        for _ in range(self.CURVE_STEPS):
            mid = 0.5 * (lo + hi)
            below = self.curve(mid) < f
            lo, hi = ca.if_else(below, mid, lo), ca.if_else(below, hi, mid)
        return 0.5 * (lo + hi)

    def _per_thruster(self, value) -> np.ndarray:
        return np.broadcast_to(np.asarray(value, dtype=float), (self.n,)).copy()

    @property
    def n(self) -> int:
        return self.B.shape[1]

    @property
    def lower(self) -> np.ndarray:
        """-reverse_limit (N)."""
        return -np.asarray(self.reverse_limit, dtype=float)

    @property
    def upper(self) -> np.ndarray:
        """limit (N)."""
        return np.asarray(self.limit, dtype=float)

    @property
    def n_states(self) -> int:
        """Extra states of the closed loop (the thrusts, with a lag)."""
        return self.n if self.time_constant else 0

    def allocate(self, tau) -> ca.SX:
        """f = B_t^+ tau (minimum-norm thrusts, unsaturated)."""
        return ca.DM(self.B_pinv) @ tau

    def saturate(self, f) -> ca.SX:
        """clip(f, lower, upper)."""
        if self.symmetric:
            lim = ca.DM(self.limit)
            return ca.fmin(ca.fmax(f, -lim), lim)
        return ca.fmin(ca.fmax(f, ca.DM(self.lower)), ca.DM(self.upper))

    def allocate_within_bounds(self, tau, demand=None) -> ca.SX:
        """Saturation-aware allocation: K projected-gradient steps on the bounded weighted least
        squares of the module docstring; B_t^+ tau itself when that is within the bounds.
        ``demand`` is B_t^+ tau if already built."""
        B, B_pinv = ca.DM(self.B), ca.DM(self.B_pinv)
        f0 = self.allocate(tau) if demand is None else demand
        f = self.saturate(f0)
        for _ in range(self.iterations - 1):
            f = self.saturate(f + B_pinv @ (tau - B @ f))
        inside = ca.logic_and(ca.mmin(f0 - ca.DM(self.lower)) >= 0, ca.mmin(ca.DM(self.upper) - f0) >= 0)
        return ca.if_else(inside, f0, f)

    def command(self, tau, demand=None) -> ca.SX:
        """The thrust command (within the limits) for a generalised force command; ``demand``
        is B_t^+ tau if already built (shared, not rebuilt)."""
        demand = self.allocate(tau) if demand is None else demand
        if self.allocation == "saturation_aware":
            return self.allocate_within_bounds(tau, demand)
        return self.saturate(demand)

    def produced(self, f_command) -> ca.SX:
        """What the thrusters make of a command: through the thrust curve F(u(f)) if there is
        one, then the dead band removed (f - clip(f, -delta, delta))."""
        if self.thrust_curve is not None:
            f_command = self.curve(self.curve_command(f_command))
        if self.dead_band is None:
            return f_command
        delta = ca.DM(self.dead_band)
        return f_command - ca.fmin(ca.fmax(f_command, -delta), delta)

    def force(self, f) -> ca.SX:
        """tau = B_t f."""
        return ca.DM(self.B) @ f

    def lag_rate(self, f, f_command) -> ca.SX:
        """f' = (f_cmd - f) / T."""
        if self.time_constant is None:
            raise ValueError("these thrusters have no lag (time_constant is None)")
        return (f_command - f) / float(self.time_constant)
