"""The adaptive region tracking closed loop in plain NumPy, for the speed benchmark.

This is the baseline of ``benchmarks/speed.py``: the closed loop that
``regiontrack`` builds symbolically, written again the way a user without the
toolkit would write it -- straight from the equations, with NumPy arrays, one
function call per right-hand-side evaluation and an RK4 step on top:

- Li, Hou & Cheah (ICARCV 2010), ``shared/paper/SPEC.md``: eqs. (1)-(2) the
  plant, (5) the scaled error, (8)-(10) the region error, (11) the reference
  velocity, (12) its time derivative *by the hand formula*, (13) the sliding
  vector, (16)-(18) the regressor, control and adaptive laws;
- the ODIN model of ``shared/research/odin.md`` 4.1 (parameter table), 3.2-3.5
  (Coriolis, damping, restoring forces, zyx kinematics) and 4.2 (the 9-column
  regressor Y_d, typed in column by column).

Nothing here evaluates CasADi or the toolkit's expressions; the config is read as a plain
dict (the YAML file as :func:`regiontrack.config_source.read_yaml` returns it), and only the regions' numbers come
from the toolkit's one region interface (``Region.distance_form``: which coordinates,
centre and radius each f_i has).  What it covers is what the benchmark needs: the
paper's simulation-1 reference (eta_o(t) of the moving cube, S = I), regions whose
functions are |dEta_I - c|^2 - r^2 (box, sphere, cylinder, depth band) with optional
``potential_limit`` (bounded-gradient potential), and the 9 adapted parameters of odin.md 4.2.

Equation (12), by hand, for S = I (so S' = 0) and constant Hessians (boxes,
spheres, cylinders, depth bands)::

    v_r  = J^-1 w,                       w  = eta_o' - alpha dXi
    v_r' = (J^-1)' w + J^-1 (eta_o'' - alpha dXi')
    (J1^T)' = -S(nu2) J1^T               (J1' = J1 S(nu2), nu2 = [p q r])
    (T^-1)' = d T^-1/d phi * phi' + d T^-1/d theta * theta',   [phi' theta'] from eta' = J nu
    dXi' = sum_i k_i (a_i' grad f_i + a_i H_i dEta'),   dEta' = J nu - eta_o'
    a_i = min(max(0, f_i), L_i),  a_i' = grad f_i . dEta' if 0 < f_i < L_i else 0

Run this file to compare it with ``system.closed_loop`` of both cube configs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydantic import TypeAdapter

from regiontrack.config import RegionConfig

__all__ = ["ODIN_DEFAULTS", "ADAPTED", "NumpyClosedLoop", "rk4_step", "compare_with_casadi"]

#: odin.md 4.1, typed in (SI).
ODIN_DEFAULTS = {
    "m_T": 190.46, "I_T": 6.20, "d_Lt": 25.0, "d_Qh": 94.0, "d_Qz": 125.0, "d_Lr": 5.0, "d_Qr": 3.0,
    "W_minus_B": -9.81, "xgW_minus_xbB": 0.0, "ygW_minus_ybB": 0.0, "zgW_minus_zbB": 61.31,
}
#: odin.md 4.2: theta_d = [m_T, I_T, d_Lt, d_Qh, d_Qz, d_Lr, d_Qr, W-B, z_gW - z_bB].
ADAPTED = ["m_T", "I_T", "d_Lt", "d_Qh", "d_Qz", "d_Lr", "d_Qr", "W_minus_B", "zgW_minus_zbB"]

COORDS = ["x", "y", "z", "phi", "theta", "psi"]

#: The paper's simulation-1 reference, as the configs write it (whitespace removed).
PAPER_SIM1_ETA_O = ["5+sin(0.1*t)", "-2+cos(0.1*t)", "3+0.05*t", "0", "0", "0"]


@dataclass
class RegionFunction:
    """One f_i(dEta) = |dEta[idx] - c|^2 - r^2 (a box coordinate: one index; a sphere: several)."""

    idx: np.ndarray
    center: np.ndarray
    r2: float
    kp: float
    limit: float


#: a config's ``regions[i]`` (a plain dict) -> its schema model, whose ``to_region()`` is the Region
_REGION_ENTRY: TypeAdapter = TypeAdapter(RegionConfig)


def _broadcast(value, n):
    return [float(v) for v in np.broadcast_to(np.asarray(value, dtype=float), (n,))]


def _region_functions(entry: dict) -> list[RegionFunction]:
    """The functions of one config entry, from its Region's distance form (box, sphere, cylinder, depth
    band and intersections of them: f_i = |dEta[I] - c|^2 - r^2, the Hessians the hand formula needs)."""
    region = _REGION_ENTRY.validate_python(entry).to_region()
    form = region.distance_form()
    if form is None:
        raise NotImplementedError(f"the NumPy baseline has regions of the form |d - c|^2 - r^2 only, "
                                  f"not {region.kind!r}")
    return [RegionFunction(np.array(idx), np.array(c, dtype=float), float(r) ** 2, float(kp), float(limit))
            for (idx, c, r), kp, limit in zip(form, region.gains(), region.limits())]


def skew(a):
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


class NumpyClosedLoop:
    """x' = f(t, x), x = [eta (6); nu (6); theta_hat (9)], for one config dict."""

    def __init__(self, cfg: dict):
        ref = cfg["reference"]
        eta_o = ["".join(str(e).split()) for e in ref["eta_o"]]
        scaling = ref.get("scaling", [1] * 6)
        if eta_o != PAPER_SIM1_ETA_O or any(isinstance(s, list) or float(s) != 1.0 for s in scaling):
            raise NotImplementedError("the NumPy baseline has the paper's simulation-1 reference and S = I only")
        adaptation = cfg.get("adaptation", {})
        if list(adaptation.get("parameters", ADAPTED)) != ADAPTED:
            raise NotImplementedError(f"the NumPy baseline adapts exactly {ADAPTED}")
        vehicle = cfg.get("vehicle", {})
        if vehicle.get("structure"):
            raise NotImplementedError("the NumPy baseline has the default ODIN model structure only")
        p = dict(ODIN_DEFAULTS)
        p.update({k: float(v) for k, v in (vehicle.get("parameters") or {}).items()})
        self.p = p
        self.theta_true = np.array([p[n] for n in ADAPTED])
        # plant (true parameters), odin.md 4.1 and 3.1-3.4
        self.M_diag = np.array([p["m_T"]] * 3 + [p["I_T"]] * 3)
        self.d_lin = np.array([p["d_Lt"]] * 3 + [p["d_Lr"]] * 3)
        self.d_quad = np.array([p["d_Qh"], p["d_Qh"], p["d_Qz"], p["d_Qr"], p["d_Qr"], p["d_Qr"]])
        # controller
        ctrl = cfg["controller"]
        self.Kv = np.diag(np.asarray(ctrl["Kv"], dtype=float))
        self.alpha = float(ctrl.get("alpha", 1.0))
        self.Ld = np.diag(_broadcast(adaptation.get("gain", 10.0), len(ADAPTED)))
        self.functions = [f for entry in cfg["regions"] for f in _region_functions(entry)]

    # -- the paper's simulation-1 reference and its first two derivatives
    @staticmethod
    def reference(t):
        w = 0.1
        eta_o = np.array([5 + math.sin(w * t), -2 + math.cos(w * t), 3 + 0.05 * t, 0.0, 0.0, 0.0])
        eta_o_d = np.array([w * math.cos(w * t), -w * math.sin(w * t), 0.05, 0.0, 0.0, 0.0])
        eta_o_dd = np.array([-w * w * math.sin(w * t), -w * w * math.cos(w * t), 0.0, 0.0, 0.0, 0.0])
        return eta_o, eta_o_d, eta_o_dd

    # -- odin.md 4.2, column by column
    @staticmethod
    def regressor(eta, nu, nu_r, a):
        u, v, w, p, q, r = nu
        ur, vr, wr, pr, qr, rr = nu_r
        phi, theta = eta[3], eta[4]
        sf, cf, st, ct = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
        Y = np.zeros((6, 9))
        Y[:, 0] = [a[0] + qr * w - rr * v, a[1] + rr * u - pr * w, a[2] + pr * v - qr * u,
                   vr * w - wr * v, wr * u - ur * w, ur * v - vr * u]
        Y[:, 1] = [0, 0, 0, a[3] + qr * r - rr * q, a[4] + rr * p - pr * r, a[5] + pr * q - qr * p]
        Y[:, 2] = [ur, vr, wr, 0, 0, 0]
        Y[:, 3] = [abs(u) * ur, abs(v) * vr, 0, 0, 0, 0]
        Y[:, 4] = [0, 0, abs(w) * wr, 0, 0, 0]
        Y[:, 5] = [0, 0, 0, pr, qr, rr]
        Y[:, 6] = [0, 0, 0, abs(p) * pr, abs(q) * qr, abs(r) * rr]
        Y[:, 7] = [st, -ct * sf, -ct * cf, 0, 0, 0]
        Y[:, 8] = [0, 0, 0, ct * sf, st, 0]
        return Y

    def restoring(self, eta):
        """g(eta), odin.md 3.4, true parameters."""
        p = self.p
        wb, xw, yw, zw = p["W_minus_B"], p["xgW_minus_xbB"], p["ygW_minus_ybB"], p["zgW_minus_zbB"]
        sf, cf, st, ct = np.sin(eta[3]), np.cos(eta[3]), np.sin(eta[4]), np.cos(eta[4])
        return np.array([wb * st, -wb * ct * sf, -wb * ct * cf,
                         -yw * ct * cf + zw * ct * sf, zw * st + xw * ct * cf, -xw * ct * sf - yw * st])

    def known_part(self, eta):
        """y0: the restoring terms of the parameters that are not adapted (x_gW, y_gW)."""
        p = self.p
        xw, yw = p["xgW_minus_xbB"], p["ygW_minus_ybB"]
        sf, cf, st, ct = np.sin(eta[3]), np.cos(eta[3]), np.sin(eta[4]), np.cos(eta[4])
        return np.array([0, 0, 0, -yw * ct * cf, xw * ct * cf, -xw * ct * sf - yw * st])

    def __call__(self, t, x):
        return self.evaluate(t, x)

    def evaluate(self, t, x, details=False):
        """x' at (t, x); with ``details`` also v_r, v_r', dXi and which branch each f_i is on."""
        eta, nu, theta_hat = x[0:6], x[6:12], x[12:21]
        phi, theta, psi = eta[3], eta[4], eta[5]
        cf, sf = np.cos(phi), np.sin(phi)
        ct, st, tt = np.cos(theta), np.sin(theta), np.tan(theta)
        cp, sp = np.cos(psi), np.sin(psi)

        # (1) kinematics, odin.md 3.5
        J1 = np.array([[cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st],
                       [sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf],
                       [-st, ct * sf, ct * cf]])
        T = np.array([[1, sf * tt, cf * tt], [0, cf, -sf], [0, sf / ct, cf / ct]])
        T_inv = np.array([[1, 0, -st], [0, cf, ct * sf], [0, -sf, ct * cf]])
        J = np.zeros((6, 6))
        J[:3, :3], J[3:, 3:] = J1, T
        J_inv = np.zeros((6, 6))
        J_inv[:3, :3], J_inv[3:, 3:] = J1.T, T_inv
        eta_dot = J @ nu

        # (5) error (S = I) and its rate
        eta_o, eta_o_d, eta_o_dd = self.reference(t)
        d_eta = eta - eta_o
        d_eta_dot = eta_dot - eta_o_d

        # (8)-(10) region error dXi and its time derivative
        dxi = np.zeros(6)
        dxi_dot = np.zeros(6)
        branches = [0, 0, 0] if details else None     # inside, quadratic part, linear part
        for fn in self.functions:
            e = d_eta[fn.idx] - fn.center
            f = e @ e - fn.r2
            if details:
                branches[0 if f <= 0 else 1 if f < fn.limit else 2] += 1
            if f <= 0:
                continue                       # inside: max(0, f) = 0
            grad = 2 * e                       # df/d dEta on fn.idx
            e_dot = d_eta_dot[fn.idx]
            if f < fn.limit:
                a, a_dot = f, grad @ e_dot
            else:                              # bounded-gradient potential: a = L, constant
                a, a_dot = fn.limit, 0.0
            dxi[fn.idx] += fn.kp * a * grad
            dxi_dot[fn.idx] += fn.kp * (a_dot * grad + a * 2 * e_dot)   # Hessian of f is 2 I

        # (11) reference velocity, (12) its derivative by hand
        w = eta_o_d - self.alpha * dxi
        nu_r = J_inv @ w
        phi_d, theta_d = eta_dot[3], eta_dot[4]
        T_inv_dot = np.array([
            [0, 0, -ct * theta_d],
            [0, -sf * phi_d, -st * sf * theta_d + ct * cf * phi_d],
            [0, -cf * phi_d, -st * cf * theta_d - ct * sf * phi_d],
        ])
        J_inv_dot = np.zeros((6, 6))
        J_inv_dot[:3, :3] = -skew(nu[3:6]) @ J1.T
        J_inv_dot[3:, 3:] = T_inv_dot
        nu_r_dot = J_inv_dot @ w + J_inv @ (eta_o_dd - self.alpha * dxi_dot)

        # (13), (16)-(18)
        s = nu - nu_r
        Yd = self.regressor(eta, nu, nu_r, nu_r_dot)
        tau = -J.T @ dxi - self.Kv @ s + Yd @ theta_hat + self.known_part(eta)
        theta_hat_dot = -self.Ld @ Yd.T @ s

        # (2) the plant with the true parameters: M nu' = tau - C(nu) nu - D(nu) nu - g(eta)
        a1 = self.M_diag[:3] * nu[:3]
        a2 = self.M_diag[3:] * nu[3:]
        C_nu = np.concatenate([-np.cross(a1, nu[3:]), -np.cross(a1, nu[:3]) - np.cross(a2, nu[3:])])
        D_nu = (self.d_lin + self.d_quad * np.abs(nu)) * nu
        nu_dot = (tau - C_nu - D_nu - self.restoring(eta)) / self.M_diag
        x_dot = np.concatenate([eta_dot, nu_dot, theta_hat_dot])
        if details:
            return x_dot, {"vr": nu_r, "vr_dot": nu_r_dot, "dxi": dxi, "branches": branches}
        return x_dot


def rk4_step(f, xt, h):
    """One classical RK4 step on the augmented state [x; t] (as ``regiontrack.simulation.rk4_step``)."""
    x, t = xt[:-1], xt[-1]
    k1 = f(t, x)
    k2 = f(t + h / 2, x + h / 2 * k1)
    k3 = f(t + h / 2, x + h / 2 * k2)
    k4 = f(t + h, x + h * k3)
    return np.append(x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), t + h)


def compare_with_casadi(system, model: NumpyClosedLoop, n_random=6, extra=(), seed=0):
    """Relative difference of the NumPy closed loop from ``system.closed_loop`` (and of its
    hand-derived v_r' from the toolkit's AD v_r', output ``vr_dot`` of ``system.controller``).

    States: x0 at t = 0, ``n_random`` random states around the reference (inside and outside
    the regions, on both sides of a potential limit) at random times, and any ``extra``
    (t, x) pairs.  The error of each block (eta', nu', theta_hat', v_r') is
    ||numpy - casadi|| / ||casadi||.  Returns one dict per state: t, worst, errors, branches
    (how many f_i are inside / on the quadratic part / on the linear part of the potential).
    """
    closed_loop, x0, theta_true = system.closed_loop, system.x0, system.theta_true
    rng = np.random.default_rng(seed)
    states = [(0.0, np.asarray(x0, dtype=float))]
    for _ in range(n_random):
        t = rng.uniform(0, 65)
        eta_o = model.reference(t)[0]
        eta = eta_o + rng.normal(0, [0.5, 0.5, 0.5, 0.05, 0.05, 0.05]) * rng.choice([0.3, 1, 4])
        nu = rng.normal(0, [0.5, 0.5, 0.5, 0.2, 0.2, 0.2])
        theta_hat = theta_true * rng.uniform(0.3, 1.5, theta_true.size)
        states.append((t, np.concatenate([eta, nu, theta_hat])))
    states += [(float(t), np.asarray(x, dtype=float)) for t, x in extra]
    out = []
    for t, x in states:
        vr_dot = system.controller(t=t, eta=x[:6], v=x[6:12], theta_hat=x[12:])["vr_dot"]
        ref = np.concatenate([np.array(closed_loop(t, x)).ravel(), np.array(vr_dot).ravel()])
        x_dot, info = model.evaluate(t, x, details=True)
        got = np.concatenate([x_dot, info["vr_dot"]])
        n = x.size
        blocks = {"eta'": slice(0, 6), "nu'": slice(6, 12), "theta_hat'": slice(12, n), "v_r'": slice(n, n + 6)}
        errs = {k: float(np.linalg.norm(got[b] - ref[b]) / max(np.linalg.norm(ref[b]), 1e-300))
                for k, b in blocks.items()}
        out.append({"t": t, "worst": max(errs.values()), "errors": errs, "branches": info["branches"]})
    return out


if __name__ == "__main__":  # pragma: no cover - a manual check
    import pathlib

    import regiontrack as rt
    from regiontrack.config_source import read_yaml

    root = pathlib.Path(__file__).resolve().parents[1]
    for name in ("cube", "paper_cube"):
        # read as regiontrack reads it (YAML 1.2 floats: 1.0e5 is a number; PyYAML's safe_load says a string)
        cfg = read_yaml(root / "configs" / f"{name}.yaml")
        system = rt.build(cfg)
        model = NumpyClosedLoop(cfg)
        rows = compare_with_casadi(system, model)
        worst = max(r["worst"] for r in rows)
        print(f"{name}: NumPy vs system.closed_loop at {len(rows)} states, worst relative error {worst:.2e}")
        for r in rows:
            errs = "  ".join(f"{k} {v:.1e}" for k, v in r["errors"].items())
            print(f"  t = {r['t']:6.2f}  {errs}  (f_i inside/quadratic/linear: {r['branches']})")
