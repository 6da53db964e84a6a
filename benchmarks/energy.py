"""Does region tracking save energy?  Region vs point tracking vs PD + g on a realistic plant.

    python benchmarks/energy.py            # full sweep (~5 min on 2 cores)
    python benchmarks/energy.py --quick    # reduced sweep (about a minute on 2 cores)
    python benchmarks/energy.py CONFIG...  # other task configs (see --help)
    python benchmarks/energy.py --report-only [--quick]   # rewrite report and figures from the CSVs
    python benchmarks/energy.py --resume                  # continue an interrupted study

The runs go through the sweep engine (a sweep per task and size list, rows under
``--sweep-dir``, default results/sweeps/energy_paper_law[_quick]); the per-run numbers are
:mod:`regiontrack.study.paper_law` (the engine's ``energy_paper_law`` reducer, computed on the
workers).

The paper argues that a region tracker saves energy because it lets the vehicle drift
inside the region instead of fighting every small current.  This study measures it on
the plant of ``configs/cube_ocean.yaml`` / ``configs/pipe_ocean.yaml``: the tuned paper
tasks with an unknown ocean current (constant + seeded Gauss-Markov, relative-velocity
damping and added mass), ODIN's 8 thrusters (pseudo-inverse allocation, 60 N saturation,
0.1 s lag) and box projection of the adapted parameters.

Sweep (per task):
- current speed U in {0, 0.05, 0.1, 0.2, 0.3} m/s; per seed k a horizontal direction drawn
  from the seed and a Gauss-Markov part with std 0.25 U per horizontal axis, T = 30 s
  (U = 0: no current, one run: it is deterministic);
- controllers: region tracking with position-region size b in {0.02 .. 0.5} m (box
  half-width for the cube; sphere radius in scaled coordinates, i.e. at t = 0, for the pipe)
  plus the task's own size; adaptive point tracking (``controller.type: point``); PD + g
  (``controller.type: pd``).  Every region of the family has the same far-field gradient
  as the task's region (kp L fixed) and becomes linear at the same distance past its
  boundary; the point tracker keeps that far-field gradient (Slotine-Li with K = 2 kp L);
  PD + g gets the point tracker's effective far-field gains (Kp = Kv alpha K, Kd = Kv).
  The attitude box (0.05 rad) is the same everywhere.
- metrics over the whole run and over a "steady" window t >= 20 s (after the approach
  transient, which is the same for all controllers and dominates whole-run energy):
  integral of tau^T tau of the applied force, integral of sum_j |f_j|^1.5 (thruster-power
  proxy), time outside the task region (by more than 1 cm / 0.01 rad), peak thrust,
  fraction of time any thruster is saturated.
- anti-windup ablation: region tracking in a 0.3 m/s current with a 40x adaptation gain and
  25 N thrusters (heavy saturation), without remedy / projection / sigma / e-modification.

Outputs (``--out``, default benchmarks/results): energy_paper_law.csv (one row per run and
window), energy_paper_law.md (tables and conclusion), energy_paper_law_vs_size.png,
energy_paper_law_vs_current.png, energy_paper_law_antiwindup.csv.  ``--quick`` writes
energy_paper_law_quick.* instead.  (energy.md is the issue-14 study, ``regiontrack study energy``,
which adds the scheduled-damping law and the sliding-mode baselines.)
"""

from __future__ import annotations

import argparse
import copy
import csv
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from regiontrack.study.variants import (  # noqa: E402  (the task-config transforms, shared with `regiontrack study energy`)
    GM_FRACTION, GM_TIME_CONSTANT, TOLERANCE, check_base, current_section, excursions, far_field_stiffness,
    integral, position_region, region_size, transition, with_region_size)
from regiontrack.study import paper_law  # noqa: E402  (the per-run numbers, also the sweep engine's reducer)

TASKS = {"cube": ROOT / "configs/cube_ocean.yaml", "pipe": ROOT / "configs/pipe_ocean.yaml"}
KINDS: dict[str, str] = {}   # task -> what its region size b means (filled in from the configs)
SPEEDS = [0.0, 0.05, 0.1, 0.2, 0.3]
SIZES = [0.02, 0.05, 0.1, 0.2, 0.3, 0.5]
SEEDS = 3
STEADY_FROM = paper_law.STEADY_FROM   # s

QUICK_SPEEDS = [0.0, 0.1, 0.3]
QUICK_SIZES = [0.02, 0.1]
QUICK_SEEDS = 1

#: boundary transitions delta (m past the boundary where the potential turns linear) of the
#: sensitivity study, at the task region's size; the tasks' own: cube 2.0 cm, pipe 0.42 mm
DELTAS = [0.0004, 0.002, 0.005, 0.02, 0.05]
DELTA_SPEEDS = [0.1, 0.3]
QUICK_DELTAS = [0.0004, 0.005, 0.02]
QUICK_DELTA_SPEEDS = [0.3]

ABLATION = {"speed": 0.3, "gain": 400.0, "limit": 25.0, "duration": 120.0,
            "remedies": {"none": {}, "projection": None,
                         "sigma": {"leakage": {"type": "sigma", "gain": 0.01}},
                         "e": {"leakage": {"type": "e", "gain": 0.1}}}}


# ----------------------------------------------------------------------------- configs
def load_base(path) -> dict:
    import regiontrack as rt

    return copy.deepcopy(rt.load_config(path).model_dump())


def run_config(base: dict, controller: str, size: float | None, speed: float, seed: int,
               delta: float | None = None) -> dict:
    cfg = copy.deepcopy(base)
    cfg["plant"]["current"] = current_section(base, speed, seed)
    if controller == "region":
        cfg = with_region_size(cfg, size, delta)
    elif controller == "point":
        cfg["controller"]["type"] = "point"
    elif controller == "pd":
        K = far_field_stiffness(base)
        Kv = np.asarray(base["controller"]["Kv"], dtype=float)
        cfg["controller"].update(type="pd", Kp=list(Kv * base["controller"]["alpha"] * K), Kd=list(Kv))
    else:
        raise ValueError(controller)
    cfg["name"] = f"{base['name']}_{controller}"
    return cfg


# ----------------------------------------------------------------------------- running
LABELS = ("task", "study", "controller", "size", "delta", "speed", "seed", "remedy")


def run_job(job: dict) -> list[dict]:
    """One run alone (rt.build + Simulator, no sweep engine): its rows (windows run and steady)."""
    import regiontrack as rt
    from regiontrack.simulation import Simulator

    start = time.perf_counter()
    system = rt.build(job["config"])
    results = Simulator(system, cache_dir=job["cache_dir"], progress=False).run()
    wall = time.perf_counter() - start
    own = job["size"] if job["controller"] == "region" else region_size(job["base"])
    per_window = paper_law.window_metrics(system, system.config, results, job["base"], job["sizes"], own)
    return [{**{k: job[k] for k in LABELS}, "window": window, "status": results.status, "wall_s": wall,
             **per_window[window]} for window, _ in paper_law.WINDOWS]


def run_on_engine(jobs: list[dict], task_paths: dict, sweep_dir: Path, workers: int, cache_dir: str,
                  resume: bool, prefix: str) -> tuple[list[dict], str]:
    """Every job on the sweep engine: a sweep per task and size list (run i = job i), the
    ``energy_paper_law`` reducer on the workers; the rows of :func:`run_job`, in job order."""
    import regiontrack as rt
    from regiontrack.sweep.spec import load_sweep_file, sweep_of_configs
    from regiontrack.sweep.store import clear_sweep_folder

    sets: dict[tuple, list[int]] = {}
    for i, job in enumerate(jobs):
        sets.setdefault((job["task"], tuple(job["sizes"])), []).append(i)
    rows: dict[int, list[dict]] = {}
    status = "completed"
    for k, ((task, sizes), ids) in enumerate(sets.items()):
        mine = [jobs[i] for i in ids]
        reduce = {"name": "energy_paper_law", "options": {"base": mine[0]["base"], "sizes": list(sizes)}}
        name = f"{prefix}_{task}_{k}"
        if not resume and clear_sweep_folder(sweep_dir / f"{task}_{k}", name):
            print(f"  removed the rows of the previous run in {sweep_dir / f'{task}_{k}'} (--resume keeps them)")
        data = sweep_of_configs(name, task_paths[task], [j["config"] for j in mine], reduce=reduce)
        out = rt.run_sweep(load_sweep_file(data, check_values=False), sweep_dir / f"{task}_{k}", workers=workers,
                           resume=resume, cache_dir=cache_dir, summary=False)
        print(f"  {task} ({len(sizes)} sizes): {out.stats['runs_done']} runs in {out.stats['wall_s']:.0f} s "
              f"({out.stats['groups']} compiled groups)", flush=True)
        for r in out.frame.to_dict("records"):
            job = mine[int(r["run_id"])]
            rows[ids[int(r["run_id"])]] = [
                {**{key: job[key] for key in LABELS}, "window": window, "status": r["status"], "wall_s": r["wall_s"],
                 **{c[len(window) + 1:]: v for c, v in r.items() if c.startswith(window + ".")}}
                for window, _ in paper_law.WINDOWS]
        if out.status != "completed":
            status = out.status
    return [row for i in sorted(rows) for row in rows[i]], status


def _job(task, base, study, controller, size, speed, seed, cache_dir, sizes, delta=None, remedy="projection",
         config=None):
    return {"task": task, "study": study, "controller": controller,
            "size": size if size is not None else float("nan"),
            "delta": (delta if delta is not None else transition(base)) if controller == "region" else float("nan"),
            "speed": speed, "seed": seed, "remedy": remedy, "cache_dir": cache_dir, "base": base, "sizes": sizes,
            "config": config if config is not None else run_config(base, controller, size, speed, seed, delta)}


def jobs_for(task: str, base: dict, speeds, sizes, seeds: int, cache_dir: str) -> list[dict]:
    jobs = []
    all_sizes = sorted(set(sizes) | {region_size(base)})
    for speed in speeds:
        for seed in range(seeds if speed > 0 else 1):
            variants = [("region", b) for b in all_sizes] + [("point", None), ("pd", None)]
            for controller, size in variants:
                jobs.append(_job(task, base, "sweep", controller, size, speed, seed, cache_dir, all_sizes))
    return jobs


def transition_jobs(task: str, base: dict, speeds, deltas, seeds: int, cache_dir: str, sizes) -> list[dict]:
    """The task region with other boundary transitions delta (softer or stiffer walls)."""
    jobs = []
    nominal = region_size(base)
    for speed in speeds:
        for seed in range(seeds):
            for delta in deltas:
                if abs(delta - transition(base)) < 0.1 * transition(base):
                    continue        # about the task's own delta: the sweep has that run
                jobs.append(_job(task, base, "transition", "region", nominal, speed, seed, cache_dir, sizes,
                                 delta=delta))
    return jobs


def ablation_jobs(task: str, base: dict, cache_dir: str, duration: float) -> list[dict]:
    jobs = []
    for remedy, change in ABLATION["remedies"].items():
        cfg = run_config(base, "region", region_size(base), ABLATION["speed"], 0)
        cfg["plant"]["thrusters"]["limit"] = ABLATION["limit"]
        cfg["adaptation"]["gain"] = ABLATION["gain"]
        cfg["simulation"]["duration"] = duration
        if change is not None:           # projection: keep the shipped box
            cfg["adaptation"]["projection"] = None
            cfg["adaptation"].update(copy.deepcopy(change))
        cfg["name"] = f"{base['name']}_ablation_{remedy}"
        jobs.append(_job(task, base, "ablation", "region", region_size(base), ABLATION["speed"], 0, cache_dir,
                         [region_size(base)], remedy=remedy, config=cfg))
    return jobs


# ----------------------------------------------------------------------------- reporting
FIELDS = ["task", "study", "controller", "size", "delta", "speed", "seed", "remedy", "window", "status",
          "energy_tau2", "energy_thrust15", "time_outside_s", "fraction_outside", "max_excursion", "peak_thrust",
          "peak_tau", "saturated_fraction", "min_clearance_m", "theta_ratio_min", "theta_ratio_max",
          "duration_s", "wall_s"]


def write_csv(path: Path, rows: list[dict]) -> None:
    extra = sorted({k for r in rows for k in r if k.startswith("outside_b")}, key=lambda k: float(k[9:]))
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=FIELDS + extra, extrasaction="ignore", restval="")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})


def select(rows, **criteria):
    out = []
    for r in rows:
        ok = True
        for k, v in criteria.items():
            rv = r[k]
            if isinstance(v, float) and isinstance(rv, float):
                ok &= (math.isnan(v) and math.isnan(rv)) or abs(rv - v) < 1e-12
            else:
                ok &= rv == v
        if ok:
            out.append(r)
    return out


def stat(rows, key):
    values = np.array([r[key] for r in rows], dtype=float)
    if values.size == 0:
        return float("nan"), float("nan")
    return float(values.mean()), float(values.std())


def label(controller, size):
    return {"region": f"region b={size:g}", "point": "point (Slotine-Li)", "pd": "PD + g"}[controller]


def variants_of(rows, task):
    sizes = sorted({r["size"] for r in select(rows, task=task, controller="region", study="sweep")})
    return [("region", s) for s in sizes] + [("point", float("nan")), ("pd", float("nan"))]


def energy_table(rows, task, speeds, window, key) -> list[str]:
    head = "| controller | " + " | ".join(f"U = {u:g} m/s" for u in speeds) + " |"
    lines = [head, "|" + "---|" * (len(speeds) + 1)]
    for controller, size in variants_of(rows, task):
        cells = []
        for u in speeds:
            point = stat(select(rows, task=task, study="sweep", controller="point", speed=u, window=window), key)[0]
            mean, std = stat(select(rows, task=task, study="sweep", controller=controller, size=size, speed=u,
                                    window=window), key)
            ratio = mean / point if point > 0 else float("nan")
            cells.append(f"{mean:.4g} ± {std:.2g} ({ratio:.3f})" if std > 0 else f"{mean:.4g} ({ratio:.3f})")
        lines.append(f"| {label(controller, size)} | " + " | ".join(cells) + " |")
    return lines


def detail_table(rows, task, speed, nominal) -> list[str]:
    lines = ["| controller | ∫τᵀτ run | ∫τᵀτ t≥20 | ∫Σ\\|f\\|^1.5 run | ∫Σ\\|f\\|^1.5 t≥20 | outside run (s) | "
             "outside t≥20 (s) | max excursion t≥20 (m) | peak thrust (N) | peak thrust t≥20 (N) | saturated run | "
             "saturated t≥20 |",
             "|" + "---|" * 12]
    sizes = sorted({r["size"] for r in select(rows, task=task, controller="region", study="sweep")})
    for controller, size in [("region", sizes[0]), ("region", nominal), ("point", float("nan")), ("pd", float("nan"))]:
        run = select(rows, task=task, study="sweep", controller=controller, size=size, speed=speed, window="run")
        steady = select(rows, task=task, study="sweep", controller=controller, size=size, speed=speed,
                        window="steady")
        cells = [stat(run, "energy_tau2")[0], stat(steady, "energy_tau2")[0], stat(run, "energy_thrust15")[0],
                 stat(steady, "energy_thrust15")[0], stat(run, "time_outside_s")[0],
                 stat(steady, "time_outside_s")[0], max(r["max_excursion"] for r in steady),
                 stat(run, "peak_thrust")[0], stat(steady, "peak_thrust")[0],
                 stat(run, "saturated_fraction")[0], stat(steady, "saturated_fraction")[0]]
        fmt = ["{:.4g}"] * 4 + ["{:.3g}"] * 2 + ["{:+.3f}"] + ["{:.3g}"] * 2 + ["{:.1%}"] * 2
        lines.append(f"| {label(controller, size)} | " + " | ".join(f.format(c) for f, c in zip(fmt, cells)) + " |")
    return lines


def outside_table(rows, task, speeds) -> list[str]:
    """Time outside the region of size b (t >= 20 s): the region tracker of that size, and the
    point tracker and PD + g measured against the same region."""
    sizes = sorted({r["size"] for r in select(rows, task=task, controller="region", study="sweep")})
    lines = ["| U (m/s) | controller | " + " | ".join(f"b = {b:g}" for b in sizes) + " |",
             "|" + "---|" * (len(sizes) + 2)]
    for u in speeds:
        cells = []
        for b in sizes:
            cells.append(stat(select(rows, task=task, study="sweep", controller="region", size=b, speed=u,
                                     window="steady"), f"outside_b{b:g}")[0])
        lines.append(f"| {u:g} | region (own b) | " + " | ".join(f"{c:.3g}" for c in cells) + " |")
        for controller in ("point", "pd"):
            sel = select(rows, task=task, study="sweep", controller=controller, speed=u, window="steady")
            cells = [stat(sel, f"outside_b{b:g}")[0] for b in sizes]
            lines.append(f"| {u:g} | {label(controller, 0)} | " + " | ".join(f"{c:.3g}" for c in cells) + " |")
    return lines


def transition_table(rows, task, nominal) -> list[str]:
    """The task region with each boundary transition delta (the sweep's run is the task's own delta)."""
    extra = select(rows, task=task, study="transition", window="steady")
    if not extra:
        return []
    speeds = sorted({r["speed"] for r in extra})
    pool = [r for r in rows if r["task"] == task and r["controller"] == "region" and r["window"] == "steady"
            and r["study"] in ("sweep", "transition") and abs(r["size"] - nominal) < 1e-12]
    deltas = sorted({r["delta"] for r in extra} | {r["delta"] for r in select(pool, study="sweep")})
    lines = ["| δ (mm) | " + " | ".join(f"U = {u:g}: ∫Σ\\|f\\|^1.5 (ratio to point) | outside (s) | peak thrust (N)"
                                        for u in speeds) + " |", "|" + "---|" * (3 * len(speeds) + 1)]
    for delta in deltas:
        cells = []
        for u in speeds:
            sel = [r for r in pool if abs(r["delta"] - delta) < 1e-12 and abs(r["speed"] - u) < 1e-12]
            point = stat(select(rows, task=task, study="sweep", controller="point", speed=u, window="steady"),
                         "energy_thrust15")[0]
            e = stat(sel, "energy_thrust15")[0]
            cells += [f"{e:.4g} ({e / point:.3f})", f"{stat(sel, f'outside_b{nominal:g}')[0]:.3g}",
                      f"{stat(sel, 'peak_thrust')[0]:.3g}"]
        lines.append(f"| {1000 * delta:.3g} | " + " | ".join(cells) + " |")
    return lines


def ablation_table(rows) -> list[str]:
    lines = ["| task | remedy | ∫Σ\\|f\\|^1.5 t≥20 | ∫τᵀτ t≥20 | outside t≥20 (s) | saturated t≥20 | "
             "θ̂/θ min | θ̂/θ max |", "|" + "---|" * 8]
    for r in select(rows, study="ablation", window="steady"):
        lines.append(f"| {r['task']} | {r['remedy']} | {r['energy_thrust15']:.4g} | {r['energy_tau2']:.4g} | "
                     f"{r['time_outside_s']:.3g} | {r['saturated_fraction']:.1%} | {r['theta_ratio_min']:.2f} | "
                     f"{r['theta_ratio_max']:.2f} |")
    return lines


def savings(rows, task, speeds, size, window="steady", key="energy_thrust15"):
    """Per speed: mean of (region(size) / point) over seeds, paired by seed."""
    out = {}
    for u in speeds:
        ratios = []
        for r in select(rows, task=task, study="sweep", controller="region", size=size, speed=u, window=window):
            p = select(rows, task=task, study="sweep", controller="point", speed=u, seed=r["seed"], window=window)
            if p and p[0][key] > 0:
                ratios.append(r[key] / p[0][key])
        out[u] = (float(np.mean(ratios)), float(np.min(ratios)), float(np.max(ratios))) if ratios else None
    return out


def conclusion(rows, tasks, speeds, nominal) -> list[str]:
    """Sentences built from the numbers (no claim is written in advance)."""
    lines = []
    for task in tasks:
        sizes = sorted({r["size"] for r in select(rows, task=task, controller="region", study="sweep")})
        s_nom = savings(rows, task, speeds, nominal[task])
        s_big = savings(rows, task, speeds, sizes[-1])
        s_small = savings(rows, task, speeds, sizes[0])
        s_run = savings(rows, task, speeds, nominal[task], window="run")
        pd = {u: stat(select(rows, task=task, study="sweep", controller="pd", speed=u, window="steady"),
                      "energy_thrust15")[0] / stat(select(rows, task=task, study="sweep", controller="point",
                                                          speed=u, window="steady"), "energy_thrust15")[0]
              for u in speeds}
        def fmt(s):
            return ", ".join(f"{u:g} m/s: {100 * (1 - v[0]):+.1f} %" for u, v in s.items() if v)
        lines.append(f"- **{task}**, thruster-power proxy after the approach (t ≥ 20 s), saving of region tracking "
                     f"over point tracking (positive = region uses less):")
        lines.append(f"  - task region (b = {nominal[task]:g} m): {fmt(s_nom)};")
        if sizes[-1] != nominal[task]:
            lines.append(f"  - largest region (b = {sizes[-1]:g} m): {fmt(s_big)};")
        lines.append(f"  - smallest region (b = {sizes[0]:g} m): {fmt(s_small)};")
        lines.append(f"  - whole run, task region: {fmt(s_run)};")
        lines.append("  - PD + g relative to point tracking (t ≥ 20 s): "
                     + ", ".join(f"{u:g} m/s: {v:.2f}x" for u, v in pd.items()) + ".")
    return lines


def figure_size(rows, tasks, speeds, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker  # noqa: F401

    fig, axes = plt.subplots(len(tasks), 3, figsize=(16, 4.2 * len(tasks)), squeeze=False)
    colors = plt.cm.viridis(np.linspace(0, 0.9, len(speeds)))
    for i, task in enumerate(tasks):
        sizes = sorted({r["size"] for r in select(rows, task=task, controller="region", study="sweep")})
        for j, (key, name) in enumerate([("energy_thrust15", "∫ Σ|f|^1.5 dt  (N^1.5 s)"),
                                         ("energy_tau2", "∫ τᵀτ dt  (N² s)")]):
            ax = axes[i, j]
            for u, c in zip(speeds, colors):
                y = [stat(select(rows, task=task, study="sweep", controller="region", size=b, speed=u,
                                 window="steady"), key) for b in sizes]
                ax.errorbar(sizes, [m for m, _ in y], yerr=[s for _, s in y], color=c, marker="o", capsize=2,
                            label=f"region, U = {u:g} m/s")
                p = stat(select(rows, task=task, study="sweep", controller="point", speed=u, window="steady"), key)[0]
                ax.axhline(p, color=c, ls=":", lw=1.2)
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xticks(sizes)
            ax.set_xticklabels([f"{b:g}" for b in sizes])
            ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
            ax.set_xlabel("region size b (m)" + (f" ({KINDS.get(task, '')})" if task in KINDS else ""))
            ax.set_ylabel(name)
            ax.set_title(f"{task}: t ≥ {STEADY_FROM:g} s (dotted: point tracking)")
            ax.grid(True, which="both", alpha=0.3)
            if j == 0:
                ax.legend(fontsize=8)
        ax = axes[i, 2]
        for u, c in zip(speeds, colors):
            ratios = [savings(rows, task, [u], b)[u] for b in sizes]
            mean = [r[0] if r else np.nan for r in ratios]
            low = [r[0] - r[1] if r else np.nan for r in ratios]
            high = [r[2] - r[0] if r else np.nan for r in ratios]
            ax.errorbar(sizes, mean, yerr=[low, high], color=c, marker="o", capsize=2, label=f"U = {u:g} m/s")
        ax.axhline(1.0, color="k", lw=0.8)
        ax.set_xscale("log")
        ax.set_xticks(sizes)
        ax.set_xticklabels([f"{b:g}" for b in sizes])
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xlabel("region size b (m)")
        ax.set_ylabel("region / point, ∫ Σ|f|^1.5 dt (paired by seed)")
        ax.set_title(f"{task}: t ≥ {STEADY_FROM:g} s, ratio to point tracking (bars: min-max over seeds)",
                     fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def figure_current(rows, tasks, speeds, nominal, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(tasks), 3, figsize=(15, 4.2 * len(tasks)), squeeze=False)
    for i, task in enumerate(tasks):
        sizes = sorted({r["size"] for r in select(rows, task=task, controller="region", study="sweep")})
        region_sizes = sorted({sizes[-1], nominal[task], sizes[0]}, reverse=True)
        variants = [("region", b) for b in region_sizes] + [("point", float("nan")), ("pd", float("nan"))]
        styles = ["-o", "-s", "-^", "--d", "-.x"][-len(variants):] if len(variants) < 5 else ["-o", "-s", "-^", "--d", "-.x"]
        for j, (key, window, name) in enumerate([("energy_thrust15", "steady", f"∫ Σ|f|^1.5 dt, t ≥ {STEADY_FROM:g} s"),
                                                 ("energy_thrust15", "run", "∫ Σ|f|^1.5 dt, whole run"),
                                                 ("time_outside_s", "steady", f"time outside (s), t ≥ {STEADY_FROM:g} s"
                                                  " (point, PD: task region)")]):
            ax = axes[i, j]
            for (controller, size), style in zip(variants, styles):
                y = [stat(select(rows, task=task, study="sweep", controller=controller, size=size, speed=u,
                                 window=window), key) for u in speeds]
                ax.errorbar(speeds, [m for m, _ in y], yerr=[s for _, s in y], fmt=style, capsize=2,
                            label=label(controller, size))
            ax.set_xlabel("current speed U (m/s)")
            ax.set_title(f"{task}: {name}", fontsize=10)
            ax.grid(True, alpha=0.3)
            if j == 0:
                ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_report(path: Path, rows, tasks, speeds, nominal, seeds, prefix, elapsed, quick, transition_of) -> None:
    add = []
    add.append("# Energy study: region tracking vs point tracking vs PD + g" + (" (quick)" if quick else ""))
    add.append("")
    add.append(f"Generated by `python benchmarks/energy.py{' --quick' if quick else ''}` "
               f"({len(select(rows, window='run'))} runs, {elapsed:.0f} s wall). Plant: "
               "`configs/cube_ocean.yaml`, `configs/pipe_ocean.yaml` — the tuned paper tasks with an unknown "
               "ocean current (relative-velocity damping and added mass), ODIN's 8 thrusters (pseudo-inverse "
               "allocation, ±60 N, 0.1 s lag) and box projection of θ̂. Current: speed U in a seeded random "
               f"horizontal direction plus a Gauss-Markov part (std {GM_FRACTION:g} U per horizontal axis, "
               f"T = {GM_TIME_CONSTANT:g} s); {seeds} seed(s) per U > 0 (mean ± std over seeds). "
               "Region size b: the position box half-width (cube) or the sphere radius in scaled coordinates, "
               "i.e. at t = 0 (pipe; it shrinks as 1/(1 + 0.1 t)); every size has the task region's far-field "
               "gradient. Point tracking: the same law on the region shrunk to its centre (Slotine-Li, "
               "K = 2 kp L). PD + g: Kp = Kv α K, Kd = Kv, exact g. Outside: more than "
               f"{TOLERANCE:g} m (position, exact distance) or {TOLERANCE:g} rad (attitude box) past the boundary "
               "of the run's own region (for point tracking and PD + g: the task region); max excursion: the "
               "largest position distance outside it (negative: always inside).")
    add.append("")
    add.append("## Conclusion")
    add.append("")
    if quick:
        add.append("A reduced sweep: the written conclusion is in `energy_paper_law.md` (the full sweep); the numbers below "
                   "are this run's.")
    else:
        add.extend(CONCLUSION_TEXT)
    add.append("")
    add.append("Measured (paired by seed, mean over seeds):")
    add.append("")
    add.extend(conclusion(rows, tasks, speeds, nominal))
    add.append("")
    for task in tasks:
        add.append(f"## {task}: thruster-power proxy ∫Σ|f|^1.5 dt after the approach (t ≥ {STEADY_FROM:g} s)")
        add.append("")
        add.append("N^1.5 s, mean ± std over seeds, (ratio to point tracking).")
        add.append("")
        add.extend(energy_table(rows, task, speeds, "steady", "energy_thrust15"))
        add.append("")
        add.append(f"## {task}: control energy ∫τᵀτ dt after the approach (t ≥ {STEADY_FROM:g} s)")
        add.append("")
        add.append("N² s of the applied (saturated) force, (ratio to point tracking).")
        add.append("")
        add.extend(energy_table(rows, task, speeds, "steady", "energy_tau2"))
        add.append("")
        add.append(f"## {task}: thruster-power proxy over the whole run (0-65 s, including the approach)")
        add.append("")
        add.extend(energy_table(rows, task, speeds, "run", "energy_thrust15"))
        add.append("")
        add.append(f"## {task}: time outside a region of size b after the approach (s of {65 - STEADY_FROM:g} s)")
        add.append("")
        add.append(f"More than {TOLERANCE:g} m (position region of size b) or {TOLERANCE:g} rad (attitude box) "
                   "outside. The region tracker is measured against its own region; the point tracker and PD + g, "
                   "which do not depend on b, against each region of the family.")
        add.append("")
        add.extend(outside_table(rows, task, speeds))
        add.append("")
        table = transition_table(rows, task, nominal[task])
        if table:
            add.append(f"## {task}: boundary stiffness (task region, t ≥ {STEADY_FROM:g} s)")
            add.append("")
            add.append("δ: distance past the boundary where the potential turns from quadratic to linear in f "
                       f"(same far-field gradient). The task's own δ is {1000 * transition_of[task]:.3g} mm.")
            add.append("")
            add.extend(table)
            add.append("")
        for u in speeds:
            add.append(f"### {task}, U = {u:g} m/s: all metrics")
            add.append("")
            add.extend(detail_table(rows, task, u, nominal[task]))
            add.append("")
    add.append("## Anti-windup ablation")
    add.append("")
    add.append(f"Region tracking (task region) in a {ABLATION['speed']:g} m/s current with the adaptation gain "
               f"raised to Ld = {ABLATION['gain']:g} I (paper: 10) and {ABLATION['limit']:g} N thrusters, "
               f"{ABLATION['duration']:g} s: sustained saturation. θ̂/θ: extremes over the run of the estimate "
               "relative to the true value (1 = exact; the projection box allows e.g. m_T in [80, 400] kg).")
    add.append("")
    add.extend(ablation_table(rows))
    add.append("")
    if not quick:
        add.extend(ABLATION_TEXT)
        add.append("")
    add.append(f"Figures: `{prefix}_vs_size.png`, `{prefix}_vs_current.png`. Data: `{prefix}.csv` "
               f"(one row per run and window), `{prefix}_antiwindup.csv`.")
    add.append("")
    path.write_text("\n".join(add))


#: The written part of the conclusion. It quotes the full sweep (``python benchmarks/energy.py``,
#: 3 seeds) whose data are in benchmarks/results/energy_paper_law.csv; the "Measured" list and the tables
#: below it are recomputed on every run.  Re-read it if the sweep or the configs change.
CONCLUSION_TEXT = [
    "**On this plant, with the shipped gains, region tracking does not save energy.**",
    "",
    "- **After the approach (t ≥ 20 s) it costs about what point tracking costs.**",
    "  - The comparison is with adaptive point tracking that has the same far-field gains.",
    "  - Cube task region: the saving over point tracking is between −0.7 % and +2.1 % at every current",
    "    speed from 0 to 0.3 m/s.",
    "  - The largest cube region (b = 0.5 m) saves at most 5 % (U = 0.2 m/s).",
    "  - Regions of 0.1 m or less behave like point tracking (±0.7 %).",
    "- **Where it differs by more than a few per cent, it costs more:**",
    "  - *Approach.* Over the whole run, region tracking uses 3–6 % more than point tracking in the cube",
    "    (up to 10 % for b = 0.5 m) and 9–28 % more in the pipe.",
    "    - Across the thin quadratic layer of the potential at the boundary, the reference velocity v_r",
    "      drops from its far-field value to the reference's velocity, so the vehicle brakes hard as it",
    "      enters.",
    "    - The point tracker's v_r decays smoothly.",
    "    - Cube in still water, entry at t ≈ 4.5 s: during 4–6 s the region tracker uses 434 N^1.5 s with",
    "      a 50 N peak thrust; the point tracker uses 120 N^1.5 s with a 12 N peak.",
    "  - *Stiff boundary.* In the pipe task (shipped `potential_limit`, layer width δ = 0.42 mm), region",
    "    tracking uses 4 % (still water) to 85 % (U = 0.2 m/s) more after the approach.",
    "    - Its peak thrusts after the approach are 13–29 N, against 3–9 N for point tracking.",
    "    - The current pushes the vehicle onto the boundary of the shrinking sphere. That boundary is a",
    "      wall of stiffness about α Kv K b / δ ≈ 5·10^5 N/m with a damping ratio of about 0.02, and the",
    "      vehicle bounces off it. (K = 2 kp L is the far-field gradient; the cube's wall gives about",
    "      4·10^3 N/m and a damping ratio of 0.3.)",
    "    - Softening the wall, with the same far-field gradient, removes most of the excess: +2 … +8 % at",
    "      0.1 m/s and +3.5 … +34 % at 0.3 m/s for δ = 2–50 mm. It never becomes a saving.",
    "    - In the cube, a wall as stiff as the pipe's (δ = 0.4 mm) costs 31 % more at 0.3 m/s.",
    "  - *Staying inside.* In a current the region tracker parks at the downstream boundary, and the",
    "    Gauss-Markov fluctuations push it out. The point tracker holds the vehicle near the centre.",
    "    - Cube: at every current speed and region size where either tracker leaves the region, the region",
    "      tracker is outside longer than the point tracker is outside that same region.",
    "    - Examples: b = 0.1 m at U = 0.2 m/s, 10.8 s against 0 s out of 45 s; the task region (b = 0.3 m)",
    "      at U = 0.3 m/s, 3.0 s against 0 s.",
    "    - Pipe: the two are equal for b ≤ 0.5 m, because the vehicle is outside the small shrinking regions",
    "      either way. For the task region at 0.3 m/s it is 1.0 s against 0 s.",
    "- **Why.**",
    "  - Following a path in a current costs the drag at the velocity relative to the water, whatever",
    "    the controller.",
    "    - The mean current dominates: from 0 to 0.3 m/s the energy grows 3–4x, equally for all",
    "      controllers.",
    "    - Any controller that follows the reference pays it.",
    "  - Inside the region, the paper's law is still a *velocity* tracker.",
    "    - There v_r = J⁻¹(η̇_o − S⁻¹Ṡ Δη), so −Kv s opposes every velocity disturbance from the current",
    "      with the full Kv.",
    "    - Region tracking only removes the position stiffness, and with these gains that is small. For",
    "      the cube it is α Kv K = 250 N/m: 1 cm of position error costs 2.5 N, while 1 cm/s of velocity",
    "      error costs 5 N.",
    "  - A region tracker that saved energy would have to stop tracking the reference velocity inside",
    "    the region, e.g. with a smaller Kv inside, or by letting the vehicle drift with the water. That is",
    "    outside the paper's law.",
    "- **PD + g** uses 1–4 % less energy than point tracking after the approach in the cube (the same in the",
    "  pipe), and 15–21 % less over the whole pipe run.",
    "  - It buys this with accuracy. It is a setpoint regulator without feedforward, so it lags the moving",
    "    reference by about 0.2 m.",
    "  - It is outside every region with b ≤ 0.1 m (cube) or b ≤ 0.3 m (pipe) for most or all of the time.",
    "- **Saturation.** With 60 N thrusters it occurs only during the approach: at most 5 % of a run, and",
    "  ≤ 0.4 % after t = 20 s. The estimates stay within 0.2–1.5x their true values, so the projection",
    "  does not act in the sweep.",
]
ABLATION_TEXT = [
    "With the paper's Ld = 10 I, wind-up does not occur in these tasks (above).",
    "",
    "- **With Ld = 400 I and 25 N thrusters, the unprotected law winds up.**",
    "  - Estimates reach 62x (cube) and 89x (pipe) their true values, and some change sign.",
    "  - The thrusters are saturated 20 % (cube) and 41 % (pipe) of the time after t = 20 s.",
    "  - Thruster energy is 41 % (cube) and 64–89 % (pipe) higher than with a remedy.",
    "- **Projection, σ-modification and e-modification all prevent it.**",
    "  - In the cube the three cost the same energy (within 0.4 %). Projection keeps the vehicle inside",
    "    much better: 2.6 s outside, against 17 s for the leaks.",
    "  - In the pipe the leaks do better. They use 13 % less energy and are outside 0.1–0.6 s, against",
    "    3.6 s for projection, which holds some estimates on the faces of its box and saturates 7.5 % of",
    "    the time, against 1.6 %.",
    "  - The leaks pull θ̂ back toward θ̂(0) = 0.5 θ_d whether or not there is a disturbance: σ ends near",
    "    θ̂(0). That bias is the price of their robustness.",
    "- **The shipped configs use projection** (see docs/plant.md).",
    "  - It leaves the paper's law exactly as it is while θ̂ is inside the box. Without disturbance,",
    "    eq. (22) still holds as an inequality.",
    "  - Its bounds come from physics: positive masses, inertias and damping.",
    "  - It stops wind-up as well as the leaks do where wind-up happens.",
]


def read_csv(path: Path) -> list[dict]:
    text = {"task", "study", "controller", "remedy", "window", "status"}
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    out = []
    for row in rows:
        parsed = {}
        for k, v in row.items():
            if k in text:
                parsed[k] = v
            elif k == "seed":
                parsed[k] = int(v)
            else:
                parsed[k] = float(v) if v != "" else float("nan")
        out.append(parsed)
    return out


def report_from_csv(args, speeds, seeds, prefix) -> int:
    rows = read_csv(args.out / f"{prefix}.csv") + read_csv(args.out / f"{prefix}_antiwindup.csv")
    nominal, transition_of = {}, {}
    for task in args.tasks:
        base = load_base(args.task_paths[task])
        KINDS[task] = ("sphere radius in scaled coordinates" if position_region(base)["type"] == "sphere"
                       else "box half-width")
        nominal[task], transition_of[task] = region_size(base), transition(base)
    sweep = [r for r in rows if r["study"] == "sweep"]
    figure_size(sweep, args.tasks, speeds, args.out / f"{prefix}_vs_size.png")
    figure_current(sweep, args.tasks, speeds, nominal, args.out / f"{prefix}_vs_current.png")
    import re

    previous = args.out / f"{prefix}.md"
    match = re.search(r"\((\d+) runs, (\d+) s wall\)", previous.read_text()) if previous.exists() else None
    elapsed = float(match.group(2)) if match else float("nan")
    write_report(args.out / f"{prefix}.md", rows, args.tasks, speeds, nominal, seeds, prefix, elapsed, args.quick,
                 transition_of)
    print(f"rewrote {args.out / (prefix + '.md')} from the CSV files")
    return 0


# ----------------------------------------------------------------------------- main
def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="reduced sweep (3 speeds, 1 seed, 3 sizes)")
    parser.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1), help="worker processes")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks/results")
    parser.add_argument("--seeds", type=int, default=None, help="seeds per current speed > 0")
    parser.add_argument("--cache-dir", type=Path, default=None,
                        help="compiled-C cache (default: a temporary directory, removed at the end)")
    parser.add_argument("configs", nargs="*", type=Path,
                        help="task configs (default: configs/cube_ocean.yaml configs/pipe_ocean.yaml); each needs "
                             "a position box or sphere with a potential_limit and plant.thrusters")
    parser.add_argument("--report-only", action="store_true",
                        help="rewrite the report and figures from the CSV files of a previous run")
    parser.add_argument("--sweep-dir", type=Path, default=None,
                        help="where the sweep engine writes the rows (default results/sweeps/<prefix>)")
    parser.add_argument("--resume", action="store_true", help="run only the runs missing from --sweep-dir")
    args = parser.parse_args(argv)
    if args.configs:
        args.task_paths = {}
        for path in args.configs:
            name = path.stem[:-len("_ocean")] if path.stem.endswith("_ocean") else path.stem
            args.task_paths[name] = path
    else:
        args.task_paths = dict(TASKS)
    args.tasks = list(args.task_paths)

    speeds = QUICK_SPEEDS if args.quick else SPEEDS
    sizes = QUICK_SIZES if args.quick else SIZES
    seeds = args.seeds or (QUICK_SEEDS if args.quick else SEEDS)
    prefix = "energy_paper_law_quick" if args.quick else "energy_paper_law"
    args.out.mkdir(parents=True, exist_ok=True)
    tmp = None
    if args.cache_dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="rt-energy-")
        cache_dir = tmp.name
    else:
        cache_dir = str(args.cache_dir)
    if args.report_only:
        return report_from_csv(args, speeds, seeds, prefix)
    start = time.perf_counter()
    jobs, nominal, transition_of = [], {}, {}
    for task in args.tasks:
        base = load_base(args.task_paths[task])
        check_base(base, args.task_paths[task])
        KINDS[task] = ("sphere radius in scaled coordinates" if position_region(base)["type"] == "sphere"
                       else "box half-width")
        nominal[task] = region_size(base)
        transition_of[task] = transition(base)
        jobs += jobs_for(task, base, speeds, sizes, seeds, cache_dir)
        all_sizes = sorted(set(sizes) | {nominal[task]})
        jobs += transition_jobs(task, base, QUICK_DELTA_SPEEDS if args.quick else DELTA_SPEEDS,
                                QUICK_DELTAS if args.quick else DELTAS, seeds, cache_dir, all_sizes)
        jobs += ablation_jobs(task, base, cache_dir, ABLATION["duration"] / (2 if args.quick else 1))
    sweep_dir = args.sweep_dir or Path("results") / "sweeps" / prefix
    print(f"{len(jobs)} runs on the sweep engine ({args.jobs} worker(s)), rows in {sweep_dir}", flush=True)
    rows, status = run_on_engine(jobs, args.task_paths, sweep_dir, args.jobs, cache_dir, args.resume, prefix)
    if status != "completed":
        print(f"the study is {status}: its rows are kept in {sweep_dir}; continue with --resume", file=sys.stderr)
        return 130 if status == "interrupted" else 1
    elapsed = time.perf_counter() - start
    bad = [r for r in rows if r["status"] != "completed"]
    for r in bad:
        print(f"warning: {r['task']} {r['controller']} b={r['size']} U={r['speed']} seed={r['seed']}: {r['status']}")
    sweep = [r for r in rows if r["study"] == "sweep"]
    write_csv(args.out / f"{prefix}.csv", [r for r in rows if r["study"] != "ablation"])
    write_csv(args.out / f"{prefix}_antiwindup.csv", [r for r in rows if r["study"] == "ablation"])
    figure_size(sweep, args.tasks, speeds, args.out / f"{prefix}_vs_size.png")
    figure_current(sweep, args.tasks, speeds, nominal, args.out / f"{prefix}_vs_current.png")
    write_report(args.out / f"{prefix}.md", rows, args.tasks, speeds, nominal, seeds, prefix, elapsed, args.quick,
                 transition_of)
    print(f"wrote {args.out / (prefix + '.md')} ({elapsed:.0f} s)")
    if tmp is not None:
        tmp.cleanup()
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
