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
import os
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from _energy_report import figure_current, figure_size, read_csv, write_csv, write_report  # noqa: E402  (the report: tables, figures, the template)

from regiontrack.study import paper_law  # noqa: E402  (the per-run numbers, also the sweep engine's reducer)
from regiontrack.study.variants import (  # noqa: E402  (the task-config transforms, shared with `regiontrack study energy`)
    check_base,
    current_section,
    far_field_stiffness,
    position_region,
    region_size,
    transition,
    with_region_size,
)

TASKS = {"cube": ROOT / "configs/cube_ocean.yaml", "pipe": ROOT / "configs/pipe_ocean.yaml"}
SPEEDS = [0.0, 0.05, 0.1, 0.2, 0.3]
SIZES = [0.02, 0.05, 0.1, 0.2, 0.3, 0.5]
SEEDS = 3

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


@dataclass
class Tasks:
    """The task configs of a study: resolved bases, their own region size and boundary transition,
    and the type of their position region (``Region.kind``, through the schema's ``to_region``)."""

    paths: dict[str, Path]
    bases: dict[str, dict]
    nominal: dict[str, float]
    transition: dict[str, float]
    kinds: dict[str, str]


def load_tasks(task_paths: dict[str, Path], check: bool = True) -> Tasks:
    import regiontrack as rt

    tasks = Tasks(dict(task_paths), {}, {}, {}, {})
    for task, path in task_paths.items():
        config = rt.load_config(path)
        base = copy.deepcopy(config.model_dump())
        if check:
            check_base(base, path)
        tasks.bases[task] = base
        tasks.nominal[task], tasks.transition[task] = region_size(base), transition(base)
        tasks.kinds[task] = config.regions[base["regions"].index(position_region(base))].to_region().kind
    return tasks


def write_outputs(out: Path, rows, tasks: Tasks, speeds, seeds, prefix, elapsed, quick) -> None:
    """The figures and energy_paper_law.md from the rows."""
    sweep = [r for r in rows if r["study"] == "sweep"]
    names = list(tasks.paths)
    figure_size(sweep, names, speeds, out / f"{prefix}_vs_size.png", tasks.kinds)
    figure_current(sweep, names, speeds, tasks.nominal, out / f"{prefix}_vs_current.png")
    write_report(out / f"{prefix}.md", rows, names, speeds, tasks.nominal, seeds, prefix, elapsed, quick,
                 tasks.transition, ABLATION)


def report_from_csv(args, speeds, seeds, prefix) -> int:
    import re

    rows = read_csv(args.out / f"{prefix}.csv") + read_csv(args.out / f"{prefix}_antiwindup.csv")
    previous = args.out / f"{prefix}.md"
    match = re.search(r"\((\d+) runs, (\d+) s wall\)", previous.read_text()) if previous.exists() else None
    elapsed = float(match.group(2)) if match else float("nan")
    write_outputs(args.out, rows, load_tasks(args.task_paths, check=False), speeds, seeds, prefix, elapsed, args.quick)
    print(f"rewrote {args.out / (prefix + '.md')} from the CSV files")
    return 0


# ----------------------------------------------------------------------------- main
def parse_args(argv):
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
    args.task_paths = ({(p.stem[:-len("_ocean")] if p.stem.endswith("_ocean") else p.stem): p for p in args.configs}
                       if args.configs else dict(TASKS))
    args.tasks = list(args.task_paths)
    return args


def plan(tasks: Tasks, quick: bool, speeds, sizes, seeds: int, cache_dir: str) -> list[dict]:
    """Every run of the study: the sweep, the boundary transitions and the ablation, per task."""
    jobs = []
    for task, base in tasks.bases.items():
        jobs += jobs_for(task, base, speeds, sizes, seeds, cache_dir)
        all_sizes = sorted(set(sizes) | {tasks.nominal[task]})
        jobs += transition_jobs(task, base, QUICK_DELTA_SPEEDS if quick else DELTA_SPEEDS,
                                QUICK_DELTAS if quick else DELTAS, seeds, cache_dir, all_sizes)
        jobs += ablation_jobs(task, base, cache_dir, ABLATION["duration"] / (2 if quick else 1))
    return jobs


def main(argv=None) -> int:
    args = parse_args(argv)
    speeds = QUICK_SPEEDS if args.quick else SPEEDS
    sizes = QUICK_SIZES if args.quick else SIZES
    seeds = args.seeds or (QUICK_SEEDS if args.quick else SEEDS)
    prefix = "energy_paper_law_quick" if args.quick else "energy_paper_law"
    args.out.mkdir(parents=True, exist_ok=True)
    if args.report_only:
        return report_from_csv(args, speeds, seeds, prefix)
    tmp = tempfile.TemporaryDirectory(prefix="rt-energy-") if args.cache_dir is None else None
    cache_dir = tmp.name if tmp is not None else str(args.cache_dir)
    start = time.perf_counter()
    tasks = load_tasks(args.task_paths)
    jobs = plan(tasks, args.quick, speeds, sizes, seeds, cache_dir)
    sweep_dir = args.sweep_dir or Path("results") / "sweeps" / prefix
    print(f"{len(jobs)} runs on the sweep engine ({args.jobs} worker(s)), rows in {sweep_dir}", flush=True)
    try:
        rows, status = run_on_engine(jobs, args.task_paths, sweep_dir, args.jobs, cache_dir, args.resume, prefix)
    finally:
        if tmp is not None:
            tmp.cleanup()
    if status != "completed":
        print(f"the study is {status}: its rows are kept in {sweep_dir}; continue with --resume", file=sys.stderr)
        return 130 if status == "interrupted" else 1
    elapsed = time.perf_counter() - start
    bad = [r for r in rows if r["status"] != "completed"]
    for r in bad:
        print(f"warning: {r['task']} {r['controller']} b={r['size']} U={r['speed']} seed={r['seed']}: {r['status']}")
    write_csv(args.out / f"{prefix}.csv", [r for r in rows if r["study"] != "ablation"])
    write_csv(args.out / f"{prefix}_antiwindup.csv", [r for r in rows if r["study"] == "ablation"])
    write_outputs(args.out, rows, tasks, speeds, seeds, prefix, elapsed, args.quick)
    print(f"wrote {args.out / (prefix + '.md')} ({elapsed:.0f} s)")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
