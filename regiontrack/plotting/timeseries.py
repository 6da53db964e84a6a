"""Signals over time: tracking errors with region bounds (paper Figs. 3-4), distance to each
region's boundary, forces and torques, velocities, the Lyapunov function, parameter estimates,
pipe clearance."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import NullLocator

from ..metrics import pipe_clearance, region_labels, thruster_limits
from ..regions import COORDINATES
from ..results import FORCE_NAMES, POSE_UNITS, VELOCITY_NAMES, VELOCITY_UNITS
from .regions import coordinate_bounds
from .style import COORD_TEX, FORCE_TEX, VELOCITY_TEX, error_label, parameter_label

__all__ = ["plot_errors", "plot_distance", "plot_forces", "plot_velocities", "plot_lyapunov",
           "plot_parameters", "plot_clearance", "clearance_axes"]

BOUND_COLOR = "#c0392b"


def _window(t, window):
    return t <= window + 1e-9 if window else np.ones_like(t, dtype=bool)


def _symlog_if_wide(ax, values, keep):
    """A symlog y axis when the peak dwarfs the late-time signal (the paper's gains: 1e7 N at t = 0)."""
    v = np.abs(values[keep])
    v = v[np.isfinite(v)]
    if v.size < 10:
        return
    late = np.percentile(v[len(v) // 2:], 99) if v.size > 20 else v.max()
    if v.max() > 1e3 * max(late, 1e-12):
        # linear within the late-time amplitude, logarithmic beyond; a tick every few decades
        bottom = int(np.ceil(np.log10(max(late, 1e-9))))
        top = int(np.ceil(np.log10(v.max())))
        ax.set_yscale("symlog", linthresh=10.0 ** bottom, linscale=0.6)
        step = max(1, (top - bottom + 2) // 3)
        decades = range(bottom + step if top - bottom > 2 else bottom, top + 1, step)   # none crowding 0
        ax.set_yticks(sorted([-(10.0 ** k) for k in decades] + [0.0] + [10.0 ** k for k in decades]))
        ax.yaxis.set_minor_locator(NullLocator())
        ax.set_ylim(-(10.0 ** top), 10.0 ** top)


def _legend_above(fig, axes, ncol=None, anchor=1.0):
    """One legend for the whole figure, above the panels (never over data)."""
    handles, labels = {}, []
    for ax in np.ravel(axes):
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in handles and not lab.startswith("_"):
                handles[lab] = h
                labels.append(lab)
    if labels:
        fig.legend([handles[lab] for lab in labels], labels, loc="upper center", ncol=ncol or min(len(labels), 6),
                   frameon=False, bbox_to_anchor=(0.5, anchor))


def plot_errors(results, window: float | None = None):
    """eta - eta_o per coordinate with the region's bounds shaded (paper Figs. 3-4)."""
    config = results.config
    t = results.t
    keep = _window(t, window)
    err = results.eta - results.outputs["eta_o"]
    bounds = coordinate_bounds(config, t)
    fig, axes = plt.subplots(3, 2, figsize=(9, 7.2), sharex=True)
    for j, ax in enumerate(axes.T.ravel()):
        c = COORDINATES[j]
        for k, (lo, hi, label) in enumerate(bounds.get(j, [])):
            lo_v, hi_v = np.where(np.isfinite(lo), lo, np.nan), np.where(np.isfinite(hi), hi, np.nan)
            band = ax.fill_between(t[keep], np.where(np.isfinite(lo), lo, -1e30)[keep],
                                   np.where(np.isfinite(hi), hi, 1e30)[keep], color=BOUND_COLOR, alpha=0.10,
                                   lw=0, label="inside the region", gid=f"bounds:{c}")
            band.set_gid(f"bounds:{c}")
            ax.plot(t[keep], lo_v[keep], "--", color=BOUND_COLOR, lw=0.9, gid=f"bounds:{c}", label="region bound")
            ax.plot(t[keep], hi_v[keep], "--", color=BOUND_COLOR, lw=0.9, gid=f"bounds:{c}")
            finite = np.concatenate([lo_v[keep][np.isfinite(lo_v[keep])], hi_v[keep][np.isfinite(hi_v[keep])]])
            if finite.size and k == 0:
                ax.annotate(label, xy=(1.0, finite.max()), xycoords=("axes fraction", "data"), ha="right",
                            va="bottom", fontsize="x-small", color=BOUND_COLOR)
        ax.plot(t[keep], err[keep, j], color="C0", label="tracking error")
        ax.set_ylabel(error_label(c, POSE_UNITS[j]))
        _fit_error_limits(ax, err[keep, j], bounds.get(j, []), keep)
    for ax in axes[-1]:
        ax.set_xlabel("$t$ [s]")
    span = f"0-{window:g} s" if window else f"0-{t[-1]:g} s"
    fig.suptitle(rf"Tracking error $\eta - \eta_o$ and region bounds, {span}", y=0.995, va="top")
    _legend_above(fig, axes, anchor=0.96)
    fig.tight_layout(rect=(0, 0.02, 1, 0.93))
    return fig


def _fit_error_limits(ax, e, bounds, keep):
    """y limits that show the error and the bounds, even when the bounds are infinite on one side."""
    values = [e[np.isfinite(e)]]
    for lo, hi, _ in bounds:
        for b in (lo[keep], hi[keep]):
            values.append(b[np.isfinite(b)])
    v = np.concatenate(values)
    if v.size:
        lo, hi = v.min(), v.max()
        pad = 0.08 * max(hi - lo, 1e-6)
        ax.set_ylim(lo - pad, hi + pad)


def plot_distance(results, window: float | None = None):
    """f_i / |df_i/d eta| per region function: about the distance outside (> 0) or inside (< 0)."""
    config = results.config
    t = results.t
    keep = _window(t, window)
    labels = region_labels(config)
    f, g = results.outputs["task_f"], results.outputs["task_grad_norm"]
    with np.errstate(divide="ignore", invalid="ignore"):
        distance = f / np.maximum(g, 1e-300)
    groups: dict[str, list[int]] = {}
    for i, label in enumerate(labels):
        groups.setdefault(label.split(".")[0].split(" ")[0] if "regions[" in label else label, []).append(i)
    n = len(groups)
    fig, axes = plt.subplots(n, 1, figsize=(8, 1.6 + 1.7 * n), sharex=True, squeeze=False)
    for ax, (group, idx) in zip(axes[:, 0], groups.items()):
        region = _region_at(config, group)
        for k, i in enumerate(idx):
            label = labels[i][len(group):].lstrip(".") or labels[i]
            label = f"${COORD_TEX[label]}$" if label in COORD_TEX else label
            ax.plot(t[keep], distance[keep, i], color=f"C{k}", label=label, gid=f"distance:{labels[i]}")
        ax.axhline(0, color=BOUND_COLOR, lw=0.9, ls="--", gid=f"boundary:{group}")
        d = distance[keep][:, idx]
        d = d[np.isfinite(d)]
        top = max(d.max(), 1e-3) if d.size else 1.0
        bottom = max(d.min(), -0.6 * top) if d.size else -1.0
        ax.set_ylim(bottom - 0.05 * (top - bottom), top + 0.05 * (top - bottom))
        ax.axhspan(ax.get_ylim()[0], 0, color=BOUND_COLOR, alpha=0.08, lw=0)
        ax.text(0.995, 0.03, "inside", transform=ax.transAxes, ha="right", va="bottom", fontsize="x-small",
                color=BOUND_COLOR)
        ax.set_ylabel(r"$f_i/\|\partial f_i/\partial\eta\|$" + "\n[m or rad]")
        ax.set_title(f"{group}: {region.type}", loc="left", fontsize="small")
        if len(idx) > 1:
            ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize="small", frameon=False)
    axes[-1, 0].set_xlabel("$t$ [s]")
    fig.suptitle("Distance to each region's boundary (first order; > 0 outside)", y=0.985)
    fig.tight_layout(rect=(0, 0.02, 1, 0.97))
    return fig


def _region_at(config, path: str):
    """The region config at a key path such as 'regions[1]' or 'regions[0].regions[2]'."""
    node = config
    for part in path.split("."):
        name, index = part.split("[")
        node = getattr(node, name)[int(index.rstrip("]"))]
    return node


def plot_forces(results, window: float | None = None):
    """Commanded force and torque tau (eq. 17); applied tau and thrusts with their limits where
    thrusters are on."""
    config = results.config
    t = results.t
    keep = _window(t, window)
    tau = results.outputs["tau"]
    thrusters = "thrust" in results.outputs and results.outputs["thrust"].shape[1] > 0
    rows = 3 if thrusters else 2
    fig, axes = plt.subplots(rows, 1, figsize=(8.5, 2.3 * rows + 0.8), sharex=True)
    for ax, cols, unit in ((axes[0], range(3), "N"), (axes[1], range(3, 6), "N m")):
        for k, j in enumerate(cols):
            ax.plot(t[keep], tau[keep, j], color=f"C{k}", label=f"${FORCE_TEX[FORCE_NAMES[j]]}$", gid="tau")
            if "tau_applied" in results.outputs:
                ax.plot(t[keep], results.outputs["tau_applied"][keep, j], color=f"C{k}", ls=":", lw=1.0,
                        gid="tau_applied", label="applied (after thrusters)" if k == 0 else None)
        _symlog_if_wide(ax, tau[:, list(cols)], keep)
        ax.set_ylabel(("force" if unit == "N" else "torque") + f" [{unit}]")
        ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize="small", frameon=False)
    if thrusters:
        ax = axes[2]
        thrust = results.outputs["thrust"]
        for j in range(thrust.shape[1]):
            ax.plot(t[keep], thrust[keep, j], lw=0.9, gid="thrust")
        limits = thruster_limits(config)
        if limits is not None:
            lim = float(np.max(limits))
            for sign in (1, -1):
                ax.axhline(sign * lim, color=BOUND_COLOR, ls="--", lw=0.9, gid="thrust_limit",
                           label="thruster limit" if sign > 0 else None)
        ax.set_ylabel("thrust per thruster [N]")
        ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize="small", frameon=False)
    axes[-1].set_xlabel("$t$ [s]")
    fig.suptitle(r"Control force and torque $\tau$ (eq. 17)", y=0.98)
    fig.tight_layout(rect=(0, 0.02, 1, 0.97))
    return fig


def plot_velocities(results, window: float | None = None):
    """Body velocities v and the reference velocity v_r (eq. 11)."""
    t = results.t
    keep = _window(t, window)
    v, vr = results.v, results.outputs["vr"]
    fig, axes = plt.subplots(2, 1, figsize=(8.5, 5.6), sharex=True)
    for ax, cols in ((axes[0], range(3)), (axes[1], range(3, 6))):
        for k, j in enumerate(cols):
            name = VELOCITY_TEX[VELOCITY_NAMES[j]]
            ax.plot(t[keep], v[keep, j], color=f"C{k}", label=f"${name}$", gid="v")
            ax.plot(t[keep], vr[keep, j], color=f"C{k}", ls="--", lw=1.0, label=f"${name}_r$", gid="vr")
        _symlog_if_wide(ax, np.hstack([v[:, list(cols)], vr[:, list(cols)]]), keep)
        ax.set_ylabel(("linear" if cols[0] == 0 else "angular") + f" [{VELOCITY_UNITS[cols[0]]}]")
        ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), ncol=2, fontsize="small", frameon=False)
    axes[-1].set_xlabel("$t$ [s]")
    fig.suptitle(r"Body velocity $v$ (solid) and reference velocity $v_r$ (dashed, eq. 11)", y=0.98)
    fig.tight_layout(rect=(0, 0.02, 1, 0.97))
    return fig


def _positive(values):
    return np.where(values > 0, values, np.nan)


def plot_lyapunov(results, window: float | None = None):
    """V (eq. 20) as V - V(t_end), each of its terms on its own log axis, and -V' (eq. 22)."""
    t = results.t
    keep = _window(t, window)
    out = results.outputs
    V = out["V"].ravel()
    panels = [(V - V[-1], r"$V - V(t_{end})$", "V")]
    for key, label in (("V_kinetic", r"$\frac{1}{2}s^T M s$"), ("V_potential", r"$P$ (region, eq. 8)"),
                       ("V_parameter", r"$\frac{1}{2}\tilde\theta^T L_d^{-1}\tilde\theta$")):
        if key in out:
            panels.append((out[key].ravel(), label, key))
    panels.append((-out["V_dot_bound"].ravel(), r"$-\dot V$ bound (eq. 22)", "V_dot_bound"))
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 1.55 * len(panels) + 1.0), sharex=True)
    for ax, (values, label, gid) in zip(axes, panels):
        shown = _positive(values)[keep]
        ax.plot(t[keep], shown, color="k" if gid == "V" else "C0", gid=f"lyapunov:{gid}")
        finite = shown[np.isfinite(shown)]
        if finite.size and finite.max() > 10 * finite.min():   # a log axis only where it spans decades
            ax.set_yscale("log")
        ax.set_ylabel(label + (" [W]" if gid == "V_dot_bound" else " [J]"), fontsize="small")
        ax.grid(alpha=0.3, which="both")
        if not np.any(values[keep] > 0):
            ax.text(0.5, 0.5, "identically 0", transform=ax.transAxes, ha="center", va="center", color="0.4")
    axes[-1].set_xlabel("$t$ [s]")
    nonincreasing = results.metrics["lyapunov"].get("non_increasing") if results.config is not None else None
    note = {True: "non-increasing at every sample", False: "increases somewhere", None: ""}[nonincreasing]
    fig.suptitle(f"Lyapunov-like function V (eq. 20) and its terms; V is {note}" if note else
                 "Lyapunov-like function V (eq. 20) and its terms", y=0.985)
    fig.tight_layout(rect=(0, 0.02, 1, 0.975))
    return fig


def plot_parameters(results, theta_true=None, window: float | None = None):
    """theta_hat(t) / theta_d per adapted parameter (eq. 18)."""
    t = results.t
    keep = _window(t, window)
    theta_true = results.theta_true if theta_true is None else theta_true
    scale = np.where(np.abs(theta_true) > 0, theta_true, 1.0)
    ratios = results.theta_hat / scale
    fig, ax = plt.subplots(figsize=(8.5, 4.6))
    for i, name in enumerate(results.parameter_names):
        label = parameter_label(name)
        ax.plot(t[keep], ratios[keep, i], label=label[:-1] + r"\,/\,\mathrm{true}$", lw=1.1, gid=f"theta:{name}")
    ax.axhline(1.0, color="k", lw=0.8, ls=":", label="true value")
    if ratios.size and np.nanmax(np.abs(ratios)) > 20:  # wind-up (the paper's gains): keep small values readable
        ax.set_yscale("symlog", linthresh=1.0)
    ax.set_xlabel("$t$ [s]")
    ax.set_ylabel(r"$\hat\theta_i / \theta_i$ [1]")
    ax.set_title(r"Adapted parameter estimates $\hat\theta$ relative to the true values (eq. 18)")
    ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize="small", frameon=False)
    fig.tight_layout(rect=(0, 0.02, 1, 1))
    return fig


def plot_clearance(results):
    """Hull-to-wall clearance in the pipe over time."""
    fig, ax = plt.subplots(figsize=(8, 3.6))
    clearance_axes(ax, results)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    return fig


def clearance_axes(ax, results):
    """Draw the hull-to-wall clearance over time into ``ax`` (its first line is the clearance)."""
    config = results.config
    t = results.t
    clearance = pipe_clearance(config, results.eta)
    ax.plot(t, clearance, label="hull-to-wall clearance", gid="clearance")
    ax.axhline(0, color=BOUND_COLOR, lw=1, ls="--", label="contact", gid="contact")
    k = int(np.argmin(clearance))
    ax.plot(t[k], clearance[k], "o", color=BOUND_COLOR, ms=4)
    ax.annotate(f"min {clearance[k]:.3f} m at {t[k]:.2f} s", (t[k], clearance[k]), textcoords="offset points",
                xytext=(8, 8), fontsize="small")
    side = np.sign(results.outputs["eta_o"][:, 0] - config.pipe.joint_x)
    crossing = np.flatnonzero(side[1:] != side[:-1])
    if crossing.size:
        ax.axvline(t[crossing[0] + 1], color="0.6", lw=0.8, ls=":",
                   label=f"reference passes the joint (x = {config.pipe.joint_x:g} m)")
    ax.set_xlabel("$t$ [s]")
    ax.set_ylabel("clearance [m]")
    ax.set_title(f"Clearance between ODIN's hull (radius {config.vehicle.hull_radius:g} m) and the pipe wall")
    ax.legend(loc="upper right", fontsize="small", framealpha=0.85)
