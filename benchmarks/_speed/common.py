"""What the sections of ``benchmarks/speed.py`` share: the configs, the methods and targets, the
settings of a full and a quick run, the recorder of measurements (speed.csv), CPU pinning and the
Simulator's call path into a compiled rollout."""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

from regiontrack.simulation import ZeroCopyCall

HERE = Path(__file__).resolve().parents[1]          # benchmarks/
ROOT = HERE.parent
PY = sys.executable
FLAGS = ["-O3"]                      # the flags of regiontrack.compiled.compile_functions
CONFIGS = {"cube": ROOT / "configs" / "cube.yaml", "paper_cube": ROOT / "configs" / "paper_cube.yaml"}
LABELS = {"cube": "tuned cube (cube.yaml)", "paper_cube": "paper cube (paper_cube.yaml)"}

# Targets of the issue (prototype on a 2-core machine).
TARGETS = {
    "rollout_vs_c": 1.5,
    "speedup_vs_numpy": 1000.0,
    "cold_build_s": 2.0,
    "split_build_s": 3.5,            # issue 17: 64 box regions, same step time
    "fast_build_s": 1.5,             # issue 17: 64 box regions, --fast-build
    "cached_build_s": 0.1,
}

METHODS = [  # key, label, headline?
    ("numpy", "NumPy closed loop + RK4 in Python", True),
    ("vm", "CasADi VM, rk4_step called per step", True),
    ("external", "compiled rk4_step per step (casadi.external)", True),
    ("rollout", "compiled whole rollout (rollout_chunk, 1000 steps/call)", True),
    ("pure_c", "pure C loop over the generated rk4_step", True),
    ("vm_sx", "CasADi VM, rk4_step expanded to SX, per step", False),
    ("external_np", "compiled rk4_step per step, NumPy in/out each step", False),
    ("vm_rollout", "CasADi VM, whole rollout (no C)", False),
]

ROLLOUT_PATH = "ZeroCopyCall (Function.buffer) + copy, as the Simulator does"


class Settings:
    """Repeats and sizes of a full run and of ``--quick``."""

    def __init__(self, quick: bool):
        self.quick = quick
        q = quick
        self.reps = 3 if q else 9               # rounds of the per-step timings
        self.numpy_steps = 100 if q else 1000   # per repeat
        self.vm_steps = 500 if q else 5000
        self.external_steps = 2000 if q else 20000
        self.rollout_seconds = 65               # simulated s per repeat (65 calls of 1000 steps)
        self.c_reps = 6 if q else 27            # C-program repeats in all (65000 steps each)
        self.cold_reps = 1 if q else 3
        self.cached_reps = 5 if q else 20
        self.fresh_reps = 1 if q else 3
        self.e2e_reps = 3 if q else 7
        self.cvodes_reps = 1 if q else 3
        self.region_sizes = [1, 8, 64] if q else [1, 2, 4, 8, 16, 32, 64]
        self.region_cold = not q                # cold compile per size (quick: the persistent cache)
        self.region_chunks = 2 if q else 10     # 1 s chunks per repeat
        self.region_reps = 3 if q else 7
        self.region_numpy_steps = 4 if q else 20
        self.steps_grid = [10, 100, 1000, 10**4, 10**5] + ([] if q else [10**6])
        self.steps_numpy_max = 100 if q else 1000
        self.steps_vm_max = 1000 if q else 10**4
        self.steps_external_max = 10**4 if q else 10**5
        self.per_call_total = 10**4 if q else 4 * 10**4
        self.e2e_durations = [1, 65] if q else [0.1, 1, 10, 65, 650]

    def as_dict(self) -> dict:
        return dict(vars(self))


class Recorder:
    """Every measurement as a row (median, min, max over repeats) for speed.csv; facts that are
    not timings (notes, sizes, machine) go to ``meta`` (speed.json)."""

    def __init__(self):
        self.rows: list[dict] = []
        self.meta: dict = {"notes": {}, "regions": {}, "integrators": {}, "solver": {}}

    def add(self, section, config, item, quantity, unit, samples, n=None, note=""):
        samples = [float(s) for s in np.atleast_1d(samples)]
        row = {"section": section, "config": config, "item": item, "quantity": quantity, "unit": unit,
               "median": statistics.median(samples), "min": min(samples), "max": max(samples),
               "repeats": len(samples), "n": "" if n is None else n, "note": note}
        self.rows.append(row)
        return row["median"]

    def get(self, section, config, item):
        for row in self.rows:
            if row["section"] == section and row["config"] == config and row["item"] == item:
                return row["median"]
        return None


PIN: dict = {"enabled": False, "allowed": set(), "chosen": []}


class all_cpus:
    """Lift the pinning for a block (a build that runs two compilers at once needs both CPUs)."""

    def __enter__(self):
        self.saved = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
        if PIN["enabled"] and self.saved is not None:
            os.sched_setaffinity(0, PIN["allowed"])

    def __exit__(self, *exc):
        if PIN["enabled"] and self.saved is not None:
            os.sched_setaffinity(0, self.saved)


def pin_fastest_cpu(section: str):
    """Pin this process (and the children it starts) to the CPU that runs a short busy loop fastest.

    The machine is shared: one CPU can be much slower than the other for minutes (measured: 0.99 vs
    0.56 us per step for the same C loop).  Pinning keeps the in-process methods and the pure C loop
    (a child process) on the same CPU within a section; re-choosing per section follows the load.
    """
    if not PIN["enabled"]:
        return
    best = None
    for cpu in sorted(PIN["allowed"]):
        os.sched_setaffinity(0, {cpu})
        times = []
        for _ in range(3):
            begin = time.perf_counter()
            sum(i * i for i in range(100_000))
            times.append(time.perf_counter() - begin)
        if best is None or min(times) < best[1]:
            best = (cpu, min(times))
    os.sched_setaffinity(0, {best[0]})
    PIN["chosen"].append((section, best[0]))
    say(f"  [pinned to CPU {best[0]} for {section}]")


def chunk_caller(fn: ca.Function):
    """``call(xt, h) -> XT`` with one row per sample, the way the Simulator calls a rollout chunk
    (``ZeroCopyCall`` + copy)."""
    zero_copy = ZeroCopyCall(fn)

    def call(xt, h):
        return zero_copy(xt, h)[0].copy()
    return call


def say(*args):
    print(*args, flush=True)


def load_cfg(name: str) -> dict:
    """The config file as a dict, read as regiontrack reads it (YAML 1.2 floats: 1.0e5 is a number)."""
    from regiontrack.config_source import read_yaml

    return read_yaml(CONFIGS[name])


def child_json(args, with_time=False, **kw):
    """Run a child that prints one '@@{json}' line; with ``with_time`` (and /usr/bin/time available)
    also its peak RSS as /usr/bin/time reports it (``time_maxrss_kb``)."""
    use_time = with_time and os.path.exists("/usr/bin/time")
    if use_time:
        args = ["/usr/bin/time", "-f", "@@TIME %M", *args]
    start = time.perf_counter()
    proc = subprocess.run(args, capture_output=True, text=True, **kw)
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        raise RuntimeError(f"child failed ({proc.returncode}): {proc.stderr[-2000:]}")
    line = next(x for x in proc.stdout.splitlines() if x.startswith("@@"))
    data = json.loads(line[2:])
    if use_time:
        data["time_maxrss_kb"] = int(next(x for x in proc.stderr.splitlines() if x.startswith("@@TIME")).split()[1])
    return wall, data
