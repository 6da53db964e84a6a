#!/usr/bin/env python
"""Speed of the regiontrack closed loop: per RK4 step, end to end, compile, memory, scaling.

Usage::

    .venv/bin/python benchmarks/speed.py            # full run, a few minutes
    .venv/bin/python benchmarks/speed.py --quick    # fewer repeats and sizes, under a minute

Writes ``benchmarks/results/speed.md``, ``speed.csv`` and PNG figures (``--quick``:
``speed_quick.*``).  Everything runs in one process (plus the child processes that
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
   Simulator does), and a pure C loop over the generated ``rk4_step`` (C main,
   ``clock_gettime``, same ``-O3``, no Python).  The tuned config is timed on its
   real trajectory (h = 1 ms from x0).  With the paper's gains RK4 diverges at
   any practical step (the run below shows it), so its step is timed with h = 0
   at x0: every step still evaluates the closed loop four times on a finite,
   real state, and the cost of a step does not depend on h (checked on the
   tuned config).
2. The full 65 s run end to end (``regiontrack run --no-plots``: in process with
   a warm cache, cold, and in a fresh process), and the stiff integrator
   (CVODES, the config's own) on the paper-gain config.
3. Code generation + compile time of the run's library, cold and cached.
4. Peak RSS of a run (fresh process, ``getrusage``).
5. How the cost grows with the number of region functions (1 ... 64 spheres or
   boxes) and with the number of steps (and of steps per call into C).
"""

from __future__ import annotations

import argparse
import copy
import csv
import hashlib
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import casadi as ca
import numpy as np
import yaml

import regiontrack as rt
from regiontrack.compiled import compile_functions, find_compiler, generate_source
from regiontrack.experiment import run_experiment
from regiontrack.simulation import Simulator, rk4_step, rollout_function, step_watch

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
from _numpy_closed_loop import NumpyClosedLoop, compare_with_casadi  # noqa: E402
from _numpy_closed_loop import rk4_step as numpy_rk4_step  # noqa: E402

PY = sys.executable
FLAGS = ["-O3"]                      # the flags of regiontrack.compiled.compile_functions
CONFIGS = {"cube": ROOT / "configs" / "cube.yaml", "paper_cube": ROOT / "configs" / "paper_cube.yaml"}
LABELS = {"cube": "tuned cube (cube.yaml)", "paper_cube": "paper cube (paper_cube.yaml)"}

# Targets of the issue (prototype on a 2-core machine).
TARGET_ROLLOUT_VS_C = 1.5
TARGET_SPEEDUP_VS_NUMPY = 1000.0
TARGET_COLD_BUILD_S = 2.0
TARGET_SPLIT_BUILD_S = 3.5           # issue 17: 64 box regions, same step time
TARGET_FAST_BUILD_S = 1.5            # issue 17: 64 box regions, --fast-build
TARGET_CACHED_BUILD_S = 0.1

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


# --------------------------------------------------------------------------- settings
class Settings:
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


# --------------------------------------------------------------------------- records
class Recorder:
    """Every measurement as a row (median, min, max over repeats) for speed.csv."""

    def __init__(self):
        self.rows: list[dict] = []

    def add(self, section, config, item, quantity, unit, samples, n=None, note=""):
        samples = [float(s) for s in np.atleast_1d(samples)]
        row = {"section": section, "config": config, "item": item, "quantity": quantity, "unit": unit,
               "median": statistics.median(samples), "min": min(samples), "max": max(samples),
               "repeats": len(samples), "n": "" if n is None else n, "note": note}
        self.rows.append(row)
        return row["median"]

    def get(self, section, config, item, quantity=None):
        for row in self.rows:
            if row["section"] == section and row["config"] == config and row["item"] == item and (
                    quantity is None or row["quantity"] == quantity):
                return row["median"]
        return None

    def write_csv(self, path: Path):
        with open(path, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(self.rows[0]))
            writer.writeheader()
            for row in self.rows:
                writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})


PIN = {"enabled": False, "allowed": set(), "chosen": []}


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


try:  # the Simulator's zero-copy call path (Function.buffer), where the toolkit has it
    from regiontrack.simulation import ZeroCopyCall
except ImportError:  # pragma: no cover - older toolkit: the Simulator converts the returned DM
    ZeroCopyCall = None


def chunk_caller(fn: ca.Function):
    """``call(xt, h) -> XT`` with one row per sample, the way the Simulator calls a rollout chunk
    (``ZeroCopyCall`` + copy if available, else ``np.array(fn(xt, h)).T``)."""
    if ZeroCopyCall is not None:
        zero_copy = ZeroCopyCall(fn)

        def call(xt, h):
            return zero_copy(xt, h)[0].copy()
    else:
        def call(xt, h):
            return np.atleast_2d(np.array(fn(xt, h)).T)
    return call


ROLLOUT_PATH = ("ZeroCopyCall (Function.buffer) + copy, as the Simulator does" if ZeroCopyCall is not None
                else "np.array(returned DM), as the Simulator does")


def say(*args):
    print(*args, flush=True)


def timed(fn, reps, warmup=1):
    """Wall seconds of ``reps`` calls of fn (after ``warmup`` untimed calls)."""
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(reps):
        start = time.perf_counter()
        fn()
        out.append(time.perf_counter() - start)
    return out


def load_cfg(name: str) -> dict:
    """The config file as a dict, read as regiontrack reads it (YAML 1.2 floats: 1.0e5 is a number)."""
    from regiontrack.config_source import read_yaml

    return read_yaml(CONFIGS[name])


# --------------------------------------------------------------------------- pure C loop
C_MAIN = r"""
/* Pure C loop over a generated function (rk4_step, or rollout_chunk): no Python.  Reads [x; t] from
   stdin, prints ns per RK4 step for each repeat (after one untimed warm-up) and the final state. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
typedef double casadi_real;
typedef long long int casadi_int;
int @ENTRY@(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
int @ENTRY@_work(casadi_int* sz_arg, casadi_int* sz_res, casadi_int* sz_iw, casadi_int* sz_w);
#define NXT @NXT@            /* length of [x; t] */
#define STEPS_PER_CALL @SPC@ /* RK4 steps per call of @ENTRY@ */
#define OUT_COLS @COLS@      /* columns of its output; the last one is the next [x; t] */
static double now_ns(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}
int main(int argc, char** argv) {
  if (argc < 4) { fprintf(stderr, "usage: %s h steps repeats < xt0\n", argv[0]); return 2; }
  double h = atof(argv[1]);
  long n = atol(argv[2]) / STEPS_PER_CALL;
  int reps = atoi(argv[3]);
  double x0[NXT];
  for (int i = 0; i < NXT; i++)
    if (scanf("%lf", &x0[i]) != 1) { fprintf(stderr, "need %d numbers on stdin\n", NXT); return 2; }
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  @ENTRY@_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  const casadi_real** arg = malloc(sizeof(casadi_real*) * (sz_arg + 2));
  casadi_real** res = malloc(sizeof(casadi_real*) * (sz_res + 1));
  casadi_int* iw = malloc(sizeof(casadi_int) * (sz_iw + 1));
  casadi_real* w = malloc(sizeof(casadi_real) * (sz_w + 1));
  static double a[NXT * OUT_COLS], b[NXT * OUT_COLS];
  double *cur = a, *next = b;
  for (int r = 0; r <= reps; r++) {
    memcpy(a, x0, sizeof x0);
    cur = a; next = b;
    double t0 = now_ns();
    for (long k = 0; k < n; k++) {
      arg[0] = cur; arg[1] = &h; res[0] = next;
      if (@ENTRY@(arg, res, iw, w, 0)) { fprintf(stderr, "@ENTRY@ failed\n"); return 1; }
#if OUT_COLS == 1
      double* tmp = cur; cur = next; next = tmp;   /* the output is the next state */
#else
      memcpy(cur, next + NXT * (OUT_COLS - 1), NXT * sizeof(double));
#endif
    }
    double t1 = now_ns();
    if (r > 0) printf("ns_per_step %.6f\n", (t1 - t0) / (double)(n * STEPS_PER_CALL));
  }
  printf("x");
  for (int i = 0; i < NXT; i++) printf(" %.17g", cur[i]);
  printf("\n");
  return 0;
}
"""


class PureCLoop:
    """Generated C of ``functions`` plus a C main that calls ``entry`` in a loop, compiled with the
    library's flags into an executable."""

    def __init__(self, functions, nxt: int, cache: Path, tag: str, entry="rk4_step", steps_per_call=1,
                 out_cols=1, shared=False):
        source = generate_source(list(functions), "rkloop")
        main = (C_MAIN.replace("@ENTRY@", entry).replace("@NXT@", str(nxt)).replace("@SPC@", str(steps_per_call))
                .replace("@COLS@", str(out_cols)))
        self.steps_per_call = steps_per_call
        compiler = find_compiler()
        key = hashlib.sha256(json.dumps([source, main, compiler, FLAGS, shared]).encode()).hexdigest()[:16]
        self.dir = cache / f"cloop-{tag}-{entry}{'-so' if shared else ''}-{key}"
        self.exe = self.dir / "cloop"
        self.compile_seconds = 0.0
        self.cached = self.exe.exists()
        if not self.cached:
            self.dir.mkdir(parents=True, exist_ok=True)
            (self.dir / "rkloop.c").write_text(source)
            (self.dir / "main.c").write_text(main)
            start = time.perf_counter()
            tmp = self.dir / "cloop.tmp"
            if shared:  # the generated code as compile_functions builds it: -fPIC -shared, then linked
                subprocess.run([*compiler, *FLAGS, "-fPIC", "-shared", "-o", str(self.dir / "librkloop.so"),
                                str(self.dir / "rkloop.c"), "-lm"], check=True, capture_output=True, text=True)
                subprocess.run([*compiler, *FLAGS, "-o", str(tmp), str(self.dir / "main.c"), f"-L{self.dir}",
                                "-lrkloop", f"-Wl,-rpath,{self.dir}", "-lm"], check=True, capture_output=True,
                               text=True)
            else:
                subprocess.run([*compiler, *FLAGS, "-o", str(tmp), str(self.dir / "main.c"),
                                str(self.dir / "rkloop.c"), "-lm"], check=True, capture_output=True, text=True)
            os.replace(tmp, self.exe)
            self.compile_seconds = time.perf_counter() - start

    def run(self, xt0, h, steps, reps):
        """(ns per step of each repeat, final [x; t])."""
        assert steps % self.steps_per_call == 0
        stdin = " ".join(repr(float(v)) for v in xt0)
        out = subprocess.run([str(self.exe), repr(float(h)), str(int(steps)), str(int(reps))], input=stdin,
                             capture_output=True, text=True, check=True).stdout.split("\n")
        ns = [float(line.split()[1]) for line in out if line.startswith("ns_per_step")]
        final = np.array([float(v) for v in next(line for line in out if line.startswith("x ")).split()[1:]])
        return ns, final


# --------------------------------------------------------------------------- section 1: per step
def per_step(settings, rec, cache, name, notes):
    cfg = load_cfg(name)
    system = rt.build(cfg)
    model = NumpyClosedLoop(cfg)
    nx = system.nx
    step = rk4_step(system.closed_loop, nx)
    sps = 10                                   # steps per output sample (output_step / step)
    chunk_fn = rollout_function(step, sps, 100, "rollout_chunk")
    # the rollout as the Simulator compiles it: the sanity checks after every step, inside the loop
    watched_fn = rollout_function(step, sps, 100, "rollout_chunk_watched",
                                  watch=step_watch(nx, system.config.simulation.sanity.max_speed))
    funcs = [step, chunk_fn, watched_fn]
    if name == "cube":                         # steps per call into C, for section 5
        funcs += [rollout_function(step, sps, 1, "rollout_10"), rollout_function(step, sps, 10, "rollout_100"),
                  rollout_function(step, sps, 1000, "rollout_10000")]
    lib = compile_functions(funcs, f"bench_{name}", cache_dir=cache)
    xt0 = np.r_[system.x0, 0.0]
    if name == "cube":
        h = float(cfg["simulation"]["step"])
        where = "real trajectory, h = 1 ms from x0"
    else:
        h = 0.0
        where = "h = 0 at x0 (RK4 diverges with the paper's gains); four closed-loop evaluations per step"
    notes[name] = where
    say(f"\n== per-step cost, {LABELS[name]} ({where})")

    # NumPy vs system.closed_loop, then NumPy timing
    rows = compare_with_casadi(system, model, n_random=6)
    worst = max(r["worst"] for r in rows)
    rec.add("check", name, "numpy_vs_casadi", "max relative error", "1", [worst], n=len(rows),
            note="closed loop and v_r' at x0 and 6 random states; all three potential branches")
    say(f"  check: NumPy closed loop (hand-derived v_r', eq. 12) vs system.closed_loop at {len(rows)} states:"
        f" worst relative error {worst:.1e}  {'OK' if worst < 1e-8 else 'FAILED'}")
    for r in rows:
        say("    t = %6.2f  " % r["t"] + "  ".join(f"{k} {v:.1e}" for k, v in r["errors"].items())
            + f"   f_i inside/quadratic/linear {r['branches']}")
    if worst > 1e-8:
        raise SystemExit("the NumPy baseline disagrees with system.closed_loop")

    # the trajectory (C rollout) and, for the tuned config, NumPy along it
    roll = lib["rollout_chunk"]
    traj = [xt0]
    xt = xt0.copy()
    for _ in range(settings.rollout_seconds):
        xt = np.array(roll(xt, h))[:, -1]
        traj.append(xt)
    if not np.all(np.isfinite(xt)):
        raise SystemExit(f"{name}: the rollout is not finite")
    if name == "cube":
        starts = [traj[k] for k in (0, 13, 26, 39, 52)]   # NumPy: 5 segments spread over the 65 s run
    else:
        starts = [xt0]
    per_segment = max(1, settings.numpy_steps // len(starts))

    # NumPy agrees with C along the way
    x_np = xt0
    x_ca = ca.DM(xt0)
    for _ in range(50):
        x_np = numpy_rk4_step(model, x_np, h)
        x_ca = lib["rk4_step"](x_ca, h)
    drift = float(np.max(np.abs(x_np - np.array(x_ca).ravel()) / (1 + np.abs(x_np))))
    rec.add("check", name, "numpy_vs_c_50_steps", "max relative difference", "1", [drift], n=50)
    say(f"  check: 50 RK4 steps, NumPy vs compiled rk4_step: max difference {drift:.1e}")

    if name == "cube":
        numpy_anatomy(rec, model, system.x0)
    n_np = per_segment * len(starts)
    n_roll = settings.rollout_seconds * 1000
    ext = lib["rk4_step"]
    step_sx = step.expand()
    vm_roll = rollout_function(step, sps, 100, "vm_rollout")
    loop = PureCLoop([step], nx + 1, cache, name)
    if loop.compile_seconds:
        rec.add("compile", name, "pure_c_loop", "gcc -O3 main.c + generated rk4_step", "s", [loop.compile_seconds])
    loop_chunk = PureCLoop([step, chunk_fn], nx + 1, cache, name, entry="rollout_chunk", steps_per_call=1000,
                           out_cols=100)
    loop_chunk_so = PureCLoop([step, chunk_fn], nx + 1, cache, name, entry="rollout_chunk", steps_per_call=1000,
                              out_cols=100, shared=True)
    chunk_starts = traj[:-1]                   # the 65 chunk start states of the trajectory

    # each workload returns a list of microseconds per step
    def numpy_run():
        begin = time.perf_counter()
        for s0 in starts:
            x = s0
            for _ in range(per_segment):
                x = numpy_rk4_step(model, x, h)
        return [(time.perf_counter() - begin) / n_np * 1e6]

    def numpy_at(x0, h_):
        def run():
            begin = time.perf_counter()
            for _ in range(settings.numpy_steps):
                numpy_rk4_step(model, x0, h_)
            return [(time.perf_counter() - begin) / settings.numpy_steps * 1e6]
        return run

    def casadi_loop(fn, n, carry_numpy=False):
        def run():
            begin = time.perf_counter()
            if carry_numpy:
                x = xt0
                for _ in range(n):
                    x = np.array(fn(x, h)).ravel()
            else:
                x = ca.DM(xt0)
                for _ in range(n):
                    x = fn(x, h)
            return [(time.perf_counter() - begin) / n * 1e6]
        return run

    sim_call = chunk_caller(roll)

    watched_call = chunk_caller(lib["rollout_chunk_watched"])

    def rollout_run(h_=h, times=2, call=sim_call):
        out = []
        for _ in range(times):
            begin = time.perf_counter()
            x = xt0
            for _ in range(settings.rollout_seconds):
                x = call(x, h_)[-1]
            out.append((time.perf_counter() - begin) / n_roll * 1e6)
        return out

    def rollout_np_run():
        begin = time.perf_counter()
        x = xt0
        for _ in range(settings.rollout_seconds):
            x = np.array(roll(x, h))[:, -1]
        return [(time.perf_counter() - begin) / n_roll * 1e6]

    def vm_rollout_run():
        begin = time.perf_counter()
        vm_roll(xt0, h)
        return [(time.perf_counter() - begin) / 1000 * 1e6]

    def pure_c_run(h_=h, program=loop):
        ns, _ = program.run(xt0, h_, n_roll, max(1, settings.c_reps // settings.reps))
        return [v / 1000 for v in ns]

    def rollout_call_only():
        begin = time.perf_counter()
        for x in chunk_starts:
            roll(x, h)                          # the output stays a casadi.DM
        return [(time.perf_counter() - begin) / n_roll * 1e6]

    workloads = {  # key: (section, function, n, note)
        "numpy": ("per_step", numpy_run, n_np,
                  "5 segments spread over the 65 s trajectory" if name == "cube" else "at x0"),
        "vm": ("per_step", casadi_loop(step, settings.vm_steps), settings.vm_steps,
               "MX rk4_step (4 calls of the SX closed_loop), DM state carried"),
        "vm_sx": ("per_step", casadi_loop(step_sx, settings.vm_steps), settings.vm_steps,
                  "rk4_step.expand(): one SX function"),
        "external": ("per_step", casadi_loop(ext, settings.external_steps), settings.external_steps,
                     "DM state carried from call to call"),
        "external_np": ("per_step", casadi_loop(ext, settings.external_steps // 4, carry_numpy=True),
                        settings.external_steps // 4, "np.array(f(x, h)).ravel() each step"),
        "rollout": ("per_step", rollout_run, n_roll,
                    f"65 calls of 1000 steps (the Simulator's chunk) through {ROLLOUT_PATH}"),
        "rollout_watched": ("per_step_extra", lambda: rollout_run(call=watched_call), n_roll,
                            "the same rollout with the per-step sanity checks (step_watch), as the Simulator "
                            "compiles it"),
        "rollout_np": ("per_step_extra", rollout_np_run, n_roll,
                       "65 calls, output returned as a DM and converted with np.array (the earlier Simulator)"),
        "vm_rollout": ("per_step", vm_rollout_run, 1000, "the same rollout function run by the CasADi VM"),
        "pure_c": ("per_step", pure_c_run, n_roll, f"{n_roll} steps per repeat, clock_gettime, no Python"),
        "pure_c_rollout": ("per_step_extra", lambda: pure_c_run(program=loop_chunk), n_roll,
                           "C main calling the generated rollout_chunk 65 times (no Python)"),
        "pure_c_rollout_so": ("per_step_extra", lambda: pure_c_run(program=loop_chunk_so), n_roll,
                              "the same, with the generated code built as compile_functions builds it "
                              "(-O3 -fPIC -shared) and linked"),
        "rollout_call_only": ("per_step_extra", rollout_call_only, n_roll,
                              "rollout_chunk from Python on the 65 chunk start states, output left as a DM"),
    }
    if name == "cube":  # NumPy's cost depends on how many f_i are active (at x0 all six are); the h = 0 protocol
        workloads["numpy_x0"] = ("per_step_extra", numpy_at(xt0, 0.0), settings.numpy_steps,
                                 "NumPy at x0 (h = 0): all six f_i active")
        workloads["pure_c_h0"] = ("per_step_extra", lambda: pure_c_run(0.0), n_roll,
                                  "pure C loop with h = 0 at x0 (the paper-config protocol)")
        workloads["rollout_h0"] = ("per_step_extra", lambda: rollout_run(0.0), n_roll,
                                   "whole rollout with h = 0 at x0")
    else:
        x_in = np.r_[model.reference(0.0)[0], np.zeros(6), system.theta_hat0, 0.0]
        workloads["numpy_inside"] = ("per_step_extra", numpy_at(x_in, 0.0), settings.numpy_steps,
                                     "NumPy at a state inside all regions (eta = eta_o, v = 0): no active f_i")
    # round robin: every repeat times every method once, so that a change in the machine's load
    # (other jobs share it) hits all methods alike
    samples = {k: [] for k in workloads}
    for _, fn, _, _ in workloads.values():
        fn()                                   # warm-up
    for _ in range(settings.reps):
        for key, (_, fn, _, _) in workloads.items():
            samples[key] += fn()
    for key, (section, _, n, note) in workloads.items():
        rec.add(section, name, key, "time per step", "us", samples[key], n=n, note=note)

    _, final = loop.run(xt0, h, n_roll, 1)
    _, final_chunk = loop_chunk.run(xt0, h, n_roll, 1)
    _, final_so = loop_chunk_so.run(xt0, h, n_roll, 1)
    diff = float(max(np.max(np.abs(f - traj[-1]) / (1 + np.abs(traj[-1]))) for f in (final, final_chunk, final_so)))
    rec.add("check", name, "pure_c_vs_rollout", "max relative difference of the final state", "1", [diff],
            n=n_roll)
    say(f"  check: pure C loop vs rollout_chunk after {n_roll} steps: max difference {diff:.1e}")
    for key, label, _ in METHODS:
        v = rec.get("per_step", name, key)
        say(f"  {label:60s} {v:10.3f} us/step")
    return system, lib, traj, h


def numpy_anatomy(rec, model, x):
    """Where the NumPy closed loop spends its time: one evaluation, Python calls per evaluation, the
    cost of a few of the small-array NumPy calls it makes."""
    import cProfile
    import pstats
    import timeit

    n = 300
    rec.add("numpy_anatomy", "cube", "evaluation", "one closed-loop evaluation at x0", "us",
            [t / n * 1e6 for t in timed(lambda: [model(0.0, x) for _ in range(n)], 3)])
    prof = cProfile.Profile()
    prof.enable()
    for _ in range(50):
        model(0.0, x)
    prof.disable()
    rec.add("numpy_anatomy", "cube", "calls", "Python-level function calls per evaluation (cProfile)", "1",
            [pstats.Stats(prof).total_calls / 50])
    a3, b3, m6, v6 = np.random.rand(3), np.random.rand(3), np.random.rand(6, 6), np.random.rand(6)
    for item, fn in (("cross", lambda: np.cross(a3, b3)), ("matvec", lambda: m6 @ v6),
                     ("array3x3", lambda: np.array([[1.0, 2, 3], [4, 5, 6], [7, 8, 9]])),
                     ("sin", lambda: np.sin(0.3))):
        rec.add("numpy_anatomy", "cube", item, f"one {item} call", "us",
                [t / 2000 * 1e6 for t in timeit.repeat(fn, number=2000, repeat=5)])


# --------------------------------------------------------------------------- section 2: compile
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
    rec.add("compile", name, "build", "rt.build (symbolic closed loop)", "s",
            timed(lambda: rt.build(CONFIGS[name]), settings.cold_reps + 2, warmup=0))
    sim = Simulator(system, progress=False)
    rec.add("compile", name, "load_config", "rt.load_config (YAML + validation), part of rt.build", "s",
            timed(lambda: rt.load_config(CONFIGS[name]), settings.cold_reps + 2, warmup=0))
    rec.add("compile", name, "functions", "Simulator.functions() (rk4 rollout or cvodes/auto right side + outputs)", "s",
            timed(sim.functions, settings.cold_reps + 2, warmup=0))
    cold = {"total": [], "generate": [], "compile": [], "load": []}
    tmp_dirs = []
    for _ in range(settings.cold_reps):
        tmp = Path(tempfile.mkdtemp(prefix="rt-cold-"))
        tmp_dirs.append(tmp)
        start = time.perf_counter()
        lib = Simulator(system, cache_dir=tmp, progress=False).compile()   # hot and cold files in parallel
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
    warm_dir = tmp_dirs[-1]
    if not settings.quick or name == "cube":
        peak = compiler_peak_rss(lib.source_path)
        if peak:
            rec.add("memory", name, "compiler_rss", "peak RSS of gcc -O3 on the run's library (/usr/bin/time %M)",
                    "MiB", [peak[0]])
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
    for tmp in tmp_dirs:
        shutil.rmtree(tmp, ignore_errors=True)
    say(f"  cold: generate {rec.get('compile', name, 'cold_generate'):.3f} s + gcc "
        f"{rec.get('compile', name, 'cold_compile'):.3f} s + load {rec.get('compile', name, 'cold_load'):.4f} s "
        f"= {rec.get('compile', name, 'cold_total'):.3f} s  (source {src_kb:.0f} kB)")
    say(f"  cached: same process {rec.get('compile', name, 'cached_total') * 1e3:.1f} ms, fresh process "
        f"{rec.get('compile', name, 'fresh_library') * 1e3:.1f} ms  (rt.build "
        f"{rec.get('compile', name, 'build'):.3f} s, functions {rec.get('compile', name, 'functions'):.3f} s)")


# --------------------------------------------------------------------------- section 3-4: end to end, RSS
CHILD_RUN = r"""
import json, resource, sys, time
t0 = time.perf_counter()
mode = sys.argv[1]
out = {}
if mode == "imports":
    import casadi, numpy, scipy.optimize, yaml
    import regiontrack, regiontrack.cli, regiontrack.experiment
else:
    from regiontrack.cli import main
    t1 = time.perf_counter()
    rc = main(["run", sys.argv[2], "--no-plots", "--quiet", "--out", sys.argv[3], "--cache-dir", sys.argv[4]])
    out.update(rc=rc, imports=t1 - t0, run=time.perf_counter() - t1)
    with open(sys.argv[3] + "/metrics.json") as fh:
        out["wall_time_s"] = json.load(fh).get("wall_time_s")
# VmHWM: the peak RSS of this process image (getrusage's ru_maxrss would also count the RSS of
# the benchmark process this child was forked from, which Linux keeps across execve)
with open("/proc/self/status") as fh:
    out["vmhwm_kb"] = next(int(line.split()[1]) for line in fh if line.startswith("VmHWM"))
print("@@" + json.dumps(out))
"""



TIMING_KEYS = ["build", "generate", "compile", "load", "simulate", "outputs"]


def end_to_end(settings, rec, cache, name, reps, label_extra=""):
    """run_experiment(config, plots=False) in process, warm cache: wall and breakdown."""
    cfg = CONFIGS[name]
    Simulator(rt.build(cfg), cache_dir=cache, progress=False).compile()   # warm the cache
    walls, parts, status = [], {k: [] for k in TIMING_KEYS + ["other"]}, None
    for _ in range(reps):
        out = Path(tempfile.mkdtemp(prefix="rt-e2e-"))
        start = time.perf_counter()
        res = run_experiment(cfg, out, plots=False, cache_dir=cache, progress=False)
        wall = time.perf_counter() - start
        shutil.rmtree(out, ignore_errors=True)
        walls.append(wall)
        tm = res.results.timings
        for k in TIMING_KEYS:
            parts[k].append(tm.get(k, 0.0))
        parts["other"].append(wall - sum(tm.get(k, 0.0) for k in TIMING_KEYS))
        status = res.results.status
    integrator = res.config.simulation.integrator
    from regiontrack.metrics import compute_metrics
    tmp = Path(tempfile.mkdtemp(prefix="rt-save-"))
    parts["save"] = timed(lambda: res.results.save(tmp / "results.npz"), reps, warmup=0)
    parts["metrics"] = timed(lambda: compute_metrics(res.config, res.results), reps, warmup=0)
    shutil.rmtree(tmp, ignore_errors=True)
    rec.add("end_to_end", name, "in_process_warm", f"run_experiment(plots=False), {integrator}, warm cache", "s",
            walls, note=f"status {status}; 65 s simulated" + label_extra)
    for k, v in parts.items():
        rec.add("end_to_end", name, f"part_{k}", f"of which {k}" + (" (timed separately on the same results)"
                                                                   if k in ("save", "metrics") else ""), "s", v)
    say(f"  {name} ({integrator}) end to end, warm cache, in process: {statistics.median(walls):.3f} s "
        f"[simulate {statistics.median(parts['simulate']):.3f} s, outputs {statistics.median(parts['outputs']):.3f}"
        f" s, build {statistics.median(parts['build']):.3f} s, other {statistics.median(parts['other']):.3f} s]"
        f" status {status}")
    return res


def fresh_process_run(rec, cache, name, config_path, reps, section="end_to_end", item="fresh_process"):
    walls, rss, rss_time, inner = [], [], [], []
    for _ in range(reps):
        out = tempfile.mkdtemp(prefix="rt-fresh-")
        wall, data = child_json([PY, "-c", CHILD_RUN, "run", str(config_path), out, str(cache)], with_time=True)
        shutil.rmtree(out, ignore_errors=True)
        walls.append(wall)
        rss.append(data["vmhwm_kb"] / 1024)
        if "time_maxrss_kb" in data:
            rss_time.append(data["time_maxrss_kb"] / 1024)
        inner.append(data["imports"])
    rec.add(section, name, item, "`regiontrack run --no-plots` in a fresh process (interpreter start to exit)",
            "s", walls)
    rec.add(section, name, item + "_imports", "of which importing regiontrack.cli", "s", inner)
    rec.add("memory", name, item + "_rss", "peak RSS of the run's process (VmHWM)", "MiB", rss)
    if rss_time:
        rec.add("memory", name, item + "_rss_time", "peak RSS of the run's process (/usr/bin/time %M)", "MiB",
                rss_time)
    return statistics.median(walls), statistics.median(rss)


def cvodes_counts(cfg, cache) -> dict:
    """CVODES work over a whole run: steps and right-hand-side evaluations summed over the chunks
    (the Simulator's own chunk stepper; ``integrator.stats()`` reports the last call)."""
    system = rt.build(cfg)
    sim = Simulator(system, cache_dir=cache, progress=False)
    stepper = sim._cvodes_chunk(sim.compile())
    xt = np.r_[system.x0, 0.0]
    total = {"nsteps": 0, "nfevals": 0, "nlinsetups": 0}
    duration = system.config.simulation.duration
    while xt[-1] < duration - 1e-9:
        xt = stepper(xt)[-1]
        stats = sim.integrator.stats()
        for key in total:
            total[key] += int(stats.get(key, 0))
    return total


def end_to_end_section(settings, rec, cache, notes):
    say("\n== end to end (regiontrack run --no-plots)")
    res_rk4 = end_to_end(settings, rec, cache, "cube", settings.e2e_reps)
    end_to_end(settings, rec, cache, "paper_cube", settings.cvodes_reps,
               label_extra=f"; integrator {load_cfg('paper_cube')['simulation']['integrator']}")
    # cold: a fresh cache, in process
    for name in (["cube"] if settings.quick else ["cube", "paper_cube"]):
        walls = []
        for _ in range(1 if settings.quick else 2):
            tmp = Path(tempfile.mkdtemp(prefix="rt-cold-"))
            out = Path(tempfile.mkdtemp(prefix="rt-e2e-"))
            start = time.perf_counter()
            res = run_experiment(CONFIGS[name], out, plots=False, cache_dir=tmp, progress=False)
            walls.append(time.perf_counter() - start)
            assert not res.results.timings["cache_hit"]
            shutil.rmtree(tmp, ignore_errors=True)
            shutil.rmtree(out, ignore_errors=True)
        rec.add("end_to_end", name, "in_process_cold", "run_experiment(plots=False), cold cache (compiles)", "s",
                walls)
        say(f"  {name} end to end, cold cache, in process: {statistics.median(walls):.3f} s")
    # fresh processes (also the peak RSS)
    for name in ("cube", "paper_cube"):
        wall, rss = fresh_process_run(rec, cache, name, CONFIGS[name], settings.fresh_reps)
        say(f"  {name} end to end, fresh process, warm cache: {wall:.3f} s, peak RSS {rss:.0f} MiB")
    if not settings.quick:   # cold, fresh process (gcc runs as a child, measured in the compile section)
        tmp = Path(tempfile.mkdtemp(prefix="rt-cold-"))
        wall, rss = fresh_process_run(rec, tmp, "cube", CONFIGS["cube"], 1, item="fresh_process_cold")
        shutil.rmtree(tmp, ignore_errors=True)
        say(f"  cube end to end, fresh process, cold cache: {wall:.3f} s, peak RSS {rss:.0f} MiB")
    wall, data = child_json([PY, "-c", CHILD_RUN, "imports"], with_time=True)
    rec.add("memory", "-", "imports_rss", "peak RSS of a process that only imports regiontrack, casadi, numpy,"
            " scipy (VmHWM)", "MiB", [data["vmhwm_kb"] / 1024])
    rec.add("end_to_end", "-", "imports", "Python start + imports only (fresh process)", "s", [wall])
    # the paper gains with RK4: diverges (why the paper config uses CVODES)
    cfg = load_cfg("paper_cube")
    cfg["name"] = "paper_cube_rk4"
    cfg["simulation"].update(integrator="rk4", step=1e-3)
    out = Path(tempfile.mkdtemp(prefix="rt-e2e-"))
    start = time.perf_counter()
    res = run_experiment(cfg, out, plots=False, cache_dir=cache, progress=False)
    wall = time.perf_counter() - start
    shutil.rmtree(out, ignore_errors=True)
    notes["paper_rk4"] = f"{res.results.status}: {res.results.message}"
    rec.add("end_to_end", "paper_cube", "rk4_attempt", "paper gains with RK4 at 1 kHz (run until it stops)", "s",
            [wall], note=notes["paper_rk4"][:160])
    say(f"  paper gains with RK4 at 1 kHz: {notes['paper_rk4'][:120]}")
    try:
        counts = cvodes_counts(CONFIGS["paper_cube"], cache)
        for key, value in counts.items():
            rec.add("cvodes", "paper_cube", key, f"CVODES {key} over the 65 s run", "1", [value])
        say(f"  CVODES on the paper gains: {counts['nsteps']} steps, {counts['nfevals']} right-hand-side evaluations")
    except Exception as exc:  # pragma: no cover - private API of the Simulator changed
        say(f"  (CVODES step counts unavailable: {exc})")
    if not settings.quick:  # the tuned config with the stiff integrator, for comparison
        cfg = load_cfg("cube")
        cfg["name"] = "cube_cvodes"
        cfg["simulation"].update(integrator="cvodes", rtol=1e-8, atol=1e-8)
        cfg["simulation"].pop("step")
        walls, sims = [], []
        for i in range(3):
            out = Path(tempfile.mkdtemp(prefix="rt-e2e-"))
            start = time.perf_counter()
            res = run_experiment(cfg, out, plots=False, cache_dir=cache, progress=False)
            if i:  # the first run may compile
                walls.append(time.perf_counter() - start)
                sims.append(res.results.timings["simulate"])
            shutil.rmtree(out, ignore_errors=True)
        rec.add("end_to_end", "cube", "cvodes_warm", "tuned config with CVODES (rtol = atol = 1e-8), warm", "s",
                walls, note=f"status {res.results.status}")
        rec.add("end_to_end", "cube", "cvodes_simulate", "of which simulate", "s", sims)
        a, b = res.results, res_rk4.results
        n = min(len(a.t), len(b.t))
        diff = float(np.max(np.abs(a.eta[:n] - b.eta[:n])))
        rec.add("check", "cube", "cvodes_vs_rk4", "max |eta_cvodes - eta_rk4| over the run", "m or rad", [diff], n=n)
        say(f"  check: CVODES vs RK4 trajectories of the tuned config: max |d eta| = {diff:.1e}")
        try:
            counts = cvodes_counts(cfg, cache)
            for key, value in counts.items():
                rec.add("cvodes", "cube", key, f"CVODES {key} over the 65 s run (tuned config)", "1", [value])
        except Exception as exc:  # pragma: no cover
            say(f"  (CVODES step counts unavailable: {exc})")
        say(f"  tuned config with CVODES: {statistics.median(walls):.3f} s (simulate {statistics.median(sims):.3f} s)")


# --------------------------------------------------------------------------- section 5a: regions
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


def round_robin(tasks: dict, rounds: int, warmup=True):
    """Time every task once per round (tasks: key -> function returning a list of samples)."""
    samples = {k: [] for k in tasks}
    if warmup:
        for fn in tasks.values():
            fn()
    for _ in range(rounds):
        for key, fn in tasks.items():
            samples[key] += fn()
    return samples


def region_scaling(settings, rec, cache):
    say("\n== cost vs number of region functions (cube.yaml, position box -> N spheres or N boxes)")
    entries = []
    for kind in ("sphere", "box"):          # build and compile everything first ...
        for n in settings.region_sizes:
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
            src_kb = lib.source_path.stat().st_size / 1024
            text_kb = library_text_kb(lib.path)
            cpu = {"hot": lib.unit_seconds.get(lib.source_path.name), "cold": lib.unit_seconds.get(
                lib.source_path.name.replace(".c", "_cold.c")),
                   "fast_hot": fast_lib.unit_seconds.get(fast_lib.source_path.name),
                   "fast_cold": fast_lib.unit_seconds.get(fast_lib.source_path.name.replace(".c", "_cold.c"))}
            shutil.rmtree(fast_tmp, ignore_errors=True)
            if tmp:
                shutil.rmtree(tmp, ignore_errors=True)   # the library stays mapped
            model = NumpyClosedLoop(cfg)
            check = max(r["worst"] for r in compare_with_casadi(system, model, n_random=2))
            entries.append({"kind": kind, "n": n, "nf": system.n_regions, "system": system, "lib": lib,
                            "fast_lib": fast_lib, "fast_library_s": fast_library_s, "cpu": cpu,
                            "model": model, "build_s": build_s, "library_s": library_s,
                            "gcc_s": lib.compile_seconds, "cache_hit": lib.cache_hit,
                            "src_kb": src_kb, "text_kb": text_kb,
                            "instructions": system.closed_loop.n_instructions(), "check": check})
            say(f"  {kind:6s} N={n:3d} ({system.n_regions:3d} f_i): build {build_s:.2f} s, library "
                f"{library_s:.2f} s{' (hit)' if lib.cache_hit else ''} (fast build {fast_library_s:.2f} s), "
                f"NumPy check {check:.0e}")
    n_steps = settings.region_chunks * 1000
    k = settings.region_numpy_steps

    def rollout_task(e, which="lib"):
        roll, xt0, h = chunk_caller(e[which]["rollout_chunk"]), np.r_[e["system"].x0, 0.0], e["system"].config.simulation.step

        def run():
            begin = time.perf_counter()
            x = xt0
            for _ in range(settings.region_chunks):
                x = roll(x, h)[-1]
            e["finite"] = bool(np.all(np.isfinite(x)))
            return [(time.perf_counter() - begin) / n_steps * 1e6]
        return run

    def numpy_task(e):
        model, xt0, h = e["model"], np.r_[e["system"].x0, 0.0], e["system"].config.simulation.step

        def run():
            begin = time.perf_counter()
            for _ in range(k):
                numpy_rk4_step(model, xt0, h)
            return [(time.perf_counter() - begin) / k * 1e6]
        return run

    tasks = {}
    for i, e in enumerate(entries):          # ... then time them in rounds
        tasks[("rollout", i)] = rollout_task(e)
        tasks[("rollout_fast", i)] = rollout_task(e, "fast_lib")
        tasks[("numpy", i)] = numpy_task(e)
    samples = round_robin(tasks, settings.region_reps)
    results = []
    for i, e in enumerate(entries):
        per, t_np = samples[("rollout", i)], samples[("numpy", i)]
        tag = f"{e['kind']}s={e['n']}"
        note = f"{e['nf']} region functions"
        rec.add("regions", tag, "rollout", "compiled whole rollout, time per step", "us", per, n=n_steps, note=note)
        rec.add("regions", tag, "numpy", "NumPy, time per step (at x0)", "us", t_np, n=k, note=note)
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
        r = {key: e[key] for key in ("kind", "n", "nf", "build_s", "library_s", "gcc_s", "cache_hit", "src_kb",
                                     "text_kb", "instructions", "check", "finite", "fast_library_s", "cpu")}
        r.update(rollout_us=statistics.median(per), numpy_us=statistics.median(t_np),
                 rollout_fast_us=statistics.median(samples[("rollout_fast", i)]))
        results.append(r)
        say(f"  {r['kind']:6s} N={r['n']:3d} ({r['nf']:3d} f_i, {r['instructions']:5d} SX instr.): rollout "
            f"{r['rollout_us']:7.3f} us/step, NumPy {r['numpy_us']:8.0f} us/step"
            + ("" if r["finite"] else "  (NOT FINITE)"))
    return results


# --------------------------------------------------------------------------- section 5b: steps
def steps_scaling(settings, rec, cache, cube_system, cube_lib, cube_traj, h):
    say("\n== cost vs number of steps (tuned cube)")
    model = NumpyClosedLoop(load_cfg("cube"))
    xt0 = np.r_[cube_system.x0, 0.0]
    step = rk4_step(cube_system.closed_loop, cube_system.nx)
    loop = PureCLoop([step], cube_system.nx + 1, cache, "cube")
    total = settings.per_call_total
    funcs = {k: chunk_caller(cube_lib[name]) for k, name in ((1, "rk4_step"), (10, "rollout_10"),
                                                            (100, "rollout_100"), (1000, "rollout_chunk"),
                                                            (10000, "rollout_10000"))}

    def wall(fn, *args):
        def run():
            begin = time.perf_counter()
            fn(*args)
            return [time.perf_counter() - begin]
        return run

    def per_call_task(k, fn):
        calls = max(1, total // k)

        def run():
            begin = time.perf_counter()
            x = xt0
            for _ in range(calls):
                x = fn(x, h)[-1]
            return [(time.perf_counter() - begin) / (calls * k) * 1e6]
        return run

    def pure_c_task(n):
        inner = int(max(1, min(300, 6e4 / n)))

        def run():
            ns, _ = loop.run(xt0, h, n, inner)
            return [statistics.median(ns) * n * 1e-9]
        return run

    def run_task(d):
        cfg = load_cfg("cube")
        cfg["simulation"]["duration"] = d

        def run():
            out = Path(tempfile.mkdtemp(prefix="rt-e2e-"))
            begin = time.perf_counter()
            run_experiment(cfg, out, plots=False, cache_dir=cache, progress=False)
            elapsed = time.perf_counter() - begin
            shutil.rmtree(out, ignore_errors=True)
            return [elapsed]
        return run

    tasks = {("per_call", k): per_call_task(k, fn) for k, fn in funcs.items()}
    for n in settings.steps_grid:
        if n <= settings.steps_numpy_max:
            tasks[("numpy", n)] = wall(_numpy_steps, model, xt0, h, n)
        if n <= settings.steps_vm_max:
            tasks[("vm", n)] = wall(_casadi_steps, step, xt0, h, n)
        if n <= settings.steps_external_max:
            tasks[("external", n)] = wall(_casadi_steps, cube_lib["rk4_step"], xt0, h, n)
        tasks[("rollout", n)] = wall(_rollout_steps, funcs, xt0, h, n)
        tasks[("pure_c", n)] = pure_c_task(n)
    for d in settings.e2e_durations:
        tasks[("run", int(round(d * 1000)))] = run_task(d)
    samples = round_robin(tasks, max(3, settings.reps // 2))
    per_call = {}
    totals = {m: {} for m in ("numpy", "vm", "external", "rollout", "pure_c", "run")}
    for (m, n), v in samples.items():
        if m == "per_call":
            per_call[n] = rec.add("steps", "cube", f"per_call_{n}",
                                  f"compiled, {n} steps per call from Python: time per step", "us", v,
                                  n=max(1, total // n) * n, note=ROLLOUT_PATH)
        else:
            totals[m][n] = rec.add("steps", "cube", f"total_{m}", "total time for n steps", "s", v, n=n)
    say("  per-step cost vs steps per call into C: "
        + ", ".join(f"{k}: {v:.3f} us" for k, v in per_call.items()))
    for m, d in totals.items():
        say(f"  {m:9s} " + ", ".join(f"{n:g}: {v:.3g} s" for n, v in d.items()))
    return per_call, totals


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


# --------------------------------------------------------------------------- report
def fmt(v, digits=3):
    if v is None:
        return "-"
    if v == 0:
        return "0"
    a = abs(v)
    if a >= 1000:
        return f"{v:,.0f}"
    if a >= 100:
        return f"{v:.0f}"
    if a >= 10:
        return f"{v:.1f}"
    if a >= 1:
        return f"{v:.2f}"
    return f"{v:.{digits}g}"


def machine_info():
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    cc = find_compiler()
    version = subprocess.run([*cc, "--version"], capture_output=True, text=True).stdout.splitlines()[0]
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(), "casadi": ca.__version__,
            "numpy": np.__version__, "compiler": f"{cc[0]} ({version})", "platform": platform.platform()}


def write_report(settings, rec, info, notes, regions, per_call, totals, out_dir, suffix, elapsed, load):
    R = rec.get
    lines = []
    w = lines.append
    w(f"# Speed of the regiontrack closed loop{' (quick run)' if settings.quick else ''}")
    w("")
    w(f"Generated by `benchmarks/speed.py{' --quick' if settings.quick else ''}` in {elapsed:.0f} s. "
      f"Machine: {info['cpu']}, {info['cores']} cores; Python {info['python']}, CasADi {info['casadi']}, "
      f"NumPy {info['numpy']}; {info['compiler']}, flags `{' '.join(FLAGS)}`; "
      + ("at the start of each section the benchmark (and the child processes it starts) is pinned to the CPU "
         "that runs a short busy loop fastest (" + ", ".join(f"{sec}: CPU {cpu}" for sec, cpu in PIN["chosen"])
         + "). " if PIN["chosen"] else "not pinned to a CPU. ") + "Load average at start / end: "
      f"{load[0]:.2f} / {load[1]:.2f} (other jobs shared the machine; every number is a median over repeats, "
      "min and max are in `speed" + suffix + ".csv`).")
    w("")
    w("## Per closed-loop RK4 step")
    w("")
    w("One RK4 step = four evaluations of the closed loop x' = f(t, x) (21 states: eta, v, theta_hat) plus the "
      "RK4 combination. " + f"Tuned cube: {notes['cube']}. Paper cube: {notes['paper_cube']}.")
    w("")
    w("| method | tuned cube, us/step | x faster than NumPy | x pure C | paper cube, us/step | "
      "x faster than NumPy | x pure C |")
    w("|---|---:|---:|---:|---:|---:|---:|")
    for key, label, headline in METHODS:
        cells = []
        for name in ("cube", "paper_cube"):
            v = R("per_step", name, key)
            np_v = R("per_step", name, "numpy")
            c_v = R("per_step", name, "pure_c")
            cells += [fmt(v), fmt(np_v / v), fmt(v / c_v)]
        w(f"| {label}{'' if headline else ' *(extra)*'} | " + " | ".join(cells) + " |")
    w("")
    h0 = R("per_step_extra", "cube", "pure_c_h0")
    r0 = R("per_step_extra", "cube", "rollout_h0")
    w(f"Check of the h = 0 protocol on the tuned cube: pure C loop {fmt(h0)} us/step at h = 0 vs "
      f"{fmt(R('per_step', 'cube', 'pure_c'))} us on the real trajectory; whole rollout {fmt(r0)} vs "
      f"{fmt(R('per_step', 'cube', 'rollout'))} us. NumPy's cost depends on the state "
      "(it skips the f_i that are inside): tuned cube at x0, all six f_i active, "
      f"{fmt(R('per_step_extra', 'cube', 'numpy_x0'))} us/step vs {fmt(R('per_step', 'cube', 'numpy'))} us averaged "
      "over five segments of the 65 s trajectory; paper cube at a state inside every region "
      f"{fmt(R('per_step_extra', 'paper_cube', 'numpy_inside'))} us/step vs "
      f"{fmt(R('per_step', 'paper_cube', 'numpy'))} us at x0 (all six active). The C code evaluates every branch "
      "(fmax/fmin), so its cost does not depend on the state.")
    w("")
    w("Correctness checks (printed by the script): the NumPy closed loop, with v_r' from the hand formula "
      "(12), agrees with `system.closed_loop` (and its v_r' with the toolkit's AD v_r') to "
      f"{R('check', 'cube', 'numpy_vs_casadi'):.1e} (tuned) and {R('check', 'paper_cube', 'numpy_vs_casadi'):.1e} "
      "(paper) relative, at x0 and six random states covering all three potential branches (inside, "
      "quadratic, linear); 50 NumPy RK4 steps match the compiled step to "
      f"{R('check', 'cube', 'numpy_vs_c_50_steps'):.1e}; the pure C loop ends 65 000 steps at the same state as "
      f"the rollout ({R('check', 'cube', 'pure_c_vs_rollout'):.1e}).")
    w("")

    # targets
    w("## Targets")
    w("")
    w("| target | tuned cube | paper cube | met? |")
    w("|---|---:|---:|---|")
    roll_c = {n: R("per_step", n, "rollout") / R("per_step", n, "pure_c") for n in CONFIGS}
    speed = {n: R("per_step", n, "numpy") / R("per_step", n, "rollout") for n in CONFIGS}
    cold = {n: R("compile", n, "cold_total") for n in CONFIGS}
    cached = {n: R("compile", n, "fresh_library") for n in CONFIGS}
    cached_same = {n: R("compile", n, "cached_total") for n in CONFIGS}

    def met(ok):
        return "**met**" if ok else "**missed**"
    verdicts = {
        "rollout": all(v <= TARGET_ROLLOUT_VS_C for v in roll_c.values()),
        "numpy": all(v >= TARGET_SPEEDUP_VS_NUMPY for v in speed.values()),
        "cold": all(v < TARGET_COLD_BUILD_S for v in cold.values()),
        "cached": all(v < TARGET_CACHED_BUILD_S for v in cached.values()),
    }
    w(f"| whole-rollout C within {TARGET_ROLLOUT_VS_C}x of the pure C loop per step | "
      f"{roll_c['cube']:.2f}x ({fmt(R('per_step', 'cube', 'rollout'))} vs {fmt(R('per_step', 'cube', 'pure_c'))} us)"
      f" | {roll_c['paper_cube']:.2f}x ({fmt(R('per_step', 'paper_cube', 'rollout'))} vs "
      f"{fmt(R('per_step', 'paper_cube', 'pure_c'))} us) | {met(verdicts['rollout'])} |")
    w(f"| whole-rollout C at least {TARGET_SPEEDUP_VS_NUMPY:.0f}x faster than NumPy | {speed['cube']:,.0f}x "
      f"(NumPy {fmt(R('per_step', 'cube', 'numpy'))} us) | {speed['paper_cube']:,.0f}x "
      f"(NumPy {fmt(R('per_step', 'paper_cube', 'numpy'))} us) | {met(verdicts['numpy'])} |")
    w(f"| code generation + compile (cold) under {TARGET_COLD_BUILD_S:.0f} s | {cold['cube']:.2f} s | "
      f"{cold['paper_cube']:.2f} s | {met(verdicts['cold'])} |")
    w(f"| cached build under {TARGET_CACHED_BUILD_S} s (fresh process; same process in brackets) | "
      f"{cached['cube'] * 1e3:.0f} ms ({cached_same['cube'] * 1e3:.0f} ms) | {cached['paper_cube'] * 1e3:.0f} ms "
      f"({cached_same['paper_cube'] * 1e3:.0f} ms) | {met(verdicts['cached'])} |")
    mins = {n: (rec_min(rec, "per_step", n, "rollout") / rec_min(rec, "per_step", n, "pure_c"),
                rec_min(rec, "per_step", n, "numpy") / rec_min(rec, "per_step", n, "rollout")) for n in CONFIGS}
    w("")
    w("With the fastest repeat of each method instead of the median (less sensitive to the other jobs on the "
      f"machine): rollout / pure C {mins['cube'][0]:.2f}x (tuned), {mins['paper_cube'][0]:.2f}x (paper); NumPy / "
      f"rollout {mins['cube'][1]:,.0f}x (tuned), {mins['paper_cube'][1]:,.0f}x (paper).")
    w("")
    w("The prototype's absolute figures (about 0.5-0.7 us per step in C, about 860 us per step in NumPy) are "
      f"context, not targets: here the whole rollout costs {fmt(R('per_step', 'cube', 'rollout'))} us (tuned) / "
      f"{fmt(R('per_step', 'paper_cube', 'rollout'))} us (paper) and NumPy {fmt(R('per_step', 'cube', 'numpy'))} / "
      f"{fmt(R('per_step', 'paper_cube', 'numpy'))} us.")
    w("")
    w(target_explanations(settings, rec, verdicts, roll_c, speed, cold, cached, per_call))
    w("")

    # end to end
    w("## Full 65 s run, end to end (`regiontrack run` without plots)")
    w("")
    w("| run | wall time | simulate | outputs | build | compile + load | rest | of which save results.npz |"
      " of which metrics |")
    w("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name, integ in (("cube", "RK4 1 kHz"), ("paper_cube", "CVODES (stiff BDF)")):
        parts = [R("end_to_end", name, f"part_{k}") for k in ("simulate", "outputs", "build")]
        cl = R("end_to_end", name, "part_generate") + R("end_to_end", name, "part_compile") + R(
            "end_to_end", name, "part_load")
        w(f"| {LABELS[name]}, {integ}, warm cache, in process | {fmt(R('end_to_end', name, 'in_process_warm'))} s | "
          + " | ".join(f"{fmt(p)} s" for p in parts) + f" | {fmt(cl)} s | {fmt(R('end_to_end', name, 'part_other'))}"
          f" s | {fmt(R('end_to_end', name, 'part_save'))} s | {fmt(R('end_to_end', name, 'part_metrics'))} s |")
    for name in CONFIGS:
        v = R("end_to_end", name, "in_process_cold")
        if v is not None:
            w(f"| {LABELS[name]}, cold cache (compiles), in process | {fmt(v)} s | | | | | | | |")
    for name in CONFIGS:
        w(f"| {LABELS[name]}, warm cache, fresh process (incl. {fmt(R('end_to_end', name, 'fresh_process_imports'))}"
          f" s importing regiontrack.cli) | {fmt(R('end_to_end', name, 'fresh_process'))} s | | | | | | | |")
    v = R("end_to_end", "cube", "fresh_process_cold")
    if v is not None:
        w(f"| {LABELS['cube']}, cold cache, fresh process | {fmt(v)} s | | | | | | | |")
    v = R("end_to_end", "cube", "cvodes_warm")
    if v is not None:
        w(f"| tuned cube with CVODES instead of RK4 (rtol = atol = 1e-8), warm | {fmt(v)} s | "
          f"{fmt(R('end_to_end', 'cube', 'cvodes_simulate'))} s | | | | | | |")
    v = R("check", "cube", "cvodes_vs_rk4")
    if v is not None:
        notes_cvodes = (f"On the tuned config CVODES and RK4 agree to {v:.1e} (max |eta difference| over the 6 501 "
                        "samples); ")
    else:
        notes_cvodes = ""
    w(f"| Python start + imports only (regiontrack, casadi, numpy, scipy) | {fmt(R('end_to_end', '-', 'imports'))} s"
      " | | | | | | | |")
    w("")
    rk4_s = R("per_step", "cube", "rollout") * 65000e-6
    w(f"Of the tuned run's {fmt(R('end_to_end', 'cube', 'in_process_warm'))} s, the largest single piece is writing "
      f"the compressed results.npz ({fmt(R('end_to_end', 'cube', 'part_save'))} s, savez_compressed of 6 501 "
      "samples of every output), then `simulate` "
      f"({fmt(R('end_to_end', 'cube', 'part_simulate'))} s: the 65 000-step rollout, {fmt(rk4_s)} s at the measured "
      "per-step cost, plus the Simulator's per-chunk work: divergence checks and bookkeeping) and the "
      f"output function at every sample ({fmt(R('end_to_end', 'cube', 'part_outputs'))} s). "
      "The stiff integrator on the paper gains takes "
      f"{fmt(R('end_to_end', 'paper_cube', 'part_simulate'))} s of simulation"
      + (f" ({R('cvodes', 'paper_cube', 'nsteps'):,.0f} BDF steps, {R('cvodes', 'paper_cube', 'nfevals'):,.0f} "
         f"right-hand-side evaluations, {R('cvodes', 'paper_cube', 'nlinsetups'):,.0f} Jacobian/linear-solver "
         "setups over the 65 s)" if R("cvodes", "paper_cube", "nsteps") is not None else "")
      + ": CVODES (BDF, Newton with the "
      "compiled Jacobian, rtol = atol = 1e-8) has to resolve the fast modes created by the paper's gains "
      "(reference velocity ~1e4 m/s, force ~1e7 N at t = 0, and theta_hat adapted to ~1e6). "
      f"RK4 at 1 kHz on the paper gains: {notes['paper_rk4']}")
    if notes_cvodes:
        w("")
        counts = ""
        if R("cvodes", "cube", "nsteps") is not None:
            counts = (f" ({R('cvodes', 'cube', 'nsteps'):,.0f} steps and {R('cvodes', 'cube', 'nfevals'):,.0f} "
                      "right-hand-side evaluations, against 260 000 for RK4 at 1 kHz)")
        w(notes_cvodes + "CVODES needs far fewer right-hand-side evaluations there" + counts + ": the tuned loop is "
          "not stiff and is smooth once inside the region, so its `simulate` is shorter than RK4's; with the "
          "paper's gains the same integrator has to crawl.")
    w("")

    # compile
    w("## Code generation and compile (the run's library)")
    w("")
    w("| | tuned cube (RK4) | paper cube (CVODES) |")
    w("|---|---:|---:|")
    rows = [("rt.build (config -> symbolic closed loop)", "build"),
            ("of which rt.load_config (YAML + validation)", "load_config"), ("Simulator.functions()", "functions"),
            ("cold: generate C", "cold_generate"), ("cold: gcc -O3", "cold_compile"), ("cold: load", "cold_load"),
            ("**cold: compile_functions total**", "cold_total"),
            ("cached, same process: compile_functions", "cached_total"),
            ("of which generate C (needed for the cache key)", "cached_generate"),
            ("of which checksum + load", "cached_load"),
            ("**cached, fresh process: compile_functions**", "fresh_library"),
            ("cached, fresh process: rt.build + functions + compile_functions", None),
            ("cached, fresh process: whole child (interpreter start to exit)", "fresh_process")]
    for label, key in rows:
        cells = []
        for name in CONFIGS:
            if key is None:
                v = sum(R("compile", name, k) for k in ("fresh_build", "fresh_functions", "fresh_library"))
            else:
                v = R("compile", name, key)
            cells.append(f"{v * 1e3:.1f} ms" if v < 1 else f"{v:.2f} s")
        w(f"| {label} | " + " | ".join(cells) + " |")
    c_cube = R("compile", "cube", "pure_c_loop")
    if c_cube:
        w(f"| (pure C loop program: gcc -O3 of main.c + generated rk4_step) | {c_cube:.2f} s | "
          f"{fmt(R('compile', 'paper_cube', 'pure_c_loop'))} s |")
    w("")

    # memory
    w("## Peak memory (RSS)")
    w("")
    w("| process | peak RSS (VmHWM) | peak RSS (/usr/bin/time) |")
    w("|---|---:|---:|")
    for name in CONFIGS:
        w(f"| `regiontrack run --no-plots` {LABELS[name]}, warm cache | "
          f"{fmt(R('memory', name, 'fresh_process_rss'))} MiB | {fmt(R('memory', name, 'fresh_process_rss_time'))} MiB |")
    v = R("memory", "cube", "fresh_process_cold_rss")
    if v is not None:
        w(f"| same, tuned cube, cold cache (the run's own process) | {fmt(v)} MiB | "
          f"{fmt(R('memory', 'cube', 'fresh_process_cold_rss_time'))} MiB |")
    for name in CONFIGS:
        v = R("memory", name, "compiler_rss")
        if v is not None:
            w(f"| gcc -O3 compiling the {LABELS[name]} library (a separate child of a cold run) | | {fmt(v)} MiB |")
    w(f"| a process that only imports regiontrack, casadi, numpy, scipy | {fmt(R('memory', '-', 'imports_rss'))} MiB"
      " | |")
    w("")
    w("Peak RSS is the VmHWM (high-water mark) of a fresh process running `regiontrack.cli.main(['run', "
      "..., '--no-plots', '--quiet'])`, cross-checked with `/usr/bin/time -f %M` around it (`getrusage` in a "
      "child forked from the benchmark would report the benchmark's own RSS: Linux keeps ru_maxrss across "
      "execve). The run adds "
      f"{fmt(R('memory', 'cube', 'fresh_process_rss') - R('memory', '-', 'imports_rss'))} MiB (tuned) and "
      f"{fmt(R('memory', 'paper_cube', 'fresh_process_rss') - R('memory', '-', 'imports_rss'))} MiB (paper) to "
      "what the imports take (the compiled library, CasADi's plugins, 6 501 saved samples and the "
      "output arrays); the imports dominate.")
    w("")

    # regions
    w("## Cost vs number of region functions")
    w("")
    w("configs/cube.yaml with its position box replaced by N spheres (radius 0.4 m, centres 0.1 m from the "
      "origin on a Fibonacci sphere) or N boxes (half-width 0.3 m, centres 0.05 m off), kp = 20/N each, "
      "potential limits kept; the attitude box (3 functions) stays. Rollout: "
      f"{settings.region_chunks} calls of 1000 steps from x0 (through {ROLLOUT_PATH}); NumPy: "
      f"{settings.region_numpy_steps} steps at x0. "
      + ("Library times are cold (fresh cache)." if settings.region_cold else
         "Library times come from the persistent cache when it had the entry (\"hit\"), else cold."))
    w("")
    w("The run's library holds only what runs in C: the hot file (`rollout_chunk`, -O3) and the cold file "
      "(`outputs_chunk`, -O1), compiled by two compilers in parallel (the benchmark is unpinned for the "
      "build). `--fast-build` compiles them at -O1 / -O0. CPU columns are each compiler's own user + system "
      "time (os.wait4), which a busy machine inflates far less than wall time; on two idle cores the build "
      "takes about the larger of the two plus generation, link and load.")
    w("")
    w("| regions | region functions | SX instructions of closed_loop | C source (hot) | library text | whole rollout, "
      "us/step | NumPy, us/step | NumPy / C | rt.build | generate + compile + load | gcc CPU hot / cold | "
      "fast build | fast gcc CPU hot / cold | rollout, fast build, us/step | NumPy check |")
    w("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in regions:
        text_kb = f"{r['text_kb']:.0f} kB" if r.get("text_kb") else "-"
        lib_s = f"{r['library_s']:.2f} s" + (" (hit)" if r["cache_hit"] else "")
        cpu = r["cpu"]

        def pair(a, b):
            return f"{cpu[a]:.2f} / {cpu[b]:.2f} s" if cpu.get(a) is not None and cpu.get(b) is not None else "-"
        w(f"| {r['n']} {_plural(r['kind'], r['n'])} | {r['nf']} | {r['instructions']:,} | "
          f"{r['src_kb']:.0f} kB | {text_kb} | "
          f"{fmt(r['rollout_us'])} | {fmt(r['numpy_us'])} | "
          f"{r['numpy_us'] / r['rollout_us']:,.0f}x | {r['build_s']:.2f} s | {lib_s} | {pair('hot', 'cold')} | "
          f"{r['fast_library_s']:.2f} s | {pair('fast_hot', 'fast_cold')} | {fmt(r['rollout_fast_us'])} | "
          f"{r['check']:.0e} |")
    w("")
    w(region_fit_text(regions))
    w("")

    # steps
    w("## Cost vs number of steps (tuned cube)")
    w("")
    w("Per-step cost against the number of RK4 steps done per call from Python into C (1 = the compiled "
      "`rk4_step`; the Simulator uses 1000):")
    w("")
    w("| steps per call | " + " | ".join(str(k) for k in per_call) + " |")
    w("|---|" + "---:|" * len(per_call))
    w("| us per step | " + " | ".join(fmt(v) for v in per_call.values()) + " |")
    if 1 in per_call and 10000 in per_call:
        over = (per_call[1] - per_call[10000]) * 1.0
        w("")
        w(f"So one Python -> C call costs about {fmt(over)} us on top of the step ({ROLLOUT_PATH}); at 1000 "
          f"steps per call that is {fmt(over / 1000 * 1e3)} ns per step.")
    w("")
    w("Total time for n steps from x0 (`run` = `run_experiment` with duration n ms, warm cache, in process):")
    w("")
    ns = sorted({n for d in totals.values() for n in d})
    w("| method | " + " | ".join(f"{n:,}" for n in ns) + " |")
    w("|---|" + "---:|" * len(ns))
    names = {"numpy": "NumPy", "vm": "CasADi VM per step", "external": "compiled rk4_step per step",
             "rollout": "compiled rollout (chunks)", "pure_c": "pure C loop", "run": "regiontrack run (no plots)"}
    for m, d in totals.items():
        w(f"| {names[m]} | " + " | ".join(_fmt_s(d.get(n)) for n in ns) + " |")
    w("")
    w(steps_text(totals, regions))
    w("")
    w("## Figures")
    w("")
    for f in (f"per_step{suffix}.png", f"scaling_regions{suffix}.png", f"scaling_steps{suffix}.png"):
        w(f"![{f}]({f})")
        w("")
    w("## How it was measured")
    w("")
    w(textwrap.dedent(f"""\
        - Per step: NumPy = `benchmarks/_numpy_closed_loop.py` (eqs. from SPEC.md, model from odin.md 4.1-4.2,
          v_r' by formula 12 by hand), RK4 in Python, {settings.numpy_steps} steps per repeat; CasADi VM =
          `regiontrack.simulation.rk4_step(system.closed_loop, nx)` called from Python ({settings.vm_steps} steps);
          compiled per step = `lib["rk4_step"]` ({settings.external_steps} steps); whole rollout = `lib["rollout_chunk"]`
          (fold of 10 steps in a mapaccum of 100 samples, the Simulator's function) called 65 times; pure C loop =
          `generate_source([rk4_step])` + a C main timing {65000} steps with `clock_gettime` per repeat
          (after an untimed warm-up pass), compiled with `{' '.join(FLAGS)}` and run via subprocess.
          One warm-up of every method, then {settings.reps} rounds that time every method once each (round
          robin, so changes in the machine's load hit all methods alike; the rollout and the C loop
          {2} and {max(1, settings.c_reps // settings.reps)} times per round); medians.
        - Cold compile: `compile_functions(Simulator.functions(), ...)` into a fresh temporary cache
          ({settings.cold_reps} repeats); cached: the same call on the warm cache, in the same process
          ({settings.cached_reps} repeats: the library is already mapped) and in a fresh process
          ({settings.fresh_reps}: hash + checksum + dlopen of a library not yet loaded).
        - End to end: `run_experiment(config, out, plots=False)` = `regiontrack run --no-plots` (config load,
          build, compile or cache hit, simulate, outputs, results.npz, metrics.json); fresh process = a child
          running `regiontrack.cli.main([...])`, timed from interpreter start to exit.
        - The compiled-library cache of warm runs is `{'benchmarks/results/.cache'}` (or `--cache-dir`)."""))
    (out_dir / f"speed{suffix}.md").write_text("\n".join(lines) + "\n")


def rec_min(rec, section, config, item):
    for row in rec.rows:
        if row["section"] == section and row["config"] == config and row["item"] == item:
            return row["min"]
    return None


def _plural(kind, n):
    return kind if n == 1 else {"box": "boxes", "sphere": "spheres"}[kind]


def _fmt_s(v):
    if v is None:
        return "-"
    if v < 1e-3:
        return f"{v * 1e6:.1f} us"
    if v < 1:
        return f"{v * 1e3:.2f} ms"
    return f"{v:.2f} s"


def target_explanations(settings, rec, verdicts, roll_c, speed, cold, cached, per_call):
    R = rec.get
    out = []
    # rollout vs C: where the gap goes
    for name in CONFIGS:
        roll_us, c_us = R("per_step", name, "rollout"), R("per_step", name, "pure_c")
        c_chunk, c_so = R("per_step_extra", name, "pure_c_rollout"), R("per_step_extra", name, "pure_c_rollout_so")
        call_only, roll_np = R("per_step_extra", name, "rollout_call_only"), R("per_step_extra", name, "rollout_np")
        verdict = "met" if roll_c[name] <= TARGET_ROLLOUT_VS_C else (
            f"missed by {roll_c[name] / TARGET_ROLLOUT_VS_C:.2f}x")
        out.append(
            f"- Whole rollout vs pure C loop ({name}): {verdict}, {roll_c[name]:.2f}x; the gap is "
            f"{(roll_us - c_us) * 1e3:.0f} ns per step. Step by step: the generated rollout_chunk called from a C "
            f"main, {fmt(c_chunk)} us ({(c_chunk - c_us) * 1e3:+.0f} ns: the fold/mapaccum structure costs "
            f"nothing measurable); the same code built as the library is (-fPIC -shared, called across the "
            f"shared-library boundary), {fmt(c_so)} us ({(c_so - c_chunk) * 1e3:+.0f} ns); called from Python "
            f"through {ROLLOUT_PATH}, {fmt(roll_us)} us ({(roll_us - c_so) * 1e3:+.0f} ns: one Python call per "
            f"1000 steps). For comparison, a plain call that returns a casadi.DM costs {fmt(call_only)} us per step "
            f"and converting that DM with np.array (the earlier Simulator) {fmt(roll_np)} us. (Differences of a few "
            "tens of ns between these rows are within the run-to-run noise of this shared machine.)")
    # numpy
    min_speed = {n: rec_min(rec, "per_step", n, "numpy") / rec_min(rec, "per_step", n, "rollout") for n in CONFIGS}
    if verdicts["numpy"]:
        marginal = [n for n in CONFIGS if min_speed[n] < TARGET_SPEEDUP_VS_NUMPY or speed[n] < 1.1 * TARGET_SPEEDUP_VS_NUMPY]
        out.append(f"- Speed-up over NumPy: met on the medians ({min(speed.values()):,.0f}x or more)"
                   + (f", but only just on {', '.join(marginal)}: with the fastest repeat of each method the ratio "
                      f"is {', '.join(f'{min_speed[n]:,.0f}x' for n in marginal)}, and it moves by +-10-20% between "
                      "runs on this shared machine, so it straddles 1000x. Both ratios are set by two absolute costs: "
                      f"NumPy's step ({fmt(R('per_step', marginal[0], 'numpy'))} us here; one closed-loop evaluation "
                      f"is {fmt(R('numpy_anatomy', 'cube', 'evaluation'))} us at x0, about "
                      f"{R('numpy_anatomy', 'cube', 'calls'):.0f} Python-level calls on 3- to 6-element arrays, "
                      f"np.cross alone {fmt(R('numpy_anatomy', 'cube', 'cross'))} us each, three per evaluation: "
                      "interpreter and call overhead, not arithmetic) and the C step "
                      f"({fmt(R('per_step', marginal[0], 'pure_c') / 4 * 1e3)} ns per closed-loop evaluation). The pure "
                      f"C loop itself is {R('per_step', marginal[0], 'numpy') / R('per_step', marginal[0], 'pure_c'):,.0f}x "
                      "faster than NumPy, so with the Simulator's zero-copy call path there is little headroom left "
                      "on the Python side." if marginal else "."))
    else:
        worst = min(speed, key=speed.get)
        need = R("per_step", worst, "numpy") / TARGET_SPEEDUP_VS_NUMPY
        out.append(
            f"- Speed-up over NumPy: missed on {worst}: {speed[worst]:,.0f}x, i.e. "
            f"{TARGET_SPEEDUP_VS_NUMPY / speed[worst]:.2f}x short of {TARGET_SPEEDUP_VS_NUMPY:.0f}x "
            f"(the rollout would need {need:.3f} us per step against NumPy's "
            f"{fmt(R('per_step', worst, 'numpy'))} us; the pure C loop itself is "
            f"{R('per_step', worst, 'numpy') / R('per_step', worst, 'pure_c'):,.0f}x faster than NumPy). "
            "The ratio is the quotient of two absolute costs of this machine, and both differ from the "
            f"prototype's: (a) NumPy costs {fmt(R('per_step', worst, 'numpy'))} us per step here (prototype: about "
            f"860 us); one closed-loop evaluation costs {fmt(R('numpy_anatomy', 'cube', 'evaluation'))} us at x0 (all six f_i active; fewer are active "
            "later in the run, which is why the trajectory average is lower), made of about "
            f"{R('numpy_anatomy', 'cube', 'calls'):.0f} Python-level calls on 3- to 6-element arrays (a 6x6 "
            f"matvec costs {fmt(R('numpy_anatomy', 'cube', 'matvec'))} us, building a 3x3 array "
            f"{fmt(R('numpy_anatomy', 'cube', 'array3x3'))} us, np.sin of a float "
            f"{fmt(R('numpy_anatomy', 'cube', 'sin'))} us, np.cross of two 3-vectors "
            f"{fmt(R('numpy_anatomy', 'cube', 'cross'))} us, three per evaluation): interpreter and call overhead, "
            "not arithmetic. At x0 alone the NumPy step costs "
            f"{fmt(R('per_step_extra', 'cube', 'numpy_x0'))} us and the ratio "
            f"there would be {R('per_step_extra', 'cube', 'numpy_x0') / R('per_step', 'cube', 'rollout'):,.0f}x; "
            "(b) the compiled rollout costs "
            f"{fmt(R('per_step', worst, 'rollout'))} us, i.e. {fmt(R('per_step', worst, 'pure_c') / 4 * 1e3)} ns "
            "per closed-loop evaluation in the pure C loop plus the Python-side overhead above. Against the "
            f"prototype's 860 us NumPy step the same rollout would be {860 / R('per_step', worst, 'rollout'):,.0f}x "
            "faster; reaching 1000x against this NumPy needs the Python-side overhead gone (the pure C loop is "
            "already there) or a cheaper step.")
    if verdicts["cold"]:
        out.append(f"- Cold code generation + compile: met ({max(cold.values()):.2f} s at most); almost all of it "
                   "is gcc -O3 on the generated file (generation itself is "
                   f"{max(R('compile', n, 'cold_generate') for n in CONFIGS) * 1e3:.0f} ms).")
    else:
        worst = max(cold, key=cold.get)
        out.append(f"- Cold code generation + compile: missed on {worst} by {cold[worst] - TARGET_COLD_BUILD_S:.2f} s "
                   f"({cold[worst]:.2f} s; gcc {R('compile', worst, 'cold_compile'):.2f} s of it).")
    if verdicts["cached"]:
        out.append(f"- Cached build: met ({max(cached.values()) * 1e3:.0f} ms in a fresh process): a hit still "
                   "generates the C source (it is the cache key) and checks the library's sha256 before dlopen. "
                   "The whole path from config to a ready library also includes rt.build "
                   f"({fmt(R('compile', 'cube', 'fresh_build'))} s in a fresh process for the tuned cube, of which "
                   f"rt.load_config, the config's validation, takes {fmt(R('compile', 'cube', 'load_config'))} s in "
                   "process) and Simulator.functions() "
                   f"({fmt(R('compile', 'cube', 'fresh_functions'))} s).")
    else:
        worst = max(cached, key=cached.get)
        out.append(f"- Cached build: missed on {worst}: {cached[worst] * 1e3:.0f} ms.")
    return "\n".join(out)


def region_fit_text(regions):
    out = []
    if len(regions) >= 2:
        lo = min(regions, key=lambda r: r["instructions"])
        hi = max(regions, key=lambda r: r["instructions"])
        per_instr = [r["rollout_us"] * 1e3 / (4 * r["instructions"]) for r in (lo, hi)]
        l1i = l1_instruction_cache_kb()
        text = ""
        if lo.get("text_kb") and hi.get("text_kb"):
            text = (f"; the library's machine code (text segment, all its functions) grows from {lo['text_kb']:.0f} "
                    f"to {hi['text_kb']:.0f} kB, so the closed loop's code no longer stays in the instruction cache"
                    + (f" ({l1i} kB L1i on this CPU)" if l1i else "") + ": a plausible reason for the rise, not "
                    "measured separately")
        out.append(f"The C step's cost follows the size of the generated code: per closed-loop evaluation it costs "
                   f"{per_instr[0]:.2f} ns per SX instruction of closed_loop for {lo['n']} {_plural(lo['kind'], lo['n'])} "
                   f"({lo['instructions']:,} instructions) and {per_instr[1]:.2f} ns for {hi['n']} "
                   f"{_plural(hi['kind'], hi['n'])} ({hi['instructions']:,}){text}.")
    for kind in ("sphere", "box"):
        rs = sorted((r for r in regions if r["kind"] == kind), key=lambda r: r["nf"])
        if len(rs) < 2:
            continue
        a, b = rs[0], rs[-1]
        dn = b["nf"] - a["nf"]
        step_ns = (b["rollout_us"] - a["rollout_us"]) / dn * 1e3
        np_us = (b["numpy_us"] - a["numpy_us"]) / dn
        instr = (b["instructions"] - a["instructions"]) / dn
        over = [r for r in rs if r["library_s"] >= TARGET_COLD_BUILD_S and not r["cache_hit"]]
        out.append(
            f"{_plural(kind, 2).capitalize()}: from {a['n']} to {b['n']} ({a['nf']} to {b['nf']} region functions) "
            f"the compiled step goes from {fmt(a['rollout_us'])} to {fmt(b['rollout_us'])} us, about "
            f"{step_ns:.0f} ns per added function per step ({instr:.0f} SX instructions each: f_i, its gradient, "
            f"its Hessian term in v_r' and the products that feed the regressor"
            + (", a sphere couples three coordinates, a box function one" if kind == "sphere" else "")
            + f"), while NumPy adds {np_us:.0f} us per function per step, so the speed-up falls from "
            f"{a['numpy_us'] / a['rollout_us']:,.0f}x to {b['numpy_us'] / b['rollout_us']:,.0f}x (NumPy's fixed "
            "per-evaluation overhead is amortised over more functions, C's cost is all per function). The "
            f"library build goes from {a['library_s']:.2f} to {b['library_s']:.2f} s"
            + (f" (gcc on a {a['src_kb']:.0f} kB to {b['src_kb']:.0f} kB file; growing faster than linearly at the "
               f"large end) and passes the 2 s target from {over[0]['n']} {_plural(kind, over[0]['n'])} "
               f"({over[0]['nf']} functions) on." if over else "."))
    return " ".join(out)


def steps_text(totals, regions):
    out = []
    pc = totals.get("pure_c", {})
    ro = totals.get("rollout", {})
    run = totals.get("run", {})
    if pc:
        n = max(pc)
        out.append(f"All the step-based methods are linear in n (constant cost per step); the pure C loop does "
                   f"{n:,} steps in {_fmt_s(pc[n])}.")
    if ro:
        small = min(ro)
        out.append(f"The rollout's fixed cost shows at small n ({_fmt_s(ro[small])} for {small} steps in one call, "
                   "timed right after other work, i.e. with cold caches; the pure C loop's small-n figures come "
                   "from repeated, warm runs).")
    if len(run) >= 2:
        ns = sorted(run)
        slope = (run[ns[-1]] - run[ns[0]]) / (ns[-1] - ns[0])
        fixed = run[ns[0]] - slope * ns[0]
        out.append(f"A whole `regiontrack run` costs about {fixed:.2f} s fixed (imports excluded: config, "
                   f"rt.build, cache hit) plus {slope * 1e6:.2f} us per simulated step (rollout and checks, the "
                   "output function at every 10th step, and above all compressing results.npz).")
    boxes = sorted((r for r in regions if r["kind"] == "box"), key=lambda r: r["n"])
    if boxes and not boxes[-1]["cache_hit"]:
        b = boxes[-1]
        cpu = b["cpu"]
        if cpu.get("hot") is not None and cpu.get("cold") is not None:
            out.append(
                f"At {b['n']} boxes the cold build (generate, both compilers in parallel, link, load) took "
                f"{b['library_s']:.2f} s wall here (target {TARGET_SPLIT_BUILD_S:g} s) with the compilers' CPU time "
                f"{cpu['hot']:.2f} s (hot, -O3) and {cpu['cold']:.2f} s (cold, -O1); the fast build "
                f"{b['fast_library_s']:.2f} s (target {TARGET_FAST_BUILD_S:g} s; CPU {cpu['fast_hot']:.2f} / "
                f"{cpu['fast_cold']:.2f} s), its rollout step {fmt(b['rollout_fast_us'])} us against "
                f"{fmt(b['rollout_us'])} us at -O3. Wall times include waiting for the CPU on a shared machine.")
    return " ".join(out)


# --------------------------------------------------------------------------- figures
def figures(settings, rec, regions, per_call, totals, out_dir, suffix):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # per step bar chart
    fig, ax = plt.subplots(figsize=(9, 5.2))
    keys = [m for m in METHODS]
    y = np.arange(len(keys))
    height = 0.38
    for j, (name, color) in enumerate((("cube", "tab:blue"), ("paper_cube", "tab:orange"))):
        vals = [rec.get("per_step", name, k) for k, _, _ in keys]
        bars = ax.barh(y + (j - 0.5) * height, vals, height, color=color, label=LABELS[name])
        for b, v in zip(bars, vals):
            ax.text(v * 1.08, b.get_y() + b.get_height() / 2, f"{fmt(v)} us", va="center", fontsize=7)
    ax.set_yticks(y, [lab + ("" if hl else " (extra)") for _, lab, hl in keys], fontsize=8)
    ax.invert_yaxis()
    ax.set_xscale("log")
    ax.set_xlim(right=ax.get_xlim()[1] * 6)
    ax.set_xlabel("time per closed-loop RK4 step (us, log scale)")
    ax.set_title("Cost of one RK4 step of the closed loop (median)")
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(axis="x", which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out_dir / f"per_step{suffix}.png", dpi=130)
    plt.close(fig)

    # regions
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for kind, marker in (("sphere", "o"), ("box", "s")):
        rs = [r for r in regions if r["kind"] == kind]
        nf = [r["nf"] for r in rs]
        axes[0].plot(nf, [r["rollout_us"] for r in rs], marker=marker, label=f"compiled rollout, {kind}es"
                     if kind == "box" else f"compiled rollout, {kind}s")
        axes[0].plot(nf, [r["numpy_us"] for r in rs], marker=marker, ls="--",
                     label=f"NumPy, {kind}es" if kind == "box" else f"NumPy, {kind}s")
        axes[1].plot(nf, [r["library_s"] for r in rs], marker=marker, label=f"generate + compile + load, {kind}"
                     + ("es" if kind == "box" else "s"))
        axes[1].plot(nf, [r["fast_library_s"] for r in rs], marker=marker, ls="--",
                     label=f"the same, --fast-build, {kind}" + ("es" if kind == "box" else "s"))
        axes[1].plot(nf, [max(r["cpu"]["hot"] or 0, r["cpu"]["cold"] or 0) for r in rs], marker=marker, ls="-.",
                     label=f"gcc CPU, larger of hot / cold, {kind}" + ("es" if kind == "box" else "s"))
        axes[1].plot(nf, [r["build_s"] for r in rs], marker=marker, ls=":", label=f"rt.build, {kind}"
                     + ("es" if kind == "box" else "s"))
    axes[0].set_xscale("log")
    axes[0].set_yscale("log")
    axes[0].set_xlabel("number of region functions f_i")
    axes[0].set_ylabel("us per RK4 step")
    axes[0].set_title("Step cost vs region functions")
    axes[1].set_xscale("log")
    axes[1].set_xlabel("number of region functions f_i")
    axes[1].set_ylabel("s")
    axes[1].set_title("Build / compile time vs region functions"
                      + ("" if settings.region_cold else " (hits are cached)"))
    for ax in axes:
        ax.grid(which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out_dir / f"scaling_regions{suffix}.png", dpi=130)
    plt.close(fig)

    # steps
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    names = {"numpy": "NumPy", "vm": "CasADi VM per step", "external": "compiled rk4_step per step",
             "rollout": "compiled rollout (chunks of <= 1000)", "pure_c": "pure C loop",
             "run": "regiontrack run (no plots)"}
    for m, d in totals.items():
        ns = sorted(d)
        axes[0].plot(ns, [d[n] for n in ns], marker="o", label=names[m])
    axes[0].set_xscale("log")
    axes[0].set_yscale("log")
    axes[0].set_xlabel("RK4 steps (tuned cube, h = 1 ms)")
    axes[0].set_ylabel("total wall time (s)")
    axes[0].set_title("Total time vs number of steps")
    ks = sorted(per_call)
    axes[1].plot(ks, [per_call[k] for k in ks], marker="o", label="compiled, from Python")
    axes[1].axhline(rec.get("per_step", "cube", "pure_c"), color="k", ls="--", label="pure C loop")
    axes[1].set_xscale("log")
    axes[1].set_yscale("log")
    axes[1].set_xlabel("RK4 steps per call into C")
    axes[1].set_ylabel("us per step")
    axes[1].set_title("Per-step cost vs steps per call")
    for ax in axes:
        ax.grid(which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out_dir / f"scaling_steps{suffix}.png", dpi=130)
    plt.close(fig)


def readme_speed(rec, info, load, command: str, report: str) -> str:
    """The README's speed paragraph, from this run's measurements."""
    R = rec.get
    lines = ["**Speed** (median us per closed-loop RK4 step, one process, "
             f"{info['cores']}-core machine, load average {load[0]:.2f} / {load[1]:.2f} at start / end; "
             f"`{command}`, `benchmarks/results/{report}`):", "",
             "| method | tuned cube | x NumPy | x pure C | paper cube | x NumPy | x pure C |",
             "| --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
    labels = {"numpy": "NumPy closed loop + RK4 in Python", "vm": "CasADi VM, step per call",
              "external": "compiled step per call (`casadi.external`)",
              "rollout": "compiled whole rollout (1000 steps per call)", "pure_c": "pure C loop over the generated step"}
    for key, label in labels.items():
        cells = []
        for name in CONFIGS:
            v, np_v, c_v = R("per_step", name, key), R("per_step", name, "numpy"), R("per_step", name, "pure_c")
            cells += [fmt(v), f"{np_v / v:.0f}", f"{v / c_v:.2f}" if v / c_v < 10 else f"{v / c_v:.0f}"]
        bold = key == "rollout"
        lines.append(f"| {'**' + label + '**' if bold else label} | "
                     + " | ".join(f"**{c}**" if bold else c for c in cells) + " |")
    roll_c = {n: R("per_step", n, "rollout") / R("per_step", n, "pure_c") for n in CONFIGS}
    speed = {n: R("per_step", n, "numpy") / R("per_step", n, "rollout") for n in CONFIGS}
    cold = {n: R("compile", n, "cold_total") for n in CONFIGS}
    cached = {n: R("compile", n, "fresh_library") for n in CONFIGS}
    checks = {n: R("per_step_extra", n, "rollout_watched") / R("per_step", n, "rollout") - 1 for n in CONFIGS}

    def met(ok):
        return "met" if ok else "**missed**"
    lines += ["", (
        f"Targets: rollout within {TARGET_ROLLOUT_VS_C}x of pure C, {met(max(roll_c.values()) <= TARGET_ROLLOUT_VS_C)} "
        f"({roll_c['cube']:.2f}x / {roll_c['paper_cube']:.2f}x); codegen + compile under {TARGET_COLD_BUILD_S:.0f} s, "
        f"{met(max(cold.values()) < TARGET_COLD_BUILD_S)} ({cold['cube']:.2f} / {cold['paper_cube']:.2f} s); cached "
        f"build under {TARGET_CACHED_BUILD_S} s, {met(max(cached.values()) < TARGET_CACHED_BUILD_S)} "
        f"({cached['cube'] * 1e3:.0f} / {cached['paper_cube'] * 1e3:.0f} ms); {TARGET_SPEEDUP_VS_NUMPY:.0f}x NumPy, "
        f"{met(min(speed.values()) >= TARGET_SPEEDUP_VS_NUMPY)} ({speed['cube']:.0f}x / {speed['paper_cube']:.0f}x). "
        "The rollout a run compiles also checks the state after every step (finite, pitch, speed: "
        f"`step_watch`), which costs {checks['cube'] * 100:+.0f} % / {checks['paper_cube'] * 100:+.0f} % per step "
        f"({fmt(R('per_step_extra', 'cube', 'rollout_watched'))} / "
        f"{fmt(R('per_step_extra', 'paper_cube', 'rollout_watched'))} us, measured in the same rounds). "
        f"A whole 65 s run of the tuned cube (RK4 at 1 kHz, `run_experiment` without plots, warm cache) takes "
        f"{fmt(R('end_to_end', 'cube', 'in_process_warm'))} s in process, the paper cube "
        f"({load_cfg('paper_cube')['simulation']['integrator']}) {fmt(R('end_to_end', 'paper_cube', 'in_process_warm'))} s "
        f"(simulate {fmt(R('end_to_end', 'paper_cube', 'part_simulate'))} s; `benchmarks/results/stiff.md` times it "
        "against CVODES). Peak RSS of a run "
        f"{fmt(R('memory', 'cube', 'fresh_process_rss'))} MiB, of which "
        f"{fmt(R('memory', '-', 'imports_rss'))} MiB is imports.")]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- main
def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats and sizes (under a minute)")
    parser.add_argument("--out", default=str(HERE / "results"), help="output folder (default benchmarks/results)")
    parser.add_argument("--cache-dir", default=None, help="compiled-library cache (default <out>/.cache)")
    parser.add_argument("--readme", action="store_true",
                        help="with --quick: also rewrite the README's speed paragraph (a full run always does)")
    parser.add_argument("--no-pin", action="store_true",
                        help="do not pin the benchmark (and its child processes) to one CPU")
    args = parser.parse_args(argv)
    if not args.no_pin and hasattr(os, "sched_setaffinity") and len(os.sched_getaffinity(0)) > 1:
        PIN.update(enabled=True, allowed=set(os.sched_getaffinity(0)))
    settings = Settings(args.quick)
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    cache = Path(args.cache_dir) if args.cache_dir else out_dir / ".cache"
    cache.mkdir(parents=True, exist_ok=True)
    suffix = "_quick" if args.quick else ""
    start = time.perf_counter()
    load0 = os.getloadavg()[0]
    info = machine_info()

    say(f"regiontrack speed benchmark{' (quick)' if args.quick else ''}: {info['cpu']}, {info['cores']} cores, "
        f"casadi {info['casadi']}, load average {load0:.2f}")
    rec = Recorder()
    notes = {}
    pin_fastest_cpu("per step, tuned")
    cube_system, cube_lib, cube_traj, cube_h = per_step(settings, rec, cache, "cube", notes)
    pin_fastest_cpu("per step, paper")
    per_step(settings, rec, cache, "paper_cube", notes)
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
    end_to_end_section(settings, rec, cache, notes)
    pin_fastest_cpu("regions")
    regions = region_scaling(settings, rec, cache)
    pin_fastest_cpu("steps")
    per_call, totals = steps_scaling(settings, rec, cache, cube_system, cube_lib, cube_traj, cube_h)
    elapsed = time.perf_counter() - start
    load1 = os.getloadavg()[0]
    rec.write_csv(out_dir / f"speed{suffix}.csv")
    figures(settings, rec, regions, per_call, totals, out_dir, suffix)
    write_report(settings, rec, info, notes, regions, per_call, totals, out_dir, suffix, elapsed, (load0, load1))
    block = readme_speed(rec, info, (load0, load1), f"benchmarks/speed.py{' --quick' if args.quick else ''}",
                         f"speed{suffix}.md")
    (out_dir / f"speed_readme{suffix}.md").write_text(block)
    if (args.readme or not args.quick) and out_dir == HERE / "results":
        from _readme import replace_block

        replace_block("speed", block)
    say(f"\nwrote {out_dir}/speed{suffix}.md, speed{suffix}.csv and 3 figures in {elapsed:.0f} s")


if __name__ == "__main__":
    main()
