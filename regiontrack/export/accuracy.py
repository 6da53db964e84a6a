"""How close the exported C is to the Python controller and runner: states, references, comparisons.

The documented tolerances live here; ``tests/test_embedded.py`` checks them and the exported
README quotes them (through export.json).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ..state import V

__all__ = ["ETA_NAMES", "TAU_NAMES", "TAU_TOLERANCE", "TRAJECTORY_POSITION_TOLERANCE", "M4_SELF_CHECK_TOLERANCE",
           "TEST_VECTOR_STATES",
           "random_states", "round_states", "reference_outputs", "compare_tau", "compare_trajectories",
           "read_csv", "python_trajectory"]

#: Relative tau tolerance (max |error| / max |tau|) built into the M4 self-check, per precision.
M4_SELF_CHECK_TOLERANCE = {"double": 1e-12, "float": 1e-4}
#: Documented accuracy of the export (checked by tests/test_embedded.py, quoted in the README).
#: tau: max_k |tau_k - tau_ref_k| / max_k |tau_ref_k| per state against system.controller.
TAU_TOLERANCE = {"double": 1e-12, "float": 1e-5}
#: Example CSV against the Python runner (RK4, same step): max |position error| in m over the run.
#: The float example compensates its state update (Kahan); "float-plain" is `make run-plain`.
TRAJECTORY_POSITION_TOLERANCE = {"double": 1e-9, "float": 1e-5, "float-plain": 1e-3}
#: Number of states in m4/test_vectors.h.
TEST_VECTOR_STATES = 16
#: Names of the eta and tau components in the example's CSV columns (eta_x, ..., tau_N).
ETA_NAMES = ("x", "y", "z", "phi", "theta", "psi")
TAU_NAMES = ("X", "Y", "Z", "K", "M", "N")


def random_states(system, n: int = 100, seed: int = 0, duration: float | None = None) -> dict[str, np.ndarray]:
    """Random controller inputs around the reference: t, eta, v, theta_hat (one row per state).

    Position errors up to 1.5 m and angle errors up to 0.4 rad from eta_o(t),
    each state scaled by a random factor in [0.05, 1] so that some are inside
    the region; body velocities up to 0.5 m/s and 0.2 rad/s; estimates 0.3 to
    1.5 times the true parameters.
    """
    rng = np.random.default_rng(seed)
    duration = float(system.config.simulation.duration if duration is None else duration)
    n_theta = system.n_theta
    t = rng.uniform(0.0, duration, n)
    zeros6 = np.zeros((6, n))
    eta_o = np.array(system.controller.map(n)(t=t[None, :], eta=zeros6, v=zeros6,
                                              theta_hat=np.tile(system.theta_true[:, None], (1, n)))["eta_o"]).T
    scale = rng.uniform(0.05, 1.0, (n, 1))
    eta = eta_o + scale * rng.uniform(-1, 1, (n, 6)) * np.array([1.5, 1.5, 1.5, 0.4, 0.4, 0.4])
    v = rng.uniform(-1, 1, (n, 6)) * np.array([0.5, 0.5, 0.5, 0.2, 0.2, 0.2])
    theta_hat = system.theta_true * rng.uniform(0.3, 1.5, (n, n_theta))
    return {"t": t, "eta": eta, "v": v, "theta_hat": theta_hat}


def round_states(states: Mapping[str, np.ndarray], precision: str) -> dict[str, np.ndarray]:
    """The states as the exported controller sees them (float-representable in a float export)."""
    if precision == "float":
        return {k: np.asarray(v, dtype=np.float32).astype(float) for k, v in states.items()}
    return {k: np.asarray(v, dtype=float) for k, v in states.items()}


def reference_outputs(system, states: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """system.controller (CasADi, double) at each state; rows are states."""
    n = len(states["t"])
    mapped = system.controller.map(n)
    out = mapped(t=states["t"][None, :], eta=states["eta"].T, v=states["v"].T,
                 theta_hat=states["theta_hat"].T)
    return {key: np.array(out[key]).T for key in ("tau", "theta_hat_dot", "dxi", "s")}


def compare_tau(tau: np.ndarray, tau_ref: np.ndarray) -> dict[str, Any]:
    """Per-state relative error max_k |tau - tau_ref| / max_k |tau_ref| and its statistics."""
    tau, tau_ref = np.atleast_2d(tau), np.atleast_2d(tau_ref)
    scale = np.maximum(np.abs(tau_ref).max(axis=1), np.finfo(float).tiny)
    rel = np.abs(tau - tau_ref).max(axis=1) / scale
    componentwise = np.abs(tau - tau_ref) / np.maximum(np.abs(tau_ref), np.finfo(float).tiny)
    worst = int(np.argmax(rel))
    return {
        "states": int(len(rel)),
        "max_rel": float(rel.max()),
        "median_rel": float(np.median(rel)),
        "worst_state": worst,
        "worst_tau_ref": tau_ref[worst].tolist(),
        "max_abs": float(np.abs(tau - tau_ref).max()),
        "max_componentwise_rel": float(componentwise.max()),
        "per_state_rel": rel.tolist(),
    }


def read_csv(path) -> tuple[list[str], np.ndarray]:
    """Header and data of the example's CSV."""
    with open(path) as stream:
        header = stream.readline().strip().split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def compare_trajectories(csv_data: np.ndarray, t: np.ndarray, x: np.ndarray) -> dict[str, Any]:
    """Differences between the example's CSV rows and a Python trajectory (t, x)."""
    n = min(len(csv_data), len(t))
    nx = x.shape[1]
    c_t, c_x = csv_data[:n, 0], csv_data[:n, 1:1 + nx]
    diff = np.abs(c_x - x[:n])
    theta_hat = slice(V.stop, None)        # the exported loop's x = [eta; v; theta_hat]
    theta_scale = np.maximum(np.abs(x[:n, theta_hat]).max(axis=0), 1e-300)
    return {
        "rows_compared": int(n),
        "rows_csv": int(len(csv_data)),
        "rows_python": int(len(t)),
        "max_abs_time": float(np.abs(c_t - t[:n]).max()),
        "max_abs_position": float(diff[:, :3].max()),
        "max_abs_angle": float(diff[:, 3:6].max()),
        "max_abs_velocity": float(diff[:, V].max()),
        "max_rel_theta_hat": float((diff[:, theta_hat] / theta_scale).max()) if nx > V.stop else 0.0,
        "max_abs_state": float(diff.max()),
    }


def python_trajectory(system, cache_dir=None):
    """The Python runner's trajectory with RK4 at ``simulation.step`` (what the example integrates)."""
    from ..simulation import Simulator
    from ..system import build

    cfg = system.config
    if cfg.simulation.integrator != "rk4":
        data = cfg.model_dump()
        data["simulation"]["integrator"] = "rk4"
        system = build(data)
    return Simulator(system, cache_dir=cache_dir, progress=False).run()
