"""One experiment end to end: config -> build -> compile -> simulate -> results, metrics, figures.

Everything is written to the output folder atomically, and results are
saved whatever the run's outcome (completed, diverged, interrupted), so a
failed or stopped run keeps what it had computed; the previous run's files
stay until the new run has results to replace them.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import yaml

from . import __version__
from .atomic import write_text_atomically
from .config import Config, load_config
from .diagnosis import run_size_warnings
from .dop853 import choose_integrator
from .metrics import compute_metrics
from .simulation import Results, Simulator
from .system import build

__all__ = ["ExperimentOutput", "run_experiment"]


@dataclass
class ExperimentOutput:
    config: Config
    results: Results
    metrics: dict
    out_dir: Path
    figures: list[Path]
    #: why the integrator differs from the config's (an rk4 certain to diverge runs with auto), or None
    integrator_note: str | None = None


#: files a run owns in its output folder (figures: see plotting.owned_files)
RUN_FILES = ("results.npz", "metrics.json", "config.resolved.yaml")
#: prefix of the folder a run writes into before its files replace the previous run's
STAGING_PREFIX = ".regiontrack-run-"


def _figure_files(out_dir: Path) -> list[Path]:
    from .plotting import owned_files

    return owned_files(out_dir)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _remove_leftovers(out_dir: Path) -> None:
    """Remove what killed runs left behind: staging folders and ``.<file>.<pid>.tmp`` files of
    processes that no longer exist (a running process's are left alone)."""
    for path in out_dir.iterdir():
        name = path.name
        if name.startswith(STAGING_PREFIX) and path.is_dir():
            pid = name[len(STAGING_PREFIX):]
        elif name.startswith(".") and name.endswith(".tmp") and name.count(".") >= 3:
            pid = name.rsplit(".", 2)[-2]
        else:
            continue
        if pid.isdigit() and int(pid) != os.getpid() and not _alive(int(pid)):
            if path.is_dir():
                shutil.rmtree(path, ignore_errors=True)
            else:
                path.unlink(missing_ok=True)


@contextmanager
def staging_folder(out_dir: Path) -> Iterator[Path]:
    """A fresh folder inside ``out_dir`` for this process's run files, removed on exit (with the
    leftovers of killed runs): a run writes there and :func:`publish_run_files` moves its files out
    only once it has results, so a run that fails first leaves the previous run's files as they were."""
    _remove_leftovers(out_dir)
    staging = out_dir / f"{STAGING_PREFIX}{os.getpid()}"
    staging.mkdir(exist_ok=True)
    try:
        yield staging
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def publish_run_files(staging: Path, out_dir: Path, old_figures: Iterable[Path]) -> None:
    """Replace the previous run's files in ``out_dir`` by the staged :data:`RUN_FILES`; the previous
    run's figures (``old_figures``) go too."""
    for path in old_figures:
        path.unlink(missing_ok=True)
    for name in RUN_FILES:
        os.replace(staging / name, out_dir / name)


def strict_json(metrics: dict) -> str:
    """``metrics`` as strict JSON: NaN and infinities become null, listed under ``non_finite``."""
    notes: dict[str, str] = {}

    def clean(value, path):
        if isinstance(value, float) and not math.isfinite(value):
            notes[path] = str(value)
            return None
        if isinstance(value, dict):
            return {k: clean(v, f"{path}.{k}" if path else str(k)) for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [clean(v, f"{path}[{i}]") for i, v in enumerate(value)]
        return value

    cleaned = clean(metrics, "")
    if notes:
        cleaned["non_finite"] = {"note": "these values were NaN or infinite; written as null", "values": notes}
    return json.dumps(cleaned, indent=2, allow_nan=False)


def run_experiment(config, out_dir: str | Path, *, plots: bool = True, pdf: bool = False,
                   cache_dir=None, progress: bool | None = None, fast_build: bool = False,
                   compress: bool = False, overrides: list[str] | None = None,
                   warn: Callable[[str], None] | None = None) -> ExperimentOutput:
    """Run a config and write ``results.npz``, ``metrics.json``, ``config.resolved.yaml`` and figures.

    A config whose fixed-step RK4 is certain to diverge (eigenvalues of the Jacobian at t = 0,
    :func:`regiontrack.dop853.choose_integrator`) runs with ``integrator: auto`` instead, and says
    so in ``integrator_note`` and ``metrics.json``.

    The config is validated and built before the folder is touched.  The run
    writes into a staging folder inside ``out_dir``; only when it has results
    (completed, diverged or interrupted) do its files replace the previous
    run's, each by an atomic rename, and the previous run's figures go.  So a
    failure before that (a compile error, Ctrl-C while compiling, a kill)
    leaves the previous run's files as they were.  Results and metrics are
    written before the figures, so an interrupted or failed plot loses nothing.
    ``overrides`` (``KEY=VALUE``, as ``regiontrack run --set``) are applied to the
    config and recorded in config.resolved.yaml; ``compress`` deflates results.npz. ``warn`` receives
    a warning, before the run starts, when it is very long or its samples need gigabytes.
    """
    config = load_config(config, overrides)
    if config.fleet is not None:   # a group of vehicles: regiontrack.fleet
        from .fleet.experiment import run_fleet_experiment

        return run_fleet_experiment(config, out_dir, plots=plots, pdf=pdf, cache_dir=cache_dir, progress=progress,
                                    warn=warn)
    system = build(config)
    p = system.parameter_vector() if getattr(system, "n_p", 0) else None
    config, integrator_note = choose_integrator(config, system.closed_loop, system.x0_for(p), p)
    if integrator_note is not None:
        system = build(config)
    if warn is not None:
        for warning in run_size_warnings(config, system):
            warn(warning)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with staging_folder(out_dir) as staging:
        resolved = {"regiontrack_version": __version__, **({"overrides": list(overrides)} if overrides else {}),
                    **config.model_dump(mode="json")}
        write_text_atomically(staging / "config.resolved.yaml", yaml.safe_dump(resolved, sort_keys=False))
        simulator = Simulator(system, cache_dir=cache_dir, progress=progress, fast_build=fast_build)
        results = simulator.run()
        results.save(staging / "results.npz", compress=compress)
        metrics = compute_metrics(config, results)
        metrics["theta_true"] = dict(zip(system.parameter_names, map(float, system.theta_true)))
        metrics["regiontrack_version"] = __version__
        integrator = {"method": config.simulation.integrator, **results.integrator_log}
        if integrator_note is not None:
            integrator["chosen_because"] = integrator_note
        metrics["integrator"] = integrator
        write_text_atomically(staging / "metrics.json", strict_json(metrics))
        # the new run has results: they replace the previous run's, whose figures go too
        publish_run_files(staging, out_dir, _figure_files(out_dir))
    figures = []
    if plots:
        from .plotting import save_figures

        figures = save_figures(config, results, system.theta_true, out_dir, pdf=pdf or config.plots.pdf)
    return ExperimentOutput(config, results, metrics, out_dir, figures, integrator_note)
