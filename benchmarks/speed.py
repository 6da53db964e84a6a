#!/usr/bin/env python
"""Speed of the regiontrack closed loop: per RK4 step, end to end, compile, memory, scaling.

Usage::

    .venv/bin/python benchmarks/speed.py            # full run, a few minutes
    .venv/bin/python benchmarks/speed.py --quick    # fewer repeats and sizes, under a minute
    .venv/bin/python benchmarks/speed.py --report-only   # re-render from the saved data

Measures, writes the data (``benchmarks/results/speed.csv``: one row per measurement, median,
min and max over repeats; ``speed.json``: settings, machine, notes, sizes, the integrators'
statistics), then renders ``speed.md`` (``templates/speed.md.j2``), the README's speed block
(``templates/speed_readme.md.j2``) and PNG figures from those two files only.  ``--quick``
writes ``speed_quick.*`` and leaves the README alone (its block goes to
``speed_quick_readme.md``).  Everything runs in one process (plus the child processes that
a fresh-process run, the peak-RSS measurement and the pure C loop need); every
number is the median over repeats.  Compiled libraries are cached under
``benchmarks/results/.cache`` (``--cache-dir``); cold compiles always use a fresh
temporary cache.

What is measured, for configs/cube.yaml (tuned, RK4 at 1 kHz) and
configs/paper_cube.yaml (paper gains):

1. Cost of one closed-loop RK4 step by five methods (plus a few extra variants):
   a plain NumPy implementation (``_numpy_closed_loop.py``, checked against
   ``system.closed_loop`` first), the CasADi virtual machine called per step,
   the compiled ``rk4_step`` called per step through ``casadi.external``, the
   whole-rollout call into C (``rollout_chunk``: 1000 steps per call, as the
   Simulator does), and a pure C loop over the generated ``rk4_step`` (the C main
   ``benchmarks/csrc/cloop.c``, ``clock_gettime``, same ``-O3``, no Python).  The tuned config is timed on its
   real trajectory (h = 1 ms from x0).  With the paper's gains RK4 diverges at
   any practical step (the run below shows it), so its step is timed with h = 0
   at x0: every step still evaluates the closed loop four times on a finite,
   real state, and the cost of a step does not depend on h (checked on the
   tuned config).
2. The full 65 s run end to end (``regiontrack run --no-plots``: in process with
   a warm cache, cold, and in a fresh process), and the stiff integrator
   (the config's own: CVODES, or auto) on the paper-gain config.
3. Code generation + compile time of the run's library, cold and cached.
4. Peak RSS of a run (fresh process, VmHWM and ``/usr/bin/time``).
5. How the cost grows with the number of region functions (1 ... 64 spheres or
   boxes) and with the number of steps (and of steps per call into C).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from _harness import add_report_only, machine_info, write_csv, write_json  # noqa: E402
from _readme import replace_block  # noqa: E402
from _speed import report  # noqa: E402
from _speed.common import CONFIGS, FLAGS, METHODS, PIN, ROLLOUT_PATH, Recorder, Settings, pin_fastest_cpu, say  # noqa: E402


def compiler_description() -> str:
    from regiontrack.compiled import find_compiler

    cc = find_compiler()
    version = subprocess.run([*cc, "--version"], capture_output=True, text=True).stdout.splitlines()[0]
    return f"{cc[0]} ({version})"


def measure(settings: Settings, cache: Path) -> Recorder:
    """Every section in turn, each pinned to the CPU that is fastest when it starts."""
    from _speed.build import compile_times
    from _speed.end_to_end import end_to_end_section
    from _speed.per_step import per_step
    from _speed.scaling import region_scaling, steps_scaling

    rec = Recorder()
    pin_fastest_cpu("per step, tuned")
    cube_system, cube_lib, _, cube_h = per_step(settings, rec, cache, "cube")
    pin_fastest_cpu("per step, paper")
    per_step(settings, rec, cache, "paper_cube")
    say("\n  ratios (x faster than NumPy | x the pure C loop):")
    for name in CONFIGS:
        np_v, c_v = rec.get("per_step", name, "numpy"), rec.get("per_step", name, "pure_c")
        for key, label, _ in METHODS:
            v = rec.get("per_step", name, key)
            say(f"    {name:10s} {label:60s} {np_v / v:9.1f}x | {v / c_v:8.2f}x")
    for name in CONFIGS:
        pin_fastest_cpu(f"compile, {name}")
        compile_times(settings, rec, cache, name)
    pin_fastest_cpu("end to end")
    end_to_end_section(settings, rec, cache)
    pin_fastest_cpu("regions")
    region_scaling(settings, rec, cache)
    pin_fastest_cpu("steps")
    steps_scaling(settings, rec, cache, cube_system, cube_lib, cube_h)
    return rec


def save(rec: Recorder, settings: Settings, out_dir: Path, stem: str, started: float, load0: float) -> None:
    """speed.csv (the measurements) and speed.json (everything else the report quotes)."""
    rec.meta.update(settings=settings.as_dict(), machine=machine_info(), compiler=compiler_description(),
                    flags=FLAGS, rollout_path=ROLLOUT_PATH, pins=PIN["chosen"],
                    elapsed_s=time.perf_counter() - started, load=[load0, os.getloadavg()[0]])
    write_csv(rec.rows, out_dir / f"{stem}.csv", float_format=".6g")
    write_json(rec.meta, out_dir / f"{stem}.json")


def write_outputs(out_dir: Path, stem: str, readme: bool) -> None:
    """speed.md, the figures and the README's speed block (``readme``: into README.md, else into
    ``<stem>_readme.md``), from the saved data only."""
    from _speed.figures import figures

    data = report.load(out_dir, stem)
    (out_dir / f"{stem}.md").write_text(report.render_report(data, stem))
    figures(data, out_dir, stem[len("speed"):])
    block = report.render_readme(data, stem)
    if readme:
        replace_block("speed", block)
    else:                                   # a quick run (or another --out): the block beside the report
        (out_dir / f"{stem}_readme.md").write_text(block)
    say(f"wrote {out_dir}/{stem}.md and 3 figures from {stem}.csv and {stem}.json")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats and sizes (under a minute)")
    parser.add_argument("--out", default=str(HERE / "results"), help="output folder (default benchmarks/results)")
    parser.add_argument("--cache-dir", default=None, help="compiled-library cache (default <out>/.cache)")
    parser.add_argument("--no-pin", action="store_true",
                        help="do not pin the benchmark (and its child processes) to one CPU")
    add_report_only(parser)
    args = parser.parse_args(argv)
    out_dir = Path(args.out)
    stem = "speed_quick" if args.quick else "speed"
    readme = not args.quick and out_dir.resolve() == (HERE / "results").resolve()
    if args.report_only:
        write_outputs(out_dir, stem, readme)
        return
    if not args.no_pin and hasattr(os, "sched_setaffinity") and len(os.sched_getaffinity(0)) > 1:
        PIN.update(enabled=True, allowed=set(os.sched_getaffinity(0)))
    settings = Settings(args.quick)
    out_dir.mkdir(parents=True, exist_ok=True)
    cache = Path(args.cache_dir) if args.cache_dir else out_dir / ".cache"
    cache.mkdir(parents=True, exist_ok=True)
    started, load0 = time.perf_counter(), os.getloadavg()[0]
    say(f"regiontrack speed benchmark{' (quick)' if args.quick else ''}: load average {load0:.2f}")
    rec = measure(settings, cache)
    save(rec, settings, out_dir, stem, started, load0)
    write_outputs(out_dir, stem, readme)


if __name__ == "__main__":
    main()
