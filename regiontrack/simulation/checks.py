"""What the runner says when a run goes wrong: readable state names and advice on divergence."""

from __future__ import annotations

from ..regions import COORDINATES
from ..results import VELOCITY_NAMES
from ..system import System

__all__ = ["VELOCITY_NAMES", "state_names"]


def state_names(system: System) -> list[str]:
    """Readable names of the components of x = [eta; v; theta_hat] (+ extra plant states)."""
    return ([f"eta[{i}] ({n})" for i, n in enumerate(COORDINATES)]
            + [f"v[{i}] ({n})" for i, n in enumerate(VELOCITY_NAMES)]
            + [f"theta_hat[{i}] ({n})" for i, n in enumerate(system.parameter_names)]
            + list(system.extra_state_names))


def _advice(sim) -> str:
    if sim.integrator == "rk4":
        return (f"Try a smaller simulation.step (now {sim.step:g} s) or the stiff integrator "
                "(simulation.integrator: cvodes); the paper's gains need the latter")
    return f"Try tighter simulation.rtol/atol (now {sim.rtol:g}/{sim.atol:g}) or a larger max_num_steps"
