"""Thrusters: layout, allocation by pseudo-inverse, per-thruster saturation, first-order lag.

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
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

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
        |f_j| <= limit_j (N).
    time_constant : float, optional
        First-order lag (s); none: the thrust follows the command instantly.
    """

    B: np.ndarray
    limit: float | Sequence[float] = 60.0
    time_constant: float | None = None
    B_pinv: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        self.B = np.asarray(self.B, dtype=float)
        if self.B.shape[0] != 6 or np.linalg.matrix_rank(self.B) < 6:
            raise ValueError(f"the allocation matrix must be 6 x n of rank 6 (got {self.B.shape}, rank "
                             f"{np.linalg.matrix_rank(self.B)}): some generalised forces are unreachable")
        self.B_pinv = np.linalg.pinv(self.B)
        self.limit = np.broadcast_to(np.asarray(self.limit, dtype=float), (self.n,)).copy()

    @property
    def n(self) -> int:
        return self.B.shape[1]

    @property
    def n_states(self) -> int:
        """Extra states of the closed loop (the thrusts, with a lag)."""
        return self.n if self.time_constant else 0

    def allocate(self, tau) -> ca.SX:
        """f = B_t^+ tau (minimum-norm thrusts, unsaturated)."""
        return ca.DM(self.B_pinv) @ tau

    def saturate(self, f) -> ca.SX:
        """clip(f, -limit, limit)."""
        lim = ca.DM(self.limit)
        return ca.fmin(ca.fmax(f, -lim), lim)

    def command(self, tau) -> ca.SX:
        """The saturated thrust command for a generalised force command."""
        return self.saturate(self.allocate(tau))

    def force(self, f) -> ca.SX:
        """tau = B_t f."""
        return ca.DM(self.B) @ f

    def lag_rate(self, f, f_command) -> ca.SX:
        """f' = (f_cmd - f) / T."""
        return (f_command - f) / float(self.time_constant)
