"""3-D scenes: the vehicle (ODIN's hull to scale, with its body x axis), its path, the moving
region and the pipe, at chosen instants (paper Figs. 5-8 and 9-13), and the whole path."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from .regions import coordinate_bounds, draw_regions, scaling_matrices

__all__ = ["instant_indices", "scene_view", "view_of_points", "sphere_wire", "plot_pipe", "setup_axes", "draw_pipe",
           "draw_vehicle", "draw_instant", "plot_snapshot", "plot_snapshots", "plot_path", "snapshot_name"]

PATH_COLOR = "#1f4e9c"
REGION_COLOR = "#d35400"
VEHICLE_COLOR = "#f1c40f"
PIPE_COLOR = "0.55"


def instant_indices(config, t: np.ndarray) -> list[int]:
    """Sample indices of ``plots.instants`` (default: four evenly spaced over the run)."""
    instants = config.plots.instants or list(np.linspace(t[0], t[-1], 4))
    return sorted({int(np.argmin(np.abs(t - ti))) for ti in instants if ti <= t[-1] + 1e-9})


def snapshot_name(t: float) -> str:
    """File stem of the snapshot at ``t`` seconds: snapshot_t5, snapshot_t12p5."""
    return "snapshot_t" + f"{round(t, 3):g}".replace(".", "p").replace("-", "m")


def rotation(eta: np.ndarray) -> np.ndarray:
    """J1(eta2): body -> earth rotation, zyx Euler angles (eq. 1)."""
    phi, theta, psi = eta[3:6]
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    Rz = np.array([[cp, -sp, 0], [sp, cp, 0], [0, 0, 1]])
    Ry = np.array([[ct, 0, st], [0, 1, 0], [-st, 0, ct]])
    Rx = np.array([[1, 0, 0], [0, cf, -sf], [0, sf, cf]])
    return Rz @ Ry @ Rx


def view_of_points(pts: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) around the finite points, ``margin`` added; no axis thinner than a quarter of the widest."""
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    lo, hi = pts.min(axis=0) - margin, pts.max(axis=0) + margin
    width = np.maximum(hi - lo, 0.25 * (hi - lo).max())
    mid = (hi + lo) / 2
    return mid - width / 2, mid + width / 2


def scene_view(results, margin: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) of the 3-D view: the path, the reference, the region's extent at t = 0, the pipe."""
    config = results.config
    eta, eta_o = results.eta, results.outputs["eta_o"]
    pts = [eta[:, :3], eta_o[:, :3]]
    bounds = coordinate_bounds(config, results.t[:1])
    for j, entries in bounds.items():
        if j < 3:
            for lo, hi, _ in entries:
                for b in (lo[0], hi[0]):
                    if np.isfinite(b):
                        p = eta_o[0, :3].copy()
                        p[j] += b
                        pts.append(p[None])
    if config.pipe is not None:
        pipe = config.pipe
        r = pipe.large_diameter / 2
        y, z = pipe.center
        pts.append(np.array([[pipe.x_start, y - r, z - r], [pipe.x_end, y + r, z + r]]))
    points = np.vstack(pts)
    span = np.ptp(points[np.all(np.isfinite(points), axis=1)], axis=0)
    pad = margin if margin is not None else max(config.vehicle.hull_radius * 1.5, 0.08 * span.max())
    return view_of_points(points, pad)


def setup_axes(ax, view, z_up: bool) -> None:
    """Limits with equal scale on all axes, labels with units, the z direction spelt out."""
    lo, hi = view
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    if z_up:
        ax.set_zlim(lo[2], hi[2])
        ax.set_zlabel("$z$ [m]\n(NED depth, drawn increasing upward)", labelpad=6)
    else:
        ax.set_zlim(hi[2], lo[2])
        ax.set_zlabel("$z$ [m]\n(NED depth, increasing downward)", labelpad=6)
    ax.set_box_aspect(tuple(hi - lo))   # equal scale: spheres look round
    ax.set_xlabel("$x$ [m] (north)")
    ax.set_ylabel("$y$ [m] (east)")
    ax.tick_params(labelsize="x-small", pad=0)


def draw_pipe(ax, config, label: bool = True) -> list:
    """The two pipe sections as translucent cylinders, their diameters written on them."""
    pipe = config.pipe
    y0, z0 = pipe.center
    phi = np.linspace(0, 2 * np.pi, 41)
    artists = []
    big_x = sorted((pipe.joint_x, pipe.x_start))
    small_x = sorted((pipe.x_end, pipe.joint_x))
    for (x0, x1), diameter in ((big_x, pipe.large_diameter), (small_x, pipe.small_diameter)):
        r = diameter / 2
        X, P = np.meshgrid(np.linspace(x0, x1, 2), phi)
        surf = ax.plot_surface(X, y0 + r * np.cos(P), z0 + r * np.sin(P), color=PIPE_COLOR, alpha=0.10,
                               linewidth=0, shade=False)
        surf.set_gid("pipe")
        ring = ax.plot(np.full_like(phi, x0), y0 + r * np.cos(phi), z0 + r * np.sin(phi), color=PIPE_COLOR, lw=0.7)
        ring += ax.plot(np.full_like(phi, x1), y0 + r * np.cos(phi), z0 + r * np.sin(phi), color=PIPE_COLOR, lw=0.7)
        for line in ring:
            line.set_gid("pipe")
        artists += [surf, *ring]
        if label:
            text = ax.text((x0 + x1) / 2, y0, z0 - r * 1.08, f"Ø {diameter:g} m", ha="center", va="bottom",
                           fontsize="small", color="0.25", gid="pipe:label")
            artists.append(text)
    return artists


def sphere_wire(ax, center, radius: float, **style):
    """A wireframe sphere (a hull drawn lightly, e.g. one vehicle of a group)."""
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 17), np.linspace(0, np.pi, 9))
    return ax.plot_wireframe(center[0] + radius * np.cos(u) * np.sin(v), center[1] + radius * np.sin(u) * np.sin(v),
                             center[2] + radius * np.cos(v), **style)


def draw_vehicle(ax, eta_k: np.ndarray, radius: float, color=VEHICLE_COLOR) -> list:
    """ODIN as a sphere of its hull radius at eta_k, with an arrow along its body x axis."""
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 17), np.linspace(0, np.pi, 9))
    c = eta_k[:3]
    hull = ax.plot_surface(c[0] + radius * np.cos(u) * np.sin(v), c[1] + radius * np.sin(u) * np.sin(v),
                           c[2] + radius * np.cos(v), color=color, alpha=0.55, linewidth=0.2, edgecolor="0.3",
                           shade=True)
    hull.set_gid("vehicle")
    heading = rotation(eta_k)[:, 0] * 2.0 * radius
    arrow = ax.quiver(*c, *heading, color="k", linewidth=1.0, arrow_length_ratio=0.25)
    arrow.set_gid("vehicle:axis")
    return [hull, arrow]


def draw_instant(ax, results, k: int, view, S=None, path_to_k: bool = True) -> list:
    """Everything that moves at sample k: the path up to it, the region and the vehicle."""
    config = results.config
    eta, eta_o = results.eta, results.outputs["eta_o"]
    S = scaling_matrices(config, results.t[k:k + 1])[0] if S is None else S
    artists = []
    if path_to_k:
        artists += ax.plot(*eta[:k + 1, :3].T, color=PATH_COLOR, lw=1.3, gid="path")
    artists += draw_regions(ax, config, eta_o[k], S, view, REGION_COLOR)
    artists += draw_vehicle(ax, eta[k], config.vehicle.hull_radius)
    return artists


def _static(ax, results, view, z_up):
    config = results.config
    ax.plot(*results.outputs["eta_o"][:, :3].T, color="0.35", ls=":", lw=1.0, gid="reference")
    if config.pipe is not None:
        draw_pipe(ax, config)
    setup_axes(ax, view, z_up)


def _legend_handles(results):
    config = results.config
    handles = [Line2D([], [], color=PATH_COLOR, lw=1.3, label="vehicle path"),
               Line2D([], [], color="0.35", ls=":", label=r"reference point $\eta_o(t)$"),
               Patch(facecolor=REGION_COLOR, alpha=0.3, edgecolor=REGION_COLOR, label="desired region at $t$"),
               Patch(facecolor=VEHICLE_COLOR, alpha=0.6, edgecolor="0.3",
                     label=f"ODIN hull to scale (r = {config.vehicle.hull_radius:g} m)")]
    if config.pipe is not None:
        handles.append(Patch(facecolor=PIPE_COLOR, alpha=0.3, label="pipe"))
    return handles


def plot_snapshot(results, k: int, z_up: bool = False):
    """One instant: path up to t_k, the region at t_k, ODIN to scale (paper Figs. 5-8, 9-13)."""
    view = scene_view(results)
    fig = plt.figure(figsize=(7.2, 6.4))
    ax = fig.add_subplot(projection="3d")
    _static(ax, results, view, z_up)
    draw_instant(ax, results, k, view)
    ax.set_title(f"$t$ = {results.t[k]:g} s: path up to $t$, desired region and vehicle", pad=0)
    fig.legend(handles=_legend_handles(results), loc="lower center", ncol=3, frameon=False, fontsize="small",
               bbox_to_anchor=(0.5, 0.025))
    fig.subplots_adjust(left=0.0, right=0.93, bottom=0.12, top=0.95)
    return fig


def plot_snapshots(results, z_up: bool = False):
    """All configured instants side by side, one panel each, with one view for all."""
    view = scene_view(results)
    ks = instant_indices(results.config, results.t)
    n = len(ks)
    cols = n if n <= 3 else int(np.ceil(n / 2))
    rows = int(np.ceil(n / cols))
    fig = plt.figure(figsize=(4.4 * cols, 4.0 * rows + 1.0))
    for i, k in enumerate(ks):
        ax = fig.add_subplot(rows, cols, i + 1, projection="3d")
        _static(ax, results, view, z_up)
        draw_instant(ax, results, k, view)
        ax.set_title(f"$t$ = {results.t[k]:g} s", pad=0)
    fig.legend(handles=_legend_handles(results), loc="upper center", ncol=5, frameon=False, fontsize="small",
               bbox_to_anchor=(0.5, 1 - 0.42 / fig.get_figheight()))
    fig.suptitle("The vehicle and the desired region at the configured instants", y=0.995, va="top")
    fig.subplots_adjust(left=0.0, right=0.93, bottom=0.04, top=1 - 1.05 / fig.get_figheight(), wspace=0.15,
                        hspace=0.18)
    return fig


def plot_path(results, z_up: bool = False):
    """The whole path, the region and ODIN at every configured instant, in one view."""
    view = scene_view(results)
    fig = plt.figure(figsize=(7.6, 6.6))
    ax = fig.add_subplot(projection="3d")
    _static(ax, results, view, z_up)
    ax.plot(*results.eta[:, :3].T, color=PATH_COLOR, lw=1.3, gid="path")
    for k in instant_indices(results.config, results.t):
        draw_instant(ax, results, k, view, path_to_k=False)
        c = results.eta[k, :3]
        ax.text(c[0], c[1], c[2], f"  {results.t[k]:g} s", fontsize="x-small", color="0.15")
    ax.set_title("Vehicle path with the region and the vehicle at the configured instants", pad=0)
    fig.legend(handles=_legend_handles(results), loc="lower center", ncol=3, frameon=False, fontsize="small",
               bbox_to_anchor=(0.5, 0.02))
    fig.subplots_adjust(left=0.0, right=0.93, bottom=0.12, top=0.95)
    return fig


def plot_pipe(config, results):
    """The pipe in 3-D with the path, the region and ODIN at the instants, and the hull clearance.

    The first line of each axes is the vehicle's (path, clearance), so a group figure can relabel it.
    """
    from dataclasses import replace

    from .timeseries import clearance_axes

    results = replace(results, config=config) if results.config is None else results
    view = scene_view(results)
    fig = plt.figure(figsize=(13, 5.4))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    ax.plot(*results.eta[:, :3].T, color=PATH_COLOR, lw=1.3, gid="path", label="vehicle path")
    _static(ax, results, view, config.plots.z_up)
    for k in instant_indices(config, results.t):
        draw_instant(ax, results, k, view, path_to_k=False)
    ax.set_title("Pipe, desired region and vehicle at the configured instants", pad=0)
    clearance_axes(fig.add_subplot(1, 2, 2), results)
    fig.subplots_adjust(left=0.0, right=0.97, bottom=0.12, top=0.92, wspace=0.15)
    return fig
