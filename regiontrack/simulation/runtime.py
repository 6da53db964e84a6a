"""Helpers of the runner's loop: zero-copy calls into C, stopping at a chunk's end on a signal,
and the progress bar."""

from __future__ import annotations

import os
import signal
import sys
import threading

import casadi as ca
import numpy as np

__all__ = ["STOP_SIGNALS", "ZeroCopyCall", "progress_enabled"]


def progress_enabled() -> bool:
    """Whether a progress bar is shown by default: on a terminal, outside CI."""
    return sys.stderr.isatty() and not os.environ.get("CI")



class ZeroCopyCall:
    """Call a ``casadi.Function`` on preallocated NumPy arrays through its buffer interface.

    Converting a returned DM to NumPy costs ~60 ns per number, more than the
    RK4 steps that produced it; with ``Function.buffer`` CasADi reads and
    writes the arrays in place.  Each input and output is a NumPy array of
    shape (columns, rows): column-major storage of the CasADi matrix, so a
    (nx, K) output arrives as K rows of nx.  Falls back to an ordinary call
    for sparse inputs or outputs.
    """

    def __init__(self, function: ca.Function):
        self.function = function
        self.dense = all(function.sparsity_in(i).is_dense() for i in range(function.n_in())) and all(
            function.sparsity_out(i).is_dense() for i in range(function.n_out()))
        if not self.dense:
            return
        self.buffer, self.evaluate = function.buffer()
        self.inputs = [np.zeros(function.sparsity_in(i).shape[::-1]) for i in range(function.n_in())]
        self.outputs = [np.zeros(function.sparsity_out(i).shape[::-1]) for i in range(function.n_out())]
        for i, a in enumerate(self.inputs):
            self.buffer.set_arg(i, memoryview(a))  # type: ignore[call-arg, arg-type]  # stubs: the C++ (ptr, size)
        for i, a in enumerate(self.outputs):
            self.buffer.set_res(i, memoryview(a))  # type: ignore[call-arg, arg-type]  # stubs: the C++ (ptr, size)

    def __call__(self, *args) -> list[np.ndarray]:
        """The outputs, as views into reused arrays (copy them to keep them)."""
        if not self.dense:
            return [np.atleast_2d(np.array(r).T) for r in self.function.call([np.asarray(a).T for a in args])]
        for target, value in zip(self.inputs, args):
            np.copyto(target, np.reshape(value, target.shape))
        self.evaluate()
        return self.outputs


#: signals that stop a run like Ctrl-C: the samples so far are kept (CLI exit status 130)
STOP_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name))


class _InterruptAtChunkEnd:
    """Turn Ctrl-C, SIGTERM and SIGHUP into a request honoured between chunks (main thread only).

    CasADi polls Python's signal handlers inside its integrators and aborts the
    call when a handler raises, losing the chunk in flight; this handler only
    records the request, so the chunk finishes and its samples are kept.
    """

    def __init__(self):
        self.requested = False
        self.signal_name = ""
        self.previous = {}
        if threading.current_thread() is threading.main_thread():
            for signum in STOP_SIGNALS:
                self.previous[signum] = signal.signal(signum, self._handle)

    def _handle(self, signum, frame):
        if self.requested:          # a second signal: stop at once
            raise KeyboardInterrupt
        self.requested = True
        self.signal_name = signal.Signals(signum).name

    def restore(self):
        for signum, handler in self.previous.items():
            signal.signal(signum, handler)
        self.previous = {}


def _make_bar(total: int, enabled: bool, name: str):
    from tqdm import tqdm

    return tqdm(total=total, desc=f"simulating {name}", unit="sample", leave=False, disable=not enabled)
