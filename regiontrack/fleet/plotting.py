"""Figures of a group run: 3-D paths with the region at snapshot instants, pair distances
against r, the distance of each vehicle outside the region, the group Lyapunov function,
and (with a ``pipe:`` block) the pipe with every vehicle's hull clearance."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..config import Config  # noqa: E402
from ..metrics import pipe_clearance  # noqa: E402
from ..plotting import (  # noqa: E402
    _draw_regions,
    _finish_3d,
    _instant_indices,
    _scaling_diagonal,
    _sphere_wire,
    plot_pipe,
    write_figure,
)
from .simulation import FleetResults  # noqa: E402

__all__ = ["FLEET_FIGURE_NAMES", "plot_fleet_paths", "plot_pair_distances", "plot_region_excursions",
           "plot_fleet_lyapunov", "plot_fleet_pipe", "save_fleet_figures"]

#: the figures a fleet run writes (without extension)
FLEET_FIGURE_NAMES = ("fleet_paths", "fleet_pairs", "fleet_region", "fleet_lyapunov", "fleet_pipe")


def _hull_radii(results: FleetResults) -> np.ndarray:
    """Each vehicle's hull radius (m); a fleet run's results always carry them."""
    if results.hull_radii is None:
        raise ValueError("fleet figures need the hull radii of a fleet run's results")
    return results.hull_radii


def _colors(n: int):
    return plt.cm.tab10(np.arange(n) % 10)


def plot_fleet_paths(config: Config, results: FleetResults):
    """Every vehicle's path, with the region and the hulls at the snapshot instants."""
    t, eta, eta_o = results.t, results.eta, results.outputs["eta_o"]
    S = _scaling_diagonal(config, t)
    fig = plt.figure(figsize=(9, 8))
    ax = fig.add_subplot(projection="3d")
    colors = _colors(results.count)
    for i in range(results.count):
        ax.plot(*eta[:, i, :3].T, color=colors[i], lw=1, label=results.vehicle_names[i])
    ax.plot(*eta_o[:, :3].T, "k:", lw=1, label="eta_o")
    instants = _instant_indices(config, t)
    shades = plt.cm.Greys(np.linspace(0.35, 0.9, max(1, len(instants))))
    for shade, k in zip(shades, instants):
        _draw_regions(ax, config, eta_o[k], S[k], shade)
        for i in range(results.count):
            _sphere_wire(ax, eta[k, i, :3], _hull_radii(results)[i], color=colors[i], lw=0.3, alpha=0.6)
        ax.text(*eta_o[k, :3], f"t = {t[k]:.0f} s", fontsize=7)
    _finish_3d(ax, eta.reshape(-1, 6), eta_o)
    ax.legend(fontsize=7, ncol=2)
    ax.set_title(f"{config.name}: {results.count} vehicles, region at t = "
                 + ", ".join(f"{t[k]:.0f}" for k in instants) + " s")
    return fig


def plot_pair_distances(config: Config, results: FleetResults):
    """|p_i - p_j| of every interacting pair against r and the hull contact distance."""
    t, d = results.t, results.outputs["pair_distance"]
    fig, ax = plt.subplots(figsize=(9, 4.5))
    ax.plot(t, d, color="0.7", lw=0.6)
    ax.plot(t, d.min(axis=1), "b", lw=1.5, label="minimum over pairs")
    if config.fleet is None:
        raise ValueError("plot_pair_distances needs a config with a fleet block")
    r = config.fleet.min_distance
    ax.axhline(r, color="g", ls="--", label=f"r = {r:g} m (pair potential)")
    contact = min(_hull_radii(results)[i] + _hull_radii(results)[j] for i, j in results.pairs)
    ax.axhline(contact, color="r", ls="-", lw=1, label=f"hull contact {contact:.2f} m")
    ax.set_ylim(0, max(2.5 * r, float(np.percentile(d, 50))))
    ax.set_xlabel("t [s]")
    ax.set_ylabel("pair distance [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    k = int(np.argmin(d.min(axis=1)))
    ax.set_title(f"{config.name}: minimum pair distance {d[k].min():.3f} m at t = {t[k]:.2f} s")
    fig.tight_layout()
    return fig


def plot_region_excursions(config: Config, results: FleetResults):
    """Per vehicle, max_i f_i / |df_i/d eta| (about the distance outside the region, m or rad)."""
    t = results.t
    fig, ax = plt.subplots(figsize=(9, 4.5))
    colors = _colors(results.count)
    for i in range(results.count):
        out = results.vehicle(i).outputs
        excursion = (out["task_f"] / np.maximum(out["task_grad_norm"], 1e-12)).max(axis=1)
        ax.plot(t, np.maximum(excursion, 1e-6), color=colors[i], lw=1, label=results.vehicle_names[i])
    ax.axhline(results.entry_tolerance, color="k", ls=":", label=f"entry tolerance {results.entry_tolerance:g}")
    ax.set_yscale("log")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("distance outside the region [m or rad]")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, ncol=2)
    ax.set_title(f"{config.name}: each vehicle's distance outside the region (1e-6: inside)")
    fig.tight_layout()
    return fig


def plot_fleet_lyapunov(config: Config, results: FleetResults):
    """V of eq. (G7) and its terms; V' of eq. (G8) (symlog: it may be positive while shrinking)."""
    t, out = results.t, results.outputs
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    ax1.semilogy(t, np.maximum(out["V"].ravel(), 1e-300), "k", lw=1.5, label="V")
    for name, label in (("V_kinetic", "sum s'Ms/2"), ("V_potential", "sum P_i (region)"),
                        ("V_parameter", "sum dTheta'Ld^-1 dTheta/2"), ("V_pair", "(gamma/alpha) W (pairs)")):
        values = out[name].ravel()
        ax1.semilogy(t, np.where(values > 0, values, np.nan), lw=1, label=label)
    ax1.legend(fontsize=8)
    ax1.set_ylabel("V (G7)")
    ax1.grid(alpha=0.3, which="both")
    ax2.plot(t, out["V_dot_bound"].ravel(), color="C1", label="V' (G8)")
    ax2.plot(t, -out["shrink_work"].ravel(), color="C2", lw=1, label="-(gamma/alpha) shrink work")
    ax2.set_yscale("symlog", linthresh=1e-3)
    ax2.set_xlabel("t [s]")
    ax2.grid(alpha=0.3, which="both")
    ax2.legend(fontsize=8)
    fig.suptitle(f"{config.name}: group Lyapunov function")
    fig.tight_layout()
    return fig


def plot_fleet_pipe(config: Config, results: FleetResults):
    """The single-vehicle pipe figure for vehicle 0, with every other vehicle added."""
    fig = plot_pipe(config, results.vehicle(0))
    ax3d, ax2 = fig.axes[0], fig.axes[1]
    colors = _colors(results.count)
    ax3d.lines[0].set_label(results.vehicle_names[0])
    ax2.lines[0].set_label(results.vehicle_names[0])
    ax2.lines[1].set_color("k")   # the contact line, apart from the vehicles' colours
    worst = np.inf
    for i in range(results.count):
        eta = results.eta[:, i]
        wall = pipe_clearance(config, eta)
        if wall is None:
            raise ValueError("plot_fleet_pipe needs a config with a pipe")
        clearance = wall + config.vehicle.hull_radius - _hull_radii(results)[i]
        worst = min(worst, float(clearance.min()))
        if i:
            ax3d.plot(*eta[:, :3].T, color=colors[i], lw=1.0, label=results.vehicle_names[i])
            for k in _instant_indices(config, results.t):
                _sphere_wire(ax3d, eta[k, :3], _hull_radii(results)[i], color=colors[i], lw=0.3, alpha=0.5)
            ax2.plot(results.t, clearance, color=colors[i], lw=1, label=results.vehicle_names[i])
    ax3d.legend(fontsize=7, ncol=2)
    ax3d.set_title(f"pipe, region and {results.count} vehicles")
    ax2.legend(fontsize=7)
    ax2.set_title(f"minimum clearance over the group {worst:.3f} m")
    return fig


def save_fleet_figures(config: Config, results: FleetResults, out_dir: str | Path, pdf: bool = False) -> list[Path]:
    """Write all fleet figures to ``out_dir``; returns the files written."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if len(results.t) < 2:
        return []
    makers = {"fleet_paths": plot_fleet_paths, "fleet_region": plot_region_excursions,
              "fleet_lyapunov": plot_fleet_lyapunov}
    if results.pairs:
        makers["fleet_pairs"] = plot_pair_distances
    if config.pipe is not None:
        makers["fleet_pipe"] = plot_fleet_pipe
    written = []
    for name, make in makers.items():
        written += write_figure(make(config, results), out_dir, name, pdf)
    return written
