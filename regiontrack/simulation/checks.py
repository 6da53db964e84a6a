"""When a run must stop: the divergence checks of a chunk, the decision between them, and what the
runner says about it (readable state names, advice).

Two checks guard a run.  At every saved sample (:func:`first_divergent_sample`): a state is not
finite, the position is far from the reference point eta_o, a speed or an estimate exceeds its
sanity bound, or the pitch reached the Euler-angle singularity.  After every integration step,
inside the compiled RK4 loop (:func:`regiontrack.simulation.step_watch`), whose record of the first
failed step :func:`first_failed_step` reads.  :func:`first_divergence` decides which of the two
stops the run: the earlier one.  :meth:`regiontrack.simulation.Simulator.check_chunk` applies all
three to a chunk; the Simulator's own loop and the sweep's batched loop both call it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import SanityConfig, SimulationConfig
from ..kinematics import PITCH_LIMIT
from ..regions import COORDINATES
from ..results import VELOCITY_NAMES
from ..state import V
from .protocol import SimulatedSystem

__all__ = ["Divergence", "VELOCITY_NAMES", "first_divergence", "first_divergent_sample", "first_failed_step",
           "integrator_advice", "state_names"]

#: what a check returns: (row of the first failing sample, reason), or (None, "") when all hold
Check = tuple[int | None, str]

PITCH_REASON = ("reached or crossed the Euler-angle singularity (|cos theta| < 1e-3 or theta crossed +-90 deg), "
                "where J2(eta) is singular")


@dataclass(frozen=True)
class Divergence:
    """Where a chunk diverged: the run keeps the samples before ``row`` and stops.

    Attributes
    ----------
    row : int
        The first sample of the chunk that is not kept (the rows before it passed every check).
    t : float
        Time of the failure [s]: the sample's, or the end of the failed integration step.
    reason : str
        What failed, naming the state component and the bound.
    message : str
        The run's message: ``simulation diverged at t = ... s: <reason>`` (``Results.message``
        adds advice after it).
    """

    row: int
    t: float
    reason: str
    message: str


def state_names(system: SimulatedSystem) -> list[str]:
    """Readable names of the components of x = [eta; v; theta_hat] (+ extra plant states)."""
    return ([f"eta[{i}] ({n})" for i, n in enumerate(COORDINATES)]
            + [f"v[{i}] ({n})" for i, n in enumerate(VELOCITY_NAMES)]
            + [f"theta_hat[{i}] ({n})" for i, n in enumerate(system.parameter_names)]
            + list(system.extra_state_names))


def first_divergent_sample(chunk: np.ndarray, eta_o: np.ndarray, sanity: SanityConfig, names: list[str],
                           theta_hat: slice, previous_pitch: float | None = None) -> Check:
    """(row, reason) of the first sample of ``chunk`` (rows [x; t]) that is non-finite or out of
    the ``simulation.sanity`` bounds, else (None, '').

    ``eta_o`` holds the reference point at each sample (rows); ``previous_pitch`` (the pitch of
    the sample before the chunk) lets a crossing of theta = +-90 deg between two samples be seen
    as a sign change of cos theta.
    """
    x = chunk[:, :-1]
    bad = ~np.isfinite(x)
    with np.errstate(all="ignore"):
        distance = np.linalg.norm(x[:, :3] - eta_o[:, :3], axis=1)
    far = ~(distance <= sanity.max_position_error)
    speed = np.abs(x[:, V]) > sanity.max_speed
    params = np.abs(x[:, theta_hat]) > sanity.max_parameter
    with np.errstate(all="ignore"):
        cos_pitch = np.cos(x[:, 4])
        before = np.r_[np.cos(previous_pitch) if previous_pitch is not None else cos_pitch[0], cos_pitch[:-1]]
        pitch = (np.abs(cos_pitch) < np.cos(PITCH_LIMIT)) | (before * cos_pitch < 0)
    rows = np.flatnonzero(bad.any(1) | far | speed.any(1) | params.any(1) | pitch)
    if rows.size == 0:
        return None, ""
    r = rows[0]
    if bad[r].any():
        j = int(np.flatnonzero(bad[r])[0])
        return r, f"{names[j]} became {x[r, j]} (not finite)"
    if far[r]:
        return r, (f"the position is {distance[r]:.4g} m from the reference point eta_o, beyond "
                   f"simulation.sanity.max_position_error = {sanity.max_position_error:g} m")
    if pitch[r]:
        return r, f"eta[4] (theta) = {x[r, 4]:.6g} rad {PITCH_REASON}"
    if speed[r].any():
        j = V.start + int(np.flatnonzero(speed[r])[0])
        return r, (f"{names[j]} = {x[r, j]:.4g} exceeds simulation.sanity.max_speed = "
                   f"{sanity.max_speed:g}")
    j = theta_hat.start + int(np.flatnonzero(params[r])[0])
    return r, (f"{names[j]} = {x[r, j]:.4g} exceeds simulation.sanity.max_parameter = "
               f"{sanity.max_parameter:g}")


def first_failed_step(watch: np.ndarray | None, take: int, names: list[str], sanity: SanityConfig) -> Check:
    """(row, reason) of the first sample after an integration step that failed a check of
    :func:`regiontrack.simulation.step_watch` (the samples before it are clean), else (None, '').

    ``watch`` is the rollout's ``watch`` output of the chunk (rows: time, cause, state of the
    first failed step so far), None when the integrator has no per-step watch.
    """
    if watch is None:
        return None, ""
    failed = np.flatnonzero(watch[:take, 1] > 0)
    if failed.size == 0:
        return None, ""
    t_bad, cause, x = watch[failed[0], 0], int(watch[failed[0], 1]), watch[failed[0], 2:]
    if cause == 1:
        j = int(np.flatnonzero(~np.isfinite(x))[0])
        reason = f"{names[j]} became {x[j]} (not finite)"
    elif cause == 2:
        reason = f"eta[4] (theta) = {x[4]:.6g} rad {PITCH_REASON}"
    else:
        j = V.start + int(np.argmax(np.abs(x[V])))
        reason = f"{names[j]} = {x[j]:.4g} exceeds simulation.sanity.max_speed = {sanity.max_speed:g}"
    return int(failed[0]), (f"at t = {t_bad:.6g} s (checked at the integration step ending there, "
                            f"between saved samples): {reason}")


def first_divergence(chunk: np.ndarray, sample: Check, step: Check,
                     watch: np.ndarray | None = None) -> Divergence | None:
    """The earlier of a failed sample check and a failed step check of ``chunk``, else None.

    ``sample`` and ``step`` are what :func:`first_divergent_sample` and :func:`first_failed_step`
    (or a system's own versions of them) found; a failed step wins a tie, since it happened
    before the sample at the end of its interval.
    """
    (bad_row, reason), (step_row, step_reason) = sample, step
    if step_row is not None and (bad_row is None or step_row <= bad_row):
        assert watch is not None, "a failed step was read from the step watch"
        return Divergence(step_row, float(watch[step_row, 0]), step_reason, f"simulation diverged {step_reason}")
    if bad_row is not None:
        t_fail = float(chunk[bad_row, -1])
        return Divergence(int(bad_row), t_fail, reason, f"simulation diverged at t = {t_fail:.6g} s: {reason}")
    return None


def integrator_advice(sim: SimulationConfig) -> str:
    """What to try when a run with these ``simulation`` settings diverged or failed."""
    if sim.integrator == "rk4":
        return (f"Try a smaller simulation.step (now {sim.step:g} s) or the stiff integrator "
                "(simulation.integrator: cvodes); the paper's gains need the latter")
    return f"Try tighter simulation.rtol/atol (now {sim.rtol:g}/{sim.atol:g}) or a larger max_num_steps"
