"""Figures of a run, in the style of the paper's Figs. 3-13.

Each function takes the config and the results and returns a matplotlib
Figure; :func:`save_figures` writes them all (PNG, and PDF on request).
"""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import casadi as ca  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .config import Config  # noqa: E402
from .expressions import parse_expression  # noqa: E402
from .metrics import pipe_clearance  # noqa: E402
from .regions import COORDINATES  # noqa: E402
from .results import Results  # noqa: E402

#: the figures a run writes (without extension)
FIGURE_NAMES = ("errors", "errors_full", "path3d", "lyapunov", "parameters", "pipe")

__all__ = ["FIGURE_NAMES", "save_figures", "plot_errors", "plot_paths", "plot_pipe", "plot_lyapunov", "plot_parameters"]

UNITS = ["m", "m", "m", "rad", "rad", "rad"]


def _scaling_diagonal(config: Config, t: np.ndarray) -> np.ndarray:
    """S_jj(t) at the sample times, shape (len(t), 6)."""
    ts = ca.SX.sym("t")
    scaling = config.reference.scaling
    entries = [row[i] for i, row in enumerate(scaling)] if isinstance(scaling[0], list) else scaling
    fn = ca.Function("s", [ts], [ca.vertcat(*[parse_expression(e, {"t": ts}) for e in entries])])
    return np.array(fn.map(len(t))(t)).T


def _bounds(config: Config, t: np.ndarray) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Per coordinate, (lower, upper) bound of eta - eta_o implied by boxes and spheres."""
    S = _scaling_diagonal(config, t)
    bounds = {}

    def walk(entries):
        for r in entries:
            if r.type == "box":
                center = r.center or [0.0] * len(r.coordinates)
                for c, b, m in zip(r.coordinates, r.half_widths, center):
                    j = COORDINATES.index(c)
                    bounds[j] = ((m - b) / S[:, j], (m + b) / S[:, j])
            elif r.type in ("sphere",):
                center = r.center or [0.0] * len(r.coordinates)
                for c, m in zip(r.coordinates, center):
                    j = COORDINATES.index(c)
                    bounds.setdefault(j, ((m - r.radius) / S[:, j], (m + r.radius) / S[:, j]))
            elif r.type == "intersection":
                walk(r.regions)

    walk(config.regions)
    return bounds


def plot_errors(config: Config, results: Results, window: float | None = None):
    """eta - eta_o per coordinate with the region's +- bounds (paper Figs. 3-4)."""
    t = results.t
    keep = t <= window if window else np.ones_like(t, dtype=bool)
    err = results.eta - results.outputs["eta_o"]
    bounds = _bounds(config, t)
    fig, axes = plt.subplots(3, 2, figsize=(10, 8), sharex=True)
    for j, ax in enumerate(axes.T.ravel()):
        ax.plot(t[keep], err[keep, j], label=f"{COORDINATES[j]} - {COORDINATES[j]}_o")
        if j in bounds:
            lo, hi = bounds[j]
            ax.plot(t[keep], lo[keep], "r--", lw=1, label="region bound")
            ax.plot(t[keep], hi[keep], "r--", lw=1)
        ax.set_ylabel(f"{COORDINATES[j]} error [{UNITS[j]}]")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle(f"{config.name}: tracking errors and region bounds")
    fig.tight_layout()
    return fig


def _sphere_wire(ax, center, radius, **kw):
    """A wire sphere, or an axis-aligned ellipsoid when ``radius`` holds three semi-axes."""
    a, b, c = np.broadcast_to(np.asarray(radius, dtype=float), (3,))
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 24), np.linspace(0, np.pi, 12))
    ax.plot_wireframe(center[0] + a * np.cos(u) * np.sin(v), center[1] + b * np.sin(u) * np.sin(v),
                      center[2] + c * np.cos(v), **kw)


def _box_wire(ax, center, half, **kw):
    c, h = np.asarray(center), np.asarray(half)
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h + c
    for a in range(8):
        for b in range(a + 1, 8):
            if np.sum(np.abs(corners[a] - corners[b]) > 1e-12) == 1:
                ax.plot(*corners[[a, b]].T, **kw)


def _draw_regions(ax, config: Config, eta_o: np.ndarray, S: np.ndarray, color):
    def walk(entries):
        for r in entries:
            if r.type == "box":
                pos = [c for c in r.coordinates if c in ("x", "y", "z")]
                if len(pos) == 3:
                    center = dict(zip(r.coordinates, r.center or [0.0] * len(r.coordinates)))
                    half = dict(zip(r.coordinates, r.half_widths))
                    j = [COORDINATES.index(c) for c in ("x", "y", "z")]
                    _box_wire(ax, eta_o[j] + np.array([center[c] for c in "xyz"]) / S[j],
                              np.array([half[c] for c in "xyz"]) / S[j], color=color, lw=0.8)
            elif r.type == "sphere" and set(r.coordinates) == {"x", "y", "z"}:
                center = np.asarray(r.center or [0.0] * 3)
                _sphere_wire(ax, eta_o[:3] + center / S[:3], r.radius / S[0], color=color, lw=0.4, alpha=0.6)
            elif r.type == "ellipsoid" and set(r.coordinates) == {"x", "y", "z"}:
                center = dict(zip(r.coordinates, r.center or [0.0] * 3))
                axes = dict(zip(r.coordinates, r.semi_axes))
                _sphere_wire(ax, eta_o[:3] + np.array([center[c] for c in "xyz"]) / S[:3],
                             np.array([axes[c] for c in "xyz"]) / S[:3], color=color, lw=0.4, alpha=0.6)
            elif r.type == "intersection":
                walk(r.regions)

    walk(config.regions)


def _instant_indices(config: Config, t: np.ndarray) -> list[int]:
    instants = config.plots.instants or list(np.linspace(t[0], t[-1], 4))
    return sorted({int(np.argmin(np.abs(t - ti))) for ti in instants if ti <= t[-1] + 1e-9})


def plot_paths(config: Config, results: Results):
    """3-D path of the vehicle with the region at chosen instants (paper Figs. 5-8)."""
    t, eta, eta_o = results.t, results.eta, results.outputs["eta_o"]
    S = _scaling_diagonal(config, t)
    fig = plt.figure(figsize=(8, 7))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*eta[:, :3].T, "b", lw=1.2, label="vehicle")
    ax.plot(*eta_o[:, :3].T, "k:", lw=1, label="reference point eta_o")
    colors = plt.cm.viridis(np.linspace(0, 0.9, max(1, len(_instant_indices(config, t)))))
    for color, k in zip(colors, _instant_indices(config, t)):
        _draw_regions(ax, config, eta_o[k], S[k], color)
        ax.scatter(*eta[k, :3], color=color, s=30, label=f"t = {t[k]:.0f} s")
    _finish_3d(ax, eta, eta_o)
    ax.legend(fontsize=8)
    ax.set_title(f"{config.name}: path and region")
    return fig


def _finish_3d(ax, eta, eta_o):
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m] (down)")
    ax.invert_zaxis()  # NED: z points down, so depth increases downwards in the figure
    pts = np.vstack([eta[:, :3], eta_o[:, :3]])
    mid, span = pts.mean(axis=0), max(np.ptp(pts, axis=0).max(), 1.0) / 2
    ax.set_xlim(mid[0] - span, mid[0] + span)
    ax.set_ylim(mid[1] - span, mid[1] + span)
    ax.set_zlim(mid[2] + span, mid[2] - span)
    ax.set_box_aspect((1, 1, 1))


def plot_pipe(config: Config, results: Results):
    """Pipe, shrinking region and vehicle (paper Figs. 9-13), and the hull clearance vs time."""
    pipe = config.pipe
    t, eta, eta_o = results.t, results.eta, results.outputs["eta_o"]
    S = _scaling_diagonal(config, t)
    fig = plt.figure(figsize=(13, 5.5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    phi = np.linspace(0, 2 * np.pi, 40)
    for x0, x1, radius in ((pipe.joint_x, pipe.x_start, pipe.large_diameter / 2),
                           (pipe.x_end, pipe.joint_x, pipe.small_diameter / 2)):
        X, P = np.meshgrid(np.linspace(x0, x1, 12), phi)
        ax.plot_surface(X, pipe.center[0] + radius * np.cos(P), pipe.center[1] + radius * np.sin(P),
                        color="grey", alpha=0.12, linewidth=0)
    ax.plot(*eta[:, :3].T, "b", lw=1.2, label="vehicle centre")
    colors = plt.cm.viridis(np.linspace(0, 0.9, max(1, len(_instant_indices(config, t)))))
    for color, k in zip(colors, _instant_indices(config, t)):
        _draw_regions(ax, config, eta_o[k], S[k], color)
        _sphere_wire(ax, eta[k, :3], config.vehicle.hull_radius, color="b", lw=0.3, alpha=0.5)
        ax.scatter(*eta[k, :3], color=color, s=25, label=f"t = {t[k]:.0f} s")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m] (down)")
    span = max(pipe.large_diameter, 0.5 * abs(pipe.x_start - pipe.x_end))
    mid = np.array([(pipe.x_start + pipe.x_end) / 2, *pipe.center])
    ax.set_xlim(mid[0] - span, mid[0] + span)
    ax.set_ylim(mid[1] - span / 2, mid[1] + span / 2)
    ax.set_zlim(mid[2] + span / 2, mid[2] - span / 2)
    ax.set_box_aspect((2, 1, 1))   # equal scale on all axes: spheres look round
    ax.legend(fontsize=7)
    ax.set_title("pipe, region and vehicle")
    ax2 = fig.add_subplot(1, 2, 2)
    clearance = pipe_clearance(config, eta)
    ax2.plot(t, clearance, label="hull-to-wall clearance")
    ax2.axhline(0, color="r", lw=1, label="contact")
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel("clearance [m]")
    ax2.grid(alpha=0.3)
    ax2.legend()
    ax2.set_title(f"minimum clearance {clearance.min():.3f} m at t = {t[np.argmin(clearance)]:.2f} s")
    fig.tight_layout()
    return fig


def plot_lyapunov(config: Config, results: Results):
    """V(t) of eq. (20) on a log scale, with the right side of eq. (22)."""
    t, V, Vb = results.t, results.outputs["V"].ravel(), results.outputs["V_dot_bound"].ravel()
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    ax1.semilogy(t, np.maximum(V, 1e-300), "k", lw=1.5, label="V")
    for name, label in (("V_kinetic", "s'Ms/2"), ("V_potential", "P (region)"),
                        ("V_parameter", "dTheta' Ld^-1 dTheta/2")):
        if name in results.outputs:
            values = results.outputs[name].ravel()
            ax1.semilogy(t, np.where(values > 0, values, np.nan), lw=1, label=label)
    ax1.legend(fontsize=8)
    ax1.set_ylabel("V (eq. 20)")
    ax1.grid(alpha=0.3, which="both")
    ax2.semilogy(t, np.maximum(-Vb, 1e-300), color="C1")
    ax2.set_ylabel("-V' bound (eq. 22)")
    ax2.set_xlabel("t [s]")
    ax2.grid(alpha=0.3, which="both")
    fig.suptitle(f"{config.name}: Lyapunov function")
    fig.tight_layout()
    return fig


def plot_parameters(config: Config, results: Results, theta_true: np.ndarray):
    """theta_hat(t) / theta_d per adapted parameter."""
    fig, ax = plt.subplots(figsize=(8, 4.5))
    scale = np.where(np.abs(theta_true) > 0, theta_true, 1.0)
    for i, name in enumerate(results.parameter_names):
        ax.plot(results.t, results.theta_hat[:, i] / scale[i], label=name)
    ax.axhline(1.0, color="k", lw=0.8, ls=":")
    ratios = results.theta_hat / scale
    if ratios.size and np.nanmax(np.abs(ratios)) > 20:  # wind-up (the paper's gains): keep small values readable
        ax.set_yscale("symlog", linthresh=1.0)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("theta_hat / theta_d")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=3)
    ax.set_title(f"{config.name}: parameter estimates (eq. 18)")
    fig.tight_layout()
    return fig


def save_figures(config: Config, results: Results, theta_true: np.ndarray, out_dir: str | Path,
                 pdf: bool = False) -> list[Path]:
    """Write all figures of a run to ``out_dir``; returns the files written."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if len(results.t) < 2:
        return []
    figures = {
        "errors": plot_errors(config, results, config.plots.error_window),
        "errors_full": plot_errors(config, results),
        "path3d": plot_paths(config, results),
        "lyapunov": plot_lyapunov(config, results),
        "parameters": plot_parameters(config, results, theta_true),
    }
    if config.pipe is not None:
        figures["pipe"] = plot_pipe(config, results)
    written = []
    for name, fig in figures.items():
        written += write_figure(fig, out_dir, name, pdf)
    return written


def write_figure(fig, out_dir: Path, name: str, pdf: bool = False) -> list[Path]:
    """Save ``fig`` as ``out_dir/name.png`` (and ``.pdf``) atomically, close it; the files written."""
    written = []
    for ext in ("png", "pdf") if pdf else ("png",):
        path = out_dir / f"{name}.{ext}"
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        fig.savefig(tmp, dpi=110, format=ext)
        os.replace(tmp, path)
        written.append(path)
    plt.close(fig)
    return written
