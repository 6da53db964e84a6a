"""Shared fixtures: one compiled-C cache for the whole session (content-hashed, so each
config is compiled once), and configs loaded from configs/ as dicts."""

from __future__ import annotations

import copy
import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"


@pytest.fixture(scope="session")
def cache_dir(tmp_path_factory):
    path = Path(os.environ.get("REGIONTRACK_TEST_CACHE") or tmp_path_factory.mktemp("c-cache"))
    os.environ["REGIONTRACK_CACHE"] = str(path)  # subprocesses (CLI tests) share it
    return path


def config_dict(name: str, **simulation) -> dict:
    """configs/<name>.yaml as a resolved dict, with simulation overrides."""
    import regiontrack as rt

    cfg = copy.deepcopy(rt.load_config(CONFIGS / f"{name}.yaml").model_dump())
    cfg["simulation"].update(simulation)
    return cfg


def configured(name: str, **sections) -> dict:
    """configs/<name>.yaml as a dict, each given section merged in (dicts) or replaced."""
    import regiontrack as rt

    cfg = copy.deepcopy(rt.load_config(CONFIGS / f"{name}.yaml").model_dump())
    for key, value in sections.items():
        if isinstance(value, dict) and isinstance(cfg.get(key), dict):
            cfg[key].update(copy.deepcopy(value))
        else:
            cfg[key] = copy.deepcopy(value)
    return cfg


def minimal_config(**overrides) -> dict:
    """A minimal valid config written out by hand (the paper's cube), top-level keys replaced."""
    cfg = {
        "controller": {"Kv": [500, 500, 500, 10, 10, 10], "alpha": 1},
        "reference": {"eta_o": ["5 + sin(0.1*t)", "-2 + cos(0.1*t)", "3 + 0.05*t", 0, 0, 0]},
        "regions": [{"type": "box", "half_widths": [0.3, 0.3, 0.3, 0.05, 0.05, 0.05],
                     "kp": [1000, 1000, 1000, 3000, 3000, 3000]}],
        "initial_state": {"eta": [7, -3, 1, "pi/18", "-pi/18", "pi/12"]},
        "simulation": {"duration": 65},
    }
    cfg.update(copy.deepcopy(overrides))
    return cfg


def lyapunov_derivative(system):
    """(t, x) -> (dV/dt along closed_loop by AD, V_dot_bound, V): the theorem as an identity."""
    import casadi as ca

    t = ca.SX.sym("t")
    x = ca.SX.sym("x", system.nx)
    V, V_bound = system.lyapunov(t, x)
    V_dot = ca.jacobian(V, x) @ system.closed_loop(t, x) + ca.jacobian(V, t)
    return ca.Function("V_dot", [t, x], [V_dot, V_bound, V])
