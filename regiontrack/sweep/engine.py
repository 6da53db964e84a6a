"""Run many configs: group by structure, compile once per group, batch runs through one C call.

Grouping.  A run's overrides split in three kinds:

- the initial state (``initial_state.eta``, ``initial_state.v``): x0 is an input of the
  compiled rollout, so these never need a new library;
- runtime parameters: a swept key path that :mod:`regiontrack.parametric` can make an entry
  of the input ``p`` (gains, region sizes, theta_hat(0), vehicle parameters ...; see
  ``parametric.SUPPORTED_PATHS``) is marked in the group's ``parameters:``, so runs that
  differ only in such values share one library and each run passes its own p
  (``System.parameter_vector``), checked against the schema per run;
- everything else changes the generated C (structural), so runs are grouped by a hash of
  their config with the parametric values at the base's and without the initial state (and
  without name, description and plots, which do not reach the C); each group is compiled
  once (the compile cache, regiontrack.compiled, is content-hashed, so a group seen before costs no compile at all).

Which swept keys become runtime parameters is decided per structural group: a key is marked
if its values have the base value's shape and the build accepts the mark (``parametric``
refuses some combinations, e.g. vehicle parameters with ``plant.current``; such a key is
structural in that group).  It depends only on the sweep, never on which runs are left to do,
so a resumed sweep groups the same way.  A parametric run equals the run with the numbers
baked in to rounding (CasADi folds constants), and bit for bit the run of its reproduce file
(which keeps the ``parameters:`` marks).

Batching.  For RK4 a group's library holds, besides the functions of
:class:`~regiontrack.simulation.Simulator`, ``rollout_batch``: ``rollout_chunk`` mapped
over M columns of [x; t] (and of p) (``casadi.Function.map`` with ``serial``, ``thread`` or
``openmp``), so M runs advance one chunk in one call into C.  Divergence is checked per
run and chunk exactly as the Simulator does; a diverged run stops being recorded (its
column keeps being fed its last good state) and becomes a row with status ``diverged``.
Other integrators run one ``Simulator.run(p=, x0=)`` per run on the group's library.

Reduction on the worker.  A batch returns one row per run (overrides, status, message,
flattened metrics): never a trajectory.  A worker holds at most the M state histories of
its batch (M x samples x (nx + 1) doubles: 1.1 MiB per run for 65 s of the cube at 10 ms)
plus one run's outputs at a time (3.2 MiB), whatever the sweep's size.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import os
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..compiled import CompiledLibrary, compile_functions, default_cache_dir, file_sha256, load_functions
from ..state import ETA, V
from .spec import STATE_KEYS, Sweep, SweepRun, get_key_path, parse_key_path, set_key_path

__all__ = ["Group", "LibrarySpec", "group_runs", "compile_group", "run_batch", "flatten_metrics",
           "structure_key", "is_state_key", "parametric_candidates", "MAP_MODES", "REDUCERS"]

#: Reducers a sweep file may name (``reduce: {name: ..., options: {...}}``): "module:function",
#: called on the worker as ``function(system=, config=, results=, options=) -> {column: number}``
#: for every run that has results; the columns join the run's row.  Only registered names run
#: (a sweep file names no code of its own); register more from Python before ``run_sweep``.
REDUCERS = {"energy": "regiontrack.study.energy:sweep_metrics",
            "energy_paper_law": "regiontrack.study.paper_law:sweep_metrics"}

#: how ``rollout_batch`` evaluates its M columns (casadi map parallelization)
MAP_MODES = ("serial", "thread", "openmp")

#: metrics that are prose, or recorded elsewhere in the row
_SKIPPED_METRICS = {"status", "message", "wall_time_s", "regiontrack_version", "entry_tolerance_meaning",
                    "peaks_note"}


def is_state_key(path: str) -> bool:
    """True if ``path`` only changes x0 (an input of the compiled rollout)."""
    return any(path == k or path.startswith(k + "[") for k in STATE_KEYS)


def structure_key(config: dict) -> str:
    """A hash of everything in a config that reaches the generated C (all but x0 and labels)."""
    reduced = {k: v for k, v in config.items() if k not in ("initial_state", "name", "description", "plots")}
    return hashlib.sha256(json.dumps(reduced, sort_keys=True).encode()).hexdigest()[:16]


def config_hash(config: dict) -> str:
    return hashlib.sha256(json.dumps(config, sort_keys=True).encode()).hexdigest()[:16]


@dataclass
class LibrarySpec:
    """Where a worker finds a group's compiled library (path in a shared cache, or bytes)."""

    name: str
    path: str
    sha256: str
    functions: list[str]


@dataclass
class Group:
    """Runs that share one compiled library."""

    key: str
    config: dict                    # the group's config (structural overrides applied; base initial state;
                                    # the runtime parameters it marks in ``parameters``, at the base's values)
    runs: list[SweepRun] = field(default_factory=list)
    library: LibrarySpec | None = None
    parametric: list[str] = field(default_factory=list)   # swept key paths passed as p


def _leaf_paths(value, path: str) -> list[str] | None:
    """The key paths of every number in ``value`` under ``path`` (None if it holds other things)."""
    from ..parametric import _constant, _format_path, _leaves

    if isinstance(value, bool) or value is None:
        return None
    leaves = _leaves(value, parse_key_path(path))
    if not leaves:
        return None
    if isinstance(value, (list, dict)):   # every entry a number (a string expression of t is structural)
        flat = value.values() if isinstance(value, dict) else value
        if any(_constant(v) is None and not isinstance(v, (list, dict)) for v in flat):
            return None
    return sorted(_format_path(p) for p, _ in leaves)


def parametric_candidates(sweep: Sweep) -> list[str]:
    """Swept key paths that could be runtime parameters: every number in them is of a supported
    kind (``parametric.SUPPORTED_PATHS``), and every run's value has the base value's shape."""
    from ..parametric import SUPPORTED_PATHS

    out = []
    for key in sweep.axes:
        if is_state_key(key):
            continue
        base = _leaf_paths(get_key_path(sweep.base, key), key)
        if not base or not all(any(re.fullmatch(pat, leaf) for pat in SUPPORTED_PATHS) for leaf in base):
            continue
        if key in sweep.spec.grid or key in sweep.spec.zip:
            values = sweep.spec.grid.get(key) or sweep.spec.zip.get(key) or []
            if any(_leaf_paths(v, key) != base for v in values):
                continue
        else:
            dist = sweep.spec.random[key]
            if dist.seed is not None or (dist.choice is not None
                                         and any(_leaf_paths(v, key) != base for v in dist.choice)):
                continue
            drawn = dist.draw(np.random.default_rng(0))
            if _leaf_paths(drawn, key) != base:
                continue
        out.append(key)
    return out


def _accepted(config: dict, candidates: list[str]) -> list[str]:
    """The candidates the build accepts as runtime parameters of ``config`` (greedily, in order)."""
    from ..config import ConfigError, load_config
    from ..parametric import symbolize

    marked = list(config.get("parameters") or [])

    def accepts(keys) -> bool:
        try:
            symbolize(load_config(dict(config, parameters=marked + keys)))
        except (ConfigError, ValueError):
            return False
        return True

    if not candidates or accepts(candidates):   # the usual case: one trial
        return list(candidates)
    accepted: list[str] = []
    for key in candidates:
        if accepts(accepted + [key]):
            accepted.append(key)
    return accepted


def group_runs(sweep: Sweep, runs: list[SweepRun]) -> list[Group]:
    """Group ``runs`` by structure, in order of their first run (see the module docstring)."""
    candidates = parametric_candidates(sweep)
    decided: dict[str, list[str]] = {}     # pre-group (structural overrides but candidates) -> accepted keys
    groups: dict[str, Group] = {}
    for run in runs:
        cfg = copy.deepcopy(sweep.base)
        for key, value in run.overrides.items():
            if not is_state_key(key) and key not in candidates:
                set_key_path(cfg, key, value)
        pre = structure_key(cfg)
        if pre not in decided:
            decided[pre] = _accepted(cfg, [k for k in candidates if k in run.overrides])
        accepted = decided[pre]
        for key in candidates:
            if key in run.overrides and key not in accepted:
                set_key_path(cfg, key, run.overrides[key])
        if accepted:
            cfg["parameters"] = list(cfg.get("parameters") or []) + accepted
        key = structure_key(cfg)
        if key not in groups:
            groups[key] = Group(key, cfg, parametric=accepted)
        groups[key].runs.append(run)
    return list(groups.values())


# ----------------------------------------------------------------------------- compiled functions
def _library_name(config: dict, batch: int, map_mode: str) -> str:
    stem = re.sub(r"\W", "_", str(config.get("name", "sweep")))
    return f"rt_sweep_{stem}"[:48] + (f"_m{batch}{map_mode[0]}" if batch > 1 else "")


def _functions(simulator, batch: int, map_mode: str):
    """The Simulator's functions plus ``rollout_batch`` (RK4 and batch > 1)."""
    import casadi as ca

    funcs = simulator.functions()
    if simulator.sim.integrator == "rk4" and batch > 1:
        rollout = next(f for f in funcs if f.name() == "rollout_chunk")
        xt = ca.MX.sym("xt", rollout.size1_in(0), batch)
        h = ca.MX.sym("h")
        p = [ca.MX.sym("p", rollout.size1_in(2), batch)] if rollout.n_in() > 2 else []   # a p per column
        mapped = rollout.map(batch, map_mode)
        outs = mapped(xt, h, *p)
        outs = list(outs) if isinstance(outs, (list, tuple)) else [outs]
        funcs.append(ca.Function("rollout_batch", [xt, h, *p], outs, ["xt0", "h", "p"][:2 + len(p)],
                                 rollout.name_out()))
    return funcs


def _flags(map_mode: str) -> tuple[str, ...]:
    return ("-O3", "-fopenmp") if map_mode == "openmp" else ("-O3",)


def compile_group(config: dict, batch: int, map_mode: str = "serial",
                  cache_dir=None) -> tuple[LibrarySpec, CompiledLibrary]:
    """Build and compile a group's library (a cache hit when it was compiled before)."""
    from ..dop853 import c_sources
    from ..simulation import Simulator
    from ..system import build

    simulator = Simulator(build(config), cache_dir=cache_dir, progress=False)
    funcs = _functions(simulator, batch, map_mode)
    name = _library_name(config, batch, map_mode)
    # dop853/auto: the hand-written DOP853 driver is part of the library (regiontrack.dop853)
    sources = c_sources() if simulator.sim.integrator in ("dop853", "auto") else None
    library = compile_functions(funcs, name, cache_dir=cache_dir, flags=_flags(map_mode), c_sources=sources)
    spec = LibrarySpec(name, str(library.path), file_sha256(library.path), [f.name() for f in funcs])
    return spec, library


# ----------------------------------------------------------------------------- worker side
class _GroupRuntime:
    """What a worker keeps per group: the built system, a Simulator bound to the loaded library."""

    def __init__(self, config: dict, library: CompiledLibrary, batch: int):
        import casadi as ca

        from ..config import load_config
        from ..simulation import Simulator
        from ..system import build

        self.config = load_config(config)
        self.system = build(self.config)
        self.simulator = Simulator(self.system, progress=False)
        self.simulator.library = library
        law = self.system.law
        per_run = self.system.is_parametric and bool(ca.depends_on(law.eta_o, self.system.p))
        # a stand-in with the reference Function's call signature, shared by the runs of a batch
        self.simulator._reference = _SharedReference(self.simulator._reference, per_run)  # type: ignore[assignment]
        self.batch = batch
        self.batch_call = None
        if "rollout_batch" in library.functions:
            from ..simulation import ZeroCopyCall

            self.batch_call = ZeroCopyCall(library["rollout_batch"])


class _SharedReference:
    """eta_o at a chunk's sample times (the Simulator's sanity check), evaluated once per chunk for
    all the runs of a batch, which share the times (measured: 0.6 of the 1.5 s the checks took for
    25 runs of the cube)."""

    def __init__(self, function, depends_on_p: bool = False):
        self.function = function
        self.depends_on_p = depends_on_p    # eta_o is a function of runtime parameters: key on p too
        self.key = None
        self.value = None

    def __call__(self, times, *p):
        key = np.asarray(times).tobytes() + (np.asarray(p[0]).tobytes() if p and self.depends_on_p else b"")
        if key != self.key:
            self.key, self.value = key, self.function(times, *p)
        return self.value


_RUNTIMES: dict[str, _GroupRuntime] = {}   # per worker process: group key -> runtime
_MAX_RUNTIMES = 64


def _received_library(spec: LibrarySpec, data: bytes, cache_dir) -> Path:
    """Write library bytes sent by the client into this machine's cache (once) and return the path."""
    root = Path(cache_dir) if cache_dir else default_cache_dir()
    path = root.expanduser() / "sweep-received" / f"{spec.name}-{spec.sha256[:16]}" / f"{spec.name}.so"
    if not (path.is_file() and file_sha256(path) == spec.sha256):
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        tmp.write_bytes(data)
        os.replace(tmp, path)
    return path


def _load_library(spec: LibrarySpec, data: bytes | None, cache_dir) -> CompiledLibrary | None:
    start = time.perf_counter()
    path = Path(spec.path)
    if not (path.is_file() and file_sha256(path) == spec.sha256):
        if data is None:
            return None
        path = _received_library(spec, data, cache_dir)
    functions = load_functions(path, spec.name, spec.functions)
    return CompiledLibrary(name=spec.name, path=path, source_path=path.with_suffix(".c"), functions=functions,
                           cache_hit=True, generate_seconds=0.0, compile_seconds=0.0,
                           load_seconds=time.perf_counter() - start, key=spec.sha256)


def _runtime(task: dict, library_data: bytes | None) -> _GroupRuntime:
    key = f"{task['group_key']}-{task['batch']}-{task['map_mode']}"
    runtime = _RUNTIMES.get(key)
    if runtime is None:
        library = None
        if task.get("library") is not None:
            library = _load_library(LibrarySpec(**task["library"]), library_data, task.get("cache_dir"))
        if library is None:   # a group of one batch: compiled here (in parallel with other workers' groups)
            _, library = compile_group(task["config"], task["batch"], task["map_mode"], task.get("cache_dir"))
        if len(_RUNTIMES) >= _MAX_RUNTIMES:
            _RUNTIMES.pop(next(iter(_RUNTIMES)))
        runtime = _RUNTIMES[key] = _GroupRuntime(task["config"], library, task["batch"])
    return runtime


def _initial_state(runtime: _GroupRuntime, base_state: dict, overrides: dict, p=None):
    """x0 of one run (the group's x0 at its p, with eta and v replaced) and its initial_state block."""
    from ..config import InitialStateConfig

    state = {"initial_state": copy.deepcopy(base_state)}
    for key, value in overrides.items():
        if is_state_key(key):
            set_key_path(state, key, value)
    checked = InitialStateConfig.model_validate(state["initial_state"])
    x0 = runtime.system.x0_for(p)   # theta_hat(0) may be a runtime parameter
    x0[ETA] = checked.eta_values()
    x0[V] = checked.v
    return x0, state["initial_state"]


def _parameters(runtime: _GroupRuntime, task: dict, overrides: dict):
    """(p, the run's numeric Config) of one run: the group's runtime parameters at the run's values,
    validated against the schema (ConfigError naming the key path); (empty, the group's) otherwise."""
    system = runtime.system
    if not system.is_parametric:
        return np.zeros(0), runtime.config
    values = {k: overrides[k] for k in task.get("parametric", ()) if k in overrides}
    p = system.parameter_vector(values, validate=False)
    return p, system.parameter_layout.config_for(p)


def run_batch(task: dict, library_data: bytes | None = None) -> list[dict]:
    """Run the runs of one batch (one group) and return their rows; the unit of work of every executor.

    ``task``: group_key, config, library (LibrarySpec as dict or None), batch, map_mode, cache_dir,
    runs [(run_id, seed, overrides)], trajectories (folder or None), decimate.
    """
    from ..config import ConfigError

    start = time.perf_counter()
    try:
        runtime = _runtime(task, library_data)
    except Exception as exc:   # the group cannot be built or loaded: every run is a failed row
        message = f"the group could not be built: {type(exc).__name__}: {str(exc).splitlines()[0][:300]}"
        return [_row(task, run, "failed", message, {}, 0.0) for run in task["runs"]]
    prepared, rows = [], {}
    for run in task["runs"]:
        run_id, _seed, overrides = run
        try:
            p, run_cfg = _parameters(runtime, task, overrides)
        except (ConfigError, ValueError, KeyError) as exc:
            text = str(exc).replace("\n", " ")
            rows[run_id] = _row(task, run, "invalid", f"runtime parameters: {text[:300]}", {}, 0.0)
            continue
        try:
            x0, state = _initial_state(runtime, task["config"]["initial_state"], overrides, p)
            prepared.append((run, x0, p, run_cfg, state))
        except (ConfigError, ValueError, KeyError) as exc:
            text = str(exc).replace("\n", " ")
            rows[run_id] = _row(task, run, "invalid", f"initial state: {text[:300]}", {}, 0.0)
    from ..metrics import compute_metrics

    finished = []
    runs = [(x0, p) for _, x0, p, _, _ in prepared]
    for (run, _x0, _p, run_cfg, state), result in zip(prepared, _simulate(runtime, runs)):
        try:
            metrics = compute_metrics(run_cfg, result)
            if task.get("reduce"):
                metrics["reduced"] = _reducer(task["reduce"]["name"])(
                    system=runtime.system, config=run_cfg, results=result, options=task["reduce"]["options"])
            status, message = result.status, result.message
            if task.get("trajectories"):
                _save_trajectory(Path(task["trajectories"]), run[0], result, task.get("decimate", 10))
        except Exception as exc:   # a metric that cannot be computed must not lose the sweep
            metrics, status, message = {}, "failed", f"metrics failed: {type(exc).__name__}: {exc}"
        cfg = dict(task["config"], initial_state=state)
        if task.get("parametric"):   # the run's own values in place of the group's defaults
            cfg = copy.deepcopy(cfg)
            for key in task["parametric"]:
                if key in run[2]:
                    set_key_path(cfg, key, run[2][key])
        rows[run[0]] = _row(task, run, status, message, metrics, 0.0, config_hash(cfg))
        finished.append(run[0])
        del result
    per_run = (time.perf_counter() - start) / max(len(task["runs"]), 1)
    for run_id in finished:
        rows[run_id]["wall_s"] = per_run
    return [rows[run[0]] for run in task["runs"]]


def _reducer(name: str):
    import importlib

    module, _, attr = REDUCERS[name].partition(":")
    return getattr(importlib.import_module(module), attr)


def _simulate(runtime: _GroupRuntime, runs: list[tuple[np.ndarray, np.ndarray]]):
    """Results of each (x0, p), one at a time (a generator: one run's outputs in memory at once),
    batched through ``rollout_batch`` where it exists, else one ``Simulator.run(p=, x0=)`` each
    on the group's library."""
    if not runs:
        return
    if runtime.batch_call is not None:
        for i in range(0, len(runs), runtime.batch):
            yield from _rollout_batch(runtime, runs[i:i + runtime.batch])
        return
    for x0, p in runs:
        yield runtime.simulator.run(p=p if runtime.system.is_parametric else None, x0=x0)


def _rollout_batch(runtime: _GroupRuntime, runs: list[tuple[np.ndarray, np.ndarray]]):
    """Advance up to M runs together, a chunk per call into C, checking each run as Simulator.run does."""
    from ..simulation import Results, _advice

    sim = runtime.simulator
    batch_call, library = runtime.batch_call, sim.library
    if batch_call is None or library is None:
        raise RuntimeError("_rollout_batch needs the group's compiled rollout_batch and library")
    system, cfg = runtime.system, sim.sim
    m, n = runtime.batch, len(runs)
    k = sim.samples_per_chunk
    nxt = system.nx + 1
    total = int(round(cfg.duration / cfg.output_step))
    xt = np.zeros((m, nxt))
    xt[:n, :-1] = np.asarray([x0 for x0, _ in runs])
    xt[n:] = xt[0]                      # padding columns: copies of the first run, discarded
    parametric = system.is_parametric
    P = np.zeros((m, system.n_p))       # the runs' p, a row each (a column of p in C)
    if parametric:
        P[:n] = np.asarray([p for _, p in runs])
        P[n:] = P[0]
    history = np.empty((n, total + 1, nxt))
    history[:, 0] = xt[:n]
    end = np.full(n, total + 1)         # number of valid samples per run
    status = ["completed"] * n
    message = [""] * n
    start = time.perf_counter()
    for j in range(n):
        sim.p = P[j]
        bad, reason = sim._first_divergent(xt[j:j + 1])
        if bad is not None:
            end[j], status[j], message[j] = 1, "diverged", f"the initial state is unusable: {reason}"
    active = np.array([s == "completed" for s in status] + [False] * (m - n))
    done = 0
    while done < total and active.any():
        # in: (m, nx + 1); out: (m * k, nx + 1), run j in rows j*k.., and the step watch
        with np.errstate(all="ignore"):
            XT, *watch = batch_call(xt, cfg.step, *([P] if parametric else []))
        chunks = XT.reshape(m, k, nxt)
        watches = watch[0].reshape(m, k, -1) if watch else None
        take = min(k, total - done)
        for j in np.flatnonzero(active[:n]).tolist():
            sim.p = P[j]
            chunk = chunks[j, :take]
            # the checks of Simulator.run: at the samples, then after every step (the watch output)
            bad, reason = sim._first_divergent(chunk, previous_pitch=xt[j, 4])
            sim._step_watch = watches[j] if watches is not None else None
            step_row, step_reason = sim._first_failed_step(take)
            if step_row is not None and (bad is None or step_row <= bad):
                bad, text = step_row, f"simulation diverged {step_reason}. "
            elif bad is not None:
                text = f"simulation diverged at t = {chunk[bad, -1]:.6g} s: {reason}. "
            if bad is not None:
                history[j, done + 1:done + 1 + bad] = chunk[:bad]
                end[j] = done + 1 + bad
                status[j] = "diverged"
                message[j] = text + _advice(cfg)
                active[j] = False
                continue
            history[j, done + 1:done + 1 + take] = chunk
            xt[j] = chunk[-1]
        done += take
    simulate_s = (time.perf_counter() - start) / n
    tol = system.config.metrics.entry_tolerance
    for j in range(n):   # the outputs of one run at a time
        sim.p = P[j]
        h = history[j, :end[j]]
        t, x = h[:, -1], h[:, :-1]
        post = time.perf_counter()
        outputs = sim._outputs(library, t, x)
        timings = {"simulate": simulate_s, "outputs": time.perf_counter() - post}
        inside = outputs["task_f"] <= tol * outputs["task_grad_norm"]   # as in Simulator.run
        yield Results(t=t, x=x, outputs=outputs, parameter_names=system.parameter_names, status=status[j],
                      message=message[j], timings=timings, inside=inside, entry_tolerance=tol)


def _save_trajectory(folder: Path, run_id: int, result, decimate: int) -> None:
    """A decimated trajectory (every ``decimate``-th sample and the last) written by the worker itself."""
    folder.mkdir(parents=True, exist_ok=True)
    idx = np.unique(np.r_[np.arange(0, len(result.t), max(1, int(decimate))), len(result.t) - 1])
    path = folder / f"run-{run_id:06d}.npz"
    tmp = folder / f".run-{run_id:06d}.{os.getpid()}.tmp"
    with open(tmp, "wb") as fh:
        np.savez_compressed(fh, t=result.t[idx], eta=result.eta[idx], v=result.v[idx],
                            theta_hat=result.theta_hat[idx], tau=result.outputs["tau"][idx],
                            eta_o=result.outputs["eta_o"][idx], status=np.array(result.status))
    os.replace(tmp, path)


# ----------------------------------------------------------------------------- rows
def flatten_metrics(metrics: dict, prefix: str = "") -> dict:
    """metrics.json as flat columns: ``all_inside.settle_s``, ``peak_abs_tau.X`` ... (None -> NaN)."""
    out = {}
    for key, value in metrics.items():
        if not prefix and key in _SKIPPED_METRICS:
            continue
        if not prefix and key == "reduced":     # a reducer's columns, named as it names them
            out.update(flatten_metrics(value, "\0"))
            continue
        name = key if prefix == "\0" else (f"{prefix}.{key}" if prefix else key)
        if isinstance(value, dict):
            out.update(flatten_metrics(value, name))
        elif isinstance(value, str):
            continue                      # notes and rules: prose, the same in every row
        elif isinstance(value, bool):
            out[name] = value
        elif value is None:
            out[name] = math.nan
        elif isinstance(value, (int, float)):
            out[name] = float(value)
    return out


def override_columns(overrides: dict) -> dict:
    """One column per swept scalar: ``initial_state.eta[0]`` ... for vector values."""
    out = {}
    for key, value in overrides.items():
        if isinstance(value, list) and all(isinstance(v, (int, float, str)) for v in value):
            for i, v in enumerate(value):
                out[f"{key}[{i}]"] = v
        elif isinstance(value, (list, dict)):
            out[key] = json.dumps(value)
        else:
            out[key] = value
    return out


def _row(task, run, status, message, metrics, wall, cfg_hash="") -> dict:
    run_id, seed, overrides = run
    row = {"run_id": int(run_id), "seed": int(seed), "config_hash": cfg_hash, "structure": task["group_key"],
           "status": status, "message": message}
    row.update(override_columns(overrides))
    row.update(flatten_metrics(metrics))
    row["wall_s"] = float(wall)
    return row
