"""Sections 2 and 4 of speed.py: the full 65 s run end to end (in process, cold, in a fresh
process), its peak RSS, the paper gains with RK4 and the stiff integrator's work."""

from __future__ import annotations

import inspect
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from _harness import timed_s

import regiontrack as rt
from regiontrack.experiment import run_experiment
from regiontrack.metrics import compute_metrics
from regiontrack.simulation import Simulator

from .common import CONFIGS, PY, child_json, load_cfg, say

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


def run_once(cfg, cache):
    """(wall seconds, ExperimentResult) of run_experiment(cfg, plots=False) into a temporary folder."""
    out = Path(tempfile.mkdtemp(prefix="rt-e2e-"))
    start = time.perf_counter()
    res = run_experiment(cfg, out, plots=False, cache_dir=cache, progress=False)
    wall = time.perf_counter() - start
    shutil.rmtree(out, ignore_errors=True)
    return wall, res


def end_to_end(rec, cache, name, reps, label_extra=""):
    """run_experiment(config, plots=False) in process, warm cache: wall and breakdown."""
    cfg = CONFIGS[name]
    Simulator(rt.build(cfg), cache_dir=cache, progress=False).compile()   # warm the cache
    walls, parts = [], {k: [] for k in TIMING_KEYS + ["other"]}
    for _ in range(reps):
        wall, res = run_once(cfg, cache)
        walls.append(wall)
        tm = res.results.timings
        for k in TIMING_KEYS:
            parts[k].append(tm.get(k, 0.0))
        parts["other"].append(wall - sum(tm.get(k, 0.0) for k in TIMING_KEYS))
    status, sim = res.results.status, res.config.simulation
    # how the integrator worked over the run (Results.integrator_log, metrics.json's "integrator")
    rec.meta["solver"][name] = res.results.integrator_log
    compress = inspect.signature(run_experiment).parameters["compress"].default
    rec.meta["results_npz"] = "compressed" if compress else "plain"     # how run_experiment writes it
    rec.meta["integrators"][name] = {"integrator": sim.integrator, "step": sim.step, "rtol": sim.rtol,
                                     "atol": sim.atol}
    tmp = Path(tempfile.mkdtemp(prefix="rt-save-"))
    parts["save"] = timed_s(lambda: res.results.save(tmp / "results.npz"), reps, warmup=0)
    parts["metrics"] = timed_s(lambda: compute_metrics(res.config, res.results), reps, warmup=0)
    shutil.rmtree(tmp, ignore_errors=True)
    rec.add("end_to_end", name, "in_process_warm", f"run_experiment(plots=False), {sim.integrator}, warm cache", "s",
            walls, note=f"status {status}; 65 s simulated" + label_extra)
    for k, v in parts.items():
        rec.add("end_to_end", name, f"part_{k}", f"of which {k}" + (" (timed separately on the same results)"
                                                                   if k in ("save", "metrics") else ""), "s", v)
    m = {k: statistics.median(v) for k, v in parts.items()}
    say(f"  {name} ({sim.integrator}) end to end, warm cache, in process: {statistics.median(walls):.3f} s "
        f"[simulate {m['simulate']:.3f} s, outputs {m['outputs']:.3f} s, build {m['build']:.3f} s, other "
        f"{m['other']:.3f} s] status {status}")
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


def end_to_end_section(settings, rec, cache):
    say("\n== end to end (regiontrack run --no-plots)")
    res_rk4 = end_to_end(rec, cache, "cube", settings.e2e_reps)
    end_to_end(rec, cache, "paper_cube", settings.cvodes_reps,
               label_extra=f"; integrator {load_cfg('paper_cube')['simulation']['integrator']}")
    _cold_in_process(settings, rec)
    _fresh_processes(settings, rec, cache)
    _paper_gains_rk4(rec, cache)
    say(f"  the paper gains' integrator over the run: {rec.meta['solver'].get('paper_cube')}")
    if not settings.quick:
        _tuned_with_cvodes(rec, cache, res_rk4)


def _cold_in_process(settings, rec):
    for name in (["cube"] if settings.quick else ["cube", "paper_cube"]):
        walls = []
        for _ in range(1 if settings.quick else 2):
            tmp = Path(tempfile.mkdtemp(prefix="rt-cold-"))
            wall, res = run_once(CONFIGS[name], tmp)
            walls.append(wall)
            assert not res.results.timings["cache_hit"]
            shutil.rmtree(tmp, ignore_errors=True)
        rec.add("end_to_end", name, "in_process_cold", "run_experiment(plots=False), cold cache (compiles)", "s",
                walls)
        say(f"  {name} end to end, cold cache, in process: {statistics.median(walls):.3f} s")


def _fresh_processes(settings, rec, cache):
    """Fresh processes, warm (and, in a full run, cold) cache; also the peak RSS."""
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


def _paper_gains_rk4(rec, cache):
    """The paper gains with RK4 at 1 kHz: diverges (why the paper config uses a stiff integrator).

    Through the Simulator, not run_experiment: run_experiment runs an RK4 config that is certain to
    diverge with ``auto`` instead (regiontrack.dop853.choose_integrator), which is not this workload."""
    cfg = load_cfg("paper_cube")
    cfg["name"] = "paper_cube_rk4"
    cfg["simulation"].update(integrator="rk4", step=1e-3)
    start = time.perf_counter()
    results = Simulator(rt.build(cfg), cache_dir=cache, progress=False).run()
    wall = time.perf_counter() - start
    message = f"{results.status}: {results.message}"
    rec.meta["notes"]["paper_rk4"] = message
    rec.add("end_to_end", "paper_cube", "rk4_attempt", "paper gains with RK4 at 1 kHz (run until it stops)", "s",
            [wall], note=message[:160])
    say(f"  paper gains with RK4 at 1 kHz: {message[:120]}")


def _tuned_with_cvodes(rec, cache, res_rk4):
    """The tuned config with the stiff integrator, for comparison (3 runs, the first may compile)."""
    cfg = load_cfg("cube")
    cfg["name"] = "cube_cvodes"
    cfg["simulation"].update(integrator="cvodes", rtol=1e-8, atol=1e-8)
    cfg["simulation"].pop("step")
    walls, sims = [], []
    for i in range(3):
        wall, res = run_once(cfg, cache)
        if i:
            walls.append(wall)
            sims.append(res.results.timings["simulate"])
    rec.add("end_to_end", "cube", "cvodes_warm", "tuned config with CVODES (rtol = atol = 1e-8), warm", "s",
            walls, note=f"status {res.results.status}")
    rec.add("end_to_end", "cube", "cvodes_simulate", "of which simulate", "s", sims)
    a, b = res.results, res_rk4.results
    n = min(len(a.t), len(b.t))
    diff = float(np.max(np.abs(a.eta[:n] - b.eta[:n])))
    rec.add("check", "cube", "cvodes_vs_rk4", "max |eta_cvodes - eta_rk4| over the run", "m or rad", [diff], n=n)
    say(f"  check: CVODES vs RK4 trajectories of the tuned config: max |d eta| = {diff:.1e}")
    rec.meta["solver"]["cube_cvodes"] = res.results.integrator_log
    say(f"  tuned config with CVODES: {statistics.median(walls):.3f} s (simulate {statistics.median(sims):.3f} s)")
