"""Energy-aware region tracking (issue 14): region-scheduled damping and sliding-mode baselines.

Checked against:
- the blend w and the scheduled damping force re-derived in NumPy (box and sphere formulas);
- the theorem as an identity for the scheduled law: AD of V along the closed loop equals
  -s' Kv(eta, t) s - s' D s - alpha dXi' dXi (or the dead-band form) to 1e-9 relative, at random
  states deep inside (w = 0), in the blend layer (0 < w < 1) and outside (w = 1), plus central
  differences of V along the flow;
- the sliding-mode laws: tau written out in NumPy from the point tracker's s, v_r, v_r' and the
  regressor, and the identity d(s'Ms/2)/dt = -s'(D + Kv)s - s' switching(s) (+ s'z) that the
  exact equivalent control gives on the ideal plant (C skew-symmetric), by AD.
"""

import copy
from functools import lru_cache

import casadi as ca
import numpy as np
import pytest

import regiontrack as rt
from regiontrack.config import ConfigError
from conftest import configured, lyapunov_derivative, minimal_config

IDENTITY_RTOL = 1e-9
STATES_PER_CLASS = 15

SPHERE_PIPE = dict(
    reference={"eta_o": ["5 - 0.1*t", -2, "3 + 0.2*sin(0.3*t)", 0, 0, 0],
               "scaling": ["1 + 0.1*t"] * 3 + [1, 1, 1]},
    regions=[{"type": "sphere", "radius": 1.2, "kp": 2000},
             {"type": "box", "coordinates": ["phi", "theta", "psi"], "half_widths": [0.05, 0.05, 0.05],
              "kp": 700}])

CASES = {
    # the paper's cube with Kv_in = 0 (the law leans on D inside), one width for all functions
    "cube_zero_inside": minimal_config(controller={
        "Kv": [500, 500, 500, 10, 10, 10], "alpha": 1,
        "damping_schedule": {"inside": [0, 0, 0, 0, 0, 0], "width": 0.1}}),
    # shrinking sphere + attitude box, a width per region and a partial Kv_in
    "sphere_partial_inside": minimal_config(controller={
        "Kv": [300, 300, 300, 20, 20, 20], "alpha": 1.5,
        "damping_schedule": {"inside": [50, 50, 50, 5, 5, 5], "width": [0.3, 0.02]}}, **SPHERE_PIPE),
    # the dead band on s inside (eq. E4), with a potential limit on the regions
    "sphere_dead_band": minimal_config(controller={
        "Kv": [300, 300, 300, 20, 20, 20], "alpha": 1,
        "damping_schedule": {"inside": [300, 300, 300, 20, 20, 20], "width": [0.3, 0.02],
                             "dead_band": [0.05, 0.05, 0.05, 0.02, 0.02, 0.02]}},
        **{**SPHERE_PIPE, "regions": [dict(r, potential_limit=0.5) for r in SPHERE_PIPE["regions"]]}),
    # the layer outside the boundary (w = 0 on it, where the paper's law parks the vehicle)
    "sphere_outside_layer": minimal_config(controller={
        "Kv": [300, 300, 300, 20, 20, 20], "alpha": 1,
        "damping_schedule": {"inside": [0, 0, 0, 0, 0, 0], "width": [0.3, 0.02], "layer": "outside"}},
        **SPHERE_PIPE),
}


@lru_cache(maxsize=None)
def system_of(name):
    return rt.build(CASES[name])


@lru_cache(maxsize=None)
def blend_function(name):
    law = system_of(name).law
    return ca.Function("w", [law.t, law.eta], [law.blend])


def states_by_class(name, seed=0):
    """STATES_PER_CLASS states (t, x) with w = 0, with 0 < w < 1 and with w = 1 each."""
    system, w_of = system_of(name), blend_function(name)
    rng = np.random.default_rng(seed)
    duration = system.config.simulation.duration
    found = {"inside": [], "layer": [], "outside": []}
    eta_o_of = ca.Function("eta_o", [system.law.t], [system.law.eta_o])
    tries = 0
    while min(len(v) for v in found.values()) < STATES_PER_CLASS:
        tries += 1
        assert tries < 200_000, {k: len(v) for k, v in found.items()}
        t = rng.uniform(0, duration)
        spread = np.exp(rng.uniform(np.log(0.02), np.log(2.0)))
        eta = np.array(eta_o_of(t)).ravel() + spread * rng.normal(0, 1, 6) * np.r_[0.5, 0.5, 0.5, 0.03, 0.03, 0.03]
        w = float(w_of(t, eta))
        kind = "inside" if w == 0 else "outside" if w == 1 else "layer"
        if len(found[kind]) >= STATES_PER_CLASS:
            continue
        v = rng.normal(0, 1, 6) * np.r_[0.3, 0.3, 0.3, 0.1, 0.1, 0.1]
        theta_hat = system.theta_true * rng.uniform(0.2, 1.8, system.n_theta)
        found[kind].append((t, np.r_[eta, v, theta_hat]))
    return found


# ----------------------------------------------------------------------------- the blend, in NumPy
def np_blend_sphere_pipe(t, eta, widths, layer="inside"):
    """w of SPHERE_PIPE (eqs. E2, E3) written out: sphere in S(t)-scaled position, attitude box."""
    s = 1 + 0.1 * t
    d = eta - np.array([5 - 0.1 * t, -2, 3 + 0.2 * np.sin(0.3 * t), 0, 0, 0])
    p = s * d[:3]
    f = [p @ p - 1.2**2] + [a**2 - 0.05**2 for a in d[3:]]
    grad = [2 * s * np.linalg.norm(p)] + [2 * abs(a) for a in d[3:]]   # |df/d eta|
    width = [widths[0]] + [widths[1]] * 3
    w_in = 1.0
    for fi, gi, wi in zip(f, grad, width):
        u = np.clip((layer == "inside") + fi / np.hypot(gi, 1e-12) / wi, 0, 1)
        w_in *= 1 - (3 * u**2 - 2 * u**3)
    return 1 - w_in


@pytest.mark.parametrize("name, layer", [("sphere_partial_inside", "inside"), ("sphere_outside_layer", "outside")])
def test_blend_matches_numpy_and_spans_zero_to_one(name, layer):
    w_of = blend_function(name)
    found = states_by_class(name, seed=1)
    for kind, states in found.items():
        for t, x in states:
            w = float(w_of(t, x[:6]))
            assert w == pytest.approx(np_blend_sphere_pipe(t, x[:6], [0.3, 0.02], layer), abs=1e-13)
            assert {"inside": w == 0, "outside": w == 1, "layer": 0 < w < 1}[kind]


def test_blend_is_one_on_and_outside_the_boundary_and_zero_deep_inside():
    """Along a ray from the centre of the cube's box: w = 0 deeper than the width, 1 past the boundary,
    monotone and C^1 in between (its AD slope matches central differences and vanishes at both ends)."""
    system = system_of("cube_zero_inside")
    law = system.law
    w_of = ca.Function("w", [law.t, law.eta], [law.blend, ca.jacobian(law.blend, law.eta)])
    eta_o = np.array(ca.Function("o", [law.t], [law.eta_o])(0.0)).ravel()
    direction = np.r_[1.0, 0, 0, 0, 0, 0]
    r = np.linspace(0.0, 0.45, 901)                   # box half-width 0.3, width 0.1
    w = np.array([float(w_of(0.0, eta_o + ri * direction)[0]) for ri in r])
    slope = np.array([float(w_of(0.0, eta_o + ri * direction)[1] @ direction) for ri in r])
    # first-order distance (x^2 - b^2)/(2|x|) = -width at x = 0.2162 (not 0.2: a box function is quadratic)
    edge = -0.1 + np.sqrt(0.01 + 0.09)
    assert np.all(w[r < edge] == 0) and np.all(w[r > edge + 1e-3] > 0) and np.all(w[r >= 0.3] == 1)
    assert np.all(np.diff(w) >= 0)
    h = 1e-6
    for ri in [0.23, 0.25, 0.27, 0.29]:
        fd = (float(w_of(0.0, eta_o + (ri + h) * direction)[0]) - float(w_of(0.0, eta_o + (ri - h) * direction)[0])) / (2 * h)
        assert fd == pytest.approx(float(w_of(0.0, eta_o + ri * direction)[1] @ direction), rel=1e-6)
    assert abs(slope[np.searchsorted(r, 0.3)]) < 1e-9    # C^1 at the boundary
    assert slope.max() > 5                               # it does rise


@pytest.mark.parametrize("name", ["sphere_partial_inside", "sphere_dead_band"])
def test_scheduled_tau_matches_numpy(name):
    """tau(scheduled) - tau(constant Kv) = (Kv - Kv(eta, t)) s, or eq. E4 with the dead band."""
    scheduled = system_of(name)
    cfg = rt.load_config(CASES[name]).model_dump()
    ds = cfg["controller"].pop("damping_schedule")
    constant = rt.build(cfg)
    Kv = np.asarray(cfg["controller"]["Kv"])
    k_in = np.asarray(ds["inside"])
    for states in states_by_class(name, seed=2).values():
        for t, x in states[:5]:
            a = scheduled.controller(t, x[:6], x[6:12], x[12:])
            b = constant.controller(t, x[:6], x[6:12], x[12:])
            s = np.array(a[2]).ravel()
            w = np_blend_sphere_pipe(t, x[:6], ds["width"])
            if ds.get("dead_band") is None:
                damping = (k_in + (Kv - k_in) * w) * s
            else:
                band = np.asarray(ds["dead_band"])
                damping = w * Kv * s + (1 - w) * k_in * (s - band * np.tanh(s / band))
            expected = np.array(b[0]).ravel() + Kv * s - damping
            assert np.allclose(np.array(a[0]).ravel(), expected, rtol=1e-10, atol=1e-9)


# ----------------------------------------------------------------------------- the theorem
@pytest.mark.parametrize("name", list(CASES))
def test_lyapunov_identity_holds_for_the_scheduled_law(name):
    """dV/dt along the closed loop (AD) = -s' Kv(eta, t) s - s' D s - alpha dXi' dXi, in all three zones."""
    system = system_of(name)
    F = lyapunov_derivative(system)
    for kind, states in states_by_class(name, seed=3).items():
        rows = np.array([[float(z) for z in F(t, x)] for t, x in states])
        V_dot, bound, V = rows.T
        residual = np.abs(V_dot - bound) / np.abs(bound)
        assert residual.max() < IDENTITY_RTOL, (name, kind, residual.max())
        assert np.all(bound < 0) and np.all(V >= 0), (name, kind)


def test_lyapunov_identity_by_finite_differences_in_the_layer():
    """Without AD: central differences of V along x + h x_dot in the blend layer (where w varies)."""
    name = "sphere_partial_inside"
    system = system_of(name)
    checked = 0
    for t, x in states_by_class(name, seed=4)["layer"][:8]:
        V, bound = (float(z) for z in system.lyapunov(t, x))
        x_dot = np.array(system.closed_loop(t, x)).ravel()
        h = 1e-5 * abs(V / bound)
        fd = (float(system.lyapunov(t + h, x + h * x_dot)[0]) - float(system.lyapunov(t - h, x - h * x_dot)[0])) / (2 * h)
        assert abs(fd - bound) <= 1e-6 * abs(bound), (t, fd, bound)
        checked += 1
    assert checked == 8


def test_inside_with_zero_inner_damping_only_the_water_damps():
    """Deep inside with Kv_in = 0: V' = -s' D s exactly (dXi = 0, no Kv) -- the argument needs D > 0."""
    system = system_of("cube_zero_inside")
    D = rt.build(CASES["cube_zero_inside"]).model
    for t, x in states_by_class("cube_zero_inside", seed=5)["inside"][:5]:
        out = system.controller(t, x[:6], x[6:12], x[12:])
        s, dxi = np.array(out[2]).ravel(), np.array(out[5]).ravel()
        Dv = np.array(ca.evalf(D.damping_matrix(ca.DM(D.parameter_values), ca.DM(x[6:12]))))
        assert np.all(dxi == 0)
        assert float(system.lyapunov(t, x)[1]) == pytest.approx(-s @ Dv @ s, rel=1e-12)


# ----------------------------------------------------------------------------- off by default
def test_schedule_with_inside_equal_to_kv_is_the_paper_law():
    """Kv_in = Kv makes Kv(eta, t) = Kv whatever w: tau and x_dot equal the paper law's."""
    cfg = configured("cube_ocean", controller={"damping_schedule": {"inside": [500, 500, 500, 20, 20, 20],
                                                                    "width": [0.1, 0.02]}})
    a, b = rt.build(cfg), rt.build(configured("cube_ocean"))
    rng = np.random.default_rng(6)
    for _ in range(20):
        t = rng.uniform(0, 60)
        x = b.x0 + rng.normal(0, 0.3, b.nx) * np.r_[np.ones(12), np.zeros(b.nx - 12)]
        assert np.allclose(np.array(a.closed_loop(t, x)), np.array(b.closed_loop(t, x)), rtol=1e-12, atol=1e-10)
    assert b.law.blend is None and b.law.damping is None


@pytest.mark.parametrize("controller, message", [
    ({"type": "point", "damping_schedule": {"inside": [0] * 6, "width": 0.1}}, "damping_schedule"),
    ({"damping_schedule": {"inside": [0] * 6, "width": [0.1, 0.2, 0.3]}}, "controller.damping_schedule.width"),
    ({"damping_schedule": {"inside": [-1, 0, 0, 0, 0, 0], "width": 0.1}}, "inside"),
    ({"type": "smc"}, "sliding_mode"),
    ({"type": "stsmc", "sliding_mode": {"gain": [1] * 6, "layer": 0.1}}, "integral_gain"),
    ({"type": "smc", "sliding_mode": {"gain": [1] * 6, "layer": 0.1, "integral_gain": [1] * 6}}, "integral_gain"),
    ({"sliding_mode": {"gain": [1] * 6, "layer": 0.1}}, "sliding_mode"),
])
def test_bad_schedule_or_sliding_mode_config_names_the_key(controller, message):
    with pytest.raises(ConfigError) as info:
        rt.load_config(configured("cube_ocean", controller=controller))
    assert any(message in path or message in reason for path, reason in info.value.problems), info.value.problems


# ----------------------------------------------------------------------------- sliding mode
SMC = {"type": "smc", "sliding_mode": {"gain": [40, 40, 40, 4, 4, 4], "layer": [0.05] * 3 + [0.1] * 3}}
STSMC = {"type": "stsmc", "sliding_mode": {"gain": [30, 30, 30, 3, 3, 3], "integral_gain": [20, 20, 20, 2, 2, 2],
                                           "layer": 0.02}}


@lru_cache(maxsize=None)
def sliding_system(kind, plant=False):
    controller = SMC if kind == "smc" else STSMC
    return rt.build(configured("cube_ocean" if plant else "cube", controller=controller))


def _random_state(system, rng, t):
    eta_o = np.array(ca.Function("o", [system.law.t], [system.law.eta_o])(t)).ravel()
    eta = eta_o + rng.normal(0, 0.5, 6) * np.r_[1, 1, 1, 0.1, 0.1, 0.1]
    v = rng.normal(0, 0.3, 6) * np.r_[1, 1, 1, 0.3, 0.3, 0.3]
    z = rng.normal(0, 5, system.n_controller_states)
    return eta, v, z


@pytest.mark.parametrize("kind", ["smc", "stsmc"])
def test_sliding_mode_tau_matches_numpy(kind):
    system = sliding_system(kind)
    point = rt.build(configured("cube", controller={"type": "point"}))
    sm = (SMC if kind == "smc" else STSMC)["sliding_mode"]
    K, phi = np.asarray(sm["gain"], float), np.broadcast_to(np.asarray(sm["layer"], float), (6,))
    Kv = np.asarray(system.config.controller.Kv)
    rng = np.random.default_rng(7)
    for _ in range(20):
        t = rng.uniform(0, 60)
        eta, v, z = _random_state(system, rng, t)
        p = point.controller(t, eta, v, point.theta_hat0)
        s, vr, vr_dot = (np.array(p[i]).ravel() for i in (2, 3, 4))
        Yd, y0 = (np.array(m) for m in system.regressor(eta, v, vr, vr_dot))
        equivalent = Yd @ system.theta_true + y0.ravel()
        args = [t, eta, v, system.theta_hat0] + ([z] if kind == "stsmc" else [])
        out = system.controller(*args)
        if kind == "smc":
            expected = equivalent - Kv * s - K * np.clip(s / phi, -1, 1)
        else:
            expected = equivalent - Kv * s - K * s / (s**2 + phi**2) ** 0.25 + z
            x = np.r_[eta, v, system.theta_hat0, z]
            z_dot = np.array(system.closed_loop(t, x)).ravel()[-6:]
            k2 = np.asarray(sm["integral_gain"], float)
            assert np.allclose(z_dot, -k2 * s / np.sqrt(s**2 + phi**2), rtol=1e-12)
        assert np.allclose(np.array(out[0]).ravel(), expected, rtol=1e-10, atol=1e-8)
        assert np.all(np.array(out[1]) == 0)      # no adaptation


@pytest.mark.parametrize("kind", ["smc", "stsmc"])
def test_sliding_mode_kinetic_identity(kind):
    """With the exact equivalent control on the ideal plant: d(s'Ms/2)/dt = -s'(D + Kv)s - s'switching (+ s'z)."""
    system = sliding_system(kind)
    sm = (SMC if kind == "smc" else STSMC)["sliding_mode"]
    K, phi = np.asarray(sm["gain"], float), np.broadcast_to(np.asarray(sm["layer"], float), (6,))
    Kv = np.asarray(system.config.controller.Kv)
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", system.nx)
    out = system.controller(t, x[:6], x[6:12], x[12:12 + system.n_theta],
                            *([x[system.nx - 6:]] if kind == "stsmc" else []))
    s = out[2]
    M = system.model.mass_matrix(ca.DM(system.model.parameter_values))
    kinetic = 0.5 * s.T @ M @ s
    F = ca.Function("k", [t, x], [ca.jacobian(kinetic, x) @ system.closed_loop(t, x) + ca.jacobian(kinetic, t), s])
    rng = np.random.default_rng(8)
    for _ in range(20):
        ti = rng.uniform(0, 60)
        eta, v, z = _random_state(system, rng, ti)
        xi = np.r_[eta, v, system.theta_hat0, z]
        k_dot, si = (np.array(a).ravel() for a in F(ti, xi))
        Dv = np.array(ca.evalf(system.model.damping_matrix(ca.DM(system.model.parameter_values), ca.DM(v))))
        switching = K * np.clip(si / phi, -1, 1) if kind == "smc" else K * si / (si**2 + phi**2) ** 0.25 - z
        expected = -si @ Dv @ si - si @ (Kv * si) - si @ switching
        assert k_dot.item() == pytest.approx(expected, rel=1e-9, abs=1e-9)


def test_stsmc_state_is_last_and_recorded():
    """The super-twisting integral z is appended after the thrust states, starts at 0 and is in the results."""
    system = sliding_system("stsmc", plant=True)
    assert system.n_controller_states == 6
    assert system.extra_state_names[-6:] == [f"controller_state[{j}]" for j in range(6)]
    assert system.nx == 12 + system.n_theta + 8 + 6
    assert np.all(system.x0[-6:] == 0)


def test_stsmc_is_refused_by_the_firmware_export(tmp_path):
    from regiontrack.export import export_controller

    with pytest.raises(ConfigError, match="internal controller states"):
        export_controller(configured("cube", controller=STSMC), tmp_path / "out", measure=False)
    assert not (tmp_path / "out").exists()


def test_layer_time_constants_are_the_linearised_loop():
    """m / (Kv + d switching/ds at 0): the slopes of the regularised terms, by AD, give the same numbers."""
    from regiontrack.sliding_mode import layer_time_constants, saturation, smooth_sqrt_sign

    s = ca.SX.sym("s", 6)
    phi = np.r_[[0.05] * 3, [0.1] * 3]
    K, Kv, m = np.r_[[40.0] * 3, [4.0] * 3], np.r_[[500.0] * 3, [20.0] * 3], np.r_[[190.46] * 3, [6.2] * 3]
    for kind, term in (("smc", saturation(s, phi)), ("stsmc", smooth_sqrt_sign(s, phi))):
        slope = np.diag(np.array(ca.Function("d", [s], [ca.jacobian(term, s)])(np.zeros(6))))
        tc = layer_time_constants(kind, m, Kv, K, phi, integral_gain=np.ones(6))["proportional"]
        assert np.allclose(tc, m / (Kv + K * slope), rtol=1e-12)


def test_outside_layer_is_zero_on_the_boundary_and_one_beyond_the_width():
    """The same ray as above with the layer outside: w = 0 up to the boundary (0.3 m), 1 from the
    first-order distance 0.1 m outside, (x^2 - b^2)/(2x) = 0.1 at x = 0.4162."""
    cfg = copy.deepcopy(CASES["cube_zero_inside"])
    cfg["controller"]["damping_schedule"]["layer"] = "outside"
    law = rt.build(cfg).law
    w_of = ca.Function("w", [law.t, law.eta], [law.blend])
    eta_o = np.array(ca.Function("o", [law.t], [law.eta_o])(0.0)).ravel()
    r = np.linspace(0.0, 0.6, 1201)
    w = np.array([float(w_of(0.0, eta_o + np.r_[ri, 0, 0, 0, 0, 0])) for ri in r])
    edge = 0.1 + np.sqrt(0.01 + 0.09)
    assert np.all(w[r <= 0.3] == 0) and np.all(w[(r > 0.301) & (r < edge - 1e-3)] > 0)
    assert np.all(w[(r > 0.301) & (r < edge - 1e-3)] < 1) and np.all(w[r >= edge] == 1)
    assert np.all(np.diff(w) >= 0)
