"""Metrics of a run: time to enter the region, effort, peaks, the Lyapunov check.

Convergence to a region is asymptotic to its boundary, so "inside" is
measured with a stated tolerance delta (``metrics.entry_tolerance``, in m or
rad): a sample counts as inside region function i when
f_i <= delta * |df_i/d eta|, i.e. when it is within about delta of the
boundary (for a box coordinate: |d_j| <= b_j + delta); the gradient is taken in eta,
so delta is a distance in the vehicle's coordinates even when S(t) scales the region.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from .config import Config
from .regions import COORDINATES
from .results import Results, region_functions

__all__ = ["region_labels", "compute_metrics", "pipe_clearance", "entry_times", "energy_metrics",
           "thruster_limits"]


def region_labels(config: Config) -> list[str]:
    """A readable label per region function, in the order of f (their key paths)."""
    return [label for label, _, _ in region_functions(config)]


def entry_times(t: np.ndarray, inside: npt.ArrayLike) -> tuple[float | None, float | None, float | None]:
    """(first entry, settle time, fraction of time inside after first entry) of one flag series.

    The settle time is the start of the final stretch inside that lasts to the
    end of the run (None if the run ends outside).
    """
    t = np.round(t, 9)   # RK4 carries t as repeated t + h: 3.9299999999996 s reads as 3.93 s
    inside = np.asarray(inside, dtype=bool)
    if not inside.any():
        return None, None, None
    first = int(np.argmax(inside))
    if inside[-1]:
        outside = np.flatnonzero(~inside)
        settle = float(t[outside[-1] + 1]) if outside.size else float(t[0])
    else:
        settle = None
    dt = np.diff(t[first:])
    flags = inside[first:-1].astype(float)
    fraction = float(np.sum(dt * flags) / np.sum(dt)) if dt.size and np.sum(dt) > 0 else 1.0
    return float(t[first]), settle, fraction


def pipe_clearance(config: Config, eta: np.ndarray) -> np.ndarray | None:
    """Signed distance from ODIN's hull to the pipe wall (m) per sample; None without a pipe.

    The pipe's axis runs along x through ``pipe.center`` (y, z): radius
    R_L = large_diameter/2 for x >= joint_x, R_s = small_diameter/2 for x < joint_x,
    joined by a flat step at x = joint_x.  In the (x, radial) half-plane the
    wall is three segments; the clearance is the distance from the vehicle's
    centre to the nearest one minus the hull radius, negative when the hull
    cuts the wall.
    """
    pipe = config.pipe
    if pipe is None:
        return None
    x = eta[:, 0]
    r = np.hypot(eta[:, 1] - pipe.center[0], eta[:, 2] - pipe.center[1])
    big, small, xj = pipe.large_diameter / 2, pipe.small_diameter / 2, pipe.joint_x
    to_big = np.hypot(np.minimum(x - xj, 0.0), r - big)            # r = R_L, x >= xj
    to_small = np.hypot(np.maximum(x - xj, 0.0), r - small)        # r = R_s, x <= xj
    to_step = np.hypot(x - xj, np.clip(r, small, big) - r)          # x = xj, R_s <= r <= R_L
    distance = np.minimum(np.minimum(to_big, to_small), to_step)
    inside = np.where(x >= xj, r < big, r < small)
    return np.where(inside, distance, -distance) - config.vehicle.hull_radius


def _integral(t, y):
    if len(t) < 2:
        return 0.0
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def thruster_limits(config: Config) -> np.ndarray | None:
    """Per-thruster forward limits (N) of ``plant.thrusters``, or None without thrusters."""
    bounds = thruster_bounds(config)
    return None if bounds is None else bounds[1]


def thruster_bounds(config: Config) -> tuple[np.ndarray, np.ndarray] | None:
    """Per-thruster (lower, upper) thrust bounds (N): (-reverse_limit, limit); None without thrusters."""
    tc = config.plant.thrusters
    if tc is None:
        return None
    n = 8 if tc.positions is None else len(tc.positions)

    def per(value):
        return np.broadcast_to(np.atleast_1d(np.asarray(value, dtype=float)), (n,)).copy()

    upper = per(tc.limit)
    return -(per(tc.reverse_limit) if tc.reverse_limit is not None else upper), upper


def energy_metrics(config: Config, results: Results, t_from: float = 0.0, tolerance: float = 0.01) -> dict:
    """Energy and region metrics of a run with plant options (outputs ``tau_applied`` etc.).

    Over the samples with t >= ``t_from``:

    - ``energy_tau2``: integral of tau^T tau of the force the plant receives (N^2 s);
    - ``energy_thrust15``: integral of sum_j |f_j|^1.5 (N^1.5 s), a thruster-power proxy
      (ideal actuator-disk power grows like |f|^1.5); without thrusters: NaN;
    - ``peak_thrust`` (N, max_j |f_j|), ``peak_tau`` (N or N m, max_i |tau_i|);
    - ``saturated_fraction``: fraction of time any thruster's demand B_t^+ tau exceeds its limit;
    - ``time_outside_s`` / ``fraction_outside``: time with the vehicle outside the config's
      region (the task region, also for the point tracker and PD) by more than ``tolerance``
      (m or rad; f_i > tolerance |grad f_i|);
    - ``max_excursion``: largest f_i / |grad f_i| (about the distance outside, m or rad).
    """
    t, out = results.t, results.outputs
    keep = t >= t_from - 1e-12
    tk = t[keep]

    def integral(y):
        return _integral(tk, y[keep])

    tau = out["tau_applied"] if "tau_applied" in out else out["tau"]
    metrics = {"t_from": float(t_from), "duration_s": float(tk[-1] - tk[0]) if tk.size else 0.0,
               "energy_tau2": integral(np.sum(tau**2, axis=1)),
               "peak_tau": float(np.abs(tau[keep]).max()) if tk.size else 0.0}
    bounds = thruster_bounds(config)
    if "thrust" in out and out["thrust"].shape[1] and bounds is not None:   # (thrust is recorded with thrusters)
        f = out["thrust"]
        metrics["energy_thrust15"] = integral(np.sum(np.abs(f) ** 1.5, axis=1))
        metrics["peak_thrust"] = float(np.abs(f[keep]).max())
        if tk.size:   # per thruster: the extremes reached, against the limits
            metrics["thrust_per_thruster"] = {"max_N": f[keep].max(axis=0).tolist(), "limit_N": bounds[1].tolist(),
                                              "min_N": f[keep].min(axis=0).tolist(), "reverse_N": bounds[0].tolist()}
        demand = out["thrust_demand"]
        saturated = np.any((demand > bounds[1]) | (demand < bounds[0]), axis=1).astype(float)
        metrics["saturated_fraction"] = integral(saturated) / max(metrics["duration_s"], 1e-300)
    else:
        metrics.update(energy_thrust15=float("nan"), peak_thrust=float("nan"), saturated_fraction=float("nan"))
    f_task, grad = out["task_f"], out["task_grad_norm"]
    excursion = f_task / np.maximum(grad, 1e-12)
    outside = np.any(f_task > tolerance * grad, axis=1).astype(float)
    metrics["time_outside_s"] = integral(outside)
    metrics["fraction_outside"] = metrics["time_outside_s"] / max(metrics["duration_s"], 1e-300)
    metrics["max_excursion"] = float(excursion[keep].max()) if tk.size else 0.0
    metrics["tolerance"] = tolerance
    return metrics


def compute_metrics(config: Config, results: Results) -> dict:
    """The metrics of ``metrics.json`` (plain Python types)."""
    t, out = results.t, results.outputs
    labels = region_labels(config)
    per_function = {}
    inside = results.inside
    if inside is None:
        raise ValueError("the results have no 'inside' flags (a Results of the runner has them)")
    for i, label in enumerate(labels):
        first, settle, fraction = entry_times(t, inside[:, i])
        per_function[label] = {
            "first_entry_s": first,
            "settle_s": settle,
            "fraction_inside_after_entry": fraction,
            "final_f": float(out["task_f"][-1, i]),
        }
    all_first, all_settle, all_fraction = entry_times(t, inside.all(axis=1))
    tau = out["tau"]
    V = out["V"].ravel()
    increases = np.diff(V)
    # each step may rise by integration error only: 1e-6 of the current value (not of V(0), which
    # can be orders of magnitude larger and would hide a late increase)
    allowed = 1e-6 * np.abs(V[:-1]) + 1e-9
    worst = int(np.argmax(increases - allowed)) if increases.size else 0
    max_increase = float(increases.max()) if increases.size else 0.0
    v_tolerance = float(allowed[worst]) if increases.size else 1e-9
    v_ok = bool(np.all(increases <= allowed))
    err = results.eta - out["eta_o"]
    metrics = {
        "status": results.status,
        "message": results.message,
        "simulated_s": float(t[-1]),
        "samples": int(len(t)),
        "entry_tolerance": results.entry_tolerance,
        "entry_tolerance_meaning": "inside f_i when f_i <= tol * |df_i/d eta| (about tol m or rad past the "
                                   "boundary, in eta)",
        "region_functions": per_function,
        "all_inside": {"first_entry_s": all_first, "settle_s": all_settle,
                       "fraction_inside_after_entry": all_fraction},
        "peaks_note": "peaks are taken over the saved samples (simulation.output_step); "
                      "faster transients between samples are not seen",
        "peak_abs_tau": dict(zip(["X", "Y", "Z", "K", "M", "N"], map(float, np.abs(tau).max(axis=0)))),
        "effort_integral_tau_squared": _integral(t, np.sum(tau**2, axis=1)),
        "effort_integral_abs_tau": _integral(t, np.sum(np.abs(tau), axis=1)),
        "peak_speed_m_s": float(np.linalg.norm(results.v[:, :3], axis=1).max()),
        "peak_angular_rate_rad_s": float(np.linalg.norm(results.v[:, 3:], axis=1).max()),
        "peak_reference_speed_m_s": float(np.linalg.norm(out["vr"][:, :3], axis=1).max()),
        "final_error": dict(zip(COORDINATES, map(float, err[-1]))),
        "final_theta_hat": dict(zip(results.parameter_names, map(float, results.theta_hat[-1]))),
        "lyapunov": {
            "V0": float(V[0]),
            "V_final": float(V[-1]),
            "max_increase": max_increase,
            "tolerance": v_tolerance,
            "tolerance_rule": "V[k+1] - V[k] <= 1e-6 |V[k]| + 1e-9 at every sample",
            "non_increasing": v_ok,
            "note": "the plant has no disturbance and the true parameters, so V must not increase "
                    "(eq. 22) up to integration error",
        },
        "wall_time_s": {k: float(v) for k, v in results.timings.items()},
    }
    plant = config.plant
    # projection keeps V' <= the bound of eq. (22) (with theta_d inside the box); leakage does not
    modified = (plant.current is not None or plant.thrusters is not None
                or config.controller.type in ("pd", "smc", "stsmc") or config.adaptation.leakage is not None)
    if modified:
        metrics["lyapunov"]["applicable"] = False
        metrics["lyapunov"]["note"] = ("eq. (22) does not apply to this run (current, thrusters, PD, sliding mode or "
                                       "a modified adaptive law); V is reported for information")
    if "tau_applied" in out:
        metrics["plant"] = energy_metrics(config, results, tolerance=config.metrics.entry_tolerance)
    clearance = pipe_clearance(config, results.eta)
    if clearance is not None:
        k = int(np.argmin(clearance))
        metrics["pipe_clearance"] = {"min_m": float(clearance[k]), "at_s": float(t[k]),
                                     "positive_throughout": bool(np.all(clearance > 0))}
    return metrics
