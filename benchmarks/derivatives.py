"""Accuracy and cost of the derivatives in the region tracking law.

The toolkit takes every derivative of Li, Hou & Cheah's law by CasADi AD:

- ``vr_dot``  v_r' of eq. (12): the derivative of v_r(t, eta) (eq. 11) along the
  flow, v_r' = (dv_r/deta) J(eta) v + dv_r/dt, i.e. d/dh v_r(t + h, eta + h J(eta) v)
  at h = 0 (v_r does not depend on v, so this line derivative is exact);
- ``grad_f``  df_i/d dEtaS, the gradient of every region function (rows);
- ``dxi_dot`` dXi' along the same line (dXi = sum_i kp_i max(0, f_i) grad f_i
  is only C^0 across the region boundary, so dXi' and v_r' jump there);
- ``Yd``      the regressor, the Jacobian in theta of M v_r' + C v_r + D v_r + g.

Each is compared with a 50-digit mpmath reference (``benchmarks/_reference.py``;
the exact formula (12) evaluated at mp.dps = 50 and cross-checked against
mpmath.diff), together with central and forward finite differences of the
toolkit's own functions over a step sweep, complex-step differentiation of a
NumPy complex re-implementation, and the paper's formula (12) coded by hand in
NumPy.  States are drawn inside the region, outside it, and within 1e-6 of its
boundary, on both paper configs.

Measure -> data -> report: the measurement writes ``derivatives.csv`` (every
error) and ``derivatives.json`` (settings, machine, timings, checks, boundary
and tie diagnostics); the report ``derivatives.md`` (template
``benchmarks/templates/derivatives.md.j2``) and ``derivatives_step_sweep.png``
are rendered from those two files only, so ``--report-only`` re-renders them
without measuring.  All in ``benchmarks/results/``; with ``--quick`` the same
as ``derivatives_quick.*``.  Timing, machine info, tables and the data files
come from the shared ``benchmarks/_harness.py``.

Run from the repository root::

    .venv/bin/python benchmarks/derivatives.py                 # full (about 50 s idle)
    .venv/bin/python benchmarks/derivatives.py --quick         # a few states, < 1 min
    .venv/bin/python benchmarks/derivatives.py --report-only   # re-render from the saved data
"""

from __future__ import annotations

import argparse
import math
import pathlib
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import mpmath as mp
import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

import _reference as ref  # noqa: E402  (benchmarks/_reference.py)
from _harness import (  # noqa: E402
    add_report_only,
    machine_info,
    markdown_table,
    median_us,
    read_csv,
    read_json,
    render,
    write_csv,
    write_json,
)
from _harness import sci as fmt  # noqa: E402

import regiontrack as rt  # noqa: E402
from regiontrack.kinematics import jacobian  # noqa: E402

CONFIGS = ("configs/paper_cube.yaml", "configs/paper_pipe.yaml")
QUANTITIES = ("vr_dot", "grad_f", "dxi_dot", "Yd")
LABELS = {
    "vr_dot": "v_r' (eq. 12)",
    "grad_f": "df/d dEtaS",
    "dxi_dot": "dXi'",
    "Yd": "Yd",
}
CLASSES = ("inside", "outside", "boundary")
HAND_LABEL = {
    "vr_dot": "formula (12) term by term",
    "grad_f": "analytic 2 (d - c) / a^2",
    "dxi_dot": "formula (12)'s dXi' term",
    "Yd": "odin.md 4.2 column list",
}
#: Finite-difference steps: 1e-1 .. 1e-10 in half decades.
STEPS = 10.0 ** -np.arange(1.0, 10.01, 0.5)
TABLE_STEPS = (1e-2, 1e-4, 1e-6)
CS_STEP = 1e-20
#: Plot floor for errors that are exactly zero.
FLOOR = 1e-18


# =========================================================================== setup
@dataclass
class Toolkit:
    """The toolkit's CasADi functions that are differentiated or evaluated.

    Attributes
    ----------
    vr, dxi : casadi.Function
        (t, eta) -> v_r, dXi (eqs. 11, 10): what FD differentiates.
    vr_dot, dxi_dot : casadi.Function
        (t, eta, v) -> AD derivatives along the flow (``law.reference_acceleration``
        and the same construction applied to dXi).
    f, grad_f : casadi.Function
        dEtaS -> f_i and its AD Jacobian (as in ``controller.py``).
    regressor : casadi.Function
        ``system.regressor``: (eta, v, vr, vr_dot) -> (Yd, y0).
    dynamics_in_theta : casadi.Function
        (theta, eta, v, vr, vr_dot) -> M vr_dot + C(v) vr + D(v) vr + g(eta).
    controller : casadi.Function
        ``system.controller``.
    """

    vr: ca.Function
    dxi: ca.Function
    vr_dot: ca.Function
    dxi_dot: ca.Function
    f: ca.Function
    grad_f: ca.Function
    regressor: ca.Function
    dynamics_in_theta: ca.Function
    controller: ca.Function


def toolkit_functions(system) -> Toolkit:
    """Slim CasADi Functions of the toolkit's expressions (no re-derivation by hand)."""
    law = system.law
    t, eta, v = law.t, law.eta, law.v
    eta_dot = jacobian(eta) @ v
    dxi_dot = ca.jacobian(law.region_error, eta) @ eta_dot + ca.jacobian(law.region_error, t)
    d = ca.SX.sym("dEtaS", 6)
    f_of_d = ca.vertcat(*[fi for region in system.regions for fi in region.functions(d)])
    vr_s, ar_s = ca.SX.sym("vr", 6), ca.SX.sym("vr_dot", 6)
    theta = system.split.theta
    dynamics = system.model.inverse_dynamics(system.split.full, eta, v, vr_s, ar_s)
    return Toolkit(
        vr=ca.Function("vr", [t, eta], [law.reference_velocity]),
        dxi=ca.Function("dxi", [t, eta], [law.region_error]),
        vr_dot=ca.Function("vr_dot", [t, eta, v], [law.reference_acceleration]),
        dxi_dot=ca.Function("dxi_dot", [t, eta, v], [dxi_dot]),
        f=ca.Function("f", [d], [f_of_d]),
        grad_f=ca.Function("grad_f", [d], [ca.jacobian(f_of_d, d)]),
        regressor=system.regressor,
        dynamics_in_theta=ca.Function("dynamics_in_theta", [theta, eta, v, vr_s, ar_s], [dynamics]),
        controller=system.controller,
    )


def _vec(x) -> np.ndarray:
    return np.asarray(x.full() if hasattr(x, "full") else x, dtype=float).ravel()


def _mat(x) -> np.ndarray:
    return np.asarray(x.full(), dtype=float)


@dataclass
class Implementations:
    """Everything the benchmark evaluates for one config."""

    name: str
    system: object
    toolkit: Toolkit
    hand: ref.RegionTrackingLaw       # float64, hand-written time law: formula (12) by hand
    cs: ref.RegionTrackingLaw         # complex128 re-implementation
    mp: ref.RegionTrackingLaw         # mpmath reference
    time_law: ref.ConfigTimeLaw
    hand_time_law_name: str


def implementations(config_path: str) -> Implementations:
    """Build the toolkit system and the three re-implementations of one config."""
    system = rt.build(str(ROOT / config_path))
    if list(system.split.names) != ref.ODIN_ADAPTED:
        raise NotImplementedError(f"the odin.md 4.2 regressor needs theta = {ref.ODIN_ADAPTED}")
    functions = ref.region_functions(system.regions)
    time_law = ref.ConfigTimeLaw(system.config.reference)
    name = system.config.name
    hand_time = ref.PAPER_TIME_LAWS.get(name)
    hand_time_name = f"hand-written ({name})"
    if hand_time is None:  # not a paper config: fall back to the parsed expressions
        hand_time, hand_time_name = time_law, "parsed config (no hand-written law)"
    params = system.model.parameters
    alpha = system.gains.alpha
    return Implementations(
        name=name, system=system, toolkit=toolkit_functions(system),
        hand=ref.RegionTrackingLaw(functions, alpha, hand_time, ref.FLOAT, params),
        cs=ref.RegionTrackingLaw(functions, alpha, time_law, ref.COMPLEX, params),
        mp=ref.RegionTrackingLaw(functions, alpha, time_law, ref.MPMATH, params),
        time_law=time_law, hand_time_law_name=hand_time_name,
    )


# =========================================================================== states
@dataclass
class State:
    """One evaluation point (t, eta, v) and its reference values."""

    config: str
    cls: str
    index: int
    t: float
    eta: np.ndarray
    v: np.ndarray
    note: str = ""
    eta_dot: np.ndarray = field(default=None)
    d: np.ndarray = field(default=None)
    reference: dict = field(default_factory=dict)     # quantity -> (hi, lo) float arrays
    ref_mp: dict = field(default_factory=dict)        # quantity -> mpmath object arrays
    f_max: float = math.nan                           # max_i f_i (> 0: outside)
    f_near: float = math.nan                          # the f_i closest to 0
    h_cross: float = math.nan                         # |f_i / f_i'| of that f_i: FD steps beyond cross the boundary
    value_floor: dict = field(default_factory=dict)   # 1-ulp input sensitivity of v_r, dXi, f
    vr_in: np.ndarray = field(default=None)           # v_r, v_r' (reference, rounded) as Yd inputs
    ar_in: np.ndarray = field(default=None)


def _ray_to_boundary(law: ref.RegionTrackingLaw, d0, u):
    """Exact lambda > 0 at which d0 + lambda u first leaves {f_i <= 0} (mpmath).

    f_i(d0 + lambda u) = a lambda^2 + b lambda + c with f_i(d0) = c < 0.
    """
    mask, center, scale, linear = (law._data(k) for k in ("mask", "center", "scale", "linear"))
    f0, _, _ = law.region(d0)
    best = mp.inf
    for i in range(len(f0)):
        r, s = (d0 - center[i]) / scale[i], u / scale[i]
        a = mp.fsum(mask[i] * s * s)
        b = 2 * mp.fsum(mask[i] * r * s) + mp.fsum(linear[i] * u)
        c = f0[i]
        if a > 0:
            disc = mp.sqrt(b * b - 4 * a * c)
            lam = (2 * c) / (-b - disc) if b >= 0 else (-b + disc) / (2 * a)
        else:
            lam = -c / b if b > 0 else mp.inf
        best = min(best, lam)
    return best


def make_states(impl: Implementations, n_per_class: int, rng: np.random.Generator) -> list[State]:
    """States inside, outside and within 1e-6 of the boundary of the region.

    Along a random ray from the region's centre (scaled per coordinate by the
    region's extent) the exact boundary crossing lambda_b is found; states are
    placed at 0.1-0.8 lambda_b (inside), 1.2-3 lambda_b (outside; the config's
    initial state is the first outside state) and lambda_b + delta with
    |delta| log-uniform in [1e-9, 1e-6], alternately outside and inside
    ("boundary", a distance |delta| in dEtaS).  Times are uniform in [0, 60] s,
    body velocities normal (0.5 m/s, 0.2 rad/s).
    """
    law = impl.mp
    states: list[State] = []
    with mp.workdps(ref.MP_DPS):
        d0 = ref.MPMATH.zeros(6)
        if not all(fi < 0 for fi in law.region(d0)[0]):
            raise ValueError(f"{impl.name}: dEtaS = 0 is not inside the region")
        extent = []
        for j in range(6):
            e = ref.MPMATH.zeros(6)
            e[j] = mp.mpf(1)
            lam = min(_ray_to_boundary(law, d0, e), _ray_to_boundary(law, d0, -e))
            extent.append(float(min(lam, 10)))
        extent = np.array(extent)
        x0 = impl.system.x0
        for cls in CLASSES:
            for k in range(n_per_class):
                if cls == "outside" and k == 0:
                    states.append(State(impl.name, cls, k, 0.0, x0[:6].copy(), x0[6:12].copy(),
                                        "config initial state"))
                    continue
                t = float(rng.uniform(0, 60))
                u = rng.normal(size=6) * extent
                u = ref.MPMATH.array(u / np.linalg.norm(u))
                lam_b = _ray_to_boundary(law, d0, u)
                if cls == "inside":
                    lam, note = lam_b * mp.mpf(rng.uniform(0.1, 0.8)), ""
                elif cls == "outside":
                    lam, note = lam_b * mp.mpf(rng.uniform(1.2, 3.0)), ""
                else:
                    delta = (1 if k % 2 == 0 else -1) * 10 ** rng.uniform(-9, -6)
                    lam, note = lam_b + mp.mpf(delta), f"delta = {delta:+.1e}"
                tv = law.time_law(mp.mpf(t), ref.MPMATH)
                eta = tv.eta_o + ref.MPMATH.inv(tv.S) @ (d0 + lam * u)
                v = np.r_[rng.normal(0, 0.5, 3), rng.normal(0, 0.2, 3)]
                states.append(State(impl.name, cls, k, t, np.array([float(x) for x in eta]), v, note))
    return states


def compute_reference(impl: Implementations, state: State) -> None:
    """Fill ``state`` with the 50-digit reference values and the derived inputs."""
    law = impl.mp
    state.eta_dot = impl.hand.J(state.eta) @ state.v
    state.d = impl.hand.scaled_error(state.t, state.eta)   # the float dEtaS where grad_f is tested
    with mp.workdps(ref.MP_DPS):
        t = mp.mpf(state.t)
        out = law.derivatives(t, state.eta, state.v)
        _, grad, _ = law.region(ref.MPMATH.array(state.d))
        vr_in = np.array([float(x) for x in out["vr"]])
        ar_in = np.array([float(x) for x in out["vr_dot"]])
        yd = law.regressor(state.eta, state.v, vr_in, ar_in)
        state.ref_mp = {"vr_dot": out["vr_dot"], "dxi_dot": out["dxi_dot"], "grad_f": grad, "Yd": yd,
                        "vr": out["vr"], "dxi": out["dxi"], "f": out["f"], "f_dot": out["f_dot"]}
        f, f_dot = out["f"], out["f_dot"]
        near = int(np.argmin([abs(x) for x in f]))
        state.f_max = float(max(f))
        state.f_near = float(f[near])
        state.h_cross = float(abs(f[near] / f_dot[near])) if f_dot[near] != 0 else math.inf
    state.vr_in, state.ar_in = vr_in, ar_in
    state.reference = {k: ref.to_double_double(v) for k, v in state.ref_mp.items()}


def reference_crosscheck(impl: Implementations, state: State) -> dict[str, float]:
    """Relative gap between the exact mpmath formulas and mpmath.diff of the plain functions."""
    law = impl.mp
    gaps = {}
    with mp.workdps(ref.MP_DPS):
        t = mp.mpf(state.t)
        eta, v = ref.MPMATH.array(state.eta), ref.MPMATH.array(state.v)
        direction = law.J(eta) @ v
        for q, fun in (("vr_dot", law.reference_velocity), ("dxi_dot", law.region_error)):
            diff = ref.mp_line_derivative(fun, t, eta, direction)
            gaps[q] = _mp_rel(diff, state.ref_mp[q])
        d = ref.MPMATH.array(state.d)
        cols = []
        for j in range(6):
            def fj(x, j=j):
                dd = d.copy()
                dd[j] = x
                return law.region(dd)[0]
            cols.append([mp.diff(lambda x, i=i: fj(x)[i], d[j]) for i in range(len(state.ref_mp["f"]))])
        gaps["grad_f"] = _mp_rel(ref.MPMATH.array(cols).T, state.ref_mp["grad_f"])
        names = impl.system.split.names
        theta0 = {n: mp.mpf(x) for n, x in zip(names, impl.system.theta_true)}
        cols = []
        for n in names:
            def g(x, n=n):
                return law.inverse_dynamics({**theta0, n: x}, state.eta, state.v, state.vr_in, state.ar_in)
            cols.append([mp.diff(lambda x, i=i: g(x)[i], theta0[n]) for i in range(6)])
        gaps["Yd"] = _mp_rel(ref.MPMATH.array(cols).T, state.ref_mp["Yd"])
    return gaps


def input_sensitivity(impl: Implementations, state: State, rng: np.random.Generator, draws: int = 2) -> list[dict]:
    """Conditioning floor: relative change of the exact quantity under 1-ulp changes of its double inputs.

    Every double input (t, eta, v for v_r' and dXi'; dEtaS for df/d dEtaS;
    eta, v, v_r, v_r' for Yd) is multiplied by (1 +- 2^-53) with random signs
    and the exact (mpmath) value recomputed; the worst relative change over
    ``draws`` draws is an accuracy floor that no double-precision method can be
    expected to beat.  Reported as the pseudo-method ``1-ulp input sensitivity``.
    """
    law = impl.mp
    u = 2.0 ** -53

    def jiggle(x):
        x = np.atleast_1d(np.asarray(x, dtype=float))
        return ref.MPMATH.array(x) * (1 + ref.MPMATH.array(rng.choice([-u, u], x.shape)))

    worst = dict.fromkeys(QUANTITIES, 0.0)
    with mp.workdps(ref.MP_DPS):
        for _ in range(draws):
            t = jiggle(state.t)[0]
            out = law.derivatives(t, jiggle(state.eta), jiggle(state.v))
            for k in ("vr", "dxi", "f"):
                state.value_floor[k] = max(state.value_floor.get(k, 0.0), _mp_rel(out[k], state.ref_mp[k]))
            new = {"vr_dot": out["vr_dot"], "dxi_dot": out["dxi_dot"],
                   "grad_f": law.region(jiggle(state.d))[1],
                   "Yd": law.regressor(jiggle(state.eta), jiggle(state.v), jiggle(state.vr_in), jiggle(state.ar_in))}
            for q in QUANTITIES:
                worst[q] = max(worst[q], _mp_rel(new[q], state.ref_mp[q]))
    return [dict(config=state.config, state_class=state.cls, state_id=state.index, quantity=q,
                 method="1-ulp input sensitivity", step="", rel_error=worst[q], abs_error=math.nan,
                 ref_norm=math.nan, error_kind="rel" if q != "dxi_dot" or state.cls != "inside" else "abs",
                 t=state.t, f_max=state.f_max, f_near=state.f_near, h_cross=state.h_cross, note=state.note)
            for q in QUANTITIES]


def _mp_rel(a, b) -> float:
    num = mp.sqrt(mp.fsum(x * x for x in (np.asarray(a, dtype=object) - np.asarray(b, dtype=object)).ravel()))
    den = mp.sqrt(mp.fsum(x * x for x in np.asarray(b, dtype=object).ravel()))
    return float(num / den) if den != 0 else float(num)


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


# =========================================================================== summaries
def aggregate(rows: list[dict]) -> dict:
    """(config, quantity, class, method, step) -> (max error over states, kind)."""
    out: dict = {}
    for r in rows:
        key = (r["config"], r["quantity"], r["state_class"], r["method"], r["step"])
        err, kind = out.get(key, (0.0, "abs"))
        out[key] = (max(err, r["rel_error"]), "rel" if r["error_kind"] == "rel" or kind == "rel" else "abs")
    return out


def aggregate_median(rows: list[dict]) -> dict:
    """(config, quantity, class, method, step) -> (median error over states,)."""
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["config"], r["quantity"], r["state_class"], r["method"], r["step"]), []).append(
            r["rel_error"])
    return {k: (float(np.median(v)),) for k, v in groups.items()}


def _best_step(agg, config, q, cls, method) -> tuple[float, str]:
    candidates = [(agg[(config, q, cls, method, f"{h:.3g}")][0], -h) for h in STEPS
                  if (config, q, cls, method, f"{h:.3g}") in agg]
    if not candidates:
        return math.nan, ""
    err, neg_h = min(candidates)  # ties go to the largest step
    return err, f"{-neg_h:.0e}"


def headline_table(agg, configs: list[str], counts: dict) -> str:
    """Per config x quantity x state class: worst relative error of each method."""
    header = ["config", "quantity", "states", "n", "floor", "AD", "complex step", "hand"] + \
             [f"FD-c h={h:.0e}" for h in TABLE_STEPS] + ["FD-c best (h)", "FD-f best (h)"]
    body = []
    for c in configs:
        for q in QUANTITIES:
            for cls in CLASSES:
                key = lambda m, s="", c=c, q=q, cls=cls: agg.get((c, q, cls, m, s), (math.nan, "rel"))  # noqa: E731
                mark = " †" if key("AD")[1] == "abs" else ""
                best_c, h_c = _best_step(agg, c, q, cls, "FD central")
                best_f, h_f = _best_step(agg, c, q, cls, "FD forward")
                body.append([c, LABELS[q], cls + mark, str(counts[(c, cls)]),
                             fmt(key("1-ulp input sensitivity")[0]), fmt(key("AD")[0]),
                             fmt(key("complex step", f"{CS_STEP:.3g}")[0]), fmt(key("hand")[0])] +
                            [fmt(key("FD central", f"{h:.3g}")[0]) for h in TABLE_STEPS] +
                            [f"{fmt(best_c)} ({h_c})", f"{fmt(best_f)} ({h_f})"])
    return markdown_table(header, body)


def sweep_table(agg, configs: list[str], q: str, method: str) -> str:
    header = ["h"] + [f"{c.replace('paper_', '')} {cls}" for c in configs for cls in CLASSES]
    body = []
    for h in STEPS:
        body.append([f"{h:.0e}"] + [fmt(agg.get((c, q, cls, method, f"{h:.3g}"), (math.nan,))[0])
                                    for c in configs for cls in CLASSES])
    return markdown_table(header, body)


def cost_table(timings: list[dict]) -> str:
    methods = ["AD", "complex step", "hand", "FD central", "FD forward", "mpmath (exact formula)", "mpmath.diff"]
    configs = sorted({r["config"] for r in timings})
    header = ["config", "quantity"] + methods
    body = []
    lookup = {(r["config"], r["quantity"], r["method"]): r["us"] for r in timings}
    for c in configs:
        for q in QUANTITIES:
            body.append([c, LABELS[q]] + [_fmt_us(lookup.get((c, q, m))) for m in methods])
    extra = [f"- {r['config']}: {r['method']}: {_fmt_us(r['us'])} µs" for r in timings if r["quantity"] == "(all)"]
    return markdown_table(header, body) + "\n\n" + "\n".join(extra)


def _fmt_us(x) -> str:
    if x is None:
        return "-"
    return f"{x:.1f}" if x < 1000 else f"{x:,.0f}"


# =========================================================================== figure
def plot_sweep(agg, configs: list[str], path: pathlib.Path) -> None:
    """Error vs step size (log-log): rows = configs, columns = quantities."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = {"inside": "tab:blue", "outside": "tab:orange", "boundary": "tab:red"}
    fig, axes = plt.subplots(len(configs), len(QUANTITIES), figsize=(4.2 * len(QUANTITIES), 3.6 * len(configs)),
                             squeeze=False, sharex=True)
    for r, c in enumerate(configs):
        for k, q in enumerate(QUANTITIES):
            ax = axes[r][k]
            for cls in CLASSES:
                col = colors[cls]
                for method, style, marker in (("FD central", "-", "o"), ("FD forward", "--", "^")):
                    y = [max(agg.get((c, q, cls, method, f"{h:.3g}"), (math.nan,))[0], FLOOR) for h in STEPS]
                    ax.loglog(STEPS, y, style, color=col, marker=marker, ms=3, lw=1.2,
                              label=f"{cls}: {method}")
                for method, style, step, lw in (("complex step", "-.", f"{CS_STEP:.3g}", 1.2), ("AD", ":", "", 2.4)):
                    y = agg.get((c, q, cls, method, step), (math.nan,))[0]
                    ax.axhline(max(y, FLOOR), color=col, ls=style, lw=lw, label=f"{cls}: {method}")
            kind = "abs. error inside" if q == "dxi_dot" else ""
            ax.set_title(f"{c}: {LABELS[q]}" + (f"\n(ref = 0 inside: {kind})" if kind else ""), fontsize=9)
            ax.set_ylim(FLOOR / 3, 1e6)
            ax.grid(True, which="major", alpha=0.3)
            if r == len(configs) - 1:
                ax.set_xlabel("step h")
            if k == 0:
                ax.set_ylabel("max rel. error over states")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=6, fontsize=8, frameon=False)
    fig.suptitle("Derivative error vs finite-difference step (AD dotted, complex step dash-dot; "
                 f"exact zeros drawn at {FLOOR:g})", fontsize=10)
    fig.tight_layout(rect=(0, 0.08, 1, 0.97))
    fig.savefig(path, dpi=130)
    plt.close(fig)


# =========================================================================== main
def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="2 states per class, few timing repeats (< 1 min)")
    p.add_argument("--states", type=int, default=None, help="states per class and config (default 20; quick 2)")
    p.add_argument("--repeats", type=int, default=None, help="timing repeats (default 2000; quick 100)")
    p.add_argument("--seed", type=int, default=2010)
    p.add_argument("--out", type=pathlib.Path, default=HERE / "results", help="output directory")
    p.add_argument("--configs", nargs="+", default=list(CONFIGS))
    add_report_only(p)
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    stem = "derivatives_quick" if args.quick else "derivatives"   # --quick never overwrites the full results
    args.out.mkdir(parents=True, exist_ok=True)
    if not args.report_only:
        rows, data = measure(args)
        write_csv(rows, args.out / f"{stem}.csv")
        write_json(data, args.out / f"{stem}.json")
    report = write_report(args.out, stem)
    print(report)
    print(f"\nwrote {args.out / (stem + '.md')}, {stem}.csv, {stem}.json, {stem}_step_sweep.png")
    return 0


def _time_law_checks(impl: Implementations) -> tuple[float, float]:
    """The hand-written time law against the parsed config, and CasADi's d/dt, d2/dt2 against mpmath."""
    hand_vs_config = 0.0
    for tt in (0.0, 13.7, 42.0):
        a, b = impl.hand.time_law(tt), impl.time_law(tt, ref.FLOAT)
        for x, y in zip((a.eta_o, a.eta_o_dot, a.eta_o_ddot, a.S, a.S_dot, a.S_ddot),
                        (b.eta_o, b.eta_o_dot, b.eta_o_ddot, b.S, b.S_dot, b.S_ddot)):
            hand_vs_config = max(hand_vs_config, float(np.max(np.abs(x - y))))
    return hand_vs_config, max(impl.time_law.float_derivative_error(tt) for tt in (0.0, 13.7, 42.0))


def measure(args) -> tuple[list[dict], dict]:
    """Every error (CSV rows) and everything else the report states (JSON data)."""
    n_states = args.states or (2 if args.quick else 20)
    repeats = args.repeats or (100 if args.quick else 2000)
    mp_repeats = 3 if args.quick else 15
    start = time.perf_counter()
    rows: list[dict] = []
    data: dict = {"settings": {"quick": args.quick, "states_per_class": n_states, "seed": args.seed,
                               "repeats": repeats, "mp_repeats": mp_repeats},
                  "machine": machine_info(("casadi", "numpy", "mpmath")), "configs": [], "counts": [],
                  "timings": [], "gaps": [], "values": [], "checks": [], "crossing": [], "tie": [],
                  "constants": {"mp_dps": ref.MP_DPS, "cs_step": CS_STEP, "fmax_tie_slope": _fmax_tie_slope()}}
    for k, path in enumerate(args.configs):
        impl = implementations(path)
        data["configs"].append(impl.name)
        states = make_states(impl, n_states, np.random.default_rng([args.seed, k]))
        jiggle_rng = np.random.default_rng([args.seed, k, 1])
        counts: dict[str, int] = {}
        for st in states:
            compute_reference(impl, st)
            rows += evaluate_state(impl, st)
            rows += input_sensitivity(impl, st, jiggle_rng)
            data["gaps"].append([impl.name, st.cls, reference_crosscheck(impl, st)])
            data["values"].append([impl.name, st.cls, {**value_agreement(impl, st),
                                                       **{q + " floor": x for q, x in st.value_floor.items()}}])
            counts[st.cls] = counts.get(st.cls, 0) + 1
            if st.cls == "boundary":
                data["crossing"].append([impl.name, st.f_near, st.h_cross, st.note])
        data["counts"] += [[impl.name, cls, n] for cls, n in counts.items()]
        # checks of the inputs shared by the methods
        ad = np.array([_vec(impl.toolkit.vr_dot(s.t, s.eta, s.v)) for s in states])
        ctrl = np.array([_vec(impl.toolkit.controller(s.t, s.eta, s.v, impl.system.theta_true)[4]) for s in states])
        data["checks"].append([impl.name, float(np.max(np.abs(ad - ctrl))), *_time_law_checks(impl),
                               impl.hand_time_law_name])
        rep = next(s for s in states if s.cls == "outside" and s.note == "") if n_states > 1 else states[0]
        data["timings"] += time_methods(impl, rep, repeats, mp_repeats)
        if impl.name == "paper_cube":
            data["tie"] = [list(row) for row in tie_diagnostic(impl)]
    data["machine"]["load_average_at_end"] = machine_info(())["load_average"]
    data["seconds"] = time.perf_counter() - start
    return rows, data


def _worst(entries, cls=None) -> dict:
    out: dict = {}
    for c, k, d in entries:
        if cls is None or k == cls:
            for q, x in d.items():
                out[(c, q)] = max(out.get((c, q), 0.0), x if x is not None else math.nan)
    return out


def report_tables(rows: list[dict], data: dict) -> dict[str, str]:
    """The report's tables (Markdown) from the CSV rows and the JSON data."""
    configs = data["configs"]
    agg, median = aggregate(rows), aggregate_median(rows)
    counts = {(c, cls): n for c, cls, n in data["counts"]}
    gap = _worst(data["gaps"])
    values = data["values"]
    val_rows = []
    for c in configs:
        for cls in CLASSES:
            w = _worst([e for e in values if e[0] == c], cls)
            val_rows.append([c, cls] + [fmt(w.get((c, k))) for k in ("vr", "vr floor", "dxi", "dxi floor", "f",
                                                                      "f floor")])
    tie_rows = [[name, fmt(a), fmt(b), fmt(m)] for name, a, b, m in data["tie"]]
    return {
        "headline": headline_table(agg, configs, counts),
        "vr_central": sweep_table(agg, configs, "vr_dot", "FD central"),
        "vr_central_median": sweep_table(median, configs, "vr_dot", "FD central"),
        "vr_forward": sweep_table(agg, configs, "vr_dot", "FD forward"),
        "dxi_central": sweep_table(agg, configs, "dxi_dot", "FD central"),
        "crossing": markdown_table(["config", "delta (dEtaS distance, + = outside)", "nearest f_i",
                                    "crossing step h (s)"],
                                   [[c, note.replace("delta = ", ""), f"{f:+.1e}", f"{h:.1e}"]
                                    for c, f, h, note in data["crossing"]]),
        "tie": markdown_table(["method", "vs left limit", "vs right limit", "vs mean"], tie_rows) if tie_rows else "",
        "cost": cost_table(data["timings"]),
        "gaps": markdown_table(["config", "quantity", "max gap"],
                               [[c, LABELS[q], fmt(gap[(c, q)])] for c in configs for q in QUANTITIES]),
        "value_agreement": markdown_table(["config", "class", "v_r", "v_r floor", "dXi", "dXi floor", "f", "f floor"],
                                 val_rows),
        "checks": markdown_table(["config", "max |controller vr_dot - AD function|", "hand time law vs parsed config",
                                  "CasADi d/dt, d2/dt2 of eta_o, S vs mpmath (rel)", "hand formula's time law"],
                                 [[c, fmt(a), fmt(b), fmt(d), n] for c, a, b, d, n in data["checks"]]),
    }


def load_data(out: pathlib.Path, stem: str) -> tuple[list[dict], dict]:
    """The rows of ``<stem>.csv`` and the content of ``<stem>.json``."""
    numeric = ("rel_error", "abs_error", "ref_norm", "t", "f_max", "f_near", "h_cross")
    return read_csv(out / f"{stem}.csv", numeric), read_json(out / f"{stem}.json")


def render_report(rows: list[dict], data: dict, stem: str) -> str:
    """The Markdown report from the saved data (nothing else)."""
    return render("derivatives.md.j2", {
        "d": data, "stem": stem, "tables": report_tables(rows, data),
        "hand_labels": "; ".join(f"{LABELS[q]}: {HAND_LABEL[q]}" for q in QUANTITIES)})


def write_report(out: pathlib.Path, stem: str) -> str:
    """``<stem>.md`` and ``<stem>_step_sweep.png`` from ``<stem>.csv`` and ``<stem>.json``."""
    rows, data = load_data(out, stem)
    plot_sweep(aggregate(rows), data["configs"], out / f"{stem}_step_sweep.png")
    report = render_report(rows, data, stem)
    (out / f"{stem}.md").write_text(report)
    return report


if __name__ == "__main__":
    raise SystemExit(main())
