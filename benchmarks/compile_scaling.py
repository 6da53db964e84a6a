#!/usr/bin/env python
"""Compile time of a run's library against the number of box regions, before and after the split.

For configs/cube.yaml with its position box replaced by N boxes (``speed.region_config``), each
library is compiled cold (a fresh temporary cache) three ways, side by side in rounds:

* **before**: what a run compiled until issue 17, one file at -O3 with everything the toolkit used
  to build (the standalone controller, closed_loop, the RK4 rollout and the outputs);
* **now**: what :meth:`regiontrack.simulation.Simulator.compile` builds: only what the run calls in
  C, the hot file (rollout) at -O3 and the cold file (outputs) at -O1, two compilers in parallel;
* **now, --fast-build**: the same at -O1 / -O0.

and the RK4 rollout's time per step of each library (round-robin, medians).  Wall times under
load are noisy, so next to them stand the compiler's CPU seconds per file (``wait4``) and the
estimate of an idle 2-core wall time, generate + max(CPU hot, CPU cold) + load, and the ratio
before / now of each round.

Writes benchmarks/results/scaling_compile.md (benchmarks/templates/scaling_compile.md.j2),
scaling_compile.json and scaling_compile.png (``--quick``: 64 boxes only, one round, *_quick.*).

Run:  .venv/bin/python benchmarks/compile_scaling.py [--quick] [--rounds 3]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

from _speed.scaling import region_config  # noqa: E402  (speed.py's sections live in benchmarks/_speed/)

import regiontrack as rt  # noqa: E402
from regiontrack.compiled import compile_functions  # noqa: E402
from regiontrack.simulation import BUILD_FLAGS, Simulator  # noqa: E402

#: issue 17's targets at 64 box regions: wall time [s] of the -O3 build and of --fast-build
TARGET_S = {"now": 3.5, "fast": 1.5}
STEPS = 5000          # RK4 steps per timing sample (5 calls of the 1000-step chunk)
NOPRE_FLAGS = ("-O3", "-fno-tree-pre")
KINDS = ("before", "now", "nopre", "fast")


def build_before(system, sim, cache):
    """One -O3 file with everything a run's library held before the split."""
    funcs = [system.controller, system.closed_loop, *sim.hot_functions(), *sim.cold_functions()]
    return compile_functions(funcs, f"rt_{system.config.name}_before"[:60], cache_dir=cache, flags=("-O3",))


def build(system, how, cache):
    sim = Simulator(system, cache_dir=cache, progress=False, fast_build=how == "fast")
    if how == "before":
        return build_before(system, sim, cache)
    if how == "nopre":      # a candidate: -O3 without GCC's tree PRE (~40 % of -O3's time on the hot file)
        return compile_functions(sim.hot_functions(), f"rt_{system.config.name}_nopre"[:60], cache_dir=cache,
                                 flags=NOPRE_FLAGS, cold_functions=sim.cold_functions(),
                                 cold_flags=BUILD_FLAGS["optimized"][1])
    return sim.compile()


def measure_compile(system, how):
    cache = Path(tempfile.mkdtemp(prefix="rt-compile-scaling-"))
    try:
        children = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        lib = build(system, how, cache)
        wall = time.perf_counter() - start
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu_all = after.ru_utime + after.ru_stime - children.ru_utime - children.ru_stime
        assert not lib.cache_hit
        cpu = dict(lib.unit_seconds)
        hot = cpu.get(lib.source_path.name, cpu_all)       # one file (before): all the compiler's CPU
        cold = cpu.get(lib.source_path.name.replace(".c", "_cold.c"), 0.0)
        return lib, {"wall_s": wall, "generate_s": lib.generate_seconds, "compile_s": lib.compile_seconds,
                     "load_s": lib.load_seconds, "cpu_hot_s": hot, "cpu_cold_s": cold, "cpu_all_s": cpu_all,
                     "idle_estimate_s": lib.generate_seconds + max(hot, cold) + lib.load_seconds}
    finally:
        shutil.rmtree(cache, ignore_errors=True)     # the loaded library stays mapped


def step_time(lib, system, reps=3):
    """Median us per RK4 step of the library's rollout_chunk from x0."""
    roll = lib["rollout_chunk"]
    h = system.config.simulation.step
    xt = np.r_[system.x0, 0.0]
    samples = []
    for _ in range(reps):
        x = xt
        start = time.perf_counter()
        for _ in range(STEPS // 1000):
            out = roll(x, h)
            x = np.array(out[0])[:, -1]
        samples.append((time.perf_counter() - start) / STEPS * 1e6)
    return statistics.median(samples)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="64 boxes only, one round")
    parser.add_argument("--rounds", type=int, default=3, help="cold builds of each kind per size")
    parser.add_argument("--sizes", type=int, nargs="*", help="numbers of boxes (default 1 4 16 64)")
    args = parser.parse_args(argv)
    sizes = args.sizes or ([64] if args.quick else [1, 4, 16, 64])
    rounds = 1 if args.quick else args.rounds
    suffix = "_quick" if args.quick else ""
    out_dir = HERE / "results"
    data = {"sizes": sizes, "rounds": rounds, "targets_s": TARGET_S, "nopre_flags": list(NOPRE_FLAGS),
            "flags": {k: list(v) for k, v in BUILD_FLAGS.items()},
            "machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                        "load_average_at_start": list(os.getloadavg())}, "results": []}
    for n in sizes:
        cfg = region_config("box", n)
        system = rt.build(cfg)
        row = {"boxes": n, "region_functions": system.n_regions, "builds": {k: [] for k in KINDS},
               "ratio_before_now": [], "step_us": {}}
        libs = {}
        for r in range(rounds):
            order = KINDS if r % 2 == 0 else KINDS[::-1]
            for how in order:
                libs[how], m = measure_compile(system, how)
                row["builds"][how].append(m)
                print(f"  {n:3d} boxes, {how:6s}: wall {m['wall_s']:6.2f} s, gcc CPU hot {m['cpu_hot_s']:5.2f} s "
                      f"cold {m['cpu_cold_s']:5.2f} s, idle estimate {m['idle_estimate_s']:5.2f} s", flush=True)
            row["ratio_before_now"].append(row["builds"]["before"][-1]["wall_s"] / row["builds"]["now"][-1]["wall_s"])
        for how, lib in libs.items():
            row["step_us"][how] = step_time(lib, system)
        row["median"] = {how: {k: statistics.median(b[k] for b in builds) for k in builds[0]}
                         for how, builds in row["builds"].items()}
        data["results"].append(row)
        print(f"  {n:3d} boxes: median wall before {row['median']['before']['wall_s']:.2f} s, now "
              f"{row['median']['now']['wall_s']:.2f} s, fast {row['median']['fast']['wall_s']:.2f} s; step "
              + ", ".join(f"{k} {v:.3f} us" for k, v in row["step_us"].items()), flush=True)
    data["machine"]["load_average_at_end"] = list(os.getloadavg())
    largest = data["results"][-1]
    data["verdicts"] = {how: {"idle_estimate_s": largest["median"][how]["idle_estimate_s"],
                              "wall_s": largest["median"][how]["wall_s"], "target_s": TARGET_S[how],
                              "met_idle_estimate": largest["median"][how]["idle_estimate_s"] <= TARGET_S[how]}
                        for how in ("now", "fast")}
    (out_dir / f"scaling_compile{suffix}.json").write_text(json.dumps(data, indent=1))
    figure(data, out_dir / f"scaling_compile{suffix}.png")
    import jinja2

    env = jinja2.Environment(loader=jinja2.FileSystemLoader(HERE / "templates"), undefined=jinja2.StrictUndefined,
                             trim_blocks=True, lstrip_blocks=True, keep_trailing_newline=True)
    env.filters["f"] = lambda x, d=3: f"{x:.{d}g}"
    text = env.get_template("scaling_compile.md.j2").render(d=data, suffix=suffix, quick=args.quick)
    (out_dir / f"scaling_compile{suffix}.md").write_text(text)
    print(f"wrote {out_dir}/scaling_compile{suffix}.md, .json, .png")


def figure(data, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    nf = [r["region_functions"] for r in data["results"]]
    labels = {"before": "before: one -O3 file, everything", "now": "now: hot -O3 + cold -O1 in parallel",
              "nopre": "candidate: hot -O3 -fno-tree-pre + cold -O1", "fast": "now, --fast-build (-O1 / -O0)"}
    for how, marker in (("before", "s"), ("now", "o"), ("nopre", "D"), ("fast", "^")):
        axes[0].plot(nf, [r["median"][how]["wall_s"] for r in data["results"]], marker=marker, label=labels[how])
        axes[0].plot(nf, [r["median"][how]["idle_estimate_s"] for r in data["results"]], marker=marker, ls="--",
                     color=axes[0].lines[-1].get_color(), label=f"{how}: generate + max gcc CPU + load")
        axes[1].plot(nf, [r["step_us"][how] for r in data["results"]], marker=marker, label=labels[how])
    for how, target in data["targets_s"].items():
        axes[0].axhline(target, color="grey", ls=":", lw=1)
        axes[0].annotate(f"target {how}: {target} s", (nf[0], target), fontsize=7, va="bottom")
    axes[0].set_title("Cold build of a run's library (median)")
    axes[0].set_ylabel("s")
    axes[1].set_title("RK4 step of the same library (median)")
    axes[1].set_ylabel("us per step")
    for ax in axes:
        ax.set_xscale("log")
        ax.set_xlabel("region functions f_i (N boxes x 3 + attitude box)")
        ax.grid(which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=120)
    os.replace(tmp, path)
    plt.close(fig)


if __name__ == "__main__":
    main()
