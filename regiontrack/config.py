"""Experiment configuration: a YAML schema validated with pydantic.

Every problem in a config is reported at once, each with its key path
(``regions[1].radius``) and the reason; see :class:`ConfigError`.
Defaults are filled in, so ``Config.model_dump()`` is the resolved config a
run saves for reproducibility.
"""

from __future__ import annotations

import difflib
import math
import re
from pathlib import Path
from typing import Annotated, Literal, Union

import casadi as ca
import numpy as np
from pydantic import (AfterValidator, BaseModel, ConfigDict, Field, ValidationError, ValidationInfo, field_validator,
                      model_validator)
from scipy.optimize import brentq

from .config_source import SourceError, check_size, parse_yaml_text, read_yaml
from .expressions import ExpressionError, expression_names, parse_expression
from .reference_checks import depth_range, expression_problems, reference_pitch_problems
from .kinematics import PITCH_LIMIT
from .model import COEFFICIENT_LENGTHS, ODIN_PARAMETERS, ODIN_STRUCTURE, VehicleModel, physical_problems, resolve_structure
from .parameters import DEFAULT_ADAPTED
from .regions import COORDINATES
from .vehicles import PresetError, load_preset

__all__ = ["Config", "ConfigError", "load_config", "format_validation_error", "apply_overrides"]

Coordinate = Literal["x", "y", "z", "phi", "theta", "psi"]
Expression = Union[float, str]
#: no config number is physical beyond this magnitude; the bound keeps squares, products and
#: fourth powers of config numbers finite in double precision (1.35e154 squared overflows)
MAX_MAGNITUDE = 1e30
PositiveFloat = Annotated[float, Field(gt=0, le=MAX_MAGNITUDE, allow_inf_nan=False)]
FiniteFloat = Annotated[float, Field(ge=-MAX_MAGNITUDE, le=MAX_MAGNITUDE, allow_inf_nan=False)]
#: limits that bound a run's memory and the work of one sample (see SimulationConfig)
MAX_SAMPLES = 2_000_000          # saved samples of a run (duration / output_step)
MAX_CHUNK_SAMPLES = 100_000      # samples per call into C (chunk / output_step)
MAX_STEPS_PER_SAMPLE = 1_000_000  # RK4 steps per saved sample (output_step / step)
MAX_REGIONS = 500                # region entries in a list (each is compiled into every RK4 step)



def _entries(n: int, meaning: str):
    """A validator: the list has exactly ``n`` entries (``meaning`` names them in the message)."""

    def check(value):
        if value is not None and len(value) != n:
            raise ValueError(f"needs {n} entries ({meaning}), got {len(value)}")
        return value

    return AfterValidator(check)


#: one positive number per degree of freedom, e.g. a gain
PositiveSix = Annotated[list[PositiveFloat], _entries(6, "surge, sway, heave, roll, pitch, yaw")]


class ConfigError(ValueError):
    """A config with one or more problems; ``problems`` lists (key path, reason)."""

    def __init__(self, problems: list[tuple[str, str]], source: str | None = None):
        self.problems = problems
        self.source = source
        head = f"invalid config {source}" if source else "invalid config"
        lines = [f"{head}: {len(problems)} problem{'s' if len(problems) != 1 else ''}"]
        lines += [f"  {path}: {reason}" if path else f"  {reason}" for path, reason in problems]
        super().__init__("\n".join(lines))


class _Strict(BaseModel):
    # strict: a number must be a number ("1.5", true and Unicode digits are not silently converted)
    model_config = ConfigDict(extra="forbid", validate_default=True, strict=True)


def _check_expression(value, variables: tuple[str, ...]):
    symbols = {name: ca.SX.sym(name) for name in variables}
    try:
        parse_expression(value, symbols)
    except ExpressionError as exc:
        raise ValueError(str(exc)) from None
    return value


def _evaluate_constant(value) -> float:
    expr = parse_expression(value, {})
    return float(ca.evalf(expr))


def _positive_list(values, n: int | None, what: str):
    arr = np.atleast_1d(np.asarray(values, dtype=float))
    if n is not None and arr.size not in (1, n):
        raise ValueError(f"{what} needs {n} entries (or one for all), got {arr.size}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f"{what} must be positive and finite, got {list(arr)}")
    return values


# --------------------------------------------------------------------------- vehicle
class RigidBodyConfig(_Strict):
    """General form: the rigid body (expressions of the vehicle parameters, SI)."""

    mass: Expression                                            # kg
    #: kg m^2 about the body origin: 3 diagonal entries, or a symmetric 3x3 matrix
    inertia: Union[list[Expression], list[list[Expression]]]
    center_of_gravity: list[Expression] = Field(default_factory=lambda: [0.0, 0.0, 0.0])   # m, r_g


class HydrostaticsConfig(_Strict):
    """General form: weight and buoyancy (N) and the centre of buoyancy r_b (m); g(eta) uses
    these with rigid_body.center_of_gravity (Fossen's gvect)."""

    weight: Expression
    buoyancy: Expression
    center_of_buoyancy: list[Expression] = Field(default_factory=lambda: [0.0, 0.0, 0.0])


class StructureConfig(_Strict):
    """How the model coefficients are made of the vehicle parameters (expressions).

    Inertia: ``mass`` (lumped: the diagonal of M, ODIN's default) or ``rigid_body`` plus
    ``added_mass`` (general: M = M_RB + diag(M_A)).  Restoring: ``restoring`` (lumped: the four
    gvect lumps, ODIN's default) or ``hydrostatics`` (general: W, B, r_b with r_g).  See
    :mod:`regiontrack.model`.
    """

    mass: list[Expression] | None = None
    linear_damping: list[Expression] = Field(default_factory=lambda: list(ODIN_STRUCTURE["linear_damping"]))
    quadratic_damping: list[Expression] = Field(default_factory=lambda: list(ODIN_STRUCTURE["quadratic_damping"]))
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
            raise ValueError(f"preset: {exc}") from None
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
            raise ValueError(f"parameters: {', '.join(hints)} not used by any structure expression "
                             f"(a misspelled name?); the structure uses {sorted(used)}")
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
                problems.append(f"structure.{path}: {exc}")
        if problems:
            raise ValueError(" | ".join(problems))
        # lumped and general form alike: M symmetric positive definite, D dissipative
        problems = physical_problems(VehicleModel(self.parameters, self.structure.model_dump()))
        if problems:
            raise ValueError(" | ".join(f"structure: {p} (parameters {'preset ' + self.preset if self.preset else ''}"
                                        f"{' + ' if self.preset else ''}vehicle.parameters)" for p in problems))
        return self


class ProjectionConfig(_Strict):
    """Box projection of theta_hat: ``bounds`` is [a, b] (fractions of the nominal value of every
    adapted parameter) or a mapping name -> [lo, hi] (absolute; unnamed parameters are free)."""

    bounds: Union[list[FiniteFloat], dict[str, list[FiniteFloat]]]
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
    gain: Union[PositiveFloat, list[PositiveFloat]] = 10.0
    #: theta_hat(0): a number is a fraction of the true value; a mapping gives values by name
    #: (adapted parameters it leaves out start at their true value).
    initial_estimate: Union[FiniteFloat, dict[str, FiniteFloat]] = 0.5
    #: optional anti-windup: smooth projection onto a box (see :mod:`regiontrack.adaptation`)
    projection: ProjectionConfig | None = None
    #: optional anti-windup: sigma- or e-modification (a leak toward a prior)
    leakage: LeakageConfig | None = None


# --------------------------------------------------------------------------- regions
class _RegionBase(_Strict):
    #: optional: f value beyond which the potential grows linearly (bounded-gradient shape)
    potential_limit: PositiveFloat | None = None


class BoxConfig(_RegionBase):
    """(d_j - c_j)^2 <= b_j^2 for each listed coordinate (one region function each)."""

    type: Literal["box"]
    coordinates: list[Coordinate] = Field(default_factory=lambda: list(COORDINATES))
    half_widths: list[PositiveFloat]
    kp: Union[PositiveFloat, list[PositiveFloat]]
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


class SphereConfig(_RegionBase):
    type: Literal["sphere"]
    radius: PositiveFloat
    kp: PositiveFloat
    coordinates: list[Coordinate] = Field(default_factory=lambda: ["x", "y", "z"])
    center: list[FiniteFloat] | None = None


class EllipsoidConfig(_RegionBase):
    type: Literal["ellipsoid"]
    semi_axes: list[PositiveFloat]
    kp: PositiveFloat
    coordinates: list[Coordinate] = Field(default_factory=lambda: ["x", "y", "z"])
    center: list[FiniteFloat] | None = None

    @model_validator(mode="after")
    def _sizes(self):
        if len(self.semi_axes) != len(self.coordinates):
            raise ValueError(f"semi_axes needs {len(self.coordinates)} entries, got {len(self.semi_axes)}")
        return self


class CylinderConfig(_RegionBase):
    type: Literal["cylinder"]
    axis: Literal["x", "y", "z"]
    radius: PositiveFloat
    kp: PositiveFloat
    center: list[FiniteFloat] | None = None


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


class IntersectionConfig(_RegionBase):
    type: Literal["intersection"]
    regions: list["RegionConfig"] = Field(min_length=1, max_length=MAX_REGIONS)


RegionConfig = Annotated[
    Union[BoxConfig, SphereConfig, EllipsoidConfig, CylinderConfig, DepthBandConfig, HalfSpaceConfig, IntersectionConfig],
    Field(discriminator="type"),
]
IntersectionConfig.model_rebuild()

REGION_TYPES = ("box", "sphere", "ellipsoid", "cylinder", "depth_band", "half_space", "intersection")


# --------------------------------------------------------------------------- the rest
class PointConfig(_Strict):
    """How ``controller.type: point`` shrinks the regions to their centre."""

    #: the region's size after shrinking (box half-widths, radii; m or rad)
    size: PositiveFloat = 1e-3
    #: distance past the shrunk boundary beyond which the potential is linear in f
    #: (quadratic in the error): the point tracker's P is kp'/2 |d|^2 up to O(size + transition)
    transition: PositiveFloat = 1e-3


#: six non-negative numbers, one per degree of freedom (a damping gain that may be zero)
NonNegativeSix = Annotated[list[Annotated[float, Field(ge=0, allow_inf_nan=False)]],
                           _entries(6, "surge, sway, heave, roll, pitch, yaw")]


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
    width: Union[PositiveFloat, list[PositiveFloat]]
    #: where the blend layer lies: ``inside`` (w = 1 on the boundary, 0 deeper than ``width`` inside) or
    #: ``outside`` (w = 0 on and inside the boundary, 1 beyond ``width`` outside). The paper's law parks
    #: the vehicle on the boundary, so only ``outside`` relaxes the damping where it ends up.
    layer: Literal["inside", "outside"] = "inside"
    #: optional smooth dead band on the sliding vector inside the region (units of v: m/s, rad/s;
    #: one number or 6): the inside damping acts on s - b tanh(s / b) instead of s
    dead_band: Union[PositiveFloat, PositiveSix, None] = None


class SlidingModeConfig(_Strict):
    """Switching gains of ``controller.type: smc`` / ``stsmc`` (see :mod:`regiontrack.sliding_mode`)."""

    #: smc: K of -K sat(s / layer) (N, N m); stsmc: k1 of -k1 |s|^(1/2) sign(s) (N (s/m)^(1/2), ...)
    gain: PositiveSix
    #: stsmc only: k2 of z' = -k2 sign(s) (N/s, N m/s)
    integral_gain: PositiveSix | None = None
    #: boundary layer width of sign(s) (m/s, rad/s; one number or 6): sat(s / layer) for smc,
    #: s / sqrt(s^2 + layer^2) for stsmc
    layer: Union[PositiveFloat, PositiveSix]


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
            raise ValueError("Kp: controller.type pd needs Kp (6 entries)")
        if self.type != "pd" and (self.Kp is not None or self.Kd is not None):
            raise ValueError("Kp: Kp and Kd are used only by controller.type pd")
        if self.damping_schedule is not None and self.type != "region":
            raise ValueError(f"damping_schedule: is used only by controller.type region (got {self.type!r})")
        sliding = self.type in ("smc", "stsmc")
        if sliding and self.sliding_mode is None:
            raise ValueError(f"sliding_mode: controller.type {self.type} needs sliding_mode "
                             "(gain, layer; stsmc also integral_gain)")
        if not sliding and self.sliding_mode is not None:
            raise ValueError("sliding_mode: is used only by controller.type smc and stsmc")
        if sliding:
            has_k2 = self.sliding_mode.integral_gain is not None
            if self.type == "stsmc" and not has_k2:
                raise ValueError("sliding_mode.integral_gain: controller.type stsmc needs it (6 entries)")
            if self.type == "smc" and has_k2:
                raise ValueError("sliding_mode.integral_gain: is used only by controller.type stsmc")
        return self


class WaypointsConfig(_Strict):
    """A path through poses at given times, eta_o(t) a natural cubic spline (C^2), see
    :mod:`regiontrack.waypoints`; before the first and after the last time it continues
    along the end tangents (still C^2: the natural spline's end curvature is zero)."""

    times: list[FiniteFloat] = Field(min_length=2)   # s, strictly increasing
    poses: list[list[FiniteFloat]]                    # one [x y z phi theta psi] per time (m, rad)

    @model_validator(mode="after")
    def _shape(self):
        if len(self.poses) != len(self.times):
            raise ValueError(f"poses: needs one pose per time ({len(self.times)}), got {len(self.poses)}")
        for i, pose in enumerate(self.poses):
            if len(pose) != 6:
                raise ValueError(f"poses: [{i}] needs 6 entries [x y z phi theta psi], got {len(pose)}")
        steps = np.diff(self.times)
        if np.any(steps <= 0):
            k = int(np.argmax(steps <= 0))
            raise ValueError(f"times: must increase strictly, but times[{k + 1}] = {self.times[k + 1]} "
                             f"follows {self.times[k]}")
        return self


class ReferenceConfig(_Strict):
    """eta_o(t) (six expressions of t, or ``waypoints``) and S(t) (diagonal: six expressions;
    or a 6x6 matrix)."""

    eta_o: list[Expression] | None = None
    waypoints: WaypointsConfig | None = None
    scaling: Union[list[Expression], list[list[Expression]]] = Field(default_factory=lambda: [1.0] * 6)

    @model_validator(mode="after")
    def _one_form(self):
        if (self.eta_o is None) == (self.waypoints is None):
            raise ValueError("eta_o: give either eta_o (six expressions of t) or waypoints, not "
                             + ("both" if self.eta_o is not None else "neither"))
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
                problems.append(f"[{i}] {exc}")
        if problems:
            raise ValueError(" | ".join(problems))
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
                    problems.append(f"{where} {exc}")
        if problems:
            raise ValueError(" | ".join(problems))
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
                raise ValueError(f"[{i}] {exc}") from None
            if not math.isfinite(_evaluate_constant(entry)):
                raise ValueError(f"[{i}] {entry!r} is not a finite number")
        theta = _evaluate_constant(value[4])
        if abs(math.cos(theta)) < math.cos(PITCH_LIMIT):
            raise ValueError(
                f"[4] the initial pitch eta[4] = {theta:.6g} rad is at the Euler-angle singularity "
                "theta = +-pi/2, where J2(eta) is singular; start away from +-90 deg"
            )
        return value

    def eta_values(self) -> np.ndarray:
        return np.array([_evaluate_constant(e) for e in self.eta])


class SanityConfig(_Strict):
    """Bounds past which a run is declared divergent (and stopped).

    All are checked at every saved sample (``simulation.output_step``). With RK4,
    finiteness of the state, the pitch singularity (|cos theta| < 1e-3 or theta
    crossing +-90 deg) and ``max_speed`` are also checked after every integration
    step inside the compiled loop, so a transient between two samples is caught
    with the time of the step.
    """

    max_position_error: PositiveFloat = 1e3   # m, |eta_1..3 - eta_o|
    max_speed: PositiveFloat = 1e3            # m/s or rad/s, |v_i|
    max_parameter: PositiveFloat = 1e8        # |theta_hat_i|


class SimulationConfig(_Strict):
    duration: PositiveFloat
    #: rk4 (fixed step), cvodes (BDF), dop853 (compiled embedded RK 8(5,3)), auto (dop853, switching
    #: to CVODES BDF while Hairer's test says stiff); regiontrack run replaces an rk4 certain to diverge by auto
    integrator: Literal["rk4", "cvodes", "dop853", "auto"] = "rk4"
    step: PositiveFloat = 1e-3          # s, RK4 step
    output_step: PositiveFloat = 0.01   # s, sampling of the saved results
    rtol: Annotated[float, Field(gt=0, lt=1)] = 1e-8          # cvodes, dop853, auto: relative
    atol: Annotated[float, Field(gt=0, le=1)] = 1e-8          # cvodes, dop853, auto: absolute (m, rad, m/s, ...)
    max_num_steps: Annotated[int, Field(gt=0, le=10**10)] = 10_000_000   # cvodes, per output interval
    #: s of simulated time per call into C (default: 1 s for rk4, 5 s for cvodes, whose BDF
    #: history restarts at every chunk)
    chunk: PositiveFloat | None = None
    sanity: SanityConfig = Field(default_factory=SanityConfig)

    @model_validator(mode="after")
    def _steps(self):
        if self.chunk is None:
            self.chunk = 1.0 if self.integrator == "rk4" else 5.0
        if self.integrator == "rk4":
            ratio = self.output_step / self.step
            if not ratio <= MAX_STEPS_PER_SAMPLE:
                raise ValueError(f"step: {self.step} s is {ratio:.3g} RK4 steps per output_step "
                                 f"({self.output_step} s); at most {MAX_STEPS_PER_SAMPLE:g}")
            if abs(ratio - round(ratio)) > 1e-9 * ratio:
                raise ValueError(f"output_step: {self.output_step} must be a multiple of step ({self.step})")
        if self.output_step > self.duration:
            raise ValueError(f"output_step: {self.output_step} exceeds duration ({self.duration})")
        samples = self.duration / self.output_step
        if not samples <= MAX_SAMPLES:
            raise ValueError(f"duration: {self.duration:g} s at output_step {self.output_step:g} s is {samples:.3g} "
                             f"saved samples; at most {MAX_SAMPLES:g} (raise output_step or shorten the run)")
        chunk_samples = self.chunk / self.output_step
        if not chunk_samples <= MAX_CHUNK_SAMPLES:
            raise ValueError(f"chunk: {self.chunk:g} s is {chunk_samples:.3g} samples per call into C, whose memory "
                             f"grows with it; at most {MAX_CHUNK_SAMPLES:g} (chunk <= "
                             f"{MAX_CHUNK_SAMPLES * self.output_step:g} s)")
        if abs(samples - round(samples)) > 1e-9 * samples:
            raise ValueError(f"duration: {self.duration} s is not a whole number of output steps "
                             f"({self.output_step} s)")
        return self


class MetricsConfig(_Strict):
    #: distance-like tolerance for "inside": f_i <= entry_tolerance * |grad f_i| (m or rad)
    entry_tolerance: PositiveFloat = 1e-3


class PipeConfig(_Strict):
    """A pipe of two diameters joined at x = joint_x, for plots and the clearance metric."""

    large_diameter: PositiveFloat
    small_diameter: PositiveFloat
    joint_x: FiniteFloat
    center: Annotated[list[FiniteFloat], _entries(2, "y, z of the axis")] = Field(
        default_factory=lambda: [-2.0, 3.0])  # (y, z) of the axis
    x_start: FiniteFloat = 8.0
    x_end: FiniteFloat = -2.0


class PlotConfig(_Strict):
    #: s; one snapshot figure per instant (default: four evenly spaced)
    instants: list[FiniteFloat] = Field(default_factory=list)
    #: draw the NED z axis increasing upward, as the paper's figures do (default: depth downward)
    z_up: bool = False
    error_window: PositiveFloat | None = None   # s shown in the error plots (paper: 20 s)
    pdf: bool = False


class GaussMarkovConfig(_Strict):
    """First-order Gauss-Markov current component, pre-generated from ``seed`` on a grid of
    ``sample_time`` and linear in t in between (see :mod:`regiontrack.environment`)."""

    sigma: Union[Annotated[float, Field(ge=0, allow_inf_nan=False)],
                 list[Annotated[float, Field(ge=0, allow_inf_nan=False)]]]   # m/s, stationary std per axis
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
    limit: Union[PositiveFloat, list[PositiveFloat]] = 60.0   # N per thruster, forward (odin.md placeholder)
    #: N per thruster in reverse (magnitude); none: the same as limit
    reverse_limit: Union[PositiveFloat, list[PositiveFloat], None] = None
    #: N: commands with |f| <= dead_band produce no thrust (f - clip(f, -db, db)); none: no dead band
    dead_band: Union[PositiveFloat, list[PositiveFloat], None] = None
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
            raise ValueError("positions: give both positions and directions, or neither (ODIN layout)")
        if self.positions is not None:
            if len(self.positions) != len(self.directions):
                raise ValueError("positions: positions and directions need the same number of thrusters")
            if any(len(r) != 3 for r in self.positions) or any(len(r) != 3 for r in self.directions):
                raise ValueError("positions: each position and direction needs 3 entries")
            n = len(self.positions)
        else:
            n = 8
        for key in ("limit", "reverse_limit", "dead_band"):
            value = getattr(self, key)
            if isinstance(value, list) and len(value) not in (1, n):
                raise ValueError(f"{key}: needs {n} entries (one per thruster) or one number")
        if self.dead_band is not None:
            lo = np.broadcast_to(np.asarray(self.reverse_limit if self.reverse_limit is not None else self.limit,
                                            dtype=float), (n,))
            if np.any(np.broadcast_to(np.asarray(self.dead_band, dtype=float), (n,)) >= np.minimum(
                    np.broadcast_to(np.asarray(self.limit, dtype=float), (n,)), lo)):
                raise ValueError("dead_band: must be smaller than the thrust limits")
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


NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$"


def check_safe_name(value: str) -> str:
    """A name that enters file paths, C identifiers and C comments: 1-64 ASCII letters, digits, '_', '-'."""
    if not re.fullmatch(NAME_PATTERN, value):
        raise ValueError(f"{value[:80]!r} is not a safe name: use 1-64 ASCII letters, digits, '_' or '-', "
                         "starting with a letter or digit (it names the output folder results/<name> and "
                         "the compiled library)")
    return value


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
    neighbours: Union[Literal["all"], Annotated[int, Field(ge=1)]] = "all"   # or k nearest at t = 0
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
            raise ValueError(" | ".join(problems))
        return self

    @property
    def size(self) -> int:
        """N, the number of vehicles."""
        return self.count if self.count is not None else len(self.vehicles or [])




class Config(_Strict):
    """A whole experiment."""

    #: names the default output folder results/<name> and the compiled library: 1-64 ASCII
    #: letters, digits, '_' or '-', starting with a letter or digit
    name: str = "experiment"
    description: Annotated[str, Field(max_length=10_000)] = ""
    vehicle: VehicleConfig = Field(default_factory=VehicleConfig)
    adaptation: AdaptationConfig = Field(default_factory=AdaptationConfig)
    controller: ControllerConfig
    reference: ReferenceConfig
    regions: list[RegionConfig] = Field(min_length=1, max_length=MAX_REGIONS)
    initial_state: InitialStateConfig
    simulation: SimulationConfig
    metrics: MetricsConfig = Field(default_factory=MetricsConfig)
    pipe: PipeConfig | None = None
    plots: PlotConfig = Field(default_factory=PlotConfig)
    plant: PlantConfig = Field(default_factory=PlantConfig)
    fleet: FleetConfig | None = None   # a group of vehicles (regiontrack.fleet)
    #: numbers that are runtime parameters (an input p of the compiled functions), as key paths:
    #: ``[controller.Kv, regions[0].half_widths, reference.waypoints]``; see :mod:`regiontrack.parametric`
    parameters: list[str] = Field(default_factory=list)

    @model_validator(mode="before")
    @classmethod
    def _preset_defaults(cls, data):
        """A vehicle preset also supplies the default adapted set and, for ``plant.thrusters``
        without positions, its thruster layout, limits and dead band."""
        vehicle = data.get("vehicle") if isinstance(data, dict) else None
        if not isinstance(vehicle, dict) or vehicle.get("preset") is None:
            return data
        try:
            preset = load_preset(str(vehicle["preset"]))
        except PresetError:
            return data   # reported at vehicle.preset
        data = dict(data)
        adaptation = data.get("adaptation")
        if adaptation is None or isinstance(adaptation, dict):
            data["adaptation"] = {"parameters": list(preset.adapted), **(adaptation or {})}
        plant = data.get("plant")
        if isinstance(plant, dict) and isinstance(plant.get("thrusters"), dict):
            thrusters = plant["thrusters"]
            if thrusters.get("positions") is None and thrusters.get("directions") is None and preset.thrusters:
                data["plant"] = {**plant, "thrusters": {**preset.thruster_settings(), **thrusters}}
        return data

    @field_validator("name")
    @classmethod
    def _safe_name(cls, value):
        return check_safe_name(value)

    @model_validator(mode="after")
    def _cross_checks(self):
        problems = []
        unknown = [n for n in self.adaptation.parameters if n not in self.vehicle.parameters]
        if unknown:
            problems.append(f"adaptation.parameters: {unknown} are not vehicle parameters "
                            f"(known: {sorted(self.vehicle.parameters)})")
        if len(set(self.adaptation.parameters)) != len(self.adaptation.parameters):
            problems.append("adaptation.parameters: a parameter is named twice")
        gain = self.adaptation.gain
        if isinstance(gain, list) and len(gain) not in (1, len(self.adaptation.parameters)):
            problems.append(f"adaptation.gain: needs {len(self.adaptation.parameters)} entries "
                            f"(one per adapted parameter) or one number, got {len(gain)}")
        est = self.adaptation.initial_estimate
        if isinstance(est, dict):
            extra = [n for n in est if n not in self.adaptation.parameters]
            if extra:
                problems.append(f"adaptation.initial_estimate: {extra} are not adapted parameters")
        duration = self.simulation.duration
        reference_problems = []
        if self.reference.eta_o is not None:   # (a waypoint path is C^2 and finite by construction)
            reference_problems = expression_problems(self.reference.eta_o, 0.0, duration, "reference.eta_o")
            problems += reference_problems
            if not any(p.startswith("reference.eta_o[4]") for p in reference_problems):
                problems += reference_pitch_problems(self.reference.eta_o[4], duration)
        scaling = self.reference.scaling
        entries = [e for row in scaling for e in row] if isinstance(scaling[0], list) else scaling
        scaling_problems = expression_problems(entries, 0.0, duration, "reference.scaling")
        problems += scaling_problems or _check_scaling(self.reference.scaling, duration)
        current = self.plant.current
        if current is not None and not reference_problems:
            z0 = self.initial_state.eta_values()[2]
            if self.reference.eta_o is not None:
                lo, hi = depth_range(self.reference.eta_o[2], z0, duration)
            else:
                lo, hi = _waypoint_depth_range(self.reference.waypoints, z0, duration)
            problems += expression_problems([current.depth_factor], lo, hi, "plant.current.depth_factor",
                                            name="z", unit="m", indexed=False)
        problems += self._check_plant_and_adaptation()
        problems += self._check_damping_schedule()
        if problems:
            raise ValueError(" | ".join(problems))
        return self


    def _check_damping_schedule(self) -> list[str]:
        schedule = self.controller.damping_schedule
        if schedule is None or not isinstance(schedule.width, list) or len(schedule.width) == len(self.regions):
            return []
        return [f"controller.damping_schedule.width: needs one entry per region ({len(self.regions)}) or one "
                f"number, got {len(schedule.width)}"]

    def _check_plant_and_adaptation(self) -> list[str]:
        problems = []
        projection = self.adaptation.projection
        if projection is not None and isinstance(projection.bounds, dict):
            extra = [n for n in projection.bounds if n not in self.adaptation.parameters]
            if extra:
                problems.append(f"adaptation.projection.bounds: {extra} are not adapted parameters")
        current = self.plant.current
        if current is not None and current.gauss_markov is not None and self.simulation.integrator == "rk4":
            ratio = current.gauss_markov.sample_time / self.simulation.step
            if abs(ratio - round(ratio)) > 1e-9 * ratio:
                problems.append(f"plant.current.gauss_markov.sample_time: {current.gauss_markov.sample_time} must "
                                f"be a multiple of simulation.step ({self.simulation.step}) so that the kinks of "
                                "the piecewise-linear current fall on RK4 step boundaries")
        return problems


def _check_scaling(scaling, duration: float) -> list[str]:
    """S(t) must be nonsingular over the whole run (sampled finely)."""
    t = ca.SX.sym("t")
    full = isinstance(scaling[0], list)
    rows = scaling if full else [[e if i == j else 0.0 for j in range(6)] for i, e in enumerate(scaling)]
    S = ca.vertcat(*[ca.horzcat(*[parse_expression(e, {"t": t}) for e in row]) for row in rows])
    fn = ca.Function("S", [t], [S])
    times = np.linspace(0.0, duration, 2001)
    values = np.array(fn.map(times.size)(times)).reshape(6, times.size, 6).transpose(1, 0, 2)

    def singular(ti, smallest):
        return [f"reference.scaling: S(t) is singular at t = {ti:.4g} s (smallest singular value "
                f"{smallest:.3g}); eq. (5) needs S(t) nonsingular over the whole run 0..{duration} s"]

    def relative_smallest(Si):
        sv = np.linalg.svd(Si, compute_uv=False)
        return sv[-1] / max(sv[0], 1.0), sv[-1]

    sigma = np.empty(times.size)
    det = np.empty(times.size)
    for k, (ti, Si) in enumerate(zip(times, values)):
        if not np.all(np.isfinite(Si)):
            return [f"reference.scaling: S(t) is not finite at t = {ti:.4g} s"]
        sigma[k], smallest = relative_smallest(Si)
        if sigma[k] <= 1e-9:
            return singular(ti, smallest)
        det[k] = np.linalg.det(Si)
    # S(t) can pass through a singularity between two samples (e.g. 1 - 0.1 t at t = 10):
    # det S changes sign there, or the smallest singular value dips; refine each grid minimum.
    flips = np.nonzero(np.sign(det[:-1]) != np.sign(det[1:]))[0]
    if flips.size:
        a, b = times[flips[0]], times[flips[0] + 1]
        root = brentq(lambda s: np.linalg.det(np.array(fn(s))), a, b)
        return singular(root, relative_smallest(np.array(fn(root)))[1])
    n = times.size
    for k in range(n):
        left = sigma[k - 1] if k > 0 else np.inf
        right = sigma[k + 1] if k < n - 1 else np.inf
        if (sigma[k] < left and sigma[k] <= right) or (k == 0 and sigma[0] < right):
            # ternary search: unlike Brent's method it also closes in on a kink such as |t - c|
            lo, hi = times[max(k - 1, 0)], times[min(k + 1, n - 1)]
            for _ in range(90):
                m1, m2 = lo + (hi - lo) / 3, hi - (hi - lo) / 3
                if relative_smallest(np.array(fn(m1)))[0] <= relative_smallest(np.array(fn(m2)))[0]:
                    hi = m2
                else:
                    lo = m1
            at = 0.5 * (lo + hi)
            if relative_smallest(np.array(fn(at)))[0] <= 1e-9:
                return singular(at, relative_smallest(np.array(fn(at)))[1])
    return []


def _waypoint_depth_range(waypoints, z0: float, duration: float, margin: float = 50.0) -> tuple[float, float]:
    """As reference_checks.depth_range, for the depth of a waypoint path (sampled over the run)."""
    from .waypoints import natural_cubic_spline

    t = ca.SX.sym("t")
    z = ca.Function("z", [t], [natural_cubic_spline(t, waypoints.times, [pose[2] for pose in waypoints.poses])])
    samples = np.array(z.map(2001)(np.linspace(0.0, duration, 2001))).ravel()
    return float(min(samples.min(), z0)) - margin, float(max(samples.max(), z0)) + margin


def _is_union_tag(item) -> bool:
    return isinstance(item, str) and (item in ("float", "str") or "[" in item or item.startswith("constrained-"))


def _union_noise(errors: list[dict]) -> set[int]:
    """Indices of 'wrong type' errors from a union member when another member of the same
    union reports a specific problem (e.g. kp: [700, -1] is not 'a valid number', but its
    [1] must be > 0: only the second is worth reporting)."""
    def split(loc):
        for i, item in enumerate(loc):
            if _is_union_tag(item):
                return loc[:i], item
        return None, None

    noise = set()
    for i, a in enumerate(errors):
        prefix, tag = split(a["loc"])
        if prefix is None or not a["type"].endswith("_type"):
            continue
        for b in errors:
            p2, t2 = split(b["loc"])
            if p2 == prefix and t2 != tag and not b["type"].endswith("_type"):
                noise.add(i)
                break
    return noise


def _key_path(loc: tuple) -> str:
    parts: list[str] = []
    for i, item in enumerate(loc):
        if isinstance(item, int):
            parts.append(f"[{item}]")
        elif i > 0 and isinstance(loc[i - 1], int) and item in REGION_TYPES:
            continue  # the discriminator tag pydantic inserts for tagged unions
        elif _is_union_tag(item):
            continue  # the member tag pydantic inserts for plain unions ('float', 'list[...]')
        else:
            parts.append(("." if parts else "") + str(item))
    return "".join(parts)


_SUBPATH = re.compile(
    r"^(?:(?P<index>(?:\[\d+\])+) |(?P<key>[A-Za-z_]\w*(?:\[\d+\])*(?:\.[A-Za-z_]\w*(?:\[\d+\])*)*): )"
    r"(?P<reason>.*)$", re.S)


_BOUND_TYPES = {"greater_than": ("gt", "greater than"), "greater_than_equal": ("ge", "greater than or equal to"),
                "less_than": ("lt", "less than"), "less_than_equal": ("le", "less than or equal to")}


def format_validation_error(error: ValidationError) -> list[tuple[str, str]]:
    """(key path, reason) for each problem in a pydantic ValidationError."""
    problems = []
    errors = error.errors()
    noise = _union_noise(errors)
    for index, item in enumerate(errors):
        if index in noise:
            continue
        message = item["msg"]
        for prefix in ("Value error, ", "Assertion failed, "):
            if message.startswith(prefix):
                message = message[len(prefix):]
        path = _key_path(item["loc"])
        if item["type"] == "extra_forbidden":
            message = "unknown key (check its spelling; every key is in docs/config.md)"
        elif item["type"] == "missing":
            message = "required value is missing"
        elif item["type"] == "union_tag_invalid":
            given = (item.get("ctx") or {}).get("tag", "?")
            message = f"unknown region type {given!r}; use one of {', '.join(REGION_TYPES)}"
        elif item["type"] in _BOUND_TYPES and isinstance((item.get("ctx") or {}).get(_BOUND_TYPES[item["type"]][0]),
                                                         (int, float)):
            key, words = _BOUND_TYPES[item["type"]]
            message = f"Input should be {words} {item['ctx'][key]:g}, got {item['input']!r}"[:300]
        elif item["type"] == "union_tag_not_found":
            message = f"region needs a 'type' ({', '.join(REGION_TYPES)})"
        # model-level cross checks come joined with ' | ' and carry their own paths
        for part in message.split(" | "):
            if path == "" and ": " in part and re.fullmatch(r"[A-Za-z_][\w.\[\]]*", part.split(": ", 1)[0]):
                sub, reason = part.split(": ", 1)
                problems.append((sub, reason))
            elif (m := _SUBPATH.match(part)) and path:
                # a per-entry problem of a list/model validator: '[2] reason' or 'structure.mass[0]: reason'
                sub = m.group("index") or "." + m.group("key")
                problems.append((path + sub, m.group("reason")))
            else:
                problems.append((path, part))
    return problems


def load_config(source: str | Path | dict | Config, overrides: list[str] | None = None) -> Config:
    """Load and validate a config from a YAML file, a YAML string's dict, or a dict.

    ``overrides``: ``KEY=VALUE`` assignments applied before validation (see
    :func:`apply_overrides`), as ``regiontrack run --set`` passes them.

    Raises
    ------
    ConfigError
        Listing every problem with its key path.
    """
    if isinstance(source, Config):
        if not overrides:
            return source
        source = source.model_dump(mode="json")
    name = None
    if isinstance(source, (str, Path)):
        path = Path(source)
        name = str(path)
        if not path.is_file():
            raise ConfigError([("", f"no such config file: {path}")], name)
        try:
            data = read_yaml(path)
        except SourceError as exc:
            raise ConfigError([("", str(exc))], name) from None
        except OSError as exc:
            raise ConfigError([("", f"cannot read the file: {exc.strerror or exc}")], name) from None
    else:
        data = source
        try:
            check_size(data)
        except SourceError as exc:
            raise ConfigError([("", str(exc))], name) from None
    if data is None:
        raise ConfigError([("", "the config is empty")], name)
    if not isinstance(data, dict):
        raise ConfigError([("", f"the config must be a mapping of keys to values, not a {type(data).__name__}")],
                          name)
    if overrides:
        data = apply_overrides(data, overrides, name)
    data = _cap_duration(data)
    try:
        return Config.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc), name) from None
    except (ArithmeticError, RecursionError) as exc:   # a safety net: numbers the bounds above did not catch
        raise ConfigError([("", f"the config's numbers cannot be checked ({type(exc).__name__}: {exc})")],
                          name) from None


#: environment variable: a cap (s) on simulation.duration of every config loaded, so that the
#: README's commands can be run verbatim (tests/test_readme.py) in seconds; unset: no cap
MAX_DURATION_ENV = "REGIONTRACK_MAX_DURATION"


def _cap_duration(data: dict) -> dict:
    """``data`` with simulation.duration at most ``$REGIONTRACK_MAX_DURATION`` (when set)."""
    import os

    cap = os.environ.get(MAX_DURATION_ENV)
    simulation = data.get("simulation")
    if not cap or not isinstance(simulation, dict) or not isinstance(simulation.get("duration"), (int, float)):
        return data
    try:
        limit = float(cap)
    except ValueError:
        raise ConfigError([("", f"${MAX_DURATION_ENV} = {cap!r} is not a number of seconds")]) from None
    if simulation["duration"] <= limit:
        return data
    return {**data, "simulation": {**simulation, "duration": limit}}


# --------------------------------------------------------------------------- --set KEY=VALUE
_OVERRIDE_PATH = re.compile(r"[A-Za-z_]\w*(?:\[\d+\])*(?:\.[A-Za-z_]\w*(?:\[\d+\])*)*")


def _path_tokens(path: str) -> list[str | int]:
    return [int(tok[1:-1]) if tok.startswith("[") else tok for tok in re.findall(r"\[\d+\]|[A-Za-z_]\w*", path)]


def _unwrap(annotation) -> list:
    """The alternatives of an annotation, without Annotated/Optional wrappers."""
    from typing import get_args, get_origin

    if get_origin(annotation) is Annotated:
        return _unwrap(get_args(annotation)[0])
    if get_origin(annotation) is Union or type(annotation).__name__ == "UnionType":
        return [a for arg in get_args(annotation) for a in _unwrap(arg)]
    if isinstance(annotation, str) and annotation == "RegionConfig":   # the forward reference
        return _unwrap(RegionConfig)
    return [annotation]


def _resolve_key(alternatives: list, key, value, where: str) -> list:
    """The annotation alternatives one key (or list index) deeper; raises ValueError naming the path."""
    from typing import get_args, get_origin

    if isinstance(key, int):
        items = [get_args(a)[0] for a in alternatives if get_origin(a) is list]
        if not items:
            raise ValueError(f"{where or 'the config'} is not a list")
        if isinstance(value, list) and not 0 <= key < len(value):
            raise ValueError(f"index [{key}] is out of range: {where} has {len(value)} entries")
        return [a for item in items for a in _unwrap(item)]
    mappings = [get_args(a)[1] for a in alternatives if get_origin(a) is dict]
    if mappings:
        return [a for m in mappings for a in _unwrap(m)]
    models = [a for a in alternatives if isinstance(a, type) and issubclass(a, BaseModel)]
    if not models:
        raise ValueError(f"{where} is a value, not a mapping with keys")
    if len(models) > 1 and isinstance(value, dict) and "type" in value:   # a region: its type decides
        models = [m for m in models if value["type"] in _unwrap(m.model_fields["type"].annotation)[0].__args__] or models
    fields = [m.model_fields[key].annotation for m in models if key in m.model_fields]
    if not fields:
        known = sorted({k for m in models for k in m.model_fields})
        raise ValueError(f"unknown key path: {where + '.' if where else ''}{key} is not a key "
                         f"(known here: {', '.join(known)})")
    return [a for f in fields for a in _unwrap(f)]


def apply_overrides(data: dict, overrides: list[str], source: str | None = None) -> dict:
    """A copy of the raw config ``data`` with each ``KEY=VALUE`` set (values parsed as YAML).

    Keys are paths as in error messages (``controller.Kv[0]``, ``regions[1].radius``,
    ``simulation.duration``); a path the schema does not have, or a list index out of
    range, is a :class:`ConfigError` naming it.  Missing mappings on the way are created.
    """
    import copy

    data = copy.deepcopy(data)
    problems = []
    for assignment in overrides:
        key, sep, text = assignment.partition("=")
        key = key.strip()
        if not sep or not _OVERRIDE_PATH.fullmatch(key):
            problems.append(("--set", f"{assignment!r} is not KEY=VALUE with KEY a path such as "
                                      "simulation.duration or regions[1].radius"))
            continue
        try:
            value = parse_yaml_text(text) if text.strip() else None
        except SourceError as exc:
            problems.append((key, f"--set value {text!r} is not valid YAML: {exc}"))
            continue
        tokens = _path_tokens(key)
        node, alternatives, where = data, [Config], ""
        try:
            for depth, tok in enumerate(tokens):
                alternatives = _resolve_key(alternatives, tok, node, where)
                where += f"[{tok}]" if isinstance(tok, int) else (f".{tok}" if where else tok)
                if depth == len(tokens) - 1:
                    node[tok] = value
                elif isinstance(tok, int) or isinstance(node.get(tok), (dict, list)):
                    node = node[tok]
                elif node.get(tok) is None:
                    node[tok] = node = {}
                else:
                    raise ValueError(f"{where} is a value, not a mapping with keys")
        except ValueError as exc:
            problems.append((key, f"--set: {exc}"))
    if problems:
        raise ConfigError(problems, source)
    return data
