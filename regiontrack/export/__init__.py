"""The firmware export (``regiontrack codegen``): a config's controller as self-contained C.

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

The modules, one concern each:

- :mod:`.functions`: the CasADi functions to export (controller, plant, plant RK4 step)
- :mod:`.csource`: CasADi's C made strict C99 / single precision; C literals and strings
- :mod:`.documents` and ``templates/``: every exported file filled from data (``@KEY@`` and jinja2)
- :mod:`.accuracy`: random states, references, tau and trajectory comparisons, documented tolerances
- :mod:`.measure`: build and measure on the host and on QEMU's Cortex-M4F
- :mod:`.report`: :class:`ExportReport`, the content of export.json
- :mod:`.exporter`: :func:`export_controller` and the rules for ``--out``
- :mod:`.cli`: ``regiontrack codegen``; :mod:`.params`: runtime parameters (``rt_params_t``);
  :mod:`.pil`: ``regiontrack pil`` (processor-in-the-loop)
"""

from .accuracy import (
                       ETA_NAMES,
                       M4_SELF_CHECK_TOLERANCE,
                       TAU_NAMES,
                       TAU_TOLERANCE,
                       TEST_VECTOR_STATES,
                       TRAJECTORY_POSITION_TOLERANCE,
                       compare_tau,
                       compare_trajectories,
                       python_trajectory,
                       random_states,
                       read_csv,
                       reference_outputs,
                       round_states,
)
from .cli import build_parser, main, run_args
from .csource import PRECISIONS, c_comment, c_string, generate_c, silence_unused_parameters, to_single_precision
from .documents import render_readme
from .errors import EmbeddedExportError, OutDirRefused
from .exporter import TARGETS, export_controller
from .functions import CONTROLLER, PLANT, PLANT_RK4, export_functions
from .measure import read_m4_output, run_eval, run_m4
from .report import ExportReport

__all__ = [
    "PRECISIONS", "TARGETS", "TAU_TOLERANCE", "TRAJECTORY_POSITION_TOLERANCE", "M4_SELF_CHECK_TOLERANCE",
    "TEST_VECTOR_STATES", "CONTROLLER", "PLANT", "PLANT_RK4", "ETA_NAMES", "TAU_NAMES",
    "EmbeddedExportError", "OutDirRefused", "ExportReport",
    "export_controller", "export_functions", "generate_c", "to_single_precision", "silence_unused_parameters",
    "c_comment", "c_string", "random_states", "round_states", "reference_outputs", "compare_tau",
    "compare_trajectories", "python_trajectory", "read_csv", "run_eval", "run_m4", "read_m4_output",
    "render_readme", "build_parser", "main", "run_args",
]
