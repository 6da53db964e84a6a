"""Metrics of a group run: per vehicle (the single-vehicle metrics) and for the group.

Group metrics: when all vehicles are inside together (entry and settle times, with the
same tolerance as a single run), the minimum pair distance over the run against r, hull
collisions (|p_i - p_j| < R_i + R_j), the Lyapunov check of eq. (G7)-(G8), and the final
region and pair errors (the packing limit shows as |dXi_i| > 0 with dXi_i + (gamma/alpha)
dRho_i = 0).
"""

from __future__ import annotations

import numpy as np

from ..config import Config
from ..metrics import _integral, compute_metrics, entry_times
from .simulation import FleetResults

__all__ = ["compute_fleet_metrics", "fleet_summary"]


def _per_vehicle(config: Config, results: FleetResults, i: int) -> dict:
    metrics = compute_metrics(config, results.vehicle(i))
    for group_level in ("lyapunov", "wall_time_s", "status", "message", "simulated_s", "samples",
                        "peaks_note", "entry_tolerance_meaning"):
        metrics.pop(group_level, None)
    if "pipe_clearance" in metrics and results.hull_radii is not None:   # this vehicle's own hull
        metrics["pipe_clearance"]["min_m"] += config.vehicle.hull_radius - float(results.hull_radii[i])
    return metrics


def compute_fleet_metrics(config: Config, results: FleetResults, weight: float = 1.0) -> dict:
    """The metrics of a fleet run's ``metrics.json`` (plain Python types).

    ``weight`` is gamma/alpha (the weight of dRho_i next to dXi_i, eq. G5).
    """
    t, out = results.t, results.outputs
    fleet, inside, hull_radii = config.fleet, results.inside, results.hull_radii
    if fleet is None or inside is None or hull_radii is None:
        raise ValueError("fleet metrics need a config with a fleet block and a fleet run's results")
    names = results.vehicle_names
    vehicles = {name: _per_vehicle(config, results, i) for i, name in enumerate(names)}
    first, settle, fraction = entry_times(t, inside.all(axis=1))
    lyapunov = compute_metrics(config, results.vehicle(0))["lyapunov"]   # V is the group's
    # V(t_k) - V(0) against the integral of the right side of (G8): the identity along the run
    V, V_dot = out["V"].ravel(), out["V_dot_bound"].ravel()
    integrated = np.r_[0.0, np.cumsum(0.5 * (V_dot[1:] + V_dot[:-1]) * np.diff(t))]
    gap = np.abs(V - V[0] - integrated)
    lyapunov.update(
        note="V of eq. (G7); V' = (G8) may be positive while the region shrinks and a pair term is active "
             "(the shrink work); non_increasing checks V itself",
        max_shrink_term=float((-out["shrink_work"]).max()),
        shrink_term_note="largest value of the last term of (G8), -(gamma/alpha) sum_i rho_i' S^-1 S' dEta_i "
                         "(>= 0 while a shrinking region presses pairs together)",
        integrated_identity_gap=float(gap.max() / max(np.abs(V).max(), 1e-300)),
        integrated_identity_note="max |V(t) - V(0) - integral of (G8)| / max |V| (trapezoid at the output "
                                 "step, so it measures sampling as well as the identity)")
    group = {"count": results.count, "all_inside": {"first_entry_s": first, "settle_s": settle,
                                                    "fraction_inside_after_entry": fraction},
             "lyapunov": lyapunov}
    settles = [m["all_inside"]["settle_s"] for m in vehicles.values()]
    group["last_vehicle_settle_s"] = None if any(s is None for s in settles) else max(settles)
    distance = out["pair_distance"]
    if distance.size and distance.shape[1]:
        k, p = np.unravel_index(int(np.argmin(distance)), distance.shape)
        i, j = results.pairs[p]
        contact = np.array([hull_radii[a] + hull_radii[b] for a, b in results.pairs])
        touching = distance < contact
        below = (distance < fleet.min_distance).any(axis=1).astype(float)
        group["pair_distance"] = {
            "min_m": float(distance[k, p]), "at_s": float(t[k]), "pair": [names[i], names[j]],
            "min_distance_m": fleet.min_distance,
            "min_over_r": float(distance[k, p] / fleet.min_distance),
            "time_below_r_s": _integral(t, below),
            "time_below_0.99r_s": _integral(t, (distance < 0.99 * fleet.min_distance).any(axis=1).astype(float)),
            "final_min_m": float(distance[-1].min()),
            "interacting_pairs": len(results.pairs),
        }
        group["hull_collisions"] = {
            "count_pairs": int(touching.any(axis=0).sum()),
            "first_s": float(t[np.argmax(touching.any(axis=1))]) if touching.any() else None,
            "collision_free": bool(not touching.any()),
            "note": "between pairs with a pair potential; contact when |p_i - p_j| < R_i + R_j",
        }
    dxi = out["dxi"][-1].reshape(results.count, 6)
    drho = out["drho"][-1].reshape(results.count, 6)
    group["final_region_error"] = {name: float(np.linalg.norm(dxi[i])) for i, name in enumerate(names)}
    group["final_combined_error"] = {name: float(np.linalg.norm(dxi[i] + weight * drho[i]))
                                     for i, name in enumerate(names)}
    return {
        "status": results.status, "message": results.message, "simulated_s": float(t[-1]),
        "samples": int(len(t)), "entry_tolerance": results.entry_tolerance,
        "fleet": group, "vehicles": vehicles,
        "wall_time_s": {k: float(v) for k, v in results.timings.items()},
    }


def fleet_summary(metrics: dict) -> str:
    """The CLI's few lines about a fleet run."""
    g = metrics["fleet"]
    lines = [f"status: {metrics['status']}  simulated {metrics['simulated_s']:.3g} s  "
             f"({g['count']} vehicles)"]
    tol = metrics["entry_tolerance"]
    for name, m in metrics["vehicles"].items():
        s = m["all_inside"]["settle_s"]
        lines.append(f"  {name:16s} " + (f"inside (tol {tol:g}) from {s:.2f} s" if s is not None
                                         else "not inside at the end of the run"))
    s = g["all_inside"]["settle_s"]
    lines.append("  group: " + (f"all inside together from {s:.2f} s" if s is not None
                                else "not all inside at the end"))
    if "pair_distance" in g:
        p = g["pair_distance"]
        lines.append(f"  min pair distance {p['min_m']:.3f} m (r = {p['min_distance_m']:g} m) "
                     f"at t = {p['at_s']:.2f} s, "
                     f"{' and '.join(p['pair'])}; hull collisions: {g['hull_collisions']['count_pairs']} pairs")
    ly = g["lyapunov"]
    lines.append(f"  V non-increasing: {ly['non_increasing']}  (V0 {ly['V0']:.4g}, final {ly['V_final']:.4g})")
    from ..cli import wall_time_line

    lines.append(wall_time_line(metrics["wall_time_s"]))
    return "\n".join(lines)
