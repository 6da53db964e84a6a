"""The ``fleet`` section: a group of vehicles in one region with a pair potential (docs/fleet.md)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, field_validator, model_validator

from .errors import Problem, Problems
from .fields import Expression, FiniteFloat, PositiveFloat, _entries, _Strict, check_safe_name
from .reference import InitialStateConfig

__all__ = ["FleetVehicleConfig", "FleetInitialConfig", "FleetConfig"]


class FleetVehicleConfig(_Strict):
    """One vehicle of ``fleet.vehicles``: its own start and parameter values (docs/fleet.md)."""

    name: str | None = None
    preset: str | None = None             # this vehicle's model preset (default: the config's vehicle)
    eta: list[Expression] | None = None   # eta(0) (6 entries); default: from fleet.initial.layout
    v: Annotated[list[FiniteFloat], _entries(6, "u, v, w, p, q, r")] | None = None
    parameters: dict[str, FiniteFloat] = Field(default_factory=dict)   # overrides vehicle.parameters (or the preset's)
    hull_radius: PositiveFloat | None = None   # m; default vehicle.hull_radius (or the preset's)

    @field_validator("eta")
    @classmethod
    def _eta(cls, value):
        return value if value is None else InitialStateConfig._eta(value)

    @field_validator("name")
    @classmethod
    def _safe_name(cls, value):
        return value if value is None else check_safe_name(value)


class FleetInitialConfig(_Strict):
    """Start positions of the group; orientations and v(0) come from ``initial_state``."""

    layout: Literal["grid", "random", "list"] = "grid"
    center: Annotated[list[FiniteFloat], _entries(3, "x, y, z")] | None = None   # default initial_state.eta[:3]
    spacing: PositiveFloat | None = None     # grid: m between neighbours (default 1.5 min_distance)
    extent: PositiveFloat | None = None      # random: half-width of the cube (default spacing * N^(1/3))
    seed: Annotated[int, Field(ge=0)] = 0    # random
    positions: list[Annotated[list[FiniteFloat], _entries(3, "x, y, z")]] | None = None   # list


class FleetConfig(_Strict):
    """A group of vehicles in the common region with a pair potential (docs/fleet.md).

    Give ``count`` (identical vehicles), or ``vehicles`` (one entry each), or both with
    matching lengths.
    """

    count: Annotated[int, Field(ge=1)] | None = None
    min_distance: PositiveFloat                   # r (m): Q_ij > 0 when |p_i - p_j| < r
    neighbour_radius: PositiveFloat | None = None  # r_N (m) >= r; default r
    pair_gain: PositiveFloat                      # k of Q_ij = k/2 max(0, r^2 - |p_i - p_j|^2)^2
    gamma: PositiveFloat | None = None            # pair gain in v_r (eq. G4); default controller.alpha
    neighbours: Literal["all"] | Annotated[int, Field(ge=1)] = "all"   # or k nearest at t = 0
    initial: FleetInitialConfig = Field(default_factory=FleetInitialConfig)
    vehicles: list[FleetVehicleConfig] | None = None

    @model_validator(mode="after")
    def _consistent(self):
        problems = []
        if self.count is None and self.vehicles is None:
            problems.append("give count or a list of vehicles")
        if self.count is not None and self.vehicles is not None and len(self.vehicles) != self.count:
            problems.append(f"count = {self.count} but {len(self.vehicles)} vehicles are listed")
        if self.neighbour_radius is not None and self.neighbour_radius < self.min_distance:
            problems.append(f"neighbour_radius ({self.neighbour_radius}) must be >= min_distance "
                            f"({self.min_distance}): a cut-off inside r would make Q_ij jump")
        n = self.size
        pos = self.initial.positions
        if self.initial.layout == "list":
            given = [v.eta is not None for v in self.vehicles or []]
            if pos is None and not (given and all(given)):
                problems.append("initial.layout list needs initial.positions or an eta for every vehicle")
            elif pos is not None and len(pos) != n:
                problems.append(f"initial.positions has {len(pos)} entries for {n} vehicles")
        if problems:
            raise Problems([Problem("", p) for p in problems])
        return self

    @property
    def size(self) -> int:
        """N, the number of vehicles."""
        return self.count if self.count is not None else len(self.vehicles or [])



