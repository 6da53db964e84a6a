"""The ``regions`` section: one schema class per region type (see :mod:`regiontrack.regions`)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, field_validator, model_validator

from .. import regions as rg
from .fields import MAX_REGIONS, Coordinate, FiniteFloat, PositiveFloat, _Strict

#: the coordinates a region constrains by default: all six (box; regions.COORDINATES), the position (sphere, ellipsoid)
ALL_COORDINATES: tuple[Coordinate, ...] = ("x", "y", "z", "phi", "theta", "psi")
POSITION: tuple[Coordinate, ...] = ("x", "y", "z")

__all__ = ["BoxConfig", "SphereConfig", "EllipsoidConfig", "CylinderConfig", "DepthBandConfig", "HalfSpaceConfig",
           "IntersectionConfig", "RegionConfig", "REGION_TYPES"]


class _RegionBase(_Strict):
    #: optional: f value beyond which the potential grows linearly (bounded-gradient shape)
    potential_limit: PositiveFloat | None = None

    def to_region(self) -> rg.Region:
        """This entry as its :class:`regiontrack.regions.Region` (the one interface of every consumer)."""
        region = self._shape()
        region.potential_limit = self.potential_limit
        return region

    def _shape(self) -> rg.Region:  # pragma: no cover - each type has its own
        raise NotImplementedError


class BoxConfig(_RegionBase):
    """(d_j - c_j)^2 <= b_j^2 for each listed coordinate (one region function each)."""

    type: Literal["box"]
    coordinates: list[Coordinate] = Field(default_factory=lambda: list(ALL_COORDINATES))
    half_widths: list[PositiveFloat]
    kp: PositiveFloat | list[PositiveFloat]
    center: list[FiniteFloat] | None = None

    @model_validator(mode="after")
    def _sizes(self):
        n = len(self.coordinates)
        if len(set(self.coordinates)) != n:
            raise ValueError(f"coordinates {self.coordinates} repeat a coordinate")
        if len(self.half_widths) != n:
            raise ValueError(f"half_widths needs {n} entries (one per coordinate), got {len(self.half_widths)}")
        if isinstance(self.kp, list) and len(self.kp) not in (1, n):
            raise ValueError(f"kp needs {n} entries (or one number), got {len(self.kp)}")
        if self.center is not None and len(self.center) != n:
            raise ValueError(f"center needs {n} entries, got {len(self.center)}")
        return self

    def _shape(self):
        return rg.Box(self.coordinates, self.half_widths, self.kp, self.center)


class SphereConfig(_RegionBase):
    type: Literal["sphere"]
    radius: PositiveFloat
    kp: PositiveFloat
    coordinates: list[Coordinate] = Field(default_factory=lambda: list(POSITION))
    center: list[FiniteFloat] | None = None

    def _shape(self):
        return rg.Sphere(self.radius, self.kp, self.coordinates, self.center)


class EllipsoidConfig(_RegionBase):
    type: Literal["ellipsoid"]
    semi_axes: list[PositiveFloat]
    kp: PositiveFloat
    coordinates: list[Coordinate] = Field(default_factory=lambda: list(POSITION))
    center: list[FiniteFloat] | None = None

    @model_validator(mode="after")
    def _sizes(self):
        if len(self.semi_axes) != len(self.coordinates):
            raise ValueError(f"semi_axes needs {len(self.coordinates)} entries, got {len(self.semi_axes)}")
        return self

    def _shape(self):
        return rg.Ellipsoid(self.semi_axes, self.kp, self.coordinates, self.center)


class CylinderConfig(_RegionBase):
    type: Literal["cylinder"]
    axis: Literal["x", "y", "z"]
    radius: PositiveFloat
    kp: PositiveFloat
    center: list[FiniteFloat] | None = None

    def _shape(self):
        return rg.Cylinder(self.axis, self.radius, self.kp, self.center)


class DepthBandConfig(_RegionBase):
    type: Literal["depth_band"]
    z_min: FiniteFloat
    z_max: FiniteFloat
    kp: PositiveFloat

    @model_validator(mode="after")
    def _order(self):
        if not self.z_min < self.z_max:
            raise ValueError(f"the band has no interior: z_min = {self.z_min} must be < z_max = {self.z_max}")
        return self

    def _shape(self):
        return rg.DepthBand(self.z_min, self.z_max, self.kp)


class HalfSpaceConfig(_RegionBase):
    type: Literal["half_space"]
    normal: dict[Coordinate, FiniteFloat]
    offset: FiniteFloat = 0.0
    kp: PositiveFloat

    @field_validator("normal")
    @classmethod
    def _nonzero(cls, value):
        if not value or all(v == 0 for v in value.values()):
            raise ValueError("the normal must have a nonzero entry")
        return value

    def _shape(self):
        return rg.HalfSpace(dict(self.normal), self.offset, self.kp)


class IntersectionConfig(_RegionBase):
    type: Literal["intersection"]
    regions: list[RegionConfig] = Field(min_length=1, max_length=MAX_REGIONS)

    def _shape(self):
        return rg.Intersection([r.to_region() for r in self.regions])


RegionConfig = Annotated[
    BoxConfig | SphereConfig | EllipsoidConfig | CylinderConfig | DepthBandConfig | HalfSpaceConfig
    | IntersectionConfig,
    Field(discriminator="type"),
]
IntersectionConfig.model_rebuild()

REGION_TYPES = tuple(rg.REGION_CLASSES)
