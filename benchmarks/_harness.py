"""What every benchmark script shares: timing, machine info, number and table formatting, the data
files (CSV, JSON) and reports rendered from jinja2 templates (``benchmarks/templates/``).

A benchmark measures, writes its data (``results/<name>.csv`` / ``.json``), and renders its report
from that data only, so ``--report-only`` (:func:`add_report_only`) re-renders a report without
measuring again and no sentence of a report outlives the numbers it describes.  Scripts adopt it one
at a time: ``derivatives.py``, ``speed.py``, ``parametric.py``, ``fleet.py`` and ``bluerov2.py`` do;
``stiff.py`` has its own template (``templates/stiff.md.j2``).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import platform
import time
from collections.abc import Callable, Iterable, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

import jinja2
import numpy as np

HERE = Path(__file__).resolve().parent
TEMPLATES = HERE / "templates"
RESULTS = HERE / "results"

__all__ = ["timed_s", "median_us", "round_robin", "machine_info", "sci", "markdown_table", "write_csv", "read_csv",
           "write_json",
           "read_json", "render", "add_report_only"]


# ----------------------------------------------------------------------------- timing
def timed_s(fn: Callable[[], Any], repeats: int, warmup: int = 1) -> list[float]:
    """Wall seconds of each of ``repeats`` calls of ``fn()`` (after ``warmup`` untimed calls)."""
    for _ in range(warmup):
        fn()
    samples = []
    for _ in range(repeats):
        start = time.perf_counter_ns()
        fn()
        samples.append((time.perf_counter_ns() - start) * 1e-9)
    return samples


def median_us(fn: Callable[[], Any], repeats: int) -> float:
    """Median wall time of ``fn()`` in microseconds over ``repeats`` calls (after one warm-up call)."""
    return float(np.median(timed_s(fn, repeats))) * 1e6


def round_robin(tasks: dict[Any, Callable[[], list[float]]], rounds: int, warmup: bool = True) -> dict[Any, list]:
    """Samples of every task, timed in turns: each round calls every task once (a task returns a
    list of samples), so a change in the machine's load hits all tasks alike."""
    samples: dict[Any, list] = {key: [] for key in tasks}
    if warmup:
        for fn in tasks.values():
            fn()
    for _ in range(rounds):
        for key, fn in tasks.items():
            samples[key] += fn()
    return samples


# ----------------------------------------------------------------------------- machine
def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_info(packages: Iterable[str] = ("casadi", "numpy")) -> dict[str, Any]:
    """CPU, cores, load average, platform and the versions of Python and ``packages``, for a report."""
    versions = {}
    for name in packages:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return {"cpu": _cpu_model(), "cores": os.cpu_count(), "load_average": list(os.getloadavg()),
            "platform": platform.platform(), "python": platform.python_version(), "versions": versions}


# ----------------------------------------------------------------------------- formatting
def sci(x: float | None) -> str:
    """A measured number in one-digit scientific notation; "-" for none, "0" for an exact zero."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    if x == 0:
        return "0"
    return f"{x:.1e}"


def markdown_table(header: Sequence[str], body: Iterable[Sequence[str]]) -> str:
    """A Markdown table of strings."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] * len(header)) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in body]
    return "\n".join(lines)


# ----------------------------------------------------------------------------- data files
def write_csv(rows: list[dict], path: Path, float_format: str | None = ".6e") -> None:
    """Rows of one dict each; floats formatted with ``float_format`` (default: 7 significant digits;
    None: ``repr``, every digit)."""
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        for r in rows:
            writer.writerow({k: ((format(v, float_format) if float_format else repr(v)) if isinstance(v, float) else v)
                             for k, v in r.items()})


def read_csv(path: Path, numeric: Sequence[str]) -> list[dict]:
    """The rows of :func:`write_csv`, with the columns ``numeric`` as floats."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        for key in numeric:
            r[key] = float(r[key])
    return rows


def write_json(data: Any, path: Path) -> None:
    """``data`` as indented JSON (NaN and infinities are written as null)."""
    def clean(x):
        if isinstance(x, dict):
            return {str(k): clean(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [clean(v) for v in x]
        if isinstance(x, (float, np.floating)):
            return float(x) if math.isfinite(x) else None
        if isinstance(x, np.integer):
            return int(x)
        return x

    path.write_text(json.dumps(clean(data), indent=2) + "\n")


def read_json(path: Path) -> Any:
    return json.loads(path.read_text())


# ----------------------------------------------------------------------------- reports
def _format_spec(value: Any, spec: str = "") -> str:
    """``format(value, spec)``; a missing value is the template's UndefinedError, not a TypeError."""
    if isinstance(value, jinja2.Undefined):
        value._fail_with_undefined_error()
    return format(value, spec)


def render(template: str, data: dict[str, Any], filters: dict[str, Callable] | None = None) -> str:
    """Render ``templates/<template>`` with ``data`` (StrictUndefined: a missing name is an error).

    Filters: ``sci`` (:func:`sci`), ``fs`` (a Python format spec: ``{{ x | fs(",.0f") }}``) and ``filters``.
    """
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(TEMPLATES), undefined=jinja2.StrictUndefined,
                             trim_blocks=True, lstrip_blocks=True, keep_trailing_newline=True)
    env.filters.update(sci=sci, fs=_format_spec, **(filters or {}))
    env.globals.update(markdown_table=markdown_table)
    return env.get_template(template).render(**data)


def add_report_only(parser: argparse.ArgumentParser) -> None:
    """``--report-only``: render the report from the saved data without measuring."""
    parser.add_argument("--report-only", action="store_true",
                        help="do not measure: render the report (and figure) from the saved CSV/JSON data")
