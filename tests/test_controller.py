"""The region tracking law (eqs. 8-18) and the Lyapunov identity (eqs. 20-22).

- the controller outputs against a NumPy re-derivation of eqs. (5), (8)-(11), (13), (17), (18), (20);
- v_r' (eq. 12, by AD) against central differences of v_r along eta' = J(eta) v;
- the theorem as an identity: dV/dt along the closed loop (AD of V composed with x_dot, and
  central differences of V along x_dot) equals -s^T Kv s - s^T D s - alpha dXi^T dXi,
  at random states inside and outside the region, for many regions and scalings.
"""

from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

import regiontrack as rt

from test_model import np_regressor9  # the odin.md 4.2 columns, written out once
from conftest import lyapunov_derivative, minimal_config

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
N_STATES = 200
IDENTITY_RTOL = 1e-9
VR_DOT_RTOL = 1e-6


# ----------------------------------------------------------------------------- configs
ORIENTATION_BOX = {"type": "box", "coordinates": ["phi", "theta", "psi"],
                   "half_widths": [0.05, 0.05, 0.05], "kp": [700, 700, 700]}

# constant non-diagonal, non-symmetric S (couplings inside S1, inside S2 and across)
S_FULL = [
    [1.0, 0.3, 0.0, 0.0, 0.0, 0.1],
    [0.0, 1.2, -0.2, 0.0, 0.0, 0.0],
    [0.1, 0.0, 0.9, 0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0, 1.0, 0.2, 0.0],
    [0.0, 0.0, 0.0, 0.0, 1.0, 0.0],
    [0.0, 0.05, 0.0, -0.1, 0.0, 1.1],
]
# time-varying non-diagonal S(t): det S1 = 1.2 (1 + 0.05 t) + 0.006 sin(0.1 t) > 0
S_FULL_T = [
    ["1 + 0.05*t", "0.2*sin(0.1*t)", 0, 0, 0, 0],
    [0, 1, 0.3, 0, 0, 0],
    [0.1, 0, 1.2, 0, 0, 0],
    [0, 0, 0, 1, "0.1*cos(0.2*t)", 0],
    [0, 0, 0, 0, 1, 0],
    [0, 0, 0, 0, 0, "1 + 0.02*t"],
]

CONFIG_CASES = {
    "paper_cube": CONFIGS / "paper_cube.yaml",
    "paper_pipe": CONFIGS / "paper_pipe.yaml",
    "full_S_constant": minimal_config(
        reference={"eta_o": ["5 + sin(0.1*t)", "-2 + cos(0.1*t)", "3 + 0.05*t", 0, 0, "0.01*t"],
                   "scaling": S_FULL}),
    "full_S_time_varying": minimal_config(
        reference={"eta_o": ["5 - 0.1*t", "-2", "3 + 0.2*sin(0.3*t)", 0, 0, 0], "scaling": S_FULL_T},
        regions=[{"type": "sphere", "radius": 1.2, "kp": 2000}, ORIENTATION_BOX]),
    "sphere_and_box": minimal_config(
        reference={"eta_o": ["5 - 0.1*t", -2, 3, 0, 0, 0], "scaling": ["1 + 0.1*t"] * 3 + [1, 1, 1]},
        regions=[{"type": "sphere", "radius": 1.2, "kp": 2000},
                 {"type": "box", "coordinates": ["x", "y", "z", "psi"], "half_widths": [1.0, 0.5, 0.8, 0.1],
                  "kp": [300, 300, 300, 50], "center": [0.2, 0, 0, 0]}]),
    "ellipsoid": minimal_config(
        reference={"eta_o": ["2 + 0.3*t", "sin(0.2*t)", "3", 0, 0, "0.1*t"],
                   "scaling": ["1 + 0.5*sin(0.1*t)", 1, "exp(0.01*t)", 1, 1, 1]},
        regions=[{"type": "ellipsoid", "semi_axes": [1.5, 0.6, 0.4], "kp": 800, "center": [0.1, 0, -0.1]},
                 ORIENTATION_BOX]),
    "cylinder": minimal_config(
        reference={"eta_o": ["0.2*t", -2, 3, 0, 0, 0], "scaling": [1, "1 + 0.05*t", "1 + 0.05*t", 1, 1, 1]},
        regions=[{"type": "cylinder", "axis": "x", "radius": 0.9, "kp": 1500, "center": [0.1, -0.2]}]),
    "half_space": minimal_config(
        regions=[{"type": "half_space", "normal": {"x": 1.0, "z": -0.5, "psi": 0.3}, "offset": 0.2,
                  "kp": 400}]),
    "depth_band": minimal_config(
        reference={"eta_o": ["t", 0, "2 + 0.1*t", 0, 0, 0], "scaling": [1, 1, "2 - exp(-0.1*t)", 1, 1, 1]},
        regions=[{"type": "depth_band", "z_min": -0.5, "z_max": 0.7, "kp": 900}, ORIENTATION_BOX]),
    "intersection": minimal_config(
        regions=[{"type": "intersection", "regions": [
            {"type": "sphere", "radius": 1.0, "kp": 1000},
            {"type": "half_space", "normal": {"y": 1.0}, "offset": 0.3, "kp": 200},
            {"type": "depth_band", "z_min": -0.4, "z_max": 0.6, "kp": 500}]},
            ORIENTATION_BOX]),
    "subset_adapted": minimal_config(
        vehicle={"parameters": {"xgW_minus_xbB": 0.5, "ygW_minus_ybB": -0.3}},
        adaptation={"parameters": ["m_T", "d_Lt", "W_minus_B"], "gain": [5, 10, 20],
                    "initial_estimate": {"m_T": 100.0, "d_Lt": 10.0}},
        controller={"Kv": [300, 200, 100, 20, 10, 5], "alpha": 2.5},
        reference={"eta_o": ["5 - 0.1*t", -2, 3, 0, 0, 0], "scaling": ["1 + 0.1*t"] * 3 + [1, 1, 1]},
        regions=[{"type": "sphere", "radius": 1.2, "kp": 2000}, ORIENTATION_BOX]),
    "potential_limit": minimal_config(
        regions=[{"type": "box", "half_widths": [0.3, 0.3, 0.3, 0.05, 0.05, 0.05],
                  "kp": [1000, 1000, 1000, 3000, 3000, 3000], "potential_limit": 0.02}]),
    "potential_limit_mixed": minimal_config(
        reference={"eta_o": ["5 - 0.1*t", -2, 3, 0, 0, 0], "scaling": ["1 + 0.1*t"] * 3 + [1, 1, 1]},
        regions=[{"type": "intersection", "potential_limit": 0.5, "regions": [
                     {"type": "sphere", "radius": 1.2, "kp": 2000},
                     {"type": "half_space", "normal": {"x": 1.0}, "offset": 0.5, "kp": 100}]},
                 dict(ORIENTATION_BOX, potential_limit=0.001),
                 {"type": "cylinder", "axis": "z", "radius": 1.0, "kp": 300}]),
    "nothing_adapted": minimal_config(
        adaptation={"parameters": []},
        regions=[{"type": "sphere", "radius": 0.8, "kp": 1000}, ORIENTATION_BOX]),
}

# The same laws with numbers marked as runtime parameters (config ``parameters:``): built with
# those numbers symbolic, then evaluated at a random p (each marked number scaled by a factor
# in [0.7, 1.3]); every test over CONFIG_CASES runs on these too.
_PAPER_CUBE = rt.load_config(CONFIGS / "paper_cube.yaml").model_dump()
CONFIG_CASES.update({
    "paper_cube_p": dict(_PAPER_CUBE, parameters=["controller.Kv", "controller.alpha", "adaptation.gain",
                                                  "regions[0]"]),
    "subset_adapted_p": dict(CONFIG_CASES["subset_adapted"],
                             parameters=["vehicle.parameters", "adaptation.initial_estimate", "controller.Kv",
                                         "regions[0].radius", "regions[1].kp", "reference.eta_o[1]",
                                         "reference.eta_o[2]", "reference.scaling[3]"]),
    "waypoints_p": minimal_config(
        reference={"waypoints": {"times": [0, 20, 35, 65],
                                 "poses": [[5, -2, 3, 0, 0, 0], [6, -1, 3.5, 0.05, 0, 0.2],
                                           [5.5, -2.5, 4, 0, -0.05, 0.1], [5, -2, 4.5, 0, 0, 0]]},
                   "scaling": ["1 + 0.1*t"] * 3 + [1, 1, 1]},
        regions=CONFIG_CASES["potential_limit_mixed"]["regions"],
        parameters=["reference.waypoints", "regions", "controller.Kv"]),
})


def random_parameters(system, seed=0):
    """Each marked number scaled by a random factor in [0.7, 1.3] (keeps signs and orderings
    of a box or band; waypoint times are moved by at most 30 % of the smallest gap)."""
    rng = np.random.default_rng(seed)
    p = system.parameter_vector()
    paths = system.parameter_layout.element_paths
    factor = rng.uniform(0.7, 1.3, p.size)
    times = np.array(["waypoints.times" in path for path in paths])
    if times.any():
        gap = np.diff(p[times]).min()
        moved = p[times] + 0.15 * gap * rng.uniform(-1, 1, times.sum())
        factor[times] = 1.0
        p[times] = moved
    return system.parameter_vector(dict(zip(paths, p * factor)))


@lru_cache(maxsize=None)
def get_system(name):
    system = rt.build(CONFIG_CASES[name])
    return system.bind(random_parameters(system)) if system.is_parametric else system


@lru_cache(maxsize=None)
def vdot_function(name):
    """(t, x) -> (dV/dt along closed_loop by AD, V_dot_bound, V)."""
    return lyapunov_derivative(get_system(name))


# ----------------------------------------------------------------------------- NumPy helpers
from oracles import J as np_J  # noqa: E402  (kinematics from elementary rotations)


class NumpyLaw:
    """Eqs. (5), (8)-(11), (13), (17), (18), (20), (22) written out for the two paper configs."""

    def __init__(self, which, limit=np.inf):
        self.which = which
        self.limit = limit
        if which == "paper_cube":
            self.b = np.array([0.3, 0.3, 0.3, 0.05, 0.05, 0.05])
            self.kp = np.array([1000, 1000, 1000, 3000, 3000, 3000.0])
            self.Kv = np.diag([500, 500, 500, 10, 10, 10.0])
        else:
            self.kp = np.array([2000, 700, 700, 700.0])
            self.Kv = np.diag([300, 300, 300, 50, 50, 50.0])
        self.alpha = 1.0
        self.Ld = 10 * np.eye(9)
        self.theta = np.array([190.46, 6.20, 25, 94, 125, 5, 3, -9.81, 61.31])

    def reference(self, t):
        if self.which == "paper_cube":
            eta_o = np.array([5 + np.sin(0.1 * t), -2 + np.cos(0.1 * t), 3 + 0.05 * t, 0, 0, 0])
            eta_o_dot = np.array([0.1 * np.cos(0.1 * t), -0.1 * np.sin(0.1 * t), 0.05, 0, 0, 0])
            S, S_dot = np.eye(6), np.zeros((6, 6))
        else:
            eta_o = np.array([5 - 0.1 * t, -2, 3, 0, 0, 0])
            eta_o_dot = np.array([-0.1, 0, 0, 0, 0, 0])
            S = np.diag([1 + 0.1 * t] * 3 + [1.0] * 3)
            S_dot = np.diag([0.1] * 3 + [0.0] * 3)
        return eta_o, eta_o_dot, S, S_dot

    def region(self, d):
        """f_i(dEtaS) and their gradients (rows)."""
        if self.which == "paper_cube":
            return d**2 - self.b**2, np.diag(2 * d)
        f = np.array([d[:3] @ d[:3] - 1.2**2, *(d[3:] ** 2 - 0.05**2)])
        G = np.zeros((4, 6))
        G[0, :3] = 2 * d[:3]
        for i in range(3):
            G[1 + i, 3 + i] = 2 * d[3 + i]
        return f, G

    def vr(self, t, eta):
        eta_o, eta_o_dot, S, S_dot = self.reference(t)
        d_eta = eta - eta_o
        f, G = self.region(S @ d_eta)
        active = np.minimum(np.maximum(0, f), self.limit)  # bounded-gradient shape if limit < inf
        dxi = G.T @ (self.kp * active)
        beyond = 0.0 if np.isinf(self.limit) else 2 * self.limit * np.maximum(0, f - self.limit)
        P = 0.5 * np.sum(self.kp * (active**2 + beyond))
        Sinv = np.linalg.inv(S)
        Jinv = np.linalg.inv(np_J(eta))
        vr = Jinv @ (eta_o_dot - Sinv @ S_dot @ d_eta) - self.alpha * Jinv @ Sinv @ dxi
        return vr, dxi, f, P, S, eta_o

    def vr_dot(self, t, eta, v, h=1e-4):
        """d vr / dt along eta' = J v, by a Richardson-extrapolated central difference."""
        eta_dot = np_J(eta) @ v

        def central(k):
            return (self.vr(t + k, eta + k * eta_dot)[0] - self.vr(t - k, eta - k * eta_dot)[0]) / (2 * k)

        return (4 * central(h) - central(2 * h)) / 3

    def all(self, t, eta, v, theta_hat):
        vr, dxi, f, P, S, eta_o = self.vr(t, eta)
        a = self.vr_dot(t, eta, v)
        s = v - vr
        J = np_J(eta)
        Y = np_regressor9(eta, v, vr, a)
        tau = -J.T @ S.T @ dxi - self.Kv @ s + Y @ theta_hat
        theta_hat_dot = -self.Ld @ Y.T @ s
        M = np.diag([190.46] * 3 + [6.20] * 3)
        Dv = np.diag(np.array([25, 25, 25, 5, 5, 5.0]) + np.array([94, 94, 125, 3, 3, 3.0]) * np.abs(v))
        d_theta = theta_hat - self.theta
        V = 0.5 * s @ M @ s + P + 0.5 * d_theta @ np.linalg.inv(self.Ld) @ d_theta
        V_bound = -s @ self.Kv @ s - s @ Dv @ s - self.alpha * dxi @ dxi
        return dict(vr=vr, dxi=dxi, f=f, P=P, eta_o=eta_o, vr_dot=a, s=s, tau=tau,
                    theta_hat_dot=theta_hat_dot, V=V, V_dot_bound=V_bound)


# ----------------------------------------------------------------------------- sampling
def controller_outputs(system, t, x):
    out = system.controller(t=t, eta=x[:6], v=x[6:12], theta_hat=x[12:])
    return {k: np.array(v).ravel() for k, v in out.items()}


def boundary_distance(system, t, x):
    """min_i |f_i| / |grad f_i| in dEtaS: a distance to the nearest boundary (and to the
    potential limit f_i = limit_i, where dXi has its other kink)."""
    f = controller_outputs(system, t, x)["f"]
    G = np.linalg.norm(np.array(system.monitor(t, x)[1]), axis=1)
    limits = np.array([lim for region in system.regions for lim in region.limits()])
    kink = np.minimum(np.abs(f), np.abs(f - limits))
    return np.min(kink / np.maximum(G, 1e-300))


def sample_states(name, n=N_STATES, seed=0, min_distance=0.0):
    """n states (t, x) around eta_o(t), a mix of inside and outside the region, with random
    velocities and estimates; states closer than min_distance to a boundary are redrawn."""
    system = get_system(name)
    rng = np.random.default_rng(seed)
    duration = system.config.simulation.duration
    states, inside = [], []
    while len(states) < n:
        t = rng.uniform(0, duration)
        eta_o = controller_outputs(system, t, system.x0)["eta_o"]
        spread = np.exp(rng.uniform(np.log(0.05), np.log(3.0)))
        eta = eta_o + spread * rng.normal(0, 1, 6) * np.r_[0.5, 0.5, 0.5, 0.05, 0.05, 0.05]
        eta[4] = np.clip(eta[4], -1.2, 1.2)
        v = rng.normal(0, 1, 6) * np.r_[0.5, 0.5, 0.5, 0.2, 0.2, 0.2]
        theta_hat = system.theta_true * rng.uniform(0.2, 1.8, system.n_theta)
        x = np.r_[eta, v, theta_hat]
        if min_distance and boundary_distance(system, t, x) < min_distance:
            continue
        states.append((t, x))
        inside.append(bool(np.all(controller_outputs(system, t, x)["f"] <= 0)))
    return states, np.array(inside)


# ----------------------------------------------------------------------------- NumPy re-derivation
def numpy_law_at(which, system):
    """NumpyLaw(which) with the gains and box of a (bound) parametric system's config."""
    law, cfg = NumpyLaw(which), system.config
    law.Kv, law.alpha = np.diag(cfg.controller.Kv), cfg.controller.alpha
    law.Ld = np.diag(np.broadcast_to(cfg.adaptation.gain, (9,)))
    law.b, law.kp = np.array(cfg.regions[0].half_widths), np.broadcast_to(cfg.regions[0].kp, (6,))
    return law


@pytest.mark.parametrize("name, law", [("paper_cube", NumpyLaw("paper_cube")),
                                       ("paper_pipe", NumpyLaw("paper_pipe")),
                                       ("potential_limit", NumpyLaw("paper_cube", limit=0.02)),
                                       ("paper_cube_p", None)])
def test_controller_matches_numpy_rederivation(name, law):
    system = get_system(name)
    if law is None:   # the runtime-parameter case: the NumPy law with the numbers of p
        law = numpy_law_at("paper_cube", system)
        assert not np.allclose(law.Kv, NumpyLaw("paper_cube").Kv)
    states, inside = sample_states(name, n=60, seed=1, min_distance=1e-3)
    assert inside.sum() >= 5 and (~inside).sum() >= 5
    if np.isfinite(law.limit):  # some states beyond the limit, some between boundary and limit
        fs = np.array([controller_outputs(system, t, x)["f"] for t, x in states])
        assert (fs > law.limit).any() and ((fs > 0) & (fs < law.limit)).any()
    for t, x in states:
        eta, v, theta_hat = x[:6], x[6:12], x[12:]
        got = controller_outputs(system, t, x)
        V, V_bound = (float(z) for z in system.lyapunov(t, x))
        got.update(V=V, V_dot_bound=V_bound)
        ref = law.all(t, eta, v, theta_hat)
        for key, tol in [("eta_o", 1e-14), ("f", 1e-12), ("dxi", 1e-12), ("P", 1e-12), ("vr", 1e-12),
                         ("s", 1e-12), ("V", 1e-12), ("V_dot_bound", 1e-12),
                         ("vr_dot", 1e-6), ("tau", 1e-6), ("theta_hat_dot", 1e-6)]:
            r, g = np.atleast_1d(ref[key]), np.atleast_1d(got[key])
            scale = max(np.linalg.norm(r), 1e-12)
            assert np.linalg.norm(g - r) <= tol * scale, (key, t, x, g, r)


@pytest.mark.parametrize("name", ["paper_cube", "paper_pipe", "sphere_and_box"])
def test_inside_the_region_the_region_terms_vanish(name):
    system = get_system(name)
    states, inside = sample_states(name, n=100, seed=2)
    assert inside.any()
    for (t, x), ins in zip(states, inside):
        out = controller_outputs(system, t, x)
        if ins:
            assert np.all(out["dxi"] == 0) and out["P"] == 0
        else:
            assert out["P"] > 0 and np.linalg.norm(out["dxi"]) > 0


@pytest.mark.parametrize("name", ["paper_cube", "full_S_time_varying", "subset_adapted"])
def test_reference_velocity_depends_on_t_and_eta_only(name):
    """v_r(t, eta) (eq. 11); v_r' is linear in v and independent of theta_hat (eq. 12)."""
    system = get_system(name)
    rng = np.random.default_rng(3)
    for t, x in sample_states(name, n=20, seed=3)[0]:
        base = controller_outputs(system, t, x)
        y = x.copy()
        y[6:] = y[6:] * rng.uniform(-3, 3, y.size - 6)
        other = controller_outputs(system, t, y)
        assert np.array_equal(base["vr"], other["vr"])
        # v_r' at v = a v1 + b v2 is a vr'(v1) + b vr'(v2) + (1 - a - b) vr'(0) (affine in v)
        v1, v2 = x[6:12], rng.normal(size=6)
        a1, a2 = 0.7, -1.9
        def vr_dot(v):
            return controller_outputs(system, t, np.r_[x[:6], v, y[12:]])["vr_dot"]
        combo = a1 * vr_dot(v1) + a2 * vr_dot(v2) + (1 - a1 - a2) * vr_dot(np.zeros(6))
        assert np.allclose(vr_dot(a1 * v1 + a2 * v2), combo, rtol=1e-9, atol=1e-9 * np.abs(combo).max())


# ----------------------------------------------------------------------------- v_r' by finite differences
def vr_dot_fd_errors(name, n=N_STATES // 2, seed=4, h=1e-6):
    """Relative gaps between AD v_r' and a central difference of v_r along eta' = J(eta) v."""
    system = get_system(name)
    states, inside = sample_states(name, n=n, seed=seed, min_distance=1e-4)
    errors = []
    for t, x in states:
        eta, v = x[:6], x[6:12]
        eta_dot = np_J(eta) @ v

        def vr(tt, ee):
            return np.array(system.controller(tt, ee, v, x[12:])[3]).ravel()

        fd = (vr(t + h, eta + h * eta_dot) - vr(t - h, eta - h * eta_dot)) / (2 * h)
        ad = controller_outputs(system, t, x)["vr_dot"]
        errors.append(np.linalg.norm(ad - fd) / max(np.linalg.norm(ad), 1e-12))
    return np.array(errors), inside


@pytest.mark.parametrize("name", list(CONFIG_CASES))
def test_vr_dot_matches_finite_differences(name):
    errors, inside = vr_dot_fd_errors(name)
    assert inside.any() and (~inside).any()
    assert errors.max() < VR_DOT_RTOL, errors.max()


# ----------------------------------------------------------------------------- the theorem
@pytest.fixture(scope="module", params=list(CONFIG_CASES))
def identity(request):
    name = request.param
    states, inside = sample_states(name, seed=5)
    F = vdot_function(name)
    rows = np.array([[float(z) for z in F(t, x)] for t, x in states])  # V_dot (AD), bound, V
    return name, states, inside, rows


def test_lyapunov_identity_holds_by_ad(identity):
    """dV/dt along the closed loop = -s^T Kv s - s^T D s - alpha dXi^T dXi (eq. 22, as an equality)."""
    name, states, inside, rows = identity
    assert len(states) == N_STATES
    assert inside.sum() >= 10 and (~inside).sum() >= 10, (name, inside.sum())
    V_dot, bound, V = rows.T
    residual = np.abs(V_dot - bound) / np.abs(bound)
    assert residual.max() < IDENTITY_RTOL, (name, residual.max())
    assert np.all(bound < 0) and np.all(V >= 0)


def test_lyapunov_identity_by_finite_differences(identity):
    """The same identity without AD: central difference of V along the straight line x + h x_dot."""
    name, states, _, rows = identity
    system = get_system(name)
    checked = 0
    for (t, x), (_, bound, V) in list(zip(states, rows))[:: N_STATES // 20]:
        if boundary_distance(system, t, x) < 1e-3:  # V is C^1 but not C^2 on a boundary
            continue
        x_dot = np.array(system.closed_loop(t, x)).ravel()
        h = 1e-5 * abs(V / bound)  # a small fraction of V's own time scale
        Vp = float(system.lyapunov(t + h, x + h * x_dot)[0])
        Vm = float(system.lyapunov(t - h, x - h * x_dot)[0])
        fd = (Vp - Vm) / (2 * h)
        assert abs(fd - bound) <= 1e-6 * abs(bound), (name, t, fd, bound)
        checked += 1
    assert checked >= 10


def test_subset_adaptation_has_a_nonzero_known_part():
    system = get_system("subset_adapted")
    assert system.parameter_names == ["m_T", "d_Lt", "W_minus_B"]
    assert np.allclose(system.theta_hat0, [100.0, 10.0, -9.81])  # unnamed: the true value
    rng = np.random.default_rng(6)
    y0 = np.array(system.regressor(rng.normal(size=6) * 0.5, rng.normal(size=6), rng.normal(size=6),
                                   rng.normal(size=6))[1]).ravel()
    assert np.linalg.norm(y0) > 1.0
    # Ld = diag(gain): theta_hat' = -Ld Yd^T s
    t, x = sample_states("subset_adapted", n=1, seed=7)[0][0]
    out = controller_outputs(system, t, x)
    Yd = np.array(system.regressor(x[:6], x[6:12], out["vr"], out["vr_dot"])[0])
    assert np.allclose(out["theta_hat_dot"], -np.diag([5, 10, 20.0]) @ Yd.T @ out["s"], rtol=1e-12)
