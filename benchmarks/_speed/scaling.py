"""Section 5 of speed.py: how the cost grows with the number of region functions (1 ... 64
spheres or boxes) and with the number of steps (and of steps per call into C)."""

from __future__ import annotations

import copy
import shutil
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np
from _harness import round_robin, timed_s
from _numpy_closed_loop import NumpyClosedLoop, compare_with_casadi
from _numpy_closed_loop import rk4_step as numpy_rk4_step

import regiontrack as rt
from regiontrack.simulation import Simulator, rk4_step

from .cloop import PureCLoop
from .common import ROLLOUT_PATH, all_cpus, chunk_caller, load_cfg, say
from .end_to_end import run_once
from .per_step import per_step_us


# --------------------------------------------------------------------------- regions
def fibonacci_directions(n):
    if n == 1:
        return np.zeros((1, 3))
    i = np.arange(n) + 0.5
    polar = np.arccos(1 - 2 * i / n)
    azimuth = np.pi * (1 + 5 ** 0.5) * i
    return np.c_[np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar), np.cos(polar)]


def region_config(kind: str, n: int) -> dict:
    """configs/cube.yaml with its position box replaced by n spheres or n boxes (distinct centres that
    all leave the origin inside, so the intersection has an interior); the attitude box is kept."""
    base = load_cfg("cube")
    cfg = copy.deepcopy(base)
    cfg["name"] = f"scale_{kind}{n}"
    attitude = base["regions"][1]
    dirs = fibonacci_directions(n)
    if kind == "sphere":
        regions = [{"type": "sphere", "radius": 0.4, "kp": 20.0 / n, "coordinates": ["x", "y", "z"],
                    "center": [round(float(v), 6) for v in 0.1 * d], "potential_limit": 0.02} for d in dirs]
    else:
        regions = [{"type": "box", "coordinates": ["x", "y", "z"], "half_widths": [0.3, 0.3, 0.3], "kp": 20.0 / n,
                    "center": [round(float(v), 6) for v in 0.05 * d], "potential_limit": 0.0125} for d in dirs]
    cfg["regions"] = regions + [attitude]
    return cfg


def library_text_kb(path: Path):
    """Size of the machine code (text segment) of a shared library, via binutils' size, or None."""
    if shutil.which("size") is None:
        return None
    proc = subprocess.run(["size", str(path)], capture_output=True, text=True)
    try:
        return int(proc.stdout.splitlines()[1].split()[0]) / 1024
    except (IndexError, ValueError):
        return None


def l1_instruction_cache_kb():
    base = Path("/sys/devices/system/cpu/cpu0/cache")
    for index in sorted(base.glob("index*")) if base.exists() else []:
        try:
            if (index / "level").read_text().strip() == "1" and (index / "type").read_text().strip() == "Instruction":
                return int((index / "size").read_text().strip().rstrip("K"))
        except (OSError, ValueError):
            pass
    return None


def region_tag(kind: str, n: int) -> str:
    """The config column of a region-scaling row in speed.csv (``spheres=8``, ``boxs=8``)."""
    return f"{kind}s={n}"


def _prepare_region_entry(settings, cache, kind, n):
    """Build and compile (-O3 and --fast-build) cube.yaml with n spheres or boxes."""
    cfg = region_config(kind, n)
    start = time.perf_counter()
    system = rt.build(cfg)
    build_s = time.perf_counter() - start
    tmp = Path(tempfile.mkdtemp(prefix="rt-cold-")) if settings.region_cold else None
    sim = Simulator(system, cache_dir=tmp or cache, progress=False)
    with all_cpus():                     # the hot and the cold file compile in parallel
        start = time.perf_counter()
        lib = sim.compile()
        library_s = time.perf_counter() - start
        fast_tmp = Path(tempfile.mkdtemp(prefix="rt-cold-"))
        start = time.perf_counter()
        fast_lib = Simulator(system, cache_dir=fast_tmp, progress=False, fast_build=True).compile()
        fast_library_s = time.perf_counter() - start
    hot, cold = lib.source_path.name, lib.source_path.name.replace(".c", "_cold.c")
    cpu = {"hot": lib.unit_seconds.get(hot), "cold": lib.unit_seconds.get(cold),
           "fast_hot": fast_lib.unit_seconds.get(fast_lib.source_path.name),
           "fast_cold": fast_lib.unit_seconds.get(fast_lib.source_path.name.replace(".c", "_cold.c"))}
    src_kb, text_kb = lib.source_path.stat().st_size / 1024, library_text_kb(lib.path)
    shutil.rmtree(fast_tmp, ignore_errors=True)
    if tmp:
        shutil.rmtree(tmp, ignore_errors=True)   # the library stays mapped
    model = NumpyClosedLoop(cfg)
    check = max(r["worst"] for r in compare_with_casadi(system, model, n_random=2))
    say(f"  {kind:6s} N={n:3d} ({system.n_regions:3d} f_i): build {build_s:.2f} s, library "
        f"{library_s:.2f} s{' (hit)' if lib.cache_hit else ''} (fast build {fast_library_s:.2f} s), "
        f"NumPy check {check:.0e}")
    return {"kind": kind, "n": n, "nf": system.n_regions, "system": system, "lib": lib, "fast_lib": fast_lib,
            "fast_library_s": fast_library_s, "cpu": cpu, "model": model, "build_s": build_s,
            "library_s": library_s, "gcc_s": lib.compile_seconds, "cache_hit": lib.cache_hit,
            "src_kb": src_kb, "text_kb": text_kb,
            "instructions": system.closed_loop.n_instructions(), "check": check}


def _region_tasks(settings, entries):
    n_steps = settings.region_chunks * 1000

    def rollout_task(e, which):
        roll, xt0 = chunk_caller(e[which]["rollout_chunk"]), np.r_[e["system"].x0, 0.0]
        h = e["system"].config.simulation.step

        def run():
            x = xt0
            for _ in range(settings.region_chunks):
                x = roll(x, h)[-1]
            e["finite"] = bool(np.all(np.isfinite(x)))
        return per_step_us(run, n_steps)

    def numpy_task(e):
        model, xt0, h = e["model"], np.r_[e["system"].x0, 0.0], e["system"].config.simulation.step

        def run():
            for _ in range(settings.region_numpy_steps):
                numpy_rk4_step(model, xt0, h)
        return per_step_us(run, settings.region_numpy_steps)

    tasks = {}
    for i, e in enumerate(entries):
        tasks[("rollout", i)] = rollout_task(e, "lib")
        tasks[("rollout_fast", i)] = rollout_task(e, "fast_lib")
        tasks[("numpy", i)] = numpy_task(e)
    return tasks


def region_scaling(settings, rec, cache):
    say("\n== cost vs number of region functions (cube.yaml, position box -> N spheres or N boxes)")
    entries = [_prepare_region_entry(settings, cache, kind, n)     # build and compile everything first ...
               for kind in ("sphere", "box") for n in settings.region_sizes]
    samples = round_robin(_region_tasks(settings, entries), settings.region_reps)   # ... then time them in rounds
    n_steps, k = settings.region_chunks * 1000, settings.region_numpy_steps
    rec.meta["l1i_kb"] = l1_instruction_cache_kb()
    for i, e in enumerate(entries):
        tag = region_tag(e["kind"], e["n"])
        note = f"{e['nf']} region functions"
        rec.add("regions", tag, "rollout", "compiled whole rollout, time per step", "us", samples[("rollout", i)],
                n=n_steps, note=note)
        rec.add("regions", tag, "numpy", "NumPy, time per step (at x0)", "us", samples[("numpy", i)], n=k, note=note)
        rec.add("regions", tag, "build", "rt.build", "s", [e["build_s"]])
        rec.add("regions", tag, "library", "generate + compile + load" + (" (cache hit)" if e["cache_hit"]
                                                                          else " (cold)"), "s", [e["library_s"]])
        rec.add("regions", tag, "gcc", "of which gcc", "s", [e["gcc_s"]])
        rec.add("regions", tag, "check", "NumPy vs closed_loop, max relative error", "1", [e["check"]])
        rec.add("regions", tag, "fast_library", "generate + compile + load, --fast-build (cold)", "s",
                [e["fast_library_s"]])
        rec.add("regions", tag, "rollout_fast", "compiled whole rollout, --fast-build, time per step", "us",
                samples[("rollout_fast", i)], n=n_steps, note=note)
        for part, v in e["cpu"].items():
            if v is not None:
                rec.add("regions", tag, f"cpu_{part}", f"compiler CPU time, {part.replace('_', ' ')} file", "s", [v])
        rec.meta["regions"][tag] = {key: e[key] for key in ("kind", "n", "nf", "src_kb", "text_kb", "instructions",
                                                            "cache_hit", "finite")}
        say(f"  {e['kind']:6s} N={e['n']:3d} ({e['nf']:3d} f_i, {e['instructions']:5d} SX instr.): rollout "
            f"{rec.get('regions', tag, 'rollout'):7.3f} us/step, NumPy {rec.get('regions', tag, 'numpy'):8.0f} us/step"
            + ("" if e["finite"] else "  (NOT FINITE)"))


# --------------------------------------------------------------------------- steps
def _numpy_steps(model, xt0, h, n):
    x = xt0
    for _ in range(n):
        x = numpy_rk4_step(model, x, h)


def _casadi_steps(fn, xt0, h, n):
    x = ca.DM(xt0)
    for _ in range(n):
        x = fn(x, h)


def _rollout_steps(funcs, xt0, h, n):
    """n steps with the largest of the Simulator-style chunks (10, 100 or 1000 steps) that divides n."""
    k = 1000 if n >= 1000 else n
    fn = funcs[k]
    x = xt0
    for _ in range(n // k):
        x = fn(x, h)[-1]


def _wall(fn, *args):
    """A workload: seconds of one call ``fn(*args)`` (no warm-up)."""
    return lambda: timed_s(lambda: fn(*args), 1, warmup=0)


def _steps_tasks(settings, cache, system, lib, h):
    model = NumpyClosedLoop(load_cfg("cube"))
    xt0 = np.r_[system.x0, 0.0]
    step = rk4_step(system.closed_loop, system.nx)
    loop = PureCLoop([step], system.nx + 1, cache, "cube")
    funcs = {k: chunk_caller(lib[name]) for k, name in ((1, "rk4_step"), (10, "rollout_10"), (100, "rollout_100"),
                                                        (1000, "rollout_chunk"), (10000, "rollout_10000"))}

    def per_call_task(k, fn):
        calls = max(1, settings.per_call_total // k)

        def run():
            x = xt0
            for _ in range(calls):
                x = fn(x, h)[-1]
        return per_step_us(run, calls * k)

    def pure_c_task(n):
        def run():
            ns, _ = loop.run(xt0, h, n, int(max(1, min(300, 6e4 / n))))
            return [statistics.median(ns) * n * 1e-9]
        return run

    def run_task(d):
        cfg = load_cfg("cube")
        cfg["simulation"]["duration"] = d
        return lambda: [run_once(cfg, cache)[0]]

    tasks = {("per_call", k): per_call_task(k, fn) for k, fn in funcs.items()}
    for n in settings.steps_grid:
        if n <= settings.steps_numpy_max:
            tasks[("numpy", n)] = _wall(_numpy_steps, model, xt0, h, n)
        if n <= settings.steps_vm_max:
            tasks[("vm", n)] = _wall(_casadi_steps, step, xt0, h, n)
        if n <= settings.steps_external_max:
            tasks[("external", n)] = _wall(_casadi_steps, lib["rk4_step"], xt0, h, n)
        tasks[("rollout", n)] = _wall(_rollout_steps, funcs, xt0, h, n)
        tasks[("pure_c", n)] = pure_c_task(n)
    for d in settings.e2e_durations:
        tasks[("run", int(round(d * 1000)))] = run_task(d)
    return tasks


def steps_scaling(settings, rec, cache, cube_system, cube_lib, h):
    say("\n== cost vs number of steps (tuned cube)")
    samples = round_robin(_steps_tasks(settings, cache, cube_system, cube_lib, h), max(3, settings.reps // 2))
    per_call, totals = {}, {m: {} for m in ("numpy", "vm", "external", "rollout", "pure_c", "run")}
    for (m, n), v in samples.items():
        if m == "per_call":
            per_call[n] = rec.add("steps", "cube", f"per_call_{n}",
                                  f"compiled, {n} steps per call from Python: time per step", "us", v,
                                  n=max(1, settings.per_call_total // n) * n, note=ROLLOUT_PATH)
        else:
            totals[m][n] = rec.add("steps", "cube", f"total_{m}", "total time for n steps", "s", v, n=n)
    say("  per-step cost vs steps per call into C: " + ", ".join(f"{k}: {v:.3f} us" for k, v in per_call.items()))
    for m, d in totals.items():
        say(f"  {m:9s} " + ", ".join(f"{n:g}: {v:.3g} s" for n, v in d.items()))
