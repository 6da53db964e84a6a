"""Region-scheduled damping: a region law that stops fighting the water inside the region.

The paper's law (17) damps the sliding vector s = v - v_r with a constant Kv, so
inside the region, where v_r = J^-1 (eta_o' - S^-1 S' d_eta) is the reference's
velocity, it opposes every velocity disturbance of the current as hard as a point
tracker does.  The scheduled law replaces -Kv s by

    -Kv(eta, t) s,   Kv(eta, t) = Kv_in + (Kv_out - Kv_in) w(eta, t)           (docs/energy_aware.md, eq. E1)

with Kv_out = ``controller.Kv`` and Kv_in = ``controller.damping_schedule.inside``.
The blend w is a C^1 function of the region functions, 0 on the inner and 1 on the
outer side of a layer of depth width_i at each boundary:

    sigma_i = f_i / sqrt(|df_i/d eta|^2 + eps^2)        first-order signed distance to f_i = 0 (m, rad)   (E2)
    u_i     = clip(1 + sigma_i / width_i, 0, 1)          layer inside:  from sigma_i = -width_i to 0
            = clip(sigma_i / width_i, 0, 1)              layer outside: from sigma_i = 0 to +width_i
    w_i     = 3 u_i^2 - 2 u_i^3                          C^1 smoothstep
    w       = 1 - prod_i (1 - w_i)                       1 as soon as any w_i = 1                           (E3)

sigma_i is the exact distance for half-spaces and, to first order, at every
boundary (sphere: (|d|^2 - r^2) / (2|d|)); its scale is the world's because the
gradient is taken in eta (df/d eta = df/d dEtaS S), like ``System.task_region``.
eps = 1e-12 only keeps sigma finite at a centre, where the gradient vanishes and
sigma -> -inf (w = 0).  Each w_i, hence w and Kv(eta, t), is C^1 in (eta, t);
v_r does not depend on it, so v_r' (eq. 12) is unchanged.

Optionally the inside part acts on a smooth dead band of s,

    damping = w Kv_out s + (1 - w) Kv_in (s - b tanh(s / b))                     (E4)

(per component, b = ``dead_band``), which ignores |s| << b inside the region.
Either way s' damping >= 0 component by component, so the Lyapunov derivative
of the paper's V stays V' = -s' damping - s' D s - alpha dXi' dXi <= 0 (E5); see
docs/energy_aware.md for the derivation and for which convergence argument holds.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

__all__ = ["DampingSchedule", "signed_distance", "smoothstep", "blend", "soft_dead_band"]

#: regularises |df/d eta| where it vanishes (the centre of a sphere or box coordinate)
GRADIENT_FLOOR = 1e-12


def signed_distance(f: ca.SX, grad_eta: ca.SX) -> ca.SX:
    """sigma_i = f_i / sqrt(|df_i/d eta|^2 + eps^2) per region function (eq. E2), world units."""
    return f / ca.sqrt(ca.sum2(grad_eta**2) + GRADIENT_FLOOR**2)


def smoothstep(u: ca.SX) -> ca.SX:
    """3 u^2 - 2 u^3 on clip(u, 0, 1): C^1, 0 below 0, 1 above 1."""
    c = ca.fmin(ca.fmax(u, 0), 1)
    return c**2 * (3 - 2 * c)


def blend(f: ca.SX, grad_eta: ca.SX, widths, layer: str = "inside") -> ca.SX:
    """w = 1 - prod_i (1 - w_i) (eq. E3), the layer of each f_i inside or outside its boundary."""
    sigma = signed_distance(f, grad_eta) / ca.DM(np.asarray(widths, dtype=float))
    if layer not in ("inside", "outside"):
        raise ValueError(f"layer must be 'inside' or 'outside', got {layer!r}")
    w_i = smoothstep(1 + sigma if layer == "inside" else sigma)
    outside_none = ca.SX(1)
    for i in range(w_i.numel()):
        outside_none = outside_none * (1 - w_i[i])
    return 1 - outside_none


def soft_dead_band(s: ca.SX, band) -> ca.SX:
    """s - b tanh(s / b) per component: ~s^3 / (3 b^2) for |s| << b, s - b sign(s) for |s| >> b."""
    b = ca.DM(np.asarray(band, dtype=float))
    return s - b * ca.tanh(s / b)


@dataclass
class DampingSchedule:
    """Kv_in (6), the blend width per region function, the optional dead band (6), the layer side."""

    inside: np.ndarray
    widths: np.ndarray
    dead_band: np.ndarray | list | None = None   # a list where its entries are runtime parameters (SX)
    layer: str = "inside"

    def damping(self, Kv_out: np.ndarray, s: ca.SX, f: ca.SX, grad_eta: ca.SX) -> tuple[ca.SX, ca.SX]:
        """(w, the damping force Kv(eta, t) s or eq. E4) for the law's tau = ... - damping."""
        w = blend(f, grad_eta, self.widths, self.layer)
        k_out = ca.DM(np.diag(Kv_out))
        k_in = ca.DM(np.asarray(self.inside, dtype=float))
        if self.dead_band is None:
            return w, (k_in + (k_out - k_in) * w) * s                           # eq. (E1)
        return w, w * k_out * s + (1 - w) * k_in * soft_dead_band(s, self.dead_band)   # eq. (E4)
