"""Where batches run: in this process, on a process pool, or on a Dask cluster.

Each executor submits :func:`~regiontrack.sweep.engine.run_batch` tasks and yields their futures
as they finish (a finished future is dropped once yielded, so the client holds no rows it has
stored); ``lost(exc)`` says whether an exception means a dead worker (the batch is submitted
again) and ``restart`` replaces a broken process pool.
"""

from __future__ import annotations

import sys
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

from . import engine

__all__ = ["make_executor", "start_method", "Serial", "Pool", "Dask"]


class Serial:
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
                future.set_result(engine.run_batch(task, data))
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


class Pool(Serial):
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
        return self.pool.submit(engine.run_batch, task, None)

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


class Dask(Serial):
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
        return self.client.submit(engine.run_batch, task, data, pure=False)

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


def make_executor(workers: int, dask):
    """Dask (``dask``: "local", an address or a Client), else this process (1 worker) or a pool."""
    if dask is not None and dask is not False:
        return Dask(dask, workers)
    return Serial() if workers <= 1 else Pool(workers)
