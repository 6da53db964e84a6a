"""Semantic checks of a whole config, across sections, that the field types cannot express: names that
must agree (adapted parameters, bounds), list lengths that depend on other sections, and the
numerical checks of the reference (poles, kinks and the pitch singularity between samples, S(t)
nonsingular, the current's depth factor smooth over the depths visited).

Each check returns :class:`~regiontrack.config.errors.Problem` s with whole key paths.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq

from ..reference import scaling_function
from ..reference_checks import depth_range, expression_problems, reference_pitch_problems, reference_problems
from .errors import Problem

__all__ = ["config_problems"]


def config_problems(config) -> list[Problem]:
    """Every cross-section problem of a :class:`~regiontrack.config.Config`, in key order."""
    problems = _adaptation_problems(config)
    rough = _reference_smoothness_problems(config)
    problems += rough + (_reference_pitch_problems(config) if not any(
        p.path == "reference.eta_o[4]" for p in rough) else [])
    problems += _scaling_problems(config)
    if not rough:   # the depths the run visits follow the reference
        problems += _current_problems(config)
    problems += _plant_and_adaptation_problems(config)
    problems += _damping_schedule_problems(config)
    return problems


def _adaptation_problems(config) -> list[Problem]:
    adaptation, problems = config.adaptation, []
    unknown = [n for n in adaptation.parameters if n not in config.vehicle.parameters]
    if unknown:
        problems.append(Problem("adaptation.parameters", f"{unknown} are not vehicle parameters "
                                f"(known: {sorted(config.vehicle.parameters)})"))
    if len(set(adaptation.parameters)) != len(adaptation.parameters):
        problems.append(Problem("adaptation.parameters", "a parameter is named twice"))
    gain = adaptation.gain
    if isinstance(gain, list) and len(gain) not in (1, len(adaptation.parameters)):
        problems.append(Problem("adaptation.gain", f"needs {len(adaptation.parameters)} entries "
                                f"(one per adapted parameter) or one number, got {len(gain)}"))
    est = adaptation.initial_estimate
    if isinstance(est, dict):
        extra = [n for n in est if n not in adaptation.parameters]
        if extra:
            problems.append(Problem("adaptation.initial_estimate", f"{extra} are not adapted parameters"))
    return problems


def _reference_smoothness_problems(config) -> list[Problem]:
    """eta_o(t) smooth over the run (a waypoint path is C^2 and finite by construction)."""
    return [Problem(*p) for p in reference_problems(config.reference, config.simulation.duration, "eta_o")]


def _reference_pitch_problems(config) -> list[Problem]:
    """The reference pitch away from +-90 deg over the run."""
    if config.reference.eta_o is None:
        return []
    return [Problem(*p) for p in reference_pitch_problems(config.reference, config.simulation.duration)]


def _scaling_problems(config) -> list[Problem]:
    scaling, duration = config.reference.scaling, config.simulation.duration
    problems = [Problem(*p) for p in reference_problems(config.reference, duration, "scaling")]
    return problems or _nonsingular_scaling_problems(scaling, duration)


def _current_problems(config) -> list[Problem]:
    """The current's depth factor must be smooth over the depths the run may visit."""
    current, duration = config.plant.current, config.simulation.duration
    if current is None:
        return []
    lo, hi = depth_range(config.reference, config.initial_state.eta_values()[2], duration)
    return [Problem(*p) for p in expression_problems([current.depth_factor], lo, hi, "plant.current.depth_factor",
                                                     name="z", unit="m", indexed=False)]


def _damping_schedule_problems(config) -> list[Problem]:
    schedule = config.controller.damping_schedule
    if schedule is None or not isinstance(schedule.width, list) or len(schedule.width) == len(config.regions):
        return []
    return [Problem("controller.damping_schedule.width", f"needs one entry per region ({len(config.regions)}) or "
                    f"one number, got {len(schedule.width)}")]


def _plant_and_adaptation_problems(config) -> list[Problem]:
    problems = []
    projection = config.adaptation.projection
    if projection is not None and isinstance(projection.bounds, dict):
        extra = [n for n in projection.bounds if n not in config.adaptation.parameters]
        if extra:
            problems.append(Problem("adaptation.projection.bounds", f"{extra} are not adapted parameters"))
    current, simulation = config.plant.current, config.simulation
    if current is not None and current.gauss_markov is not None and simulation.integrator == "rk4":
        ratio = current.gauss_markov.sample_time / simulation.step
        if abs(ratio - round(ratio)) > 1e-9 * ratio:
            problems.append(Problem("plant.current.gauss_markov.sample_time",
                                    f"{current.gauss_markov.sample_time} must be a multiple of simulation.step "
                                    f"({simulation.step}) so that the kinks of the piecewise-linear current fall "
                                    "on RK4 step boundaries"))
    return problems


def _nonsingular_scaling_problems(scaling, duration: float) -> list[Problem]:
    """S(t) must be nonsingular over the whole run (sampled finely)."""
    fn = scaling_function(scaling)
    times = np.linspace(0.0, duration, 2001)
    values = np.array(fn.map(times.size)(times)).reshape(6, times.size, 6).transpose(1, 0, 2)

    def singular(ti, smallest):
        return [Problem("reference.scaling", f"S(t) is singular at t = {ti:.4g} s (smallest singular value "
                        f"{smallest:.3g}); eq. (5) needs S(t) nonsingular over the whole run 0..{duration} s")]

    def relative_smallest(Si):
        sv = np.linalg.svd(Si, compute_uv=False)
        return sv[-1] / max(sv[0], 1.0), sv[-1]

    sigma = np.empty(times.size)
    det = np.empty(times.size)
    for k, (ti, Si) in enumerate(zip(times, values)):
        if not np.all(np.isfinite(Si)):
            return [Problem("reference.scaling", f"S(t) is not finite at t = {ti:.4g} s")]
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
