"""The config reference, ``docs/config.md``, generated from the pydantic schema.

Every key of :class:`regiontrack.config.Config` with its type and default comes
from the schema itself; units, frames and meanings come from :data:`NOTES`
(keyed ``Model.field``) and the models' docstrings.  ``python -m
regiontrack.config_docs > docs/config.md`` regenerates the file; a test fails
when the file and the schema disagree, or when a key has no note.
"""

from __future__ import annotations

import inspect
import sys
import types
import typing

from pydantic import BaseModel
from pydantic_core import PydanticUndefined

from . import config as schema

__all__ = ["NOTES", "render", "undocumented"]

_S = "relative to the moving reference point eta_o(t) and scaled by S(t): the region is S(t) (eta - eta_o(t))"
#: unit, frame and meaning of each key ("Model.field"); every key of the schema needs one
NOTES = {
    "Config.name": "names the default output folder `results/<name>` and the compiled library; 1-64 ASCII "
                   "letters, digits, `_` or `-`, starting with a letter or digit",
    "Config.description": "free text (README of an export)",
    "Config.vehicle": "the vehicle model (section below)",
    "Config.adaptation": "adapted parameters theta_d and the update law, eq. (18)",
    "Config.controller": "gains of the control law, eq. (17)",
    "Config.reference": "the moving reference eta_o(t) and the scaling S(t), eq. (5)",
    "Config.regions": "the regions, each one or more region functions f_i(dEtaS) <= 0 (section Regions)",
    "Config.initial_state": "eta(0), v(0)",
    "Config.simulation": "integrator, step, duration, sanity bounds",
    "Config.metrics": "how 'inside' is judged",
    "Config.pipe": "a pipe of two diameters, for the clearance metric and plots (earth frame, m)",
    "Config.plots": "figures",
    "Config.plant": "plant realism beyond the paper (off by default)",
    "VehicleConfig.preset": "a vehicle preset (`odin`, `bluerov2_heavy`, ...); without one, ODIN",
    "VehicleConfig.parameters": "physical parameter values by name (SI: kg, kg m^2, N s/m, N s^2/m^2, N, m); "
                                "every name given must appear in the structure",
    "VehicleConfig.structure": "how M, D(v), g(eta) are made of the parameters (expressions of their names)",
    "VehicleConfig.hull_radius": "m; the hull as a sphere, for the clearance to obstacles",
    "AdaptationConfig.parameters": "names of the adapted parameters theta_d (vehicle parameters)",
    "AdaptationConfig.gain": "Ld of eq. (18): one number, or one per adapted parameter",
    "AdaptationConfig.initial_estimate": "theta_hat(0): a fraction of the true values, or values by name "
                                         "(units of the parameters)",
    "AdaptationConfig.projection": "optional smooth projection of theta_hat onto a box",
    "AdaptationConfig.leakage": "optional sigma- or e-modification",
    "ProjectionConfig.bounds": "[a, b] fractions of the nominal values, or name -> [lo, hi] (parameter units)",
    "ProjectionConfig.margin": "fraction of the box width where outward updates fade out",
    "LeakageConfig.type": "`sigma`: w = 1; `e`: w = |s|",
    "LeakageConfig.gain": "the leak rate (1/s for sigma; s/m for e)",
    "LeakageConfig.target": "theta_0 of the leak: the initial estimate or the nominal values",
    "ControllerConfig.type": "`region` (the paper), `point` (adaptive point tracking), `pd` (PD + gravity), "
                             "or the sliding-mode variants",
    "ControllerConfig.Kv": "Kv of eq. (17), six entries: N s/m (surge, sway, heave), N m s/rad (roll, pitch, yaw)",
    "ControllerConfig.alpha": "alpha of eq. (11): 1/s, the weight of the region error in v_r",
    "ControllerConfig.Kp": "pd only: N/m (positions), N m/rad (angles), earth frame",
    "ControllerConfig.Kd": "pd only: N s/m, N m s/rad (default Kv)",
    "ControllerConfig.point": "how `type: point` shrinks the regions to their centres",
    "PointConfig.size": "m or rad: the shrunk region's half-width / radius",
    "PointConfig.transition": "m or rad: where the point tracker's potential turns linear",
    "ReferenceConfig.eta_o": "six expressions of t (s) (or give waypoints): x, y, z (m, earth frame NED, z down), "
                             "phi, theta, psi (rad); smooth over the run, pitch away from +-pi/2",
    "ReferenceConfig.waypoints": "instead of eta_o: a path through poses, a natural cubic spline (C^2) in t",
    "WaypointsConfig.times": "s, strictly increasing (at least two)",
    "WaypointsConfig.poses": "one [x, y, z, phi, theta, psi] per time: m (earth frame NED) and rad",
    "Config.parameters": "key paths of numbers that are runtime parameters (an input p of the compiled "
                         "functions and of the firmware), e.g. `[controller.Kv, regions[0].half_widths]`",
    "ReferenceConfig.scaling": "S(t): six diagonal expressions of t, or a 6x6 matrix; dimensionless, "
                               "nonsingular and smooth over the run",
    "InitialStateConfig.eta": "eta(0): m (earth frame, NED) and rad; constant expressions such as `pi/18`",
    "InitialStateConfig.v": "v(0): m/s (surge, sway, heave) and rad/s (roll, pitch, yaw rates), body frame",
    "SimulationConfig.duration": "s; a whole number of output steps",
    "SimulationConfig.integrator": "`rk4` (fixed step, compiled loop), `cvodes` (stiff BDF), `dop853` (compiled "
                                   "embedded RK 8(5,3)) or `auto` (dop853, CVODES BDF while stiff; what `regiontrack "
                                   "run` uses for an rk4 config certain to diverge)",
    "SimulationConfig.step": "s, the RK4 step; output_step must be a multiple",
    "SimulationConfig.output_step": "s between saved samples",
    "SimulationConfig.rtol": "cvodes/dop853/auto relative tolerance (dimensionless, < 1)",
    "SimulationConfig.atol": "cvodes/dop853/auto absolute tolerance (units of each state: m, rad, m/s, ...)",
    "SimulationConfig.max_num_steps": "cvodes steps per output interval",
    "SimulationConfig.chunk": "s of simulated time per call into C (default 1 s rk4, 5 s cvodes); bounded so "
                              "that a call holds at most 100,000 samples",
    "SimulationConfig.sanity": "bounds past which a run is declared divergent",
    "SanityConfig.max_position_error": "m, |eta_1..3 - eta_o| (earth frame); checked at the samples",
    "SanityConfig.max_speed": "m/s or rad/s, |v_i| (body frame); with rk4 checked after every step",
    "SanityConfig.max_parameter": "|theta_hat_i| (parameter units); checked at the samples",
    "MetricsConfig.entry_tolerance": "m or rad: region function i counts as satisfied when "
                                     "f_i <= tol |grad f_i| (a world distance past the boundary)",
    "PipeConfig.large_diameter": "m", "PipeConfig.small_diameter": "m",
    "PipeConfig.joint_x": "m, x of the joint between the two diameters (earth frame)",
    "PipeConfig.center": "m, (y, z) of the pipe's axis (earth frame)",
    "PipeConfig.x_start": "m, where the drawn pipe starts", "PipeConfig.x_end": "m, where it ends",
    "PlotConfig.instants": "s, one snapshot figure per instant (default: four evenly spaced)",
    "PlotConfig.z_up": "draw the NED z axis increasing upward as the paper's figures do (default: depth downward)",
    "PlotConfig.error_window": "s shown in the error plots (paper: 20 s)",
    "PlotConfig.pdf": "also write PDF figures",
    "PlantConfig.added_mass": "M_A diagonal: kg (surge, sway, heave), kg m^2 (roll, pitch, yaw); used with a current",
    "PlantConfig.current": "an ocean current (earth frame)",
    "PlantConfig.thrusters": "thrusters with allocation, saturation and lag",
    "CurrentConfig.velocity": "m/s, constant current (north, east, down)",
    "CurrentConfig.gauss_markov": "a first-order Gauss-Markov component",
    "CurrentConfig.depth_factor": "dimensionless expression of the depth z (m, positive down); smooth over the "
                                  "depths the run visits",
    "GaussMarkovConfig.sigma": "m/s, stationary standard deviation per axis (or one for all)",
    "GaussMarkovConfig.time_constant": "s", "GaussMarkovConfig.seed": "random seed",
    "GaussMarkovConfig.sample_time": "s, grid of the pre-generated process (linear in between)",
    "ThrusterConfig.lever_arm": "m, places the default ODIN layout",
    "ThrusterConfig.positions": "m, n x 3, body frame", "ThrusterConfig.directions": "n x 3 unit vectors, body frame",
    "ThrusterConfig.limit": "N per thruster (one number or one per thruster)",
    "ThrusterConfig.time_constant": "s, first-order lag (none: instantaneous)",
    "ThrusterConfig.reverse_limit": "N per thruster in reverse (none: the same as limit)",
    "ThrusterConfig.dead_band": "N: commands with |f| <= dead_band produce no thrust",
    "ThrusterConfig.allocation": "`pseudo_inverse`, or `saturation_aware` (bounded least squares)",
    "ThrusterConfig.iterations": "saturation_aware: projected-gradient steps",
    "ControllerConfig.damping_schedule": "optional: a lower damping Kv_in deep inside the region",
    "ControllerConfig.sliding_mode": "switching gains of `type: smc` / `stsmc`",
    "DampingScheduleConfig.inside": "Kv_in, six entries >= 0 (units of Kv)",
    "DampingScheduleConfig.width": "the blend layer's depth (m, rad): one number or one per region",
    "DampingScheduleConfig.layer": "inside: w = 1 on the boundary, 0 deeper than width; outside: w = 0 on and "
                                   "inside the boundary, 1 beyond width outside",
    "DampingScheduleConfig.dead_band": "m/s, rad/s (one or 6): the inside damping acts on s - b tanh(s/b)",
    "SlidingModeConfig.gain": "smc: K of -K sat(s/layer) (N, N m); stsmc: k1 of -k1 |s|^(1/2) sign(s)",
    "SlidingModeConfig.integral_gain": "stsmc only: k2 of z' = -k2 sign(s) (N/s, N m/s)",
    "SlidingModeConfig.layer": "m/s, rad/s: boundary layer width of sign(s)",
    "StructureConfig.mass": "lumped form: the diagonal of M (6 expressions; kg, kg m^2)",
    "StructureConfig.linear_damping": "the diagonal of D_L (6 expressions; N s/m, N m s/rad)",
    "StructureConfig.quadratic_damping": "the diagonal of D_Q (6 expressions; N s^2/m^2, N m s^2/rad^2)",
    "StructureConfig.restoring": "lumped form: the four restoring-force expressions (N, N m)",
    "StructureConfig.rigid_body": "general form: mass, inertia, centre of gravity",
    "StructureConfig.added_mass": "general form: M_A diagonal magnitudes (kg, kg m^2), body frame",
    "StructureConfig.hydrostatics": "general form: weight, buoyancy (N), centre of buoyancy (m)",
    "RigidBodyConfig.mass": "kg", "RigidBodyConfig.inertia": "kg m^2 about the body origin: 3 diagonal entries "
                                                             "or a symmetric 3x3 matrix",
    "RigidBodyConfig.center_of_gravity": "m, r_g, body frame",
    "HydrostaticsConfig.weight": "N", "HydrostaticsConfig.buoyancy": "N",
    "HydrostaticsConfig.center_of_buoyancy": "m, r_b, body frame",
    "ThrusterConfig.thrust_curve": "N: coefficients c_1, c_2, ... of the thrust F(u) = sum c_k u^k of the command u "
                                   "in [-1, 1]",
    "ThrusterConfig.curve_compensated": "invert the thrust curve in the loop (else leave it uncompensated)",
    "Config.fleet": "a group of vehicles in the common region (docs/fleet.md)",
    "FleetConfig.count": "N identical vehicles", "FleetConfig.min_distance": "m, r: the pair potential acts "
                                                                           "below this distance",
    "FleetConfig.neighbour_radius": "m, r_N >= r (default r)",
    "FleetConfig.pair_gain": "k of Q_ij = k/2 max(0, r^2 - |p_i - p_j|^2)^2 (1/m^4 per unit of v_r)",
    "FleetConfig.gamma": "pair gain in v_r (1/s; default controller.alpha)",
    "FleetConfig.neighbours": "`all`, or the k nearest at t = 0", "FleetConfig.initial": "start positions",
    "FleetConfig.vehicles": "one entry per vehicle (overrides)",
    "FleetInitialConfig.layout": "`grid`, `random` or `list`", "FleetInitialConfig.center": "m, earth frame",
    "FleetInitialConfig.spacing": "m between grid neighbours", "FleetInitialConfig.extent": "m, random cube half-width",
    "FleetInitialConfig.seed": "random layout seed", "FleetInitialConfig.positions": "m, earth frame, one per vehicle",
    "FleetVehicleConfig.name": "a label", "FleetVehicleConfig.preset": "this vehicle's preset",
    "FleetVehicleConfig.eta": "eta(0): m, rad (earth frame)", "FleetVehicleConfig.v": "v(0): m/s, rad/s (body frame)",
    "FleetVehicleConfig.parameters": "overrides of vehicle.parameters (SI)",
    "FleetVehicleConfig.hull_radius": "m",
}
#: per region type: what its numbers mean.  Units of kp follow from eq. (10)-(11): alpha (1/s) times
#: dXi = sum kp max(0, f) df/d dEtaS is a velocity, so kp f |df/d dEtaS| is a length (m) or angle (rad)
REGION_NOTES = {
    "BoxConfig": ("f_j = (dEtaS_j - c_j)^2 - b_j^2 per coordinate, " + _S + "; half_widths b_j and center c_j in "
                  "m (x, y, z) or rad (angles); f in m^2 or rad^2, so kp in 1/m^2 or 1/rad^2 and potential_limit "
                  "in m^2 or rad^2"),
    "SphereConfig": ("f = |dEtaS - c|^2 - r^2 over the listed coordinates, " + _S + "; radius and center in m; "
                     "kp in 1/m^2, potential_limit in m^2"),
    "EllipsoidConfig": ("f = sum ((dEtaS_j - c_j)/a_j)^2 - 1, " + _S + "; semi_axes a_j and center in m; f is "
                        "dimensionless and its gradient in 1/m, so kp in m^2 and potential_limit dimensionless"),
    "CylinderConfig": ("f = squared distance to the axis minus r^2, " + _S + "; radius and center in m; kp in "
                       "1/m^2, potential_limit in m^2"),
    "DepthBandConfig": ("z_min <= dEtaS_z <= z_max: the limits are " + _S + " (not absolute depths); m; f in m^2, "
                        "kp in 1/m^2, potential_limit in m^2"),
    "HalfSpaceConfig": ("n . dEtaS <= offset, " + _S + "; normal dimensionless, offset in m; f in m, kp "
                        "dimensionless, potential_limit in m"),
    "IntersectionConfig": "all of the listed regions at once (their own units)",
}
_REGION_FIELDS = {"type": "the region type", "kp": "k_p of the potential k_p/2 max(0, f)^2, eq. (8) (units above)",
                  "potential_limit": "f beyond which the potential grows linearly (units of f, above)",
                  "coordinates": "which of x, y, z, phi, theta, psi", "center": "the centre (units above)",
                  "half_widths": "b_j (units above)", "radius": "m", "semi_axes": "m", "axis": "the axis direction",
                  "z_min": "m, relative (above)", "z_max": "m, relative (above)",
                  "normal": "coordinate -> component", "offset": "m", "regions": "the regions intersected"}


def _type_name(annotation) -> str:
    """A short readable type: ``list of float``, ``float or list of float``, ``'rk4' or 'cvodes'``."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin is typing.Annotated:
        return _type_name(args[0])
    if origin in (typing.Union, types.UnionType):
        return " or ".join(dict.fromkeys(_type_name(a) for a in args))
    if origin is typing.Literal:
        return " or ".join(repr(a) for a in args)
    if origin is list:
        return f"list of {_type_name(args[0])}"
    if origin is dict:
        return f"mapping {_type_name(args[0])} -> {_type_name(args[1])}"
    if annotation is type(None):
        return "none"
    if isinstance(annotation, type):
        return annotation.__name__
    return str(annotation).replace("typing.", "")


def _default(field) -> str:
    if field.default_factory is not None:
        try:
            value = field.default_factory()
        except TypeError:
            return "(see section)"
        if isinstance(value, BaseModel):
            return "(section defaults)"
        text = repr(value)
        return f"`{text}`" if len(text) <= 60 else f"`{text[:57]}...`"
    if field.default is PydanticUndefined:
        return "**required**"
    return f"`{field.default!r}`"


def _models() -> list[type[BaseModel]]:
    """Every model reachable from Config, in the order met (breadth first)."""
    order: list[type[BaseModel]] = []
    queue: list[type[BaseModel]] = [schema.Config]
    while queue:
        model = queue.pop(0)
        if model in order:
            continue
        order.append(model)
        for field in model.model_fields.values():
            for candidate in _nested(field.annotation):
                if candidate not in order:
                    queue.append(candidate)
    return order


def _nested(annotation) -> list[type[BaseModel]]:
    found = []
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    for arg in typing.get_args(annotation):
        found += _nested(arg)
    return found


def undocumented() -> list[str]:
    """Keys of the schema without a note (the test wants none)."""
    missing = []
    for model in _models():
        for name in model.model_fields:
            if model.__name__ in REGION_NOTES:
                if name not in _REGION_FIELDS:
                    missing.append(f"{model.__name__}.{name}")
            elif f"{model.__name__}.{name}" not in NOTES and not _extra_note(model, name):
                missing.append(f"{model.__name__}.{name}")
    return missing


def _extra_note(model, name) -> str:
    """Notes for models other issues add (sliding mode, damping schedules, general structure):
    their field's own description, if any."""
    field = model.model_fields[name]
    return field.description or ""


def render() -> str:
    lines = ["# Config reference", "",
             "<!-- generated by `python -m regiontrack.config_docs > docs/config.md` from the pydantic schema; "
             "tests/test_hardening.py fails when they disagree -->", "",
             "A config is YAML (numbers as YAML 1.2: `1e-3` is a number). Unknown keys are errors. Units are SI; "
             "the earth frame is NED (z down), the body frame surge-sway-heave. Expressions are strings of "
             "`+ - * / ^`, numbers, `pi` and `sin cos tan exp log sqrt abs tanh` of the named variable.", ""]
    for model in _models():
        doc = inspect.cleandoc(model.__doc__ or "").split("\n\n")[0].replace("\n", " ")
        lines += [f"## `{model.__name__}`", ""]
        if doc and not doc.startswith("Usage docs"):
            lines += [doc, ""]
        if model.__name__ in REGION_NOTES:
            lines += [f"Region numbers: {REGION_NOTES[model.__name__]}.", ""]
        lines += ["| key | type | default | unit, frame, meaning |", "| --- | --- | --- | --- |"]
        for name, field in model.model_fields.items():
            if model.__name__ in REGION_NOTES:
                note = _REGION_FIELDS.get(name, "")
            else:
                note = NOTES.get(f"{model.__name__}.{name}") or _extra_note(model, name)
            cell = note.replace("|", "\\|")
            lines.append(f"| `{name}` | {_type_name(field.annotation)} | {_default(field)} | {cell} |")
        lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.stdout.write(render())
