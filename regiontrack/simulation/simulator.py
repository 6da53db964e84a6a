"""The runner: :class:`Simulator` compiles a run's functions and advances it a chunk per call into C.

See :mod:`regiontrack.simulation` for the chunked loop.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..compiled import CompiledLibrary, compile_functions
from ..dop853 import HybridStepper, IntegrationStopped, c_sources, dop853_rhs
from ..results import Results
from ..system import System
from .checks import (
    Divergence,
    first_divergence,
    first_divergent_sample,
    first_failed_step,
    integrator_advice,
    state_names,
)
from .cvodes import CvodesChunks
from .functions import cvodes_rhs, rk4_step, rollout_function, step_watch
from .protocol import SimulatedSystem
from .runtime import ZeroCopyCall, _InterruptAtChunkEnd, _make_bar, progress_enabled

__all__ = ["BUILD_FLAGS", "Simulator", "simulate"]

#: compiler flags of the (hot: called every step, cold: outputs once per sample) files of a run's library
BUILD_FLAGS = {"optimized": (("-O3",), ("-O1",)), "fast": (("-O1",), ("-O0",))}


class Simulator:
    """Run a :class:`System` with the integrator its config names.

    A run (:meth:`run`) advances a chunk of ``simulation.chunk`` seconds per call into C and checks
    each chunk (:meth:`check_chunk`); code that drives the compiled functions itself (the sweep's
    batched rollout) uses the same public pieces: :meth:`check_chunk`, :meth:`reference_at`,
    :meth:`evaluate_outputs`, :meth:`make_results`, :attr:`solver_statistics`.

    Parameters
    ----------
    system : System
        Any :class:`~regiontrack.simulation.protocol.SimulatedSystem`; what is particular to a
        single vehicle (outputs, checks, names) is in the methods a subclass overrides, e.g.
        :class:`regiontrack.fleet.simulation.FleetSimulator` for a group.
    cache_dir : path, optional
        Where compiled libraries are cached (default :func:`compiled.default_cache_dir`).
    progress : bool, optional
        Show a tqdm bar (default: only on a terminal and outside CI).
    stepper_options : dict, optional
        For dop853/auto, options of :class:`regiontrack.dop853.HybridStepper` (e.g. ``bdf_tolerance``).
    fast_build : bool, optional
        Compile the per-step code at -O1 and the outputs at -O0 instead of -O3 / -O1
        (:data:`BUILD_FLAGS`): a build several times faster for large models, steps somewhat slower.
    """

    def __init__(self, system: SimulatedSystem, cache_dir=None, progress: bool | None = None,
                 stepper_options: dict | None = None, fast_build: bool = False):
        self.system = system
        self.fast_build = fast_build
        self.stepper_options = dict(stepper_options or {})
        self.sim = system.config.simulation
        self.cache_dir = cache_dir
        self.progress = progress_enabled() if progress is None else progress
        if self.sim.integrator == "rk4":
            self.steps_per_sample = int(round(self.sim.output_step / self.sim.step))
        else:
            self.steps_per_sample = 1
        chunk = self.sim.chunk
        assert chunk is not None, "SimulationConfig fills in the chunk"
        self.samples_per_chunk = max(1, int(round(chunk / self.sim.output_step)))
        self.library: CompiledLibrary | None = None
        law = system.law
        # eta_o at a chunk's sample times, for the position sanity check (cheap, in the VM; see reference_at)
        p = [system.p] if system.n_p else []
        self._reference = ca.Function("eta_o", [law.t, *p], [law.eta_o]).map(self.samples_per_chunk)
        self._reference_depends_on_p = bool(p) and bool(ca.depends_on(law.eta_o, system.p))
        self._reference_key: bytes | None = None
        self._reference_value: ca.DM | None = None
        # the runtime parameters of the current run (see run)
        self.p = system.parameter_layout.defaults() if system.n_p else np.zeros(0)
        self._step_watch: np.ndarray | None = None
        self._solver_statistics: dict = {}

    # -- what depends on the kind of system (FleetSimulator overrides these)
    def state_names(self) -> list[str]:
        """Readable names of the state components (for messages)."""
        return state_names(self.system)

    def _single_vehicle(self) -> System:
        """The system as a :class:`System`, for what only a single-vehicle build has."""
        if not isinstance(self.system, System):
            raise TypeError(f"{type(self).__name__} runs a regiontrack.system.System, not a "
                            f"{type(self.system).__name__}; use the simulator of that kind of system")
        return self.system

    def _watch_function(self) -> ca.Function:
        """``watch(x, x_next) -> cause``: the checks after every RK4 step (:func:`step_watch`)."""
        return step_watch(self.system.nx, self.sim.sanity.max_speed)

    def _hybrid_stepper_setup(self, options: dict) -> tuple[list[str], dict]:
        """(state names, options) of the :class:`~regiontrack.dop853.HybridStepper`'s per-step checks."""
        return self.state_names(), options

    # -- compiled functions
    def hot_functions(self) -> list[ca.Function]:
        """What the integrator calls at every step, compiled at -O3."""
        system = self.system
        if self.sim.integrator == "rk4":
            step = rk4_step(system.closed_loop, system.nx, system.n_p)
            return [rollout_function(step, self.steps_per_sample, self.samples_per_chunk, "rollout_chunk",
                                     watch=self._watch_function())]
        funcs = []
        if self.sim.integrator in ("dop853", "auto"):
            funcs.append(dop853_rhs(system.closed_loop))
        if self.sim.integrator in ("cvodes", "auto"):
            rhs = cvodes_rhs(system)
            funcs += [rhs, rhs.jacobian()]
        return funcs

    def cold_functions(self) -> list[ca.Function]:
        """What runs once per saved sample (the outputs), compiled at -O1 in parallel with the hot file."""
        system = self.system
        outputs = self.system.output_function()
        mapped = outputs.map(self.samples_per_chunk, "serial")
        t, x = ca.MX.sym("t", 1, self.samples_per_chunk), ca.MX.sym("x", system.nx, self.samples_per_chunk)
        p = [ca.MX.sym("p", system.n_p)] if system.n_p else []
        # the stubs type a call of a Function as one MX; with several outputs it returns their tuple
        return [ca.Function("outputs_chunk", [t, x, *p], mapped(t, x, *p),  # type: ignore[call-overload]
                            ["t", "x", "p"][:2 + len(p)], outputs.name_out())]

    def functions(self) -> list[ca.Function]:
        """The functions compiled for this run: only what the run calls in C."""
        return self.hot_functions() + self.cold_functions()

    def compile(self) -> CompiledLibrary:
        """Build (or load from the cache) the run's library: the hot and the cold file compiled in parallel."""
        if self.library is None:
            identifier = self.system.config.name.replace("-", "_")   # config.NAME_PATTERN: only '-' is not C
            sources = c_sources() if self.sim.integrator in ("dop853", "auto") else None
            hot_flags, cold_flags = BUILD_FLAGS["fast" if self.fast_build else "optimized"]
            self.library = compile_functions(self.hot_functions(), f"rt_{identifier}"[:60],
                                             cache_dir=self.cache_dir, flags=hot_flags,
                                             cold_functions=self.cold_functions(), cold_flags=cold_flags,
                                             c_sources=sources)
        return self.library

    # -- running
    def run(self, *, p=None, x0=None) -> Results:
        """Simulate ``simulation.duration`` seconds; never loses computed samples.

        Divergence (NaN/Inf, a sanity bound, the Euler singularity) and Ctrl-C
        stop the run early with ``status`` and ``message`` set.

        ``p``: runtime parameters (``system.parameter_layout``; default: the config's values,
        e.g. from ``system.parameter_vector({"controller.Kv": [...]})``) and ``x0``: the initial
        state (default ``system.x0_for(p)``).  A run with other p or x0 uses the same compiled
        library: nothing is regenerated or recompiled.
        """
        system = self.system
        library = self.compile()
        self.p = self._parameters(p)
        x0 = system.x0_for(self.p) if x0 is None else x0
        x0 = np.asarray(x0, dtype=float).ravel()
        if x0.size != system.nx:
            raise ValueError(f"x0 needs {system.nx} entries ({', '.join(self.state_names())}), got {x0.size}")
        timings = {"build": system.build_seconds, "generate": library.generate_seconds,
                   "compile": library.compile_seconds, "load": library.load_seconds,
                   "cache_hit": float(library.cache_hit)}
        stepper = self._stepper(library, **self.stepper_options)
        trajectory = _Trajectory([np.array([0.0])], [x0[None, :]])
        start = time.perf_counter()
        self._advance(stepper, np.r_[x0, 0.0], trajectory)
        timings["simulate"] = time.perf_counter() - start
        results = self.make_results(np.concatenate(trajectory.times), np.concatenate(trajectory.states),
                                    status=trajectory.status, message=trajectory.message, timings=timings)
        report = getattr(stepper, "report", None)      # dop853/auto (HybridStepper), cvodes (CvodesChunks)
        if report is not None:
            results.integrator_log = report()
        self._solver_statistics = {"method": self.sim.integrator, **results.integrator_log}
        return results

    def _advance(self, stepper, xt: np.ndarray, trajectory: _Trajectory) -> None:
        """Run ``stepper`` chunk by chunk from ``xt`` = [x0; 0] until the end, a divergence, a failure
        or a stop signal, keeping the clean samples in ``trajectory``."""
        unusable = self.check_chunk(xt[None, :])
        if unusable is not None:
            trajectory.end("diverged", f"the initial state is unusable: {unusable.reason}")
            return
        n_samples = int(round(self.sim.duration / self.sim.output_step))
        bar = _make_bar(n_samples, self.progress, self.system.config.name)
        done = 0
        interrupt = _InterruptAtChunkEnd()
        try:
            while done < n_samples:
                if interrupt.requested:
                    raise KeyboardInterrupt
                self._step_watch = None
                try:
                    chunk = stepper(xt)[:n_samples - done]        # (samples_per_chunk, nx + 1)
                except IntegrationStopped as stop:              # inside a chunk (DOP853's per-step checks)
                    self._keep_until_stop(stop, xt, n_samples - done, trajectory)
                    break
                except RuntimeError as exc:
                    if interrupt.requested:                     # Ctrl-C seen inside CasADi's integrator
                        raise KeyboardInterrupt from None
                    trajectory.end("failed", self._failure_message(exc, xt))
                    break
                divergence = self.check_chunk(chunk, previous_pitch=xt[4], step_watch=self._step_watch)
                if divergence is not None:
                    trajectory.keep(chunk[:divergence.row])
                    last = chunk[divergence.row - 1] if divergence.row > 0 else xt
                    trajectory.end("diverged", f"{divergence.message}. "
                                   + self._diagnose(divergence.t, last, divergence.message))
                    break
                trajectory.keep(chunk)
                done += len(chunk)
                xt = chunk[-1]
                bar.update(len(chunk))
        except KeyboardInterrupt:
            by = "the user" if interrupt.signal_name in ("", "SIGINT") else interrupt.signal_name
            trajectory.end("interrupted", f"interrupted by {by} at t = {xt[-1]:.6g} s; the samples up to there "
                           "are kept")
        finally:
            interrupt.restore()
            bar.close()

    def _keep_until_stop(self, stop: IntegrationStopped, xt: np.ndarray, remaining: int,
                         trajectory: _Trajectory) -> None:
        """Keep the samples a stepper returned with its stop (checked as a chunk is) and end the run."""
        take = min(len(stop.rows), remaining)
        divergence = self.check_chunk(stop.rows[:take], previous_pitch=xt[4])
        take = take if divergence is None else divergence.row
        trajectory.keep(stop.rows[:take])
        trajectory.end(stop.status, stop.message)
        if divergence is not None:
            trajectory.end("diverged", f"{divergence.message}. " + integrator_advice(self.sim))

    def _failure_message(self, exc: RuntimeError, xt: np.ndarray) -> str:
        chunk = self.sim.chunk
        assert chunk is not None, "SimulationConfig fills in the chunk"
        return (f"the {self.sim.integrator} integrator failed between t = {xt[-1]:.6g} s and "
                f"t = {xt[-1] + chunk:.6g} s: {str(exc).splitlines()[0][:300]}. " + integrator_advice(self.sim))

    def make_results(self, t: np.ndarray, x: np.ndarray, *, status: str = "completed", message: str = "",
                     timings: dict[str, float] | None = None, p=None) -> Results:
        """The :class:`Results` of samples ``t`` (n,) and ``x`` (n, nx) of a run at runtime parameters
        ``p`` (default: the current run's): the outputs evaluated at every sample
        (:meth:`evaluate_outputs`, timed as ``timings["outputs"]``) and which samples are inside
        the task regions (``metrics.entry_tolerance``)."""
        system = self.system
        timings = {} if timings is None else timings
        post = time.perf_counter()
        outputs = self.evaluate_outputs(t, x, p)
        timings["outputs"] = time.perf_counter() - post
        tol = system.config.metrics.entry_tolerance
        inside = outputs["task_f"] <= tol * outputs["task_grad_norm"]
        return Results(t=t, x=x, outputs=outputs, parameter_names=system.parameter_names,
                       status=status, message=message, timings=timings, inside=inside,
                       entry_tolerance=tol, config=system.config, theta_true=system.theta_true)

    @property
    def solver_statistics(self) -> dict:
        """How the integrator of the last :meth:`run` worked (what metrics.json records as
        ``integrator``): ``method``; for cvodes ``cvodes`` = steps, rhs_evaluations,
        jacobian_setups and chunks summed over the run; for dop853/auto the
        :class:`~regiontrack.dop853.HybridStepper`'s report (steps per method, switches and their
        reasons); rk4 takes fixed steps of ``simulation.step`` and adds nothing.  Empty before a run."""
        return dict(self._solver_statistics)

    # -- the checks of a chunk
    def check_chunk(self, chunk: np.ndarray, previous_pitch: float | None = None,
                    step_watch: np.ndarray | None = None, p=None) -> Divergence | None:
        """Where ``chunk`` (rows [x; t], the samples of one call) diverged, else None.

        The earlier of the first sample failing :meth:`first_divergent` and the first sample after
        an integration step that failed the in-loop watch (``step_watch``: the rollout's
        ``watch`` rows of this chunk, RK4 only; :meth:`first_failed_step`).  ``previous_pitch``:
        the pitch of the sample before the chunk; ``p``: the run's runtime parameters (default:
        the current run's).  The samples before ``Divergence.row`` are clean.
        """
        return first_divergence(chunk, self.first_divergent(chunk, previous_pitch, p),
                                self.first_failed_step(step_watch, len(chunk)), step_watch)

    def first_divergent(self, chunk: np.ndarray, previous_pitch: float | None = None,
                        p=None) -> tuple[int | None, str]:
        """(row, reason) of the first sample of ``chunk`` that is non-finite or beyond
        ``simulation.sanity``, else (None, ''); see :func:`~regiontrack.simulation.checks.first_divergent_sample`."""
        return first_divergent_sample(chunk, self.reference_at(chunk[:, -1], p), self.sim.sanity,
                                      self.state_names(), self._single_vehicle().state.theta_hat, previous_pitch)

    def first_failed_step(self, watch: np.ndarray | None, take: int) -> tuple[int | None, str]:
        """(row, reason) of the first of ``take`` samples after an RK4 step that failed the watch,
        else (None, ''); see :func:`~regiontrack.simulation.checks.first_failed_step`."""
        return first_failed_step(watch, take, self.state_names(), self.sim.sanity)

    def reference_at(self, times: np.ndarray, p=None) -> np.ndarray:
        """eta_o at ``times`` (at most ``samples_per_chunk`` of them; rows of 6), for the position check.

        The evaluation is shared: a call with the same times as the previous one (and the same
        ``p``, where eta_o depends on p) reuses its value, so the runs of a batch, which share
        their sample times, evaluate the reference once per chunk.
        """
        with np.errstate(all="ignore"):
            padded = np.resize(times, self.samples_per_chunk)   # a last, shorter chunk is padded
            args = self._p_args(p)
            key = padded.tobytes() + (args[0].tobytes() if args and self._reference_depends_on_p else b"")
            if key != self._reference_key:
                self._reference_value, self._reference_key = self._reference(padded, *args), key
            assert self._reference_value is not None
            return self._reference_value.full().T[:len(times)]

    # -- outputs
    def evaluate_outputs(self, t: np.ndarray, x: np.ndarray, p=None) -> dict[str, np.ndarray]:
        """Every output (the system's ``output_function()``) at samples ``t`` (n,) and
        ``x`` (n, nx), at runtime parameters ``p`` (default: the current run's): one array per
        output, a row per sample; a chunk per call into the compiled library."""
        return self._evaluate(self.compile(), t, x, p)

    def _evaluate(self, library: CompiledLibrary, t: np.ndarray, x: np.ndarray, p) -> dict[str, np.ndarray]:
        fn = library["outputs_chunk"]
        call = ZeroCopyCall(fn)
        k = self.samples_per_chunk
        n = len(t)
        pad = (-n) % k
        tp = np.r_[t, np.repeat(t[-1:], pad)]
        xp = np.vstack([x, np.repeat(x[-1:], pad, axis=0)])
        args = self._p_args(p)
        collected: dict[str, list] = {name: [] for name in fn.name_out()}
        with np.errstate(all="ignore"):
            for i in range(0, n + pad, k):
                for name, value in zip(collected, call(tp[i:i + k], xp[i:i + k], *args)):
                    collected[name].append(value.copy())
        return {name: np.concatenate(v)[:n] for name, v in collected.items()}

    # -- steppers
    def _stepper(self, library: CompiledLibrary, **options):
        """``stepper(xt) -> rows``: the next chunk of samples of [x; t] with the configured integrator.

        ``options`` go to :class:`regiontrack.dop853.HybridStepper` (dop853 and auto only).
        """
        if self.sim.integrator == "rk4":
            return self._rk4_chunk
        if self.sim.integrator == "cvodes":
            return self._cvodes_chunk(library)
        names, options = self._hybrid_stepper_setup(options)
        return HybridStepper(library, self.sim, self.system.nx, self.samples_per_chunk, names,
                             p=self.p if self.system.n_p else None,
                             n_samples=int(round(self.sim.duration / self.sim.output_step)), **options)

    def _diagnose(self, t_fail: float, last_xt: np.ndarray, reason: str) -> str:
        """Advice naming the likely cause (see :mod:`regiontrack.diagnosis`)."""
        from ..diagnosis import diagnose

        try:
            return diagnose(self.system, t_fail, float(last_xt[-1]), last_xt[:-1], reason)
        except Exception:   # noqa: BLE001 - advice must never lose the results
            return integrator_advice(self.sim)

    def _rk4_chunk(self, xt: np.ndarray) -> np.ndarray:
        """One call into C: ``samples_per_chunk`` samples of [x; t], one row each."""
        if getattr(self, "_rollout", None) is None:
            if self.library is None:
                raise RuntimeError("the library is not compiled yet")
            self._rollout = ZeroCopyCall(self.library["rollout_chunk"])
        XT, watch = self._rollout(xt, self.sim.step, *self._p_args())
        self._step_watch = watch.copy()
        return XT.copy()

    def _cvodes_chunk(self, library: CompiledLibrary) -> CvodesChunks:
        """A stepper that integrates one chunk with CVODES (BDF) over the compiled right side
        (``self.integrator`` is its CasADi integrator)."""
        stepper = CvodesChunks(library, self.sim, self.samples_per_chunk, self.p if self.system.n_p else None)
        self.integrator = stepper.integrator
        return stepper

    # -- runtime parameters
    def _parameters(self, p) -> np.ndarray:
        if not self.system.n_p:
            if p is not None and np.size(p):
                raise ValueError("this system has no runtime parameters (its config marks none)")
            return np.zeros(0)
        layout = self.system.parameter_layout
        if p is None:
            return layout.defaults()
        p = np.asarray(p, dtype=float).ravel()
        if p.size != layout.size:
            raise ValueError(f"p needs {layout.size} entries (system.parameter_layout: "
                             f"{layout.element_paths}), got {p.size}")
        if not np.all(np.isfinite(p)):
            raise ValueError(f"p must be finite; entries {list(np.flatnonzero(~np.isfinite(p)))} are not")
        return p

    def _p_args(self, p=None) -> list[np.ndarray]:
        """[p] (default: the current run's) for the compiled calls of a parametric system, [] otherwise."""
        if not self.system.n_p:
            return []
        return [self.p if p is None else np.asarray(p, dtype=float)]


@dataclass
class _Trajectory:
    """The samples a run keeps, a block per chunk, and how it ends."""

    times: list[np.ndarray]
    states: list[np.ndarray]
    status: str = "completed"
    message: str = ""

    def keep(self, rows: np.ndarray) -> None:
        """Keep samples (rows [x; t])."""
        self.times.append(rows[:, -1])
        self.states.append(rows[:, :-1])

    def end(self, status: str, message: str) -> None:
        self.status, self.message = status, message


def simulate(system: System, **kwargs) -> Results:
    """Shorthand for ``Simulator(system, **kwargs).run()``."""
    return Simulator(system, **kwargs).run()
