"""The ``controller`` section: the law's gains, the controller type and its extra blocks."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from .errors import Problem, Problems
from .fields import NonNegativeSix, PositiveFloat, PositiveSix, _Strict

__all__ = ["PointConfig", "DampingScheduleConfig", "SlidingModeConfig", "ControllerConfig"]


class PointConfig(_Strict):
    """How ``controller.type: point`` shrinks the regions to their centre."""

    #: the region's size after shrinking (box half-widths, radii; m or rad)
    size: PositiveFloat = 1e-3
    #: distance past the shrunk boundary beyond which the potential is linear in f
    #: (quadratic in the error): the point tracker's P is kp'/2 |d|^2 up to O(size + transition)
    transition: PositiveFloat = 1e-3


class DampingScheduleConfig(_Strict):
    """Region-scheduled damping Kv(eta, t) = Kv_in + (Kv - Kv_in) w (see :mod:`regiontrack.damping`).

    w is a C^1 blend of the region functions across a layer of depth ``width`` just inside
    (``layer: inside``) or just outside (``outside``) the boundary: 0 on the inner side, 1 on the
    outer side; off (``null``) by default.
    """

    #: Kv_in: the damping deep inside the region (6 entries >= 0; Kv itself applies outside)
    inside: NonNegativeSix
    #: the blend layer's depth inside the boundary, in the units of the region's coordinates (m, rad):
    #: one number for every region, or one per entry of ``regions``
    width: PositiveFloat | list[PositiveFloat]
    #: where the blend layer lies: ``inside`` (w = 1 on the boundary, 0 deeper than ``width`` inside) or
    #: ``outside`` (w = 0 on and inside the boundary, 1 beyond ``width`` outside). The paper's law parks
    #: the vehicle on the boundary, so only ``outside`` relaxes the damping where it ends up.
    layer: Literal["inside", "outside"] = "inside"
    #: optional smooth dead band on the sliding vector inside the region (units of v: m/s, rad/s;
    #: one number or 6): the inside damping acts on s - b tanh(s / b) instead of s
    dead_band: PositiveFloat | PositiveSix | None = None


class SlidingModeConfig(_Strict):
    """Switching gains of ``controller.type: smc`` / ``stsmc`` (see :mod:`regiontrack.sliding_mode`)."""

    #: smc: K of -K sat(s / layer) (N, N m); stsmc: k1 of -k1 |s|^(1/2) sign(s) (N (s/m)^(1/2), ...)
    gain: PositiveSix
    #: stsmc only: k2 of z' = -k2 sign(s) (N/s, N m/s)
    integral_gain: PositiveSix | None = None
    #: boundary layer width of sign(s) (m/s, rad/s; one number or 6): sat(s / layer) for smc,
    #: s / sqrt(s^2 + layer^2) for stsmc
    layer: PositiveFloat | PositiveSix


class ControllerConfig(_Strict):
    """Kv (eq. 17, six entries) and alpha (eq. 11); the controller type and its extra gains.

    - ``region`` (default): the paper's adaptive region tracking law.
    - ``point``: conventional adaptive (Slotine-Li) point tracking -- the same law with every
      region shrunk to its centre and a quadratic potential whose far-field gradient is the
      region's (needs ``potential_limit`` on every region); see :mod:`regiontrack.baselines`.
    - ``pd``: PD plus gravity/buoyancy compensation setpoint control (Fossen):
      tau = g(eta) - J^T (Kp (eta - eta_o(t)) + Kd eta'), no adaptation; Kd defaults to Kv.
    - ``smc``: sliding-mode point tracking with a boundary layer, ``stsmc``: super-twisting
      sliding-mode point tracking; both on the point tracker's sliding surface with the nominal
      model as equivalent control (see :mod:`regiontrack.sliding_mode`).
    """

    type: Literal["region", "point", "pd", "smc", "stsmc"] = "region"
    Kv: PositiveSix
    alpha: PositiveFloat = 1.0
    Kp: PositiveSix | None = None   # pd only
    Kd: PositiveSix | None = None   # pd only (default: Kv)
    point: PointConfig = Field(default_factory=PointConfig)
    #: region only: region-scheduled damping (off by default: the paper's constant Kv)
    damping_schedule: DampingScheduleConfig | None = None
    #: smc / stsmc only: the switching term
    sliding_mode: SlidingModeConfig | None = None

    @model_validator(mode="after")
    def _pd_gains(self):
        if self.type == "pd" and self.Kp is None:
            raise Problems(Problem("Kp", "controller.type pd needs Kp (6 entries)"))
        if self.type != "pd" and (self.Kp is not None or self.Kd is not None):
            raise Problems(Problem("Kp", "Kp and Kd are used only by controller.type pd"))
        if self.damping_schedule is not None and self.type != "region":
            raise Problems(Problem("damping_schedule", f"is used only by controller.type region (got {self.type!r})"))
        sliding = self.type in ("smc", "stsmc")
        if sliding and self.sliding_mode is None:
            raise Problems(Problem("sliding_mode", f"controller.type {self.type} needs sliding_mode "
                                                     "(gain, layer; stsmc also integral_gain)"))
        if not sliding and self.sliding_mode is not None:
            raise Problems(Problem("sliding_mode", "is used only by controller.type smc and stsmc"))
        if sliding:
            has_k2 = self.sliding_mode.integral_gain is not None
            if self.type == "stsmc" and not has_k2:
                raise Problems(Problem("sliding_mode.integral_gain", "controller.type stsmc needs it (6 entries)"))
            if self.type == "smc" and has_k2:
                raise Problems(Problem("sliding_mode.integral_gain", "is used only by controller.type stsmc"))
        return self

