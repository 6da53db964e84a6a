"""Export the controller of a config as self-contained C for vehicle firmware.

:func:`export_controller` writes a folder that needs neither Python nor CasADi
at run time::

    OUT/
      README.md               how to call it, inputs/outputs with units, measured memory/size/time
      Makefile                host build (strict C99), example, checks, Cortex-M4F targets, QEMU
      CMakeLists.txt          host build; cmake/ has an arm-none-eabi toolchain file
      export.json             what was exported and everything measured, machine readable
      src/rt_controller_gen.[ch]      generated: (t, eta, v, theta_hat) -> (tau, theta_hat_dot, dxi, s)
      src/regiontrack_controller.[ch] hand-written API: init with caller work memory, eval, step
      src/rt_plant_gen.[ch]           generated plant (eta, v, tau, theta) -> (eta_dot, v_dot)  [SIL]
      src/rt_plant_rk4_gen.[ch]       generated RK4 step of the plant with tau held            [SIL]
      src/regiontrack_plant.[ch]      wrappers of the two                                      [SIL]
      examples/main.c, sim_config.h   closed loop (controller vs plant, RK4) -> CSV
      tools/eval.c, bench.c           evaluate at states from stdin; host ns per call
      tools/check_symbols.sh          nm: no heap; float builds: no double math
      m4/                             Cortex-M4F startup, linker script, QEMU test program

With ``precision="float"`` the generated code uses ``casadi_real float`` and
``casadi_int int``; CasADi's calls to ``sin``, ``cos``, ``tan``, ``fmax``, ...
are renamed to their ``float`` versions (``sinf``, ...) and its ``double``
literals get an ``f`` suffix, so no double-precision arithmetic is left (the
build adds ``-Wdouble-promotion -Wfloat-conversion -Werror`` and ``nm`` checks the
objects).  ``casadi_int`` is ``int`` for both precisions.

With ``measure=True`` (the default) the exporter builds what it wrote, checks
it and writes the numbers into README.md and export.json: the host build with
``-std=c99 -Wall -Wextra -Werror -pedantic``, ``tau`` against
``system.controller`` at random states, the symbol check, the host time per
call and, when ``arm-none-eabi-gcc`` / ``qemu-system-arm`` are installed, the
Cortex-M4F object sizes, stack use, and tau and instruction counts on an
emulated Cortex-M4F (instructions, not cycles).  ``verify_trajectory=True``
also runs the Python runner and compares the example's CSV with it.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import os
import re
import shlex
import shutil
import struct
import subprocess
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import casadi as ca
import numpy as np

from .config import Config, ConfigError, load_config
from .kinematics import PITCH_LIMIT
from .model import ODIN_PARAMETERS
from .vehicles import load_preset

__all__ = [
    "PRECISIONS",
    "TARGETS",
    "TAU_TOLERANCE",
    "TRAJECTORY_POSITION_TOLERANCE",
    "EmbeddedExportError",
    "ExportReport",
    "export_controller",
    "export_functions",
    "generate_c",
    "random_states",
    "to_single_precision",
    "read_m4_output",
    "compare_tau",
    "compare_trajectories",
    "python_trajectory",
    "read_csv",
    "run_eval",
    "run_m4",
    "build_parser",
    "main",
    "run_args",
]

PRECISIONS = ("double", "float")
TARGETS = ("host", "cortex-m4f")
TEMPLATE_DIR = Path(__file__).with_name("embedded_templates")

#: Where each template goes in the exported folder.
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

#: Names of the generated C functions (and files) in the export.
CONTROLLER = "rt_controller_gen"
PLANT = "rt_plant_gen"
PLANT_RK4 = "rt_plant_rk4_gen"

#: C math functions renamed to their float versions in a float build.
MATH_FUNCTIONS = (
    "sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh", "asinh", "acosh",
    "atanh", "exp", "expm1", "log", "log1p", "log10", "log2", "pow", "sqrt", "cbrt", "hypot", "fabs",
    "fmax", "fmin", "fmod", "floor", "ceil", "round", "trunc", "erf", "erfc", "copysign", "remainder",
)

#: Relative tau tolerance (max |error| / max |tau|) built into the M4 self-check, per precision.
M4_SELF_CHECK_TOLERANCE = {"double": 1e-12, "float": 1e-4}
#: Documented accuracy of the export (checked by tests/test_embedded.py, quoted in the README).
#: tau: max_k |tau_k - tau_ref_k| / max_k |tau_ref_k| per state against system.controller.
TAU_TOLERANCE = {"double": 1e-12, "float": 1e-5}
#: Example CSV against the Python runner (RK4, same step): max |position error| in m over the run.
#: The float example compensates its state update (Kahan); "float-plain" is `make run-plain`.
TRAJECTORY_POSITION_TOLERANCE = {"double": 1e-9, "float": 1e-5, "float-plain": 1e-3}
#: Number of states in m4/test_vectors.h.
TEST_VECTOR_STATES = 16
#: Instructions per SysTick tick with ``-icount shift=0`` on mps2-an386 (25 MHz core clock, 1 ns per insn).
MPS2_AN386_INSTRUCTIONS_PER_TICK = 40

ETA_NAMES = ("x", "y", "z", "phi", "theta", "psi")
V_NAMES = ("u", "v", "w", "p", "q", "r")
TAU_NAMES = ("X", "Y", "Z", "K", "M", "N")


class EmbeddedExportError(RuntimeError):
    """Building or checking the exported C code failed; the message has the tool output."""


# ----------------------------------------------------------------------------- report
@dataclass
class ExportReport:
    """What :func:`export_controller` wrote and measured (None: not measured, see ``messages``)."""

    out_dir: Path
    config_name: str
    precision: str
    target: str
    files: list[str] = field(default_factory=list)
    parameter_names: list[str] = field(default_factory=list)
    work: dict[str, dict[str, int]] = field(default_factory=dict)
    operations: dict[str, int] = field(default_factory=dict)
    host_build: bool | None = None
    host_compiler: str | None = None
    host_ns_per_call: float | None = None
    symbols_ok: bool | None = None
    tau_check: dict[str, Any] | None = None
    arm_compiler: str | None = None
    arm_sizes: dict[str, dict[str, int]] | None = None
    arm_controller_size: dict[str, int] | None = None
    arm_footprint: dict[str, int] | None = None
    arm_stack: dict[str, int] | None = None
    arm_symbols_ok: bool | None = None
    m4: dict[str, Any] | None = None
    trajectory: dict[str, Any] | None = None
    messages: list[str] = field(default_factory=list)
    seconds: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data["out_dir"] = str(self.out_dir)
        return data

    def summary(self) -> str:
        """A few lines for the terminal."""
        lines = [f"exported {self.config_name!r} ({self.precision}, target {self.target}) to {self.out_dir}"]
        if self.host_build:
            lines.append("  host build: OK (-std=c99 -Wall -Wextra -Werror -pedantic)")
        if self.symbols_ok is not None:
            lines.append(f"  symbols: {'OK' if self.symbols_ok else 'FAILED'}")
        if self.tau_check:
            lines.append(f"  tau vs CasADi at {self.tau_check['states']} states: max relative error "
                         f"{self.tau_check['max_rel']:.3g}")
        if self.host_ns_per_call is not None:
            lines.append(f"  host: {self.host_ns_per_call:.0f} ns per controller call (median)")
        if self.arm_controller_size:
            s = self.arm_controller_size
            lines.append(f"  Cortex-M4F controller objects: .text {s['text']} B, .data {s['data']} B, "
                         f".bss {s['bss']} B")
        if self.m4:
            if self.m4.get("instructions_per_call_exact") is not None:
                lines.append(f"  emulated Cortex-M4F: {self.m4['instructions_per_call_exact']} instructions per "
                             "call (instructions, not cycles)")
            if self.m4.get("max_rel_vs_reference") is not None:
                lines.append(f"  emulated tau vs CasADi: max relative error {self.m4['max_rel_vs_reference']:.3g}")
        if self.trajectory:
            lines.append(f"  trajectory vs Python runner: max |position error| "
                         f"{self.trajectory['max_abs_position']:.3g} m")
            if self.trajectory.get("plain"):
                lines.append(f"  (without compensated summation, make run-plain: "
                             f"{self.trajectory['plain']['max_abs_position']:.3g} m)")
        lines += [f"  note: {m}" for m in self.messages]
        return "\n".join(lines)


# ----------------------------------------------------------------------------- functions
def export_functions(system) -> dict[str, ca.Function]:
    """The three exported CasADi functions of a built :class:`~regiontrack.system.System`.

    - ``rt_controller_gen``: (t, eta, v, theta_hat) -> (tau, theta_hat_dot, dxi, s)
    - ``rt_plant_gen``: (eta, v, tau, theta) -> (eta_dot, v_dot), the plant with the adapted
      parameters as input
    - ``rt_plant_rk4_gen``: (eta, v, tau, theta, h) -> (eta_next, v_next), one RK4 step of the
      plant with tau held over the step

    With runtime parameters the controller takes p last, (t, eta, v, theta_hat, p) (see
    :mod:`regiontrack.embedded_params`); the SIL plant is the plant at the config's values.
    """
    n = system.n_theta
    t = ca.SX.sym("t")
    eta, v = ca.SX.sym("eta", 6), ca.SX.sym("v", 6)
    theta_hat = ca.SX.sym("theta_hat", n)
    p = {"p": ca.SX.sym("p", system.n_p)} if system.is_parametric else {}
    c = system.controller(t=t, eta=eta, v=v, theta_hat=theta_hat, **p)
    controller = ca.Function(CONTROLLER, [t, eta, v, theta_hat, *p.values()],
                             [c["tau"], c["theta_hat_dot"], c["dxi"], c["s"]],
                             ["t", "eta", "v", "theta_hat", *p], ["tau", "theta_hat_dot", "dxi", "s"])
    system = system.bind()

    tau, theta, h = ca.SX.sym("tau", 6), ca.SX.sym("theta", n), ca.SX.sym("h")

    def f(e, w):
        out = system.dynamics(eta=e, v=w, tau=tau, theta=theta)
        return out["eta_dot"], out["v_dot"]

    plant = ca.Function(PLANT, [eta, v, tau, theta], list(f(eta, v)),
                        ["eta", "v", "tau", "theta"], ["eta_dot", "v_dot"])
    k1 = f(eta, v)
    k2 = f(eta + h / 2 * k1[0], v + h / 2 * k1[1])
    k3 = f(eta + h / 2 * k2[0], v + h / 2 * k2[1])
    k4 = f(eta + h * k3[0], v + h * k3[1])
    eta_next = eta + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
    v_next = v + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    plant_rk4 = ca.Function(PLANT_RK4, [eta, v, tau, theta, h], [eta_next, v_next],
                            ["eta", "v", "tau", "theta", "h"], ["eta_next", "v_next"])
    return {CONTROLLER: controller, PLANT: plant, PLANT_RK4: plant_rk4}


# ----------------------------------------------------------------------------- C generation
_FLOAT_LITERAL = re.compile(
    r"(?<![\w.])((?:\d+\.\d*|\.\d+)(?:[eE][+-]?\d+)?|\d+[eE][+-]?\d+)(?![\w.])")
_MATH_CALL = re.compile(r"\b(" + "|".join(MATH_FUNCTIONS) + r")\s*\(")
_FUNCTION_HEAD = re.compile(r"^(?P<head>[A-Za-z_][^;()]*?\b(?P<name>\w+))\((?P<params>[^()]*)\)\s*\{\s*$")


def to_single_precision(source: str) -> str:
    """Rewrite generated C so that it does all arithmetic in float.

    Calls of C math functions become their ``f`` versions (``sin`` -> ``sinf``,
    ``fmax`` -> ``fmaxf``, ...), and floating literals get an ``f`` suffix
    (``2.`` -> ``2.f``), so no operand is promoted to double.  Identifiers such
    as ``casadi_fabs`` or ``a012`` are left alone.
    """
    lines = []
    for line in source.splitlines(keepends=True):
        stripped = line.lstrip()
        if stripped.startswith(("#include", "/*", "*", "//")):
            lines.append(line)
            continue
        line = _MATH_CALL.sub(lambda m: f"{m.group(1)}f(", line)
        line = _FLOAT_LITERAL.sub(lambda m: m.group(1) + "f", line)
        lines.append(line)
    return "".join(lines)


def silence_unused_parameters(source: str) -> str:
    """Insert ``(void)name;`` for the parameters a generated function does not use.

    CasADi's generated functions take ``iw``, ``w`` and ``mem`` whether or not
    they need them, which ``-Wextra -Werror`` rejects.
    """
    lines = source.splitlines(keepends=True)
    out: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        match = _FUNCTION_HEAD.match(line.rstrip("\n"))
        if match is None or line.startswith((" ", "\t")):
            out.append(line)
            i += 1
            continue
        end = i + 1
        while end < len(lines) and lines[end].rstrip("\n") != "}":
            end += 1
        body = "".join(lines[i + 1:end])
        unused = []
        for param in match.group("params").split(","):
            words = re.findall(r"\w+", param)
            if not words or words == ["void"]:
                continue
            name = words[-1]
            if not re.search(rf"\b{re.escape(name)}\b", body):
                unused.append(name)
        out.append(line)
        if unused:
            out.append("  " + " ".join(f"(void){name};" for name in unused) + "\n")
        i += 1
    return "".join(out)


def _work_sizes(source: str, name: str) -> dict[str, int]:
    """sz_arg, sz_res, sz_iw, sz_w as the generated ``<name>_work`` function returns them."""
    match = re.search(rf"int {re.escape(name)}_work\(casadi_int \*sz_arg.*?\{{(.*?)\n\}}", source, re.S)
    if match is None:
        raise EmbeddedExportError(f"generated code has no {name}_work function")
    sizes = {}
    for key in ("sz_arg", "sz_res", "sz_iw", "sz_w"):
        found = re.search(rf"if \({key}\) \*{key} = (\d+);", match.group(1))
        if found is None:
            raise EmbeddedExportError(f"cannot read {key} from {name}_work")
        sizes[key] = int(found.group(1))
    return sizes


def generate_c(function: ca.Function, precision: str = "double") -> tuple[str, str, dict[str, int]]:
    """C source, header and work sizes of one function, post-processed for strict C99.

    The file name and the C symbol are both ``function.name()``.
    """
    _check_choice("precision", precision, PRECISIONS)
    name = function.name()
    options = {"with_header": True, "casadi_int": "int",
               "casadi_real": "float" if precision == "float" else "double"}
    generator = ca.CodeGenerator(name, options)
    generator.add(function)
    with tempfile.TemporaryDirectory(prefix="rt_codegen_") as tmp:
        generator.generate(tmp + os.sep)
        source = Path(tmp, f"{name}.c").read_text()
        header = Path(tmp, f"{name}.h").read_text()
    source = silence_unused_parameters(source)
    if precision == "float":
        source = to_single_precision(source)
        header = to_single_precision(header)
    guard = f"{name.upper()}_H"
    banner = (f"/* {name}.h - generated by CasADi {ca.__version__} through regiontrack.embedded; "
              f"{precision} precision. */\n")
    header = f"{banner}#ifndef {guard}\n#define {guard}\n\n{header.rstrip()}\n\n#endif /* {guard} */\n"
    return source, header, _work_sizes(source, name)


# ----------------------------------------------------------------------------- states
def random_states(system, n: int = 100, seed: int = 0, duration: float | None = None) -> dict[str, np.ndarray]:
    """Random controller inputs around the reference: t, eta, v, theta_hat (one row per state).

    Position errors up to 1.5 m and angle errors up to 0.4 rad from eta_o(t),
    each state scaled by a random factor in [0.05, 1] so that some are inside
    the region; body velocities up to 0.5 m/s and 0.2 rad/s; estimates 0.3 to
    1.5 times the true parameters.
    """
    rng = np.random.default_rng(seed)
    duration = float(system.config.simulation.duration if duration is None else duration)
    n_theta = system.n_theta
    t = rng.uniform(0.0, duration, n)
    zeros6 = np.zeros((6, n))
    eta_o = np.array(system.controller.map(n)(t=t[None, :], eta=zeros6, v=zeros6,
                                              theta_hat=np.tile(system.theta_true[:, None], (1, n)))["eta_o"]).T
    scale = rng.uniform(0.05, 1.0, (n, 1))
    eta = eta_o + scale * rng.uniform(-1, 1, (n, 6)) * np.array([1.5, 1.5, 1.5, 0.4, 0.4, 0.4])
    v = rng.uniform(-1, 1, (n, 6)) * np.array([0.5, 0.5, 0.5, 0.2, 0.2, 0.2])
    theta_hat = system.theta_true * rng.uniform(0.3, 1.5, (n, n_theta))
    return {"t": t, "eta": eta, "v": v, "theta_hat": theta_hat}


def _round_states(states: Mapping[str, np.ndarray], precision: str) -> dict[str, np.ndarray]:
    if precision == "float":
        return {k: np.asarray(v, dtype=np.float32).astype(float) for k, v in states.items()}
    return {k: np.asarray(v, dtype=float) for k, v in states.items()}


def reference_outputs(system, states: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """system.controller (CasADi, double) at each state; rows are states."""
    n = len(states["t"])
    mapped = system.controller.map(n)
    out = mapped(t=states["t"][None, :], eta=states["eta"].T, v=states["v"].T,
                 theta_hat=states["theta_hat"].T)
    return {key: np.array(out[key]).T for key in ("tau", "theta_hat_dot", "dxi", "s")}


def compare_tau(tau: np.ndarray, tau_ref: np.ndarray) -> dict[str, Any]:
    """Per-state relative error max_k |tau - tau_ref| / max_k |tau_ref| and its statistics."""
    tau, tau_ref = np.atleast_2d(tau), np.atleast_2d(tau_ref)
    scale = np.maximum(np.abs(tau_ref).max(axis=1), np.finfo(float).tiny)
    rel = np.abs(tau - tau_ref).max(axis=1) / scale
    componentwise = np.abs(tau - tau_ref) / np.maximum(np.abs(tau_ref), np.finfo(float).tiny)
    worst = int(np.argmax(rel))
    return {
        "states": int(len(rel)),
        "max_rel": float(rel.max()),
        "median_rel": float(np.median(rel)),
        "worst_state": worst,
        "worst_tau_ref": tau_ref[worst].tolist(),
        "max_abs": float(np.abs(tau - tau_ref).max()),
        "max_componentwise_rel": float(componentwise.max()),
        "per_state_rel": rel.tolist(),
    }


# ----------------------------------------------------------------------------- C text helpers
def _c_real(value: float, precision: str) -> str:
    value = float(value)
    if not math.isfinite(value):
        raise EmbeddedExportError(f"cannot write the non-finite value {value} into C code")
    text = repr(value)
    if "e" not in text and "." not in text:
        text += ".0"
    return text + ("f" if precision == "float" else "")


def _c_list(values, precision: str, per_line: int = 6, indent: str = "    ") -> str:
    items = [_c_real(v, precision) for v in np.ravel(values)]
    if not items:
        return _c_real(0.0, precision)
    rows = [", ".join(items[i:i + per_line]) for i in range(0, len(items), per_line)]
    return (",\n" + indent).join(rows)


def _c_matrix(matrix, precision: str, width: int) -> str:
    matrix = np.asarray(matrix, dtype=float).reshape(len(matrix), -1)
    rows = []
    for row in matrix:
        values = list(row) if row.size else []
        values += [0.0] * (width - len(values))
        rows.append("    { " + ", ".join(_c_real(v, precision) for v in values) + " }")
    return "{\n" + ",\n".join(rows) + "\n}"


def _parameter_info(name: str, preset: str | None = None) -> tuple[str, str]:
    if preset is not None and name in load_preset(preset).parameters:
        return load_preset(preset).info(name)
    if preset is None and name in ODIN_PARAMETERS:
        _, unit, meaning = ODIN_PARAMETERS[name]
        return unit, meaning
    return "(config)", "parameter defined by the config's vehicle.parameters"


def _substitute(template: str, values: Mapping[str, str], origin: str) -> str:
    def replace(match):
        key = match.group(1)
        if key not in values:
            raise EmbeddedExportError(f"template {origin} uses unknown placeholder @{key}@")
        return str(values[key])

    return re.sub(r"@([A-Z][A-Z0-9_]*)@", replace, template)


def c_comment(text: str) -> str:
    """``text`` safe inside a C block comment: printable ASCII only, no ``*/`` or ``/*``."""
    text = "".join(ch if " " <= ch <= "~" else f"\\u{ord(ch):04x}" for ch in str(text))
    return text.replace("*/", "* /").replace("/*", "/ *")


def c_string(text: str) -> str:
    """``text`` as a C string literal (printable ASCII; everything else as octal escapes)."""
    out = []
    for byte in str(text).encode("utf-8"):
        ch = chr(byte)
        out.append("\\" + ch if ch in '"\\' else ch if 32 <= byte < 127 and ch != "?" else f"\\{byte:03o}")
    return '"' + "".join(out) + '"'


def _check_choice(what: str, value: str, allowed: Sequence[str]) -> None:
    if value not in allowed:
        raise ValueError(f"{what} must be one of {', '.join(allowed)}, got {value!r}")


# ----------------------------------------------------------------------------- export
def export_controller(config, out_dir, precision: str = "double", target: str = "host", *,
                      measure: bool = True, emulate: bool = True, verify_trajectory: bool = False,
                      states: int = 100, seed: int = 0, cc: str | None = None,
                      timeout: float = 300.0, cache_dir=None, force: bool = False) -> ExportReport:
    """Write the self-contained C export of a config's controller to ``out_dir``.

    Parameters
    ----------
    config : path, dict or Config
        The experiment whose controller (gains, regions, reference, adapted
        parameters) is exported.
    out_dir : path
        Folder to write; created if needed.  It must be empty, new, or a previous
        export (recognised by its ``export.json``), whose files are replaced and
        whose build folders (``build/host``, ``build/m4``) are removed; files the
        exporter did not write are never touched.
    force : bool
        Also write into a non-empty folder that is not a previous export
        (files of the export's names there are overwritten; nothing is deleted).
    precision : {"double", "float"}
        ``casadi_real`` of the generated code.  ``float`` suits an FPU with
        single precision only (Cortex-M4F).
    target : {"host", "cortex-m4f"}
        The default goal of the exported Makefile (``make`` builds the host
        programs or the Cortex-M4F images); both are always available.
    measure : bool
        Build and check the export and write the numbers into README.md.
    emulate : bool
        With ``measure``: also run the Cortex-M4F program under QEMU when
        ``qemu-system-arm`` and ``arm-none-eabi-gcc`` are installed.
    verify_trajectory : bool
        With ``measure``: run the Python runner (RK4 at ``simulation.step``)
        and the example for the config's duration and compare the trajectories.
    states, seed : int
        Number of random states for the tau check, and their seed.
    cc : str, optional
        Host C compiler (default ``$CC``, then gcc, cc).
    timeout : float
        Seconds allowed for each build or run.
    cache_dir : path, optional
        Compile cache of the Python runner (``verify_trajectory`` only).

    Returns
    -------
    ExportReport
    """
    from . import __version__ as rt_version
    from .system import build

    _check_choice("precision", precision, PRECISIONS)
    _check_choice("target", target, TARGETS)
    start = time.perf_counter()
    cfg: Config = load_config(config)
    parametric = build(cfg)
    system = parametric.bind()   # at the config's values: the Python side of every check
    if system.n_controller_states:
        raise ConfigError([("controller.type", f"{cfg.controller.type} has internal controller states; the "
                                               "firmware export handles the stateless controllers only")], None)
    out = Path(out_dir).expanduser().resolve()   # the builds run with cwd = out: no relative paths
    previous = prepare_out_dir(out, force)
    report = ExportReport(out_dir=out, config_name=cfg.name, precision=precision, target=target,
                          parameter_names=system.parameter_names)

    if system.has_plant_extensions:
        report.messages.append(
            "the config's ocean current / thrusters are not exported: the SIL plant (rt_plant_*) and the "
            "example are the nominal model of eq. (2); the controller is exported as configured")
        if verify_trajectory:
            raise EmbeddedExportError("--verify compares with the Python runner, whose plant has the config's "
                                      "current/thrusters; the exported SIL plant does not: drop --verify "
                                      "or the plant section")
    functions = export_functions(parametric)
    generated = {}
    for name, function in functions.items():
        source, header, work = generate_c(function, precision)
        generated[name] = (source, header)
        report.work[name] = work
        report.operations[name] = int(function.n_instructions())
    files: dict[str, str] = {}
    for name, (source, header) in generated.items():
        files[f"src/{name}.c"] = source
        files[f"src/{name}.h"] = header

    values = _template_values(system, cfg, precision, target, report.work, rt_version)
    values["N_P"] = str(parametric.n_p)
    if parametric.is_parametric:
        from .embedded_params import params_header

        files["src/regiontrack_params.h"] = params_header(parametric.parameter_layout, precision,
                                                           values["CONFIG_NAME"], rt_version)
        report.messages.append(f"runtime parameters: {parametric.n_p} numbers in rt_params_t "
                               "(src/regiontrack_params.h), set with rt_controller_set_params")
    for template, destination in TEMPLATE_FILES.items():
        text = (TEMPLATE_DIR / template).read_text()
        files[destination] = _substitute(text, values, template)
    files["examples/sim_config.h"] = _sim_config_header(system, cfg, precision, rt_version)

    vector_states = _round_states(random_states(system, TEST_VECTOR_STATES, seed=seed + 1), precision)
    vector_ref = reference_outputs(system, vector_states)
    files["m4/test_vectors.h"] = _test_vectors_header(system, vector_states, vector_ref["tau"], precision,
                                                      rt_version)
    files["README.md"] = render_readme(report, system, cfg, values)
    if previous is not None:
        _remove_stale(out, previous, set(files) | {"export.json"})
    for relative, text in files.items():
        path = out / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    (out / "tools/check_symbols.sh").chmod(0o755)
    report.files = sorted(files) + ["export.json"]

    if measure:
        _measure(report, system, cfg, out, states=states, seed=seed, cc=cc, emulate=emulate,
                 verify_trajectory=verify_trajectory,
                 vector_tau=vector_ref["tau"], timeout=timeout, cache_dir=cache_dir)
    else:
        report.messages.append("not measured (measure=False)")
    report.seconds = time.perf_counter() - start
    (out / "README.md").write_text(render_readme(report, system, cfg, values))
    data = report.to_dict()
    if data.get("tau_check"):
        data["tau_check"].pop("per_state_rel", None)
    data["generator"] = EXPORT_MARKER
    (out / "export.json").write_text(json.dumps(data, indent=2, default=str) + "\n")
    return report


#: the ``generator`` entry of export.json that marks a folder as this exporter's
EXPORT_MARKER = "regiontrack codegen"
#: folders the exported Makefile builds into (removed when a previous export is replaced)
BUILD_DIRS = ("build/host", "build/m4")


class OutDirRefused(ValueError):
    """``--out`` is a file, or a non-empty folder that is not a previous export (without --force)."""


def previous_export(out: Path) -> list[str] | None:
    """The files a previous export wrote to ``out`` (from its export.json), or None if it is none."""
    try:
        data = json.loads((out / "export.json").read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    if not isinstance(data, dict) or not isinstance(data.get("files"), list):
        return None
    if data.get("generator", EXPORT_MARKER) != EXPORT_MARKER or "precision" not in data:
        return None
    return [f for f in data["files"] if isinstance(f, str)]


def prepare_out_dir(out: Path, force: bool = False) -> list[str] | None:
    """Check that ``out`` may be written (see :func:`export_controller`) and create it.

    Returns the file list of a previous export there (None when there is none).
    Raises :class:`OutDirRefused` instead of touching a folder of the user's.
    """
    if out.exists() and not out.is_dir():
        raise OutDirRefused(f"--out {out} is a file, not a folder")
    previous = previous_export(out) if out.is_dir() else None
    if out.is_dir() and previous is None and any(out.iterdir()) and not force:
        raise OutDirRefused(
            f"--out {out} is not empty and is not a previous export (no export.json of regiontrack codegen): "
            "choose a new or empty folder, or pass --force to write the export's files into it "
            "(same-named files are overwritten, nothing else is touched)")
    out.mkdir(parents=True, exist_ok=True)
    return previous


def _remove_stale(out: Path, previous: list[str], current: set[str]) -> None:
    """Remove what a previous export wrote and this one will not, and its build folders."""
    root = out.resolve()
    for relative in previous:
        path = (out / relative).resolve()
        if relative not in current and root in path.parents and path.is_file():
            path.unlink()
    for relative in BUILD_DIRS:
        path = out / relative
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)


def _template_values(system, cfg, precision, target, work, rt_version) -> dict[str, str]:
    names = system.parameter_names
    n = len(names)
    macros = []
    for i, name in enumerate(names):
        unit, meaning = _parameter_info(name, system.config.vehicle.preset)
        macro = "RT_THETA_" + re.sub(r"\W", "_", name, flags=re.ASCII)
        macros.append(f"#define {macro} {i}   /**< {c_comment(f'{name} [{unit}]: {meaning}')} */")
    c, p, r = work[CONTROLLER], work[PLANT], work[PLANT_RK4]
    return {
        "RT_VERSION": rt_version,
        "CASADI_VERSION": ca.__version__,
        "CONFIG_NAME": re.sub(r"[^A-Za-z0-9_]", "_", cfg.name),
        "PRECISION": precision,
        "REAL_TYPE": precision,
        "INT_TYPE": "int",
        "REAL_IS_FLOAT": "1" if precision == "float" else "0",
        "N_THETA": str(n),
        "N_THETA_ALLOC": str(max(1, n)),
        "SZ_ARG": str(c["sz_arg"]), "SZ_RES": str(c["sz_res"]),
        "SZ_IW": str(c["sz_iw"]), "SZ_W": str(c["sz_w"]),
        "PLANT_SZ_ARG": str(p["sz_arg"]), "PLANT_SZ_RES": str(p["sz_res"]),
        "PLANT_SZ_IW": str(p["sz_iw"]), "PLANT_SZ_W": str(p["sz_w"]),
        "RK4_SZ_ARG": str(r["sz_arg"]), "RK4_SZ_RES": str(r["sz_res"]),
        "RK4_SZ_IW": str(r["sz_iw"]), "RK4_SZ_W": str(r["sz_w"]),
        "THETA_INDEX_MACROS": "\n".join(macros) if macros else "/* (no adapted parameters) */",
        "THETA_NOMINAL": _c_list(system.theta_true, precision, per_line=10**6),
        "THETA_HAT0": _c_list(system.theta_hat0, precision, per_line=10**6),
        "THETA_NAMES": ", ".join(c_string(name) for name in names) if names else "0",
        "DEFAULT_GOAL": "host" if target == "host" else "m4",
    }


def _sim_config_header(system, cfg, precision, rt_version) -> str:
    sim = cfg.simulation
    samples = int(round(sim.duration / sim.output_step))
    steps = int(round(sim.output_step / sim.step))
    lines = [
        f"/* sim_config.h - simulation settings of config {c_comment(cfg.name)} for examples/main.c.",
        f" * Generated by regiontrack {rt_version}.  The example always integrates with RK4 at",
        " * simulation.step, whatever simulation.integrator says. */",
        "#ifndef RT_SIM_CONFIG_H",
        "#define RT_SIM_CONFIG_H",
        "",
        f"#define RT_SIM_DURATION {sim.duration!r}      /* s */",
        f"#define RT_SIM_STEP {sim.step!r}              /* s, RK4 step */",
        f"#define RT_SIM_OUTPUT_STEP {sim.output_step!r}  /* s, CSV sampling */",
        f"#define RT_SIM_SAMPLES {samples}L               /* rows after t = 0 */",
        f"#define RT_SIM_STEPS_PER_SAMPLE {steps}",
        f"#define RT_SIM_MAX_SPEED {float(sim.sanity.max_speed)!r}       /* simulation.sanity.max_speed */",
        f"#define RT_SIM_MAX_PARAMETER {float(sim.sanity.max_parameter)!r}  /* simulation.sanity.max_parameter */",
        f"#define RT_SIM_MIN_COS_PITCH {math.cos(PITCH_LIMIT)!r}  /* |cos theta| below this: Euler singularity */",
        "/* x0 = [eta0; v0; theta_hat0] (config initial_state and adaptation.initial_estimate) */",
        "#define RT_SIM_X0_INIT { \\",
        "    " + _c_list(system.x0[:12 + system.n_theta], precision, indent="    ").replace("\n", " \\\n") + " \\",
        "}",
        "",
        "#endif /* RT_SIM_CONFIG_H */",
        "",
    ]
    return "\n".join(lines)


def _test_vectors_header(system, states, tau_ref, precision, rt_version) -> str:
    n = len(states["t"])
    width = max(1, system.n_theta)
    tol = M4_SELF_CHECK_TOLERANCE[precision]
    return "\n".join([
        "/* test_vectors.h - controller inputs and the reference tau of CasADi (double precision)",
        f" * at {n} random states, for m4/m4_main.c and tools/bench.c.  Generated by regiontrack {rt_version}.",
        " * In a float export the states are float-representable, and the reference is computed at",
        " * exactly those values. */",
        "#ifndef RT_TEST_VECTORS_H",
        "#define RT_TEST_VECTORS_H",
        "",
        '#include "regiontrack_controller.h"',
        "",
        f"#define RT_TV_N {n}",
        "/* max |tau - tau_ref| / max |tau_ref| accepted by the M4 self-check */",
        f"#define RT_TV_TOL {_c_real(tol, precision)}",
        "",
        f"static const rt_real rt_tv_t[RT_TV_N] = {{\n    {_c_list(states['t'], precision)}\n}};",
        f"static const rt_real rt_tv_eta[RT_TV_N][6] = {_c_matrix(states['eta'], precision, 6)};",
        f"static const rt_real rt_tv_v[RT_TV_N][6] = {_c_matrix(states['v'], precision, 6)};",
        f"static const rt_real rt_tv_theta_hat[RT_TV_N][RT_N_THETA_ALLOC] = "
        f"{_c_matrix(states['theta_hat'], precision, width)};",
        f"static const rt_real rt_tv_tau_ref[RT_TV_N][6] = {_c_matrix(tau_ref, precision, 6)};",
        "",
        "#endif /* RT_TEST_VECTORS_H */",
        "",
    ])


# ----------------------------------------------------------------------------- measuring
def _run(command: Sequence[str], cwd: Path, timeout: float, check: bool = True,
         input_text: str | None = None) -> subprocess.CompletedProcess:
    try:
        completed = subprocess.run(list(command), cwd=cwd, capture_output=True, text=True, timeout=timeout,
                                   input=input_text, stdin=None if input_text is not None else subprocess.DEVNULL)
    except subprocess.TimeoutExpired as exc:
        raise EmbeddedExportError(f"timed out after {timeout:g} s: {shlex.join(command)} (in {cwd})") from exc
    if check and completed.returncode != 0:
        raise EmbeddedExportError(
            f"{shlex.join(command)} (in {cwd}) failed with status {completed.returncode}:\n"
            + "\n".join((completed.stdout + completed.stderr).splitlines()[-40:]))
    return completed


def _make(out: Path, goals: Sequence[str], timeout: float, variables: Mapping[str, str] | None = None,
          check: bool = True) -> subprocess.CompletedProcess:
    make = shutil.which("make")
    if make is None:
        raise EmbeddedExportError("GNU make is needed to build the export and was not found on PATH")
    args = [make, "--no-print-directory", *goals] + [f"{k}={v}" for k, v in (variables or {}).items()]
    return _run(args, out, timeout, check=check)


def run_eval(out: Path, states: Mapping[str, np.ndarray], n_theta: int, timeout: float = 60.0) -> dict[str, np.ndarray]:
    """Run the export's host ``build/host/eval`` at ``states``; rows are states."""
    rows = np.column_stack([states["t"], states["eta"], states["v"], states["theta_hat"]])
    text = "\n".join(" ".join(repr(float(x)) for x in row) for row in rows) + "\n"
    completed = _run([str(out / "build/host/eval")], out, timeout, input_text=text)
    data = np.array([[float(x) for x in line.split()] for line in completed.stdout.splitlines() if line.strip()])
    data = data.reshape(len(rows), -1)
    n = n_theta
    return {"status": data[:, 0].astype(int), "tau": data[:, 1:7], "theta_hat_dot": data[:, 7:7 + n],
            "dxi": data[:, 7 + n:13 + n], "s": data[:, 13 + n:19 + n]}


def read_m4_output(text: str, precision: str) -> dict[str, Any]:
    """Parse the output of m4/m4_main.c (see its header comment)."""
    fmt = ">f" if precision == "float" else ">d"
    taus, statuses = [], []
    result: dict[str, Any] = {}
    for line in text.splitlines():
        words = line.split()
        if not words:
            continue
        if words[0] == "tau" and len(words) == 9:
            statuses.append(int(words[2]))
            taus.append([struct.unpack(fmt, bytes.fromhex(w))[0] for w in words[3:9]])
        elif words[0] == "sizeof":
            for word in words[1:]:
                key, _, value = word.partition("=")
                result[f"sizeof_{key}"] = int(value)
        else:
            for word in words:
                key, sep, value = word.partition("=")
                if sep and re.fullmatch(r"-?\d+", value):
                    result[key] = int(value)
        if words[0] in ("PASS", "FAIL"):
            result["verdict"] = words[0]
    result["tau"] = np.array(taus)
    result["status"] = statuses
    return result


def _parse_size(text: str) -> dict[str, dict[str, int]]:
    sizes = {}
    for line in text.splitlines():
        words = line.split()
        if len(words) >= 6 and words[0].isdigit():
            sizes[Path(words[5]).name] = {"text": int(words[0]), "data": int(words[1]), "bss": int(words[2])}
    return sizes


def _parse_stack_usage(paths: Sequence[Path]) -> dict[str, int]:
    usage = {}
    for path in paths:
        if not path.exists():
            continue
        for line in path.read_text().splitlines():
            parts = line.split("\t")
            if len(parts) >= 2:
                usage[parts[0].rsplit(":", 1)[-1]] = int(parts[1])
    return usage


def _measure(report: ExportReport, system, cfg, out: Path, *, states: int, seed: int, cc: str | None,
             emulate: bool, verify_trajectory: bool, vector_tau, timeout: float,
             cache_dir=None) -> None:
    from .compiled import find_compiler

    precision = report.precision
    # -- host build, tau check, symbols, timing
    try:
        compiler = find_compiler(cc)
    except RuntimeError as exc:
        report.messages.append(f"host build not measured: {exc}")
        compiler = None
    if compiler is not None:
        cc_text = shlex.join(compiler)
        report.host_compiler = cc_text
        _make(out, ["host"], timeout, {"CC": cc_text})
        report.host_build = True
        sample = _round_states(random_states(system, states, seed=seed), precision)
        result = run_eval(out, sample, system.n_theta, timeout)
        reference = reference_outputs(system, sample)
        check = compare_tau(result["tau"], reference["tau"])
        check["statuses_ok"] = bool(np.all(result["status"] == 0))
        check["theta_hat_dot_max_rel"] = compare_tau(result["theta_hat_dot"], reference["theta_hat_dot"])["max_rel"]
        report.tau_check = check
        nm = shutil.which("nm")
        if nm:
            symbols = _make(out, ["check-symbols"], timeout, {"CC": cc_text, "NM": nm}, check=False)
            report.symbols_ok = symbols.returncode == 0
            if not report.symbols_ok:
                report.messages.append("check-symbols failed: " + symbols.stdout.strip()[-500:])
        bench = _run([str(out / "build/host/bench")], out, timeout)
        found = re.search(r"ns_per_call_median=([\d.]+)", bench.stdout)
        report.host_ns_per_call = float(found.group(1)) if found else None
        if verify_trajectory:
            report.trajectory = _verify_trajectory(system, cfg, out, precision, timeout, cache_dir)
    # -- Cortex-M4F
    arm_cc = shutil.which("arm-none-eabi-gcc")
    if arm_cc is None:
        report.messages.append("Cortex-M4F not measured: arm-none-eabi-gcc not found "
                               "(Debian: apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi)")
        return
    version = _run([arm_cc, "--version"], out, 60).stdout.splitlines()
    report.arm_compiler = version[0] if version else arm_cc
    _make(out, ["m4"], timeout)
    sizes = _make(out, ["m4-size"], timeout)
    report.arm_sizes = _parse_size(sizes.stdout)
    objects = [f"{name}.o" for name in (CONTROLLER, "regiontrack_controller")]
    report.arm_controller_size = {key: sum(report.arm_sizes[o][key] for o in objects if o in report.arm_sizes)
                                  for key in ("text", "data", "bss")}
    if "probe.elf" in report.arm_sizes and "probe_baseline.elf" in report.arm_sizes:
        probe, base = report.arm_sizes["probe.elf"], report.arm_sizes["probe_baseline.elf"]
        report.arm_footprint = {key: probe[key] - base[key] for key in ("text", "data", "bss")}
    stack = _parse_stack_usage([out / "build/m4" / f"{name}.su" for name in (CONTROLLER, "regiontrack_controller")])
    chain = sum(stack.get(name, 0) for name in ("rt_controller_eval", CONTROLLER, f"{CONTROLLER}_f0"))
    report.arm_stack = dict(stack, call_chain_static=chain)
    symbols = _make(out, ["m4-check-symbols"], timeout, check=False)
    report.arm_symbols_ok = symbols.returncode == 0
    if not report.arm_symbols_ok:
        report.messages.append("m4-check-symbols failed: " + symbols.stdout.strip()[-500:])
    if not emulate:
        return
    qemu = shutil.which("qemu-system-arm")
    if qemu is None:
        report.messages.append("not emulated: qemu-system-arm not found (Debian: apt-get install qemu-system-arm)")
        return
    report.m4 = run_m4(out, precision, vector_tau, timeout)


def run_m4(out: Path, precision: str, vector_tau: np.ndarray | None = None, timeout: float = 120.0,
           trace: bool = True) -> dict[str, Any]:
    """``make m4-run`` (and ``m4-trace``) in an export; parsed results."""
    run = _make(out, ["m4-run"], timeout, check=False)
    parsed = read_m4_output(run.stdout, precision)
    result: dict[str, Any] = {
        "exit_status": run.returncode,
        "verdict": parsed.get("verdict"),
        "tau": parsed["tau"].tolist(),
        "status": parsed["status"],
        "stack_bytes": parsed.get("stack_bytes"),
        "sizeof_rt_controller_t": parsed.get("sizeof_rt_controller_t"),
        "sizeof_rt_controller_output_t": parsed.get("sizeof_rt_controller_output_t"),
        "stderr": run.stderr.strip()[-500:],
    }
    if "systick_ticks" in parsed and parsed.get("calls"):
        result["instructions_per_call_systick"] = (parsed["systick_ticks"] * MPS2_AN386_INSTRUCTIONS_PER_TICK
                                                   / parsed["calls"])
    if vector_tau is not None and len(parsed["tau"]) == len(vector_tau):
        result["max_rel_vs_reference"] = compare_tau(parsed["tau"], vector_tau)["max_rel"]
    if trace:
        traced = _make(out, ["m4-trace"], timeout, check=False)
        found = re.search(r"instructions_per_call=(\d+)", traced.stdout)
        result["instructions_per_call_exact"] = int(found.group(1)) if found else None
        if not found:
            result["trace_error"] = (traced.stdout + traced.stderr).strip()[-500:]
    return result


def read_csv(path) -> tuple[list[str], np.ndarray]:
    """Header and data of the example's CSV."""
    with open(path) as stream:
        header = stream.readline().strip().split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def compare_trajectories(csv_data: np.ndarray, t: np.ndarray, x: np.ndarray) -> dict[str, Any]:
    """Differences between the example's CSV rows and a Python trajectory (t, x)."""
    n = min(len(csv_data), len(t))
    nx = x.shape[1]
    c_t, c_x = csv_data[:n, 0], csv_data[:n, 1:1 + nx]
    diff = np.abs(c_x - x[:n])
    theta_scale = np.maximum(np.abs(x[:n, 12:]).max(axis=0), 1e-300)
    return {
        "rows_compared": int(n),
        "rows_csv": int(len(csv_data)),
        "rows_python": int(len(t)),
        "max_abs_time": float(np.abs(c_t - t[:n]).max()),
        "max_abs_position": float(diff[:, :3].max()),
        "max_abs_angle": float(diff[:, 3:6].max()),
        "max_abs_velocity": float(diff[:, 6:12].max()),
        "max_rel_theta_hat": float((diff[:, 12:] / theta_scale).max()) if nx > 12 else 0.0,
        "max_abs_state": float(diff.max()),
    }


def python_trajectory(system, cache_dir=None):
    """The Python runner's trajectory with RK4 at ``simulation.step`` (what the example integrates)."""
    from .simulation import Simulator
    from .system import build

    cfg = system.config
    if cfg.simulation.integrator != "rk4":
        data = cfg.model_dump()
        data["simulation"]["integrator"] = "rk4"
        system = build(data)
    return Simulator(system, cache_dir=cache_dir, progress=False).run()


def _verify_trajectory(system, cfg, out: Path, precision: str, timeout: float, cache_dir=None) -> dict[str, Any]:
    results = python_trajectory(system, cache_dir)
    csv_path = out / "build/host/trajectory.csv"
    keep = {"EXAMPLE_ARGS": "--keep-params"} if cfg.parameters else None   # the config's values throughout
    _make(out, ["run"], timeout, variables=keep)
    _, csv_data = read_csv(csv_path)
    comparison = compare_trajectories(csv_data, results.t, results.x)
    comparison["python_status"] = results.status
    comparison["duration"] = float(cfg.simulation.duration)
    if precision == "float":
        _make(out, ["run-plain"], timeout, variables=keep)
        _, plain = read_csv(out / "build/host/trajectory_plain.csv")
        comparison["plain"] = compare_trajectories(plain, results.t, results.x)
    return comparison


# ----------------------------------------------------------------------------- README
def _fmt(value, spec=".3g", unit="") -> str:
    if value is None:
        return "not measured"
    return f"{value:{spec}}{unit}"


def render_readme(report: ExportReport, system, cfg, values: Mapping[str, str]) -> str:
    """The README.md of the export, with whatever ``report`` has measured."""
    p = report.precision
    n = system.n_theta
    names = system.parameter_names
    c_work = report.work.get(CONTROLLER, {})
    real_bytes = 4 if p == "float" else 8
    lines: list[str] = []
    add = lines.append
    add(f"# Region tracking controller `{cfg.name}`: C export ({p} precision)")
    add("")
    add(f"Generated by regiontrack {values['RT_VERSION']} with CasADi {values['CASADI_VERSION']} from config "
        f"`{cfg.name}`{': ' + cfg.description if cfg.description else ''}.")
    add("Adaptive region tracking control of Li, Hou & Cheah (ICARCV 2010), eqs. (8)-(18), for the vehicle, "
        "regions and reference of that config. Plain C99: no Python, no CasADi, no heap "
        "(`malloc`/`free` are never called), no static mutable state in the controller; the only memory is "
        "what the caller passes in.")
    add("")
    add(f"Regenerate: `regiontrack codegen CONFIG --out DIR --precision {p} --target {report.target}`.")
    add("")
    add("## Files")
    add("")
    add("| file | what |")
    add("|---|---|")
    add("| `src/rt_controller_gen.c/.h` | **generated** controller `rt_controller_gen`: (t, eta, v, theta_hat) -> "
        "(tau, theta_hat_dot, dxi, s) |")
    add("| `src/regiontrack_controller.c/.h` | **the API to call**: `rt_controller_init`, `rt_controller_eval`, "
        "`rt_controller_step`; sizes and parameter layout as macros |")
    add("| `src/rt_plant_gen.c/.h` | generated plant (eta, v, tau, theta) -> (eta_dot, v_dot), for SIL tests |")
    add("| `src/rt_plant_rk4_gen.c/.h` | generated RK4 step of the plant, tau held over the step, for SIL tests |")
    add("| `src/regiontrack_plant.c/.h` | `rt_plant_derivative`, `rt_plant_step` wrappers (SIL only) |")
    add("| `examples/main.c`, `sim_config.h` | closed loop for the config's duration, CSV on stdout |")
    add("| `tools/eval.c`, `tools/bench.c` | evaluate at states from stdin; host time per call |")
    add("| `tools/check_symbols.sh` | `nm` check: no heap; float builds: no double-precision math |")
    add("| `m4/` | Cortex-M4F startup, linker script (QEMU mps2-an386), test program, size probe, test vectors |")
    add("| `Makefile`, `CMakeLists.txt`, `cmake/` | builds; see below |")
    add("| `export.json` | everything below, machine readable |")
    add("")
    add("Firmware needs only `src/rt_controller_gen.[ch]` and `src/regiontrack_controller.[ch]` (and libm: "
        + ("`sinf`, `cosf`, `tanf`, `fmaxf`, `fabsf`" if p == "float" else "`sin`, `cos`, `tan`, `fmax`, `fabs`")
        + ").")
    add("")
    add("## Calling it")
    add("")
    add("```c")
    add('#include "regiontrack_controller.h"')
    add("")
    add("static rt_real work[RT_CONTROLLER_WORK_REALS];   /* caller-provided work memory */")
    add("static rt_int iwork[RT_CONTROLLER_WORK_INTS];")
    add("static rt_controller_t ctrl;")
    add("")
    add("void control_init(void) {")
    add("    /* NULL: start from the config's theta_hat(0) = RT_THETA_HAT0_INIT */")
    add("    rt_controller_init(&ctrl, work, RT_CONTROLLER_WORK_REALS, iwork, RT_CONTROLLER_WORK_INTS, NULL);")
    add("}")
    add("")
    add("/* every control period dt (s) */")
    add("void control_tick(rt_real t, const rt_real eta[6], const rt_real v[6], rt_real dt, rt_real tau[6]) {")
    add("    rt_controller_output_t out;")
    add("    int i, status = rt_controller_step(&ctrl, t, eta, v, dt, &out);  /* also theta_hat += dt*theta_hat_dot */")
    add("    if (status != RT_OK) { /* NaN/Inf or bad arguments: fail safe, e.g. zero thrust */ }")
    add("    for (i = 0; i < 6; ++i) tau[i] = out.tau[i];")
    add("}")
    add("```")
    add("")
    add("`rt_controller_eval(&ctrl, t, eta, v, theta_hat, &out)` is the pure function (no state): use it to run "
        "the adaptation law with your own integrator. All functions return `RT_OK` (0) or a negative `RT_ERR_*` "
        "code; `RT_ERR_NOT_FINITE` means an output is NaN/Inf (e.g. pitch at +-90 deg, where J(eta) is singular).")
    add("")
    add("### Inputs")
    add("")
    add("| input | size | meaning | units |")
    add("|---|---|---|---|")
    add("| `t` | 1 | time; the reference eta_o(t) and scaling S(t) of the config are functions of it | s |")
    add("| `eta` | 6 | x, y, z position and phi, theta, psi zyx Euler angles, earth frame (eq. 1) | m, m, m, rad, rad, rad |")
    add("| `v` | 6 | u, v, w body velocities and p, q, r body rates | m/s, m/s, m/s, rad/s, rad/s, rad/s |")
    add(f"| `theta_hat` | {n} | estimate of the adapted parameters, layout below | per parameter |")
    add("| `dt` (`rt_controller_step` only) | 1 | control period: theta_hat advances by dt * theta_hat_dot | s |")
    add("")
    add("### Outputs (`rt_controller_output_t`)")
    add("")
    add("| output | size | meaning | units |")
    add("|---|---|---|---|")
    add("| `tau` | 6 | control forces X, Y, Z and moments K, M, N in the body frame, eq. (17) | N, N, N, N m, N m, N m |")
    add(f"| `theta_hat_dot` | {n} | adaptation law, eq. (18): d theta_hat / dt | parameter units per s |")
    add("| `dxi` | 6 | region error Delta xi = sum_i k_pi max(0, f_i) grad f_i, eq. (10); zero inside the region | "
        "alpha * dxi is a velocity: m/s (0-2), rad/s (3-5) |")
    add("| `s` | 6 | sliding vector s = v - v_r, eq. (13) | m/s, m/s, m/s, rad/s, rad/s, rad/s |")
    add("")
    add("### Parameter vector layout (`theta_hat`, and the plant's `theta`)")
    add("")
    add("| index | macro | name | unit | meaning | config value | theta_hat(0) |")
    add("|---|---|---|---|---|---|---|")
    for i, name in enumerate(names):
        unit, meaning = _parameter_info(name, system.config.vehicle.preset)
        macro = "RT_THETA_" + re.sub(r"\W", "_", name, flags=re.ASCII)
        add(f"| {i} | `{macro}` | `{name}` | {unit} | {meaning} | {system.theta_true[i]:.6g} | "
            f"{system.theta_hat0[i]:.6g} |")
    add("")
    add("`RT_THETA_NOMINAL_INIT` (config values) and `RT_THETA_HAT0_INIT` (initial estimate) are initialisers "
        "in this order; `rt_controller_parameter_name(i)` returns the names.")
    add("")
    if p == "float":
        add("### Float precision notes")
        add("")
        add("- All arithmetic is single precision: CasADi's `sin`, `cos`, `tan`, `fmax`, `fabs` calls are mapped to "
            "`sinf`, ... and its literals carry an `f` suffix; the build uses `-Wdouble-promotion -Wfloat-conversion "
            "-Werror` and `make check-symbols` / `make m4-check-symbols` verify with `nm` that no double-precision "
            "libm function and no `__aeabi_d*` soft-double helper is referenced.")
        add("- `t` is a float: its resolution is 2^-23 t (about 8 us at t = 65 s, 0.5 ms at 1 h, 8 ms at 18 h). "
            "For long missions restart the time base of the reference, or export in double.")
        add("")
    add("## Memory")
    add("")
    add("| item | value |")
    add("|---|---|")
    add(f"| work sizes from `rt_controller_gen_work()` | sz_arg {c_work.get('sz_arg')}, sz_res "
        f"{c_work.get('sz_res')}, sz_iw {c_work.get('sz_iw')}, sz_w {c_work.get('sz_w')} |")
    add(f"| `RT_CONTROLLER_WORK_REALS` x {real_bytes} B + `RT_CONTROLLER_WORK_INTS` x 4 B | "
        f"{max(1, c_work.get('sz_w', 0)) * real_bytes + max(1, c_work.get('sz_iw', 0)) * 4} B "
        "(CasADi keeps the intermediates in local variables, so the real work array is not used) |")
    m4 = report.m4 or {}
    add(f"| `sizeof(rt_controller_t)` on Cortex-M4F | {_fmt(m4.get('sizeof_rt_controller_t'), 'd', ' B')} |")
    add(f"| `sizeof(rt_controller_output_t)` on Cortex-M4F | "
        f"{_fmt(m4.get('sizeof_rt_controller_output_t'), 'd', ' B')} |")
    stack = report.arm_stack or {}
    add(f"| stack, static (`-fstack-usage`, eval + generated function) | "
        f"{_fmt(stack.get('call_chain_static'), 'd', ' B')} |")
    add(f"| stack, measured on the emulated M4 (painting; includes libm) | {_fmt(m4.get('stack_bytes'), 'd', ' B')} |")
    add("| heap | none |")
    add("")
    add("## Code size (Cortex-M4F, arm-none-eabi-gcc -O2 -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 "
        "-mfloat-abi=hard)")
    add("")
    if report.arm_sizes:
        add(f"Compiler: {report.arm_compiler}.")
        add("")
        add("| object | .text | .data | .bss |")
        add("|---|---|---|---|")
        for obj in (f"{CONTROLLER}.o", "regiontrack_controller.o"):
            if obj in report.arm_sizes:
                s = report.arm_sizes[obj]
                add(f"| `{obj}` | {s['text']} | {s['data']} | {s['bss']} |")
        s = report.arm_controller_size
        add(f"| **controller total** | **{s['text']}** | **{s['data']}** | **{s['bss']}** |")
        if report.arm_footprint:
            f = report.arm_footprint
            add(f"| linked firmware footprint incl. libm/libgcc it pulls in (`m4/size_probe.c` minus baseline, "
                f"newlib-nano, `--gc-sections`) | {f['text']} | {f['data']} | {f['bss']} |")
        add("")
        add("(`make m4-size` prints these; the objects also hold CasADi's small metadata functions "
            "(`*_name_in`, `*_sparsity_*`), which `--gc-sections` drops when unused.)")
        if p == "double":
            add("")
            add("The Cortex-M4F FPU is single precision: a double build runs all arithmetic in software "
                "(`__aeabi_d*`), which is larger and much slower. Use `--precision float` there.")
    else:
        add("not measured (arm-none-eabi-gcc was not installed when this was exported; run `make m4-size`).")
    add("")
    add("## Time")
    add("")
    add(f"- Host: **{_fmt(report.host_ns_per_call, '.0f', ' ns')}** per `rt_controller_eval` call, median over "
        f"101 batches of 2000 calls (`make bench`; {report.host_compiler or 'cc'} -O2).")
    if m4:
        add(f"- Emulated Cortex-M4F (QEMU mps2-an386): **{_fmt(m4.get('instructions_per_call_exact'), 'd')} "
            "instructions** per call, exact (`make m4-trace`: `-singlestep -d exec,nochain`, one call between two "
            f"marker functions); {_fmt(m4.get('instructions_per_call_systick'), '.0f')} per call from SysTick with "
            "`-icount shift=0` over 100 calls (`make m4-run`, includes the loop).")
        add("- These are **instructions, not Cortex-M4 cycles**: QEMU charges every instruction the same (no "
            "pipeline, multi-cycle VDIV/VSQRT, flash wait states or branch refills). Calibrate on the real part "
            "(DWT CYCCNT) if cycle counts matter.")
    else:
        add("- Emulated Cortex-M4F: not measured (needs arm-none-eabi-gcc and qemu-system-arm; `make m4-trace`).")
    add("")
    add("## Accuracy")
    add("")
    tc = report.tau_check
    if tc:
        add(f"- `tau` of the C code against `system.controller` (CasADi, double) at {tc['states']} random states "
            f"(`regiontrack.embedded.random_states`, seed 0{', inputs rounded to float' if p == 'float' else ''}): "
            f"max relative error **{tc['max_rel']:.2g}**, median {tc['median_rel']:.2g} "
            "(relative error of a state = max_k |tau_k - tau_ref_k| / max_k |tau_ref_k|).")
        add(f"  Documented tolerance: {TAU_TOLERANCE[p]:g}. "
            + (f"Float rounding of the {report.operations.get(CONTROLLER, 0)} operations of the generated "
               "function, sinf/cosf/tanf included, gives a few to ~15 float ulps. "
               "Measured component by component the error can look large only where a component is nearly "
               "zero by cancellation of large terms (worst here "
               f"{tc['max_componentwise_rel']:.2g} relative); its absolute error stays below "
               f"{tc['max_abs']:.2g} (N or N m)." if p == "float" else
               "The generated C performs the same operations in the same order as CasADi's evaluator, "
               "so the difference is at most a few double ulps (zero on this host)."))
    else:
        add("- `tau` against CasADi: not measured.")
    if m4.get("max_rel_vs_reference") is not None:
        add(f"- On the emulated Cortex-M4F, at the {TEST_VECTOR_STATES} states of `m4/test_vectors.h`: max relative "
            f"error **{m4['max_rel_vs_reference']:.2g}** against CasADi (self-check tolerance "
            f"{M4_SELF_CHECK_TOLERANCE[p]:g}; verdict {m4.get('verdict')}).")
    tr = report.trajectory
    if tr:
        add(f"- Closed-loop example against the Python runner (RK4 at {cfg.simulation.step:g} s, "
            f"{tr['duration']:g} s): max |position error| **{tr['max_abs_position']:.2g} m**, angles "
            f"{tr['max_abs_angle']:.2g} rad, velocities {tr['max_abs_velocity']:.2g}, theta_hat "
            f"{tr['max_rel_theta_hat']:.2g} relative (documented tolerance "
            f"{TRAJECTORY_POSITION_TOLERANCE[p]:g} m in position).")
        if p == "float" and tr.get("plain"):
            pl = tr["plain"]
            add(f"  The float example keeps the state in float and compensates the RK4 update "
                "x += h/6 (k1 + 2 k2 + 2 k3 + k4) (Kahan summation). Without it (`make run-plain`) the error is "
                f"**{pl['max_abs_position']:.2g} m** in position and {pl['max_rel_theta_hat']:.2g} relative in "
                f"theta_hat (documented tolerance {TRAJECTORY_POSITION_TOLERANCE['float-plain']:g} m): at a "
                f"{cfg.simulation.step:g} s step the increments of slowly varying states are close to their float "
                "resolution and plain rounding loses or biases them. The controller itself contributes little "
                "(see tau above); this is why `rt_controller_step` sums theta_hat with compensation too.")
    else:
        add("- Closed-loop example against the Python runner: not checked at this export (`--verify` does). "
            f"Documented tolerance: {TRAJECTORY_POSITION_TOLERANCE[p]:g} m in position"
            + (" (configs/cube.yaml agrees to 0 m on x86-64 gcc: same operations, same order)" if p == "double" else
               " with the compensated state update of the example (configs/cube.yaml: 5e-7 m over 65 s), "
               f"{TRAJECTORY_POSITION_TOLERANCE['float-plain']:g} m without it (`make run-plain`: 1.5e-4 m)")
            + ".")
    add("")
    add("## Building")
    add("")
    add("```sh")
    add("make host            # strict C99: -std=c99 -Wall -Wextra -Werror -pedantic"
        + (" -Wdouble-promotion -Wfloat-conversion" if p == "float" else ""))
    add("make run             # closed loop -> build/host/trajectory.csv (t, eta, v, theta_hat, tau)")
    add("./build/host/example --zoh   # firmware-style: controller once per step, tau held, plant RK4 step")
    add("make bench check-symbols")
    add("cmake -S . -B build/cmake && cmake --build build/cmake   # same host build with CMake")
    add("make m4 m4-size m4-check-symbols   # arm-none-eabi-gcc, Cortex-M4F hard float")
    add("make m4-run m4-trace               # qemu-system-arm -M mps2-an386, semihosting, under timeout")
    add("```")
    add("")
    add("Debian packages for the Cortex-M4F targets: `gcc-arm-none-eabi`, `libnewlib-arm-none-eabi`, "
        "`qemu-system-arm` (QEMU 7.2).")
    add("")
    add("The example integrates with RK4 at `simulation.step` whatever `simulation.integrator` the config names; "
        "configs with very stiff gains (the paper's) need the stiff integrator in Python and diverge here. "
        "`--zoh` is what the vehicle sees (controller once per period, tau held, explicit-Euler adaptation): "
        "with large initial errors the adaptation transient can be too fast for the config's step, so check "
        "the control rate with `--zoh --step H` before flying it. Like the Python runner, the example stops "
        "with exit status 2 when the state leaves `simulation.sanity`'s bounds.")
    if report.messages:
        add("")
        add("## Notes from the export")
        add("")
        for message in report.messages:
            add(f"- {message}")
    add("")
    return "\n".join(lines)


# ----------------------------------------------------------------------------- command line
def build_parser(parser: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    """The command-line options; fills ``parser`` (e.g. a CLI subparser) if given."""
    parser = parser or argparse.ArgumentParser(prog="regiontrack codegen")
    parser.description = (
        "Write the controller of CONFIG as plain C99 (no heap, no CasADi at run time) with an API, "
        "the plant and an RK4 step for software-in-the-loop tests, an example, Makefile, "
        "CMakeLists.txt and README.md, then build and measure it.")
    parser.add_argument("config", help="experiment config (YAML)")
    parser.add_argument("--out", "-o", required=True, help="folder to write")
    parser.add_argument("--precision", choices=("double", "float"), default="double",
                        help="casadi_real of the generated code (float: single-precision FPUs such as Cortex-M4F)")
    parser.add_argument("--target", choices=("host", "cortex-m4f"), default="host",
                        help="default goal of the exported Makefile (both are always available)")
    parser.add_argument("--no-measure", action="store_true",
                        help="only write the files: no build, checks or numbers in README.md")
    parser.add_argument("--no-emulate", action="store_true", help="do not run the Cortex-M4F program under QEMU")
    parser.add_argument("--verify", action="store_true",
                        help="also run the Python runner and compare the example's trajectory with it")
    parser.add_argument("--states", type=int, default=100, help="random states of the tau check (default 100)")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    parser.add_argument("--force", action="store_true",
                        help="write into a non-empty folder that is not a previous export (same-named files are "
                             "overwritten; nothing else is touched)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``regiontrack codegen`` / ``codegen/export_controller.py``; returns the exit status."""
    return run_args(build_parser().parse_args(None if argv is None else list(argv)))


def run_args(args: argparse.Namespace) -> int:
    """Run the exporter for options parsed by :func:`build_parser` (e.g. as a CLI subcommand).

    Exit status: 0 on success, 1 if a build or check failed, 2 for bad arguments or an invalid config.
    """
    from .config import ConfigError

    if args.states < 1:
        print("error: --states must be at least 1", file=sys.stderr)
        return 2
    try:
        report = export_controller(args.config, Path(args.out), precision=args.precision, target=args.target,
                                   measure=not args.no_measure, emulate=not args.no_emulate,
                                   verify_trajectory=args.verify, states=args.states, force=args.force)
    except (ConfigError, FileNotFoundError, OutDirRefused) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except EmbeddedExportError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    if args.json:
        data = report.to_dict()
        if data.get("tau_check"):
            data["tau_check"].pop("per_state_rel", None)
        print(json.dumps(data, indent=2, default=str))
    else:
        print(report.summary())
    failed = report.symbols_ok is False or report.arm_symbols_ok is False or (
        report.m4 is not None and report.m4.get("exit_status") != 0)
    return 1 if failed else 0
