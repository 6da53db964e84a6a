#!/usr/bin/env python
"""Cost of the group closed loop against the number of vehicles N (regiontrack.fleet).

Usage::

    .venv/bin/python benchmarks/fleet.py            # N = 1, 2, 4, 8, 16, 32 (long: compiles)
    .venv/bin/python benchmarks/fleet.py --quick    # N = 1, 2, 4, 8, one repeat

Writes ``benchmarks/results/fleet.md``, ``fleet.csv`` and ``fleet.png`` (``--quick``:
``fleet_quick.*``).  The group is configs/fleet_sphere.yaml with ``fleet.count = N`` on a grid,
once with all N(N-1)/2 pairs and once with each vehicle's k = 3 nearest neighbours at t = 0
(``fleet.neighbours: 3``).  Per N and pair mode:

- symbolic size: instructions of ``closed_loop`` (machine independent) and pairs;
- build: ``build_fleet`` (s); generate + compile: the RK4 step and the 1000-step rollout the
  Simulator calls, cold (fresh cache, gcc -O3 as the runner uses);
- cost per RK4 step: one call into C advancing 1000 steps of 1 ms from x0 (the real trajectory),
  median over repeats taken in turns across all rows (so load changes hit all rows alike),
  divided by 1000 (and by N: per vehicle and step).

Timings on a shared machine are noisy: medians over repeats; the ratios in the table are from
the same run.
"""

from __future__ import annotations

import argparse
import csv
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from regiontrack.compiled import compile_functions  # noqa: E402
from regiontrack.fleet import build_fleet  # noqa: E402
from regiontrack.simulation import ZeroCopyCall, rk4_step, rollout_function  # noqa: E402

STEPS = 1000
NEIGHBOURS = 3


def config(n: int, neighbours) -> dict:
    cfg = yaml.safe_load((ROOT / "configs" / "fleet_sphere.yaml").read_text())
    cfg["name"] = f"bench_fleet_{n}_{neighbours}"
    cfg["fleet"]["count"] = n
    cfg["fleet"]["neighbours"] = neighbours
    return cfg


def prepare(n: int, neighbours, cache: str) -> dict:
    """Build and compile (cold) the RK4 rollout of N vehicles; returns the row and the call."""
    start = time.perf_counter()
    system = build_fleet(config(n, neighbours))
    build_s = time.perf_counter() - start
    step = rk4_step(system.closed_loop, system.nx)
    rollout = rollout_function(step, STEPS, 1, "rollout_chunk")
    library = compile_functions([step, rollout], f"bench_fleet_{n}_{neighbours}", cache_dir=cache)
    call = ZeroCopyCall(library["rollout_chunk"])
    xt0 = np.r_[system.x0, 0.0]
    final = call(xt0, 1e-3)[0].ravel()
    if not np.all(np.isfinite(final)):
        raise RuntimeError(f"N = {n}: the rollout is not finite")
    row = {"N": n, "pairs": "all" if neighbours == "all" else f"{NEIGHBOURS} nearest",
           "interacting_pairs": len(system.pairs.pairs), "instructions": system.closed_loop.n_instructions(),
           "build_s": build_s, "generate_s": library.generate_seconds, "compile_s": library.compile_seconds}
    return {"row": row, "call": call, "xt0": xt0, "library": library, "times": []}


def time_round_robin(entries: list[dict], repeats: int) -> None:
    """Per-step cost of every entry, timed in turns (so that load changes hit all alike)."""
    for _ in range(repeats):
        for e in entries:
            t0 = time.perf_counter()
            e["call"](e["xt0"], 1e-3)
            e["times"].append(time.perf_counter() - t0)
    for e in entries:
        per_step = statistics.median(e["times"]) / STEPS
        e["row"].update(step_us=1e6 * per_step, step_per_vehicle_us=1e6 * per_step / e["row"]["N"],
                        step_min_us=1e6 * min(e["times"]) / STEPS)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="N up to 8, one repeat")
    parser.add_argument("--sizes", type=int, nargs="*", help="override the list of N")
    args = parser.parse_args(argv)
    sizes = args.sizes or ([1, 2, 4, 8] if args.quick else [1, 2, 4, 8, 16, 32])
    repeats = 5 if args.quick else 21
    began = time.perf_counter()
    with tempfile.TemporaryDirectory() as cache:
        entries = []
        for n in sizes:
            for neighbours in (["all", NEIGHBOURS] if n - 1 > NEIGHBOURS else ["all"]):
                entries.append(prepare(n, neighbours, cache))
                print(entries[-1]["row"], flush=True)
        time_round_robin(entries, repeats)
        rows = [e["row"] for e in entries]
    for row in rows:
        print(", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items()))
    out = ROOT / "benchmarks" / "results"
    out.mkdir(parents=True, exist_ok=True)
    stem = "fleet_quick" if args.quick else "fleet"
    with open(out / f"{stem}.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    base = next(r for r in rows if r["N"] == sizes[0])
    lines = [f"# Group closed loop: cost against N (`benchmarks/fleet.py{' --quick' if args.quick else ''}`)", "",
             f"configs/fleet_sphere.yaml with fleet.count = N; RK4 at h = 1 ms, {STEPS} steps per call into C, "
             f"median of {repeats} calls, timed in turns across all rows (the plain rollout, without the Simulator's "
             f"in-loop sanity watch); cold generate + compile (gcc -O3) of the RK4 step and rollout. "
             f"Shared machine (2 cores, load average {os.getloadavg()[0]:.1f} at the end): a call that is preempted "
             f"takes 10x longer, so the median measures the scheduler as much as the code; the minimum over the "
             f"calls is the uncontended cost, and the ratios use it. "
             f"Total {time.perf_counter() - began:.0f} s.", "",
             "| N | pairs | interacting pairs | closed_loop instructions | build s | generate s | compile s "
             "| us per step (median) | (min) | us per vehicle-step (min) | step cost / N=1 (min) |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        lines.append(f"| {r['N']} | {r['pairs']} | {r['interacting_pairs']} | {r['instructions']} | {r['build_s']:.2f} "
                     f"| {r['generate_s']:.2f} | {r['compile_s']:.1f} | {r['step_us']:.1f} | {r['step_min_us']:.1f} "
                     f"| {r['step_min_us'] / r['N']:.2f} | {r['step_min_us'] / base['step_min_us']:.1f} |")
    (out / f"{stem}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    for mode in sorted({r["pairs"] for r in rows}):
        sel = [r for r in rows if r["pairs"] == mode]
        ns = [r["N"] for r in sel]
        axes[0].loglog(ns, [r["step_min_us"] for r in sel], "o-", label=mode)
        axes[1].loglog(ns, [r["instructions"] for r in sel], "o-", label=mode)
        axes[2].loglog(ns, [r["compile_s"] for r in sel], "o-", label=mode)
    ns = np.array(sizes, dtype=float)
    for ax, key in zip(axes, ("step_min_us", "instructions", "compile_s")):
        ax.loglog(ns, base[key] * ns, "k:", lw=1, label="~ N")
        ax.loglog(ns, base[key] * ns**2, "k--", lw=0.8, label="~ N^2")
        ax.set_xlabel("N vehicles")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    axes[0].set_ylabel("us per RK4 step (min over calls)")
    axes[1].set_ylabel("closed_loop instructions")
    axes[2].set_ylabel("compile s (cold, -O3)")
    fig.suptitle("regiontrack.fleet: cost against the number of vehicles")
    fig.tight_layout()
    fig.savefig(out / f"{stem}.png", dpi=110)
    return 0


if __name__ == "__main__":
    sys.exit(main())
