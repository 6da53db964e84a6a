"""The CasADi functions a run compiles: RK4 step and rollout, the per-step watch, the outputs,
and the closed loop in CVODES form.

All of them are built here as symbolic functions; :mod:`regiontrack.compiled` turns them into
C, and :class:`regiontrack.simulation.Simulator` calls them a chunk at a time.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..kinematics import PITCH_LIMIT
from ..state import ETA, V
from ..system import System
from .protocol import SimulatedSystem

__all__ = ["cvodes_rhs", "output_function", "rk4_step", "rk4_update", "rollout_function", "step_watch"]


def rk4_update(f, t, x: list, h) -> list:
    """x(t + h) by one classical RK4 step of x' = f(t, x), the state a list of blocks (casadi
    SX or MX): ``f(t, blocks) -> their rates``; the one RK4 of the simulator and the export."""
    k1 = f(t, x)
    k2 = f(t + h / 2, [xi + h / 2 * ki for xi, ki in zip(x, k1)])
    k3 = f(t + h / 2, [xi + h / 2 * ki for xi, ki in zip(x, k2)])
    k4 = f(t + h, [xi + h * ki for xi, ki in zip(x, k3)])
    return [xi + h / 6 * (a + 2 * b + 2 * c + d) for xi, a, b, c, d in zip(x, k1, k2, k3, k4)]


def rk4_step(closed_loop: ca.Function, nx: int, n_p: int = 0) -> ca.Function:
    """One classical RK4 step of x' = closed_loop(t, x) on the augmented state [x; t].

    Returns ``rk4_step(xt, h) -> xt_next``; carrying t in the state lets
    ``fold``/``mapaccum`` repeat the step without a time grid.  With ``n_p`` runtime
    parameters: ``rk4_step(xt, h, p)`` and ``closed_loop(t, x, p)``.
    """
    xt = ca.MX.sym("xt", nx + 1)
    h = ca.MX.sym("h")
    p = [ca.MX.sym("p", n_p)] if n_p else []
    x, t = xt[:nx], xt[nx]
    x_next, = rk4_update(lambda s, y: [closed_loop(s, y[0], *p)], t, [x], h)
    return ca.Function("rk4_step", [xt, h, *p], [ca.vertcat(x_next, t + h)], ["xt", "h", "p"][:2 + len(p)],
                       ["xt_next"])


def _pairwise(values: list, op):
    """Reduce ``values`` with ``op`` as a balanced tree (short dependency chains in the C)."""
    while len(values) > 1:
        values = [op(values[i], values[i + 1]) if i + 1 < len(values) else values[i]
                  for i in range(0, len(values), 2)]
    return values[0]


def step_watch(nx: int, max_speed: float) -> ca.Function:
    """``watch(x, x_next) -> cause``: the sanity checks applied after every integration step.

    cause is 0 when all hold, else the first failing check: 1 a state component is not
    finite (the sum of all is NaN or infinite then), 2 the pitch singularity (|cos theta| <
    1e-3 after the step, or cos theta changed sign during it), 3 some |v_i| > max_speed.
    Comparisons are false for NaN, so a NaN fails every ``<=`` check (no isfinite in C).
    """
    x, x_next = ca.SX.sym("x", nx), ca.SX.sym("x_next", nx)
    finite = ca.fabs(_pairwise(ca.vertsplit(x_next), lambda a, b: a + b)) <= np.finfo(float).max
    cos_now, cos_next = ca.cos(x[4]), ca.cos(x_next[4])
    pitch_ok = ca.logic_and(ca.fabs(cos_next) >= np.cos(PITCH_LIMIT), cos_now * cos_next > 0)
    speed_ok = _pairwise([ca.fabs(e) for e in ca.vertsplit(x_next[V])], ca.fmax) <= max_speed
    cause = ca.if_else(finite, ca.if_else(pitch_ok, ca.if_else(speed_ok, 0, 3), 2), 1)
    return ca.Function("step_watch", [x, x_next], [cause], ["x", "x_next"], ["cause"])


def _watched(step: ca.Function, watch: ca.Function) -> ca.Function:
    """The step on [xt; t_bad; cause; x_bad]: the part after xt records the first failed check
    (the time at the end of that step, its cause and the state there) and is carried unchanged
    after it.  The xt part is the step itself, so watching never changes the trajectory."""
    nxt = step.size1_in(0)
    xw, h = ca.MX.sym("xw", 2 * nxt + 1), step.mx_in(1)
    p = step.mx_in()[2:]   # runtime parameters, if the step takes them
    xt = xw[:nxt]
    xt_next = step(xt, h, *p)
    cause = watch(xt[:nxt - 1], xt_next[:nxt - 1])
    first = ca.logic_and(xw[nxt + 1] == 0, cause > 0)
    record = ca.vertcat(xt_next[nxt - 1], cause, xt_next[:nxt - 1])
    return ca.Function("rk4_watched", [xw, h, *p], [ca.vertcat(xt_next, ca.if_else(first, record, xw[nxt:]))],
                       ["xw", "h", "p"][:2 + len(p)], ["xw_next"])


def rollout_function(step: ca.Function, steps_per_sample: int, samples: int, name: str = "rollout",
                     watch: ca.Function | None = None) -> ca.Function:
    """``rollout(xt0, h) -> XT``: ``samples`` columns, each ``steps_per_sample`` RK4 steps apart
    (``rollout(xt0, h, p)`` when the step takes runtime parameters p).

    With ``watch`` (see :func:`step_watch`) the checks run after every step, inside the
    compiled loop, and a second output ``watch`` ((nx + 2) x samples) holds, per sample, the
    time, cause and state of the first failed check so far (cause 0: none yet).
    """
    xt, h = step.mx_in(0), step.mx_in(1)
    p = step.mx_in()[2:]   # runtime parameters, if the step takes them
    names = ["xt0", "h", "p"][:2 + len(p)]
    if watch is not None:
        step = _watched(step, watch)
    carried = step.mx_in(0)
    block = step.fold(steps_per_sample) if steps_per_sample > 1 else step
    block = ca.Function("rk4_block", [carried, h, *p], [block(carried, h, *p)], ["xt", *names[1:]], ["xt_next"])
    accumulated = block.mapaccum(samples)   # casadi may rename it (e.g. for N a power of 10)
    if watch is None:
        return ca.Function(name, [xt, h, *p], [accumulated(xt, h, *p)], names, ["XT"])
    nxt = xt.size1()
    XW = accumulated(ca.vertcat(xt, ca.DM.zeros(nxt + 1)), h, *p)
    return ca.Function(name, [xt, h, *p], [XW[:nxt, :], XW[nxt:, :]], names, ["XT", "watch"])


def output_function(system: System) -> ca.Function:
    """``outputs(t, x)``: everything a result file records at one sample.

    With plant options (current, thrusters) also tau_applied, thrust, thrust_demand, current
    (see :class:`regiontrack.system.System`).  With runtime parameters: ``outputs(t, x, p)``.
    """
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", system.nx)
    eta, v, theta_hat = x[ETA], x[V], x[system.state.theta_hat]
    state = {"controller_state": x[system.nx - system.n_controller_states:]} if system.n_controller_states else {}
    pk = {"p": ca.SX.sym("p", system.n_p)} if system.n_p else {}
    c = system.controller(t=t, eta=eta, v=v, theta_hat=theta_hat, **state, **pk)
    lyap = system.lyapunov(t=t, x=x, **pk)
    mon = system.monitor(t=t, x=x, **pk)
    grad_norm = ca.sqrt(ca.sum2(mon["grad_f"] ** 2))
    names = ["tau", "dxi", "f", "grad_norm", "s", "vr", "eta_o", "V", "V_dot_bound", "pitch_margin"]
    values = [c["tau"], c["dxi"], c["f"], grad_norm, c["s"], c["vr"], c["eta_o"], lyap["V"],
              lyap["V_dot_bound"], mon["pitch_margin"]]
    # the config's own regions (for controller.type point the controller's f is the shrunk region's),
    # with |df/d eta|, from which "inside" is judged in world units
    if system.task_region is None or system.lyapunov_terms is None:
        raise ValueError("output_function needs a built System (task_region and lyapunov_terms)")
    task = system.task_region(t=t, eta=eta, **pk)
    names += ["task_f", "task_grad_norm"]
    values += [task["f"], task["grad_norm"]]
    terms = system.lyapunov_terms(t=t, x=x, **pk)
    names += list(terms)
    values += list(terms.values())
    if system.plant_outputs is not None:
        plant = system.plant_outputs(t=t, x=x, **pk)
        for name in ("tau_applied", "thrust", "thrust_demand", "current"):
            names.append(name)
            values.append(plant[name])
    return ca.Function("outputs", [t, x, *pk.values()], values, ["t", "x", *pk], names)


def cvodes_rhs(system: SimulatedSystem) -> ca.Function:
    """The closed loop in integrator form ``(t, x, p) -> ode`` with p the chunk's start time
    (then the runtime parameters, for a parametric system)."""
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", system.nx)
    p = ca.SX.sym("p", 1 + system.n_p)
    z, u = ca.SX(0, 1), ca.SX(0, 1)
    empty = ca.SX(0, 1)
    t0, params = (p[0], [p[1:]]) if system.n_p else (p, [])
    return ca.Function("cvodes_rhs", [t, x, z, p, u], [system.closed_loop(t + t0, x, *params), empty, empty, empty],
                       ca.dyn_in(), ca.dyn_out())

