"""Closed-loop simulation: compiled RK4 rollouts and a stiff CVODES integrator.

The runner is thin: all arithmetic happens in generated, compiled C
(:mod:`regiontrack.compiled`).  A run is split into chunks of simulated time
(``simulation.chunk`` seconds); each chunk is one call into C that advances
the state through all its RK4 steps (a ``fold`` of the step inside a
``mapaccum`` over output samples), so Python is touched once per chunk, not
once per step.  Between chunks the runner checks for divergence, updates the
progress bar and can be interrupted with Ctrl-C without losing what was
computed.
"""

from ..results import Results
from .checks import VELOCITY_NAMES, Divergence, integrator_advice, state_names
from .cvodes import CvodesChunks
from .functions import cvodes_rhs, output_function, rk4_step, rk4_update, rollout_function, step_watch
from .protocol import SimulatedSystem
from .runtime import STOP_SIGNALS, ZeroCopyCall, progress_enabled
from .simulator import BUILD_FLAGS, Simulator, simulate

__all__ = [
    "rk4_step",
    "rk4_update",
    "rollout_function",
    "step_watch",
    "output_function",
    "Results",
    "Simulator",
    "simulate",
    "state_names",
    # importable from here as before the package split
    "BUILD_FLAGS",
    "STOP_SIGNALS",
    "VELOCITY_NAMES",
    "ZeroCopyCall",
    "cvodes_rhs",
    # the runner's public pieces (issue 10): the checks of a chunk, the CVODES stepper, what a system provides
    "CvodesChunks",
    "Divergence",
    "SimulatedSystem",
    "integrator_advice",
    "progress_enabled",
]
