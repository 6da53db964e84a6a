"""Compiled DOP853 and the explicit-to-implicit switch (``simulation.integrator: dop853 | auto``).

The integrator driver is hand-written C (``regiontrack/csrc/dop853.c``: Dormand-Prince 8(5,3) with
Hairer's error estimate, dense output and stiffness test) built into the run's library next to the
CasADi-generated right-hand side ``regiontrack_rhs`` (the closed loop), so a chunk of the run is one
call into C.  With ``auto`` the run starts with DOP853; when Hairer's test says the problem is stiff
(15 steps with h |lambda| > 6.1) the rest of the chunk goes to CVODES BDF with the compiled analytic
Jacobian (as ``integrator: cvodes``), and at the start of every later chunk a short DOP853 probe
checks whether the stiffness is gone, switching back if so.  Every switch, with its time and reason,
and the step counts of each method end up in ``metrics.json`` (``integrator``).

The right side has a kink wherever a velocity changes sign (|v| in D(v) and in the regressor), and in
the oscillatory start of the paper's runs the angular velocities do so ~6 times per 1e-7 s.  DOP853
ends a step on each such zero (``kink_states``; see ``dop853.c``) instead of shrinking the step that
straddles it 3..8 times: on paper_cube this took the rejected steps from 123,000 to 27,000 and the
right-side evaluations from 4.6e6 to 2.7e6.

:func:`rk4_stability` estimates from the eigenvalues of the Jacobian at t = 0 whether fixed-step RK4
at the configured step is certain to blow up; :func:`choose_integrator` then picks ``auto``.
"""

from __future__ import annotations

import ctypes
import math
import re
from dataclasses import dataclass
from importlib import resources

import casadi as ca
import numpy as np

from .kinematics import PITCH_LIMIT

__all__ = ["C_SOURCES", "Dop853", "HybridStepper", "IntegrationStopped", "Rk4Stability", "choose_integrator",
           "dop853_rhs", "c_sources", "rk4_stability"]

#: the hand-written C files of the driver (package data)
C_SOURCES = ("dop853.h", "dop853_tableau.h", "dop853.c")
RHS_NAME = "regiontrack_rhs"

#: Hairer's dop853 step-size controller constants
SAFETY, FAC_MIN, FAC_MAX = 0.9, 0.333, 6.0
#: CVODES options of the BDF part (as integrator: cvodes, but CVODES may reuse its Jacobian between linear
#: solver setups: CasADi recalculates it at every setup by default; reuse took 25 % off paper_pipe's BDF
#: time at the same steps and setups).  CasADi's "qr" takes ~10-15 % less CPU per BDF step on paper_pipe
#: at 1e-10, but at 1e-12 it runs into CVODES' step budget where csparse does not
BDF_OPTIONS = {"linear_solver": "csparse", "newton_scheme": "direct", "always_recalculate_jacobian": False}
#: a DOP853 probe that runs this many steps without a stiff verdict means "not stiff any more" ...
PROBE_STEPS = 400
#: ... if none of its steps came near DOP853's stability limit (h |lambda| <= this, half of Hairer's 6.1):
#: at a tight tolerance (1e-14) the accuracy-limited step of a stiff stretch is itself at h |lambda| ~ 2..6,
#: where Hairer's test can go hundreds of steps without a verdict (paper_pipe's reference then spent
#: 1.8 s of simulated time, 6e6 steps, in DOP853 at the stability limit)
PROBE_GONE_H_LAMBDA = 3.05
#: where both methods fail in one output interval, DOP853 crosses it at rtol/atol times these (<= 1e-6),
#: each try with this step budget (an output interval of stiff stretch takes ~4e5 stability-limited steps)
RESCUE_LOOSENING = (1e2, 1e4)
RESCUE_MAX_STEPS = 2_000_000

_STATUS_NAMES = {0: "done", 1: "stiff", 2: "not finite", 3: "pitch", 4: "speed", 5: "step too small",
                 6: "max steps", 7: "bad input"}


def c_sources() -> dict[str, str]:
    """File name -> text of the driver's C sources, for :func:`compiled.compile_functions`."""
    folder = resources.files("regiontrack") / "csrc"
    return {name: (folder / name).read_text() for name in C_SOURCES}


def dop853_rhs(closed_loop: ca.Function) -> ca.Function:
    """The closed loop renamed ``regiontrack_rhs`` (the symbol the C driver calls), inputs unchanged."""
    args = [ca.SX.sym(closed_loop.name_in(i), closed_loop.sparsity_in(i)) for i in range(closed_loop.n_in())]
    return ca.Function(RHS_NAME, args, [closed_loop(*args)], closed_loop.name_in(), ["xdot"])


class _Config(ctypes.Structure):
    _fields_ = [("n", ctypes.c_longlong), ("rtol", ctypes.c_double), ("atol", ctypes.c_double),
                ("h_max", ctypes.c_double), ("safety", ctypes.c_double), ("fac_min", ctypes.c_double),
                ("fac_max", ctypes.c_double), ("max_steps", ctypes.c_longlong),
                ("stiff_test_every", ctypes.c_longlong), ("stop_when_stiff", ctypes.c_longlong),
                ("max_speed", ctypes.c_double), ("speed_first", ctypes.c_longlong),
                ("speed_count", ctypes.c_longlong), ("cos_pitch_limit", ctypes.c_double),
                ("pitch_index", ctypes.c_longlong), ("kink_first", ctypes.c_longlong),
                ("kink_count", ctypes.c_longlong)]


class _State(ctypes.Structure):
    _fields_ = [("t", ctypes.c_double), ("h", ctypes.c_double), ("facold", ctypes.c_double),
                ("h_lambda", ctypes.c_double), ("stiff_count", ctypes.c_longlong),
                ("non_stiff_count", ctypes.c_longlong), ("n_accepted", ctypes.c_longlong),
                ("n_rejected", ctypes.c_longlong), ("n_rhs", ctypes.c_longlong),
                ("n_stiff_detections", ctypes.c_longlong), ("n_kink_landings", ctypes.c_longlong),
                ("h_lambda_max", ctypes.c_double),
                ("status", ctypes.c_longlong),
                ("n_out", ctypes.c_longlong), ("bad_index", ctypes.c_longlong), ("bad_value", ctypes.c_double)]


_DOUBLE_P = ctypes.POINTER(ctypes.c_double)


class Dop853:
    """``rt_dop853_run`` of a compiled library, on NumPy arrays.

    Parameters
    ----------
    library_path : path of the shared library holding the driver and ``regiontrack_rhs``
    nx : number of states
    rtol, atol : error control
    max_speed : sanity bound on |v| (states 6..11), checked at every accepted step
    stop_when_stiff : return at the first stiffness detection (``auto``) or only count them (``dop853``)
    speed_states : (first, end) of the states bounded by ``max_speed`` (default v = x[6:12])
    pitch_index : the state checked against the Euler singularity (default theta = x[4]); -1: none
    kink_states : (first, end) of the states at whose zeros the right side has a kink (default:
        ``speed_states``, the velocities of |v| v in D(v) v and of |v| in the regressor); a rejected
        step across such a zero is retried up to it
    """

    def __init__(self, library_path, nx: int, rtol: float, atol: float, max_speed: float,
                 stop_when_stiff: bool, max_steps: int = 10_000_000, speed_states=(6, 12), pitch_index: int = 4,
                 kink_states=None):
        self._lib = ctypes.CDLL(str(library_path))
        self._run = self._lib.rt_dop853_run
        self._run.restype = ctypes.c_int
        self._run.argtypes = [ctypes.POINTER(_Config), ctypes.POINTER(_State), _DOUBLE_P, _DOUBLE_P, _DOUBLE_P,
                              ctypes.c_longlong, _DOUBLE_P]
        self.nx = nx
        kinks = speed_states if kink_states is None else kink_states
        self.config = _Config(n=nx, rtol=rtol, atol=atol, h_max=0.0, safety=SAFETY, fac_min=FAC_MIN,
                              fac_max=FAC_MAX, max_steps=max_steps, stiff_test_every=1,
                              stop_when_stiff=int(stop_when_stiff), max_speed=max_speed,
                              speed_first=speed_states[0], speed_count=speed_states[1] - speed_states[0],
                              cos_pitch_limit=math.cos(PITCH_LIMIT), pitch_index=pitch_index,
                              kink_first=kinks[0], kink_count=kinks[1] - kinks[0])
        self.state = _State(t=0.0, h=0.0, facold=1e-4, h_lambda=-1.0)

    def restart(self, t: float) -> None:
        """Forget the step size and stiffness history (after a switch from another method)."""
        counts = {k: getattr(self.state, k) for k in ("n_accepted", "n_rejected", "n_rhs", "n_stiff_detections",
                                                 "n_kink_landings")}
        self.state = _State(t=t, h=0.0, facold=1e-4, h_lambda=-1.0, **counts)

    def run(self, x: np.ndarray, grid: np.ndarray, p: np.ndarray | None = None, **overrides):
        """Integrate from ``state.t`` over ``grid``; returns (rows written, x at state.t, status).

        ``overrides``: fields of the driver's config for this call only (``max_steps``,
        ``stop_when_stiff``, ``rtol``, ``atol``); None leaves one as constructed."""
        x = np.ascontiguousarray(x, dtype=float).copy()
        grid = np.ascontiguousarray(grid, dtype=float)
        out = np.zeros((len(grid), self.nx))
        config = self.config
        overrides = {k: v for k, v in overrides.items() if v is not None}
        if overrides:
            config = _Config.from_buffer_copy(self.config)
            for name, value in overrides.items():
                setattr(config, name, type(getattr(config, name))(value))
        p = None if p is None else np.ascontiguousarray(p, dtype=float)    # held until the call returns
        p_ptr = None if p is None else p.ctypes.data_as(_DOUBLE_P)
        status = self._run(ctypes.byref(config), ctypes.byref(self.state), x.ctypes.data_as(_DOUBLE_P), p_ptr,
                           grid.ctypes.data_as(_DOUBLE_P), len(grid), out.ctypes.data_as(_DOUBLE_P))
        return out[:self.state.n_out], x, status


class IntegrationStopped(Exception):
    """A stepper stopped inside a chunk: ``rows`` (samples of [x; t]) were computed before it."""

    def __init__(self, rows: np.ndarray, status: str, message: str):
        super().__init__(message)
        self.rows, self.status, self.message = rows, status, message


@dataclass
class Switch:
    t: float
    to: str
    reason: str


class HybridStepper:
    """One chunk of samples per call, with DOP853 in C and (for ``auto``) CVODES BDF when stiff.

    ``stepper(xt) -> rows`` has the interface of the other steppers of
    :class:`regiontrack.simulation.Simulator`: ``xt = [x; t]`` at a sample, ``rows`` the next
    ``samples_per_chunk`` samples of [x; t].  ``p``: the runtime parameters of a parametric system
    (both methods get them).  ``layout`` (``speed_states``, ``pitch_index``) goes to
    :class:`Dop853` for states that are not regiontrack's [eta; v; theta_hat].  ``bdf_tolerance``
    (rtol, atol) of the BDF part, if not the config's (a reference run: DOP853 at 1e-14, BDF at 1e-12).

    With ``auto`` one method's failure does not end the run while the other can go on: when
    DOP853's step collapses (t + h rounds to t, e.g. at a jump of the right side under a tight
    tolerance) BDF takes over from there; when CVODES fails inside an output interval, DOP853
    (stiffness test off) integrates that interval and BDF goes on after it.  Each handover is a
    switch with its reason; only when both fail on the same stretch does the run stop ("failed").
    """

    def __init__(self, library, sim, nx: int, samples_per_chunk: int, names: list[str], p=None,
                 n_samples: int | None = None, bdf_tolerance: tuple[float, float] | None = None,
                 bdf_options: dict | None = None, **layout):
        self.sim, self.nx, self.names = sim, nx, names
        self.p = None if p is None or np.size(p) == 0 else np.ascontiguousarray(p, dtype=float).ravel()
        self.bdf_options = {**BDF_OPTIONS, **(bdf_options or {})}
        tolerance = bdf_tolerance or (sim.rtol, sim.atol)
        self.bdf_rtol, self.bdf_atol = float(tolerance[0]), float(tolerance[1])
        self.n_samples = n_samples              # samples of the whole run: the last chunk stops there
        self.samples_per_chunk = samples_per_chunk
        self.switching = sim.integrator == "auto"
        self.dop = Dop853(library.path, nx, sim.rtol, sim.atol, sim.sanity.max_speed,
                          stop_when_stiff=self.switching, **layout)
        self.method = "dop853"
        self.switches: list[Switch] = []
        self.bdf_steps = 0
        self.bdf_rhs = 0
        self.bdf_jacobians = 0
        self.probes = 0
        self.probes_near_limit = 0              # probes without a verdict whose steps reached h |lambda| > 3.05
        self.rescues = 0                        # output intervals DOP853 integrated for a failed CVODES
        self.retries: list[dict] = []           # BDF calls over a chunk that failed and were redone by interval
        self._dae = library["cvodes_rhs"] if self.switching else None

    # -- one chunk
    def __call__(self, xt: np.ndarray) -> np.ndarray:
        t0, x = float(xt[-1]), np.array(xt[:-1], dtype=float)
        first = int(round(t0 / self.sim.output_step))          # index of the sample at t0
        count = self.samples_per_chunk
        if self.n_samples is not None:
            count = max(1, min(count, self.n_samples - first))
        grid = t0 + self.sim.output_step * np.arange(1, count + 1)
        rows: list[np.ndarray] = []
        done = 0
        if self.method == "bdf":
            # is the stiffness gone? a short DOP853 probe with Hairer's test decides
            self.probes += 1
            self.dop.restart(t0)
            x, done = self._dop(x, grid, rows, done, probe=True)
        while done < len(grid):
            if self.method == "dop853":
                x, done = self._dop(x, grid, rows, done, probe=False)
            else:
                x, done = self._bdf(x, grid, rows, done)
        return np.vstack(rows)

    def _dop(self, x, grid, rows, done, probe: bool):
        before, t_before = self.dop.state.n_accepted, self.dop.state.t
        written, x, status = self.dop.run(x, grid[done:], self.p, max_steps=PROBE_STEPS if probe else None)
        if len(written):
            rows.append(np.column_stack([written, grid[done:done + len(written)]]))
        done += len(written)
        t = self.dop.state.t
        if status == 1:                                         # stiff
            if not probe:
                self.switches.append(Switch(t, "bdf", (
                    f"Hairer's stiffness test: h |lambda| = {self.dop.state.h_lambda:.3g} > 6.1 on 15 accepted "
                    f"steps (h = {self.dop.state.h:.3g} s)")))
            self.method = "bdf"
        elif probe and status in (0, 6) and self.dop.state.h_lambda_max > PROBE_GONE_H_LAMBDA:
            self.probes_near_limit += 1                         # no verdict, but steps at the stability limit
        elif probe and status in (0, 6):                        # the budget or the chunk ran out, never stiff
            self.switches.append(Switch(t_before, "dop853", (
                f"stiffness gone: {self.dop.state.n_accepted - before} DOP853 steps without a stiff verdict, "
                f"h |lambda| at most {self.dop.state.h_lambda_max:.3g}")))
            self.method = "dop853"
        elif status == 5 and self.switching:                    # DOP853's step collapsed: BDF goes on from t
            if not probe:                                       # (a probe that collapses: stay with BDF)
                self.switches.append(Switch(t, "bdf", self._collapse_reason(t)))
            self.method = "bdf"
        elif status != 0:
            self._stop(rows, status, t, x)
        return x, done

    def _collapse_reason(self, t: float) -> str:
        return (f"DOP853's step collapsed at t = {t:.9g} s (h = {self.dop.state.h:.3g} s, t + h rounds to t "
                f"under rtol/atol {self.sim.rtol:g}/{self.sim.atol:g})")

    def _stop(self, rows, status, t, x, also: str = ""):
        names = self.names
        i, value = int(self.dop.state.bad_index), float(self.dop.state.bad_value)
        kept = np.vstack(rows) if rows else np.zeros((0, self.nx + 1))
        if status == 2:
            reason = f"{names[i]} became {value} (not finite)"
        elif status == 3:
            reason = (f"eta[4] (theta) = {value:.6g} rad reached the Euler-angle singularity "
                      "(|cos theta| < 1e-3), where J2(eta) is singular")
        elif status == 4:
            reason = f"{names[i]} = {value:.4g} exceeds simulation.sanity.max_speed = {self.sim.sanity.max_speed:g}"
        else:
            # auto has tried both methods here already: only the tolerance is left to change
            other = "" if self.switching else " or integrator: auto (CVODES BDF where DOP853 cannot go on)"
            raise IntegrationStopped(kept, "failed", (
                f"the {self.sim.integrator} integrator stopped at t = {t:.6g} s: {also}DOP853 "
                f"{_STATUS_NAMES.get(status, status)} (step size {self.dop.state.h:.3g} s). Try looser "
                f"simulation.rtol/atol (now {self.sim.rtol:g}/{self.sim.atol:g}){other}"))
        raise IntegrationStopped(kept, "diverged", (
            f"simulation diverged at t = {t:.6g} s (checked at every DOP853 step): {reason}. "
            f"Try tighter simulation.rtol/atol (now {self.sim.rtol:g}/{self.sim.atol:g})"))

    def _cvodes(self, x, t_start: float, times: np.ndarray) -> np.ndarray:
        """CVODES BDF from (t_start, x) onto ``times``: one row of x per time (RuntimeError if it fails)."""
        assert self._dae is not None, "BDF needs the library's cvodes_rhs (integrator: auto)"
        integrator = ca.integrator(
            "bdf", "cvodes", self._dae, 0.0, times - t_start,
            {"abstol": self.bdf_atol, "reltol": self.bdf_rtol, "max_num_steps": self.sim.max_num_steps,
             **self.bdf_options})
        try:
            with np.errstate(all="ignore"):
                xf = np.array(integrator(x0=x, p=t_start if self.p is None else np.r_[t_start, self.p])["xf"]).T
        finally:
            try:
                stats = integrator.stats()
            except RuntimeError:                                # no stats of a call that failed early
                stats = {}
            self.bdf_steps += int(stats.get("nsteps", 0))
            self.bdf_rhs += int(stats.get("nfevals", 0))
            self.bdf_jacobians += int(stats.get("nlinsetups", 0))
        return xf

    def _bdf(self, x, grid, rows, done):
        t_start = self.dop.state.t
        rest = grid[done:]
        try:
            xf = self._cvodes(x, t_start, rest)
        except RuntimeError as exc:                            # again by interval, from t_start
            self.retries.append({"t_s": t_start, "until_s": float(rest[-1]), "failure": _cvodes_failure(exc)})
            return self._bdf_by_interval(x, grid, rows, done)
        rows.append(np.column_stack([xf, rest]))
        self.dop.state.t = float(rest[-1])
        return xf[-1].copy(), len(grid)

    def _bdf_by_interval(self, x, grid, rows, done):
        """CVODES failed somewhere in grid[done:]: again from one output interval, doubling the span of
        each call after one that succeeds (back to long calls past the trouble); a failed span is redone
        from one interval, and a single interval that fails is integrated by DOP853 with its stiffness
        test off, after which BDF goes on the same way to the end of the chunk."""
        t, span = self.dop.state.t, 1
        while done < len(grid):
            stop = min(done + span, len(grid))
            try:
                xf = self._cvodes(x, t, grid[done:stop])
            except RuntimeError as exc:
                if span > 1:
                    self.retries[-1]["spans_redone"] = self.retries[-1].get("spans_redone", 0) + 1
                    span = 1
                    continue
                failure = _cvodes_failure(exc)
                self.switches.append(Switch(t, "dop853", (
                    f"CVODES BDF failed between t = {t:.9g} s and {grid[done]:.9g} s ({failure}); DOP853 "
                    "integrates that interval")))
                self.rescues += 1
                written, x = self._rescue(x, t, grid[done:done + 1], rows, failure)
                rows.append(np.column_stack([written, grid[done:done + 1]]))
                self.switches.append(Switch(float(grid[done]), "bdf", "past the interval where CVODES BDF failed"))
                t, done = float(grid[done]), done + 1
                self.dop.state.t = t
                continue
            rows.append(np.column_stack([xf, grid[done:stop]]))
            x, t, done = xf[-1].copy(), float(grid[stop - 1]), stop
            self.dop.state.t = t
            span *= 2
        return x, done

    def _rescue(self, x, t: float, interval: np.ndarray, rows, failure: str):
        """DOP853 (stiffness test off) over the output interval where CVODES failed.  Where both fail
        (a jump of the right side that neither steps over at this tolerance: DOP853's step collapses or
        runs out of its budget),
        DOP853 crosses that one interval at a looser tolerance (x 1e2, then x 1e4, at most 1e-6), which
        the switch's reason records; only if that fails too does the run stop."""
        rtol, atol = self.sim.rtol, self.sim.atol
        for loosen in (1.0, *RESCUE_LOOSENING):
            self.dop.restart(t)
            tolerance = {} if loosen == 1.0 else {"rtol": min(rtol * loosen, 1e-6), "atol": min(atol * loosen, 1e-6)}
            written, x_end, status = self.dop.run(x, interval, self.p, stop_when_stiff=False,
                                                  max_steps=RESCUE_MAX_STEPS, **tolerance)
            if status == 0:
                if tolerance:
                    self.switches[-1].reason += (
                        f"; DOP853 could not cross it at the run's tolerance either, so it did at rtol/atol "
                        f"{tolerance['rtol']:g}/{tolerance['atol']:g}")
                return written, x_end
            if status not in (5, 6):                          # diverged, not a collapse or budget: stop
                break
        self._stop(rows, status, self.dop.state.t, x_end,
                   also=f"CVODES BDF failed from t = {t:.9g} s ({failure}), then ")

    # -- the record for metrics.json
    def report(self) -> dict:
        s = self.dop.state
        report = {
            "method": self.sim.integrator,
            "dop853": {"accepted_steps": int(s.n_accepted), "rejected_steps": int(s.n_rejected),
                       "rhs_evaluations": int(s.n_rhs), "stiffness_detections": int(s.n_stiff_detections),
                       "kink_landings": int(s.n_kink_landings)},
            "switches": [{"t_s": sw.t, "to": sw.to, "reason": sw.reason} for sw in self.switches],
        }
        if self.switching:
            report["bdf"] = {"steps": self.bdf_steps, "rhs_evaluations": self.bdf_rhs,
                             "jacobian_setups": self.bdf_jacobians, "stiffness_probes": self.probes,
                             "probes_at_the_stability_limit": self.probes_near_limit,
                             "retried_by_interval": self.retries, "intervals_rescued_by_dop853": self.rescues}
        return report


def _cvodes_failure(exc: RuntimeError) -> str:
    """The CVODES flag of a failed call (e.g. 'CV_TOO_MUCH_WORK'), else the error's last line."""
    text = str(exc)
    flags = re.findall(r"CV_[A-Z_]+", text)
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return flags[-1] if flags else (lines[-1][:200] if lines else type(exc).__name__)


# ----------------------------------------------------------------------------- RK4 stability at t = 0
def rk4_amplification(z: np.ndarray) -> np.ndarray:
    """|R(z)| of classical RK4, R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24."""
    return np.abs(1 + z + z ** 2 / 2 + z ** 3 / 6 + z ** 4 / 24)


@dataclass
class Rk4Stability:
    unstable: bool
    eigenvalue: complex      # the mode RK4 amplifies most relative to the exact flow
    amplification: float     # |R(h lambda)| of that mode
    exact: float             # |exp(h lambda)|, the exact growth per step
    step: float

    def describe(self) -> str:
        lam = self.eigenvalue
        return (f"at t = 0 the closed loop's Jacobian has eigenvalue {lam.real:.3g}{lam.imag:+.3g}j 1/s; "
                f"fixed-step RK4 at simulation.step = {self.step:g} s multiplies that mode by "
                f"|R(h lambda)| = {self.amplification:.3g} per step (exact flow: {self.exact:.3g})")


def rk4_stability(closed_loop: ca.Function, x0: np.ndarray, step: float, p=None) -> Rk4Stability:
    """Is fixed-step RK4 at ``step`` certain to diverge from ``x0``?

    A mode lambda of the Jacobian d closed_loop / dx at (0, x0) is amplified per step by
    |R(h lambda)| and by |exp(h lambda)| in the exact flow; RK4 is unstable when some mode
    grows numerically (|R| > 1) and at least ten times faster than the exact flow per step,
    i.e. the growth is an artefact of the step, not of the dynamics.
    """
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", closed_loop.sparsity_in(1))
    if closed_loop.n_in() > 2 and p is None:
        raise ValueError("closed_loop takes runtime parameters: pass p (e.g. system.parameter_vector())")
    args = [t, x] + ([ca.DM(np.asarray(p, dtype=float).ravel())] if closed_loop.n_in() > 2 else [])
    jac = ca.Function("rk4_check_jacobian", [t, x], [ca.jacobian(closed_loop(*args), x)])
    with np.errstate(all="ignore"):
        a = np.array(jac(0.0, x0))
        lam = np.linalg.eigvals(a) if np.all(np.isfinite(a)) else np.array([np.inf + 0j])
        z = step * lam
        amp = rk4_amplification(z)
        exact = np.exp(np.clip(z.real, -700, 700))
        ratio = amp / np.maximum(exact, 1e-300)
    worst = int(np.nanargmax(np.where(np.isfinite(ratio), ratio, np.inf)))
    unstable = bool(amp[worst] > 1 and ratio[worst] > 10) or not np.isfinite(amp[worst])
    return Rk4Stability(unstable, complex(lam[worst]), float(amp[worst]), float(exact[worst]), step)


def choose_integrator(config, closed_loop: ca.Function, x0: np.ndarray, p=None):
    """(config to run, note or None): an RK4 config certain to diverge runs with ``auto`` instead.

    ``p``: the runtime parameters of a parametric system (its closed_loop takes them)."""
    sim = config.simulation
    if sim.integrator != "rk4":
        return config, None
    check = rk4_stability(closed_loop, x0, sim.step, p)
    if not check.unstable:
        return config, None
    note = (f"simulation.integrator: rk4 is certain to diverge here ({check.describe()}); "
            "running with integrator: auto (DOP853, switching to CVODES BDF when stiff) instead")
    new_sim = sim.model_copy(update={"integrator": "auto", "chunk": max(sim.chunk, 5.0)})
    return config.model_copy(update={"simulation": new_sim}), note
