"""Section 1 of speed.py: the cost of one closed-loop RK4 step by every method, side by side."""

from __future__ import annotations

import casadi as ca
import numpy as np
from _harness import round_robin, timed_s
from _numpy_closed_loop import NumpyClosedLoop, compare_with_casadi
from _numpy_closed_loop import rk4_step as numpy_rk4_step

import regiontrack as rt
from regiontrack.compiled import compile_functions
from regiontrack.simulation import rk4_step, rollout_function, step_watch

from .cloop import PureCLoop
from .common import LABELS, METHODS, ROLLOUT_PATH, chunk_caller, load_cfg, say

SAMPLES_PER_CHUNK = 100
# the order of the round robin (and of the rows in speed.csv)
ORDER = ["numpy", "vm", "vm_sx", "external", "external_np", "rollout", "rollout_watched", "rollout_np", "vm_rollout",
         "pure_c", "pure_c_rollout", "pure_c_rollout_so", "rollout_call_only", "numpy_x0", "pure_c_h0", "rollout_h0",
         "numpy_inside"]
STEPS_PER_SAMPLE = 10                # output_step / step


def per_step(settings, rec, cache, name):
    """Time every method on one config; returns (system, library, trajectory, h) for section 5."""
    cfg = load_cfg(name)
    system = rt.build(cfg)
    model = NumpyClosedLoop(cfg)
    step = rk4_step(system.closed_loop, system.nx)
    lib, chunk_fn = _library(system, step, name, cache)
    xt0 = np.r_[system.x0, 0.0]
    if name == "cube":
        h = float(cfg["simulation"]["step"])
        where = "real trajectory, h = 1 ms from x0"
    else:
        h = 0.0
        where = "h = 0 at x0 (RK4 diverges with the paper's gains); four closed-loop evaluations per step"
    rec.meta["notes"][name] = where
    say(f"\n== per-step cost, {LABELS[name]} ({where})")
    _check_numpy(rec, name, system, model)
    traj = _trajectory(settings, lib, xt0, h, name)
    _check_numpy_vs_c(rec, name, model, lib, xt0, h)
    if name == "cube":
        numpy_anatomy(rec, model, system.x0)
    loops = _pure_c_loops(rec, name, system.nx, step, chunk_fn, cache)
    ctx = dict(settings=settings, name=name, model=model, system=system, step=step, lib=lib, xt0=xt0, h=h,
               traj=traj, loops=loops)
    found = {**_numpy_workloads(ctx), **_casadi_workloads(ctx), **_c_workloads(ctx)}
    workloads = {k: found[k] for k in ORDER if k in found}
    samples = round_robin({k: w[1] for k, w in workloads.items()}, settings.reps)
    for key, (section, _, n, note) in workloads.items():
        rec.add(section, name, key, "time per step", "us", samples[key], n=n, note=note)
    _check_final_states(rec, name, loops, xt0, h, traj, settings.rollout_seconds * 1000)
    for key, label, _ in METHODS:
        say(f"  {label:60s} {rec.get('per_step', name, key):10.3f} us/step")
    return system, lib, traj, h


def _library(system, step, name, cache):
    chunk_fn = rollout_function(step, STEPS_PER_SAMPLE, SAMPLES_PER_CHUNK, "rollout_chunk")
    # the rollout as the Simulator compiles it: the sanity checks after every step, inside the loop
    watched_fn = rollout_function(step, STEPS_PER_SAMPLE, SAMPLES_PER_CHUNK, "rollout_chunk_watched",
                                  watch=step_watch(system.nx, system.config.simulation.sanity.max_speed))
    funcs = [step, chunk_fn, watched_fn]
    if name == "cube":                         # steps per call into C, for section 5
        funcs += [rollout_function(step, STEPS_PER_SAMPLE, k, f"rollout_{k * STEPS_PER_SAMPLE}")
                  for k in (1, 10, 1000)]
    return compile_functions(funcs, f"bench_{name}", cache_dir=cache), chunk_fn


def _check_numpy(rec, name, system, model):
    """The NumPy baseline agrees with system.closed_loop (else the timings compare different things)."""
    rows = compare_with_casadi(system, model, n_random=6)
    worst = max(r["worst"] for r in rows)
    rec.add("check", name, "numpy_vs_casadi", "max relative error", "1", [worst], n=len(rows),
            note="closed loop and v_r' at x0 and 6 random states; all three potential branches")
    say(f"  check: NumPy closed loop (hand-derived v_r', eq. 12) vs system.closed_loop at {len(rows)} states:"
        f" worst relative error {worst:.1e}  {'OK' if worst < 1e-8 else 'FAILED'}")
    for r in rows:
        say(f"    t = {r['t']:6.2f}  " + "  ".join(f"{k} {v:.1e}" for k, v in r["errors"].items())
            + f"   f_i inside/quadratic/linear {r['branches']}")
    if worst > 1e-8:
        raise SystemExit("the NumPy baseline disagrees with system.closed_loop")


def _trajectory(settings, lib, xt0, h, name):
    """The chunk start states of the run (C rollout), and its end."""
    roll = lib["rollout_chunk"]
    traj = [xt0]
    xt = xt0.copy()
    for _ in range(settings.rollout_seconds):
        xt = np.array(roll(xt, h))[:, -1]
        traj.append(xt)
    if not np.all(np.isfinite(xt)):
        raise SystemExit(f"{name}: the rollout is not finite")
    return traj


def _check_numpy_vs_c(rec, name, model, lib, xt0, h):
    x_np = xt0
    x_ca = ca.DM(xt0)
    for _ in range(50):
        x_np = numpy_rk4_step(model, x_np, h)
        x_ca = lib["rk4_step"](x_ca, h)
    drift = float(np.max(np.abs(x_np - np.array(x_ca).ravel()) / (1 + np.abs(x_np))))
    rec.add("check", name, "numpy_vs_c_50_steps", "max relative difference", "1", [drift], n=50)
    say(f"  check: 50 RK4 steps, NumPy vs compiled rk4_step: max difference {drift:.1e}")


def _pure_c_loops(rec, name, nx, step, chunk_fn, cache):
    loops = {"step": PureCLoop([step], nx + 1, cache, name)}
    if loops["step"].compile_seconds:
        rec.add("compile", name, "pure_c_loop", "gcc -O3 main.c + generated rk4_step", "s",
                [loops["step"].compile_seconds])
    chunk = dict(entry="rollout_chunk", steps_per_call=1000, out_cols=SAMPLES_PER_CHUNK)
    loops["chunk"] = PureCLoop([step, chunk_fn], nx + 1, cache, name, **chunk)
    loops["chunk_so"] = PureCLoop([step, chunk_fn], nx + 1, cache, name, shared=True, **chunk)
    return loops


def per_step_us(fn, n):
    """A workload: ``fn()`` once (no warm-up), as microseconds per step of its ``n`` steps."""
    return lambda: [t / n * 1e6 for t in timed_s(fn, 1, warmup=0)]


def _numpy_workloads(c):
    """NumPy: along the trajectory (tuned) or at x0 (paper), and at the state the other protocol uses."""
    s, model, h, xt0 = c["settings"], c["model"], c["h"], c["xt0"]
    starts = [c["traj"][k] for k in (0, 13, 26, 39, 52)] if c["name"] == "cube" else [xt0]
    per_segment = max(1, s.numpy_steps // len(starts))   # NumPy: 5 segments spread over the 65 s run

    def along():
        for s0 in starts:
            x = s0
            for _ in range(per_segment):
                x = numpy_rk4_step(model, x, h)

    def at(x0):
        def run():
            for _ in range(s.numpy_steps):
                numpy_rk4_step(model, x0, 0.0)
        return per_step_us(run, s.numpy_steps)

    out = {"numpy": ("per_step", per_step_us(along, per_segment * len(starts)), per_segment * len(starts),
                     "5 segments spread over the 65 s trajectory" if c["name"] == "cube" else "at x0")}
    if c["name"] == "cube":  # NumPy's cost depends on how many f_i are active (at x0 all six are)
        out["numpy_x0"] = ("per_step_extra", at(xt0), s.numpy_steps, "NumPy at x0 (h = 0): all six f_i active")
    else:
        x_in = np.r_[model.reference(0.0)[0], np.zeros(6), c["system"].theta_hat0, 0.0]
        out["numpy_inside"] = ("per_step_extra", at(x_in), s.numpy_steps,
                               "NumPy at a state inside all regions (eta = eta_o, v = 0): no active f_i")
    return out


def _casadi_workloads(c):
    """The CasADi VM and the compiled step called from Python once per step."""
    s, h, xt0 = c["settings"], c["h"], c["xt0"]

    def loop(fn, n, carry_numpy=False):
        def run():
            if carry_numpy:
                x = xt0
                for _ in range(n):
                    x = np.array(fn(x, h)).ravel()
            else:
                x = ca.DM(xt0)
                for _ in range(n):
                    x = fn(x, h)
        return per_step_us(run, n)

    ext, vm_roll = c["lib"]["rk4_step"], rollout_function(c["step"], STEPS_PER_SAMPLE, SAMPLES_PER_CHUNK, "vm_rollout")
    return {
        "vm": ("per_step", loop(c["step"], s.vm_steps), s.vm_steps,
               "MX rk4_step (4 calls of the SX closed_loop), DM state carried"),
        "vm_sx": ("per_step", loop(c["step"].expand(), s.vm_steps), s.vm_steps, "rk4_step.expand(): one SX function"),
        "external": ("per_step", loop(ext, s.external_steps), s.external_steps, "DM state carried from call to call"),
        "external_np": ("per_step", loop(ext, s.external_steps // 4, carry_numpy=True), s.external_steps // 4,
                        "np.array(f(x, h)).ravel() each step"),
        "vm_rollout": ("per_step", per_step_us(lambda: vm_roll(xt0, h), 1000), 1000,
                       "the same rollout function run by the CasADi VM"),
    }


def _c_workloads(c):
    """The compiled rollout from Python (as the Simulator calls it, and variants) and the pure C loops."""
    s, h, xt0, lib, loops = c["settings"], c["h"], c["xt0"], c["lib"], c["loops"]
    n_roll = s.rollout_seconds * 1000
    roll = lib["rollout_chunk"]
    sim_call, watched_call = chunk_caller(roll), chunk_caller(lib["rollout_chunk_watched"])

    def rollout_run(h_=h, times=2, call=sim_call):
        def once():
            x = xt0
            for _ in range(s.rollout_seconds):
                x = call(x, h_)[-1]
        return [per_step_us(once, n_roll)()[0] for _ in range(times)]

    def rollout_np():
        x = xt0
        for _ in range(s.rollout_seconds):
            x = np.array(roll(x, h))[:, -1]

    def call_only():
        for x in c["traj"][:-1]:               # the 65 chunk start states of the trajectory
            roll(x, h)                          # the output stays a casadi.DM

    def pure_c(h_=h, program=loops["step"]):
        ns, _ = program.run(xt0, h_, n_roll, max(1, s.c_reps // s.reps))
        return [v / 1000 for v in ns]

    out = {
        "rollout": ("per_step", rollout_run, n_roll,
                    f"65 calls of 1000 steps (the Simulator's chunk) through {ROLLOUT_PATH}"),
        "rollout_watched": ("per_step_extra", lambda: rollout_run(call=watched_call), n_roll,
                            "the same rollout with the per-step sanity checks (step_watch), as the Simulator "
                            "compiles it"),
        "rollout_np": ("per_step_extra", per_step_us(rollout_np, n_roll), n_roll,
                       "65 calls, output returned as a DM and converted with np.array (the earlier Simulator)"),
        "pure_c": ("per_step", pure_c, n_roll, f"{n_roll} steps per repeat, clock_gettime, no Python"),
        "pure_c_rollout": ("per_step_extra", lambda: pure_c(program=loops["chunk"]), n_roll,
                           "C main calling the generated rollout_chunk 65 times (no Python)"),
        "pure_c_rollout_so": ("per_step_extra", lambda: pure_c(program=loops["chunk_so"]), n_roll,
                              "the same, with the generated code built as compile_functions builds it "
                              "(-O3 -fPIC -shared) and linked"),
        "rollout_call_only": ("per_step_extra", per_step_us(call_only, n_roll), n_roll,
                              "rollout_chunk from Python on the 65 chunk start states, output left as a DM"),
    }
    if c["name"] == "cube":  # the h = 0 protocol of the paper config, checked on the tuned one
        out["pure_c_h0"] = ("per_step_extra", lambda: pure_c(0.0), n_roll,
                            "pure C loop with h = 0 at x0 (the paper-config protocol)")
        out["rollout_h0"] = ("per_step_extra", lambda: rollout_run(0.0), n_roll, "whole rollout with h = 0 at x0")
    return out


def _check_final_states(rec, name, loops, xt0, h, traj, n_roll):
    finals = [loops[k].run(xt0, h, n_roll, 1)[1] for k in ("step", "chunk", "chunk_so")]
    diff = float(max(np.max(np.abs(f - traj[-1]) / (1 + np.abs(traj[-1]))) for f in finals))
    rec.add("check", name, "pure_c_vs_rollout", "max relative difference of the final state", "1", [diff],
            n=n_roll)
    say(f"  check: pure C loop vs rollout_chunk after {n_roll} steps: max difference {diff:.1e}")


def numpy_anatomy(rec, model, x):
    """Where the NumPy closed loop spends its time: one evaluation, Python calls per evaluation, the
    cost of a few of the small-array NumPy calls it makes."""
    import cProfile
    import pstats
    import timeit

    n = 300
    rec.add("numpy_anatomy", "cube", "evaluation", "one closed-loop evaluation at x0", "us",
            [t / n * 1e6 for t in timed_s(lambda: [model(0.0, x) for _ in range(n)], 3)])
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

