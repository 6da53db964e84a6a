"""The layout of the closed loop's state x, in one place.

    x = [eta (6); v (6); theta_hat (n_theta); extra (n_extra)]

eta: pose (eq. 1), v: body velocity, theta_hat: the adapted parameters (eq. 18), extra: the
plant's own states (lagged thrusts) and then the controller's (e.g. a super-twisting integral).
Code that slices x uses these slices instead of offsets such as ``12 + n_theta``.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["StateLayout", "ETA", "V"]

#: eta and v in x (and in every layout)
ETA = slice(0, 6)
V = slice(6, 12)


@dataclass(frozen=True)
class StateLayout:
    """Where each part of x lives: ``x[layout.theta_hat]`` etc."""

    n_theta: int
    n_extra: int = 0

    eta = ETA
    v = V

    @property
    def theta_hat(self) -> slice:
        return slice(V.stop, V.stop + self.n_theta)

    @property
    def extra(self) -> slice:
        return slice(self.theta_hat.stop, self.nx)

    @property
    def nx(self) -> int:
        return V.stop + self.n_theta + self.n_extra
