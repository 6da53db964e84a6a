"""The per-run numbers of the paper-law energy study (``benchmarks/energy.py``), on the sweep engine.

:func:`window_metrics` computes, from one run's results, the study's columns over the whole run
and over the steady window t >= ``STEADY_FROM`` (thruster energy proxies, time outside and the
maximum excursion of the run's own region, time outside each region size b, the pipe clearance,
theta_hat / theta_true); :func:`sweep_metrics` is the same as the ``energy_paper_law`` reducer of
:mod:`regiontrack.sweep.engine`, so the workers compute it and no trajectory reaches the client.
"""

from __future__ import annotations

from .variants import TOLERANCE, excursions, integral, region_size

__all__ = ["STEADY_FROM", "WINDOWS", "window_metrics", "sweep_metrics"]

STEADY_FROM = 20.0        # s: after the approach transient
WINDOWS = (("run", 0.0), ("steady", STEADY_FROM))


def window_metrics(system, config, results, base: dict, sizes, own: float) -> dict[str, dict]:
    """{window: {column: number}} of one run; ``own``: the size of the run's own region (the task's
    for the point tracker and PD + g), ``sizes``: the sizes b of the ``outside_b*`` columns."""
    from ..metrics import energy_metrics, pipe_clearance

    every = sorted(set(sizes) | {own})
    flags, distance = excursions(base, results, every)
    t = results.t
    clearance = pipe_clearance(config, results.eta)
    ratio = results.theta_hat / system.theta_true
    out = {}
    for window, t_from in WINDOWS:
        m = energy_metrics(config, results, t_from=t_from, tolerance=TOLERANCE)
        row = dict(m)
        keep = t >= t_from - 1e-12
        for b in sizes:
            row[f"outside_b{b:g}"] = integral(t[keep], flags[b][keep].astype(float))
        # the run's own region (point tracker, PD: the task region), as exact distances
        row["time_outside_s"] = integral(t[keep], flags[own][keep].astype(float))
        row["fraction_outside"] = row["time_outside_s"] / max(m["duration_s"], 1e-300)
        row["max_excursion"] = float(distance[own][keep].max())
        row["min_clearance_m"] = float(clearance.min()) if clearance is not None else float("nan")
        row["theta_ratio_min"] = float(ratio.min())
        row["theta_ratio_max"] = float(ratio.max())
        out[window] = row
    return out


def sweep_metrics(system, config, results, options) -> dict:
    """The ``energy_paper_law`` reducer: columns ``<window>.<metric>``; ``options``: base (the task's
    resolved config) and sizes.  The run's own region size is that of its config's position region
    (the task's own for the point tracker and PD + g, whose configs keep the task's regions)."""
    own = region_size(config.model_dump())
    per_window = window_metrics(system, config, results, options["base"], options["sizes"], own)
    return {f"{window}.{k}": v for window, row in per_window.items() for k, v in row.items()}
