"""Robust modifications of the adaptive law (18): parameter projection, sigma- and e-modification.

The paper's theta_hat' = -Ld Yd^T s is a pure integrator of Yd^T s.  When
the plant departs from the model (thruster saturation, an unknown current),
s no longer goes to zero and theta_hat can drift without bound (parameter
wind-up); the Lyapunov argument (eq. 22) no longer applies.  The standard
remedies, all optional:

- **projection** onto a box lo_i <= theta_hat_i <= hi_i (Ioannou & Sun 1996,
  sec. 4.11; here in the smooth, Lipschitz per-coordinate form of Pomet &
  Praly 1992): an update that points out of the box is scaled down linearly
  across a layer of width eps_i = margin (hi_i - lo_i) inside each face and
  is zero on the face, so the box is forward invariant and the right side
  stays Lipschitz (RK4-friendly).  Inward updates are untouched.  With a
  diagonal Ld and the true theta_d inside the box shrunk by the layer, the
  modification only adds a non-positive term to V' (each term is
  (theta_hat_i - theta_i) (rate_i - u_i) / L_i <= 0), so eq. (22) becomes
  V' <= -s^T Kv s - s^T D s - alpha dXi^T dXi: the ideal-case guarantee survives.
- **sigma-modification** (Ioannou & Kokotovic 1983): theta_hat' = -Ld (Yd^T s + sigma (theta_hat - theta_0)),
  a leak toward a prior theta_0: bounded estimates, but a bias even without disturbance.
- **e-modification** (Narendra & Annaswamy 1987): the leak scaled by |s|,
  theta_hat' = -Ld (Yd^T s + sigma_e |s| (theta_hat - theta_0)): vanishes as s -> 0.

Leakage is applied first, then projection.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["project", "leak", "resolve_bounds"]


def resolve_bounds(spec, names: list[str], nominal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) per adapted parameter from a config ``projection.bounds`` entry.

    ``spec`` is either ``[a, b]`` (fractions of the nominal value, applied to all:
    the box between a*nominal and b*nominal) or a mapping name -> [lo, hi]
    (absolute; unnamed parameters are not projected: lo = -inf, hi = inf).
    """
    lo = np.full(len(names), -np.inf)
    hi = np.full(len(names), np.inf)
    if isinstance(spec, dict):
        for i, name in enumerate(names):
            if name in spec:
                lo[i], hi[i] = spec[name]
    else:
        a, b = spec
        ends = np.vstack([a * nominal, b * nominal])
        lo, hi = ends.min(axis=0), ends.max(axis=0)
        zero = nominal == 0
        lo[zero], hi[zero] = -np.inf, np.inf
    return lo, hi


def project(rate, theta_hat, lo: np.ndarray, hi: np.ndarray, margin: float) -> ca.SX:
    """Smooth box projection of an update ``rate`` at ``theta_hat`` (per coordinate).

    rate_i > 0: rate_i * clip((hi_i - theta_hat_i) / eps_i, 0, 1); rate_i < 0: the same at lo_i.
    Coordinates with an infinite bound on a side are not limited on that side.
    """
    out = []
    for i in range(theta_hat.numel()):
        u, th = rate[i], theta_hat[i]
        width = hi[i] - lo[i]
        eps = margin * width if np.isfinite(width) else margin * max(abs(lo[i]), abs(hi[i]), 1.0)
        up = ca.fmin(1, ca.fmax(0, (hi[i] - th) / eps)) if np.isfinite(hi[i]) else 1
        down = ca.fmin(1, ca.fmax(0, (th - lo[i]) / eps)) if np.isfinite(lo[i]) else 1
        out.append(ca.if_else(u > 0, u * up, u * down))
    return ca.vertcat(*out) if out else ca.SX(0, 1)


def leak(rate, theta_hat, s, Ld: np.ndarray, kind: str, gain: float, target: np.ndarray) -> ca.SX:
    """sigma-modification (kind 'sigma') or e-modification (kind 'e') of an update ``rate``."""
    offset = ca.DM(Ld) @ (theta_hat - ca.DM(target))
    if kind == "sigma":
        return rate - gain * offset
    if kind == "e":
        size = ca.sqrt(ca.sumsqr(s) + 1e-18)   # |s|, differentiable at s = 0
        return rate - gain * size * offset
    raise ValueError(f"unknown leakage type {kind!r} (use sigma or e)")
