"""speed.md and the README's speed block, rendered from speed.csv and speed.json only
(``templates/speed.md.j2``, ``templates/speed_readme.md.j2``).

:func:`load` reads the saved data; :func:`context` derives what the sentences quote (ratios,
verdicts, fits) from it; :func:`render_report` and :func:`render_readme` fill the templates.
"""

from __future__ import annotations

import csv
from pathlib import Path

from _harness import read_json, render

from .common import CONFIGS, LABELS, METHODS, TARGETS

NUMERIC = ("median", "min", "max")
TOTAL_METHODS = ("numpy", "vm", "external", "rollout", "pure_c", "run")


class SpeedData:
    """The rows of speed.csv (one measurement each) and the facts of speed.json."""

    def __init__(self, rows: list[dict], meta: dict):
        self.rows, self.meta = rows, meta
        self._index = {(r["section"], r["config"], r["item"]): r for r in rows if r["item"] not in _MULTI}

    def get(self, section, config, item, column="median"):
        """A median (or ``column``) of one measurement, or None where the run did not make it."""
        row = self._index.get((section, config, item))
        return None if row is None else row[column]

    def min(self, section, config, item):
        return self.get(section, config, item, "min")


_MULTI = {f"total_{m}" for m in TOTAL_METHODS}     # one row per n


def load(out: Path, stem: str) -> SpeedData:
    with open(out / f"{stem}.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        for key in NUMERIC:
            r[key] = float(r[key])
    return SpeedData(rows, read_json(out / f"{stem}.json"))


def fmt(v, digits=3):
    """A measured number with about three significant digits."""
    if v is None:
        return "-"
    if v == 0:
        return "0"
    a = abs(v)
    if a >= 1000:
        return f"{v:,.0f}"
    if a >= 100:
        return f"{v:.0f}"
    if a >= 10:
        return f"{v:.1f}"
    if a >= 1:
        return f"{v:.2f}"
    return f"{v:.{digits}g}"


def fmt_s(v):
    """Seconds in us, ms or s."""
    if v is None:
        return "-"
    if v < 1e-3:
        return f"{v * 1e6:.1f} us"
    if v < 1:
        return f"{v * 1e3:.2f} ms"
    return f"{v:.2f} s"


def plural(kind, n):
    return kind if n == 1 else {"box": "boxes", "sphere": "spheres"}[kind]


def targets(d: SpeedData) -> dict:
    """The four targets of the per-step and compile sections: values per config and verdicts."""
    R = d.get
    t = {"roll_c": {n: R("per_step", n, "rollout") / R("per_step", n, "pure_c") for n in CONFIGS},
         "speed": {n: R("per_step", n, "numpy") / R("per_step", n, "rollout") for n in CONFIGS},
         "cold": {n: R("compile", n, "cold_total") for n in CONFIGS},
         "cold_generate": {n: R("compile", n, "cold_generate") for n in CONFIGS},
         "cached": {n: R("compile", n, "fresh_library") for n in CONFIGS},
         "cached_same": {n: R("compile", n, "cached_total") for n in CONFIGS},
         "min_roll_c": {n: d.min("per_step", n, "rollout") / d.min("per_step", n, "pure_c") for n in CONFIGS},
         "min_speed": {n: d.min("per_step", n, "numpy") / d.min("per_step", n, "rollout") for n in CONFIGS}}
    t["verdicts"] = {"rollout": all(v <= TARGETS["rollout_vs_c"] for v in t["roll_c"].values()),
                     "numpy": all(v >= TARGETS["speedup_vs_numpy"] for v in t["speed"].values()),
                     "cold": all(v < TARGETS["cold_build_s"] for v in t["cold"].values()),
                     "cached": all(v < TARGETS["cached_build_s"] for v in t["cached"].values())}
    t["slowest_numpy"] = min(t["speed"], key=t["speed"].get)
    t["marginal"] = [n for n in CONFIGS if t["min_speed"][n] < TARGETS["speedup_vs_numpy"]
                     or t["speed"][n] < 1.1 * TARGETS["speedup_vs_numpy"]]
    t["worst_cold"] = max(t["cold"], key=t["cold"].get)
    t["worst_cached"] = max(t["cached"], key=t["cached"].get)
    return t


def regions(d: SpeedData) -> list[dict]:
    """One entry per region-scaling row: the timings of speed.csv with the sizes of speed.json."""
    out = []
    for tag, facts in d.meta["regions"].items():
        r = dict(facts)
        for key, item in (("rollout_us", "rollout"), ("numpy_us", "numpy"), ("build_s", "build"),
                          ("library_s", "library"), ("gcc_s", "gcc"), ("check", "check"),
                          ("fast_library_s", "fast_library"), ("rollout_fast_us", "rollout_fast")):
            r[key] = d.get("regions", tag, item)
        r["cpu"] = {part: d.get("regions", tag, f"cpu_{part}") for part in ("hot", "cold", "fast_hot", "fast_cold")}
        out.append(r)
    return out


def region_fits(rs: list[dict]) -> dict:
    """What the scaling paragraph quotes: cost per SX instruction at the two ends, and per kind the
    step cost, NumPy cost and instructions per added region function, and where the build passes 2 s."""
    fits: dict = {"kinds": []}
    if len(rs) >= 2:
        lo, hi = min(rs, key=lambda r: r["instructions"]), max(rs, key=lambda r: r["instructions"])
        fits.update(lo=lo, hi=hi, per_instr=[r["rollout_us"] * 1e3 / (4 * r["instructions"]) for r in (lo, hi)])
    for kind in ("sphere", "box"):
        of_kind = sorted((r for r in rs if r["kind"] == kind), key=lambda r: r["nf"])
        if len(of_kind) < 2:
            continue
        a, b = of_kind[0], of_kind[-1]
        dn = b["nf"] - a["nf"]
        fits["kinds"].append({
            "kind": kind, "a": a, "b": b, "step_ns": (b["rollout_us"] - a["rollout_us"]) / dn * 1e3,
            "np_us": (b["numpy_us"] - a["numpy_us"]) / dn, "instr": (b["instructions"] - a["instructions"]) / dn,
            "over": [r for r in of_kind if r["library_s"] >= TARGETS["cold_build_s"] and not r["cache_hit"]]})
    boxes = sorted((r for r in rs if r["kind"] == "box"), key=lambda r: r["n"])
    fits["split_build"] = (boxes[-1] if boxes and not boxes[-1]["cache_hit"] and boxes[-1]["cpu"]["hot"] is not None
                           and boxes[-1]["cpu"]["cold"] is not None else None)
    return fits


def steps(d: SpeedData) -> dict:
    """Per-step cost against steps per call, total time against n, and the linear fit of a whole run."""
    per_call, totals = {}, {m: {} for m in TOTAL_METHODS}
    for r in d.rows:
        if r["section"] != "steps":
            continue
        if r["item"].startswith("per_call_"):
            per_call[int(r["item"][len("per_call_"):])] = r["median"]
        else:
            totals[r["item"][len("total_"):]][int(r["n"])] = r["median"]
    out = {"per_call": per_call, "totals": totals, "ns": sorted({n for t in totals.values() for n in t})}
    run = totals["run"]
    if len(run) >= 2:
        ns = sorted(run)
        slope = (run[ns[-1]] - run[ns[0]]) / (ns[-1] - ns[0])
        out.update(run_slope=slope, run_fixed=run[ns[0]] - slope * ns[0])
    return out


def context(d: SpeedData, stem: str) -> dict:
    rs = regions(d)
    return {"m": d.meta, "s": d.meta["settings"], "R": d.get, "Rmin": d.min, "suffix": stem[len("speed"):],
            "configs": list(CONFIGS), "labels": LABELS, "methods": METHODS, "T": TARGETS, "t": targets(d),
            "regions": rs, "fits": region_fits(rs), "steps": steps(d), "plural": plural}


def tolerance(x: float) -> str:
    """1e-08 as 1e-8."""
    return f"{x:.0e}".replace("e-0", "e-").replace("e+0", "e+")


def integrator_short(info: dict) -> str:
    return {"rk4": "RK4", "cvodes": "CVODES", "auto": "auto", "dop853": "DOP853"}[info["integrator"]]


def integrator_label(info: dict) -> str:
    """The integrator of a run as the end-to-end table names it."""
    if info["integrator"] == "rk4":
        return f"RK4 {1e-3 / info['step']:g} kHz"
    return {"cvodes": "CVODES (stiff BDF)", "auto": "auto (DOP853, then CVODES BDF once stiff)",
            "dop853": "DOP853"}[info["integrator"]]


def integrator_method(info: dict) -> str:
    """What the stiff run's integrator does, with the tolerances it ran at."""
    tol = (f"rtol = atol = {tolerance(info['rtol'])}" if info["rtol"] == info["atol"]
           else f"rtol = {tolerance(info['rtol'])}, atol = {tolerance(info['atol'])}")
    return {"cvodes": f"CVODES (BDF, Newton with the compiled Jacobian, {tol})",
            "auto": f"`auto` (the compiled DOP853 through the oscillatory start, then CVODES BDF with the compiled "
                    f"Jacobian once stiff, {tol})",
            "dop853": f"the compiled DOP853 ({tol})", "rk4": "RK4"}[info["integrator"]]


FILTERS = {"fmt": fmt, "fmt_s": fmt_s, "integrator_label": integrator_label, "integrator_short": integrator_short,
           "integrator_method": integrator_method}


def render_report(d: SpeedData, stem: str) -> str:
    return render("speed.md.j2", context(d, stem), filters=FILTERS)


def render_readme(d: SpeedData, stem: str) -> str:
    return render("speed_readme.md.j2", context(d, stem), filters=FILTERS)
