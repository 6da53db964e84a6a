"""``regiontrack study energy``: does region tracking save energy, and against which baseline?

    regiontrack study energy            # full study (about 270 runs; ~15 min on 2 shared cores)
    regiontrack study energy --quick    # reduced study for development (~50 runs)
    regiontrack study energy --report-only [--quick]   # re-render report and figures from the data

Plant: ``configs/cube_ocean.yaml`` and ``configs/pipe_ocean.yaml`` (the tuned paper tasks with an
unknown ocean current, relative-velocity damping and added mass, ODIN's 8 thrusters with
pseudo-inverse allocation, 60 N saturation and 0.1 s lag, box projection of theta_hat).

Controllers, all on that plant:
- ``region``: the paper's law (eq. 17, constant Kv), at region sizes b (the task's and b/3);
- ``scheduled``: the region law with region-scheduled damping Kv_in = q Kv and the blend layer
  inside or outside the boundary (SCHEDULES), blend width one third of the smallest world-frame
  half-width of each region over the run (docs/energy_aware.md);
- ``point``: adaptive (Slotine-Li) point tracking with the region's far-field gradient;
- ``pd``: PD + g with the point tracker's far-field gains;
- ``smc`` / ``stsmc``: boundary-layer and super-twisting sliding mode on the point tracker's
  sliding surface with the nominal equivalent control (gains in SLIDING_MODE).

Currents: speed U in a seeded horizontal direction plus Gauss-Markov fluctuation (std 0.25 U per
horizontal axis, T = 30 s), several seeds per U > 0.  Metrics over the steady window t >= 20 s and
the whole run: the thruster-power proxy integral of sum_j |f_j|^1.5, the integral of sum_i |tau_i|,
time outside the region of size b (by more than 1 cm / 0.01 rad), the maximum excursion past its
boundary.  Savings are paired by seed (same current realisation).  The Pareto front is taken
over (energy, time outside, max excursion), all minimised, per task, U and b.

Outputs (``--out``, default benchmarks/results of the source tree): energy.csv (one row per run and
window), energy_summary.json (the aggregates the report is rendered from), energy.md (rendered from
templates/energy.md.j2), energy_pareto.png, energy_savings.png.  ``--quick`` writes energy_quick.*.

The study is a client of the sweep engine (:mod:`regiontrack.sweep`): :func:`plan_jobs` lists the
runs, :func:`job_sweep` turns a task's runs into one sweep (a ``zip`` over the config blocks the
runs change, and the ``energy`` reducer :func:`sweep_metrics`, which computes the study's columns
on the workers), and ``rt.run_sweep`` runs it, each task into ``--sweep-dir``/<task> (Parquet rows,
``--resume`` after an interruption).  :func:`rows_from_frame` reads the study's two rows per run
(windows) back from the sweep's rows; :func:`run_job` is the same run alone, without the engine.
"""

from __future__ import annotations

import argparse
import copy
import csv
import json
import math
import os
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .variants import (
    GM_FRACTION,
    GM_TIME_CONSTANT,
    TOLERANCE,
    check_base,
    current_section,
    excursions,
    far_field_stiffness,
    integral,
    position_region,
    region_size,
    scaling_diagonal,
    with_region_size,
)

ROOT = Path(__file__).resolve().parents[2]
TASKS = {"cube": "configs/cube_ocean.yaml", "pipe": "configs/pipe_ocean.yaml"}
STEADY_FROM = 20.0   # s: after the approach transient
WIDTH_FRACTION = 1 / 3
#: (Kv_in / Kv, layer side) of the scheduled law.  The paper's law parks the vehicle on the
#: boundary, where an inside layer has w = 1 (no change): one inside variant shows it.
SCHEDULES = ((0.0, "inside"), (0.0, "outside"), (0.1, "outside"), (0.3, "outside"))
QUICK_SCHEDULES = ((0.0, "inside"), (0.0, "outside"))

#: Switching terms of the sliding-mode baselines (translational DOF, rotational DOF).  K (smc) and
#: k1 (stsmc) dominate the current's force error: drag at the relative velocity, about
#: 25 * 0.3 + 94 * 0.3^2 = 16 N at 0.3 m/s; k2 follows Levant's rule k2 ~ 1.1 L, k1 ~ 1.5 sqrt(L) m
#: for a disturbance rate L m (N/s) of about 40 N/s.  Layers: time constants many 1 ms steps long
#: (see the report's step check).  Kv as for the other laws (the config's).
SLIDING_MODE: dict[str, dict[str, Any]] = {
    "smc": {"gain": [40, 40, 40, 2, 2, 2], "layer": [0.05, 0.05, 0.05, 0.05, 0.05, 0.05]},
    "stsmc": {"gain": [60, 60, 60, 2, 2, 2], "integral_gain": [40, 40, 40, 1, 1, 1],
              "layer": [0.01, 0.01, 0.01, 0.01, 0.01, 0.01]},
}
#: the step check: the sliding-mode runs again at h/2, and with 10x and 500x thinner layers at h and
#: h/2 (the thinnest is not resolved by 1 ms steps: it shows what an unresolved switching term does)
STEP_CHECK: dict[str, Any] = {"speed": 0.3, "seed": 0, "thin_factors": (0.1, 0.002)}

CONTROLLERS = ("region", "scheduled", "point", "pd", "smc", "stsmc")
LABELS = {"region": "region (paper)", "point": "point (adaptive)", "pd": "PD + g", "smc": "SMC (boundary layer)",
          "stsmc": "STSMC (super-twisting)"}
POINT_LIKE = ("point", "pd", "smc", "stsmc")   # do not depend on the region size b


@dataclass
class Plan:
    speeds: list[float]
    seeds: int
    size_fractions: list[float]          # b / (task size)
    schedules: list[tuple[float, str]]   # (Kv_in / Kv, layer)
    step_check: bool = True
    tasks: dict[str, str] = field(default_factory=lambda: dict(TASKS))


FULL = Plan(speeds=[0.0, 0.1, 0.2, 0.3], seeds=3, size_fractions=[1 / 3, 1.0], schedules=list(SCHEDULES))
QUICK = Plan(speeds=[0.0, 0.3], seeds=2, size_fractions=[1.0], schedules=list(QUICK_SCHEDULES))


def variant_label(controller: str, q: float | None = None, layer: str = "") -> str:
    if controller == "scheduled":
        return f"scheduled Kv_in = {q:g} Kv, layer {layer}"
    return LABELS[controller]


# ----------------------------------------------------------------------------- configs
def load_base(path) -> dict:
    import regiontrack as rt

    return copy.deepcopy(rt.load_config(path).model_dump())


def schedule_widths(base: dict, size: float) -> list[float]:
    """Blend width per region entry: WIDTH_FRACTION of its smallest world half-width over the run."""
    t = np.linspace(0.0, float(base["simulation"]["duration"]), 201)
    S = scaling_diagonal(base, t)
    index = {c: i for i, c in enumerate(["x", "y", "z", "phi", "theta", "psi"])}
    position = position_region(base)
    widths = []
    for r in base["regions"]:
        if r is position:
            coords = r.get("coordinates") or ["x", "y", "z"]
            half = size
        else:
            coords, half = r["coordinates"], min(r["half_widths"])
        smax = max(float(S[:, index[c]].max()) for c in coords)
        widths.append(WIDTH_FRACTION * half / smax)
    return widths


def run_config(base: dict, controller: str, size: float, speed: float, seed: int, q: float | None = None,
               step: float | None = None, layer_factor: float = 1.0, layer: str = "inside") -> dict:
    """The config of one run (``base`` is the task's resolved config)."""
    cfg = copy.deepcopy(base)
    cfg["plant"]["current"] = current_section(base, speed, seed)
    c = cfg["controller"]
    Kv = np.asarray(c["Kv"], dtype=float)
    if controller in ("region", "scheduled"):
        cfg = with_region_size(cfg, size)
        if controller == "scheduled":
            cfg["controller"]["damping_schedule"] = {"inside": list(q * Kv), "width": schedule_widths(base, size),
                                                     "dead_band": None, "layer": layer}
    elif controller == "point":
        c["type"] = "point"
    elif controller == "pd":
        K = far_field_stiffness(base)
        c.update(type="pd", Kp=list(Kv * c["alpha"] * K), Kd=list(Kv))
    elif controller in ("smc", "stsmc"):
        sm = copy.deepcopy(SLIDING_MODE[controller])
        sm["layer"] = [layer_factor * x for x in sm["layer"]]
        sm.setdefault("integral_gain", None)
        c.update(type=controller, sliding_mode=sm)
    else:
        raise ValueError(controller)
    if step is not None:
        cfg["simulation"]["step"] = step
    cfg["name"] = f"{base['name']}_{controller}"
    return cfg


@dataclass
class Job:
    task: str
    study: str            # sweep | step_check
    controller: str
    q: float              # Kv_in / Kv (scheduled), else nan
    layer: str            # the blend layer's side (scheduled), else ""
    size: float           # the run's own region size (region laws), else the task's
    speed: float
    seed: int
    step: float
    layer_factor: float
    sizes: list[float]
    config: dict
    base: dict
    cache_dir: str


def plan_jobs(plan: Plan, bases: dict[str, dict], cache_dir: str) -> list[Job]:
    jobs = []
    for task, base in bases.items():
        b0 = region_size(base)
        sizes = sorted({round(f * b0, 12) for f in plan.size_fractions})
        h = float(base["simulation"]["step"])

        def add(study, controller, size, speed, seed, q=float("nan"), layer="", step=h, layer_factor=1.0, *,
                task=task, base=base, sizes=sizes, h=h):
            cfg = run_config(base, controller, size, speed, seed, None if math.isnan(q) else q,
                             None if step == h else step, layer_factor, layer or "inside")
            jobs.append(Job(task, study, controller, q, layer, size, speed, seed, step, layer_factor, sizes, cfg,
                            base, cache_dir))

        for speed in plan.speeds:
            for seed in range(plan.seeds if speed > 0 else 1):
                for b in sizes:
                    add("sweep", "region", b, speed, seed)
                    for q, layer in plan.schedules:
                        add("sweep", "scheduled", b, speed, seed, q=q, layer=layer)
                for controller in POINT_LIKE:
                    add("sweep", controller, b0, speed, seed)
        if plan.step_check:
            u, k = STEP_CHECK["speed"], STEP_CHECK["seed"]
            for controller in ("smc", "stsmc"):
                add("step_check", controller, b0, u, k, step=h / 2)
                for thin in STEP_CHECK["thin_factors"]:
                    add("step_check", controller, b0, u, k, layer_factor=thin)
                    add("step_check", controller, b0, u, k, step=h / 2, layer_factor=thin)
    return jobs


# ----------------------------------------------------------------------------- one run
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
    from ..sweep.spec import sweep_of_configs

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


# ----------------------------------------------------------------------------- data files
def write_csv(path: Path, rows: list[dict]) -> None:
    keys = list(rows[0])
    for r in rows:
        keys += [k for k in r if k not in keys]
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=keys, restval="")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: (f"{v:.9g}" if isinstance(v, float) else v) for k, v in row.items()})


def read_csv(path: Path) -> list[dict]:
    text = {"task", "study", "controller", "layer", "window", "status"}
    with open(path, newline="") as fh:
        return [{k: (v if k in text else int(v) if k == "seed" else float(v) if v != "" else float("nan"))
                 for k, v in row.items()} for row in csv.DictReader(fh)]


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or abs(a - b) <= 1e-9 * max(1.0, abs(b))
    return a == b


def select(rows, **criteria) -> list[dict]:
    return [r for r in rows if all(_same(r[k], v) for k, v in criteria.items())]


def mean_std(values) -> dict:
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        return {"mean": float("nan"), "std": float("nan"), "n": 0}
    return {"mean": float(x.mean()), "std": float(x.std(ddof=1)) if x.size > 1 else 0.0, "n": int(x.size)}


# ----------------------------------------------------------------------------- aggregation
def variants(rows, task) -> list[tuple[str, float, str]]:
    """(controller, q, layer) of every variant in the rows, in report order."""
    sched = sorted({(r["q"], r["layer"]) for r in select(rows, task=task, controller="scheduled")},
                   key=lambda x: (x[1] != "inside", x[0]))
    nan = float("nan")
    return ([("region", nan, "")] + [("scheduled", q, layer) for q, layer in sched]
            + [(c, nan, "") for c in POINT_LIKE])


def runs_of(rows, task, controller, q, b, speed, window="steady", layer=""):
    """The sweep rows of one variant at region size b, sorted by seed."""
    crit = dict(task=task, study="sweep", controller=controller, speed=speed, window=window)
    if controller == "scheduled":
        crit.update(q=q, layer=layer)
    if controller in ("region", "scheduled"):
        crit["size"] = b
    return sorted(select(rows, **crit), key=lambda r: r["seed"])


def pareto_mask(points: np.ndarray) -> np.ndarray:
    """True for the rows of ``points`` (all objectives minimised) no other row dominates."""
    n = len(points)
    keep = np.ones(n, dtype=bool)
    for i in range(n):
        for j in range(n):
            if i != j and np.all(points[j] <= points[i]) and np.any(points[j] < points[i]):
                keep[i] = False
                break
    return keep


def summarise(rows, plan_speeds, tasks) -> dict:
    """Everything the report and figures show, from the CSV rows."""
    sweep = [r for r in rows if r["study"] == "sweep"]
    out = {"tasks": {}, "speeds": plan_speeds}
    for task in tasks:
        t_rows = select(sweep, task=task)
        if not t_rows:
            continue
        sizes = sorted({r["size"] for r in select(t_rows, controller="region")})
        b0 = max(sizes)
        entries = []
        for controller, q, layer in variants(t_rows, task):
            for b in sizes:
                for u in plan_speeds:
                    steady = runs_of(t_rows, task, controller, q, b, u, layer=layer)
                    run = runs_of(t_rows, task, controller, q, b, u, "run", layer=layer)
                    if not steady:
                        continue
                    point = {r["seed"]: r["energy_thrust15"]
                             for r in runs_of(t_rows, task, "point", float("nan"), b, u)}
                    ratio = [r["energy_thrust15"] / point[r["seed"]] for r in steady if r["seed"] in point]
                    entries.append({
                        "controller": controller, "q": q, "layer": layer,
                        "label": variant_label(controller, q, layer), "size": b,
                        "speed": u, "seeds": [r["seed"] for r in steady],
                        "energy": mean_std([r["energy_thrust15"] for r in steady]),
                        # paired by seed: the current's direction changes the absolute energy a lot
                        "energy_ratio": mean_std(ratio),
                        "abs_tau": mean_std([r["energy_abs_tau"] for r in steady]),
                        "tau2": mean_std([r["energy_tau2"] for r in steady]),
                        "energy_run": mean_std([r["energy_thrust15"] for r in run]),
                        "outside": mean_std([r[f"outside_b{b:g}"] for r in steady]),
                        "excursion": mean_std([r[f"excursion_b{b:g}"] for r in steady]),
                        "entry": mean_std([r[f"entry_b{b:g}"] for r in run]),
                        "peak_thrust": mean_std([r["peak_thrust"] for r in steady]),
                        "blend": mean_std([r.get("blend_mean", float("nan")) for r in steady]),
                        "saturated_run": mean_std([r["saturated_fraction"] for r in run]),
                        "status": sorted({r["status"] for r in steady + run}),
                    })
        for u in plan_speeds:
            for b in sizes:
                group = [e for e in entries if e["speed"] == u and e["size"] == b]
                pts = np.array([[e["energy_ratio"]["mean"], e["outside"]["mean"], max(e["excursion"]["mean"], 0.0)]
                                for e in group])
                for e, on in zip(group, pareto_mask(pts)):
                    e["pareto"] = bool(on)
        savings = []
        regions = [v for v in variants(t_rows, task) if v[0] in ("region", "scheduled")]
        for controller, q, layer in regions:
            for baseline in POINT_LIKE:
                for b in sizes:
                    for u in plan_speeds:
                        a = {r["seed"]: r for r in runs_of(t_rows, task, controller, q, b, u, layer=layer)}
                        z = {r["seed"]: r for r in runs_of(t_rows, task, baseline, float("nan"), b, u)}
                        seeds = sorted(set(a) & set(z))
                        if not seeds:
                            continue
                        s_e = [100 * (1 - a[k]["energy_thrust15"] / z[k]["energy_thrust15"]) for k in seeds]
                        s_t = [100 * (1 - a[k]["energy_abs_tau"] / z[k]["energy_abs_tau"]) for k in seeds]
                        d_out = [a[k][f"outside_b{b:g}"] - z[k][f"outside_b{b:g}"] for k in seeds]
                        d_exc = [a[k][f"excursion_b{b:g}"] - z[k][f"excursion_b{b:g}"] for k in seeds]
                        savings.append({"controller": controller, "q": q, "layer": layer,
                                        "label": variant_label(controller, q, layer),
                                        "baseline": baseline, "baseline_label": LABELS[baseline], "size": b,
                                        "speed": u, "saving_power": mean_std(s_e), "saving_abs_tau": mean_std(s_t),
                                        "delta_outside": mean_std(d_out), "delta_excursion": mean_std(d_exc)})
        labels = [variant_label(*v) for v in variants(t_rows, task)]
        out["tasks"][task] = {"sizes": sizes, "task_size": b0, "entries": entries, "savings": savings,
                              "labels": labels, "region_labels": [variant_label(*v) for v in regions],
                              "answer": answer(savings, entries, b0, plan_speeds)}
    out["step_check"] = step_check_summary(rows)
    return out


def answer(savings, entries, b0, speeds) -> dict:
    """Per baseline: the paper law's and the best scheduled variant's (largest mean saving over U > 0)
    paired saving at the task size and the strongest current, and their range over U > 0."""
    result = {}
    moving = [u for u in speeds if u > 0] or speeds
    u_max = max(speeds)
    for family, baselines in (("smooth", ["point"]), ("sliding", ["smc", "stsmc"]), ("pd", ["pd"])):
        fam = {}
        for baseline in baselines:
            at = [s for s in savings if s["baseline"] == baseline and s["size"] == b0]
            paper = [s for s in at if s["controller"] == "region"]
            sched = [s for s in at if s["controller"] == "scheduled"]
            best = None
            if sched:
                by_label: dict[str, list[float]] = {}
                for sv in sched:
                    if sv["speed"] in moving:
                        by_label.setdefault(sv["label"], []).append(sv["saving_power"]["mean"])
                best = max(by_label, key=lambda k: np.mean(by_label[k]))

            def pick(rows, label=None):
                rows = [sv for sv in rows if label is None or sv["label"] == label]
                at_max = next((sv for sv in rows if sv["speed"] == u_max), None)
                values = [sv["saving_power"]["mean"] for sv in rows if sv["speed"] in moving]
                return {"at_max": at_max, "min": float(min(values)) if values else float("nan"),
                        "max": float(max(values)) if values else float("nan")}

            fam[baseline] = {"paper": pick(paper), "best": best,
                             "scheduled": pick(sched, best) if best is not None else None}
        result[family] = fam
    return result


def step_check_summary(rows) -> list[dict]:
    checks = [r for r in rows if r["study"] == "step_check" and r["window"] == "steady"]
    out = []
    for task in sorted({r["task"] for r in checks}):
        for controller in ("smc", "stsmc"):
            ref = [r for r in rows if r["study"] == "sweep" and r["window"] == "steady" and r["task"] == task
                   and r["controller"] == controller and _same(r["speed"], STEP_CHECK["speed"])
                   and r["seed"] == STEP_CHECK["seed"]]
            if not ref:
                continue
            ref = ref[0]
            b = ref["size"]
            variants_ = [ref] + sorted([r for r in checks if r["task"] == task and r["controller"] == controller],
                                       key=lambda r: (-r["layer_factor"], -r["step"]))
            for r in variants_:
                out.append({"task": task, "controller": controller, "step_ms": 1000 * r["step"],
                            "layer_factor": r["layer_factor"],
                            "layer": [x * r["layer_factor"] for x in SLIDING_MODE[controller]["layer"]][0],
                            "energy": r["energy_thrust15"], "abs_tau": r["energy_abs_tau"],
                            "outside": r[f"outside_b{b:g}"], "peak_thrust": r["peak_thrust"],
                            "status": r["status"]})
    return out


def sliding_mode_table(bases: dict[str, dict]) -> list[dict]:
    """Gains and linearised layer time constants of the sliding-mode baselines per task."""
    from regiontrack.sliding_mode import layer_time_constants

    out = []
    for task, base in bases.items():
        p = base["vehicle"]["parameters"]
        mass = [p["m_T"]] * 3 + [p["I_T"]] * 3
        for kind, sm in SLIDING_MODE.items():
            tc = layer_time_constants(kind, mass, base["controller"]["Kv"], sm["gain"], sm["layer"],
                                      sm.get("integral_gain"))
            out.append({"task": task, "kind": kind, "label": LABELS[kind], "gain": sm["gain"],
                        "integral_gain": sm.get("integral_gain"), "layer": sm["layer"],
                        "Kv": base["controller"]["Kv"],
                        "time_constants_ms": {k: [float(round(1000 * x, 1)) for x in v] for k, v in tc.items()},
                        "min_steps": float(min(min(v) for v in tc.values()) / base["simulation"]["step"])})
    return out


# ----------------------------------------------------------------------------- figures
COLORS = {"region": "tab:blue", "scheduled": "tab:green", "point": "tab:orange", "pd": "tab:gray",
          "smc": "tab:red", "stsmc": "tab:purple"}
MARKERS = {"region": "o", "scheduled": "s", "point": "^", "pd": "v", "smc": "D", "stsmc": "P"}


def figure_pareto(summary, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = list(summary["tasks"])
    u = max(summary["speeds"])
    fig, axes = plt.subplots(len(tasks), 2, figsize=(11, 4.2 * len(tasks)), squeeze=False)
    for row, task in zip(axes, tasks):
        data = summary["tasks"][task]
        group = [e for e in data["entries"] if e["speed"] == u and e["size"] == data["task_size"]]
        for ax, key, xlabel in ((row[0], "outside", "time outside the region, t ≥ 20 s (s)"),
                                (row[1], "excursion", "max excursion past the boundary, t ≥ 20 s (m)")):
            for k, e in enumerate(group):
                x, y = e[key]["mean"], e["energy_ratio"]["mean"]
                color: Any = COLORS[e["controller"]]
                if e["controller"] == "scheduled":   # one shade per scheduled variant
                    color = matplotlib.colormaps["Greens"](0.45 + 0.5 * k / max(len(group), 1))
                marker = "X" if e.get("layer") == "outside" else MARKERS[e["controller"]]
                ax.errorbar(x, y, xerr=e[key]["std"], yerr=e["energy_ratio"]["std"], fmt=marker, color=color,
                            ms=8, capsize=3, mfc=color if e["pareto"] else "white", label=e["label"])
            ax.set_xlabel(xlabel)
            ax.set_ylabel("energy / adaptive point tracking's (paired by seed)")
            ax.set_title(f"{task}, U = {u:g} m/s, b = {data['task_size']:g} (filled: on the Pareto front)")
            ax.grid(alpha=0.3)
        row[0].legend(fontsize=7, loc="best")
    fig.tight_layout()
    _save(fig, path)


def figure_savings(summary, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = list(summary["tasks"])
    fig, axes = plt.subplots(len(tasks), 3, figsize=(14, 3.8 * len(tasks)), squeeze=False, sharey="row")
    for row, task in zip(axes, tasks):
        data = summary["tasks"][task]
        for ax, baseline in zip(row, ("point", "smc", "stsmc")):
            rows = [s for s in data["savings"] if s["baseline"] == baseline and s["size"] == data["task_size"]]
            labels = list(dict.fromkeys(s["label"] for s in rows))
            for k, label in enumerate(labels):
                mine = sorted([s for s in rows if s["label"] == label], key=lambda s: s["speed"])
                c = mine[0]["controller"]
                color = COLORS[c] if c != "scheduled" else matplotlib.colormaps["Greens"](0.45 + 0.5 * k / len(labels))
                ax.errorbar([s["speed"] for s in mine], [s["saving_power"]["mean"] for s in mine],
                            yerr=[s["saving_power"]["std"] for s in mine], color=color, capsize=3, label=label,
                            marker="X" if mine[0].get("layer") == "outside" else MARKERS[c],
                            zorder=3 if c == "region" else 2, ls="--" if c == "region" else "-")
            ax.axhline(0, color="k", lw=0.8)
            ax.set_xlabel("current speed U (m/s)")
            ax.set_title(f"{task}: saving vs {LABELS[baseline]}")
            ax.grid(alpha=0.3)
        row[0].set_ylabel("thruster-power saving, t ≥ 20 s (%)")
        row[0].legend(fontsize=7)
    fig.tight_layout()
    _save(fig, path)


def _save(fig, path: Path) -> None:
    import matplotlib.pyplot as plt

    from ..atomic import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


# ----------------------------------------------------------------------------- report
def render_report(summary, meta, path: Path) -> None:
    import jinja2

    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(Path(__file__).parent / "templates")),
                             undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True,
                             keep_trailing_newline=True)
    env.filters["pm"] = _pm
    env.filters["g"] = lambda x, digits=3: "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) \
        else f"{x:.{digits}g}"
    text = env.get_template("energy.md.j2").render(s=summary, meta=meta, labels=LABELS)
    from ..atomic import write_text_atomically

    write_text_atomically(path, text)


def _pm(stat: dict, digits: int = 3, signed: bool = False) -> str:
    """'mean ± std' (std over seeds; just the mean for one seed)."""
    m, s = stat["mean"], stat["std"]
    if m is None or math.isnan(m):
        return "n/a"
    head = f"{m:+.{digits}g}" if signed else f"{m:.{digits}g}"
    return f"{head} ± {s:.2g}" if stat["n"] > 1 and s is not None and not math.isnan(s) else head


# ----------------------------------------------------------------------------- main
def build_parser(parser: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    parser = parser or argparse.ArgumentParser(prog="regiontrack study energy", description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="reduced study for development (writes energy_quick.*)")
    parser.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1), help="worker processes")
    parser.add_argument("--out", type=Path, default=None,
                        help="output folder (default: benchmarks/results of the source tree)")
    parser.add_argument("--seeds", type=int, default=None, help="seeds per current speed > 0")
    parser.add_argument("--cache-dir", type=Path, default=None,
                        help="compiled-C cache (default: a temporary directory, removed at the end)")
    parser.add_argument("--report-only", action="store_true",
                        help="re-render the report and figures from the CSV of a previous run")
    parser.add_argument("--sweep-dir", type=Path, default=None,
                        help="where the sweep engine writes each task's rows (default: "
                             "results/sweeps/energy[_quick] under the current directory)")
    parser.add_argument("--resume", action="store_true",
                        help="continue an interrupted study: run only the runs missing from --sweep-dir")
    return parser


class StudyError(Exception):
    """A study that cannot start (missing configs or data); the CLI prints it and exits with 2."""


def _task_paths() -> dict[str, Path]:
    paths = {task: ROOT / rel for task, rel in TASKS.items()}
    missing = [str(p) for p in paths.values() if not p.is_file()]
    if missing:
        raise StudyError(f"the study's task configs are not here: {', '.join(missing)} "
                         "(run it from a source checkout of regiontrack)")
    return paths


def main(argv=None, args=None) -> int:
    args = args or build_parser().parse_args(argv)
    try:
        return _main(args)
    except StudyError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def _main(args) -> int:
    plan = copy.deepcopy(QUICK if args.quick else FULL)
    if args.seeds:
        plan.seeds = args.seeds
    out_dir = args.out or ROOT / "benchmarks/results"
    prefix = "energy_quick" if args.quick else "energy"
    out_dir.mkdir(parents=True, exist_ok=True)
    bases = {}
    for task, path in _task_paths().items():
        bases[task] = load_base(path)
        check_base(bases[task], path)
    csv_path = out_dir / f"{prefix}.csv"
    start = time.perf_counter()
    if args.report_only:
        if not csv_path.is_file():
            raise StudyError(f"--report-only needs {csv_path} from a previous run")
        rows = read_csv(csv_path)
        previous = out_dir / f"{prefix}_summary.json"
        old_meta = json.loads(previous.read_text())["meta"] if previous.is_file() else {}
        runs, wall = old_meta.get("runs"), old_meta.get("wall_s")   # None when unknown (strict JSON)
    else:
        tmp = tempfile.TemporaryDirectory(prefix="rt-energy-") if args.cache_dir is None else None
        cache_dir = tmp.name if tmp else str(args.cache_dir)
        jobs = plan_jobs(plan, bases, cache_dir)
        sweep_dir = args.sweep_dir or Path("results") / "sweeps" / prefix
        print(f"{len(jobs)} runs on the sweep engine ({args.jobs} worker(s)), rows in {sweep_dir}", flush=True)
        try:
            rows, status = run_on_engine(jobs, _task_paths(), sweep_dir, workers=args.jobs, cache_dir=cache_dir,
                                         resume=args.resume, quick=args.quick)
        finally:
            if tmp is not None:
                tmp.cleanup()
        if status != "completed":
            print(f"the study is {status}: its rows are kept in {sweep_dir}; continue with --resume",
                  file=sys.stderr)
            return 130 if status == "interrupted" else 1
        write_csv(csv_path, rows)
        runs, wall = len(jobs), time.perf_counter() - start
    bad = sorted({(r["task"], r["controller"], r["speed"], r["seed"], r["status"]) for r in rows
                  if r["status"] != "completed"})
    for b in bad:
        print(f"warning: {b[0]} {b[1]} U={b[2]} seed={b[3]}: {b[4]}")
    summary = summarise(rows, plan.speeds, list(bases))
    meta = {"runs": runs, "wall_s": wall, "quick": bool(args.quick), "prefix": prefix, "plan": asdict(plan),
            "steady_from": STEADY_FROM, "tolerance": TOLERANCE, "gm_fraction": GM_FRACTION,
            "gm_time_constant": GM_TIME_CONSTANT, "width_fraction": WIDTH_FRACTION,
            "sliding_mode": sliding_mode_table(bases), "failed": [list(b) for b in bad],
            "command": "regiontrack study energy" + (" --quick" if args.quick else "")}
    write_summary_json(out_dir / f"{prefix}_summary.json", {"meta": meta, "summary": summary})
    figure_pareto(summary, out_dir / f"{prefix}_pareto.png")
    figure_savings(summary, out_dir / f"{prefix}_savings.png")
    render_report(summary, meta, out_dir / f"{prefix}.md")
    print(f"wrote {out_dir / (prefix + '.md')}" + (f" ({wall:.0f} s)" if wall is not None else ""))
    return 1 if bad else 0


def write_summary_json(path: Path, data: dict) -> None:
    """Strict JSON (``experiment.strict_json``: NaN and infinities as null, listed under ``non_finite``)."""
    from ..experiment import strict_json, write_text_atomically

    plain = json.loads(json.dumps(data, default=_json_default))   # NumPy scalars and arrays -> Python
    write_text_atomically(path, strict_json(plain) + "\n")


def _json_default(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(type(x))
