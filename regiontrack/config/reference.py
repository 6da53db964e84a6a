"""The ``reference`` and ``initial_state`` sections: eta_o(t) (expressions or waypoints), S(t), eta(0), v(0)."""

from __future__ import annotations

import math
from typing import Annotated

import numpy as np
from pydantic import Field, field_validator, model_validator

from ..kinematics import PITCH_LIMIT
from .errors import Problem, Problems
from .fields import Expression, FiniteFloat, _check_expression, _entries, _evaluate_constant, _Strict

__all__ = ["WaypointsConfig", "ReferenceConfig", "InitialStateConfig"]


def _ones(n: int) -> list[Expression]:
    """S(t) = I: n diagonal entries 1 (the default scaling)."""
    return [1.0] * n


class WaypointsConfig(_Strict):
    """A path through poses at given times, eta_o(t) a natural cubic spline (C^2), see
    :mod:`regiontrack.waypoints`; before the first and after the last time it continues
    along the end tangents (still C^2: the natural spline's end curvature is zero)."""

    times: list[FiniteFloat] = Field(min_length=2)   # s, strictly increasing
    poses: list[list[FiniteFloat]]                    # one [x y z phi theta psi] per time (m, rad)

    @model_validator(mode="after")
    def _shape(self):
        if len(self.poses) != len(self.times):
            raise Problems(Problem("poses", f"needs one pose per time ({len(self.times)}), got {len(self.poses)}"))
        for i, pose in enumerate(self.poses):
            if len(pose) != 6:
                raise Problems(Problem("poses", f"[{i}] needs 6 entries [x y z phi theta psi], got {len(pose)}"))
        steps = np.diff(self.times)
        if np.any(steps <= 0):
            k = int(np.argmax(steps <= 0))
            raise Problems(Problem("times", f"must increase strictly, but times[{k + 1}] = {self.times[k + 1]} "
                                            f"follows {self.times[k]}"))
        return self


class ReferenceConfig(_Strict):
    """eta_o(t) (six expressions of t, or ``waypoints``) and S(t) (diagonal: six expressions;
    or a 6x6 matrix)."""

    eta_o: list[Expression] | None = None
    waypoints: WaypointsConfig | None = None
    scaling: list[Expression] | list[list[Expression]] = Field(default_factory=lambda: _ones(6))

    @model_validator(mode="after")
    def _one_form(self):
        if (self.eta_o is None) == (self.waypoints is None):
            raise Problems(Problem("eta_o", "give either eta_o (six expressions of t) or waypoints, not "
                                   + ("both" if self.eta_o is not None else "neither")))
        return self

    @field_validator("eta_o")
    @classmethod
    def _eta_o(cls, value):
        if value is None:
            return value
        if len(value) != 6:
            raise ValueError(f"eta_o needs 6 expressions [x y z phi theta psi], got {len(value)}")
        problems = []
        for i, entry in enumerate(value):
            try:
                _check_expression(entry, ("t",))
            except ValueError as exc:
                problems.append(Problem(f"[{i}]", str(exc)))
        if problems:
            raise Problems(problems)
        return value

    @field_validator("scaling")
    @classmethod
    def _scaling(cls, value):
        if not value:
            raise ValueError("scaling needs 6 diagonal entries (or a 6x6 matrix), got an empty list")
        rows = value if value and isinstance(value[0], list) else [value]
        if isinstance(value[0], list) and (len(value) != 6 or any(len(r) != 6 for r in value)):
            raise ValueError("a full scaling matrix must be 6x6")
        if not isinstance(value[0], list) and len(value) != 6:
            raise ValueError(f"scaling needs 6 diagonal entries, got {len(value)}")
        problems = []
        for i, row in enumerate(rows):
            for j, entry in enumerate(row):
                try:
                    _check_expression(entry, ("t",))
                except ValueError as exc:
                    where = f"[{i}][{j}]" if isinstance(value[0], list) else f"[{j}]"
                    problems.append(Problem(where, str(exc)))
        if problems:
            raise Problems(problems)
        return value


class InitialStateConfig(_Strict):
    """eta(0) (constant expressions allowed, e.g. ``pi/18``) and v(0)."""

    eta: list[Expression]
    v: Annotated[list[FiniteFloat], _entries(6, "u, v, w, p, q, r")] = Field(default_factory=lambda: [0.0] * 6)

    @field_validator("eta")
    @classmethod
    def _eta(cls, value):
        if len(value) != 6:
            raise ValueError(f"eta needs 6 entries, got {len(value)}")
        for i, entry in enumerate(value):
            try:
                _check_expression(entry, ())
            except ValueError as exc:
                raise Problems(Problem(f"[{i}]", str(exc))) from None
            if not math.isfinite(_evaluate_constant(entry)):
                raise Problems(Problem(f"[{i}]", f"{entry!r} is not a finite number"))
        theta = _evaluate_constant(value[4])
        if abs(math.cos(theta)) < math.cos(PITCH_LIMIT):
            raise Problems(Problem("[4]", f"the initial pitch eta[4] = {theta:.6g} rad is at the Euler-angle "
                                          "singularity theta = +-pi/2, where J2(eta) is singular; start away "
                                          "from +-90 deg"))
        return value

    def eta_values(self) -> np.ndarray:
        return np.array([_evaluate_constant(e) for e in self.eta])

