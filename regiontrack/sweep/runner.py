"""``rt.run_sweep``: expand, group, compile once per group, run batches on an executor, keep rows.

Executors (the unit of work is a batch of runs of one group, :func:`engine.run_batch`):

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
never leave the workers.
"""

from __future__ import annotations

import math
import os
import resource
import sys
import time
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from ..config import ConfigError
from .engine import MAP_MODES, compile_group, group_runs, run_batch
from .spec import Sweep, load_sweep_file
from .store import ResultStore

__all__ = ["run_sweep", "SweepOutput", "default_batch"]

#: how often one batch is submitted before its runs are reported as lost
MAX_ATTEMPTS = 4


@dataclass
class SweepOutput:
    out_dir: Path
    frame: object                     # pandas DataFrame of every row in the folder
    stats: dict = field(default_factory=dict)
    status: str = "completed"         # completed | interrupted | incomplete (some batches lost)


def default_batch(n_runs: int, workers: int) -> int:
    """Runs per batch: about 8 batches per worker (load balance), at most 32 (worker memory)."""
    return max(1, min(32, math.ceil(n_runs / (8 * max(workers, 1)))))


# ----------------------------------------------------------------------------- executors
class _Serial:
    """Runs batches in this process, one at a time, when their results are asked for."""

    name = "serial"
    workers = 1

    def submit(self, task, data=None):
        future = Future()
        future.task = (task, data)
        return future

    def as_completed(self, futures):
        futures = list(futures)
        futures.reverse()
        while futures:                 # a finished future is dropped here once yielded (client memory)
            future = futures.pop()
            task, data = future.task
            del future.task
            try:
                future.set_result(run_batch(task, data))
            except Exception as exc:   # KeyboardInterrupt is not caught: it stops the sweep
                future.set_exception(exc)
            yield future

    def scatter(self, data):
        return None                    # same process: the library is read from the cache folder

    def lost(self, exc) -> bool:
        return False

    def restart(self):
        pass

    def close(self, wait: bool = True):
        pass


def _ignore_sigint():
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)   # the client handles Ctrl-C and stops the pool


def start_method() -> str:
    """How worker processes start: ``fork`` where the client has one thread (Linux), else ``forkserver``.

    Measured on the shared 2-core machine: a pool of 2 ready to run batches in 0.06 s with fork,
    2.9 s with forkserver (regiontrack preloaded), 6.2 s with spawn (each worker imports CasADi);
    a LocalCluster of 2 in 0.7 s with fork against 12 s with spawn.  Forking a process that runs
    other threads can deadlock, so fork is used only when the client is single-threaded.
    """
    import multiprocessing
    import threading

    methods = multiprocessing.get_all_start_methods()
    if "fork" in methods and sys.platform.startswith("linux") and threading.active_count() == 1:
        return "fork"
    return "forkserver" if "forkserver" in methods else "spawn"


class _Pool(_Serial):
    """A process pool (forked, or started by a forkserver that has regiontrack imported)."""

    name = "process pool"

    def __init__(self, workers: int):
        self.workers = workers
        self.method = start_method()
        self.pool = self._start()

    def _start(self):
        import multiprocessing

        context = multiprocessing.get_context(self.method)
        if self.method == "forkserver":
            context.set_forkserver_preload(["regiontrack.sweep.engine"])
        pool = ProcessPoolExecutor(self.workers, mp_context=context, initializer=_ignore_sigint)
        list(pool.map(int, range(self.workers)))   # start the workers now, before the progress bar's thread
        return pool

    def submit(self, task, data=None):
        return self.pool.submit(run_batch, task, None)

    def as_completed(self, futures):
        pending = set(futures)
        futures.clear()                # no reference to a finished future (and its rows) stays here
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            yield from done

    def lost(self, exc) -> bool:
        return isinstance(exc, BrokenProcessPool)

    def restart(self):
        self.pool.shutdown(wait=False, cancel_futures=True)
        self.pool = self._start()

    def close(self, wait: bool = True):
        self.pool.shutdown(wait=wait, cancel_futures=True)   # after Ctrl-C: do not wait for batches in flight


class _Dask(_Serial):
    """A Dask cluster: a LocalCluster started here, a scheduler address, or a Client."""

    def __init__(self, target, workers: int):
        import logging

        from distributed import Client, LocalCluster

        self.cluster = None
        self.own_client = True
        if target == "local":
            import dask

            # the nannies run in this process's event-loop thread, so fork is the only fast start here;
            # dask supports it (measured: 0.7 s against 12 s for spawn, see start_method)
            method = "fork" if sys.platform.startswith("linux") else "spawn"
            with dask.config.set({"distributed.worker.multiprocessing-method": method}):
                self.cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                            dashboard_address=None, silence_logs=logging.ERROR)
            self.client = Client(self.cluster)
            self.name = f"dask LocalCluster ({workers} workers)"
        elif isinstance(target, str):
            self.client = Client(target, timeout=30)
            self.name = f"dask scheduler {target}"
        else:
            self.client, self.own_client = target, False
            self.name = "dask client"
        self.workers = max(1, len(self.client.scheduler_info().get("workers", {})) or workers)

    def submit(self, task, data=None):
        return self.client.submit(run_batch, task, data, pure=False)

    def scatter(self, data):
        return self.client.scatter(data, broadcast=True, hash=False)

    def as_completed(self, futures):
        from distributed import as_completed

        yield from as_completed(futures)

    def lost(self, exc) -> bool:
        from distributed.scheduler import KilledWorker

        return isinstance(exc, (KilledWorker, OSError)) or type(exc).__name__ in ("CommClosedError",
                                                                                  "FutureCancelledError")

    def close(self, wait: bool = True):
        if self.own_client:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def _executor(workers: int, dask):
    if dask is not None and dask is not False:
        return _Dask(dask, workers)
    return _Serial() if workers <= 1 else _Pool(workers)


# ----------------------------------------------------------------------------- the sweep
def run_sweep(sweep, out_dir, *, workers: int | None = None, dask=None, resume: bool = False,
              batch: int | None = None, map_mode: str = "serial", save_trajectories: bool = False,
              decimate: int = 10, cache_dir=None, progress: bool | None = None, summary: bool = True,
              flush_rows: int = 500) -> SweepOutput:
    """Run a sweep and write its rows, ``runs.csv``, ``summary.md`` and figures to ``out_dir``.

    Parameters
    ----------
    sweep : path, dict or :class:`~regiontrack.sweep.spec.Sweep`
        A sweep file (see :mod:`regiontrack.sweep.spec` and docs/sweeps.md).
    workers : int, optional
        Processes (default ``os.cpu_count()``); 1 runs in this process.  With ``dask="local"``
        the LocalCluster's worker count.
    dask : None, "local", "tcp://host:port" or a ``distributed.Client``
    resume : bool
        Continue in a folder that holds rows of the same sweep, running only the missing runs.
    batch : int, optional
        Runs per unit of work and per call into C (default :func:`default_batch`).
    map_mode : "serial", "thread" or "openmp"
        How ``rollout_batch`` evaluates its columns (see benchmarks/sweep.py for this machine).
    save_trajectories : bool
        Also write every run's trajectory, every ``decimate``-th sample, to ``out_dir/trajectories``.
    flush_rows : int
        Rows buffered before a Parquet part is written (also flushed every 10 s).

    Returns
    -------
    SweepOutput
        The DataFrame of every row in the folder, statistics of this invocation, and a status.
    """
    if not isinstance(sweep, Sweep):
        sweep = load_sweep_file(sweep)
    if map_mode not in MAP_MODES:
        raise ConfigError([("--map", f"{map_mode!r} is not one of {', '.join(MAP_MODES)}")])
    workers = int(workers or os.cpu_count() or 1)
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
    status = "completed"
    executor = None
    bar = None
    lost: list[int] = []
    try:
        executor = _executor(workers, dask)
        bar = _bar(len(todo), sweep.name, progress)
        stats["backend"] = executor.name
        tasks, compiled, compile_s = [], 0, 0.0
        for group in groups:
            library, data = None, None
            if len(group.runs) > batch or executor.workers == 1:   # shared by batches: compile here, once
                spec, lib = compile_group(group.config, batch, map_mode, cache_dir)
                compiled += not lib.cache_hit
                compile_s += lib.compile_seconds + lib.generate_seconds
                library = asdict(spec)
                if isinstance(executor, _Dask):
                    data = executor.scatter(Path(spec.path).read_bytes())
            for i in range(0, len(group.runs), batch):
                runs = [(r.run_id, r.seed, r.overrides) for r in group.runs[i:i + batch]]
                tasks.append(({"group_key": group.key, "config": group.config, "library": library,
                               "parametric": group.parametric,
                               "reduce": sweep.spec.reduce.model_dump() if sweep.spec.reduce else None,
                               "batch": batch, "map_mode": map_mode, "cache_dir": str(cache_dir) if cache_dir else None,
                               "runs": runs, "decimate": decimate,
                               "trajectories": str(out_dir / "trajectories") if save_trajectories else None},
                              data))
        stats.update(libraries_compiled_by_client=compiled, client_compile_s=round(compile_s, 3))
        lost = _execute(executor, tasks, store, bar)
        if lost:
            status = "incomplete"
    except KeyboardInterrupt:
        status = "interrupted"
    finally:
        if bar is not None:
            bar.close()
        store.flush()
        if executor is not None:
            try:
                executor.close(wait=status != "interrupted")
            except Exception:   # a cluster torn down by Ctrl-C: nothing left to keep
                pass
    wall = time.perf_counter() - start
    done_now = len(store.done) - stats["runs_before"]
    stats.update(wall_s=round(wall, 3), runs_done=done_now, runs_per_s=round(done_now / wall, 3) if wall else None,
                 lost_runs=lost[:100], client_peak_rss_mib=round(_peak_rss_mib(), 1), status=status)
    store.write_manifest({"last_invocation": stats})
    frame = store.write_csv()
    if summary and len(frame):
        from .report import write_summary

        write_summary(out_dir, sweep, frame, stats)
    return SweepOutput(out_dir, frame, stats, status)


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
                if executor.lost(exc) and isinstance(executor, _Pool):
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

    from ..simulation import _progress_enabled

    enabled = _progress_enabled() if progress is None else progress
    return tqdm(total=total, desc=f"sweep {name}", unit="run", smoothing=0.1, disable=not enabled)
