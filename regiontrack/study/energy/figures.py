"""The energy study's figures: the Pareto fronts and the paired savings."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .plan import LABELS

__all__ = ["figure_pareto", "figure_savings"]

COLORS = {"region": "tab:blue", "scheduled": "tab:green", "point": "tab:orange", "pd": "tab:gray",
          "smc": "tab:red", "stsmc": "tab:purple"}
MARKERS = {"region": "o", "scheduled": "s", "point": "^", "pd": "v", "smc": "D", "stsmc": "P"}


def figure_pareto(summary, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = list(summary["tasks"])
    u = max(summary["speeds"])
    fig, axes = plt.subplots(len(tasks), 2, figsize=(11, 4.2 * len(tasks)), squeeze=False)
    for row, task in zip(axes, tasks):
        data = summary["tasks"][task]
        group = [e for e in data["entries"] if e["speed"] == u and e["size"] == data["task_size"]]
        for ax, key, xlabel in ((row[0], "outside", "time outside the region, t ≥ 20 s (s)"),
                                (row[1], "excursion", "max excursion past the boundary, t ≥ 20 s (m)")):
            for k, e in enumerate(group):
                x, y = e[key]["mean"], e["energy_ratio"]["mean"]
                color: Any = COLORS[e["controller"]]
                if e["controller"] == "scheduled":   # one shade per scheduled variant
                    color = matplotlib.colormaps["Greens"](0.45 + 0.5 * k / max(len(group), 1))
                marker = "X" if e.get("layer") == "outside" else MARKERS[e["controller"]]
                ax.errorbar(x, y, xerr=e[key]["std"], yerr=e["energy_ratio"]["std"], fmt=marker, color=color,
                            ms=8, capsize=3, mfc=color if e["pareto"] else "white", label=e["label"])
            ax.set_xlabel(xlabel)
            ax.set_ylabel("energy / adaptive point tracking's (paired by seed)")
            ax.set_title(f"{task}, U = {u:g} m/s, b = {data['task_size']:g} (filled: on the Pareto front)")
            ax.grid(alpha=0.3)
        row[0].legend(fontsize=7, loc="best")
    fig.tight_layout()
    _save(fig, path)


def figure_savings(summary, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = list(summary["tasks"])
    fig, axes = plt.subplots(len(tasks), 3, figsize=(14, 3.8 * len(tasks)), squeeze=False, sharey="row")
    for row, task in zip(axes, tasks):
        data = summary["tasks"][task]
        for ax, baseline in zip(row, ("point", "smc", "stsmc")):
            rows = [s for s in data["savings"] if s["baseline"] == baseline and s["size"] == data["task_size"]]
            labels = list(dict.fromkeys(s["label"] for s in rows))
            for k, label in enumerate(labels):
                mine = sorted([s for s in rows if s["label"] == label], key=lambda s: s["speed"])
                c = mine[0]["controller"]
                color = COLORS[c] if c != "scheduled" else matplotlib.colormaps["Greens"](0.45 + 0.5 * k / len(labels))
                ax.errorbar([s["speed"] for s in mine], [s["saving_power"]["mean"] for s in mine],
                            yerr=[s["saving_power"]["std"] for s in mine], color=color, capsize=3, label=label,
                            marker="X" if mine[0].get("layer") == "outside" else MARKERS[c],
                            zorder=3 if c == "region" else 2, ls="--" if c == "region" else "-")
            ax.axhline(0, color="k", lw=0.8)
            ax.set_xlabel("current speed U (m/s)")
            ax.set_title(f"{task}: saving vs {LABELS[baseline]}")
            ax.grid(alpha=0.3)
        row[0].set_ylabel("thruster-power saving, t ≥ 20 s (%)")
        row[0].legend(fontsize=7)
    fig.tight_layout()
    _save(fig, path)


def _save(fig, path: Path) -> None:
    import matplotlib.pyplot as plt

    from ...atomic import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
