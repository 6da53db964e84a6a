"""The report of benchmarks/energy.py (the paper-law energy study): tables and figures from the CSV
rows, energy_paper_law.md rendered from templates/energy_paper_law.md.j2 (prose there, numbers here)."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from regiontrack.study import paper_law
from regiontrack.study.variants import GM_FRACTION, GM_TIME_CONSTANT, TOLERANCE

STEADY_FROM = paper_law.STEADY_FROM   # s
TEMPLATES = Path(__file__).resolve().parent / "templates"


FIELDS = ["task", "study", "controller", "size", "delta", "speed", "seed", "remedy", "window", "status",
          "energy_tau2", "energy_thrust15", "time_outside_s", "fraction_outside", "max_excursion", "peak_thrust",
          "peak_tau", "saturated_fraction", "min_clearance_m", "theta_ratio_min", "theta_ratio_max",
          "duration_s", "wall_s"]


def write_csv(path: Path, rows: list[dict]) -> None:
    extra = sorted({k for r in rows for k in r if k.startswith("outside_b")}, key=lambda k: float(k[9:]))
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=FIELDS + extra, extrasaction="ignore", restval="")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})


def select(rows, **criteria):
    out = []
    for r in rows:
        ok = True
        for k, v in criteria.items():
            rv = r[k]
            if isinstance(v, float) and isinstance(rv, float):
                ok &= (math.isnan(v) and math.isnan(rv)) or abs(rv - v) < 1e-12
            else:
                ok &= rv == v
        if ok:
            out.append(r)
    return out


def stat(rows, key):
    values = np.array([r[key] for r in rows], dtype=float)
    if values.size == 0:
        return float("nan"), float("nan")
    return float(values.mean()), float(values.std())


def label(controller, size):
    return {"region": f"region b={size:g}", "point": "point (Slotine-Li)", "pd": "PD + g"}[controller]


def variants_of(rows, task):
    sizes = sorted({r["size"] for r in select(rows, task=task, controller="region", study="sweep")})
    return [("region", s) for s in sizes] + [("point", float("nan")), ("pd", float("nan"))]


def energy_table(rows, task, speeds, window, key) -> list[str]:
    head = "| controller | " + " | ".join(f"U = {u:g} m/s" for u in speeds) + " |"
    lines = [head, "|" + "---|" * (len(speeds) + 1)]
    for controller, size in variants_of(rows, task):
        cells = []
        for u in speeds:
            point = stat(select(rows, task=task, study="sweep", controller="point", speed=u, window=window), key)[0]
            mean, std = stat(select(rows, task=task, study="sweep", controller=controller, size=size, speed=u,
                                    window=window), key)
            ratio = mean / point if point > 0 else float("nan")
            cells.append(f"{mean:.4g} ± {std:.2g} ({ratio:.3f})" if std > 0 else f"{mean:.4g} ({ratio:.3f})")
        lines.append(f"| {label(controller, size)} | " + " | ".join(cells) + " |")
    return lines


def detail_table(rows, task, speed, nominal) -> list[str]:
    lines = ["| controller | ∫τᵀτ run | ∫τᵀτ t≥20 | ∫Σ\\|f\\|^1.5 run | ∫Σ\\|f\\|^1.5 t≥20 | outside run (s) | "
             "outside t≥20 (s) | max excursion t≥20 (m) | peak thrust (N) | peak thrust t≥20 (N) | saturated run | "
             "saturated t≥20 |",
             "|" + "---|" * 12]
    sizes = sorted({r["size"] for r in select(rows, task=task, controller="region", study="sweep")})
    for controller, size in [("region", sizes[0]), ("region", nominal), ("point", float("nan")), ("pd", float("nan"))]:
        run = select(rows, task=task, study="sweep", controller=controller, size=size, speed=speed, window="run")
        steady = select(rows, task=task, study="sweep", controller=controller, size=size, speed=speed,
                        window="steady")
        cells = [stat(run, "energy_tau2")[0], stat(steady, "energy_tau2")[0], stat(run, "energy_thrust15")[0],
                 stat(steady, "energy_thrust15")[0], stat(run, "time_outside_s")[0],
                 stat(steady, "time_outside_s")[0], max(r["max_excursion"] for r in steady),
                 stat(run, "peak_thrust")[0], stat(steady, "peak_thrust")[0],
                 stat(run, "saturated_fraction")[0], stat(steady, "saturated_fraction")[0]]
        fmt = ["{:.4g}"] * 4 + ["{:.3g}"] * 2 + ["{:+.3f}"] + ["{:.3g}"] * 2 + ["{:.1%}"] * 2
        lines.append(f"| {label(controller, size)} | " + " | ".join(f.format(c) for f, c in zip(fmt, cells)) + " |")
    return lines


def outside_table(rows, task, speeds) -> list[str]:
    """Time outside the region of size b (t >= 20 s): the region tracker of that size, and the
    point tracker and PD + g measured against the same region."""
    sizes = sorted({r["size"] for r in select(rows, task=task, controller="region", study="sweep")})
    lines = ["| U (m/s) | controller | " + " | ".join(f"b = {b:g}" for b in sizes) + " |",
             "|" + "---|" * (len(sizes) + 2)]
    for u in speeds:
        cells = []
        for b in sizes:
            cells.append(stat(select(rows, task=task, study="sweep", controller="region", size=b, speed=u,
                                     window="steady"), f"outside_b{b:g}")[0])
        lines.append(f"| {u:g} | region (own b) | " + " | ".join(f"{c:.3g}" for c in cells) + " |")
        for controller in ("point", "pd"):
            sel = select(rows, task=task, study="sweep", controller=controller, speed=u, window="steady")
            cells = [stat(sel, f"outside_b{b:g}")[0] for b in sizes]
            lines.append(f"| {u:g} | {label(controller, 0)} | " + " | ".join(f"{c:.3g}" for c in cells) + " |")
    return lines


def transition_table(rows, task, nominal) -> list[str]:
    """The task region with each boundary transition delta (the sweep's run is the task's own delta)."""
    extra = select(rows, task=task, study="transition", window="steady")
    if not extra:
        return []
    speeds = sorted({r["speed"] for r in extra})
    pool = [r for r in rows if r["task"] == task and r["controller"] == "region" and r["window"] == "steady"
            and r["study"] in ("sweep", "transition") and abs(r["size"] - nominal) < 1e-12]
    deltas = sorted({r["delta"] for r in extra} | {r["delta"] for r in select(pool, study="sweep")})
    lines = ["| δ (mm) | " + " | ".join(f"U = {u:g}: ∫Σ\\|f\\|^1.5 (ratio to point) | outside (s) | peak thrust (N)"
                                        for u in speeds) + " |", "|" + "---|" * (3 * len(speeds) + 1)]
    for delta in deltas:
        cells = []
        for u in speeds:
            sel = [r for r in pool if abs(r["delta"] - delta) < 1e-12 and abs(r["speed"] - u) < 1e-12]
            point = stat(select(rows, task=task, study="sweep", controller="point", speed=u, window="steady"),
                         "energy_thrust15")[0]
            e = stat(sel, "energy_thrust15")[0]
            cells += [f"{e:.4g} ({e / point:.3f})", f"{stat(sel, f'outside_b{nominal:g}')[0]:.3g}",
                      f"{stat(sel, 'peak_thrust')[0]:.3g}"]
        lines.append(f"| {1000 * delta:.3g} | " + " | ".join(cells) + " |")
    return lines


def ablation_table(rows) -> list[str]:
    lines = ["| task | remedy | ∫Σ\\|f\\|^1.5 t≥20 | ∫τᵀτ t≥20 | outside t≥20 (s) | saturated t≥20 | "
             "θ̂/θ min | θ̂/θ max |", "|" + "---|" * 8]
    for r in select(rows, study="ablation", window="steady"):
        lines.append(f"| {r['task']} | {r['remedy']} | {r['energy_thrust15']:.4g} | {r['energy_tau2']:.4g} | "
                     f"{r['time_outside_s']:.3g} | {r['saturated_fraction']:.1%} | {r['theta_ratio_min']:.2f} | "
                     f"{r['theta_ratio_max']:.2f} |")
    return lines


def savings(rows, task, speeds, size, window="steady", key="energy_thrust15"):
    """Per speed: mean of (region(size) / point) over seeds, paired by seed."""
    out = {}
    for u in speeds:
        ratios = []
        for r in select(rows, task=task, study="sweep", controller="region", size=size, speed=u, window=window):
            p = select(rows, task=task, study="sweep", controller="point", speed=u, seed=r["seed"], window=window)
            if p and p[0][key] > 0:
                ratios.append(r[key] / p[0][key])
        out[u] = (float(np.mean(ratios)), float(np.min(ratios)), float(np.max(ratios))) if ratios else None
    return out


def conclusion(rows, tasks, speeds, nominal) -> list[str]:
    """Sentences built from the numbers (no claim is written in advance)."""
    lines = []
    for task in tasks:
        sizes = sorted({r["size"] for r in select(rows, task=task, controller="region", study="sweep")})
        s_nom = savings(rows, task, speeds, nominal[task])
        s_big = savings(rows, task, speeds, sizes[-1])
        s_small = savings(rows, task, speeds, sizes[0])
        s_run = savings(rows, task, speeds, nominal[task], window="run")
        pd = {u: stat(select(rows, task=task, study="sweep", controller="pd", speed=u, window="steady"),
                      "energy_thrust15")[0] / stat(select(rows, task=task, study="sweep", controller="point",
                                                          speed=u, window="steady"), "energy_thrust15")[0]
              for u in speeds}
        def fmt(s):
            return ", ".join(f"{u:g} m/s: {100 * (1 - v[0]):+.1f} %" for u, v in s.items() if v)
        lines.append(f"- **{task}**, thruster-power proxy after the approach (t ≥ 20 s), saving of region tracking "
                     f"over point tracking (positive = region uses less):")
        lines.append(f"  - task region (b = {nominal[task]:g} m): {fmt(s_nom)};")
        if sizes[-1] != nominal[task]:
            lines.append(f"  - largest region (b = {sizes[-1]:g} m): {fmt(s_big)};")
        lines.append(f"  - smallest region (b = {sizes[0]:g} m): {fmt(s_small)};")
        lines.append(f"  - whole run, task region: {fmt(s_run)};")
        lines.append("  - PD + g relative to point tracking (t ≥ 20 s): "
                     + ", ".join(f"{u:g} m/s: {v:.2f}x" for u, v in pd.items()) + ".")
    return lines


def figure_size(rows, tasks, speeds, path: Path, kinds: dict[str, str]) -> None:
    """Energy against region size per current speed; ``kinds``: the position region's type per task."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker  # noqa: F401

    fig, axes = plt.subplots(len(tasks), 3, figsize=(16, 4.2 * len(tasks)), squeeze=False)
    colors = plt.cm.viridis(np.linspace(0, 0.9, len(speeds)))
    for i, task in enumerate(tasks):
        sizes = sorted({r["size"] for r in select(rows, task=task, controller="region", study="sweep")})
        for j, (key, name) in enumerate([("energy_thrust15", "∫ Σ|f|^1.5 dt  (N^1.5 s)"),
                                         ("energy_tau2", "∫ τᵀτ dt  (N² s)")]):
            ax = axes[i, j]
            for u, c in zip(speeds, colors):
                y = [stat(select(rows, task=task, study="sweep", controller="region", size=b, speed=u,
                                 window="steady"), key) for b in sizes]
                ax.errorbar(sizes, [m for m, _ in y], yerr=[s for _, s in y], color=c, marker="o", capsize=2,
                            label=f"region, U = {u:g} m/s")
                p = stat(select(rows, task=task, study="sweep", controller="point", speed=u, window="steady"), key)[0]
                ax.axhline(p, color=c, ls=":", lw=1.2)
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xticks(sizes)
            ax.set_xticklabels([f"{b:g}" for b in sizes])
            ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
            ax.set_xlabel(f"region size b (m) of the {kinds[task]}" if task in kinds else "region size b (m)")
            ax.set_ylabel(name)
            ax.set_title(f"{task}: t ≥ {STEADY_FROM:g} s (dotted: point tracking)")
            ax.grid(True, which="both", alpha=0.3)
            if j == 0:
                ax.legend(fontsize=8)
        ax = axes[i, 2]
        for u, c in zip(speeds, colors):
            ratios = [savings(rows, task, [u], b)[u] for b in sizes]
            mean = [r[0] if r else np.nan for r in ratios]
            low = [r[0] - r[1] if r else np.nan for r in ratios]
            high = [r[2] - r[0] if r else np.nan for r in ratios]
            ax.errorbar(sizes, mean, yerr=[low, high], color=c, marker="o", capsize=2, label=f"U = {u:g} m/s")
        ax.axhline(1.0, color="k", lw=0.8)
        ax.set_xscale("log")
        ax.set_xticks(sizes)
        ax.set_xticklabels([f"{b:g}" for b in sizes])
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xlabel("region size b (m)")
        ax.set_ylabel("region / point, ∫ Σ|f|^1.5 dt (paired by seed)")
        ax.set_title(f"{task}: t ≥ {STEADY_FROM:g} s, ratio to point tracking (bars: min-max over seeds)",
                     fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def figure_current(rows, tasks, speeds, nominal, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(tasks), 3, figsize=(15, 4.2 * len(tasks)), squeeze=False)
    for i, task in enumerate(tasks):
        sizes = sorted({r["size"] for r in select(rows, task=task, controller="region", study="sweep")})
        region_sizes = sorted({sizes[-1], nominal[task], sizes[0]}, reverse=True)
        variants = [("region", b) for b in region_sizes] + [("point", float("nan")), ("pd", float("nan"))]
        styles = ["-o", "-s", "-^", "--d", "-.x"]
        styles = styles[-len(variants):] if len(variants) < 5 else styles
        for j, (key, window, name) in enumerate([("energy_thrust15", "steady", f"∫ Σ|f|^1.5 dt, t ≥ {STEADY_FROM:g} s"),
                                                 ("energy_thrust15", "run", "∫ Σ|f|^1.5 dt, whole run"),
                                                 ("time_outside_s", "steady", f"time outside (s), t ≥ {STEADY_FROM:g} s"
                                                  " (point, PD: task region)")]):
            ax = axes[i, j]
            for (controller, size), style in zip(variants, styles):
                y = [stat(select(rows, task=task, study="sweep", controller=controller, size=size, speed=u,
                                 window=window), key) for u in speeds]
                ax.errorbar(speeds, [m for m, _ in y], yerr=[s for _, s in y], fmt=style, capsize=2,
                            label=label(controller, size))
            ax.set_xlabel("current speed U (m/s)")
            ax.set_title(f"{task}: {name}", fontsize=10)
            ax.grid(True, alpha=0.3)
            if j == 0:
                ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_report(path: Path, rows, tasks, speeds, nominal, seeds, prefix, elapsed, quick, transition_of,
                 ablation: dict) -> None:
    """energy_paper_law.md from the rows (templates/energy_paper_law.md.j2)."""
    import jinja2

    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(TEMPLATES)), undefined=jinja2.StrictUndefined,
                             trim_blocks=True, lstrip_blocks=True, keep_trailing_newline=True)
    env.filters["g"] = lambda x: f"{x:g}"
    per_task = [{"task": task, "own_delta": transition_of[task],
                 "energy_steady": energy_table(rows, task, speeds, "steady", "energy_thrust15"),
                 "tau2_steady": energy_table(rows, task, speeds, "steady", "energy_tau2"),
                 "energy_run": energy_table(rows, task, speeds, "run", "energy_thrust15"),
                 "outside": outside_table(rows, task, speeds),
                 "transition": transition_table(rows, task, nominal[task]),
                 "details": [{"speed": u, "table": detail_table(rows, task, u, nominal[task])} for u in speeds]}
                for task in tasks]
    text = env.get_template("energy_paper_law.md.j2").render(
        quick=quick, runs=len(select(rows, window="run")), elapsed=elapsed, seeds=seeds, prefix=prefix,
        gm_fraction=GM_FRACTION, gm_time_constant=GM_TIME_CONSTANT, tolerance=TOLERANCE, steady_from=STEADY_FROM,
        conclusion=conclusion(rows, tasks, speeds, nominal), tasks=per_task, ablation=ablation,
        ablation_table=ablation_table(rows))
    path.write_text(text)


def read_csv(path: Path) -> list[dict]:
    text = {"task", "study", "controller", "remedy", "window", "status"}
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    out = []
    for row in rows:
        parsed = {}
        for k, v in row.items():
            if k in text:
                parsed[k] = v
            elif k == "seed":
                parsed[k] = int(v)
            else:
                parsed[k] = float(v) if v != "" else float("nan")
        out.append(parsed)
    return out
