"""The simulated plant: the vehicle with its true parameters, an optional current and thrusters.

Without ``plant:`` options this is the paper's plant, eqs. (1)-(2) with tau as commanded.  With
thrusters (:mod:`regiontrack.thrusters`) the commanded tau is allocated to thrusts, saturated and
(optionally) lagged, so the plant receives B_t thrust; with a current
(:mod:`regiontrack.environment`) the dynamics act on the velocity relative to the water.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .config import Config, ConfigError
from .environment import CurrentModel, GaussMarkov
from .model import VehicleModel
from .thrusters import ThrusterModel, allocation_matrix, odin_layout

__all__ = ["Plant", "build_plant", "ODIN_ADDED_MASS"]

#: plant.added_mass of the lumped (ODIN) vehicle when the config leaves it out: the 0.63 m
#: sphere's 1/2 rho V per translational axis, 0 rotational (odin.md 4.1)
ODIN_ADDED_MASS = [65.46, 65.46, 65.46, 0.0, 0.0, 0.0]


@dataclass(frozen=True)
class Plant:
    """The plant's right side as expressions of (t, eta, v, the commanded tau and ``extra``).

    ``extra``: the plant's own states (the lagged thrusts, named ``extra_names``), with rates
    ``extra_dot``; ``tau_applied``: the force the vehicle receives; ``thrust`` and
    ``thrust_demand`` (the unsaturated allocation B_t^+ tau): empty without thrusters;
    ``current``: the earth-frame current at the vehicle (zero without one).
    """

    eta_dot: ca.SX
    v_dot: ca.SX
    tau_applied: ca.SX
    thrust: ca.SX = field(default_factory=lambda: ca.SX(0, 1))
    thrust_demand: ca.SX = field(default_factory=lambda: ca.SX(0, 1))
    current: ca.SX = field(default_factory=lambda: ca.SX.zeros(3))
    extra: ca.SX = field(default_factory=lambda: ca.SX(0, 1))
    extra_dot: ca.SX = field(default_factory=lambda: ca.SX(0, 1))
    extra_names: list[str] = field(default_factory=list)
    thrusters: ThrusterModel | None = None
    current_model: CurrentModel | None = None

    @property
    def extended(self) -> bool:
        """True with a current or thrusters (then the System has ``plant_outputs``)."""
        return self.thrusters is not None or self.current_model is not None

    @property
    def n_extra(self) -> int:
        return int(self.extra.numel())


def build_plant(cfg: Config, model: VehicleModel, p_true, t, eta, v, tau_command) -> Plant:
    """The plant of ``cfg`` with the true parameters ``p_true``, driven by ``tau_command``."""
    pc = cfg.plant
    parts: dict = {}
    tau = tau_command
    if pc.thrusters is not None:
        thrusters = _thrusters(pc.thrusters)
        demand = thrusters.allocate(tau_command)
        command = thrusters.produced(thrusters.command(tau_command, demand))
        if thrusters.time_constant:
            thrust = ca.SX.sym("thrust", thrusters.n)
            parts.update(extra=thrust, extra_dot=thrusters.lag_rate(thrust, command),
                         extra_names=[f"thrust[{j}]" for j in range(thrusters.n)])
        else:
            thrust = command
        tau = thrusters.force(thrust)
        parts.update(thrusters=thrusters, thrust=thrust, thrust_demand=demand)
    if pc.current is None:
        eta_dot, v_dot = model.forward_dynamics(p_true, eta, v, tau)
        return Plant(eta_dot, v_dot, tau, **parts)
    model_c = _current_model(cfg)
    added_mass = _added_mass(cfg, model, p_true)
    nu_c = model_c.body_velocity(t, eta)
    nu_c_dot = model_c.body_velocity_rate(t, eta, v)
    eta_dot, v_dot = model.forward_dynamics_in_current(p_true, eta, v, tau, nu_c, nu_c_dot, added_mass)
    return Plant(eta_dot, v_dot, tau, current=model_c.earth_velocity(t, eta[2]), current_model=model_c, **parts)


def _thrusters(tc) -> ThrusterModel:
    if tc.positions is None:
        positions, directions = odin_layout(tc.lever_arm)
    else:
        positions, directions = np.array(tc.positions), np.array(tc.directions)
    try:
        return ThrusterModel(allocation_matrix(positions, directions), tc.limit, tc.time_constant,
                             reverse_limit=tc.reverse_limit, dead_band=tc.dead_band,
                             allocation=tc.allocation, iterations=tc.iterations,
                             thrust_curve=tc.thrust_curve, curve_compensated=tc.curve_compensated)
    except ValueError as exc:
        raise ConfigError([("plant.thrusters", str(exc))]) from None


def _current_model(cfg: Config) -> CurrentModel:
    cc = cfg.plant.current
    if cc is None:
        raise ValueError("_current_model needs a config with plant.current")
    gm = None
    if cc.gauss_markov is not None:
        g = cc.gauss_markov
        gm = GaussMarkov(np.broadcast_to(np.asarray(g.sigma, dtype=float), (3,)).tolist(),
                         g.time_constant, g.seed, g.sample_time)
    return CurrentModel(cc.velocity, gm, cc.depth_factor, cfg.simulation.duration)


def _added_mass(cfg: Config, model: VehicleModel, p_true) -> list[float]:
    """M_A: the vehicle's own (structure.added_mass), else plant.added_mass, else ODIN's."""
    pc = cfg.plant
    added_mass = pc.added_mass if pc.added_mass is not None else ODIN_ADDED_MASS
    if model.general_inertia:   # the vehicle's own M_A (structure.added_mass)
        own = np.array(ca.evalf(ca.diag(model.added_mass_matrix(p_true)))).ravel().tolist()
        if pc.added_mass is not None and not np.allclose(pc.added_mass, own, rtol=1e-12, atol=0):
            raise ConfigError([("plant.added_mass", f"differs from the vehicle's own added mass {own} "
                                                    "(vehicle.structure.added_mass); leave plant.added_mass out")])
        added_mass = own
    # checked at the config's values (with vehicle runtime parameters p_true is symbolic)
    M_RB = np.array(ca.evalf(ca.diag(model.mass_matrix(ca.DM(model.parameter_values))))).ravel() \
        - np.array(added_mass)
    if np.any(M_RB <= 0):
        raise ConfigError([("plant.added_mass", f"exceeds the vehicle's mass matrix: M - M_A = {list(M_RB)} "
                                                "must be positive (the rigid-body part)")])
    return added_mass
