"""Ocean current: a constant earth-frame part plus a seeded first-order Gauss-Markov part.

The current is a velocity field of the water in the earth frame (NED),

    v_c(t, z) = factor(z) * (v_const + b(t)),

with ``factor(z)`` an optional expression of the depth (default 1) and b(t) a
first-order Gauss-Markov process per axis (Fossen 2011, sec. 8.3):
b' = -b / T + w, stationary standard deviation sigma.

How the stochastic part reaches the compiled rollout
----------------------------------------------------
b(t) is generated once, in NumPy, from the seed: the exact discretisation

    b_{k+1} = phi b_k + sigma sqrt(1 - phi^2) n_k,   phi = exp(-dt / T),  n_k ~ N(0, 1),

on the grid t_k = k * sample_time (b_0 drawn from the stationary law), so the
samples have exactly the Gauss-Markov statistics whatever the grid.  Between
grid points the current is linear in t.  The table is embedded in the
closed-loop expression as a CasADi ``linear`` interpolant of t, so the current
is a *deterministic, seeded, piecewise-linear function of t*: ``closed_loop(t, x)``
keeps its signature, the generated C contains the table, an RK4 chunk is still
one call into C, CVODES works unchanged, and the same seed gives the same
C source (a cache hit) and bit-for-bit the same run.  The cost is one compile
per realisation (about a second).  ``sample_time`` should be a multiple of the
RK4 step so that the kinks of the interpolation fall on step boundaries.

What the plant uses: the body-frame current nu_c = [J1(eta)^T v_c(t, z); 0]
(irrotational water, no angular current) and its rate of change along the
vehicle's motion, nu_c' = d nu_c / d eta * J(eta) nu (the rotation of the
body frame through the current and, with a depth profile, the vertical
shear).  The explicit time derivative of the current is neglected (Fossen's
slowly-varying-current assumption): the Gauss-Markov sample paths are not
differentiable, and the slope of their interpolation is an artifact of the
grid.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .expressions import parse_expression
from .kinematics import jacobian, rotation_matrix

__all__ = ["GaussMarkov", "CurrentModel", "gauss_markov_samples"]


def gauss_markov_samples(sigma: Sequence[float], time_constant: float, sample_time: float,
                         n: int, seed: int) -> np.ndarray:
    """(n, 3) samples of a stationary first-order Gauss-Markov process on t_k = k * sample_time.

    Exact discretisation (no Euler error); the first sample is drawn from the
    stationary law N(0, sigma^2).  Reproducible: the same arguments give the
    same array, bit for bit (NumPy's PCG64 generator via ``default_rng(seed)``).
    """
    std = np.broadcast_to(np.asarray(sigma, dtype=float), (3,))
    rng = np.random.default_rng(seed)
    noise = rng.standard_normal((n, 3))
    phi = np.exp(-sample_time / time_constant)
    gain = np.sqrt(1.0 - phi * phi)
    out = np.empty((n, 3))
    out[0] = std * noise[0]
    for k in range(1, n):
        out[k] = phi * out[k - 1] + std * gain * noise[k]
    return out


@dataclass
class GaussMarkov:
    """The stochastic part: stationary std ``sigma`` (m/s per earth axis), ``time_constant`` (s)."""

    sigma: Sequence[float]
    time_constant: float
    seed: int = 0
    sample_time: float = 0.1


@dataclass
class CurrentModel:
    """v_c(t, z) = factor(z) (velocity + b(t)) in the earth frame (NED, m/s).

    Parameters
    ----------
    velocity : 3 floats
        Constant part, earth frame.
    gauss_markov : GaussMarkov, optional
        Stochastic part; none: the current is constant.
    depth_factor : float or str
        Expression of the depth ``z`` (m, NED: positive down) scaling the whole current.
    duration : float
        Length of the pre-generated table (s); t is clamped to [0, duration].
    """

    velocity: Sequence[float] = (0.0, 0.0, 0.0)
    gauss_markov: GaussMarkov | None = None
    depth_factor: float | str = 1.0
    duration: float = 0.0
    table_times: np.ndarray = field(init=False, repr=False)
    table: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        self.velocity = np.asarray(self.velocity, dtype=float).reshape(3)
        gm = self.gauss_markov
        if gm is not None and float(np.max(np.abs(gm.sigma))) > 0:
            n = int(np.ceil(self.duration / gm.sample_time)) + 2
            self.table_times = gm.sample_time * np.arange(n)
            self.table = self.velocity + gauss_markov_samples(gm.sigma, gm.time_constant, gm.sample_time, n, gm.seed)
        else:
            self.table_times = np.array([0.0])
            self.table = self.velocity[None, :].copy()
        self._interpolant = None

    @property
    def is_constant(self) -> bool:
        return len(self.table_times) == 1

    def samples(self, t) -> np.ndarray:
        """(len(t), 3) earth-frame current at depth factor 1 (NumPy, piecewise-linear in t)."""
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), self.table_times[0], self.table_times[-1])
        if self.is_constant:
            return np.repeat(self.table, t.size, axis=0)
        return np.stack([np.interp(t, self.table_times, self.table[:, j]) for j in range(3)], axis=1)

    # ---------------------------------------------------------------- symbolic
    def earth_velocity(self, t, z) -> ca.SX:
        """v_c(t, z), earth frame (3x1 expression)."""
        factor = parse_expression(self.depth_factor, {"z": z})
        if self.is_constant:
            base = ca.DM(self.velocity)
        else:
            if self._interpolant is None:
                self._interpolant = ca.interpolant("current_table", "linear", [self.table_times],
                                                   self.table.ravel(order="C"))
            tc = ca.fmin(ca.fmax(t, self.table_times[0]), self.table_times[-1])
            base = self._interpolant(tc)
        return factor * base

    def body_velocity(self, t, eta) -> ca.SX:
        """nu_c = [J1(eta)^T v_c(t, z); 0 0 0]: the current in the body frame (6x1)."""
        R = rotation_matrix(eta[3], eta[4], eta[5])
        return ca.vertcat(R.T @ self.earth_velocity(t, eta[2]), ca.SX.zeros(3))

    def body_velocity_rate(self, t, eta, v) -> ca.SX:
        """nu_c' along the motion, d nu_c/d eta * J(eta) v (the explicit d/dt is neglected)."""
        nu_c = self.body_velocity(t, eta)
        return ca.jacobian(nu_c, eta) @ (jacobian(eta) @ v)
