"""The runner: :class:`Simulator` compiles a run's functions and advances it a chunk per call into C.

See :mod:`regiontrack.simulation` for the chunked loop.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from ..compiled import CompiledLibrary, compile_functions
from ..dop853 import HybridStepper, IntegrationStopped, c_sources, dop853_rhs
from ..kinematics import PITCH_LIMIT
from ..results import Results
from ..state import V
from ..system import System
from .checks import _advice, state_names
from .functions import _n_p, cvodes_rhs, output_function, rk4_step, rollout_function, step_watch
from .runtime import ZeroCopyCall, _InterruptAtChunkEnd, _make_bar, _progress_enabled

__all__ = ["BUILD_FLAGS", "Simulator", "simulate"]

#: compiler flags of the (hot: called every step, cold: outputs once per sample) files of a run's library
BUILD_FLAGS = {"optimized": (("-O3",), ("-O1",)), "fast": (("-O1",), ("-O0",))}


class Simulator:
    """Run a :class:`System` with the integrator its config names.

    Parameters
    ----------
    system : System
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

    def __init__(self, system: System, cache_dir=None, progress: bool | None = None,
                 stepper_options: dict | None = None, fast_build: bool = False):
        self.system = system
        self.fast_build = fast_build
        self.stepper_options = dict(stepper_options or {})
        self.sim = system.config.simulation
        self.cache_dir = cache_dir
        self.progress = _progress_enabled() if progress is None else progress
        if self.sim.integrator == "rk4":
            self.steps_per_sample = int(round(self.sim.output_step / self.sim.step))
        else:
            self.steps_per_sample = 1
        chunk = self.sim.chunk
        assert chunk is not None, "SimulationConfig fills in the chunk"
        self.samples_per_chunk = max(1, int(round(chunk / self.sim.output_step)))
        self.library: CompiledLibrary | None = None
        law = system.law
        # eta_o at a chunk's sample times, for the position sanity check (cheap, in the VM)
        p = [system.p] if _n_p(system) else []
        self._reference = ca.Function("eta_o", [law.t, *p], [law.eta_o]).map(self.samples_per_chunk)
        # the runtime parameters of the current run (see run)
        self.p = system.parameter_layout.defaults() if _n_p(system) else np.zeros(0)

    # -- compiled functions
    def hot_functions(self) -> list[ca.Function]:
        """What the integrator calls at every step, compiled at -O3."""
        system = self.system
        if self.sim.integrator == "rk4":
            step = rk4_step(system.closed_loop, system.nx, _n_p(system))
            watch = (system.step_watch(self.sim.sanity.max_speed) if hasattr(system, "step_watch")   # e.g. a fleet
                     else step_watch(system.nx, self.sim.sanity.max_speed))
            return [rollout_function(step, self.steps_per_sample, self.samples_per_chunk, "rollout_chunk",
                                     watch=watch)]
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
        # a system may define its own outputs (e.g. regiontrack.fleet's group)
        outputs = system.output_function() if hasattr(system, "output_function") else output_function(system)
        mapped = outputs.map(self.samples_per_chunk, "serial")
        t, x = ca.MX.sym("t", 1, self.samples_per_chunk), ca.MX.sym("x", system.nx, self.samples_per_chunk)
        p = [ca.MX.sym("p", system.n_p)] if _n_p(system) else []
        # the stubs match casadi.Function's MX overload only for a plain list[MX], not [t, x, *p]
        return [ca.Function("outputs_chunk", [t, x, *p], mapped(t, x, *p),  # type: ignore[list-item, arg-type]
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
        if x0 is None:
            x0 = system.x0_for(self.p) if hasattr(system, "x0_for") else system.x0.copy()
        x0 = np.asarray(x0, dtype=float).ravel()
        if x0.size != system.nx:
            raise ValueError(f"x0 needs {system.nx} entries ({', '.join(state_names(system))}), got {x0.size}")
        timings = {"build": system.build_seconds, "generate": library.generate_seconds,
                   "compile": library.compile_seconds, "load": library.load_seconds,
                   "cache_hit": float(library.cache_hit)}
        n_samples_total = int(round(self.sim.duration / self.sim.output_step))
        times = [np.array([0.0])]
        states = [x0[None, :]]
        status, message = "completed", ""
        stepper = self._stepper(library, **self.stepper_options)
        bar = _make_bar(n_samples_total, self.progress, system.config.name)
        start = time.perf_counter()
        done = 0
        xt = np.r_[x0, 0.0]
        bad_start, reason = self._first_divergent(xt[None, :])
        if bad_start is not None:
            n_samples_total = 0
            status, message = "diverged", f"the initial state is unusable: {reason}"
        interrupt = _InterruptAtChunkEnd()
        try:
            while done < n_samples_total:
                if interrupt.requested:
                    raise KeyboardInterrupt
                self._step_watch: np.ndarray | None = None
                try:
                    chunk = stepper(xt)                        # (samples_per_chunk, nx + 1)
                except IntegrationStopped as stop:              # inside a chunk (DOP853's per-step checks)
                    take = min(len(stop.rows), n_samples_total - done)
                    bad_row, reason = self._first_divergent(stop.rows[:take], previous_pitch=xt[4])
                    take = take if bad_row is None else bad_row
                    times.append(stop.rows[:take, -1])
                    states.append(stop.rows[:take, :-1])
                    status, message = stop.status, stop.message
                    if bad_row is not None:
                        status = "diverged"
                        message = (f"simulation diverged at t = {stop.rows[bad_row, -1]:.6g} s: {reason}. "
                                   + _advice(self.sim))
                    break
                except RuntimeError as exc:
                    if interrupt.requested:                     # Ctrl-C seen inside CasADi's integrator
                        raise KeyboardInterrupt from None
                    status = "failed"
                    message = (f"the {self.sim.integrator} integrator failed between t = {xt[-1]:.6g} s and "
                               f"t = {xt[-1] + self.sim.chunk:.6g} s: {str(exc).splitlines()[0][:300]}. "
                               + _advice(self.sim))
                    break
                take = min(len(chunk), n_samples_total - done)
                chunk = chunk[:take]
                bad_row, reason = self._first_divergent(chunk, previous_pitch=xt[4])
                step_row, step_reason = self._first_failed_step(take) if self.sim.integrator == "rk4" else (None, "")
                if step_row is not None and (bad_row is None or step_row <= bad_row):
                    assert self._step_watch is not None, "a failed step was read from the step watch"
                    bad_row, t_fail = step_row, float(self._step_watch[step_row, 0])
                    message = f"simulation diverged {step_reason}"
                elif bad_row is not None:
                    t_fail = float(chunk[bad_row, -1])
                    message = f"simulation diverged at t = {t_fail:.6g} s: {reason}"
                if bad_row is not None:
                    times.append(chunk[:bad_row, -1])
                    states.append(chunk[:bad_row, :-1])
                    status = "diverged"
                    last = chunk[bad_row - 1] if bad_row > 0 else xt
                    message += ". " + self._diagnose(t_fail, last, message)
                    break
                times.append(chunk[:, -1])
                states.append(chunk[:, :-1])
                done += take
                xt = chunk[-1]
                bar.update(take)
        except KeyboardInterrupt:
            status = "interrupted"
            by = "the user" if interrupt.signal_name in ("", "SIGINT") else interrupt.signal_name
            message = f"interrupted by {by} at t = {xt[-1]:.6g} s; the samples up to there are kept"
        finally:
            interrupt.restore()
            bar.close()
        timings["simulate"] = time.perf_counter() - start
        t = np.concatenate(times)
        x = np.concatenate(states)
        post = time.perf_counter()
        outputs = self._outputs(library, t, x)
        timings["outputs"] = time.perf_counter() - post
        tol = system.config.metrics.entry_tolerance
        inside = outputs["task_f"] <= tol * outputs["task_grad_norm"]
        results = Results(t=t, x=x, outputs=outputs, parameter_names=system.parameter_names,
                          status=status, message=message, timings=timings, inside=inside,
                          entry_tolerance=tol, config=system.config, theta_true=system.theta_true)
        if isinstance(stepper, HybridStepper):
            results.integrator_log = stepper.report()
        return results

    def _stepper(self, library: CompiledLibrary, **options):
        """``stepper(xt) -> rows``: the next chunk of samples of [x; t] with the configured integrator.

        ``options`` go to :class:`regiontrack.dop853.HybridStepper` (dop853 and auto only).
        """
        if self.sim.integrator == "rk4":
            return self._rk4_chunk
        if self.sim.integrator == "cvodes":
            return self._cvodes_chunk(library)
        if hasattr(self.system, "vehicle_states"):      # a fleet: the per-sample checks name the vehicle
            options = {"speed_states": (0, 0), "pitch_index": -1, **options}
            names = [f"x[{i}]" for i in range(self.system.nx)]
        else:
            names = state_names(self.system)
        return HybridStepper(library, self.sim, self.system.nx, self.samples_per_chunk, names,
                             p=self.p if _n_p(self.system) else None,
                             n_samples=int(round(self.sim.duration / self.sim.output_step)), **options)

    def _diagnose(self, t_fail: float, last_xt: np.ndarray, reason: str) -> str:
        """Advice naming the likely cause (see :mod:`regiontrack.diagnosis`)."""
        from ..diagnosis import diagnose

        try:
            return diagnose(self.system, t_fail, float(last_xt[-1]), last_xt[:-1], reason)
        except Exception:   # noqa: BLE001 - advice must never lose the results
            return _advice(self.sim)

    def _rk4_chunk(self, xt: np.ndarray) -> np.ndarray:
        """One call into C: ``samples_per_chunk`` samples of [x; t], one row each."""
        if getattr(self, "_rollout", None) is None:
            if self.library is None:
                raise RuntimeError("the library is not compiled yet")
            self._rollout = ZeroCopyCall(self.library["rollout_chunk"])
        XT, watch = self._rollout(xt, self.sim.step, *self._p_args())
        self._step_watch = watch.copy()
        return XT.copy()

    def _first_failed_step(self, take: int):
        """(row, reason) of the first sample after an integration step that failed a check of
        :func:`step_watch` (the samples before it are clean), else (None, '')."""
        watch = getattr(self, "_step_watch", None)
        if watch is None:
            return None, ""
        failed = np.flatnonzero(watch[:take, 1] > 0)
        if failed.size == 0:
            return None, ""
        t_bad, cause, x = watch[failed[0], 0], int(watch[failed[0], 1]), watch[failed[0], 2:]
        names = state_names(self.system)
        if cause == 1:
            j = int(np.flatnonzero(~np.isfinite(x))[0])
            reason = f"{names[j]} became {x[j]} (not finite)"
        elif cause == 2:
            reason = (f"eta[4] (theta) = {x[4]:.6g} rad reached or crossed the Euler-angle singularity "
                      "(|cos theta| < 1e-3 or theta crossed +-90 deg), where J2(eta) is singular")
        else:
            j = V.start + int(np.argmax(np.abs(x[V])))
            reason = f"{names[j]} = {x[j]:.4g} exceeds simulation.sanity.max_speed = {self.sim.sanity.max_speed:g}"
        return int(failed[0]), (f"at t = {t_bad:.6g} s (checked at the integration step ending there, "
                                f"between saved samples): {reason}")

    def _cvodes_chunk(self, library: CompiledLibrary):
        """A stepper that integrates one chunk with CVODES (BDF) over the compiled right side."""
        grid = self.sim.output_step * np.arange(1, self.samples_per_chunk + 1)
        dae = library["cvodes_rhs"]
        integrator = ca.integrator(
            "chunk", "cvodes", dae, 0.0, grid,
            {"abstol": self.sim.atol, "reltol": self.sim.rtol, "max_num_steps": self.sim.max_num_steps,
             "linear_solver": "csparse", "newton_scheme": "direct"},
        )
        self.integrator = integrator

        def step(xt: np.ndarray) -> np.ndarray:
            t0 = float(xt[-1])
            with np.errstate(all="ignore"):
                xf = np.array(integrator(x0=xt[:-1], p=np.r_[t0, self._p_args()[0]] if self._p_args() else t0)["xf"])
            return np.vstack([xf, t0 + grid]).T

        return step

    def _first_divergent(self, chunk: np.ndarray, previous_pitch: float | None = None):
        """(row, reason) of the first sample that is non-finite or out of bounds, else (None, '').

        ``previous_pitch`` (the pitch of the sample before the chunk) lets a crossing of
        theta = +-90 deg between two samples be seen as a sign change of cos theta.
        """
        names = state_names(self.system)
        sanity = self.sim.sanity
        x = chunk[:, :-1]
        bad = ~np.isfinite(x)
        with np.errstate(all="ignore"):
            times = np.resize(chunk[:, -1], self.samples_per_chunk)   # a last, shorter chunk is padded
            eta_o = self._reference(times, *self._p_args()).full().T[:len(chunk)]
            distance = np.linalg.norm(x[:, :3] - eta_o[:, :3], axis=1)
        far = ~(distance <= sanity.max_position_error)
        speed = np.abs(x[:, V]) > sanity.max_speed
        params = np.abs(x[:, self.system.state.theta_hat]) > sanity.max_parameter
        with np.errstate(all="ignore"):
            cos_pitch = np.cos(x[:, 4])
            before = np.r_[np.cos(previous_pitch) if previous_pitch is not None else cos_pitch[0], cos_pitch[:-1]]
            pitch = (np.abs(cos_pitch) < np.cos(PITCH_LIMIT)) | (before * cos_pitch < 0)
        rows = np.flatnonzero(bad.any(1) | far | speed.any(1) | params.any(1) | pitch)
        if rows.size == 0:
            return None, ""
        r = rows[0]
        if bad[r].any():
            j = int(np.flatnonzero(bad[r])[0])
            return r, f"{names[j]} became {x[r, j]} (not finite)"
        if far[r]:
            return r, (f"the position is {distance[r]:.4g} m from the reference point eta_o, beyond "
                       f"simulation.sanity.max_position_error = {sanity.max_position_error:g} m")
        if pitch[r]:
            return r, (f"eta[4] (theta) = {x[r, 4]:.6g} rad reached or crossed the Euler-angle singularity "
                       "(|cos theta| < 1e-3 or theta crossed +-90 deg), where J2(eta) is singular")
        if speed[r].any():
            j = V.start + int(np.flatnonzero(speed[r])[0])
            return r, (f"{names[j]} = {x[r, j]:.4g} exceeds simulation.sanity.max_speed = "
                       f"{sanity.max_speed:g}")
        j = self.system.state.theta_hat.start + int(np.flatnonzero(params[r])[0])
        return r, (f"{names[j]} = {x[r, j]:.4g} exceeds simulation.sanity.max_parameter = "
                   f"{sanity.max_parameter:g}")

    def _outputs(self, library: CompiledLibrary, t: np.ndarray, x: np.ndarray) -> dict[str, np.ndarray]:
        """Evaluate the output function at every sample, a chunk per call into C."""
        fn = library["outputs_chunk"]
        call = ZeroCopyCall(fn)
        k = self.samples_per_chunk
        n = len(t)
        pad = (-n) % k
        tp = np.r_[t, np.repeat(t[-1:], pad)]
        xp = np.vstack([x, np.repeat(x[-1:], pad, axis=0)])
        collected: dict[str, list] = {name: [] for name in fn.name_out()}
        with np.errstate(all="ignore"):
            for i in range(0, n + pad, k):
                for name, value in zip(collected, call(tp[i:i + k], xp[i:i + k], *self._p_args())):
                    collected[name].append(value.copy())
        return {name: np.concatenate(v)[:n] for name, v in collected.items()}


    def _parameters(self, p) -> np.ndarray:
        if not _n_p(self.system):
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

    def _p_args(self) -> list[np.ndarray]:
        """[p] for the compiled calls of a parametric system, [] otherwise."""
        return [self.p] if _n_p(self.system) else []


def simulate(system: System, **kwargs) -> Results:
    """Shorthand for ``Simulator(system, **kwargs).run()``."""
    return Simulator(system, **kwargs).run()
