"""The export's documents, filled from data: ``@KEY@`` files and jinja2 templates (``templates/``).

The C sources, Makefile, CMake and shell/awk files of ``templates/`` take ``@KEY@`` placeholders
(their ``$(VAR)``, shell ``$x`` and awk ``$1`` would need escaping in a template engine);
``README.md.j2``, ``sim_config.h.j2`` and ``test_vectors.h.j2`` are jinja2 templates with
:class:`jinja2.StrictUndefined`, so a name missing from the data is an error, not an empty string.
The README is rendered from the content of ``export.json`` alone, so every number it states is
one the export measured or recorded there.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import casadi as ca
import jinja2
import numpy as np

from ..kinematics import PITCH_LIMIT
from ..model import ODIN_PARAMETERS
from ..vehicles import load_preset
from .accuracy import M4_SELF_CHECK_TOLERANCE, TAU_TOLERANCE, TEST_VECTOR_STATES, TRAJECTORY_POSITION_TOLERANCE
from .csource import c_comment, c_list, c_matrix, c_real, c_string
from .errors import EmbeddedExportError
from .functions import CONTROLLER, PLANT, PLANT_RK4

__all__ = ["TEMPLATE_DIR", "TEMPLATE_FILES", "about", "render_readme", "render_template", "sim_config_header",
           "substitute", "template_values", "vectors_header"]

TEMPLATE_DIR = Path(__file__).with_name("templates")

#: Where each ``@KEY@`` template goes in the exported folder.
TEMPLATE_FILES = {
    "regiontrack_controller.h": "src/regiontrack_controller.h",
    "regiontrack_controller.c": "src/regiontrack_controller.c",
    "regiontrack_plant.h": "src/regiontrack_plant.h",
    "regiontrack_plant.c": "src/regiontrack_plant.c",
    "main.c": "examples/main.c",
    "eval.c": "tools/eval.c",
    "bench.c": "tools/bench.c",
    "check_symbols.sh": "tools/check_symbols.sh",
    "count_region.awk": "tools/count_region.awk",
    "m4_main.c": "m4/m4_main.c",
    "pil_main.c": "m4/pil_main.c",
    "size_probe.c": "m4/size_probe.c",
    "startup.S": "m4/startup.S",
    "m4.ld": "m4/m4.ld",
    "Makefile": "Makefile",
    "CMakeLists.txt": "CMakeLists.txt",
    "arm-none-eabi-cortex-m4f.cmake": "cmake/arm-none-eabi-cortex-m4f.cmake",
}


def _measured(value, spec: str = ".3g", unit: str = "") -> str:
    """``value`` formatted with ``spec`` and ``unit``, or "not measured" for None."""
    if value is None:
        return "not measured"
    return f"{value:{spec}}{unit}"


_ENVIRONMENT = jinja2.Environment(
    loader=jinja2.FileSystemLoader(TEMPLATE_DIR), undefined=jinja2.StrictUndefined, autoescape=False,
    keep_trailing_newline=True, trim_blocks=True, lstrip_blocks=True)
_ENVIRONMENT.filters.update(fmt=_measured, pyrepr=repr, c_comment=c_comment, c_real=c_real, c_list=c_list,
                            c_matrix=c_matrix)


def render_template(name: str, data: Mapping[str, Any]) -> str:
    """Render the jinja2 template ``templates/<name>`` with ``data`` (StrictUndefined)."""
    return _ENVIRONMENT.get_template(name).render(**data)


def substitute(template: str, values: Mapping[str, str], origin: str) -> str:
    """Fill the ``@KEY@`` placeholders of ``template``; an unknown one is an error naming ``origin``."""
    def replace(match):
        key = match.group(1)
        if key not in values:
            raise EmbeddedExportError(f"template {origin} uses unknown placeholder @{key}@")
        return str(values[key])

    return re.sub(r"@([A-Z][A-Z0-9_]*)@", replace, template)


def parameter_info(name: str, preset: str | None = None) -> tuple[str, str]:
    """Unit and meaning of an adapted parameter (from the vehicle preset, ODIN's table or the config)."""
    if preset is not None and name in load_preset(preset).parameters:
        return load_preset(preset).info(name)
    if preset is None and name in ODIN_PARAMETERS:
        _, unit, meaning = ODIN_PARAMETERS[name]
        return unit, meaning
    return "(config)", "parameter defined by the config's vehicle.parameters"


def _theta_macro(name: str) -> str:
    return "RT_THETA_" + re.sub(r"\W", "_", name, flags=re.ASCII)


def parameter_table(system) -> list[dict[str, Any]]:
    """One row per adapted parameter: index, macro, name, unit, meaning, config value, theta_hat(0)."""
    rows = []
    for i, name in enumerate(system.parameter_names):
        unit, meaning = parameter_info(name, system.config.vehicle.preset)
        rows.append({"index": i, "macro": _theta_macro(name), "name": name, "unit": unit, "meaning": meaning,
                     "value": float(system.theta_true[i]), "initial": float(system.theta_hat0[i])})
    return rows


def about(system, cfg, rt_version: str) -> dict[str, Any]:
    """The facts of the export besides the measurements, for export.json and the README."""
    return {
        "description": cfg.description,
        "rt_version": rt_version,
        "casadi_version": ca.CasadiMeta.version(),
        "step": float(cfg.simulation.step),
        "duration": float(cfg.simulation.duration),
        "parameters": parameter_table(system),
        "test_vector_states": TEST_VECTOR_STATES,
        "tolerances": {"tau": TAU_TOLERANCE, "trajectory_position": TRAJECTORY_POSITION_TOLERANCE,
                       "m4_self_check": M4_SELF_CHECK_TOLERANCE},
    }


def template_values(system, cfg, precision: str, target: str, work, rt_version: str) -> dict[str, str]:
    """The ``@KEY@`` values of the C, Makefile and CMake templates."""
    names = system.parameter_names
    macros = [f"#define {row['macro']} {row['index']}   /**< "
              f"{c_comment(row['name'] + ' [' + row['unit'] + ']: ' + row['meaning'])} */"
              for row in parameter_table(system)]
    c, p, r = work[CONTROLLER], work[PLANT], work[PLANT_RK4]
    return {
        "RT_VERSION": rt_version,
        "CASADI_VERSION": ca.CasadiMeta.version(),
        "CONFIG_NAME": re.sub(r"[^A-Za-z0-9_]", "_", cfg.name),
        "PRECISION": precision,
        "REAL_TYPE": precision,
        "INT_TYPE": "int",
        "REAL_IS_FLOAT": "1" if precision == "float" else "0",
        "N_THETA": str(len(names)),
        "N_THETA_ALLOC": str(max(1, len(names))),
        "SZ_ARG": str(c["sz_arg"]), "SZ_RES": str(c["sz_res"]),
        "SZ_IW": str(c["sz_iw"]), "SZ_W": str(c["sz_w"]),
        "PLANT_SZ_ARG": str(p["sz_arg"]), "PLANT_SZ_RES": str(p["sz_res"]),
        "PLANT_SZ_IW": str(p["sz_iw"]), "PLANT_SZ_W": str(p["sz_w"]),
        "RK4_SZ_ARG": str(r["sz_arg"]), "RK4_SZ_RES": str(r["sz_res"]),
        "RK4_SZ_IW": str(r["sz_iw"]), "RK4_SZ_W": str(r["sz_w"]),
        "THETA_INDEX_MACROS": "\n".join(macros) if macros else "/* (no adapted parameters) */",
        "THETA_NOMINAL": c_list(system.theta_true, precision, per_line=10**6),
        "THETA_HAT0": c_list(system.theta_hat0, precision, per_line=10**6),
        "THETA_NAMES": ", ".join(c_string(name) for name in names) if names else "0",
        "DEFAULT_GOAL": "host" if target == "host" else "m4",
    }


def sim_config_header(system, cfg, precision: str, rt_version: str) -> str:
    """``examples/sim_config.h``: the config's simulation settings and initial state for the example."""
    sim = cfg.simulation
    return render_template("sim_config.h.j2", {
        "config_name": cfg.name, "rt_version": rt_version, "precision": precision,
        "duration": sim.duration, "step": sim.step, "output_step": sim.output_step,
        "samples": int(round(sim.duration / sim.output_step)),
        "steps_per_sample": int(round(sim.output_step / sim.step)),
        "max_speed": float(sim.sanity.max_speed), "max_parameter": float(sim.sanity.max_parameter),
        "min_cos_pitch": math.cos(PITCH_LIMIT), "x0": system.x0[:system.state.theta_hat.stop]})


def vectors_header(system, states: Mapping[str, np.ndarray], tau_ref, precision: str, rt_version: str) -> str:
    """``m4/test_vectors.h``: controller inputs and CasADi's tau at them, for the M4 self-check and bench."""
    return render_template("test_vectors.h.j2", {
        "n": len(states["t"]), "rt_version": rt_version, "precision": precision,
        "tolerance": M4_SELF_CHECK_TOLERANCE[precision], "width": max(1, system.n_theta), **states,
        "tau_ref": tau_ref})


def render_readme(export_json: Mapping[str, Any]) -> str:
    """The README.md of an export from the content of its export.json (nothing else)."""
    return render_template("README.md.j2", export_json)
