"""The energy study's data: the CSV rows, and the aggregates the report and figures show."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from .plan import LABELS, POINT_LIKE, SLIDING_MODE, STEP_CHECK, variant_label

__all__ = ["write_csv", "read_csv", "select", "mean_std", "variants", "runs_of", "pareto_mask", "summarise",
           "answer", "step_check_summary", "sliding_mode_table", "write_summary_json"]

def write_csv(path: Path, rows: list[dict]) -> None:
    keys = list(rows[0])
    for r in rows:
        keys += [k for k in r if k not in keys]
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=keys, restval="")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: (f"{v:.9g}" if isinstance(v, float) else v) for k, v in row.items()})


def read_csv(path: Path) -> list[dict]:
    text = {"task", "study", "controller", "layer", "window", "status"}
    with open(path, newline="") as fh:
        return [{k: (v if k in text else int(v) if k == "seed" else float(v) if v != "" else float("nan"))
                 for k, v in row.items()} for row in csv.DictReader(fh)]


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or abs(a - b) <= 1e-9 * max(1.0, abs(b))
    return a == b


def select(rows, **criteria) -> list[dict]:
    return [r for r in rows if all(_same(r[k], v) for k, v in criteria.items())]


def mean_std(values) -> dict:
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        return {"mean": float("nan"), "std": float("nan"), "n": 0}
    return {"mean": float(x.mean()), "std": float(x.std(ddof=1)) if x.size > 1 else 0.0, "n": int(x.size)}


# ----------------------------------------------------------------------------- aggregation
def variants(rows, task) -> list[tuple[str, float, str]]:
    """(controller, q, layer) of every variant in the rows, in report order."""
    sched = sorted({(r["q"], r["layer"]) for r in select(rows, task=task, controller="scheduled")},
                   key=lambda x: (x[1] != "inside", x[0]))
    nan = float("nan")
    return ([("region", nan, "")] + [("scheduled", q, layer) for q, layer in sched]
            + [(c, nan, "") for c in POINT_LIKE])


def runs_of(rows, task, controller, q, b, speed, window="steady", layer=""):
    """The sweep rows of one variant at region size b, sorted by seed."""
    crit = dict(task=task, study="sweep", controller=controller, speed=speed, window=window)
    if controller == "scheduled":
        crit.update(q=q, layer=layer)
    if controller in ("region", "scheduled"):
        crit["size"] = b
    return sorted(select(rows, **crit), key=lambda r: r["seed"])


def pareto_mask(points: np.ndarray) -> np.ndarray:
    """True for the rows of ``points`` (all objectives minimised) no other row dominates."""
    n = len(points)
    keep = np.ones(n, dtype=bool)
    for i in range(n):
        for j in range(n):
            if i != j and np.all(points[j] <= points[i]) and np.any(points[j] < points[i]):
                keep[i] = False
                break
    return keep


def summarise(rows, plan_speeds, tasks) -> dict:
    """Everything the report and figures show, from the CSV rows."""
    sweep = [r for r in rows if r["study"] == "sweep"]
    out = {"tasks": {}, "speeds": plan_speeds}
    for task in tasks:
        t_rows = select(sweep, task=task)
        if not t_rows:
            continue
        sizes = sorted({r["size"] for r in select(t_rows, controller="region")})
        b0 = max(sizes)
        entries = []
        for controller, q, layer in variants(t_rows, task):
            for b in sizes:
                for u in plan_speeds:
                    steady = runs_of(t_rows, task, controller, q, b, u, layer=layer)
                    run = runs_of(t_rows, task, controller, q, b, u, "run", layer=layer)
                    if not steady:
                        continue
                    point = {r["seed"]: r["energy_thrust15"]
                             for r in runs_of(t_rows, task, "point", float("nan"), b, u)}
                    ratio = [r["energy_thrust15"] / point[r["seed"]] for r in steady if r["seed"] in point]
                    entries.append({
                        "controller": controller, "q": q, "layer": layer,
                        "label": variant_label(controller, q, layer), "size": b,
                        "speed": u, "seeds": [r["seed"] for r in steady],
                        "energy": mean_std([r["energy_thrust15"] for r in steady]),
                        # paired by seed: the current's direction changes the absolute energy a lot
                        "energy_ratio": mean_std(ratio),
                        "abs_tau": mean_std([r["energy_abs_tau"] for r in steady]),
                        "tau2": mean_std([r["energy_tau2"] for r in steady]),
                        "energy_run": mean_std([r["energy_thrust15"] for r in run]),
                        "outside": mean_std([r[f"outside_b{b:g}"] for r in steady]),
                        "excursion": mean_std([r[f"excursion_b{b:g}"] for r in steady]),
                        "entry": mean_std([r[f"entry_b{b:g}"] for r in run]),
                        "peak_thrust": mean_std([r["peak_thrust"] for r in steady]),
                        "blend": mean_std([r.get("blend_mean", float("nan")) for r in steady]),
                        "saturated_run": mean_std([r["saturated_fraction"] for r in run]),
                        "status": sorted({r["status"] for r in steady + run}),
                    })
        for u in plan_speeds:
            for b in sizes:
                group = [e for e in entries if e["speed"] == u and e["size"] == b]
                pts = np.array([[e["energy_ratio"]["mean"], e["outside"]["mean"], max(e["excursion"]["mean"], 0.0)]
                                for e in group])
                for e, on in zip(group, pareto_mask(pts)):
                    e["pareto"] = bool(on)
        savings = []
        regions = [v for v in variants(t_rows, task) if v[0] in ("region", "scheduled")]
        for controller, q, layer in regions:
            for baseline in POINT_LIKE:
                for b in sizes:
                    for u in plan_speeds:
                        a = {r["seed"]: r for r in runs_of(t_rows, task, controller, q, b, u, layer=layer)}
                        z = {r["seed"]: r for r in runs_of(t_rows, task, baseline, float("nan"), b, u)}
                        seeds = sorted(set(a) & set(z))
                        if not seeds:
                            continue
                        s_e = [100 * (1 - a[k]["energy_thrust15"] / z[k]["energy_thrust15"]) for k in seeds]
                        s_t = [100 * (1 - a[k]["energy_abs_tau"] / z[k]["energy_abs_tau"]) for k in seeds]
                        d_out = [a[k][f"outside_b{b:g}"] - z[k][f"outside_b{b:g}"] for k in seeds]
                        d_exc = [a[k][f"excursion_b{b:g}"] - z[k][f"excursion_b{b:g}"] for k in seeds]
                        savings.append({"controller": controller, "q": q, "layer": layer,
                                        "label": variant_label(controller, q, layer),
                                        "baseline": baseline, "baseline_label": LABELS[baseline], "size": b,
                                        "speed": u, "saving_power": mean_std(s_e), "saving_abs_tau": mean_std(s_t),
                                        "delta_outside": mean_std(d_out), "delta_excursion": mean_std(d_exc)})
        labels = [variant_label(*v) for v in variants(t_rows, task)]
        out["tasks"][task] = {"sizes": sizes, "task_size": b0, "entries": entries, "savings": savings,
                              "labels": labels, "region_labels": [variant_label(*v) for v in regions],
                              "answer": answer(savings, entries, b0, plan_speeds)}
    out["step_check"] = step_check_summary(rows)
    return out


def answer(savings, entries, b0, speeds) -> dict:
    """Per baseline: the paper law's and the best scheduled variant's (largest mean saving over U > 0)
    paired saving at the task size and the strongest current, and their range over U > 0."""
    result = {}
    moving = [u for u in speeds if u > 0] or speeds
    u_max = max(speeds)
    for family, baselines in (("smooth", ["point"]), ("sliding", ["smc", "stsmc"]), ("pd", ["pd"])):
        fam = {}
        for baseline in baselines:
            at = [s for s in savings if s["baseline"] == baseline and s["size"] == b0]
            paper = [s for s in at if s["controller"] == "region"]
            sched = [s for s in at if s["controller"] == "scheduled"]
            best = None
            if sched:
                by_label: dict[str, list[float]] = {}
                for sv in sched:
                    if sv["speed"] in moving:
                        by_label.setdefault(sv["label"], []).append(sv["saving_power"]["mean"])
                best = max(by_label, key=lambda k: np.mean(by_label[k]))

            def pick(rows, label=None):
                rows = [sv for sv in rows if label is None or sv["label"] == label]
                at_max = next((sv for sv in rows if sv["speed"] == u_max), None)
                values = [sv["saving_power"]["mean"] for sv in rows if sv["speed"] in moving]
                return {"at_max": at_max, "min": float(min(values)) if values else float("nan"),
                        "max": float(max(values)) if values else float("nan")}

            fam[baseline] = {"paper": pick(paper), "best": best,
                             "scheduled": pick(sched, best) if best is not None else None}
        result[family] = fam
    return result


def step_check_summary(rows) -> list[dict]:
    checks = [r for r in rows if r["study"] == "step_check" and r["window"] == "steady"]
    out = []
    for task in sorted({r["task"] for r in checks}):
        for controller in ("smc", "stsmc"):
            ref = [r for r in rows if r["study"] == "sweep" and r["window"] == "steady" and r["task"] == task
                   and r["controller"] == controller and _same(r["speed"], STEP_CHECK["speed"])
                   and r["seed"] == STEP_CHECK["seed"]]
            if not ref:
                continue
            ref = ref[0]
            b = ref["size"]
            variants_ = [ref] + sorted([r for r in checks if r["task"] == task and r["controller"] == controller],
                                       key=lambda r: (-r["layer_factor"], -r["step"]))
            for r in variants_:
                out.append({"task": task, "controller": controller, "step_ms": 1000 * r["step"],
                            "layer_factor": r["layer_factor"],
                            "layer": [x * r["layer_factor"] for x in SLIDING_MODE[controller]["layer"]][0],
                            "energy": r["energy_thrust15"], "abs_tau": r["energy_abs_tau"],
                            "outside": r[f"outside_b{b:g}"], "peak_thrust": r["peak_thrust"],
                            "status": r["status"]})
    return out


def sliding_mode_table(bases: dict[str, dict]) -> list[dict]:
    """Gains and linearised layer time constants of the sliding-mode baselines per task."""
    from regiontrack.sliding_mode import layer_time_constants

    out = []
    for task, base in bases.items():
        p = base["vehicle"]["parameters"]
        mass = [p["m_T"]] * 3 + [p["I_T"]] * 3
        for kind, sm in SLIDING_MODE.items():
            tc = layer_time_constants(kind, mass, base["controller"]["Kv"], sm["gain"], sm["layer"],
                                      sm.get("integral_gain"))
            out.append({"task": task, "kind": kind, "label": LABELS[kind], "gain": sm["gain"],
                        "integral_gain": sm.get("integral_gain"), "layer": sm["layer"],
                        "Kv": base["controller"]["Kv"],
                        "time_constants_ms": {k: [float(round(1000 * x, 1)) for x in v] for k, v in tc.items()},
                        "min_steps": float(min(min(v) for v in tc.values()) / base["simulation"]["step"])})
    return out


def write_summary_json(path: Path, data: dict) -> None:
    """Strict JSON (``experiment.strict_json``: NaN and infinities as null, listed under ``non_finite``)."""
    from ...experiment import strict_json, write_text_atomically

    plain = json.loads(json.dumps(data, default=_json_default))   # NumPy scalars and arrays -> Python
    write_text_atomically(path, strict_json(plain) + "\n")


def _json_default(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(type(x))
