"""derivatives.py, setup: the configs, quantities and steps, the implementations compared (the toolkit's
CasADi functions, the NumPy hand formulas, the mpmath reference) and the states they are compared at."""

from __future__ import annotations

import math
import pathlib
from dataclasses import dataclass, field

import _reference as ref
import casadi as ca
import mpmath as mp
import numpy as np

import regiontrack as rt
from regiontrack.kinematics import jacobian

ROOT = pathlib.Path(__file__).resolve().parents[2]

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


