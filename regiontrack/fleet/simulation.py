"""Run a group through the compiled runner: :class:`FleetSimulator` and :class:`FleetResults`.

The runner is :class:`regiontrack.simulation.Simulator` itself (same generated C, RK4 or
CVODES, chunks, Ctrl-C, divergence checks); this module only supplies the group's
divergence check (every vehicle) and the result layout (per vehicle views).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..kinematics import PITCH_LIMIT
from ..results import Results
from ..simulation import Simulator
from ..state import ETA, StateLayout, V
from .system import FleetSystem

__all__ = ["FleetResults", "FleetSimulator", "PER_VEHICLE_OUTPUTS"]

#: outputs stacked per vehicle (6 rows each, or one row per region function / vehicle)
PER_VEHICLE_OUTPUTS = ("tau", "dxi", "drho", "s", "vr", "task_f", "task_grad_norm", "pitch_margin")


@dataclass
class FleetResults(Results):
    """Samples of a group run.  ``x`` holds the whole group state; ``eta``, ``v`` and
    ``theta_hat`` are (samples, N, .) arrays; :meth:`vehicle` gives one vehicle's
    :class:`~regiontrack.simulation.Results` (for the single-vehicle metrics and figures)."""

    count: int = 1
    vehicle_names: list[str] = dataclasses.field(default_factory=list)
    hull_radii: np.ndarray | None = None
    pairs: list[tuple[int, int]] = dataclasses.field(default_factory=list)

    @property
    def n_theta(self) -> int:
        return len(self.parameter_names)

    @property
    def states(self) -> np.ndarray:
        return self.x.reshape(len(self.t), self.count, StateLayout(self.n_theta).nx)

    @property
    def eta(self):
        return self.states[:, :, ETA]

    @property
    def v(self):
        return self.states[:, :, V]

    @property
    def theta_hat(self):
        return self.states[:, :, StateLayout(self.n_theta).theta_hat]

    @property
    def extra_states(self):
        return np.zeros((len(self.t), 0))

    def arrays(self) -> dict[str, np.ndarray | None]:
        out = super().arrays()
        out["pairs"] = np.array(self.pairs, dtype=int).reshape(-1, 2)
        out["hull_radii"] = self.hull_radii
        out["vehicle_names"] = np.array(self.vehicle_names)
        return out

    def vehicle(self, i: int) -> Results:
        """Vehicle i's samples and outputs (group outputs such as V and eta_o are shared)."""
        outputs = {}
        for name, value in self.outputs.items():
            if name in PER_VEHICLE_OUTPUTS:
                width = value.shape[1] // self.count
                outputs[name] = value[:, i * width:(i + 1) * width]
            else:
                outputs[name] = value
        inside = None
        if self.inside is not None:
            width = self.inside.shape[1] // self.count
            inside = self.inside[:, i * width:(i + 1) * width]
        return Results(t=self.t, x=self.states[:, i, :], outputs=outputs, parameter_names=self.parameter_names,
                       status=self.status, message=self.message, timings=self.timings,
                       inside=inside, entry_tolerance=self.entry_tolerance)


class FleetSimulator(Simulator):
    """:class:`~regiontrack.simulation.Simulator` for a :class:`FleetSystem`: the group's outputs,
    per-step watch and divergence checks (every vehicle, naming it), and :class:`FleetResults`."""

    def __init__(self, system: FleetSystem, cache_dir=None, progress: bool | None = None,
                 stepper_options: dict | None = None, fast_build: bool = False):
        super().__init__(system, cache_dir=cache_dir, progress=progress, stepper_options=stepper_options,
                         fast_build=fast_build)
        self.fleet = system

    def run(self, *, p=None, x0=None) -> FleetResults:
        """The group run (a fleet has no runtime parameters: ``p`` must be None; ``x0`` the group state)."""
        results = super().run(p=p, x0=x0)
        system = self.fleet
        fields = {f.name: getattr(results, f.name) for f in dataclasses.fields(Results)}
        return FleetResults(**fields, count=system.count, vehicle_names=[v.name for v in system.vehicles],
                            hull_radii=np.array([v.hull_radius for v in system.vehicles]),
                            pairs=list(system.pairs.pairs))

    def state_names(self) -> list[str]:
        return self.fleet.state_names()

    def _watch_function(self):
        return self.fleet.step_watch(self.sim.sanity.max_speed)

    def _hybrid_stepper_setup(self, options: dict) -> tuple[list[str], dict]:
        # the per-sample checks (first_divergent) name the vehicle; DOP853's own checks see x only
        return [f"x[{i}]" for i in range(self.fleet.nx)], {"speed_states": (0, 0), "pitch_index": -1, **options}

    def first_failed_step(self, watch: np.ndarray | None, take: int) -> tuple[int | None, str]:
        """(row, reason) of the first sample after an RK4 step that failed the in-loop watch
        (:meth:`FleetSystem.step_watch`), naming the vehicle, else (None, '')."""
        if watch is None:
            return None, ""
        failed = np.flatnonzero(watch[:take, 1] > 0)
        if len(failed) == 0:
            return None, ""
        t_bad, x = watch[failed[0], 0], watch[failed[0], 2:]
        _, reason = self.first_divergent(np.r_[x, t_bad][None, :])
        if not reason:   # a pitch that crossed +-90 deg within the step
            reason = "a vehicle's pitch crossed the Euler-angle singularity theta = +-90 deg"
        return int(failed[0]), f"at t = {t_bad:.6g} s (checked at the integration step ending there): {reason}"

    def first_divergent(self, chunk: np.ndarray, previous_pitch: float | None = None,
                        p=None) -> tuple[int | None, str]:
        """(row, reason) of the first sample where some vehicle is non-finite or out of bounds
        (a pitch crossing between samples is caught by the in-loop watch with RK4)."""
        system = self.fleet
        sanity = self.sim.sanity
        x = chunk[:, :-1]
        states = system.vehicle_states(x)                           # (rows, N, vehicle_nx)
        with np.errstate(all="ignore"):
            eta_o = self.reference_at(chunk[:, -1])
            distance = np.linalg.norm(states[:, :, :3] - eta_o[:, None, :3], axis=2)
        checks = [
            (~np.isfinite(states).all(axis=2), lambda r, i: "a state became non-finite"),
            (~(distance <= sanity.max_position_error), lambda r, i: (
                f"it is {distance[r, i]:.4g} m from eta_o, beyond simulation.sanity.max_position_error = "
                f"{sanity.max_position_error:g} m")),
            (np.abs(np.cos(states[:, :, 4])) < np.cos(PITCH_LIMIT), lambda r, i: (
                f"its pitch {states[r, i, 4]:.6g} rad reached the Euler-angle singularity")),
            ((np.abs(states[:, :, V]) > sanity.max_speed).any(axis=2), lambda r, i: (
                f"a velocity exceeds simulation.sanity.max_speed = {sanity.max_speed:g}")),
            ((np.abs(states[:, :, 12:]) > sanity.max_parameter).any(axis=2), lambda r, i: (
                f"an estimate exceeds simulation.sanity.max_parameter = {sanity.max_parameter:g}")),
        ]
        bad = np.zeros(len(chunk), dtype=bool)
        for flags, _ in checks:
            bad |= flags.any(axis=1)
        if not bad.any():
            return None, ""
        r = int(np.argmax(bad))
        for flags, reason in checks:
            if flags[r].any():
                i = int(np.argmax(flags[r]))
                return r, f"{system.vehicles[i].name}: {reason(r, i)}"
        return r, "unknown"  # pragma: no cover
