"""Assemble the symbolic closed loop from a config: ``rt.build(cfg)``.

Data flows one way: config -> model, regions, reference -> control law
expressions -> named ``casadi.Function`` objects, built once and called (or
compiled, see :mod:`regiontrack.compiled`) many times.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from . import regions as rg
from .baselines import pd_gravity_law, point_regions
from .config import Config, ConfigError, load_config
from .controller import ControlLaw, Gains, build_control_law
from .damping import DampingSchedule
from .environment import CurrentModel
from .expressions import parse_expression
from .kinematics import pitch_singularity_margin
from .lyapunov import lyapunov_function
from .model import VehicleModel
from .parameters import NonlinearParametrizationError, ParameterSplit, split_parameters
from .parameters import regressor as make_regressor
from .parametric import ParameterLayout, column, is_symbolic, symbolize
from .plant import build_plant
from .reference import reference_expressions
from .sliding_mode import sliding_mode_law
from .state import StateLayout
from .thrusters import ThrusterModel

__all__ = ["System", "build"]

@dataclass
class System:
    """The built closed loop: named CasADi Functions plus the data a runner needs.

    Functions (named inputs -> named outputs):
    - ``dynamics``: eta, v, tau, theta -> eta_dot, v_dot (eqs. 1-2, theta = adapted parameters)
    - ``regressor``: eta, v, vr, vr_dot -> Yd, y0 (eq. 16)
    - ``controller``: t, eta, v, theta_hat -> tau, theta_hat_dot, s, vr, vr_dot, dxi, f, eta_o, P
    - ``closed_loop``: t, x -> x_dot with x = [eta; v; theta_hat] and the true plant
    - ``lyapunov``: t, x -> V, V_dot_bound (eqs. 20, 22)
    - ``lyapunov_terms``: t, x -> V_kinetic = s'Ms/2, V_potential = P, V_parameter = dTheta'Ld^-1 dTheta/2
    - ``monitor``: t, x -> pitch_margin, grad_f (diagnostics of the Euler form and regions)
    - ``task_region``: t, eta -> f, grad_norm = |df/d eta|: the config's own regions (for ``controller.type:
      point`` the controller's ``f`` is the shrunk region's; this one measures the task)
    - ``plant_outputs`` (only with ``plant.current`` or ``plant.thrusters``): t, x -> tau_applied,
      thrust, thrust_demand, current (the force the plant receives, the thrusts, the unsaturated
      allocation B_t^+ tau and the earth-frame current at the vehicle)

    With a thruster lag the state is x = [eta; v; theta_hat; thrust] (``n_extra`` = 8 extra states).

    Runtime parameters (config ``parameters:``): every Function above then takes a last input
    ``p`` (``parameter_layout`` says which slice holds which key path, with its default);
    ``parameter_vector({key_path: value})`` makes a p, ``initial_state(p=...)`` gives x(0) for
    it (x0 can depend on p), and ``x0``/``theta_hat0`` are those of the defaults.
    With no parameters the Functions and their generated C are exactly as without the key.
    """

    config: Config
    model: VehicleModel
    regions: list[rg.Region]
    split: ParameterSplit
    law: ControlLaw
    gains: Gains
    dynamics: ca.Function
    regressor: ca.Function
    controller: ca.Function
    closed_loop: ca.Function
    lyapunov: ca.Function
    monitor: ca.Function
    x0: np.ndarray
    theta_hat0: np.ndarray
    build_seconds: float = 0.0
    region_gains: np.ndarray = field(default_factory=lambda: np.zeros(0))
    task_region: ca.Function | None = None
    lyapunov_terms: ca.Function | None = None
    plant_outputs: ca.Function | None = None
    thrusters: ThrusterModel | None = None
    current: CurrentModel | None = None
    n_extra: int = 0
    extra_state_names: list[str] = field(default_factory=list)
    #: internal controller states (the last entries of x, included in n_extra; the controller
    #: Function's extra input ``controller_state``), e.g. the super-twisting integral
    n_controller_states: int = 0
    parameter_layout: ParameterLayout = field(default_factory=lambda: ParameterLayout([]))
    p: ca.SX = field(default_factory=lambda: ca.SX(0, 1))
    initial_state: ca.Function | None = None

    @property
    def n_p(self) -> int:
        """Number of runtime parameters (entries of p); 0 when the config marks none."""
        return self.parameter_layout.size

    @property
    def is_parametric(self) -> bool:
        return self.n_p > 0

    def parameter_vector(self, overrides=None, validate: bool = True) -> np.ndarray:
        """p with ``overrides`` ({key path: value}) over the config's values; see
        :meth:`regiontrack.parametric.ParameterLayout.vector`."""
        return self.parameter_layout.vector(overrides, validate)

    def bind(self, p=None) -> System:
        """This system at fixed runtime parameters ``p`` (default: the config's): its Functions
        no longer take p (they call the parametric ones with p as a constant, so the
        expressions stay those of the symbolic build), and config, regions, x0, theta_hat0 and
        theta_true are those of p.  For code that knows nothing of p (plots, metrics, export)."""
        if not self.is_parametric:
            return self
        layout = self.parameter_layout
        p = layout.defaults() if p is None else np.asarray(p, dtype=float).ravel()
        cfg = layout.config_for(p)
        numeric = build_numeric_parts(cfg, self.model, self.split)
        x0 = self.x0_for(p)
        bound: dict[str, Any] = {name: _fix_last_input(getattr(self, name), p)
                 for name in _FUNCTION_FIELDS if getattr(self, name) is not None}
        fixed = ca.DM(p)
        law = dataclasses.replace(self.law, **{
            f.name: ca.substitute(getattr(self.law, f.name), self.p, fixed)
            for f in dataclasses.fields(self.law) if f.name not in ("t", "eta", "v", "theta_hat", "state")
            and isinstance(getattr(self.law, f.name), ca.SX)})
        return dataclasses.replace(
            self, config=cfg, x0=x0, law=law, theta_hat0=x0[self.state.theta_hat].copy(),
            parameter_layout=ParameterLayout([], cfg),
            p=ca.SX(0, 1), initial_state=None, **numeric, **bound)

    def x0_for(self, p=None) -> np.ndarray:
        """x(0) for runtime parameters p (default: the config's)."""
        if not self.is_parametric:
            return self.x0.copy()
        p = self.parameter_layout.defaults() if p is None else np.asarray(p, dtype=float).ravel()
        if self.initial_state is None:
            raise RuntimeError("a parametric System without its initial_state Function (built outside system.build?)")
        return np.array(self.initial_state(p)).ravel()

    def output_function(self) -> ca.Function:
        """``outputs(t, x[, p])``: everything a result file records at one sample
        (:func:`regiontrack.simulation.output_function`)."""
        from .simulation.functions import output_function  # simulation imports this module

        return output_function(self)

    @property
    def parameter_names(self) -> list[str]:
        return list(self.split.names)

    @property
    def theta_true(self) -> np.ndarray:
        return self.split.true_values.copy()

    @property
    def n_theta(self) -> int:
        return len(self.split.names)

    @property
    def state(self) -> StateLayout:
        """Where eta, v, theta_hat and the extra states sit in x."""
        return StateLayout(self.n_theta, self.n_extra)

    @property
    def nx(self) -> int:
        return self.state.nx

    @property
    def has_plant_extensions(self) -> bool:
        """True when the plant has a current or thrusters (``plant_outputs`` exists)."""
        return self.plant_outputs is not None

    @property
    def n_regions(self) -> int:
        return int(self.law.f.numel())


def _gain_vector(gain, n: int) -> np.ndarray | list:
    if is_symbolic(gain) or (isinstance(gain, list) and any(is_symbolic(g) for g in gain)):
        entries = gain if isinstance(gain, list) else [gain]
        return list(entries) * n if len(entries) == 1 else list(entries)
    return np.broadcast_to(np.atleast_1d(np.asarray(gain, dtype=float)), (n,)).copy()


def build(cfg) -> System:
    """Build the symbolic closed loop of a config (a path, a dict or a :class:`Config`).

    The steps, in the order the expressions are made (the generated C follows that order):
    the vehicle and its parameter split, the regions, the law (eqs. 5, 8-18), then the named
    Functions of the model, the closed loop (eq. 19), the theorem (eqs. 20, 22), x(0) and the
    task region.

    Raises
    ------
    ConfigError
        For problems that need the built expressions to detect: a parameter
        set that makes the dynamics nonlinear in theta, regions with no
        common interior.
    """
    start = time.perf_counter()
    cfg = load_config(cfg)
    # scfg: cfg with the runtime parameters (if any) as entries of the symbol p
    scfg, layout, p = symbolize(cfg)
    vehicle = _vehicle(cfg, scfg)
    task_regions, regions, numeric_regions = _law_regions(cfg, scfg, layout.size > 0)
    t = ca.SX.sym("t")
    eta_o, S = reference_expressions(scfg.reference, t)
    gains, law, theta_hat0 = _law(cfg, scfg, vehicle, regions, eta_o, S, t)

    def function(name, inputs, outputs, names_in, names_out):
        """A Function that, with runtime parameters, takes p as its last input."""
        if layout.size:
            inputs, names_in = [*inputs, p], [*names_in, "p"]
        return ca.Function(name, inputs, outputs, names_in, names_out)

    dynamics, regressor = _model_functions(function, vehicle, law)
    loop = _closed_loop(function, cfg, vehicle, law)
    lyapunov, lyapunov_terms, monitor = _lyapunov_functions(function, vehicle, law, gains, loop)
    x0, initial_state = _initial_state(cfg, scfg, vehicle, theta_hat0, loop, p if layout.size else None)
    task_region = _task_region(function, cfg, law, task_regions, S)
    return System(
        config=cfg, model=vehicle.model, regions=regions, split=vehicle.split, law=law, gains=gains,
        dynamics=dynamics, regressor=regressor, controller=loop.controller, closed_loop=loop.closed_loop,
        lyapunov=lyapunov, monitor=monitor, x0=x0, theta_hat0=theta_hat0,
        build_seconds=time.perf_counter() - start,
        region_gains=np.array([k for r in numeric_regions for k in r.gains()]),
        task_region=task_region, lyapunov_terms=lyapunov_terms, plant_outputs=loop.plant_outputs,
        thrusters=loop.plant.thrusters, current=loop.plant.current_model, n_extra=loop.plant.n_extra + loop.n_state,
        extra_state_names=loop.plant.extra_names + [f"controller_state[{j}]" for j in range(loop.n_state)],
        n_controller_states=loop.n_state, parameter_layout=layout, p=p, initial_state=initial_state,
    )


#: the controller types whose law acts on the regions shrunk to their centres
_POINT_TYPES = ("point", "smc", "stsmc")


@dataclass(frozen=True)
class _Vehicle:
    """The model and its parameter split; the true parameters (NumPy, or SX of runtime parameters)."""

    model: VehicleModel
    split: ParameterSplit
    p_true: Any           # all parameters of the model, for the plant
    theta_true: Any       # the adapted ones, for V of eq. (20)
    symbolic: bool        # some vehicle parameters are runtime parameters


def _vehicle(cfg: Config, scfg: Config) -> _Vehicle:
    """The vehicle model of eq. (2) and the split of eq. (3) into adapted and known parameters."""
    model = VehicleModel(cfg.vehicle.parameters, cfg.vehicle.structure.model_dump())
    try:
        split = split_parameters(model, cfg.adaptation.parameters)
    except ValueError as exc:
        raise ConfigError([("adaptation.parameters", str(exc))]) from None
    values = [scfg.vehicle.parameters[n] for n in model.parameter_names]
    if not any(is_symbolic(v) for v in values):
        return _Vehicle(model, split, ca.DM(model.parameter_values), ca.DM(split.true_values), False)
    # the plant's values and the model's known part are runtime parameters
    p_true = column(values)
    split = dataclasses.replace(split, full=ca.vertcat(*[
        split.theta[split.names.index(n)] if n in split.names else v
        for n, v in zip(model.parameter_names, values)]))
    theta_true = column([scfg.vehicle.parameters[n] for n in split.names]) if split.names else ca.DM(0, 1)
    return _Vehicle(model, split, p_true, theta_true, True)


def _law_regions(cfg: Config, scfg: Config, parametric: bool):
    """(the config's regions, the law's regions, the law's regions at numbers): the law's are the
    task's, or for the point-type controllers the task's shrunk to their centres (eq. 4)."""
    task_regions = [r.to_region() for r in scfg.regions]
    if cfg.controller.type in _POINT_TYPES:   # the same law on regions shrunk to their centres
        regions = point_regions(cfg)
        numeric_regions = regions
    else:
        regions = task_regions
        numeric_regions = [r.to_region() for r in cfg.regions] if parametric else regions
    if rg.interior_point(numeric_regions) is None:
        raise ConfigError([("regions", "the regions have no common interior: no point satisfies all "
                                       "f_i < 0 at once (check centers, widths and half-spaces)")])
    return task_regions, regions, numeric_regions


def _law(cfg: Config, scfg: Config, vehicle: _Vehicle, regions, eta_o, S, t):
    """(gains, the law of eqs. (5), (8)-(18) or a baseline on it, theta_hat(0))."""
    model, split = vehicle.model, vehicle.split
    gains = Gains(
        Kv=_diagonal(scfg.controller.Kv),
        Ld=_diagonal(_gain_vector(scfg.adaptation.gain, len(split.names))),
        alpha=scfg.controller.alpha if is_symbolic(scfg.controller.alpha) else float(scfg.controller.alpha),
    )
    try:
        law = build_control_law(model, split, regions, eta_o, S, t, gains, _damping_schedule(cfg, regions))
    except NonlinearParametrizationError as exc:
        raise ConfigError([("adaptation.parameters", str(exc))]) from None
    if cfg.controller.type == "pd":
        Kd = scfg.controller.Kd if scfg.controller.Kd is not None else scfg.controller.Kv
        law = pd_gravity_law(law, model, vehicle.p_true if vehicle.symbolic else model.parameter_values,
                             scfg.controller.Kp, Kd)
    if cfg.controller.type in ("smc", "stsmc"):
        sm = cfg.controller.sliding_mode
        if sm is None:   # the schema requires it; a Config built around the schema may not
            raise ConfigError([("controller.sliding_mode", f"controller.type {cfg.controller.type} needs it")])
        law = sliding_mode_law(law, split.true_values, cfg.controller.type, cfg.controller.Kv, sm.gain, sm.layer,
                               sm.integral_gain)
    theta_hat0 = _initial_estimate(cfg, split)
    return gains, _robust_adaptation(cfg, law, split, gains, theta_hat0), theta_hat0


def _model_functions(function, vehicle: _Vehicle, law: ControlLaw):
    """``dynamics`` (eqs. 1-2 at any theta) and ``regressor`` (eq. 16)."""
    model, split = vehicle.model, vehicle.split
    eta, v = law.eta, law.v
    tau_sym = ca.SX.sym("tau", 6)
    eta_dot_plant, v_dot_plant = model.forward_dynamics(split.full, eta, v, tau_sym)
    dynamics = function("dynamics", [eta, v, tau_sym, split.theta], [eta_dot_plant, v_dot_plant],
                        ["eta", "v", "tau", "theta"], ["eta_dot", "v_dot"])
    vr_sym, ar_sym = ca.SX.sym("vr", 6), ca.SX.sym("vr_dot", 6)
    Yd_sym, y0_sym = make_regressor(model.inverse_dynamics(split.full, eta, v, vr_sym, ar_sym), split)
    regressor = function("regressor", [eta, v, vr_sym, ar_sym], [Yd_sym, y0_sym],
                         ["eta", "v", "vr", "vr_dot"], ["Yd", "y0"])
    return dynamics, regressor


@dataclass(frozen=True)
class _Loop:
    """The controller and closed-loop Functions, the plant and the state x they share."""

    controller: ca.Function
    closed_loop: ca.Function
    plant_outputs: ca.Function | None
    plant: Any            # plant.Plant
    x: ca.SX
    n_state: int          # controller states at the end of x


def _closed_loop(function, cfg: Config, vehicle: _Vehicle, law: ControlLaw) -> _Loop:
    """``controller`` (the law) and ``closed_loop`` (eq. 19: the plant with the true parameters,
    driven by the controller), and ``plant_outputs`` where the plant has a current or thrusters."""
    eta, v, theta_hat = law.eta, law.v, law.theta_hat
    state: list[ca.SX] = [] if law.state is None else [law.state]
    controller = function(
        "controller", [law.t, eta, v, theta_hat] + state,
        [law.tau, law.theta_hat_dot, law.sliding, law.reference_velocity, law.reference_acceleration,
         law.region_error, law.f, law.eta_o, law.potential],
        ["t", "eta", "v", "theta_hat"] + ["controller_state"] * len(state),
        ["tau", "theta_hat_dot", "s", "vr", "vr_dot", "dxi", "f", "eta_o", "P"],
    )
    # state x = [eta; v; theta_hat], then the thrusts when they lag, then the controller's states;
    # without plant options this is exactly the paper's plant
    plant = build_plant(cfg, vehicle.model, vehicle.p_true, law.t, eta, v, law.tau)
    x = ca.vertcat(eta, v, theta_hat, plant.extra, *state)
    x_dot = ca.vertcat(plant.eta_dot, plant.v_dot, law.theta_hat_dot, plant.extra_dot,
                       *([law.state_dot] if state and law.state_dot is not None else []))
    closed_loop = function("closed_loop", [law.t, x], [x_dot], ["t", "x"], ["x_dot"])
    plant_outputs = None
    if plant.extended:
        plant_outputs = function(
            "plant_outputs", [law.t, x], [plant.tau_applied, plant.thrust, plant.thrust_demand, plant.current],
            ["t", "x"], ["tau_applied", "thrust", "thrust_demand", "current"])
    return _Loop(controller, closed_loop, plant_outputs, plant, x, state[0].numel() if state else 0)


def _lyapunov_functions(function, vehicle: _Vehicle, law: ControlLaw, gains: Gains, loop: _Loop):
    """``lyapunov`` (eq. 20 with the true M and theta_d, and the right side of eq. 22),
    ``lyapunov_terms`` and ``monitor`` (pitch margin, region gradients)."""
    model, p_true, t, x = vehicle.model, vehicle.p_true, law.t, loop.x
    V = lyapunov_function(law, gains, model.mass_matrix(p_true), model.damping_matrix(p_true, law.v),
                          vehicle.theta_true)
    lyapunov = function("lyapunov", [t, x], [V.V, V.V_dot_bound], ["t", "x"], ["V", "V_dot_bound"])
    lyapunov_terms = function("lyapunov_terms", [t, x], [V.kinetic, V.potential, V.parameter],
                              ["t", "x"], ["V_kinetic", "V_potential", "V_parameter"])
    monitor = function("monitor", [t, x], [pitch_singularity_margin(law.eta), law.grad_f],
                       ["t", "x"], ["pitch_margin", "grad_f"])
    return lyapunov, lyapunov_terms, monitor


def _initial_state(cfg: Config, scfg: Config, vehicle: _Vehicle, theta_hat0: np.ndarray, loop: _Loop, p):
    """x(0) of the config, and with runtime parameters ``p`` the Function p -> x(0) (the initial
    state, theta_hat(0) and theta_d may be marked)."""
    n_extra = loop.plant.n_extra
    x0 = np.concatenate([cfg.initial_state.eta_values(), np.asarray(cfg.initial_state.v, dtype=float), theta_hat0,
                         np.zeros(n_extra),                   # thrusters start at rest
                         np.zeros(loop.n_state)])             # controller states (z(0) = 0)
    if p is None:
        return x0, None
    x0_sym = ca.vertcat(*[parse_expression(e, {}) for e in scfg.initial_state.eta],
                        *[ca.SX(e) for e in scfg.initial_state.v],
                        _initial_estimate(scfg, vehicle.split, vehicle.theta_true),
                        ca.SX.zeros(n_extra + loop.n_state))
    return x0, ca.Function("initial_state", [p], [x0_sym], ["p"], ["x0"])


def _task_region(function, cfg: Config, law: ControlLaw, task_regions: list[rg.Region], S):
    """``task_region``: the config's own regions at eta (for the point-type controllers the law's
    f is the shrunk regions'), and |df/d eta| = |(df_i/d dEtaS) S|, for "within tol of the
    boundary" in world units (m, rad)."""
    if cfg.controller.type in _POINT_TYPES:
        f_task, grad_task = _region_functions(task_regions, S @ law.d_eta)
    else:
        f_task, grad_task = law.f, law.grad_f
    return function("task_region", [law.t, law.eta], [f_task, ca.sqrt(ca.sum2((grad_task @ S)**2))],
                    ["t", "eta"], ["f", "grad_norm"])


def _damping_schedule(cfg: Config, regions: list[rg.Region]) -> DampingSchedule | None:
    """``controller.damping_schedule`` with one blend width per region function (None: off)."""
    ds = cfg.controller.damping_schedule
    if ds is None:
        return None
    per_entry = ds.width if isinstance(ds.width, list) else [ds.width] * len(regions)
    widths = [w for region, w in zip(regions, per_entry) for _ in region.gains()]
    band = None if ds.dead_band is None else _gain_vector(ds.dead_band, 6)
    return DampingSchedule(np.asarray(ds.inside, dtype=float), np.asarray(widths), band, ds.layer)


_FUNCTION_FIELDS = ("dynamics", "regressor", "controller", "closed_loop", "lyapunov", "monitor", "task_region",
                    "lyapunov_terms", "plant_outputs")


def _fix_last_input(function: ca.Function, p: np.ndarray) -> ca.Function:
    """``function`` without its last input p, which is passed as the constant ``p`` at each call."""
    inputs = [ca.MX.sym(function.name_in(i), function.sparsity_in(i)) for i in range(function.n_in() - 1)]
    outputs = function.call([*inputs, ca.DM(p)])
    return ca.Function(function.name(), inputs, outputs, function.name_in()[:-1], function.name_out())


def build_numeric_parts(cfg: Config, model: VehicleModel, split: ParameterSplit) -> dict:
    """The numeric System fields of a config (regions for the limits and gains, true theta)."""
    shrunk = cfg.controller.type in _POINT_TYPES
    regions = point_regions(cfg) if shrunk else [r.to_region() for r in cfg.regions]
    true_values = np.array([cfg.vehicle.parameters[n] for n in split.names], dtype=float)
    return {"regions": regions, "region_gains": np.array([k for r in regions for k in r.gains()]),
            "split": dataclasses.replace(split, true_values=true_values)}


def _diagonal(values):
    """diag(values): a NumPy array, or ca.SX when some entries are runtime parameters."""
    if any(is_symbolic(v) for v in values):
        return ca.diag(ca.vertcat(*values))
    return np.diag(values)


def _region_functions(regions: list[rg.Region], d_eta_scaled):
    """f and df/d dEtaS of ``regions`` at the scaled error (as in the control law)."""
    d = ca.SX.sym("dEtaS", 6)
    f_of_d = ca.vertcat(*[fi for region in regions for fi in region.functions(d)])
    f, grad = ca.substitute([f_of_d, ca.jacobian(f_of_d, d)], [d], [d_eta_scaled])
    return f, grad


def _robust_adaptation(cfg: Config, law: ControlLaw, split: ParameterSplit, gains: Gains,
                       theta_hat0: np.ndarray) -> ControlLaw:
    """Apply the optional leakage, then the optional projection, to theta_hat' (eq. 18)."""
    from .adaptation import leak, project, resolve_bounds

    ad = cfg.adaptation
    if (cfg.controller.type in ("pd", "smc", "stsmc") or (ad.leakage is None and ad.projection is None)
            or not split.names):
        return law
    rate = law.theta_hat_dot
    if ad.leakage is not None:
        target = theta_hat0 if ad.leakage.target == "initial" else split.true_values
        rate = leak(rate, law.theta_hat, law.sliding, gains.Ld, ad.leakage.type, ad.leakage.gain, target)
    if ad.projection is not None:
        lo, hi = resolve_bounds(ad.projection.bounds, split.names, split.true_values)
        outside = [n for n, a, b, x in zip(split.names, lo, hi, theta_hat0) if not a <= x <= b]
        if outside:
            raise ConfigError([("adaptation.projection.bounds",
                                f"the initial estimate of {outside} lies outside the projection box")])
        rate = project(rate, law.theta_hat, lo, hi, ad.projection.margin)
    return dataclasses.replace(law, theta_hat_dot=rate)


def _initial_estimate(cfg: Config, split: ParameterSplit, theta_true=None):
    """theta_hat(0) (NumPy); with ``theta_true`` (SX) an expression of the runtime parameters."""
    est = cfg.adaptation.initial_estimate
    if theta_true is not None:
        true = [theta_true[i] for i in range(len(split.names))]
        if isinstance(est, dict):
            return column([est.get(n, v) for n, v in zip(split.names, true)]) if true else ca.SX(0, 1)
        return est * theta_true
    if isinstance(est, dict):
        return np.array([est.get(n, v) for n, v in zip(split.names, split.true_values)], dtype=float)
    return float(est) * split.true_values
