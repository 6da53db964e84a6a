"""A fleet experiment end to end, written like a single-vehicle one
(:func:`regiontrack.experiment.run_experiment` hands configs with a ``fleet:`` block here)."""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from .. import __version__
from ..atomic import write_text_atomically
from ..config import load_config
from ..diagnosis import run_size_warnings
from ..experiment import ExperimentOutput, publish_run_files, staging_folder
from .metrics import compute_fleet_metrics
from .simulation import FleetSimulator
from .system import build_fleet

__all__ = ["run_fleet_experiment"]


def run_fleet_experiment(config, out_dir: str | Path, *, plots: bool = True, pdf: bool = False,
                         cache_dir=None, progress: bool | None = None, warn=None) -> ExperimentOutput:
    """Run a fleet config; write ``results.npz``, ``metrics.json``, ``config.resolved.yaml`` and figures.

    As for a single vehicle: build before touching the folder, write into a staging folder inside
    ``out_dir`` and replace the previous run's files only once the new run has results (a failed
    run leaves them as they were), every file atomically, results and metrics before figures.
    """
    from .plotting import FLEET_FIGURE_NAMES

    config = load_config(config)
    system = build_fleet(config)
    if warn is not None:
        for warning in run_size_warnings(config, system):
            warn(warning)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with staging_folder(out_dir) as staging:
        resolved = {"regiontrack_version": __version__, **config.model_dump(mode="json")}
        write_text_atomically(staging / "config.resolved.yaml", yaml.safe_dump(resolved, sort_keys=False))
        simulator = FleetSimulator(system, cache_dir=cache_dir, progress=progress)
        results = simulator.run()
        results.save(staging / "results.npz")
        metrics = compute_fleet_metrics(config, results, system.law.weight)
        metrics["theta_true"] = {v.name: dict(zip(system.parameter_names, map(float, v.split.true_values)))
                                 for v in system.vehicles}
        metrics["regiontrack_version"] = __version__
        write_text_atomically(staging / "metrics.json", json.dumps(metrics, indent=2))
        # the new run has results: they replace the previous run's, whose figures go too
        publish_run_files(staging, out_dir,
                          [out_dir / f"{n}.{ext}" for n in FLEET_FIGURE_NAMES for ext in ("png", "pdf")])
    figures = []
    if plots:
        from .plotting import save_fleet_figures

        figures = save_fleet_figures(config, results, out_dir, pdf=pdf or config.plots.pdf)
    return ExperimentOutput(config, results, metrics, out_dir, figures)
