"""summary.md (a jinja2 template filled from the rows) and the sweep's figures.

- ``success_by_axis.png``: success rate and median settle time against every swept scalar (binned when
  it takes many values);
- ``settle_times.png``: distribution of the settle time of the successful runs;
- ``reproduce/run-NNNNNN.yaml``: the full config of each of the worst runs, for ``regiontrack run``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import yaml

from ..atomic import atomic_path, write_text_atomically

__all__ = ["write_summary", "success_mask", "worst_runs"]

SETTLE = "all_inside.settle_s"
N_WORST = 5


def success_mask(frame):
    """Completed and inside every region function from the settle time to the end."""
    settle = frame[SETTLE] if SETTLE in frame else np.nan
    return (frame["status"] == "completed") & np.isfinite(np.asarray(settle, dtype=float))


def _position_error(frame):
    cols = [f"final_error.{c}" for c in "xyz"]
    if not all(c in frame for c in cols):
        return np.full(len(frame), np.nan)
    return np.sqrt(sum(frame[c].astype(float) ** 2 for c in cols)).to_numpy()


def worst_runs(frame, n: int = N_WORST):
    """The ``n`` worst rows: not completed, then ending outside (largest final position error first),
    then the successful ones slowest to settle."""
    ok = success_mask(frame).to_numpy()
    completed = (frame["status"] == "completed").to_numpy()
    rank = np.where(~completed, 0, np.where(~ok, 1, 2))
    error = np.nan_to_num(_position_error(frame), nan=np.inf)
    settle = np.asarray(frame[SETTLE] if SETTLE in frame else np.zeros(len(frame)), dtype=float)
    within = np.where(rank == 1, -error, np.where(rank == 2, -np.nan_to_num(settle, nan=0.0), 0.0))
    order = np.lexsort((frame["run_id"].to_numpy(), within, rank))
    return frame.iloc[order[:n]]


def _axis_columns(frame, sweep) -> list[str]:
    columns = []
    for axis in sweep.axes:
        for col in frame.columns:
            if col == axis or (col.startswith(axis + "[") and col[len(axis):].count("[") == 1):
                values = frame[col]
                if values.dtype.kind in "if" or values.nunique() <= 12:
                    columns.append(col)
    return columns


def _success_by_axis(frame, columns, path: Path) -> bool:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not columns:
        return False
    ok = success_mask(frame).to_numpy()
    settle = np.asarray(frame[SETTLE] if SETTLE in frame else np.full(len(frame), np.nan), dtype=float)
    n = len(columns)
    ncol = min(3, n)
    nrow = math.ceil(n / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.6 * ncol, 3.0 * nrow), squeeze=False)
    for ax, col in zip(axes.flat, columns):
        values = frame[col]
        distinct = values.nunique()
        if values.dtype.kind in "if" and distinct > 12:
            x = values.to_numpy(dtype=float)
            edges = np.linspace(np.nanmin(x), np.nanmax(x), 11)
            which = np.clip(np.digitize(x, edges[1:-1]), 0, 9)
            rate = [ok[which == b].mean() if np.any(which == b) else np.nan for b in range(10)]
            count = [int(np.sum(which == b)) for b in range(10)]
            centres: np.ndarray = 0.5 * (edges[1:] + edges[:-1])
            members = [which == b for b in range(10)]
            ax.bar(centres, np.array(rate) * 100, width=0.9 * (edges[1] - edges[0]), color="tab:blue")
            for c, r, k in zip(centres, rate, count):
                if k:
                    ax.text(c, (r if np.isfinite(r) else 0) * 100 + 1, str(k), ha="center", fontsize=6)
        else:
            labels = sorted(values.unique(), key=lambda v: (str(type(v)), v))
            members = [(values == v).to_numpy() for v in labels]
            rate = [ok[m].mean() for m in members]
            centres = np.arange(len(labels))
            ax.bar(centres, np.array(rate) * 100, color="tab:blue")
            ax.set_xticks(centres, [f"{v:.3g}" if isinstance(v, float) else str(v) for v in labels],
                          rotation=30, fontsize=7)
        median = [np.median(settle[m & ok]) if np.any(m & ok) else np.nan for m in members]
        twin = ax.twinx()
        twin.plot(centres, median, "o-", color="tab:orange", ms=3)
        twin.set_ylabel("median settle time (s)", color="tab:orange", fontsize=8)
        twin.set_ylim(bottom=0)
        ax.set_ylim(0, 105)
        ax.set_xlabel(col, fontsize=8)
        ax.set_ylabel("success (%)")
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    fig.suptitle("success rate (bars; numbers: runs per bin) and median settle time of the successful runs "
                 "(line) against each swept value", fontsize=9)
    fig.tight_layout()
    _save(fig, path)
    return True


def _settle_times(frame, path: Path) -> bool:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = success_mask(frame).to_numpy()
    if not ok.any():
        return False
    settle = np.sort(frame[SETTLE].to_numpy(dtype=float)[ok])
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.2))
    a.hist(settle, bins=min(40, max(5, int(np.sqrt(len(settle))))), color="tab:green")
    a.set_xlabel("settle time (s)")
    a.set_ylabel("runs")
    a.set_title(f"{ok.sum()} successful runs", fontsize=9)
    b.step(settle, np.arange(1, len(settle) + 1) / len(frame) * 100, where="post")
    b.set_xlabel("settle time (s)")
    b.set_ylabel("runs settled by then (% of all)")
    b.set_ylim(0, 105)
    for ax in (a, b):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    _save(fig, path)
    return True


def _save(fig, path: Path) -> None:
    import matplotlib.pyplot as plt

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def _fmt(value, spec=".2f") -> str:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return str(value)
    return "-" if not math.isfinite(v) else format(v, spec)


def write_summary(out_dir: Path, sweep, frame, stats: dict) -> Path:
    """Write summary.md, the figures and the configs of the worst runs; return the summary's path."""
    import jinja2

    out_dir = Path(out_dir)
    figures = []
    if _success_by_axis(frame, _axis_columns(frame, sweep), out_dir / "success_by_axis.png"):
        figures.append({"file": "success_by_axis.png",
                        "title": "success rate and median settle time against each swept value"})
    if _settle_times(frame, out_dir / "settle_times.png"):
        figures.append({"file": "settle_times.png", "title": "settle times"})
    ok = success_mask(frame)
    reproduce = out_dir / "reproduce"
    reproduce.mkdir(exist_ok=True)
    for stale in reproduce.glob("run-*.yaml"):   # the worst runs of an earlier invocation
        stale.unlink()
    worst = []
    runs = {r.run_id: r for r in sweep.runs([int(i) for i in worst_runs(frame)["run_id"]])}
    for _, row in worst_runs(frame).iterrows():
        run = runs[int(row["run_id"])]
        path = reproduce / f"run-{run.run_id:06d}.yaml"
        write_text_atomically(path, yaml.safe_dump(sweep.config_dict(run), sort_keys=False))
        values = ", ".join(f"{k} = {_short(v)}" for k, v in run.overrides.items())
        worst.append({"run_id": run.run_id, "status": row["status"], "settle": _fmt(row.get(SETTLE)),
                      "error": _fmt(_position_error(row.to_frame().T)[0], ".3f"), "overrides": values,
                      "message": str(row["message"])[:300],
                      "command": f"regiontrack run {path} --out {reproduce / f'run-{run.run_id:06d}'}"})
    counts = frame["status"].value_counts()
    settle = frame.loc[ok, SETTLE].to_numpy(dtype=float) if ok.any() else np.array([])
    env = jinja2.Environment(loader=jinja2.PackageLoader("regiontrack.sweep", "templates"),
                             keep_trailing_newline=True, undefined=jinja2.StrictUndefined)
    text = env.get_template("summary.md.j2").render(
        name=sweep.name, description=sweep.spec.description,
        base=sweep.spec.base if isinstance(sweep.spec.base, str) else "(inline)",
        n_total=len(sweep), n_cells=sweep.n_cells, repeats=sweep.spec.runs, seed=sweep.spec.seed,
        axes=sweep.axes, n_rows=len(frame),
        statuses=[{"status": s, "count": int(c), "share": c / len(frame)} for s, c in counts.items()],
        tolerance=sweep.base["metrics"]["entry_tolerance"], n_success=int(ok.sum()),
        success_rate=float(ok.mean()) if len(frame) else 0.0,
        settle=({"median": np.median(settle), "p90": np.percentile(settle, 90), "max": settle.max(),
                 "min": settle.min()} if settle.size else None),
        figures=figures, worst=worst, stats=stats, out=str(out_dir))
    path = out_dir / "summary.md"
    write_text_atomically(path, text)
    return path


def _short(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list):
        return "[" + ", ".join(_short(v) for v in value) + "]"
    return str(value)
