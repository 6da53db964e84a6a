"""The three figures of speed.md, drawn from the saved data (speed.csv / speed.json)."""

from __future__ import annotations

import numpy as np

from .common import LABELS, METHODS
from .report import SpeedData, fmt, regions, steps

TOTAL_NAMES = {"numpy": "NumPy", "vm": "CasADi VM per step", "external": "compiled rk4_step per step",
               "rollout": "compiled rollout (chunks of <= 1000)", "pure_c": "pure C loop",
               "run": "regiontrack run (no plots)"}


def figures(d: SpeedData, out_dir, suffix):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for name, draw in (("per_step", _per_step), ("scaling_regions", _regions), ("scaling_steps", _steps)):
        fig = draw(plt, d)
        fig.tight_layout()
        fig.savefig(out_dir / f"{name}{suffix}.png", dpi=130)
        plt.close(fig)


def _per_step(plt, d):
    """Bar chart of the cost per step by method, both configs."""
    fig, ax = plt.subplots(figsize=(9, 5.2))
    y = np.arange(len(METHODS))
    height = 0.38
    for j, (name, color) in enumerate((("cube", "tab:blue"), ("paper_cube", "tab:orange"))):
        vals = [d.get("per_step", name, k) for k, _, _ in METHODS]
        bars = ax.barh(y + (j - 0.5) * height, vals, height, color=color, label=LABELS[name])
        for b, v in zip(bars, vals):
            ax.text(v * 1.08, b.get_y() + b.get_height() / 2, f"{fmt(v)} us", va="center", fontsize=7)
    ax.set_yticks(y, [lab + ("" if hl else " (extra)") for _, lab, hl in METHODS], fontsize=8)
    ax.invert_yaxis()
    ax.set_xscale("log")
    ax.set_xlim(right=ax.get_xlim()[1] * 6)
    ax.set_xlabel("time per closed-loop RK4 step (us, log scale)")
    ax.set_title("Cost of one RK4 step of the closed loop (median)")
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(axis="x", which="both", alpha=0.3)
    return fig


def _regions(plt, d):
    """Step cost and build time against the number of region functions."""
    rs_all = regions(d)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for kind, marker in (("sphere", "o"), ("box", "s")):
        rs = [r for r in rs_all if r["kind"] == kind]
        kinds = kind + ("es" if kind == "box" else "s")
        nf = [r["nf"] for r in rs]
        axes[0].plot(nf, [r["rollout_us"] for r in rs], marker=marker, label=f"compiled rollout, {kinds}")
        axes[0].plot(nf, [r["numpy_us"] for r in rs], marker=marker, ls="--", label=f"NumPy, {kinds}")
        axes[1].plot(nf, [r["library_s"] for r in rs], marker=marker, label=f"generate + compile + load, {kinds}")
        if all(r["fast_library_s"] is not None for r in rs):
            axes[1].plot(nf, [r["fast_library_s"] for r in rs], marker=marker, ls="--",
                         label=f"the same, --fast-build, {kinds}")
            axes[1].plot(nf, [max(r["cpu"]["hot"] or 0, r["cpu"]["cold"] or 0) for r in rs], marker=marker,
                         ls="-.", label=f"gcc CPU, larger of hot / cold, {kinds}")
        axes[1].plot(nf, [r["build_s"] for r in rs], marker=marker, ls=":", label=f"rt.build, {kinds}")
    axes[0].set_xscale("log")
    axes[0].set_yscale("log")
    axes[0].set_xlabel("number of region functions f_i")
    axes[0].set_ylabel("us per RK4 step")
    axes[0].set_title("Step cost vs region functions")
    axes[1].set_xscale("log")
    axes[1].set_xlabel("number of region functions f_i")
    axes[1].set_ylabel("s")
    axes[1].set_title("Build / compile time vs region functions"
                      + ("" if d.meta["settings"]["region_cold"] else " (hits are cached)"))
    for ax in axes:
        ax.grid(which="both", alpha=0.3)
        ax.legend(fontsize=7)
    return fig


def _steps(plt, d):
    """Total time against the number of steps, and the per-step cost against steps per call."""
    st = steps(d)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for m, totals in st["totals"].items():
        ns = sorted(totals)
        axes[0].plot(ns, [totals[n] for n in ns], marker="o", label=TOTAL_NAMES[m])
    axes[0].set_xscale("log")
    axes[0].set_yscale("log")
    axes[0].set_xlabel("RK4 steps (tuned cube, h = 1 ms)")
    axes[0].set_ylabel("total wall time (s)")
    axes[0].set_title("Total time vs number of steps")
    ks = sorted(st["per_call"])
    axes[1].plot(ks, [st["per_call"][k] for k in ks], marker="o", label="compiled, from Python")
    axes[1].axhline(d.get("per_step", "cube", "pure_c"), color="k", ls="--", label="pure C loop")
    axes[1].set_xscale("log")
    axes[1].set_yscale("log")
    axes[1].set_xlabel("RK4 steps per call into C")
    axes[1].set_ylabel("us per step")
    axes[1].set_title("Per-step cost vs steps per call")
    for ax in axes:
        ax.grid(which="both", alpha=0.3)
        ax.legend(fontsize=7)
    return fig
