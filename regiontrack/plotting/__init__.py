"""Figures of a run, in the style of the paper's Figs. 3-13, and an animation.

One module per family: :mod:`.timeseries` (errors with region bounds, distance to
each region's boundary, forces, velocities, Lyapunov function, parameters, pipe
clearance), :mod:`.scene` (3-D snapshots and the whole path), :mod:`.regions` (how
each region type is drawn), :mod:`.animation`, :mod:`.style` (paper/screen looks,
mathtext labels, captions).  Every figure takes a :class:`~regiontrack.results.Results`
with its config, so it can be re-rendered from a saved run:
``regiontrack plot DIR`` or ``plot_run(rt.load_results(DIR), DIR)``.
"""

from __future__ import annotations

import functools
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from ..atomic import atomic_path  # noqa: E402
from .regions import draw_regions, scaling_matrices  # noqa: E402
from .scene import (  # noqa: E402
    instant_indices,
    plot_path,
    plot_pipe,
    plot_snapshot,
    plot_snapshots,
    setup_axes,
    snapshot_name,
    sphere_wire,
    view_of_points,
)
from .style import caption, save, use_style  # noqa: E402
from .timeseries import (  # noqa: E402
    plot_clearance,
    plot_distance,
    plot_errors,
    plot_forces,
    plot_lyapunov,
    plot_parameters,
    plot_velocities,
)

__all__ = ["FIGURE_NAMES", "figure_names", "plot_run", "save_figures", "owned_files", "plot_errors",
           "plot_distance", "plot_forces", "plot_velocities", "plot_lyapunov", "plot_parameters",
           "plot_clearance", "plot_path", "plot_pipe", "plot_snapshot", "plot_snapshots", "animate", "write_figure"]

#: figures every run can have (without extension); the per-instant snapshots are named
#: snapshot_t<seconds> (see :func:`figure_names`); 'pipe' only with a pipe in the config
FIGURE_NAMES = ("errors", "errors_full", "distance", "forces", "velocities", "lyapunov", "parameters",
                "path3d", "snapshots", "pipe")
FORMATS = ("png", "pdf", "svg")


def animate(*args, **kwargs):
    """See :func:`regiontrack.plotting.animation.animate`."""
    from .animation import animate as _animate

    return _animate(*args, **kwargs)


def _figures(results, z_up: bool) -> dict:
    """name -> (function making the figure, title for the metadata)."""
    config = results.config
    window = config.plots.error_window
    figures = {
        "errors": (lambda: plot_errors(results, window), "tracking errors and region bounds"),
        "errors_full": (lambda: plot_errors(results), "tracking errors and region bounds, whole run"),
        "distance": (lambda: plot_distance(results), "distance to each region's boundary"),
        "forces": (lambda: plot_forces(results), "control force and torque"),
        "velocities": (lambda: plot_velocities(results), "velocities and reference velocity"),
        "lyapunov": (lambda: plot_lyapunov(results), "Lyapunov-like function and its terms"),
        "parameters": (lambda: plot_parameters(results), "parameter estimates"),
        "path3d": (lambda: plot_path(results, z_up), "vehicle path and regions"),
        "snapshots": (lambda: plot_snapshots(results, z_up), "vehicle and region at the configured instants"),
    }
    for k in instant_indices(results.config, results.t):
        figures[snapshot_name(results.t[k])] = (functools.partial(plot_snapshot, results, k, z_up),
                                                f"vehicle and region at t = {results.t[k]:g} s")
    if config.pipe is not None:
        figures["pipe"] = (lambda: plot_pipe(config, results), "pipe, region and vehicle; hull clearance")
    return figures


def figure_names(results) -> list[str]:
    """The figures :func:`plot_run` writes for this run (names without extension)."""
    if len(results.t) < 2:
        return []
    return list(_figures(results, False))


def plot_run(results, out_dir: str | Path, only=None, formats=("png",), style: str = "screen",
             z_up: bool | None = None, animate: bool = False, fps: float = 10.0,
             progress: bool | None = None, dpi: int | None = None) -> list[Path]:
    """Render the figures of ``results`` (with its config) into ``out_dir``; returns the files.

    ``only``: names from :func:`figure_names`; ``style``: 'screen' or 'paper';
    ``z_up``: draw z increasing upward (default: the config's ``plots.z_up``);
    ``animate``: also animation.gif (and .mp4 with ffmpeg); ``dpi`` overrides the style's.
    """
    if results.config is None:
        raise ValueError("plotting needs the run's config (Results.config is None)")
    bad = [f for f in formats if f not in FORMATS]
    if bad:
        raise ValueError(f"unknown figure format {bad}; use {', '.join(FORMATS)}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if len(results.t) < 2:
        return []
    z_up = results.config.plots.z_up if z_up is None else z_up
    written = []
    with use_style(style) as look:
        figures = _figures(results, z_up)
        unknown = [n for n in only or [] if n not in figures]
        if unknown:
            raise ValueError(f"no figure named {', '.join(unknown)} (this run has: {', '.join(figures)})")
        for name, (make, title) in figures.items():
            if only and name not in only:
                continue
            fig = make()
            caption(fig, results)
            try:
                written += save(fig, out_dir / name, formats, dpi or look["dpi"], title, results)
            finally:
                plt.close(fig)
        if animate:
            written += globals()["animate"](results, out_dir, fps=fps, z_up=z_up, progress=progress)
    return written


def save_figures(config, results, theta_true, out_dir: str | Path, pdf: bool = False) -> list[Path]:
    """Write all figures of a run (PNG, and PDF on request); as ``regiontrack run`` does."""
    if results.config is None:
        results.config = config
    if results.theta_true is None:
        results.theta_true = theta_true
    return plot_run(results, out_dir, formats=("png", "pdf") if pdf else ("png",))


def owned_files(out_dir: str | Path) -> list[Path]:
    """The figure and animation files a run may have written in ``out_dir`` (to clear before a new run)."""
    out_dir = Path(out_dir)
    names = [f"{n}.{ext}" for n in FIGURE_NAMES for ext in FORMATS] + ["animation.gif", "animation.mp4"]
    files = [out_dir / n for n in names]
    for ext in FORMATS:
        files += sorted(out_dir.glob(f"snapshot_t*.{ext}"))
    return files


def write_figure(fig, out_dir: Path, name: str, pdf: bool = False) -> list[Path]:
    """Save ``fig`` as ``out_dir/name.png`` (and ``.pdf``) atomically at 110 dpi, close it; the files written."""
    written = []
    for ext in ("png", "pdf") if pdf else ("png",):
        path = Path(out_dir) / f"{name}.{ext}"
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=110, format=ext)
        written.append(path)
    plt.close(fig)
    return written


# -- the helpers regiontrack.fleet draws with (diagonal S, views from the data), on the shared drawing
def _scaling_diagonal(config, t):
    """S_jj(t) at the sample times, shape (len(t), 6)."""
    import numpy as np

    return np.diagonal(scaling_matrices(config, t), axis1=1, axis2=2)


def _instant_indices(config, t):
    return instant_indices(config, t)


def _sphere_wire(ax, center, radius, **style):
    return sphere_wire(ax, center, radius, **style)


def _draw_regions(ax, config, eta_o, S, color):
    """The regions at one instant, S its diagonal (6,) or matrix; free directions span the data so far."""
    import numpy as np

    S6 = np.diag(S) if np.ndim(S) == 1 else np.asarray(S)
    view = (np.array([ax.get_xlim3d()[0], ax.get_ylim3d()[0], min(ax.get_zlim3d())]),
            np.array([ax.get_xlim3d()[1], ax.get_ylim3d()[1], max(ax.get_zlim3d())]))
    return draw_regions(ax, config, eta_o, S6, view, color)


def _finish_3d(ax, eta, eta_o, z_up: bool = False):
    """Equal-scale limits around the paths, labels with units, NED z increasing downward."""
    import numpy as np

    pts = np.vstack([eta[:, :3], eta_o[:, :3]])
    setup_axes(ax, view_of_points(pts, 0.1 * max(np.ptp(pts, axis=0).max(), 1.0)), z_up)
