#!/usr/bin/env python
"""What runtime parameters (config ``parameters:``) save and cost, on the host.

Usage::

    .venv/bin/python benchmarks/parametric.py            # 100 variants each way (several minutes of gcc)
    .venv/bin/python benchmarks/parametric.py --quick    # 10 variants each way

Writes ``benchmarks/results/parametric.md`` and ``parametric.json`` (``--quick``: ``parametric_quick.*``).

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
import json
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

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


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds per variant")
    parser.add_argument("--variants", type=int, default=None)
    args = parser.parse_args(argv)
    n_variants = args.variants or (10 if args.quick else 100)
    repeats = 3 if args.quick else 7
    rng = np.random.default_rng(0)
    cfg = base_config(args.duration)
    pcfg = dict(copy.deepcopy(cfg), parameters=MARKED)
    out: dict = {"machine": platform.platform(), "python": platform.python_version(),
                 "duration_s": args.duration, "variants": n_variants, "marked": MARKED}

    with tempfile.TemporaryDirectory() as tmp:
        cache = Path(tmp)
        # 1. compile per variant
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
        out["compile"] = {
            "baked_per_variant_s": statistics.median(baked_compile),
            "parametric_first_s": first.generate_seconds + first.compile_seconds + first.load_seconds,
            "parametric_later_variant_s": statistics.median(second),
        }

        # 2. per-call cost, same numbers baked vs through p
        same = variant(rng)
        sys_b = rt.build(baked(cfg, same))
        sys_p = rt.build(pcfg)
        p = sys_p.parameter_vector(same)
        # the Simulator compiles only what a run calls in C: build the controller and one RK4 step apart
        lib_b = per_call_library(sys_b, cache / "p", "rt_bench_baked")
        lib_p = per_call_library(sys_p, cache / "p", "rt_bench_param")
        x0 = sys_b.x0
        nx = sys_b.nx
        ctrl_args = [0.5, x0[:6], x0[6:12], x0[12:12 + sys_b.n_theta]]
        calls = 2000 if args.quick else 20000
        out["per_call"] = {
            "controller_baked_us": 1e6 * per_call(lib_b["controller"], ctrl_args, repeats, calls),
            "controller_parametric_us": 1e6 * per_call(lib_p["controller"], [*ctrl_args, p], repeats, calls),
            "rk4_step_baked_us": 1e6 * per_call(lib_b["rk4_step"], [np.r_[x0, 0.5], 1e-3], repeats, calls),
            "rk4_step_parametric_us": 1e6 * per_call(lib_p["rk4_step"], [np.r_[x0, 0.5], 1e-3, p], repeats, calls),
        }
        assert nx == sys_p.nx

        # 3. the N-variant loop
        variants = [variant(rng) for _ in range(n_variants)]
        start = time.perf_counter()
        system = rt.build(pcfg)
        simulator = Simulator(system, cache_dir=cache / "loop_p", progress=False)
        finals_p = [simulator.run(p=system.parameter_vector(v)).x[-1] for v in variants]
        one_compile = time.perf_counter() - start
        start = time.perf_counter()
        finals_b = []
        for k, v in enumerate(variants):
            finals_b.append(Simulator(rt.build(baked(cfg, v)), cache_dir=cache / "loop_b",
                                      progress=False).run().x[-1])
        many_compiles = time.perf_counter() - start
        gap = max(float(np.max(np.abs(a - b))) for a, b in zip(finals_p, finals_b))
        out["loop"] = {"one_compile_s": one_compile, "n_compiles_s": many_compiles,
                       "speedup": many_compiles / one_compile, "max_final_state_gap": gap}

    c, pc, lp = out["compile"], out["per_call"], out["loop"]
    lines = [
        "# Runtime parameters: compile saved, per-call cost",
        "",
        f"configs/cube.yaml, {args.duration:g} s per variant (RK4, 1 kHz), marked: `{', '.join(MARKED)}`.",
        f"Medians of {repeats} repeats; {out['machine']}; the machine was shared with other jobs, so absolute",
        "times are noisy: compare the columns of one row (measured side by side).",
        "",
        "| what | baked numbers (today) | runtime parameters | ratio |",
        "|---|---|---|---|",
        f"| build C + compile + load, per variant | {c['baked_per_variant_s']:.3f} s | "
        f"{c['parametric_later_variant_s']:.4f} s (cache hit; first variant {c['parametric_first_s']:.3f} s) | "
        f"{c['baked_per_variant_s'] / c['parametric_later_variant_s']:.0f}x |",
        f"| compiled `controller`, per call | {pc['controller_baked_us']:.2f} us | {pc['controller_parametric_us']:.2f} us | "
        f"{pc['controller_parametric_us'] / pc['controller_baked_us']:.2f} |",
        f"| compiled `rk4_step`, per call | {pc['rk4_step_baked_us']:.2f} us | {pc['rk4_step_parametric_us']:.2f} us | "
        f"{pc['rk4_step_parametric_us'] / pc['rk4_step_baked_us']:.2f} |",
        f"| {n_variants} variants end to end (build, compile, run) | {lp['n_compiles_s']:.1f} s ({n_variants} compiles) | "
        f"{lp['one_compile_s']:.1f} s (one compile) | {lp['speedup']:.1f}x |",
        "",
        f"Largest final-state difference between the two loops: {lp['max_final_state_gap']:.2e}.",
        "",
    ]
    name = "parametric_quick" if args.quick else "parametric"
    results = ROOT / "benchmarks" / "results"
    results.mkdir(parents=True, exist_ok=True)
    (results / f"{name}.md").write_text("\n".join(lines))
    (results / f"{name}.json").write_text(json.dumps(out, indent=2))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
