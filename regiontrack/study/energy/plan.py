"""The energy study's plan: tasks, controllers and their configs, the list of runs (:class:`Job`)."""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..variants import (
    current_section,
    far_field_stiffness,
    position_region,
    region_size,
    scaling_diagonal,
    with_region_size,
)

__all__ = ["ROOT", "TASKS", "STEADY_FROM", "WIDTH_FRACTION", "SCHEDULES", "QUICK_SCHEDULES", "SLIDING_MODE",
           "STEP_CHECK", "CONTROLLERS", "LABELS", "POINT_LIKE", "Plan", "FULL", "QUICK", "variant_label",
           "load_base", "schedule_widths", "run_config", "Job", "plan_jobs"]

ROOT = Path(__file__).resolve().parents[3]
TASKS = {"cube": "configs/cube_ocean.yaml", "pipe": "configs/pipe_ocean.yaml"}
STEADY_FROM = 20.0   # s: after the approach transient
WIDTH_FRACTION = 1 / 3
#: (Kv_in / Kv, layer side) of the scheduled law.  The paper's law parks the vehicle on the
#: boundary, where an inside layer has w = 1 (no change): one inside variant shows it.
SCHEDULES = ((0.0, "inside"), (0.0, "outside"), (0.1, "outside"), (0.3, "outside"))
QUICK_SCHEDULES = ((0.0, "inside"), (0.0, "outside"))

#: Switching terms of the sliding-mode baselines (translational DOF, rotational DOF).  K (smc) and
#: k1 (stsmc) dominate the current's force error: drag at the relative velocity, about
#: 25 * 0.3 + 94 * 0.3^2 = 16 N at 0.3 m/s; k2 follows Levant's rule k2 ~ 1.1 L, k1 ~ 1.5 sqrt(L) m
#: for a disturbance rate L m (N/s) of about 40 N/s.  Layers: time constants many 1 ms steps long
#: (see the report's step check).  Kv as for the other laws (the config's).
SLIDING_MODE: dict[str, dict[str, Any]] = {
    "smc": {"gain": [40, 40, 40, 2, 2, 2], "layer": [0.05, 0.05, 0.05, 0.05, 0.05, 0.05]},
    "stsmc": {"gain": [60, 60, 60, 2, 2, 2], "integral_gain": [40, 40, 40, 1, 1, 1],
              "layer": [0.01, 0.01, 0.01, 0.01, 0.01, 0.01]},
}
#: the step check: the sliding-mode runs again at h/2, and with 10x and 500x thinner layers at h and
#: h/2 (the thinnest is not resolved by 1 ms steps: it shows what an unresolved switching term does)
STEP_CHECK: dict[str, Any] = {"speed": 0.3, "seed": 0, "thin_factors": (0.1, 0.002)}

CONTROLLERS = ("region", "scheduled", "point", "pd", "smc", "stsmc")
LABELS = {"region": "region (paper)", "point": "point (adaptive)", "pd": "PD + g", "smc": "SMC (boundary layer)",
          "stsmc": "STSMC (super-twisting)"}
POINT_LIKE = ("point", "pd", "smc", "stsmc")   # do not depend on the region size b


@dataclass
class Plan:
    speeds: list[float]
    seeds: int
    size_fractions: list[float]          # b / (task size)
    schedules: list[tuple[float, str]]   # (Kv_in / Kv, layer)
    step_check: bool = True
    tasks: dict[str, str] = field(default_factory=lambda: dict(TASKS))


FULL = Plan(speeds=[0.0, 0.1, 0.2, 0.3], seeds=3, size_fractions=[1 / 3, 1.0], schedules=list(SCHEDULES))
QUICK = Plan(speeds=[0.0, 0.3], seeds=2, size_fractions=[1.0], schedules=list(QUICK_SCHEDULES))


def variant_label(controller: str, q: float | None = None, layer: str = "") -> str:
    if controller == "scheduled":
        return f"scheduled Kv_in = {q:g} Kv, layer {layer}"
    return LABELS[controller]


def load_base(path) -> dict:
    import regiontrack as rt

    return copy.deepcopy(rt.load_config(path).model_dump())


def schedule_widths(base: dict, size: float) -> list[float]:
    """Blend width per region entry: WIDTH_FRACTION of its smallest world half-width over the run."""
    t = np.linspace(0.0, float(base["simulation"]["duration"]), 201)
    S = scaling_diagonal(base, t)
    index = {c: i for i, c in enumerate(["x", "y", "z", "phi", "theta", "psi"])}
    position = position_region(base)
    widths = []
    for r in base["regions"]:
        if r is position:
            coords = r.get("coordinates") or ["x", "y", "z"]
            half = size
        else:
            coords, half = r["coordinates"], min(r["half_widths"])
        smax = max(float(S[:, index[c]].max()) for c in coords)
        widths.append(WIDTH_FRACTION * half / smax)
    return widths


def run_config(base: dict, controller: str, size: float, speed: float, seed: int, q: float | None = None,
               step: float | None = None, layer_factor: float = 1.0, layer: str = "inside") -> dict:
    """The config of one run (``base`` is the task's resolved config)."""
    cfg = copy.deepcopy(base)
    cfg["plant"]["current"] = current_section(base, speed, seed)
    c = cfg["controller"]
    Kv = np.asarray(c["Kv"], dtype=float)
    if controller in ("region", "scheduled"):
        cfg = with_region_size(cfg, size)
        if controller == "scheduled":
            cfg["controller"]["damping_schedule"] = {"inside": list(q * Kv), "width": schedule_widths(base, size),
                                                     "dead_band": None, "layer": layer}
    elif controller == "point":
        c["type"] = "point"
    elif controller == "pd":
        K = far_field_stiffness(base)
        c.update(type="pd", Kp=list(Kv * c["alpha"] * K), Kd=list(Kv))
    elif controller in ("smc", "stsmc"):
        sm = copy.deepcopy(SLIDING_MODE[controller])
        sm["layer"] = [layer_factor * x for x in sm["layer"]]
        sm.setdefault("integral_gain", None)
        c.update(type=controller, sliding_mode=sm)
    else:
        raise ValueError(controller)
    if step is not None:
        cfg["simulation"]["step"] = step
    cfg["name"] = f"{base['name']}_{controller}"
    return cfg


@dataclass
class Job:
    task: str
    study: str            # sweep | step_check
    controller: str
    q: float              # Kv_in / Kv (scheduled), else nan
    layer: str            # the blend layer's side (scheduled), else ""
    size: float           # the run's own region size (region laws), else the task's
    speed: float
    seed: int
    step: float
    layer_factor: float
    sizes: list[float]
    config: dict
    base: dict
    cache_dir: str


def plan_jobs(plan: Plan, bases: dict[str, dict], cache_dir: str) -> list[Job]:
    jobs = []
    for task, base in bases.items():
        b0 = region_size(base)
        sizes = sorted({round(f * b0, 12) for f in plan.size_fractions})
        h = float(base["simulation"]["step"])

        def add(study, controller, size, speed, seed, q=float("nan"), layer="", step=h, layer_factor=1.0, *,
                task=task, base=base, sizes=sizes, h=h):
            cfg = run_config(base, controller, size, speed, seed, None if math.isnan(q) else q,
                             None if step == h else step, layer_factor, layer or "inside")
            jobs.append(Job(task, study, controller, q, layer, size, speed, seed, step, layer_factor, sizes, cfg,
                            base, cache_dir))

        for speed in plan.speeds:
            for seed in range(plan.seeds if speed > 0 else 1):
                for b in sizes:
                    add("sweep", "region", b, speed, seed)
                    for q, layer in plan.schedules:
                        add("sweep", "scheduled", b, speed, seed, q=q, layer=layer)
                for controller in POINT_LIKE:
                    add("sweep", controller, b0, speed, seed)
        if plan.step_check:
            u, k = STEP_CHECK["speed"], STEP_CHECK["seed"]
            for controller in ("smc", "stsmc"):
                add("step_check", controller, b0, u, k, step=h / 2)
                for thin in STEP_CHECK["thin_factors"]:
                    add("step_check", controller, b0, u, k, layer_factor=thin)
                    add("step_check", controller, b0, u, k, step=h / 2, layer_factor=thin)
    return jobs
