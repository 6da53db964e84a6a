"""``regiontrack study energy``: plan, run on the sweep engine, summarise, render (see the package docstring)."""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import sys
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

from ..variants import GM_FRACTION, GM_TIME_CONSTANT, TOLERANCE, check_base
from .figures import figure_pareto, figure_savings
from .plan import FULL, LABELS, QUICK, ROOT, STEADY_FROM, TASKS, WIDTH_FRACTION, load_base, plan_jobs
from .runs import run_on_engine
from .summary import read_csv, sliding_mode_table, summarise, write_csv, write_summary_json

__all__ = ["build_parser", "main", "StudyError", "task_paths", "render_report"]

def render_report(summary, meta, path: Path) -> None:
    import jinja2

    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(Path(__file__).parents[1] / "templates")),
                             undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True,
                             keep_trailing_newline=True)
    env.filters["pm"] = _pm
    env.filters["g"] = lambda x, digits=3: "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) \
        else f"{x:.{digits}g}"
    text = env.get_template("energy.md.j2").render(s=summary, meta=meta, labels=LABELS)
    from ...atomic import write_text_atomically

    write_text_atomically(path, text)


def _pm(stat: dict, digits: int = 3, signed: bool = False) -> str:
    """'mean ± std' (std over seeds; just the mean for one seed)."""
    m, s = stat["mean"], stat["std"]
    if m is None or math.isnan(m):
        return "n/a"
    head = f"{m:+.{digits}g}" if signed else f"{m:.{digits}g}"
    return f"{head} ± {s:.2g}" if stat["n"] > 1 and s is not None and not math.isnan(s) else head


def build_parser(parser: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    parser = parser or argparse.ArgumentParser(prog="regiontrack study energy", description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="reduced study for development (writes energy_quick.*)")
    parser.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1), help="worker processes")
    parser.add_argument("--out", type=Path, default=None,
                        help="output folder (default: benchmarks/results of the source tree)")
    parser.add_argument("--seeds", type=int, default=None, help="seeds per current speed > 0")
    parser.add_argument("--cache-dir", type=Path, default=None,
                        help="compiled-C cache (default: a temporary directory, removed at the end)")
    parser.add_argument("--report-only", action="store_true",
                        help="re-render the report and figures from the CSV of a previous run")
    parser.add_argument("--sweep-dir", type=Path, default=None,
                        help="where the sweep engine writes each task's rows (default: "
                             "results/sweeps/energy[_quick] under the current directory)")
    parser.add_argument("--resume", action="store_true",
                        help="continue an interrupted study: run only the runs missing from --sweep-dir")
    return parser


class StudyError(Exception):
    """A study that cannot start (missing configs or data); the CLI prints it and exits with 2."""


def task_paths() -> dict[str, Path]:
    paths = {task: ROOT / rel for task, rel in TASKS.items()}
    missing = [str(p) for p in paths.values() if not p.is_file()]
    if missing:
        raise StudyError(f"the study's task configs are not here: {', '.join(missing)} "
                         "(run it from a source checkout of regiontrack)")
    return paths


def main(argv=None, args=None) -> int:
    args = args or build_parser().parse_args(argv)
    try:
        return _main(args)
    except StudyError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def _main(args) -> int:
    plan = copy.deepcopy(QUICK if args.quick else FULL)
    if args.seeds:
        plan.seeds = args.seeds
    out_dir = args.out or ROOT / "benchmarks/results"
    prefix = "energy_quick" if args.quick else "energy"
    out_dir.mkdir(parents=True, exist_ok=True)
    bases = {}
    for task, path in task_paths().items():
        bases[task] = load_base(path)
        check_base(bases[task], path)
    csv_path = out_dir / f"{prefix}.csv"
    start = time.perf_counter()
    if args.report_only:
        if not csv_path.is_file():
            raise StudyError(f"--report-only needs {csv_path} from a previous run")
        rows = read_csv(csv_path)
        previous = out_dir / f"{prefix}_summary.json"
        old_meta = json.loads(previous.read_text())["meta"] if previous.is_file() else {}
        runs, wall = old_meta.get("runs"), old_meta.get("wall_s")   # None when unknown (strict JSON)
    else:
        tmp = tempfile.TemporaryDirectory(prefix="rt-energy-") if args.cache_dir is None else None
        cache_dir = tmp.name if tmp else str(args.cache_dir)
        jobs = plan_jobs(plan, bases, cache_dir)
        sweep_dir = args.sweep_dir or Path("results") / "sweeps" / prefix
        print(f"{len(jobs)} runs on the sweep engine ({args.jobs} worker(s)), rows in {sweep_dir}", flush=True)
        try:
            rows, status = run_on_engine(jobs, task_paths(), sweep_dir, workers=args.jobs, cache_dir=cache_dir,
                                         resume=args.resume, quick=args.quick)
        finally:
            if tmp is not None:
                tmp.cleanup()
        if status != "completed":
            print(f"the study is {status}: its rows are kept in {sweep_dir}; continue with --resume",
                  file=sys.stderr)
            return 130 if status == "interrupted" else 1
        write_csv(csv_path, rows)
        runs, wall = len(jobs), time.perf_counter() - start
    bad = sorted({(r["task"], r["controller"], r["speed"], r["seed"], r["status"]) for r in rows
                  if r["status"] != "completed"})
    for b in bad:
        print(f"warning: {b[0]} {b[1]} U={b[2]} seed={b[3]}: {b[4]}")
    summary = summarise(rows, plan.speeds, list(bases))
    meta = {"runs": runs, "wall_s": wall, "quick": bool(args.quick), "prefix": prefix, "plan": asdict(plan),
            "steady_from": STEADY_FROM, "tolerance": TOLERANCE, "gm_fraction": GM_FRACTION,
            "gm_time_constant": GM_TIME_CONSTANT, "width_fraction": WIDTH_FRACTION,
            "sliding_mode": sliding_mode_table(bases), "failed": [list(b) for b in bad],
            "command": "regiontrack study energy" + (" --quick" if args.quick else "")}
    write_summary_json(out_dir / f"{prefix}_summary.json", {"meta": meta, "summary": summary})
    figure_pareto(summary, out_dir / f"{prefix}_pareto.png")
    figure_savings(summary, out_dir / f"{prefix}_savings.png")
    render_report(summary, meta, out_dir / f"{prefix}.md")
    print(f"wrote {out_dir / (prefix + '.md')}" + (f" ({wall:.0f} s)" if wall is not None else ""))
    return 1 if bad else 0
