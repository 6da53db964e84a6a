"""Assemble the group closed loop from a config with a ``fleet:`` block: ``build_fleet(cfg)``.

The single-vehicle build (:func:`regiontrack.system.build`) supplies the common region,
reference, scaling and gains; each vehicle gets its own model (``fleet.vehicles[i].parameters``
override ``vehicle.parameters``), estimate and start.  The result has what
:class:`regiontrack.simulation.Simulator` needs of a system
(:class:`regiontrack.simulation.SimulatedSystem`: ``closed_loop``, ``x0``, ``law.t``/``law.eta_o``,
no runtime parameters), and :class:`regiontrack.fleet.simulation.FleetSimulator` adds the group's
``output_function`` and ``step_watch``, so the group runs through the same generated, compiled C
with RK4 or CVODES.

State: x = [x_1; ...; x_N], x_i = [eta_i; v_i; theta_hat_i] (``vehicle_nx`` entries each).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from pydantic import ValidationError

from ..config import Config, ConfigError, FleetVehicleConfig, VehicleConfig, format_validation_error, load_config
from ..controller import Gains
from ..kinematics import pitch_singularity_margin
from ..model import VehicleModel
from ..parameters import NonlinearParametrizationError, split_parameters
from ..parametric import ParameterLayout
from ..state import StateLayout
from ..system import System, _initial_estimate, build
from .law import FleetVehicle, GroupLaw, PairTerm, build_group_law, group_lyapunov
from .layout import initial_positions, interaction_pairs, vehicle_eta

__all__ = ["FleetSystem", "build_fleet", "check_fleet_config"]


@dataclass
class FleetSystem:
    """The built group closed loop (see the module docstring for the state layout).

    Functions: ``closed_loop(t, x) -> x_dot``; ``lyapunov(t, x) -> V, V_dot_bound`` (eqs. G7, G8);
    ``lyapunov_terms(t, x) -> V_kinetic, V_potential, V_parameter, V_pair``; ``controller(t, x)
    -> tau, theta_hat_dot, s, vr, vr_dot, dxi, drho`` (stacked per vehicle); ``dynamics(t, x, tau)
    -> x_dot`` (the plants, with the estimates frozen); ``output_function()`` for the runner.
    """

    config: Config
    single: System                      # the single-vehicle build of the same config (region, reference)
    vehicles: list[FleetVehicle]
    law: GroupLaw
    gains: Gains
    pairs: PairTerm
    closed_loop: ca.Function
    lyapunov: ca.Function
    lyapunov_terms: ca.Function
    controller: ca.Function
    dynamics: ca.Function
    x0: np.ndarray
    build_seconds: float = 0.0
    n_extra: int = 0
    extra_state_names: list[str] = field(default_factory=list)
    lyapunov_expressions: dict = field(default_factory=dict)   # V and its terms, for the outputs

    @property
    def count(self) -> int:
        return len(self.vehicles)

    @property
    def parameter_names(self) -> list[str]:
        return self.single.parameter_names

    @property
    def n_theta(self) -> int:
        return self.single.n_theta

    @property
    def vehicle_nx(self) -> int:
        return StateLayout(self.n_theta).nx

    @property
    def nx(self) -> int:
        return self.count * self.vehicle_nx

    @property
    def theta_true(self) -> np.ndarray:
        """(N, n_theta) true adapted parameters of each plant."""
        return np.array([v.split.true_values for v in self.vehicles]).reshape(self.count, self.n_theta)

    # a fleet has no runtime parameters (what regiontrack.simulation.SimulatedSystem asks of a system)
    @property
    def n_p(self) -> int:
        return 0

    @property
    def p(self) -> ca.SX:
        return ca.SX(0, 1)

    @property
    def parameter_layout(self) -> ParameterLayout:
        return ParameterLayout([])

    def x0_for(self, p=None) -> np.ndarray:
        """x(0) of the group (no runtime parameters: ``p`` must be None or empty)."""
        if p is not None and np.size(p):
            raise ValueError("a fleet has no runtime parameters")
        return self.x0.copy()

    def vehicle_states(self, x: np.ndarray) -> np.ndarray:
        """(..., N, vehicle_nx) view of state rows (..., nx)."""
        return np.reshape(x, x.shape[:-1] + (self.count, self.vehicle_nx))

    def state_names(self) -> list[str]:
        from ..simulation import state_names

        single = state_names(self.single)[:self.vehicle_nx]
        return [f"vehicle {i}: {name}" for i in range(self.count) for name in single]

    def output_function(self) -> ca.Function:
        """``outputs(t, x)``: everything a fleet result file records at one sample (stacked per vehicle)."""
        law = self.law
        t = law.t
        x = self._state_symbol()
        task_region = self.single.task_region
        if task_region is None:
            raise ValueError("the vehicle's System has no task_region (not built by regiontrack.build)")
        task = [task_region(t, e) for e in law.eta]
        values = {
            "tau": ca.vertcat(*law.tau), "dxi": ca.vertcat(*law.region_error),
            "drho": ca.vertcat(*law.pair_error), "s": ca.vertcat(*law.sliding),
            "vr": ca.vertcat(*law.reference_velocity), "eta_o": law.eta_o,
            "task_f": ca.vertcat(*[f for f, _ in task]), "task_grad_norm": ca.vertcat(*[g for _, g in task]),
            "pair_distance": law.pair_distance,
            "pitch_margin": ca.vertcat(*[pitch_singularity_margin(e) for e in law.eta]),
        }
        values.update(self.lyapunov_expressions)
        return ca.Function("outputs", [t, x], list(values.values()), ["t", "x"], list(values))

    def step_watch(self, max_speed: float) -> ca.Function:
        """``watch(x, x_next) -> cause``: :func:`regiontrack.simulation.step_watch` for every vehicle;
        the cause is the most serious one found (1 non-finite, 2 pitch singularity, 3 speed)."""
        from ..simulation import step_watch

        single = step_watch(self.vehicle_nx, max_speed)
        x, x_next = ca.SX.sym("x", self.nx), ca.SX.sym("x_next", self.nx)
        n = self.vehicle_nx
        causes = [single(x[i * n:(i + 1) * n], x_next[i * n:(i + 1) * n]) for i in range(self.count)]
        worst = ca.mmin(ca.vertcat(*[ca.if_else(c == 0, 4, c) for c in causes]))
        return ca.Function("step_watch", [x, x_next], [ca.if_else(worst == 4, 0, worst)], ["x", "x_next"], ["cause"])

    def _state_symbol(self) -> ca.SX:
        law = self.law
        return ca.vertcat(*[ca.vertcat(e, v, th) for e, v, th in zip(law.eta, law.v, law.theta_hat)])



def check_fleet_config(cfg: Config) -> None:
    """The parts of a fleet config the single-vehicle schema cannot judge (clear errors, all at once)."""
    problems = []
    if cfg.controller.type != "region":
        problems.append(("controller.type", f"a fleet runs the region law; {cfg.controller.type!r} is not supported"))
    if cfg.plant.current is not None or cfg.plant.thrusters is not None:
        problems.append(("plant", "a fleet does not support plant.current or plant.thrusters yet"))
    if cfg.adaptation.leakage is not None or cfg.adaptation.projection is not None:
        problems.append(("adaptation", "a fleet uses the plain adaptive law (18): no leakage or projection"))
    if problems:
        raise ConfigError(problems)


def _vehicle_config(cfg: Config, entry, i: int) -> VehicleConfig:
    """Vehicle i's model: the config's ``vehicle`` (or the entry's preset) with the entry's parameters."""
    base = cfg.vehicle.model_dump() if entry is None or entry.preset is None else {"preset": entry.preset}
    try:
        if entry is not None:
            unknown = sorted(set(entry.parameters) - set(VehicleConfig.model_validate(base).parameters))
            if unknown:
                raise ConfigError([(f"fleet.vehicles[{i}].parameters", f"{unknown} are not vehicle parameters")])
            base["parameters"] = {**base.get("parameters", {}), **entry.parameters}
            if entry.hull_radius is not None:
                base["hull_radius"] = entry.hull_radius
        return VehicleConfig.model_validate(base)
    except ValidationError as exc:
        raise ConfigError([(f"fleet.vehicles[{i}].{path}" if path else f"fleet.vehicles[{i}]", reason)
                           for path, reason in format_validation_error(exc)]) from None


def _vehicles(cfg: Config) -> list[FleetVehicle]:
    fleet = cfg.fleet
    if fleet is None:
        raise ValueError("a fleet build needs a config with a fleet block")
    entries: list[FleetVehicleConfig | None] = list(fleet.vehicles) if fleet.vehicles else [None] * fleet.size
    vehicles = []
    for i, entry in enumerate(entries):
        vc = _vehicle_config(cfg, entry, i)
        hull = vc.hull_radius
        name = entry.name if entry is not None and entry.name else f"vehicle {i}"
        model = VehicleModel(vc.parameters, vc.structure.model_dump())
        try:
            split = split_parameters(model, cfg.adaptation.parameters)
        except ValueError as exc:
            raise ConfigError([(f"fleet.vehicles[{i}]", str(exc))]) from None
        vehicles.append(FleetVehicle(model, split, hull, name))
    return vehicles


def _initial_state(cfg: Config, positions: np.ndarray, theta_hat0: list[np.ndarray]) -> np.ndarray:
    eta0 = cfg.initial_state.eta_values()
    v0 = np.asarray(cfg.initial_state.v, dtype=float)
    rows = []
    for i, p in enumerate(positions):
        given = cfg.fleet.vehicles if cfg.fleet is not None else None
        entry: FleetVehicleConfig | None = given[i] if given else None
        eta = vehicle_eta(entry) if entry is not None and entry.eta is not None else np.r_[p, eta0[3:]]
        v = np.asarray(entry.v, dtype=float) if entry is not None and entry.v is not None else v0
        rows.append(np.r_[eta, v, theta_hat0[i]])
    return np.concatenate(rows)


def build_fleet(cfg) -> FleetSystem:
    """Build the group closed loop of a config with a ``fleet:`` block (a path, dict or Config)."""
    start = time.perf_counter()
    cfg = load_config(cfg)
    if cfg.fleet is None:
        raise ConfigError([("fleet", "this config has no fleet block; use regiontrack.build")])
    check_fleet_config(cfg)
    single = build(cfg)
    fleet = cfg.fleet
    vehicles = _vehicles(cfg)
    positions = initial_positions(cfg)
    pairs = PairTerm(fleet.min_distance, fleet.neighbour_radius or fleet.min_distance, fleet.pair_gain,
                     interaction_pairs(positions, fleet.neighbours))
    law1 = single.law
    region = ca.Function("region", [law1.t, law1.eta], [law1.d_eta, law1.region_error, law1.potential])
    gains = single.gains
    gamma = fleet.gamma if fleet.gamma is not None else gains.alpha
    try:
        law = build_group_law(vehicles, region, law1.eta_o, law1.S, law1.t, gains, gamma, pairs)
    except NonlinearParametrizationError as exc:
        raise ConfigError([("adaptation.parameters", str(exc))]) from None

    t = law.t
    tau_sym = [ca.SX.sym(f"tau_{i}", 6) for i in range(len(vehicles))]
    plant_rows, frozen_rows = [], []
    for i, veh in enumerate(vehicles):
        p_true = ca.DM(veh.model.parameter_values)
        eta_dot, v_dot = veh.model.forward_dynamics(p_true, law.eta[i], law.v[i], law.tau[i])
        plant_rows.append(ca.vertcat(eta_dot, v_dot, law.theta_hat_dot[i]))
        eta_dot, v_dot = veh.model.forward_dynamics(p_true, law.eta[i], law.v[i], tau_sym[i])
        frozen_rows.append(ca.vertcat(eta_dot, v_dot, ca.SX.zeros(law.theta_hat[i].numel())))
    x = ca.vertcat(*[ca.vertcat(e, v, th) for e, v, th in zip(law.eta, law.v, law.theta_hat)])
    closed_loop = ca.Function("closed_loop", [t, x], [ca.vertcat(*plant_rows)], ["t", "x"], ["x_dot"])
    tau_all = ca.vertcat(*tau_sym)
    dynamics = ca.Function("dynamics", [t, x, tau_all], [ca.vertcat(*frozen_rows)], ["t", "x", "tau"], ["x_dot"])
    controller = ca.Function(
        "controller", [t, x],
        [ca.vertcat(*law.tau), ca.vertcat(*law.theta_hat_dot), ca.vertcat(*law.sliding),
         ca.vertcat(*law.reference_velocity), ca.vertcat(*law.reference_acceleration),
         ca.vertcat(*law.region_error), ca.vertcat(*law.pair_error)],
        ["t", "x"], ["tau", "theta_hat_dot", "s", "vr", "vr_dot", "dxi", "drho"])
    lyap = group_lyapunov(law, vehicles, gains)
    lyapunov = ca.Function("lyapunov", [t, x], [lyap["V"], lyap["V_dot_bound"]], ["t", "x"], ["V", "V_dot_bound"])
    term_names = ["V_kinetic", "V_potential", "V_parameter", "V_pair"]
    lyapunov_terms = ca.Function("lyapunov_terms", [t, x], [lyap[k] for k in term_names], ["t", "x"], term_names)

    theta_hat0 = [_initial_estimate(cfg, veh.split) for veh in vehicles]   # relative to each plant's values
    x0 = _initial_state(cfg, positions, theta_hat0)
    system = FleetSystem(
        config=cfg, single=single, vehicles=vehicles, law=law, gains=gains, pairs=pairs,
        closed_loop=closed_loop, lyapunov=lyapunov, lyapunov_terms=lyapunov_terms, controller=controller,
        dynamics=dynamics, x0=x0, build_seconds=time.perf_counter() - start,
        lyapunov_expressions={k: lyap[k] for k in ("V", "V_dot_bound", *term_names, "shrink_work")},
    )
    return system

