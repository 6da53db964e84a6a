"""The unit of work of every executor: a batch of runs of one group in, their rows out.

:func:`run_batch` runs on a worker (or in the client for ``workers=1``): it gets the group's
library (:mod:`regiontrack.sweep.library`; from the shared cache folder or bytes from the
client, compiled here only for a group of one batch), checks each run's runtime parameters and
initial state against the schema, advances RK4 runs together through one compiled call per chunk
(:mod:`regiontrack.sweep.batch`; other integrators run ``Simulator.run(p=, x0=)`` per run on the
group's library) and reduces every run to its row on the worker: overrides, status, message,
flattened metrics and a reducer's columns (:mod:`regiontrack.sweep.rows`).  Never a trajectory:
``--save-trajectories`` writes them from the worker itself.

Grouping (which runs share a library) is :mod:`regiontrack.sweep.grouping`.
"""

from __future__ import annotations

import copy
import os
import time
from pathlib import Path

import numpy as np

from ..state import ETA, V
from .grouping import Group, config_hash, group_runs, is_state_key, parametric_candidates, structure_key
from .library import MAP_MODES, LibrarySpec, compile_group, load_library
from .rows import flatten_metrics, make_row, override_columns
from .spec import set_key_path

__all__ = ["Group", "LibrarySpec", "group_runs", "compile_group", "run_batch", "flatten_metrics",
           "override_columns", "structure_key", "is_state_key", "parametric_candidates", "MAP_MODES", "REDUCERS"]

#: Reducers a sweep file may name (``reduce: {name: ..., options: {...}}``): "module:function",
#: called on the worker as ``function(system=, config=, results=, options=) -> {column: number}``
#: for every run that has results; the columns join the run's row.  Only registered names run
#: (a sweep file names no code of its own); register more from Python before ``run_sweep``.
REDUCERS = {"energy": "regiontrack.study.energy.runs:sweep_metrics",
            "energy_paper_law": "regiontrack.study.paper_law:sweep_metrics"}


class _GroupRuntime:
    """What a worker keeps per group: the built system, a Simulator bound to the loaded library
    and the batched calls."""

    def __init__(self, config: dict, library, batch: int, with_row_outputs: bool):
        import casadi as ca

        from ..config import load_config
        from ..simulation import Simulator, ZeroCopyCall
        from ..system import build

        self.config = load_config(config)
        self.system = build(self.config)
        self.simulator = Simulator(self.system, progress=False)
        self.simulator.library = library
        self.batch = batch
        self.batch_call = self.outputs_call = None
        law = self.system.law
        self.reference_depends_on_p = bool(self.system.is_parametric and ca.depends_on(law.eta_o, self.system.p))
        if "rollout_batch" in library.functions:
            self.batch_call = ZeroCopyCall(library["rollout_batch"])
            if with_row_outputs:
                self.outputs_call = ZeroCopyCall(library["outputs_batch"])

    def row_outputs(self, history, end, P):
        from .batch import row_outputs

        return row_outputs(self.outputs_call, self.simulator.samples_per_chunk, self.batch, history, end, P)


_RUNTIMES: dict[str, _GroupRuntime] = {}   # per worker process: group key -> runtime
_MAX_RUNTIMES = 64


def _runtime_key(task: dict) -> str:
    return f"{task['group_key']}-{task['batch']}-{task['map_mode']}-{bool(task.get('reduce'))}"


def preload(task: dict, library) -> None:
    """Build the runtime of ``task``'s group here (in the client), so that workers forked from this
    process afterwards (a process pool, a LocalCluster) start with it instead of each building it
    (load_config, build, Simulator: about 1 s of CPU per worker and group for the cube)."""
    key = _runtime_key(task)
    if key not in _RUNTIMES and len(_RUNTIMES) < _MAX_RUNTIMES:
        _RUNTIMES[key] = _GroupRuntime(task["config"], library, task["batch"], not task.get("reduce"))


def _runtime(task: dict, library_data: bytes | None) -> _GroupRuntime:
    key = _runtime_key(task)
    runtime = _RUNTIMES.get(key)
    if runtime is None:
        library = None
        if task.get("library") is not None:
            library = load_library(LibrarySpec(**task["library"]), library_data, task.get("cache_dir"))
        if library is None:   # a group of one batch: compiled here (in parallel with other workers' groups)
            _, library = compile_group(task["config"], task["batch"], task["map_mode"], task.get("cache_dir"))
        if len(_RUNTIMES) >= _MAX_RUNTIMES:
            _RUNTIMES.pop(next(iter(_RUNTIMES)))
        runtime = _RUNTIMES[key] = _GroupRuntime(task["config"], library, task["batch"], not task.get("reduce"))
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


def _prepare(runtime: _GroupRuntime, task: dict, rows: dict) -> list[tuple]:
    """(run, x0, p, run config, initial_state block) of every run whose p and x0 are valid; an
    'invalid' row for each other run."""
    from ..config import ConfigError

    prepared = []
    for run in task["runs"]:
        what = "runtime parameters"
        try:
            p, run_cfg = _parameters(runtime, task, run[2])
            what = "initial state"
            x0, state = _initial_state(runtime, task["config"]["initial_state"], run[2], p)
        except (ConfigError, ValueError, KeyError) as exc:
            text = str(exc).replace("\n", " ")
            rows[run[0]] = make_row(task["group_key"], run, "invalid", f"{what}: {text[:300]}", {})
            continue
        prepared.append((run, x0, p, run_cfg, state))
    return prepared


def _run_config_hash(task: dict, run, state: dict) -> str:
    """The hash of the run's own config (its values in place of the group's parametric defaults)."""
    cfg = dict(task["config"], initial_state=state)
    if task.get("parametric"):
        cfg = copy.deepcopy(cfg)
        for key in task["parametric"]:
            if key in run[2]:
                set_key_path(cfg, key, run[2][key])
    return config_hash(cfg)


def run_batch(task: dict, library_data: bytes | None = None) -> list[dict]:
    """Run the runs of one batch (one group) and return their rows; the unit of work of every executor.

    ``task``: group_key, config, library (LibrarySpec as dict or None), batch, map_mode, cache_dir,
    parametric, reduce, runs [(run_id, seed, overrides)], trajectories (folder or None), decimate.
    """
    from ..metrics import compute_metrics

    start = time.perf_counter()
    try:
        runtime = _runtime(task, library_data)
    except Exception as exc:   # the group cannot be built or loaded: every run is a failed row
        message = f"the group could not be built: {type(exc).__name__}: {str(exc).splitlines()[0][:300]}"
        return [make_row(task["group_key"], run, "failed", message, {}) for run in task["runs"]]
    rows: dict[int, dict] = {}
    prepared = _prepare(runtime, task, rows)
    finished = []
    reducer = _reducer(task["reduce"]["name"]) if task.get("reduce") else None
    for (run, _x0, _p, run_cfg, state), result in zip(prepared, _simulate(runtime, [(x0, p) for _, x0, p, _, _ in
                                                                                    prepared])):
        try:
            metrics = compute_metrics(run_cfg, result)
            if reducer is not None:
                metrics["reduced"] = reducer(system=runtime.system, config=run_cfg, results=result,
                                             options=task["reduce"]["options"])
            status, message = result.status, result.message
            if task.get("trajectories"):
                _save_trajectory(Path(task["trajectories"]), run[0], result, task.get("decimate", 10))
        except Exception as exc:   # a metric that cannot be computed must not lose the sweep
            metrics, status, message = {}, "failed", f"metrics failed: {type(exc).__name__}: {exc}"
        rows[run[0]] = make_row(task["group_key"], run, status, message, metrics, 0.0,
                                _run_config_hash(task, run, state))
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
    """Results of each (x0, p), one at a time (a generator), batched through ``rollout_batch``
    where it exists, else one ``Simulator.run(p=, x0=)`` each on the group's library."""
    from .batch import rollout_batch

    if not runs:
        return
    if runtime.batch_call is not None:
        for i in range(0, len(runs), runtime.batch):
            yield from rollout_batch(runtime, runs[i:i + runtime.batch])
        return
    for x0, p in runs:
        yield runtime.simulator.run(p=p if runtime.system.is_parametric else None, x0=x0)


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
