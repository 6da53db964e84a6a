"""M runs of one group advanced together: one call into C per chunk for all of them.

Per chunk, the runs' new samples are screened together (:func:`suspects`: the bounds of
``simulation.sanity`` and the step watch, vectorised over the batch); only a run the screen flags
goes through the Simulator's own per-run decision (:class:`RunChecks`), which finds the first bad
sample and words the message, so a row's status, message and samples are those of the run alone.
A diverged run stops being recorded (its column keeps being fed its last good state).

The outputs a row needs (``outputs_batch``, see :mod:`regiontrack.sweep.library`) are evaluated
for all runs of the batch at once, a chunk of samples per call.  A worker holds the M state
histories of its batch (M x samples x (nx + 1) doubles: 1.1 MiB per run for 65 s of the cube at
10 ms) and their row outputs (about as much again), whatever the sweep's size.
"""

from __future__ import annotations

import time

import numpy as np

from ..kinematics import PITCH_LIMIT
from ..state import V

__all__ = ["RunChecks", "suspects", "rollout_batch"]


class RunChecks:
    """The Simulator's checks of one run's chunk (its first bad sample and the reason)."""

    def __init__(self, simulator):
        self.simulator = simulator

    def initial(self, xt: np.ndarray, p: np.ndarray) -> str | None:
        """Why the initial [x; t] is unusable, or None."""
        sim = self.simulator
        sim.p = p
        bad, reason = sim._first_divergent(xt[None, :])
        return None if bad is None else reason

    def chunk(self, chunk: np.ndarray, previous_pitch: float, watch: np.ndarray | None,
              p: np.ndarray) -> tuple[int, str] | None:
        """(first bad row, message start) of a chunk of samples (and the step watch after them), as
        ``Simulator.run`` decides it: a failed integration step wins over a later bad sample."""
        sim = self.simulator
        sim.p = p
        bad, reason = sim._first_divergent(chunk, previous_pitch=previous_pitch)
        sim._step_watch = watch
        step_row, step_reason = sim._first_failed_step(len(chunk))
        if step_row is not None and (bad is None or step_row <= bad):
            return step_row, f"simulation diverged {step_reason}. "
        if bad is not None:
            return bad, f"simulation diverged at t = {chunk[bad, -1]:.6g} s: {reason}. "
        return None


def suspects(system, sanity, chunks: np.ndarray, previous_pitch: np.ndarray, eta_o: np.ndarray,
             watches: np.ndarray | None) -> np.ndarray:
    """Which runs' chunks (runs x samples x (nx + 1)) fail any per-sample check of the Simulator
    (``simulation.sanity``: finite, distance to eta_o, speed, theta_hat, the pitch singularity and
    its crossing) or the step watch: the runs :meth:`RunChecks.chunk` must decide."""
    with np.errstate(all="ignore"):
        flag = ~np.isfinite(chunks).all(axis=(1, 2))
        offset = chunks[:, :, :3] - eta_o[None, :, :3]
        distance = np.sqrt(np.einsum("rsi,rsi->rs", offset, offset))
        flag |= ~(distance <= sanity.max_position_error * (1 + 1e-9)).all(axis=1)   # a margin for rounding
        flag |= np.abs(chunks[:, :, V]).max(axis=(1, 2)) > sanity.max_speed
        flag |= np.abs(chunks[:, :, system.state.theta_hat]).max(axis=(1, 2)) > sanity.max_parameter
        cos_pitch = np.cos(chunks[:, :, 4])
        before = np.concatenate([np.cos(previous_pitch)[:, None], cos_pitch[:, :-1]], axis=1)
        flag |= ((np.abs(cos_pitch) < np.cos(PITCH_LIMIT)) | (before * cos_pitch < 0)).any(axis=1)
    if watches is not None:
        flag |= (watches[:, :, 1] > 0).any(axis=1)
    return flag


def _screened(runtime, chunks, previous_pitch, watches, P, active_rows) -> np.ndarray:
    """The runs among ``active_rows`` the exact checks must see (all of them when the screen
    cannot be shared: eta_o depends on p, or the runs' times differ)."""
    times = chunks[active_rows, :, -1]
    if runtime.reference is None or not (times == times[:1]).all():
        return np.ones(len(active_rows), dtype=bool)
    k = runtime.simulator.samples_per_chunk
    with np.errstate(all="ignore"):
        eta_o = runtime.reference(np.resize(times[0], k)).full().T[:times.shape[1]]
    return suspects(runtime.system, runtime.simulator.sim.sanity, chunks[active_rows], previous_pitch[active_rows],
                    eta_o, None if watches is None else watches[active_rows])


def rollout_batch(runtime, runs: list[tuple[np.ndarray, np.ndarray]]):
    """Advance up to M runs ``(x0, p)`` together and yield each one's Results, in order."""
    from ..simulation import Results, _advice

    system, cfg, sim = runtime.system, runtime.simulator.sim, runtime.simulator
    m, n, k, nxt = runtime.batch, len(runs), sim.samples_per_chunk, system.nx + 1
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
    status, message = ["completed"] * n, [""] * n
    start = time.perf_counter()
    for j in range(n):
        reason = runtime.checks.initial(xt[j], P[j])
        if reason is not None:
            end[j], status[j], message[j] = 1, "diverged", f"the initial state is unusable: {reason}"
    active = np.array([s == "completed" for s in status] + [False] * (m - n))
    done = 0
    while done < total and active.any():
        # in: (m, nx + 1); out: (m * k, nx + 1), run j in rows j*k.., and the step watch
        with np.errstate(all="ignore"):
            XT, *watch = runtime.batch_call(xt, cfg.step, *([P] if parametric else []))
        take = min(k, total - done)
        chunks = XT.reshape(m, k, nxt)[:, :take]
        watches = watch[0].reshape(m, k, -1)[:, :take] if watch else None
        rows = np.flatnonzero(active[:n])
        flagged = rows[_screened(runtime, chunks, xt[:, 4], watches, P, rows)]
        for j in flagged.tolist():
            found = runtime.checks.chunk(chunks[j], xt[j, 4], None if watches is None else watches[j], P[j])
            if found is not None:
                bad, text = found
                history[j, done + 1:done + 1 + bad] = chunks[j, :bad]
                end[j], status[j], message[j] = done + 1 + bad, "diverged", text + _advice(cfg)
                active[j] = False
        if active[:n].all():
            history[:, done + 1:done + 1 + take] = chunks[:n]
        else:
            history[active[:n], done + 1:done + 1 + take] = chunks[:n][active[:n]]
        xt[active] = chunks[active, -1]
        done += take
    simulate_s = (time.perf_counter() - start) / n
    post = time.perf_counter()
    outputs = runtime.row_outputs(history, end, P) if runtime.outputs_call is not None else None
    outputs_s = (time.perf_counter() - post) / n
    tol = system.config.metrics.entry_tolerance
    for j in range(n):   # a Results per run (views into the batch's arrays)
        h = history[j, :end[j]]
        t, x = h[:, -1], h[:, :-1]
        if outputs is None:                   # a reducer may read any output: the Simulator's, per run
            post = time.perf_counter()
            sim.p = P[j]
            out = sim._outputs(sim.library, t, x)
            outputs_s = time.perf_counter() - post
        else:
            out = {name: value[j, :end[j]] for name, value in outputs.items()}
        inside = out["task_f"] <= tol * out["task_grad_norm"]   # as in Simulator.run
        yield Results(t=t, x=x, outputs=out, parameter_names=system.parameter_names, status=status[j],
                      message=message[j], timings={"simulate": simulate_s, "outputs": outputs_s}, inside=inside,
                      entry_tolerance=tol)


def row_outputs(call, samples_per_chunk: int, batch: int, history: np.ndarray, end: np.ndarray,
                P: np.ndarray) -> dict[str, np.ndarray]:
    """``outputs_batch`` at every valid sample of every run: {name: (runs, samples, size)}.

    A chunk of k samples of all M runs per call (column j*k + s: run j's sample s); a run's
    samples past its end repeat its last valid one (as ``Simulator`` pads a last, shorter chunk)
    and are dropped; padding columns (fewer runs than M) repeat run 0."""
    n, length, nxt = history.shape
    k, m = samples_per_chunk, batch
    fn = call.function
    names = fn.name_out()
    out = {name: np.empty((n, length, fn.size1_out(i))) for i, name in enumerate(names)}
    runs = np.r_[np.arange(n), np.zeros(m - n, dtype=int)]
    parametric = fn.n_in() > 2
    p_cols = np.repeat(P[runs], k, axis=0) if parametric else None
    block = np.empty((m, k, nxt))
    with np.errstate(all="ignore"):
        for i in range(0, int(end.max()), k):
            if i + k <= end.min():          # every run has these samples: plain slices
                block[:n] = history[:, i:i + k]
                block[n:] = history[0, i:i + k]
            else:
                idx = np.minimum(np.arange(i, i + k)[None, :], end[runs, None] - 1)
                block[:] = history[runs[:, None], idx]
            flat = block.reshape(m * k, nxt)
            values = call(flat[:, -1], flat[:, :-1], *([p_cols] if parametric else []))
            stop = min(k, length - i)
            for name, value in zip(names, values):
                out[name][:, i:i + stop] = value.reshape(m, k, -1)[:n, :stop]
    return out
