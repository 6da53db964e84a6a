#!/usr/bin/env python
"""Cost of the group closed loop against the number of vehicles N (regiontrack.fleet).

Usage::

    .venv/bin/python benchmarks/fleet.py            # N = 1, 2, 4, 8, 16, 32 (long: compiles)
    .venv/bin/python benchmarks/fleet.py --quick    # N = 1, 2, 4, 8, 5 calls per row

    .venv/bin/python benchmarks/fleet.py --report-only   # re-render report and figure from the saved data

Writes ``benchmarks/results/fleet.csv`` (one row per N and pair mode) and ``fleet.json`` (settings,
load, duration), then ``fleet.md`` (``templates/fleet.md.j2``) and ``fleet.png`` from them
(``--quick``: ``fleet_quick.*``).  The group is configs/fleet_sphere.yaml with ``fleet.count = N`` on a grid,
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
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from _harness import add_report_only, read_csv, read_json, render, round_robin, timed_s, write_csv, write_json  # noqa: E402

from regiontrack.compiled import compile_functions  # noqa: E402
from regiontrack.fleet import build_fleet  # noqa: E402
from regiontrack.simulation import ZeroCopyCall, rk4_step, rollout_function  # noqa: E402

STEPS = 1000
NEIGHBOURS = 3
NUMERIC = ("build_s", "generate_s", "compile_s", "step_us", "step_per_vehicle_us", "step_min_us")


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
    def one_call(e):                      # seconds of one call (1000 steps), no warm-up
        return lambda: timed_s(lambda: e["call"](e["xt0"], 1e-3), 1, warmup=0)

    samples = round_robin({i: one_call(e) for i, e in enumerate(entries)}, repeats, warmup=False)
    for i, e in enumerate(entries):
        times = samples[i]
        per_step = statistics.median(times) / STEPS
        e["row"].update(step_us=1e6 * per_step, step_per_vehicle_us=1e6 * per_step / e["row"]["N"],
                        step_min_us=1e6 * min(times) / STEPS)


def measure(sizes: list[int], repeats: int) -> list[dict]:
    """Build and compile every (N, pair mode), then time them all in turns."""
    with tempfile.TemporaryDirectory() as cache:
        entries = []
        for n in sizes:
            for neighbours in (["all", NEIGHBOURS] if n - 1 > NEIGHBOURS else ["all"]):
                entries.append(prepare(n, neighbours, cache))
                print(entries[-1]["row"], flush=True)
        time_round_robin(entries, repeats)
        return [e["row"] for e in entries]


def load_data(stem: str) -> tuple[list[dict], dict]:
    rows = read_csv(RESULTS / f"{stem}.csv", NUMERIC)
    for r in rows:
        for key in ("N", "interacting_pairs", "instructions"):
            r[key] = int(r[key])
    return rows, read_json(RESULTS / f"{stem}.json")


def render_report(rows: list[dict], data: dict) -> str:
    base = next(r for r in rows if r["N"] == data["sizes"][0])
    return render("fleet.md.j2", {"rows": rows, "d": data, "base": base, "steps": STEPS})


def plot(rows: list[dict], sizes: list[int], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    base = next(r for r in rows if r["N"] == sizes[0])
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
    fig.savefig(path, dpi=110)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="N up to 8, 5 calls per row (a full run: 21)")
    parser.add_argument("--sizes", type=int, nargs="*", help="override the list of N")
    add_report_only(parser)
    args = parser.parse_args(argv)
    stem = "fleet_quick" if args.quick else "fleet"
    if not args.report_only:
        sizes = args.sizes or ([1, 2, 4, 8] if args.quick else [1, 2, 4, 8, 16, 32])
        repeats = 5 if args.quick else 21
        began = time.perf_counter()
        rows = measure(sizes, repeats)
        for row in rows:
            print(", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items()))
        RESULTS.mkdir(parents=True, exist_ok=True)
        write_csv(rows, RESULTS / f"{stem}.csv", float_format=None)
        write_json({"quick": args.quick, "sizes": sizes, "repeats": repeats, "load_average_end": os.getloadavg()[0],
                    "elapsed_s": time.perf_counter() - began}, RESULTS / f"{stem}.json")
    rows, data = load_data(stem)
    text = render_report(rows, data)
    (RESULTS / f"{stem}.md").write_text(text)
    print(text)
    plot(rows, data["sizes"], RESULTS / f"{stem}.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
