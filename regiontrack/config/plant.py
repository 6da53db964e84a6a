"""The ``plant`` section: realism beyond the paper (added mass, ocean current, thrusters)."""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from .errors import Problem, Problems
from .fields import Expression, FiniteFloat, PositiveFloat, _check_expression, _entries, _Strict

__all__ = ["GaussMarkovConfig", "CurrentConfig", "ThrusterConfig", "PlantConfig"]

_NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]


class GaussMarkovConfig(_Strict):
    """First-order Gauss-Markov current component, pre-generated from ``seed`` on a grid of
    ``sample_time`` and linear in t in between (see :mod:`regiontrack.environment`)."""

    sigma: _NonNegative | list[_NonNegative]   # m/s, stationary std per axis
    time_constant: PositiveFloat = 30.0   # s
    seed: Annotated[int, Field(ge=0)] = 0
    sample_time: PositiveFloat = 0.1      # s

    @field_validator("sigma")
    @classmethod
    def _three(cls, value):
        if isinstance(value, list) and len(value) != 3:
            raise ValueError(f"needs 3 entries (north, east, down) or one number, got {len(value)}")
        return value


class CurrentConfig(_Strict):
    """Ocean current in the earth frame (NED): v_c(t, z) = depth_factor(z) (velocity + b(t))."""

    velocity: list[FiniteFloat] = Field(default_factory=lambda: [0.0, 0.0, 0.0])   # m/s
    gauss_markov: GaussMarkovConfig | None = None
    depth_factor: Expression = 1.0   # expression of the depth z (m, positive down)

    @field_validator("velocity")
    @classmethod
    def _three(cls, value):
        if len(value) != 3:
            raise ValueError(f"needs 3 entries (north, east, down), got {len(value)}")
        return value

    @field_validator("depth_factor")
    @classmethod
    def _depth(cls, value):
        return _check_expression(value, ("z",))


class ThrusterConfig(_Strict):
    """Thrusters (default: ODIN's 8, odin.md 4.1, or the vehicle preset's): allocation, asymmetric
    saturation, dead band, lag (see :mod:`regiontrack.thrusters`)."""

    #: m; places the default ODIN layout (used when positions/directions are not given)
    lever_arm: PositiveFloat = 0.40
    positions: list[list[FiniteFloat]] | None = None    # n x 3, body frame (m)
    directions: list[list[FiniteFloat]] | None = None   # n x 3, thrust directions
    limit: PositiveFloat | list[PositiveFloat] = 60.0   # N per thruster, forward (odin.md placeholder)
    #: N per thruster in reverse (magnitude); none: the same as limit
    reverse_limit: PositiveFloat | list[PositiveFloat] | None = None
    #: N: commands with |f| <= dead_band produce no thrust (f - clip(f, -db, db)); none: no dead band
    dead_band: PositiveFloat | list[PositiveFloat] | None = None
    #: pseudo_inverse: B^+ tau then clip; saturation_aware: bounded least squares by a fixed
    #: number of projected-gradient steps (B^+ tau unchanged when it is within the limits)
    allocation: Literal["pseudo_inverse", "saturation_aware"] = "pseudo_inverse"
    iterations: Annotated[int, Field(ge=1, le=1000)] = 20   # saturation_aware steps
    #: optional static map of the ESC command u in [-1, 1] to thrust: F(u) = sum_k c_k u^k,
    #: coefficients of u^1, u^2, ... (N); the limits must lie within [F(-1), F(1)]
    thrust_curve: list[FiniteFloat] | None = None
    #: true: the command inverts the curve exactly; false: the linear guess u = f / F(+-1)
    #: (the thrusters' nonlinearity is then an unmodelled disturbance)
    curve_compensated: bool = True
    time_constant: PositiveFloat | None = None          # s, first-order lag; none: instantaneous

    @model_validator(mode="after")
    def _layout(self):
        if (self.positions is None) != (self.directions is None):
            raise Problems(Problem("positions", "give both positions and directions, or neither (ODIN layout)"))
        if self.positions is not None:
            if len(self.positions) != len(self.directions):
                raise Problems(Problem("positions", "positions and directions need the same number of thrusters"))
            if any(len(r) != 3 for r in self.positions) or any(len(r) != 3 for r in self.directions):
                raise Problems(Problem("positions", "each position and direction needs 3 entries"))
            n = len(self.positions)
        else:
            n = 8
        for key in ("limit", "reverse_limit", "dead_band"):
            value = getattr(self, key)
            if isinstance(value, list) and len(value) not in (1, n):
                raise Problems(Problem(key, f"needs {n} entries (one per thruster) or one number"))
        if self.dead_band is not None:
            lo = np.broadcast_to(np.asarray(self.reverse_limit if self.reverse_limit is not None else self.limit,
                                            dtype=float), (n,))
            if np.any(np.broadcast_to(np.asarray(self.dead_band, dtype=float), (n,)) >= np.minimum(
                    np.broadcast_to(np.asarray(self.limit, dtype=float), (n,)), lo)):
                raise Problems(Problem("dead_band", "must be smaller than the thrust limits"))
        return self


class PlantConfig(_Strict):
    """Plant realism beyond the paper; everything is off by default (the paper's plant)."""

    #: added mass M_A (diagonal; kg, kg m^2), split out of vehicle mass only when a current is
    #: present. Default: the vehicle's own (vehicle.structure.added_mass) for the general form;
    #: for the lumped ODIN form the sphere's 1/2 rho V = 65.46 kg per translational axis, 0
    #: rotational (odin.md 4.1)
    added_mass: Annotated[list[Annotated[float, Field(ge=0, allow_inf_nan=False)]],
                          _entries(6, "surge, sway, heave, roll, pitch, yaw")] | None = None
    current: CurrentConfig | None = None
    thrusters: ThrusterConfig | None = None

