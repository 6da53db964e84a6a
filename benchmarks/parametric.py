#!/usr/bin/env python
"""What runtime parameters (config ``parameters:``) save and cost, on the host.

Usage::

    .venv/bin/python benchmarks/parametric.py            # 100 variants each way (several minutes of gcc)
    .venv/bin/python benchmarks/parametric.py --quick    # 10 variants each way
    .venv/bin/python benchmarks/parametric.py --report-only   # re-render the report from the saved data

Writes ``benchmarks/results/parametric.json`` (the measurements) and ``parametric.md``, rendered from
it by ``templates/parametric.md.j2`` (``--quick``: ``parametric_quick.*``).

Config: configs/cube.yaml (RK4 at 1 kHz) cut to ``--duration`` s, with
``parameters: [controller.Kv, regions[0].half_widths, regions[1].half_widths]``.
A variant draws Kv and both half-widths at random (+-30 %).

1. Compile time per variant: today every variant is a new program (the numbers are in
   the C), so each costs generate + gcc; with runtime parameters the second and later
   variants find the library in the cache (same source, same key) and cost
   generate + load only.  Cold compiles use a fresh temporary cache.
2. Per-call cost of p: the compiled ``controller`` and one RK4 step, baked vs
   parametric (same numbers), through the buffer interface; median of repeats.
3. The N-variant loop: one compile + N ``Simulator.run(p=...)`` vs N builds + N
   compiles + N runs, wall time end to end (N = 100, or 10 with --quick).

Numbers are medians; the machine may be shared (say so when quoting them).
"""

from __future__ import annotations

import argparse
import copy
import platform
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

from _harness import add_report_only, read_json, render, write_json  # noqa: E402

import regiontrack as rt  # noqa: E402
from regiontrack.compiled import compile_functions  # noqa: E402
from regiontrack.simulation import Simulator, ZeroCopyCall, rk4_step  # noqa: E402

MARKED = ["controller.Kv", "regions[0].half_widths", "regions[1].half_widths"]


def base_config(duration: float) -> dict:
    cfg = yaml.safe_load((ROOT / "configs" / "cube.yaml").read_text())
    cfg["simulation"]["duration"] = duration
    cfg["name"] = "bench_parametric"
    return cfg


def variant(rng) -> dict:
    """{key path: value} of one random variant."""
    return {"controller.Kv": (np.array([500, 500, 500, 20, 20, 20]) * rng.uniform(0.7, 1.3, 6)).tolist(),
            "regions[0].half_widths": (0.3 * rng.uniform(0.7, 1.3, 3)).tolist(),
            "regions[1].half_widths": (0.05 * rng.uniform(0.7, 1.3, 3)).tolist()}


def baked(cfg: dict, overrides: dict) -> dict:
    cfg = copy.deepcopy(cfg)
    cfg["controller"]["Kv"] = overrides["controller.Kv"]
    cfg["regions"][0]["half_widths"] = overrides["regions[0].half_widths"]
    cfg["regions"][1]["half_widths"] = overrides["regions[1].half_widths"]
    return cfg


def per_call(function, args, repeats: int, calls: int) -> float:
    """Median seconds per call of a compiled function through the buffer interface."""
    call = ZeroCopyCall(function)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            call(*args)
        times.append((time.perf_counter() - start) / calls)
    return statistics.median(times)


def per_call_library(system, cache: Path, name: str):
    """The controller and one RK4 step of ``system``, compiled together (content-hashed cache)."""
    n_p = int(getattr(system, "n_p", 0) or 0)
    return compile_functions([system.controller, rk4_step(system.closed_loop, system.nx, n_p)], name,
                             cache_dir=cache)


def measure_compile(cfg: dict, pcfg: dict, rng, cache: Path, repeats: int) -> dict:
    """1. Generate + compile + load per variant: baked numbers (a new program each) vs runtime parameters."""
    baked_compile = []
    for k in range(repeats):
        lib = Simulator(rt.build(baked(cfg, variant(rng))), cache_dir=cache / f"b{k}", progress=False).compile()
        baked_compile.append(lib.generate_seconds + lib.compile_seconds + lib.load_seconds)
    first = Simulator(rt.build(pcfg), cache_dir=cache / "p", progress=False).compile()
    second = []
    for _ in range(repeats):
        other = dict(baked(pcfg, variant(rng)), parameters=MARKED)   # other defaults, same structure
        lib = Simulator(rt.build(other), cache_dir=cache / "p", progress=False).compile()
        assert lib.cache_hit and lib.key == first.key
        second.append(lib.generate_seconds + lib.compile_seconds + lib.load_seconds)
    return {"baked_per_variant_s": statistics.median(baked_compile),
            "parametric_first_s": first.generate_seconds + first.compile_seconds + first.load_seconds,
            "parametric_later_variant_s": statistics.median(second)}


def measure_per_call(cfg: dict, pcfg: dict, rng, cache: Path, repeats: int, calls: int) -> dict:
    """2. Per-call cost of the controller and one RK4 step, the same numbers baked vs through p."""
    same = variant(rng)
    sys_b = rt.build(baked(cfg, same))
    sys_p = rt.build(pcfg)
    assert sys_b.nx == sys_p.nx
    p = sys_p.parameter_vector(same)
    # the Simulator compiles only what a run calls in C: build the controller and one RK4 step apart
    lib_b = per_call_library(sys_b, cache / "p", "rt_bench_baked")
    lib_p = per_call_library(sys_p, cache / "p", "rt_bench_param")
    x0 = sys_b.x0
    ctrl_args = [0.5, x0[:6], x0[6:12], x0[12:12 + sys_b.n_theta]]
    return {
        "controller_baked_us": 1e6 * per_call(lib_b["controller"], ctrl_args, repeats, calls),
        "controller_parametric_us": 1e6 * per_call(lib_p["controller"], [*ctrl_args, p], repeats, calls),
        "rk4_step_baked_us": 1e6 * per_call(lib_b["rk4_step"], [np.r_[x0, 0.5], 1e-3], repeats, calls),
        "rk4_step_parametric_us": 1e6 * per_call(lib_p["rk4_step"], [np.r_[x0, 0.5], 1e-3, p], repeats, calls),
    }


def measure_loop(cfg: dict, pcfg: dict, rng, cache: Path, n_variants: int) -> dict:
    """3. N variants end to end: one compile + N runs with p vs N builds + N compiles + N runs."""
    variants = [variant(rng) for _ in range(n_variants)]
    start = time.perf_counter()
    system = rt.build(pcfg)
    simulator = Simulator(system, cache_dir=cache / "loop_p", progress=False)
    finals_p = [simulator.run(p=system.parameter_vector(v)).x[-1] for v in variants]
    one_compile = time.perf_counter() - start
    start = time.perf_counter()
    finals_b = [Simulator(rt.build(baked(cfg, v)), cache_dir=cache / "loop_b", progress=False).run().x[-1]
                for v in variants]
    many_compiles = time.perf_counter() - start
    gap = max(float(np.max(np.abs(a - b))) for a, b in zip(finals_p, finals_b))
    return {"one_compile_s": one_compile, "n_compiles_s": many_compiles, "speedup": many_compiles / one_compile,
            "max_final_state_gap": gap}


def render_report(data: dict) -> str:
    return render("parametric.md.j2", {"d": data})


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds per variant")
    parser.add_argument("--variants", type=int, default=None)
    add_report_only(parser)
    args = parser.parse_args(argv)
    name = "parametric_quick" if args.quick else "parametric"
    if not args.report_only:
        n_variants = args.variants or (10 if args.quick else 100)
        repeats = 3 if args.quick else 7
        rng = np.random.default_rng(0)
        cfg = base_config(args.duration)
        pcfg = dict(copy.deepcopy(cfg), parameters=MARKED)
        out: dict = {"machine": platform.platform(), "python": platform.python_version(), "quick": args.quick,
                     "repeats": repeats, "duration_s": args.duration, "variants": n_variants, "marked": MARKED}
        with tempfile.TemporaryDirectory() as tmp:
            cache = Path(tmp)
            out["compile"] = measure_compile(cfg, pcfg, rng, cache, repeats)
            out["per_call"] = measure_per_call(cfg, pcfg, rng, cache, repeats, 2000 if args.quick else 20000)
            out["loop"] = measure_loop(cfg, pcfg, rng, cache, n_variants)
        RESULTS.mkdir(parents=True, exist_ok=True)
        write_json(out, RESULTS / f"{name}.json")
    text = render_report(read_json(RESULTS / f"{name}.json"))
    (RESULTS / f"{name}.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
