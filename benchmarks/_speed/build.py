"""Section 3 of speed.py: code generation + compile of the run's library, cold and cached, in the
same process and in a fresh one."""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

from _harness import timed_s

import regiontrack as rt
from regiontrack.compiled import find_compiler
from regiontrack.simulation import Simulator

from .common import CONFIGS, FLAGS, LABELS, PY, child_json, say

CHILD_CACHED_COMPILE = r"""
import json, sys, time
t0 = time.perf_counter()
import regiontrack as rt
from regiontrack.compiled import compile_functions
from regiontrack.simulation import Simulator
t1 = time.perf_counter()
config, cache = sys.argv[1], sys.argv[2]
system = rt.build(config)
t2 = time.perf_counter()
sim = Simulator(system, cache_dir=cache, progress=False)
funcs = sim.functions()
t3 = time.perf_counter()
lib = sim.compile()
t4 = time.perf_counter()
print("@@" + json.dumps({"imports": t1 - t0, "build": t2 - t1, "functions": t3 - t2, "library": t4 - t3,
                         "generate": lib.generate_seconds, "load": lib.load_seconds, "cache_hit": lib.cache_hit}))
"""


def compiler_peak_rss(source: Path) -> tuple[float, float] | None:
    """(peak RSS in MiB, seconds) of gcc -O3 -fPIC -shared on a generated file, via /usr/bin/time."""
    if not os.path.exists("/usr/bin/time"):
        return None
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        proc = subprocess.run(["/usr/bin/time", "-f", "@@TIME %M", *find_compiler(), *FLAGS, "-fPIC", "-shared",
                               "-o", str(Path(tmp) / "x.so"), str(source), "-lm"], capture_output=True, text=True)
        wall = time.perf_counter() - start
    line = next(x for x in proc.stderr.splitlines() if x.startswith("@@TIME"))
    return int(line.split()[1]) / 1024, wall


def compile_times(settings, rec, cache, name):
    say(f"\n== code generation + compile, {LABELS[name]}")
    system = rt.build(CONFIGS[name])
    reps = settings.cold_reps + 2
    rec.add("compile", name, "build", "rt.build (symbolic closed loop)", "s",
            timed_s(lambda: rt.build(CONFIGS[name]), reps, warmup=0))
    sim = Simulator(system, progress=False)
    rec.add("compile", name, "load_config", "rt.load_config (YAML + validation), part of rt.build", "s",
            timed_s(lambda: rt.load_config(CONFIGS[name]), reps, warmup=0))
    rec.add("compile", name, "functions", "Simulator.functions() (rk4 rollout or cvodes/auto right side + outputs)",
            "s", timed_s(sim.functions, reps, warmup=0))
    tmp_dirs = [Path(tempfile.mkdtemp(prefix="rt-cold-")) for _ in range(settings.cold_reps)]
    src_kb = _cold(settings, rec, name, system, tmp_dirs)
    _cached(settings, rec, name, system, tmp_dirs[-1])
    for tmp in tmp_dirs:
        shutil.rmtree(tmp, ignore_errors=True)
    R = rec.get
    say(f"  cold: generate {R('compile', name, 'cold_generate'):.3f} s + gcc {R('compile', name, 'cold_compile'):.3f}"
        f" s + load {R('compile', name, 'cold_load'):.4f} s = {R('compile', name, 'cold_total'):.3f} s  (source "
        f"{src_kb:.0f} kB)")
    say(f"  cached: same process {R('compile', name, 'cached_total') * 1e3:.1f} ms, fresh process "
        f"{R('compile', name, 'fresh_library') * 1e3:.1f} ms  (rt.build "
        f"{R('compile', name, 'build'):.3f} s, functions {R('compile', name, 'functions'):.3f} s)")


def _cold(settings, rec, name, system, tmp_dirs):
    """Simulator.compile() into fresh caches (the hot and the cold file in parallel); the source's size in kB."""
    cold = {"total": [], "generate": [], "compile": [], "load": []}
    for tmp in tmp_dirs:
        start = time.perf_counter()
        lib = Simulator(system, cache_dir=tmp, progress=False).compile()
        cold["total"].append(time.perf_counter() - start)
        assert not lib.cache_hit
        cold["generate"].append(lib.generate_seconds)
        cold["compile"].append(lib.compile_seconds)
        cold["load"].append(lib.load_seconds)
    src_kb = lib.source_path.stat().st_size / 1024
    so_kb = lib.path.stat().st_size / 1024
    for k, v in cold.items():
        rec.add("compile", name, f"cold_{k}", f"cold compile_functions: {k}", "s", v,
                note=f"fresh temporary cache; source {src_kb:.0f} kB, library {so_kb:.0f} kB")
    if not settings.quick or name == "cube":
        peak = compiler_peak_rss(lib.source_path)
        if peak:
            rec.add("memory", name, "compiler_rss", "peak RSS of gcc -O3 on the run's library (/usr/bin/time %M)",
                    "MiB", [peak[0]])
    return src_kb


def _cached(settings, rec, name, system, warm_dir):
    """Simulator.compile() on a warm cache: in this process (library mapped) and in fresh processes."""
    hits = {"total": [], "generate": [], "load": []}
    for _ in range(settings.cached_reps):
        start = time.perf_counter()
        lib = Simulator(system, cache_dir=warm_dir, progress=False).compile()
        hits["total"].append(time.perf_counter() - start)
        assert lib.cache_hit
        hits["generate"].append(lib.generate_seconds)
        hits["load"].append(lib.load_seconds)
    for k, v in hits.items():
        rec.add("compile", name, f"cached_{k}", f"cached compile_functions, same process: {k}", "s", v)
    fresh = {"library": [], "build": [], "functions": [], "imports": [], "process": []}
    for _ in range(settings.fresh_reps):
        wall, out = child_json([PY, "-c", CHILD_CACHED_COMPILE, str(CONFIGS[name]), str(warm_dir)])
        assert out["cache_hit"]
        for k in ("library", "build", "functions", "imports"):
            fresh[k].append(out[k])
        fresh["process"].append(wall)
    for k, v in fresh.items():
        rec.add("compile", name, f"fresh_{k}", f"cached, fresh process: {k}", "s", v)
