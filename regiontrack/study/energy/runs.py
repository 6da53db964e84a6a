"""One run of the energy study: its numbers per window, alone or on the sweep engine (the ``energy`` reducer)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ..variants import TOLERANCE, excursions, integral
from .plan import STEADY_FROM, Job

__all__ = ["WINDOWS", "window_metrics", "run_job", "sweep_metrics", "job_sweep", "rows_from_frame", "run_on_engine"]

WINDOWS = (("run", 0.0), ("steady", STEADY_FROM))


def window_metrics(system, config, results, base: dict, sizes) -> dict[str, dict]:
    """The study's numbers of one run per window (run: t >= 0, steady: t >= STEADY_FROM)."""
    from regiontrack.metrics import energy_metrics

    flags, distance = excursions(base, results, sizes)
    t = results.t
    tau = results.outputs["tau_applied"]
    w = _blend_samples(system, results)
    out = {}
    for window, t_from in WINDOWS:
        m = energy_metrics(config, results, t_from=t_from, tolerance=TOLERANCE)
        keep = t >= t_from - 1e-12
        row = {"energy_thrust15": m["energy_thrust15"], "energy_tau2": m["energy_tau2"],
               "energy_abs_tau": integral(t[keep], np.sum(np.abs(tau[keep]), axis=1)),
               "peak_thrust": m["peak_thrust"], "saturated_fraction": m["saturated_fraction"],
               "duration_s": m["duration_s"],
               # the scheduled law's blend (0: inner damping Kv_in, 1: full Kv), mean over the window
               "blend_mean": float(np.mean(w[keep])) if w is not None else float("nan")}
        for b in sizes:
            row[f"outside_b{b:g}"] = integral(t[keep], flags[b][keep].astype(float))
            row[f"excursion_b{b:g}"] = float(distance[b][keep].max())
            inside = ~flags[b]
            row[f"entry_b{b:g}"] = float(t[np.argmax(inside)]) if inside.any() else float("nan")
        out[window] = row
    return out


def _labels(job: Job, window: str, status: str, wall: float) -> dict:
    return {"task": job.task, "study": job.study, "controller": job.controller, "q": job.q, "layer": job.layer,
            "size": job.size, "speed": job.speed, "seed": job.seed, "step": job.step,
            "layer_factor": job.layer_factor, "window": window, "status": status, "wall_s": wall}


def run_job(job: Job) -> list[dict]:
    """One run alone (``rt.build`` + ``Simulator``, no sweep engine): the study's rows of it."""
    import regiontrack as rt
    from regiontrack.simulation import Simulator

    start = time.perf_counter()
    system = rt.build(job.config)
    results = Simulator(system, cache_dir=job.cache_dir, progress=False).run()
    wall = time.perf_counter() - start
    per_window = window_metrics(system, system.config, results, job.base, job.sizes)
    return [_labels(job, window, results.status, wall) | per_window[window] for window, _ in WINDOWS]


def sweep_metrics(system, config, results, options) -> dict:
    """The ``energy`` reducer of the sweep engine (``regiontrack.sweep.engine.REDUCERS``): the
    columns ``<window>.<metric>`` of one run, computed on the worker; ``options``: base (the
    task's resolved config, whose regions the excursions are measured from) and sizes (the
    region sizes b of the excursion columns)."""
    per_window = window_metrics(system, config, results, options["base"], options["sizes"])
    return {f"{window}.{k}": v for window, row in per_window.items() for k, v in row.items()}


# ----------------------------------------------------------------------------- on the sweep engine
def job_sweep(task: str, jobs: list[Job], base_path: Path, name: str) -> dict:
    """The sweep of one task's runs (run i is ``jobs[i]``) with the ``energy`` reducer."""
    from ...sweep.spec import sweep_of_configs

    return sweep_of_configs(name, base_path, [job.config for job in jobs],
                            reduce={"name": "energy", "options": {"base": jobs[0].base, "sizes": list(jobs[0].sizes)}},
                            description=f"regiontrack study energy, task {task}: {len(jobs)} runs")


def rows_from_frame(frame, jobs: list[Job]) -> list[dict]:
    """The study's rows (two per run: windows) from a sweep's rows (run_id i = jobs[i])."""
    by_id = {int(r["run_id"]): r for r in frame.to_dict("records")}
    rows = []
    for i, job in enumerate(jobs):
        r = by_id.get(i)
        if r is None:
            continue
        for window, _ in WINDOWS:
            prefix = f"{window}."
            values = {k[len(prefix):]: v for k, v in r.items() if k.startswith(prefix)}
            if not values:   # no results (failed to build): the columns of the others, as NaN
                values = {k[len(prefix):]: float("nan") for k in frame.columns if k.startswith(prefix)}
            rows.append(_labels(job, window, r["status"], float(r["wall_s"])) | values)
    return rows


def run_on_engine(jobs: list[Job], task_paths: dict[str, Path], sweep_dir: Path, *, workers: int,
                  cache_dir, resume: bool, quick: bool) -> tuple[list[dict], str]:
    """Run every job on the sweep engine, a sweep per task; (rows, status of the worst sweep)."""
    import regiontrack as rt
    from regiontrack.sweep.spec import load_sweep_file
    from regiontrack.sweep.store import clear_sweep_folder

    rows, status = [], "completed"
    for task, path in task_paths.items():
        mine = [j for j in jobs if j.task == task]
        if not mine:
            continue
        name = f"energy_{task}" + ("_quick" if quick else "")
        if not resume and clear_sweep_folder(sweep_dir / task, name):
            print(f"  {task}: removed the rows of the previous run in {sweep_dir / task} (--resume keeps them)")
        sweep = load_sweep_file(job_sweep(task, mine, path, name), check_values=False)
        out = rt.run_sweep(sweep, sweep_dir / task, workers=workers, resume=resume, cache_dir=cache_dir,
                           summary=False)
        print(f"  {task}: {out.stats['runs_done']} runs in {out.stats['wall_s']:.0f} s "
              f"({out.stats['groups']} compiled groups) -> {sweep_dir / task}", flush=True)
        rows += rows_from_frame(out.frame, mine)
        if out.status != "completed":
            status = out.status
    return rows, status


def _blend_samples(system, results):
    """w(t, eta) of the scheduled law at the saved samples (None for the other laws)."""
    import casadi as ca

    law = system.law
    if law.blend is None:
        return None
    fn = ca.Function("w", [law.t, law.eta], [law.blend]).map(len(results.t))
    return np.array(fn(results.t[None, :], results.eta.T)).ravel()
