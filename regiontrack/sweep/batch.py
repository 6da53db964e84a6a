"""M runs of one group advanced together: one call into C per chunk for all of them.

After each chunk the Simulator's own checks (:mod:`regiontrack.simulation.checks`) run over the
chunks of all the batch's runs at once (:func:`flagged_runs`: each run's block preceded by its
last accepted sample, so the pitch-crossing check sees the sample before the chunk); only a run
they flag goes through :meth:`Simulator.check_chunk`, which finds its first bad sample or failed
step and words the message, so a row's status, message and samples are those of the run alone.
A diverged run stops being recorded (its column keeps being fed its last good state).

The outputs a row needs (``outputs_batch``, see :mod:`regiontrack.sweep.library`) are evaluated
for all runs of the batch at once, a chunk of samples per call.  A worker holds the M state
histories of its batch (M x samples x (nx + 1) doubles: 1.1 MiB per run for 65 s of the cube at
10 ms) and their row outputs (about as much again), whatever the sweep's size.
"""

from __future__ import annotations

import time

import numpy as np

from ..simulation.checks import first_divergent_sample, first_failed_step, integrator_advice

__all__ = ["flagged_runs", "rollout_batch", "row_outputs"]


def _blocks_failing(check, rows: np.ndarray, block: int) -> list[int]:
    """The blocks (of ``block`` rows each) of ``rows`` in which ``check(rows[start:]) -> (row, _)``
    finds a failing row: one call per failing block, and one more."""
    found, start = [], 0
    while start < len(rows):
        row, _ = check(start)
        if row is None:
            break
        found.append((start + row) // block)
        start = (found[-1] + 1) * block
    return found


def flagged_runs(simulator, chunks: np.ndarray, previous: np.ndarray, watches: np.ndarray | None,
                 eta_o: np.ndarray) -> np.ndarray:
    """Indices of the runs whose chunk (runs x samples x (nx + 1)) fails a per-sample check of the
    Simulator or whose step watch shows a failed step; ``previous`` (runs x (nx + 1)): each run's
    sample before the chunk (accepted already); ``eta_o``: the reference at the chunk's times,
    which the runs share."""
    n, k, nxt = chunks.shape
    stacked = np.concatenate([previous[:, None, :], chunks], axis=1).reshape(n * (k + 1), nxt)
    reference = np.concatenate([previous[:, None, :3], np.broadcast_to(eta_o[None, :, :3], (n, k, 3))],
                               axis=1).reshape(n * (k + 1), 3)   # the accepted sample: distance 0
    names, sanity = simulator.state_names(), simulator.sim.sanity
    theta_hat = simulator.system.state.theta_hat
    bad = set(_blocks_failing(lambda s: first_divergent_sample(stacked[s:], reference[s:], sanity, names, theta_hat),
                              stacked, k + 1))
    if watches is not None:
        flat = watches.reshape(n * k, -1)
        bad |= set(_blocks_failing(lambda s: first_failed_step(flat[s:], len(flat) - s, names, sanity), flat, k))
    return np.array(sorted(bad), dtype=int)


def _to_check(runtime, chunks, previous, watches, P, rows: np.ndarray) -> np.ndarray:
    """The runs among ``rows`` whose chunk the Simulator must decide (all of them when the runs do
    not share the reference: eta_o depends on p, or their times differ)."""
    times = chunks[rows, :, -1]
    sim = runtime.simulator
    if runtime.reference_depends_on_p or not (times == times[:1]).all():
        return rows
    eta_o = sim.reference_at(times[0])
    return rows[flagged_runs(sim, chunks[rows], previous[rows], None if watches is None else watches[rows], eta_o)]


def rollout_batch(runtime, runs: list[tuple[np.ndarray, np.ndarray]]):
    """Advance up to M runs ``(x0, p)`` together and yield each one's Results, in order."""
    from ..simulation import Results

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
        bad, reason = sim.first_divergent(xt[j:j + 1], p=P[j])
        if bad is not None:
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
        for j in _to_check(runtime, chunks, xt, watches, P, np.flatnonzero(active[:n])).tolist():
            found = sim.check_chunk(chunks[j], previous_pitch=xt[j, 4],
                                    step_watch=None if watches is None else watches[j], p=P[j])
            if found is not None:
                history[j, done + 1:done + 1 + found.row] = chunks[j, :found.row]
                end[j], status[j] = done + 1 + found.row, "diverged"
                message[j] = f"{found.message}. {integrator_advice(cfg)}"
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
            out = sim.evaluate_outputs(t, x, p=P[j])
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
