"""``rt.run_sweep``: expand, group, compile once per group, run batches on an executor, keep rows.

Executors (the unit of work is a batch of runs of one group, :func:`engine.run_batch`;
:mod:`regiontrack.sweep.executors`):

- ``serial``: in this process (``workers=1``);
- a process pool over the cores (``workers=N``, the default: ``os.cpu_count()``);
- Dask: ``dask="local"`` starts a ``distributed.LocalCluster`` of ``workers`` single-threaded
  processes, ``dask="tcp://host:port"`` connects to a running scheduler, and a
  ``distributed.Client`` can be passed as is.

Fault tolerance: a run that diverges or fails is a row with that status; a batch whose
worker died is submitted again (Dask reschedules it by itself; a broken process pool is
restarted), at most ``MAX_ATTEMPTS`` times; the store writes each run id once, so nothing
is duplicated.  Ctrl-C stops submitting, keeps every finished row and the output folder
resumes with ``resume=True`` (``--resume``).

Client memory: the client holds the run list (overrides only), the rows of at most
``flush_rows`` runs before they go to Parquet, and the ids of finished runs; trajectories
never leave the workers.  The client's own work per run is receiving a row and buffering it
(metrics, reducers and trajectories are computed on the workers), so on a machine with as
many workers as cores it competes for almost no CPU.
"""

from __future__ import annotations

import math
import os
import resource
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from ..config import ConfigError
from . import engine
from .engine import MAP_MODES, compile_group, group_runs
from .executors import Dask, Pool, make_executor
from .spec import Sweep, load_sweep_file
from .store import ResultStore

__all__ = ["run_sweep", "SweepOutput", "default_batch", "auto_map_mode", "usable_cores"]

#: how often one batch is submitted before its runs are reported as lost
MAX_ATTEMPTS = 4


@dataclass
class SweepOutput:
    out_dir: Path
    frame: object                     # pandas DataFrame of every row in the folder
    stats: dict = field(default_factory=dict)
    status: str = "completed"         # completed | interrupted | incomplete (some batches lost)


def usable_cores() -> int:
    """Cores this process may run on (its affinity mask; os.cpu_count() elsewhere)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def default_batch(n_runs: int, workers: int) -> int:
    """Runs per batch: about 4 batches per worker (load balance, and a batch that fails costs
    little), at most 32 (worker memory: about 2.5 MiB per run of 65 s at 10 ms samples, and past
    ~25 columns a wider call into C gains nothing; see benchmarks/results/sweep.md)."""
    return max(1, min(32, math.ceil(n_runs / (4 * max(workers, 1)))))


def auto_map_mode(workers: int, cores: int | None = None) -> str:
    """``openmp`` when every worker has two cores or more to itself (one worker on a multi-core
    machine), else ``serial``: with a worker per core, threads inside a batch only compete with
    the other workers (``thread`` never beat ``serial``; benchmarks/sweep.py measures all three)."""
    cores = usable_cores() if cores is None else cores
    return "openmp" if cores >= 2 * max(workers, 1) else "serial"


def run_sweep(sweep, out_dir, *, workers: int | None = None, dask=None, resume: bool = False,
              batch: int | None = None, map_mode: str = "auto", save_trajectories: bool = False,
              decimate: int = 10, cache_dir=None, progress: bool | None = None, summary: bool = True,
              flush_rows: int = 500) -> SweepOutput:
    """Run a sweep and write its rows, ``runs.csv``, ``summary.md`` and figures to ``out_dir``.

    Parameters
    ----------
    sweep : path, dict or :class:`~regiontrack.sweep.spec.Sweep`
        A sweep file (see :mod:`regiontrack.sweep.spec` and docs/sweeps.md).
    workers : int, optional
        Processes (default: the usable cores); 1 runs in this process.  With ``dask="local"``
        the LocalCluster's worker count.
    dask : None, "local", "tcp://host:port" or a ``distributed.Client``
    resume : bool
        Continue in a folder that holds rows of the same sweep, running only the missing runs.
    batch : int, optional
        Runs per unit of work and per call into C (default :func:`default_batch`).
    map_mode : "auto", "serial", "thread" or "openmp"
        How ``rollout_batch`` evaluates its columns (default :func:`auto_map_mode`).
    save_trajectories : bool
        Also write every run's trajectory, every ``decimate``-th sample, to ``out_dir/trajectories``.
    flush_rows : int
        Rows buffered before a Parquet part is written (also flushed every 10 s).

    Returns
    -------
    SweepOutput
        The DataFrame of every row in the folder, statistics of this invocation, and a status.
    """
    sweep = sweep if isinstance(sweep, Sweep) else load_sweep_file(sweep)
    workers = int(workers or usable_cores())
    map_mode = _checked_map_mode(map_mode, workers, dask)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    store = ResultStore(out_dir, sweep, resume=resume, flush_rows=flush_rows)
    todo = [r for r in sweep.runs() if r.run_id not in store.done]
    batch = int(batch or default_batch(len(sweep), workers))
    if batch < 1:
        raise ConfigError([("--batch", f"must be >= 1, got {batch}")])
    stats: dict[str, Any] = {"backend": None, "workers": workers, "batch": batch, "map_mode": map_mode,
                             "runs_in_sweep": len(sweep), "runs_before": len(store.done), "runs_todo": len(todo)}
    start = time.perf_counter()
    groups = group_runs(sweep, todo)
    stats["groups"] = len(groups)
    status, executor, bar, lost = "completed", None, None, []
    try:
        tasks = _tasks(sweep, groups, stats, out_dir, batch=batch, map_mode=map_mode, cache_dir=cache_dir,
                       decimate=decimate, save_trajectories=save_trajectories,
                       compile_here=lambda g: len(g.runs) > batch or (workers == 1 and dask in (None, False)),
                       preload=dask in (None, False, "local"))
        executor = make_executor(workers, dask)
        if isinstance(executor, Dask):   # workers on other machines get the library as bytes
            tasks = _with_library_bytes(executor, tasks)
        bar = _bar(len(todo), sweep.name, progress)
        stats["backend"] = executor.name
        lost = _execute(executor, tasks, store, bar)
        status = "incomplete" if lost else status
    except KeyboardInterrupt:
        status = "interrupted"
    finally:
        _close(bar, store, executor, status)
    wall = time.perf_counter() - start
    done_now = len(store.done) - stats["runs_before"]
    stats.update(wall_s=round(wall, 3), runs_done=done_now, runs_per_s=round(done_now / wall, 3) if wall else None,
                 lost_runs=lost[:100], client_peak_rss_mib=round(_peak_rss_mib(), 1), status=status)
    return _finish(out_dir, sweep, store, stats, summary)


def _checked_map_mode(map_mode: str, workers: int, dask) -> str:
    if map_mode == "auto":   # a Dask cluster's workers may sit on other machines: one thread each
        return "serial" if dask not in (None, False) else auto_map_mode(workers)
    if map_mode not in MAP_MODES:
        raise ConfigError([("--map", f"{map_mode!r} is not one of auto, {', '.join(MAP_MODES)}")])
    return map_mode


def _tasks(sweep: Sweep, groups, stats: dict, out_dir: Path, *, batch: int, map_mode: str, cache_dir, decimate: int,
           save_trajectories: bool, compile_here, preload: bool) -> list[tuple[dict, Any]]:
    """(task, None) per batch.  A group ``compile_here`` says so of (shared by batches) is compiled
    here, once, and with ``preload`` its runtime is built here too, before the workers are forked
    (:func:`engine.preload`); the other groups are compiled by the worker that gets their batch."""
    tasks, compiled, compile_s = [], 0, 0.0
    reduce = sweep.spec.reduce.model_dump() if sweep.spec.reduce else None
    for group in groups:
        library, lib = None, None
        if compile_here(group):
            spec, lib = compile_group(group.config, batch, map_mode, cache_dir)
            compiled += not lib.cache_hit
            compile_s += lib.compile_seconds + lib.generate_seconds
            library = asdict(spec)
        for i in range(0, len(group.runs), batch):
            runs = [(r.run_id, r.seed, r.overrides) for r in group.runs[i:i + batch]]
            tasks.append(({"group_key": group.key, "config": group.config, "library": library,
                           "parametric": group.parametric, "reduce": reduce, "batch": batch, "map_mode": map_mode,
                           "cache_dir": str(cache_dir) if cache_dir else None, "runs": runs, "decimate": decimate,
                           "trajectories": str(out_dir / "trajectories") if save_trajectories else None}, None))
        if lib is not None and preload:
            engine.preload(tasks[-1][0], lib)
    stats.update(libraries_compiled_by_client=compiled, client_compile_s=round(compile_s, 3))
    return tasks


def _with_library_bytes(executor, tasks: list[tuple[dict, Any]]) -> list[tuple[dict, Any]]:
    """The tasks with their library's bytes scattered to the cluster (once per library)."""
    scattered: dict[str, Any] = {}
    out = []
    for task, _ in tasks:
        spec = task["library"]
        if spec is not None and spec["sha256"] not in scattered:
            scattered[spec["sha256"]] = executor.scatter(Path(spec["path"]).read_bytes())
        out.append((task, scattered[spec["sha256"]] if spec is not None else None))
    return out


def _close(bar, store: ResultStore, executor, status: str) -> None:
    if bar is not None:
        bar.close()
    store.flush()
    if executor is not None:
        try:
            executor.close(wait=status != "interrupted")
        except Exception:   # a cluster torn down by Ctrl-C: nothing left to keep
            pass


def _finish(out_dir: Path, sweep: Sweep, store: ResultStore, stats: dict, summary: bool) -> SweepOutput:
    store.write_manifest({"last_invocation": stats})
    frame = store.write_csv()
    if summary and len(frame):
        from .report import write_summary

        write_summary(out_dir, sweep, frame, stats)
    return SweepOutput(out_dir, frame, stats, stats["status"])


def _execute(executor, tasks, store, bar) -> list[int]:
    """Run every task, resubmitting those whose worker died; return the run ids given up on."""
    remaining = dict(enumerate(tasks))
    attempts = {i: 0 for i in remaining}
    lost: list[int] = []
    while remaining:
        futures = {}
        for i, (task, data) in remaining.items():
            attempts[i] += 1
            futures[executor.submit(task, data)] = i
        for future in executor.as_completed(list(futures)):
            i = futures.pop(future)    # a finished batch's rows are held only until the store has them
            try:
                rows = future.result()
            except KeyboardInterrupt:
                raise
            except Exception as exc:
                if attempts[i] >= MAX_ATTEMPTS:
                    print(f"warning: a batch failed {attempts[i]} times ({type(exc).__name__}: {exc}); "
                          f"its runs are left for --resume", file=sys.stderr)
                    lost += [r[0] for r in remaining.pop(i)[0]["runs"]]
                if executor.lost(exc) and isinstance(executor, Pool):
                    executor.restart()   # every future of a broken pool is gone: resubmit what is left
                    break
                continue
            if i in remaining:
                del remaining[i]
                bar.update(store.add(rows))
    return lost


def _peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0   # KiB on Linux


def _bar(total, name, progress):
    from tqdm import tqdm

    from ..simulation import progress_enabled

    enabled = progress_enabled() if progress is None else progress
    return tqdm(total=total, desc=f"sweep {name}", unit="run", smoothing=0.1, disable=not enabled)
