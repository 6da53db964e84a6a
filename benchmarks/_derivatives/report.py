"""derivatives.py, report: the tables and figure of derivatives.md, from derivatives.csv and .json only."""

from __future__ import annotations

import math
import pathlib

import numpy as np
from _harness import markdown_table, read_csv, read_json, render
from _harness import sci as fmt

from .setup import CLASSES, CS_STEP, FLOOR, HAND_LABEL, LABELS, QUANTITIES, STEPS, TABLE_STEPS


# =========================================================================== summaries
def aggregate(rows: list[dict]) -> dict:
    """(config, quantity, class, method, step) -> (max error over states, kind)."""
    out: dict = {}
    for r in rows:
        key = (r["config"], r["quantity"], r["state_class"], r["method"], r["step"])
        err, kind = out.get(key, (0.0, "abs"))
        out[key] = (max(err, r["rel_error"]), "rel" if r["error_kind"] == "rel" or kind == "rel" else "abs")
    return out


def aggregate_median(rows: list[dict]) -> dict:
    """(config, quantity, class, method, step) -> (median error over states,)."""
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["config"], r["quantity"], r["state_class"], r["method"], r["step"]), []).append(
            r["rel_error"])
    return {k: (float(np.median(v)),) for k, v in groups.items()}


def _best_step(agg, config, q, cls, method) -> tuple[float, str]:
    candidates = [(agg[(config, q, cls, method, f"{h:.3g}")][0], -h) for h in STEPS
                  if (config, q, cls, method, f"{h:.3g}") in agg]
    if not candidates:
        return math.nan, ""
    err, neg_h = min(candidates)  # ties go to the largest step
    return err, f"{-neg_h:.0e}"


def headline_table(agg, configs: list[str], counts: dict) -> str:
    """Per config x quantity x state class: worst relative error of each method."""
    header = ["config", "quantity", "states", "n", "floor", "AD", "complex step", "hand"] + \
             [f"FD-c h={h:.0e}" for h in TABLE_STEPS] + ["FD-c best (h)", "FD-f best (h)"]
    body = []
    for c in configs:
        for q in QUANTITIES:
            for cls in CLASSES:
                key = lambda m, s="", c=c, q=q, cls=cls: agg.get((c, q, cls, m, s), (math.nan, "rel"))  # noqa: E731
                mark = " †" if key("AD")[1] == "abs" else ""
                best_c, h_c = _best_step(agg, c, q, cls, "FD central")
                best_f, h_f = _best_step(agg, c, q, cls, "FD forward")
                body.append([c, LABELS[q], cls + mark, str(counts[(c, cls)]),
                             fmt(key("1-ulp input sensitivity")[0]), fmt(key("AD")[0]),
                             fmt(key("complex step", f"{CS_STEP:.3g}")[0]), fmt(key("hand")[0])] +
                            [fmt(key("FD central", f"{h:.3g}")[0]) for h in TABLE_STEPS] +
                            [f"{fmt(best_c)} ({h_c})", f"{fmt(best_f)} ({h_f})"])
    return markdown_table(header, body)


def sweep_table(agg, configs: list[str], q: str, method: str) -> str:
    header = ["h"] + [f"{c.replace('paper_', '')} {cls}" for c in configs for cls in CLASSES]
    body = []
    for h in STEPS:
        body.append([f"{h:.0e}"] + [fmt(agg.get((c, q, cls, method, f"{h:.3g}"), (math.nan,))[0])
                                    for c in configs for cls in CLASSES])
    return markdown_table(header, body)


def cost_table(timings: list[dict]) -> str:
    methods = ["AD", "complex step", "hand", "FD central", "FD forward", "mpmath (exact formula)", "mpmath.diff"]
    configs = sorted({r["config"] for r in timings})
    header = ["config", "quantity"] + methods
    body = []
    lookup = {(r["config"], r["quantity"], r["method"]): r["us"] for r in timings}
    for c in configs:
        for q in QUANTITIES:
            body.append([c, LABELS[q]] + [_fmt_us(lookup.get((c, q, m))) for m in methods])
    extra = [f"- {r['config']}: {r['method']}: {_fmt_us(r['us'])} µs" for r in timings if r["quantity"] == "(all)"]
    return markdown_table(header, body) + "\n\n" + "\n".join(extra)


def _fmt_us(x) -> str:
    if x is None:
        return "-"
    return f"{x:.1f}" if x < 1000 else f"{x:,.0f}"


# =========================================================================== figure
def plot_sweep(agg, configs: list[str], path: pathlib.Path) -> None:
    """Error vs step size (log-log): rows = configs, columns = quantities."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = {"inside": "tab:blue", "outside": "tab:orange", "boundary": "tab:red"}
    fig, axes = plt.subplots(len(configs), len(QUANTITIES), figsize=(4.2 * len(QUANTITIES), 3.6 * len(configs)),
                             squeeze=False, sharex=True)
    for r, c in enumerate(configs):
        for k, q in enumerate(QUANTITIES):
            ax = axes[r][k]
            for cls in CLASSES:
                col = colors[cls]
                for method, style, marker in (("FD central", "-", "o"), ("FD forward", "--", "^")):
                    y = [max(agg.get((c, q, cls, method, f"{h:.3g}"), (math.nan,))[0], FLOOR) for h in STEPS]
                    ax.loglog(STEPS, y, style, color=col, marker=marker, ms=3, lw=1.2,
                              label=f"{cls}: {method}")
                for method, style, step, lw in (("complex step", "-.", f"{CS_STEP:.3g}", 1.2), ("AD", ":", "", 2.4)):
                    y = agg.get((c, q, cls, method, step), (math.nan,))[0]
                    ax.axhline(max(y, FLOOR), color=col, ls=style, lw=lw, label=f"{cls}: {method}")
            kind = "abs. error inside" if q == "dxi_dot" else ""
            ax.set_title(f"{c}: {LABELS[q]}" + (f"\n(ref = 0 inside: {kind})" if kind else ""), fontsize=9)
            ax.set_ylim(FLOOR / 3, 1e6)
            ax.grid(True, which="major", alpha=0.3)
            if r == len(configs) - 1:
                ax.set_xlabel("step h")
            if k == 0:
                ax.set_ylabel("max rel. error over states")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=6, fontsize=8, frameon=False)
    fig.suptitle("Derivative error vs finite-difference step (AD dotted, complex step dash-dot; "
                 f"exact zeros drawn at {FLOOR:g})", fontsize=10)
    fig.tight_layout(rect=(0, 0.08, 1, 0.97))
    fig.savefig(path, dpi=130)
    plt.close(fig)



def _worst(entries, cls=None) -> dict:
    out: dict = {}
    for c, k, d in entries:
        if cls is None or k == cls:
            for q, x in d.items():
                out[(c, q)] = max(out.get((c, q), 0.0), x if x is not None else math.nan)
    return out


def report_tables(rows: list[dict], data: dict) -> dict[str, str]:
    """The report's tables (Markdown) from the CSV rows and the JSON data."""
    configs = data["configs"]
    agg, median = aggregate(rows), aggregate_median(rows)
    counts = {(c, cls): n for c, cls, n in data["counts"]}
    gap = _worst(data["gaps"])
    values = data["values"]
    val_rows = []
    for c in configs:
        for cls in CLASSES:
            w = _worst([e for e in values if e[0] == c], cls)
            val_rows.append([c, cls] + [fmt(w.get((c, k))) for k in ("vr", "vr floor", "dxi", "dxi floor", "f",
                                                                      "f floor")])
    tie_rows = [[name, fmt(a), fmt(b), fmt(m)] for name, a, b, m in data["tie"]]
    return {
        "headline": headline_table(agg, configs, counts),
        "vr_central": sweep_table(agg, configs, "vr_dot", "FD central"),
        "vr_central_median": sweep_table(median, configs, "vr_dot", "FD central"),
        "vr_forward": sweep_table(agg, configs, "vr_dot", "FD forward"),
        "dxi_central": sweep_table(agg, configs, "dxi_dot", "FD central"),
        "crossing": markdown_table(["config", "delta (dEtaS distance, + = outside)", "nearest f_i",
                                    "crossing step h (s)"],
                                   [[c, note.replace("delta = ", ""), f"{f:+.1e}", f"{h:.1e}"]
                                    for c, f, h, note in data["crossing"]]),
        "tie": markdown_table(["method", "vs left limit", "vs right limit", "vs mean"], tie_rows) if tie_rows else "",
        "cost": cost_table(data["timings"]),
        "gaps": markdown_table(["config", "quantity", "max gap"],
                               [[c, LABELS[q], fmt(gap[(c, q)])] for c in configs for q in QUANTITIES]),
        "value_agreement": markdown_table(["config", "class", "v_r", "v_r floor", "dXi", "dXi floor", "f", "f floor"],
                                 val_rows),
        "checks": markdown_table(["config", "max |controller vr_dot - AD function|", "hand time law vs parsed config",
                                  "CasADi d/dt, d2/dt2 of eta_o, S vs mpmath (rel)", "hand formula's time law"],
                                 [[c, fmt(a), fmt(b), fmt(d), n] for c, a, b, d, n in data["checks"]]),
    }


def load_data(out: pathlib.Path, stem: str) -> tuple[list[dict], dict]:
    """The rows of ``<stem>.csv`` and the content of ``<stem>.json``."""
    numeric = ("rel_error", "abs_error", "ref_norm", "t", "f_max", "f_near", "h_cross")
    return read_csv(out / f"{stem}.csv", numeric), read_json(out / f"{stem}.json")


def render_report(rows: list[dict], data: dict, stem: str) -> str:
    """The Markdown report from the saved data (nothing else)."""
    return render("derivatives.md.j2", {
        "d": data, "stem": stem, "tables": report_tables(rows, data),
        "hand_labels": "; ".join(f"{LABELS[q]}: {HAND_LABEL[q]}" for q in QUANTITIES)})


def write_report(out: pathlib.Path, stem: str) -> str:
    """``<stem>.md`` and ``<stem>_step_sweep.png`` from ``<stem>.csv`` and ``<stem>.json``."""
    rows, data = load_data(out, stem)
    plot_sweep(aggregate(rows), data["configs"], out / f"{stem}_step_sweep.png")
    report = render_report(rows, data, stem)
    (out / f"{stem}.md").write_text(report)
    return report


