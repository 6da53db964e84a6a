"""One experiment end to end: config -> build -> compile -> simulate -> results, metrics, figures.

Everything is written to the output folder atomically, and results are
saved whatever the run's outcome (completed, diverged, interrupted), so a
failed or stopped run keeps what it had computed.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import yaml

from . import __version__
from .config import Config, load_config
from .dop853 import choose_integrator
from .metrics import compute_metrics
from .simulation import Results, Simulator
from .system import build

__all__ = ["ExperimentOutput", "run_experiment", "write_text_atomically"]


def write_text_atomically(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


@dataclass
class ExperimentOutput:
    config: Config
    results: Results
    metrics: dict
    out_dir: Path
    figures: list[Path]
    #: why the integrator differs from the config's (an rk4 certain to diverge runs with auto), or None
    integrator_note: str | None = None


#: files a run owns in its output folder (figures: see plotting.FIGURE_NAMES)
RUN_FILES = ("results.npz", "metrics.json", "config.resolved.yaml")


def _clear_previous_run(out_dir: Path) -> None:
    """Remove what an earlier run left in ``out_dir`` so the folder never mixes two runs."""
    from .plotting import FIGURE_NAMES

    owned = list(RUN_FILES) + [f"{name}.{ext}" for name in FIGURE_NAMES for ext in ("png", "pdf")]
    for name in owned:
        (out_dir / name).unlink(missing_ok=True)


def run_experiment(config, out_dir: str | Path, *, plots: bool = True, pdf: bool = False,
                   cache_dir=None, progress: bool | None = None, fast_build: bool = False) -> ExperimentOutput:
    """Run a config and write ``results.npz``, ``metrics.json``, ``config.resolved.yaml`` and figures.

    A config whose fixed-step RK4 is certain to diverge (eigenvalues of the Jacobian at t = 0,
    :func:`regiontrack.dop853.choose_integrator`) runs with ``integrator: auto`` instead, and says
    so in ``integrator_note`` and ``metrics.json``.

    The config is validated and built before the folder is touched; then the
    files of an earlier run there are removed, and each file is written to a
    temporary name and renamed.  Results and metrics are written before the
    figures, so an interrupted or failed plot loses nothing.
    """
    config = load_config(config)
    if config.fleet is not None:   # a group of vehicles: regiontrack.fleet
        from .fleet.experiment import run_fleet_experiment

        return run_fleet_experiment(config, out_dir, plots=plots, pdf=pdf, cache_dir=cache_dir, progress=progress)
    system = build(config)
    config, integrator_note = choose_integrator(config, system.closed_loop, system.x0)
    if integrator_note is not None:
        system = build(config)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    _clear_previous_run(out_dir)
    resolved = {"regiontrack_version": __version__, **config.model_dump(mode="json")}
    write_text_atomically(out_dir / "config.resolved.yaml", yaml.safe_dump(resolved, sort_keys=False))
    simulator = Simulator(system, cache_dir=cache_dir, progress=progress, fast_build=fast_build)
    results = simulator.run()
    results.save(out_dir / "results.npz")
    metrics = compute_metrics(config, results)
    metrics["theta_true"] = dict(zip(system.parameter_names, map(float, system.theta_true)))
    metrics["regiontrack_version"] = __version__
    integrator = {"method": config.simulation.integrator, **results.integrator_log}
    if integrator_note is not None:
        integrator["chosen_because"] = integrator_note
    metrics["integrator"] = integrator
    write_text_atomically(out_dir / "metrics.json", json.dumps(metrics, indent=2))
    figures = []
    if plots:
        from .plotting import save_figures

        figures = save_figures(config, results, system.theta_true, out_dir, pdf=pdf or config.plots.pdf)
    return ExperimentOutput(config, results, metrics, out_dir, figures, integrator_note)
