"""The ``vehicle`` and ``adaptation`` sections: parameters, model structure and the adapted set."""

from __future__ import annotations

import difflib
from typing import Annotated, Literal

from pydantic import Field, ValidationInfo, field_validator, model_validator

from ..expressions import expression_names
from ..model import ODIN_PARAMETERS, ODIN_STRUCTURE, VehicleModel, physical_problems, resolve_structure
from ..parameters import DEFAULT_ADAPTED
from ..vehicles import PresetError, load_preset
from .errors import Problem, Problems
from .fields import Expression, FiniteFloat, PositiveFloat, _check_expression, _Strict

__all__ = ["RigidBodyConfig", "HydrostaticsConfig", "StructureConfig", "VehicleConfig", "ProjectionConfig",
           "LeakageConfig", "AdaptationConfig"]


def _expressions(values) -> list[Expression]:
    """A new list of expressions (numbers or strings), for a default."""
    return list(values)


class RigidBodyConfig(_Strict):
    """General form: the rigid body (expressions of the vehicle parameters, SI)."""

    mass: Expression                                            # kg
    #: kg m^2 about the body origin: 3 diagonal entries, or a symmetric 3x3 matrix
    inertia: list[Expression] | list[list[Expression]]
    center_of_gravity: list[Expression] = Field(default_factory=lambda: _expressions([0.0, 0.0, 0.0]))   # m, r_g


class HydrostaticsConfig(_Strict):
    """General form: weight and buoyancy (N) and the centre of buoyancy r_b (m); g(eta) uses
    these with rigid_body.center_of_gravity (Fossen's gvect)."""

    weight: Expression
    buoyancy: Expression
    center_of_buoyancy: list[Expression] = Field(default_factory=lambda: _expressions([0.0, 0.0, 0.0]))


class StructureConfig(_Strict):
    """How the model coefficients are made of the vehicle parameters (expressions).

    Inertia: ``mass`` (lumped: the diagonal of M, ODIN's default) or ``rigid_body`` plus
    ``added_mass`` (general: M = M_RB + diag(M_A)).  Restoring: ``restoring`` (lumped: the four
    gvect lumps, ODIN's default) or ``hydrostatics`` (general: W, B, r_b with r_g).  See
    :mod:`regiontrack.model`.
    """

    mass: list[Expression] | None = None
    linear_damping: list[Expression] = Field(default_factory=lambda: _expressions(ODIN_STRUCTURE["linear_damping"]))
    quadratic_damping: list[Expression] = Field(
        default_factory=lambda: _expressions(ODIN_STRUCTURE["quadratic_damping"]))
    restoring: list[Expression] | None = None
    rigid_body: RigidBodyConfig | None = None
    added_mass: list[Expression] | None = None       # kg, kg m^2: positive magnitudes (-X_udot, ...)
    hydrostatics: HydrostaticsConfig | None = None

    @model_validator(mode="after")
    def _lengths(self):
        try:
            resolve_structure(self.model_dump())
        except ValueError as exc:
            raise ValueError(str(exc).replace("vehicle.structure.", "").replace("vehicle.structure: ", "")) from None
        if self.rigid_body is None and self.mass is None:
            self.mass = list(ODIN_STRUCTURE["mass"])
        if self.hydrostatics is None and self.restoring is None:
            self.restoring = list(ODIN_STRUCTURE["restoring"])
        return self

    def expressions(self):
        """(key path, expression) of every entry, e.g. ('rigid_body.inertia[1]', 'I_y')."""
        for key, value in self.model_dump().items():
            if value is None:
                continue
            items = value.items() if isinstance(value, dict) else [("", value)]
            for sub, entries in items:
                path = f"{key}.{sub}" if sub else key
                if not isinstance(entries, list):
                    yield path, entries
                    continue
                for i, entry in enumerate(entries):
                    if isinstance(entry, list):
                        yield from ((f"{path}[{i}][{j}]", e) for j, e in enumerate(entry))
                    else:
                        yield f"{path}[{i}]", entry


def _merge_part(base: dict, override: dict) -> dict:
    """A preset's structure with a config's parts on top (the dict parts merged one level deep)."""
    out = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = {**out[key], **value}
        else:
            out[key] = value
    return out


class VehicleConfig(_Strict):
    """The vehicle: a preset (optional), physical parameter values (SI) and the model structure.

    Without ``preset`` the vehicle is ODIN (the ``odin`` preset's numbers, lumped form). With
    ``preset: bluerov2_heavy`` (see :mod:`regiontrack.vehicles`) its parameters, structure and
    hull radius are the defaults and every entry given here overrides the preset's.
    """

    preset: str | None = None
    parameters: dict[str, FiniteFloat] = Field(default_factory=dict)
    structure: StructureConfig = Field(default_factory=StructureConfig)
    hull_radius: PositiveFloat = 0.315  # m, for clearance to obstacles

    @model_validator(mode="before")
    @classmethod
    def _apply_preset(cls, data):
        if not isinstance(data, dict) or data.get("preset") is None:
            return data
        try:
            preset = load_preset(str(data["preset"]))
        except PresetError as exc:
            raise Problems(Problem("preset", str(exc))) from None
        merged = dict(data)
        merged["parameters"] = {**preset.values, **(data.get("parameters") or {})}
        structure = data.get("structure") or {}
        merged["structure"] = _merge_part(preset.structure, structure) if isinstance(structure, dict) else structure
        merged.setdefault("hull_radius", float(preset.hull_radius["value"]))
        return merged

    @model_validator(mode="wrap")
    @classmethod
    def _given_names_are_used(cls, data, handler):
        """A parameter the config names must appear in the structure (catches ``m_t`` for ``m_T``)."""
        vehicle = handler(data)
        given = data.get("parameters") if isinstance(data, dict) else None
        if not isinstance(given, dict):
            return vehicle
        defaults = load_preset(vehicle.preset).values if vehicle.preset else ODIN_PARAMETERS
        used = set().union(*(expression_names(entry) for _, entry in vehicle.structure.expressions()))
        unused = [name for name in given if name not in used and name not in defaults]
        if unused:
            hints = [f"{n!r}" + (f" (did you mean {close[0]!r}?)" if (close := difflib.get_close_matches(
                str(n), sorted(used), n=1)) else "") for n in unused]
            raise Problems(Problem("parameters", f"{', '.join(hints)} not used by any structure expression "
                                                 f"(a misspelled name?); the structure uses {sorted(used)}"))
        return vehicle

    @field_validator("parameters")
    @classmethod
    def _merge_defaults(cls, value, info: ValidationInfo):
        if info.data.get("preset") is not None:
            return value   # the preset's numbers, merged in before validation
        merged = {name: v for name, (v, _, _) in ODIN_PARAMETERS.items()}
        merged.update(value)
        return merged

    @model_validator(mode="after")
    def _structure_names(self):
        names = tuple(self.parameters)
        problems = []
        for path, entry in self.structure.expressions():
            try:
                _check_expression(entry, names)
            except ValueError as exc:
                problems.append(Problem(f"structure.{path}", str(exc)))
        if problems:
            raise Problems(problems)
        # lumped and general form alike: M symmetric positive definite, D dissipative
        physical = physical_problems(VehicleModel(self.parameters, self.structure.model_dump()))
        if physical:
            source = f"preset {self.preset} + vehicle.parameters" if self.preset else "vehicle.parameters"
            raise Problems([Problem("structure", f"{p} (parameters {source})") for p in physical])
        return self


class ProjectionConfig(_Strict):
    """Box projection of theta_hat: ``bounds`` is [a, b] (fractions of the nominal value of every
    adapted parameter) or a mapping name -> [lo, hi] (absolute; unnamed parameters are free)."""

    bounds: list[FiniteFloat] | dict[str, list[FiniteFloat]]
    #: width of the layer inside each face where outward updates are scaled down, as a
    #: fraction of the box width (the rate is zero on the face itself)
    margin: Annotated[float, Field(gt=0, lt=0.5)] = 0.05

    @field_validator("bounds")
    @classmethod
    def _pairs(cls, value):
        pairs = value.items() if isinstance(value, dict) else [("", value)]
        for name, pair in pairs:
            where = f"[{name}] " if name else ""
            if len(pair) != 2:
                raise ValueError(f"{where}needs [lower, upper], got {pair}")
            if not pair[0] < pair[1]:
                raise ValueError(f"{where}lower {pair[0]} must be < upper {pair[1]}")
        return value


class LeakageConfig(_Strict):
    """theta_hat' = -Ld (Yd^T s + gain * w (theta_hat - theta_0)), w = 1 (sigma) or |s| (e)."""

    type: Literal["sigma", "e"]
    gain: PositiveFloat
    #: theta_0: the initial estimate theta_hat(0), or the nominal (config vehicle) values
    target: Literal["initial", "nominal"] = "initial"


class AdaptationConfig(_Strict):
    """Adapted parameters theta_d, the gain Ld (eq. 18) and theta_hat(0)."""

    parameters: list[str] = Field(default_factory=lambda: list(DEFAULT_ADAPTED))
    gain: PositiveFloat | list[PositiveFloat] = 10.0
    #: theta_hat(0): a number is a fraction of the true value; a mapping gives values by name
    #: (adapted parameters it leaves out start at their true value).
    initial_estimate: FiniteFloat | dict[str, FiniteFloat] = 0.5
    #: optional anti-windup: smooth projection onto a box (see :mod:`regiontrack.adaptation`)
    projection: ProjectionConfig | None = None
    #: optional anti-windup: sigma- or e-modification (a leak toward a prior)
    leakage: LeakageConfig | None = None

