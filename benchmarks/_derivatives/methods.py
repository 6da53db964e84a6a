"""derivatives.py, methods: finite differences, complex step, hand formulas and AD evaluated at a state,
their errors against the reference, their cost per evaluation and the boundary-tie diagnostic."""

from __future__ import annotations

from collections.abc import Callable

import _reference as ref
import casadi as ca
import mpmath as mp
import numpy as np
from _harness import median_us

from .setup import CS_STEP, QUANTITIES, STEPS, Implementations, State, _mat, _vec


# =========================================================================== methods
def line_fd(fun: Callable, state: State, h: float, kind: str) -> np.ndarray:
    """Finite difference of fun(t, eta) along (1, J(eta) v), central or forward."""
    t, eta, e = state.t, state.eta, state.eta_dot
    if kind == "central":
        return (fun(t + h, eta + h * e) - fun(t - h, eta - h * e)) / (2 * h)
    return (fun(t + h, eta + h * e) - fun(t, eta)) / h


def coordinate_fd(fun: Callable, x: np.ndarray, h: float, kind: str) -> np.ndarray:
    """Finite-difference Jacobian of fun(x) (columns = coordinates of x)."""
    cols = []
    base = fun(x) if kind == "forward" else None
    for j in range(len(x)):
        e = np.zeros_like(x)
        e[j] = h
        cols.append((fun(x + e) - fun(x - e)) / (2 * h) if kind == "central" else (fun(x + e) - base) / h)
    return np.column_stack(cols)


def method_evaluators(impl: Implementations, state: State) -> dict[str, dict[str, Callable]]:
    """quantity -> method -> callable(h) returning the derivative (h ignored where not a step)."""
    tk, hand, cs = impl.toolkit, impl.hand, impl.cs
    t, eta, v, d = state.t, state.eta, state.v, state.d
    theta = impl.system.theta_true
    names = impl.system.split.names
    vr_in, ar_in = state.vr_in, state.ar_in

    def vr(t_, eta_):
        return _vec(tk.vr(t_, eta_))

    def dxi(t_, eta_):
        return _vec(tk.dxi(t_, eta_))

    def f(d_):
        return _vec(tk.f(d_))

    def dyn(th):
        return _vec(tk.dynamics_in_theta(th, eta, v, vr_in, ar_in))

    def cs_line(fun):
        z = fun(t + 1j * CS_STEP, eta + 1j * CS_STEP * state.eta_dot)
        return np.imag(z) / CS_STEP

    def cs_grad():
        cols = []
        for j in range(6):
            z = d.astype(complex)
            z[j] += 1j * CS_STEP
            cols.append(np.imag(cs.region(z)[0]) / CS_STEP)
        return np.column_stack(cols)

    def cs_yd():
        cols = []
        for n in names:
            th = {m: complex(x) for m, x in zip(names, theta)}
            th[n] += 1j * CS_STEP
            cols.append(np.imag(cs.inverse_dynamics(th, eta, v, vr_in, ar_in)) / CS_STEP)
        return np.column_stack(cols)

    return {
        "vr_dot": {
            "AD": lambda h=None: _vec(tk.vr_dot(t, eta, v)),
            "complex step": lambda h=None: cs_line(cs.reference_velocity),
            "hand": lambda h=None: hand.derivatives(t, eta, v)["vr_dot"],
            "FD central": lambda h: line_fd(vr, state, h, "central"),
            "FD forward": lambda h: line_fd(vr, state, h, "forward"),
        },
        "grad_f": {
            "AD": lambda h=None: _mat(tk.grad_f(d)),
            "complex step": lambda h=None: cs_grad(),
            "hand": lambda h=None: hand.region(d)[1],
            "FD central": lambda h: coordinate_fd(f, d, h, "central"),
            "FD forward": lambda h: coordinate_fd(f, d, h, "forward"),
        },
        "dxi_dot": {
            "AD": lambda h=None: _vec(tk.dxi_dot(t, eta, v)),
            "complex step": lambda h=None: cs_line(cs.region_error),
            "hand": lambda h=None: hand.derivatives(t, eta, v)["dxi_dot"],
            "FD central": lambda h: line_fd(dxi, state, h, "central"),
            "FD forward": lambda h: line_fd(dxi, state, h, "forward"),
        },
        "Yd": {
            "AD": lambda h=None: _mat(tk.regressor(eta, v, vr_in, ar_in)[0]),
            "complex step": lambda h=None: cs_yd(),
            "hand": lambda h=None: hand.regressor(eta, v, vr_in, ar_in),
            "FD central": lambda h: coordinate_fd(dyn, theta, h, "central"),
            "FD forward": lambda h: coordinate_fd(dyn, theta, h, "forward"),
        },
    }


def error_against(value: np.ndarray, reference: tuple[np.ndarray, np.ndarray]) -> tuple[float, float, float, str]:
    """(relative error, absolute error, reference norm, kind) in the 2/Frobenius norm.

    The error is formed against the double-double reference (hi, lo).  Where
    the reference is exactly zero (dXi' inside the region) the absolute error
    is reported as the error (kind ``abs``).
    """
    hi, lo = reference
    err = (np.asarray(value, dtype=float).reshape(hi.shape) - hi) - lo
    abs_err = float(np.linalg.norm(err))
    norm = float(np.linalg.norm(hi))
    if norm == 0.0:
        return abs_err, abs_err, norm, "abs"
    return abs_err / norm, abs_err, norm, "rel"


def evaluate_state(impl: Implementations, state: State) -> list[dict]:
    """Every method (and every FD step) on every quantity at one state: CSV rows."""
    rows = []
    evaluators = method_evaluators(impl, state)
    for q in QUANTITIES:
        for method, fn in evaluators[q].items():
            steps = STEPS if method.startswith("FD") else [CS_STEP if method == "complex step" else None]
            for h in steps:
                rel, abs_err, norm, kind = error_against(fn(h), state.reference[q])
                rows.append(dict(
                    config=state.config, state_class=state.cls, state_id=state.index, quantity=q,
                    method=method, step="" if h is None else f"{h:.3g}", rel_error=rel, abs_error=abs_err,
                    ref_norm=norm, error_kind=kind, t=state.t, f_max=state.f_max, f_near=state.f_near,
                    h_cross=state.h_cross, note=state.note,
                ))
    return rows


def value_agreement(impl: Implementations, state: State) -> dict[str, float]:
    """Relative error of the toolkit's double v_r, dXi, f against the reference at the state."""
    out = impl.toolkit.controller(t=state.t, eta=state.eta, v=state.v, theta_hat=impl.system.theta_true)
    return {k: error_against(_vec(out[k]), state.reference[k])[0] for k in ("vr", "dxi", "f")}


# =========================================================================== timing
def time_methods(impl: Implementations, state: State, repeats: int, mp_repeats: int) -> list[dict]:
    """Cost of one evaluation of each method, per quantity (median microseconds)."""
    rows = []
    evaluators = method_evaluators(impl, state)
    law = impl.mp
    for q in QUANTITIES:
        for method, fn in evaluators[q].items():
            h = 1e-4 if method.startswith("FD") else None
            rows.append(dict(config=impl.name, quantity=q, method=method,
                             us=median_us(lambda fn=fn, h=h: fn(h), repeats)))

    def mp_exact(q):
        with mp.workdps(ref.MP_DPS):
            if q in ("vr_dot", "dxi_dot"):
                law.derivatives(mp.mpf(state.t), state.eta, state.v)
            elif q == "grad_f":
                law.region(ref.MPMATH.array(state.d))
            else:
                law.regressor(state.eta, state.v, state.vr_in, state.ar_in)

    for q in QUANTITIES:
        rows.append(dict(config=impl.name, quantity=q, method="mpmath (exact formula)",
                         us=median_us(lambda q=q: mp_exact(q), mp_repeats)))
    with mp.workdps(ref.MP_DPS):
        t, eta, v = mp.mpf(state.t), ref.MPMATH.array(state.eta), ref.MPMATH.array(state.v)
        direction = law.J(eta) @ v
        for q, fun in (("vr_dot", law.reference_velocity), ("dxi_dot", law.region_error)):
            rows.append(dict(config=impl.name, quantity=q, method="mpmath.diff",
                             us=median_us(lambda fun=fun: ref.mp_line_derivative(fun, t, eta, direction),
                                           mp_repeats)))
    th = impl.system.theta_true
    rows.append(dict(config=impl.name, quantity="(all)", method="system.controller call", us=median_us(
        lambda: impl.toolkit.controller(state.t, state.eta, state.v, th), repeats)))
    rows.append(dict(config=impl.name, quantity="(all)", method="v_r only (FD's function)", us=median_us(
        lambda: impl.toolkit.vr(state.t, state.eta), repeats)))
    return rows


# =========================================================================== diagnostics
def tie_diagnostic(impl: Implementations) -> list[tuple[str, float, float, float]]:
    """v_r' exactly on the boundary (f_phi = 0 in double) of the cube, moving outward.

    Returns (method, error vs left limit, error vs right limit, error vs their mean)
    as relative errors.  The derivative does not exist there; AD returns
    CasADi's convention for d fmax(0, f)/df at f = 0.
    """
    law, tk = impl.mp, impl.toolkit
    eta_o = _vec(impl.toolkit.controller(0.0, np.zeros(6), np.zeros(6), impl.system.theta_true)[7])
    eta = eta_o + np.array([0.1, -0.1, 0.2, 0.05, 0.01, -0.02])
    v = np.array([0.2, -0.1, 0.05, 0.1, 0.03, -0.02])
    f = _vec(tk.controller(0.0, eta, v, impl.system.theta_true)[6])
    if np.min(np.abs(f)) != 0.0:
        return []
    state = State(impl.name, "tie", 0, 0.0, eta, v)
    state.eta_dot = impl.hand.J(eta) @ v
    limits = {}
    with mp.workdps(ref.MP_DPS):
        for side, sign in (("left", -1), ("right", 1)):
            e = ref.MPMATH.array(eta)
            e[3] += sign * mp.mpf("1e-40")  # phi just inside / just outside (exact mpmath state)
            limits[side] = law.derivatives(mp.mpf(0), e, state.v)["vr_dot"]
        mean = (limits["left"] + limits["right"]) / 2
    refs = {k: ref.to_double_double(x) for k, x in (("left", limits["left"]), ("right", limits["right"]),
                                                   ("mean", mean))}
    vr = lambda t_, e_: _vec(tk.vr(t_, e_))  # noqa: E731
    cs = impl.cs
    candidates = [
        ("AD", _vec(tk.vr_dot(0.0, eta, v))),
        ("complex step", np.imag(cs.reference_velocity(1j * CS_STEP, eta + 1j * CS_STEP * state.eta_dot)) / CS_STEP),
        ("hand (12)", impl.hand.derivatives(0.0, eta, v)["vr_dot"]),
        ("FD central h=1e-6", line_fd(vr, state, 1e-6, "central")),
        ("FD forward h=1e-6", line_fd(vr, state, 1e-6, "forward")),
    ]
    return [(name, *(error_against(x, refs[k])[0] for k in ("left", "right", "mean"))) for name, x in candidates]


def _fmax_tie_slope() -> float:
    """CasADi's d fmax(0, x)/dx at x = 0 (its convention at the kink)."""
    x = ca.SX.sym("x")
    return float(ca.Function("slope", [x], [ca.jacobian(ca.fmax(0, x), x)])(0.0))


