"""The realistic plant: ocean current (relative velocity), thrusters, anti-windup, potential shapes.

Each check is against an independent computation:
- the paper's plant written out in NumPy (M^-1 (tau - C v - D v - g), odin.md 3.2-3.4);
- Fossen's relative-velocity equations written out in NumPy, with the current's rate
  -omega x R^T v_c + R^T dv_c/dz z' by hand (the toolkit takes it by AD);
- Galilean invariance: in a uniform constant current the motion relative to the water is
  the still-water motion (an absolute-velocity added-mass term breaks it);
- the allocation matrix of odin.md 4.1, typed in from the table;
- the Gauss-Markov law (stationary variance, lag-1 correlation exp(-dt/T));
- finite differences for the C^1 property of the bounded-gradient potential.
"""

from functools import lru_cache
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import regiontrack as rt
from regiontrack.adaptation import project
from regiontrack.environment import CurrentModel, GaussMarkov, gauss_markov_samples
from regiontrack.model import ODIN_PARAMETERS, VehicleModel
from regiontrack.simulation import Simulator, state_names
from regiontrack.thrusters import ThrusterModel, allocation_matrix, odin_layout
import oracles
from conftest import configured, lyapunov_derivative

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
M_T, I_T = 190.46, 6.20
M_A = np.array([65.46, 65.46, 65.46, 0, 0, 0])
D_L = np.array([25, 25, 25, 5, 5, 5.0])
D_Q = np.array([94, 94, 125, 3, 3, 3.0])
W_B, ZW = -9.81, 61.31


@lru_cache(maxsize=None)
def cube_system():
    return rt.build(CONFIGS / "cube.yaml")


# ----------------------------------------------------------------------------- NumPy plant
np_rot, np_J = oracles.rotation, oracles.J


def np_coriolis_times(mass_diag, nu):
    """C(nu) nu for a diagonal M, by Kirchhoff's equations (tests/oracles.py)."""
    return oracles.kirchhoff_force(np.diag(mass_diag), nu)


def np_g(eta):
    """ODIN's g(eta): net weight W - B, the centre of gravity ZW/W below the centre of buoyancy."""
    return oracles.restoring(W_B, [0.0, 0.0, ZW], eta)


MASS = np.array([M_T] * 3 + [I_T] * 3)


def np_still_water(eta, nu, tau):
    rhs = tau - np_coriolis_times(MASS, nu) - (D_L + D_Q * np.abs(nu)) * nu - np_g(eta)
    return np_J(eta) @ nu, rhs / MASS


def np_in_current(eta, nu, tau, vc_of_z, dvc_dz):
    """Fossen 2011 (10.1): M_RB nu' + M_A nu_r' + C_RB(nu) nu + C_A(nu_r) nu_r + D(nu_r) nu_r + g = tau."""
    R = np_rot(*eta[3:])
    vc_body = R.T @ vc_of_z(eta[2])
    nu_r = nu - np.r_[vc_body, 0, 0, 0]
    eta_dot = np_J(eta) @ nu
    omega = nu[3:]
    nu_c_dot = np.r_[-np.cross(omega, vc_body) + R.T @ dvc_dz(eta[2]) * eta_dot[2], 0, 0, 0]
    rhs = (tau - np_coriolis_times(MASS - M_A, nu) - np_coriolis_times(M_A, nu_r)
           - (D_L + D_Q * np.abs(nu_r)) * nu_r - np_g(eta) + M_A * nu_c_dot)
    return eta_dot, rhs / MASS


def random_state(rng):
    eta = np.r_[rng.normal(0, 3, 3), rng.uniform(-0.6, 0.6, 3)]
    nu = rng.normal(0, 0.5, 6)
    tau = rng.normal(0, 50, 6)
    return eta, nu, tau


def plant_function(current: CurrentModel | None, added_mass=M_A):
    model = VehicleModel({k: v for k, (v, _, _) in ODIN_PARAMETERS.items()})
    p = ca.DM(model.parameter_values)
    t, eta, v, tau = ca.SX.sym("t"), ca.SX.sym("eta", 6), ca.SX.sym("v", 6), ca.SX.sym("tau", 6)
    if current is None:
        out = model.forward_dynamics(p, eta, v, tau)
    else:
        out = model.forward_dynamics_in_current(p, eta, v, tau, current.body_velocity(t, eta),
                                                current.body_velocity_rate(t, eta, v), added_mass)
    return ca.Function("plant", [t, eta, v, tau], list(out))


def closed_loop_rows(system, states):
    return np.array([np.array(system.closed_loop(t, x)).ravel() for t, x in states])


def cube_states(system, n, seed):
    rng = np.random.default_rng(seed)
    states = []
    for _ in range(n):
        t = rng.uniform(0, 65)
        eta_o = np.array(system.controller(t, system.x0[:6], system.x0[6:12], system.theta_hat0)[7]).ravel()
        eta = eta_o + rng.normal(0, 1, 6) * np.r_[0.6, 0.6, 0.6, 0.08, 0.08, 0.08]
        x = np.r_[eta, rng.normal(0, 0.4, 6), system.theta_true * rng.uniform(0.3, 1.7, system.n_theta),
                  rng.uniform(-50, 50, system.n_extra)]
        states.append((t, x))
    return states


# ----------------------------------------------------------------------------- the old plant
@pytest.mark.parametrize("name", ["cube", "pipe", "paper_cube", "paper_pipe"])
def test_default_plant_section_is_the_papers_plant_bit_for_bit(name):
    """No current, no thrusters: explicit `plant: {}` builds exactly the original closed loop."""
    old = rt.build(CONFIGS / f"{name}.yaml")
    new = rt.build(configured(name, plant={}))
    assert new.nx == old.nx == 12 + old.n_theta and new.n_extra == 0
    assert new.plant_outputs is None and old.plant_outputs is None
    assert str(new.closed_loop) == str(old.closed_loop)
    states = cube_states(old, 20, seed=0)
    a, b = closed_loop_rows(old, states), closed_loop_rows(new, states)
    assert np.array_equal(a, b)


def test_the_closed_loop_plant_is_the_numpy_plant():
    """x_dot = [J v; M^-1 (tau - C v - D v - g); theta_hat_dot] with tau from the controller."""
    system = cube_system()
    for t, x in cube_states(system, 30, seed=1):
        out = system.controller(t, x[:6], x[6:12], x[12:])
        tau = np.array(out[0]).ravel()
        eta_dot, v_dot = np_still_water(x[:6], x[6:12], tau)
        got = np.array(system.closed_loop(t, x)).ravel()
        assert np.allclose(got[:12], np.r_[eta_dot, v_dot], rtol=1e-12, atol=1e-12)
        assert np.array_equal(got[12:], np.array(out[1]).ravel())


def test_zero_current_and_ideal_thrusters_reproduce_the_old_plant():
    """The relative-velocity code path with v_c = 0 and unsaturated, lag-free thrusters
    (B_t B_t^+ tau = tau) gives the old plant up to rounding."""
    old = cube_system()
    new = rt.build(configured("cube", plant={"current": {"velocity": [0, 0, 0]}, "thrusters": {"limit": 1e9}}))
    assert new.nx == old.nx
    states = cube_states(old, 40, seed=2)
    a, b = closed_loop_rows(old, states), closed_loop_rows(new, states)
    assert np.allclose(a, b, rtol=1e-11, atol=1e-9 * np.abs(a).max())
    # plant_outputs reports the current (zero) and the applied force (= the command)
    for t, x in states[:5]:
        po = new.plant_outputs(t, x)
        assert np.all(np.array(po[3]) == 0)
        tau_cmd = np.array(new.controller(t, x[:6], x[6:12], x[12:])[0]).ravel()
        assert np.allclose(np.array(po[0]).ravel(), tau_cmd, rtol=1e-12, atol=1e-10)


# ----------------------------------------------------------------------------- relative velocity
def test_at_rest_relative_to_the_water_there_is_no_hydrodynamic_force():
    """v = [J1^T v_c; 0]: no damping, no added-mass force; v' = M^-1 (tau - g), as at rest in still water."""
    rng = np.random.default_rng(3)
    still = plant_function(None)
    for _ in range(30):
        vc = rng.normal(0, 0.3, 3)
        current = plant_function(CurrentModel(vc))
        eta, _, tau = random_state(rng)
        nu = np.r_[np_rot(*eta[3:]).T @ vc, 0, 0, 0]
        eta_dot, v_dot = (np.array(z).ravel() for z in current(0.0, eta, nu, tau))
        _, v_dot_still = (np.array(z).ravel() for z in still(0.0, eta, np.zeros(6), tau))
        assert np.allclose(v_dot, v_dot_still, rtol=1e-13, atol=1e-13)
        assert np.allclose(v_dot, (tau - np_g(eta)) / MASS, rtol=1e-13, atol=1e-13)
        assert np.allclose(eta_dot[:3], vc, atol=1e-14)          # drifting with the water
        # the vehicle held still in the earth frame feels the drag of the current instead
        _, v_dot_held = (np.array(z).ravel() for z in current(0.0, eta, np.zeros(6), np_g(eta)))
        nu_r = -nu
        assert np.allclose(v_dot_held * MASS, -(D_L + D_Q * np.abs(nu_r)) * nu_r, rtol=1e-12, atol=1e-12)


def test_plant_in_current_matches_fossen_written_out():
    """Random states, currents and a depth profile against the NumPy relative-velocity equations."""
    rng = np.random.default_rng(4)
    for k in range(40):
        vc0 = rng.normal(0, 0.3, 3)
        shear = rng.uniform(-0.1, 0.1)
        model = CurrentModel(vc0, depth_factor=f"exp({shear}*z)")
        F = plant_function(model)
        eta, nu, tau = random_state(rng)
        got = np.concatenate([np.array(z).ravel() for z in F(0.0, eta, nu, tau)])
        ref = np.concatenate(np_in_current(eta, nu, tau, lambda z: np.exp(shear * z) * vc0,
                                           lambda z: shear * np.exp(shear * z) * vc0))
        assert np.allclose(got, ref, rtol=1e-12, atol=1e-12), (k, got - ref)


def _trajectory(F, tau_of_t, x0, duration=8.0, h=0.005):
    """RK4 of (eta, v)' = F(t, eta, v, tau(t)) as one CasADi mapaccum (fast, no compilation)."""
    xt = ca.SX.sym("xt", 13)

    def f(t, x):
        return ca.vertcat(*F(t, x[:6], x[6:], tau_of_t(t)))

    x, t = xt[:12], xt[12]
    k1 = f(t, x)
    k2 = f(t + h / 2, x + h / 2 * k1)
    k3 = f(t + h / 2, x + h / 2 * k2)
    k4 = f(t + h, x + h * k3)
    step = ca.Function("step", [xt], [ca.vertcat(x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), t + h)])
    n = int(round(duration / h))
    out = np.array(step.mapaccum(n)(np.r_[x0, 0.0])).T
    return np.vstack([np.r_[x0, 0.0], out])[:, :12]


def _tau_of_t(t):  # spins the vehicle so that omega x v_c matters
    return ca.vertcat(30 * ca.sin(0.7 * t), 20 * ca.cos(0.5 * t), 5.0, 3 * ca.sin(1.1 * t),
                      2 * ca.cos(0.9 * t), 4.0)


def test_uniform_current_is_galilean():
    """In a uniform constant current the motion relative to the water is the still-water motion:
    eta_c(t) = eta(t) + [v_c t; 0], v_c(t) = v(t) + [J1^T v_c; 0], under the same body-frame tau(t).
    A plant that used the absolute velocity in the added-mass terms would fail this."""
    vc = np.array([0.25, -0.15, 0.05])
    eta0 = np.array([1.0, -2.0, 3.0, 0.1, -0.2, 0.3])
    nu0 = np.array([0.1, 0.0, -0.05, 0.0, 0.1, 0.2])
    still = _trajectory(plant_function(None), _tau_of_t, np.r_[eta0, nu0])
    nu0_c = nu0 + np.r_[np_rot(*eta0[3:]).T @ vc, 0, 0, 0]
    moving = _trajectory(plant_function(CurrentModel(vc)), _tau_of_t, np.r_[eta0, nu0_c])
    t = 0.005 * np.arange(len(still))
    assert np.ptp(still[:, 5]) > 1.0 and np.abs(still[:, 9:12]).max() > 0.3   # it really turned
    assert np.allclose(moving[:, :3], still[:, :3] + t[:, None] * vc, atol=1e-8)
    assert np.allclose(moving[:, 3:6], still[:, 3:6], atol=1e-8)
    vc_body = np.array([np_rot(*e[3:6]).T @ vc for e in still])
    assert np.allclose(moving[:, 6:9], still[:, 6:9] + vc_body, atol=1e-8)

    # the known bug (added mass on the absolute acceleration: nu_c' dropped) breaks it
    model = VehicleModel({k: v for k, (v, _, _) in ODIN_PARAMETERS.items()})
    cur = CurrentModel(vc)
    ts, eta, v, tau = ca.SX.sym("t"), ca.SX.sym("eta", 6), ca.SX.sym("v", 6), ca.SX.sym("tau", 6)
    buggy = ca.Function("buggy", [ts, eta, v, tau], list(model.forward_dynamics_in_current(
        ca.DM(model.parameter_values), eta, v, tau, cur.body_velocity(ts, eta), ca.SX.zeros(6), M_A)))
    wrong = _trajectory(buggy, _tau_of_t, np.r_[eta0, nu0_c])
    assert np.abs(wrong[:, :3] - (still[:, :3] + t[:, None] * vc)).max() > 1e-3


def test_the_controller_does_not_know_the_current():
    plain = cube_system()
    wet = rt.build(configured("cube", plant={"current": {"velocity": [0.2, -0.1, 0.0],
                                                   "gauss_markov": {"sigma": 0.05, "seed": 3}}}))
    for t, x in cube_states(plain, 10, seed=5):
        a = [np.array(z) for z in plain.controller(t, x[:6], x[6:12], x[12:])]
        b = [np.array(z) for z in wet.controller(t, x[:6], x[6:12], x[12:])]
        assert all(np.array_equal(u, w) for u, w in zip(a, b))
    # ... but the plant does
    t, x = cube_states(plain, 1, seed=6)[0]
    assert not np.allclose(np.array(plain.closed_loop(t, x)), np.array(wet.closed_loop(t, x)))


# ----------------------------------------------------------------------------- thrusters
S2 = np.sqrt(0.5)
R_T = 0.40
ODIN_B = np.array([  # odin.md 4.1, typed in from the table
    [-S2, -S2, S2, S2, 0, 0, 0, 0],
    [S2, -S2, -S2, S2, 0, 0, 0, 0],
    [0, 0, 0, 0, 1, 1, 1, 1],
    [0, 0, 0, 0, 0, R_T, 0, -R_T],
    [0, 0, 0, 0, -R_T, 0, R_T, 0],
    [R_T, R_T, R_T, R_T, 0, 0, 0, 0],
])


def test_odin_allocation_matrix_is_the_documented_one():
    B = allocation_matrix(*odin_layout(0.40))
    assert np.allclose(B, ODIN_B, atol=1e-15)
    assert np.linalg.matrix_rank(B) == 6


def test_pseudo_inverse_reproduces_unsaturated_commands():
    tm = ThrusterModel(ODIN_B, limit=60.0)
    tau = ca.SX.sym("tau", 6)
    F = ca.Function("F", [tau], [tm.force(tm.command(tau)), tm.allocate(tau)])
    rng = np.random.default_rng(7)
    for _ in range(200):
        cmd = rng.normal(0, 10, 6) * np.r_[1, 1, 1, 0.3, 0.3, 0.3]
        applied, f = (np.array(z).ravel() for z in F(cmd))
        if np.abs(f).max() < 60:
            assert np.allclose(applied, cmd, rtol=1e-13, atol=1e-12)
            assert np.allclose(f, np.linalg.lstsq(ODIN_B, cmd, rcond=None)[0], atol=1e-12)  # minimum norm


def test_saturated_thrusts_never_exceed_their_limits():
    limits = np.array([40, 50, 60, 70, 30, 35, 45, 55.0])
    tm = ThrusterModel(ODIN_B, limit=limits)
    tau = ca.SX.sym("tau", 6)
    F = ca.Function("F", [tau], [tm.command(tau), tm.allocate(tau)])
    rng = np.random.default_rng(8)
    clipped = 0
    for _ in range(500):
        f, demand = (np.array(z).ravel() for z in F(rng.normal(0, 400, 6)))
        assert np.all(np.abs(f) <= limits)
        assert np.allclose(f, np.clip(demand, -limits, limits), rtol=0, atol=0)
        clipped += np.any(np.abs(demand) > limits)
    assert clipped > 100


@pytest.fixture(scope="module")
def saturated_run(tmp_path_factory):
    """The cube with slow, weak, lagging thrusters in a current: saturation for seconds."""
    cfg = configured("cube", plant={"current": {"velocity": [0.0, 0.3, 0.0]},
                              "thrusters": {"limit": 25.0, "time_constant": 0.2}},
               simulation={"duration": 15.0})
    system = rt.build(cfg)
    results = Simulator(system, cache_dir=tmp_path_factory.mktemp("cache"), progress=False).run()
    return system, results


def test_simulation_with_thruster_lag_keeps_thrusts_within_limits(saturated_run):
    system, results = saturated_run
    assert results.status == "completed"
    assert system.nx == 12 + system.n_theta + 8 and len(system.x0) == system.nx
    assert len(state_names(system)) == system.nx and results.theta_hat.shape[1] == system.n_theta
    thrust = results.outputs["thrust"]
    assert np.array_equal(thrust, results.extra_states)                  # the lag states
    assert np.abs(thrust).max() <= 25.0
    assert np.mean(np.any(np.abs(results.outputs["thrust_demand"]) > 25.0, axis=1)) > 0.05
    assert np.allclose(results.outputs["tau_applied"], thrust @ ODIN_B.T, atol=1e-9)


# ----------------------------------------------------------------------------- projection
def test_projection_rate_on_and_inside_the_faces():
    th, u = ca.SX.sym("th", 2), ca.SX.sym("u", 2)
    lo, hi = np.array([1.0, -2.0]), np.array([3.0, 2.0])
    F = ca.Function("P", [u, th], [project(u, th, lo, hi, 0.1)])    # layer: 0.2 and 0.4 wide

    def rate(uu, tt):
        return np.array(F(uu, tt)).ravel()

    assert np.array_equal(rate([5.0, -7.0], [2.0, 0.0]), [5.0, -7.0])   # deep inside: untouched
    assert np.array_equal(rate([5.0, -7.0], [3.0, -2.0]), [0.0, 0.0])   # on the faces, outward: zero
    assert np.array_equal(rate([-5.0, 7.0], [3.0, -2.0]), [-5.0, 7.0])  # on the faces, inward: untouched
    assert np.allclose(rate([5.0, -7.0], [2.9, -1.9]), [2.5, -7.0 * 0.25])   # in the layer: linear
    assert np.array_equal(rate([5.0, -7.0], [3.5, -2.5]), [0.0, 0.0])   # beyond: never further out


def _projected_run(tmp_path, projection):
    # a large adaptation gain, weak thrusters and a strong current make the estimates wander
    cfg = configured("cube", plant={"current": {"velocity": [0.0, 0.3, 0.0]}, "thrusters": {"limit": 25.0}},
               adaptation={"gain": 400.0, "initial_estimate": 0.8, "projection": projection},
               simulation={"duration": 20.0})
    system = rt.build(cfg)
    return system, Simulator(system, cache_dir=tmp_path, progress=False).run()


BOX = {"m_T": [150.0, 260.0], "I_T": [4.0, 9.0], "d_Lt": [15.0, 40.0], "d_Qh": [60.0, 140.0],
       "d_Qz": [80.0, 180.0], "d_Lr": [2.0, 8.0], "d_Qr": [1.5, 5.0], "W_minus_B": [-20.0, 0.0],
       "zgW_minus_zbB": [30.0, 90.0]}


def test_projection_keeps_theta_hat_inside_its_box(tmp_path):
    system, free = _projected_run(tmp_path, None)
    lo = np.array([BOX[n][0] for n in system.parameter_names])
    hi = np.array([BOX[n][1] for n in system.parameter_names])
    escaped = (free.theta_hat < lo) | (free.theta_hat > hi)
    assert escaped.any(axis=0).sum() >= 2            # without projection the estimates leave the box
    cfg = {"bounds": BOX, "margin": 0.05}
    _, run = _projected_run(tmp_path, cfg)
    assert run.status == "completed"
    assert np.all(run.theta_hat >= lo) and np.all(run.theta_hat <= hi), (
        run.theta_hat.min(0) - lo, hi - run.theta_hat.max(0))
    assert (np.abs(run.theta_hat - hi) < 0.05 * (hi - lo)).any() or (np.abs(run.theta_hat - lo) < 0.05 * (hi - lo)).any()


def test_projection_rejects_an_initial_estimate_outside_the_box():
    with pytest.raises(rt.ConfigError, match="outside the projection box"):
        rt.build(configured("cube", adaptation={"initial_estimate": 0.5, "projection": {"bounds": [0.8, 1.5]}}))


@pytest.mark.parametrize("remedy", [
    {"projection": {"bounds": [0.2, 3.0]}},
    {"projection": {"bounds": {"m_T": [50.0, 400.0], "W_minus_B": [-40.0, 40.0]}, "margin": 0.2}},
])
def test_projection_keeps_the_lyapunov_inequality(remedy):
    """With theta_d inside the box (shrunk by the layer), projection only removes decrease:
    dV/dt <= -s^T Kv s - s^T D s - alpha dXi^T dXi, with equality where it is inactive."""
    system = rt.build(configured("cube", adaptation=remedy))
    F = vdot_function(system)
    active = 0
    rng = np.random.default_rng(9)
    lo, hi = _bounds(system, remedy["projection"]["bounds"])
    for t, x in cube_states(system, 150, seed=10):
        free = system.theta_true * rng.uniform(0.3, 1.7, system.n_theta)
        boxed = np.isfinite(lo) & np.isfinite(hi)
        u = rng.uniform(0, 1, system.n_theta) ** rng.choice([0.05, 1, 20])   # often next to a face
        x[12:] = np.where(boxed, np.where(boxed, lo, 0) + np.where(boxed, hi - lo, 0) * u, free)
        V_dot, bound, _ = (float(z) for z in F(t, x))
        assert V_dot <= bound + 1e-9 * abs(bound)
        active += V_dot < bound - 1e-6 * abs(bound)
    assert active > 5


def _bounds(system, spec):
    from regiontrack.adaptation import resolve_bounds
    return resolve_bounds(spec, system.parameter_names, system.theta_true)


vdot_function = lyapunov_derivative


@pytest.mark.parametrize("kind", ["sigma", "e"])
def test_leakage_is_the_documented_modification(kind):
    base = cube_system()
    leaky = rt.build(configured("cube", adaptation={"leakage": {"type": kind, "gain": 0.3}}))
    for t, x in cube_states(base, 10, seed=11):
        a = np.array(base.controller(t, x[:6], x[6:12], x[12:])[1]).ravel()
        out = leaky.controller(t, x[:6], x[6:12], x[12:])
        s = np.array(out[2]).ravel()
        weight = 0.3 if kind == "sigma" else 0.3 * np.linalg.norm(s)
        expected = a - weight * 10.0 * (x[12:] - base.theta_hat0)
        assert np.allclose(np.array(out[1]).ravel(), expected, rtol=1e-10, atol=1e-9)


# ----------------------------------------------------------------------------- bounded-gradient potential
def _potential_along_x(system, d, t=0.0):
    """P at eta = eta_o(t) + [d, 0, ...] (attitude and the other positions inside)."""
    eta_o = np.array(system.controller(t, system.x0[:6], np.zeros(6), system.theta_hat0)[7]).ravel()
    eta = eta_o + np.r_[d, 0, 0, 0, 0, 0]
    out = system.controller(t, eta, np.zeros(6), system.theta_hat0)
    return float(out[8]), np.array(out[5]).ravel()


def test_bounded_gradient_potential_is_c1_at_its_threshold():
    system = cube_system()   # position box: b = 0.3, kp = 20, limit L = 0.0125
    b, kp, L = 0.3, 20.0, 0.0125
    d_star = np.sqrt(b**2 + L)
    P_star, dxi_star = _potential_along_x(system, d_star)
    assert np.isclose(P_star, kp / 2 * L**2, rtol=1e-12)
    slope = kp * L * 2 * d_star                    # dP/dd at the threshold, from both sides
    assert np.isclose(dxi_star[0], slope, rtol=1e-12)
    gaps = []
    for h in (1e-3, 5e-4, 2.5e-4):
        left = (P_star - _potential_along_x(system, d_star - h)[0]) / h
        right = (_potential_along_x(system, d_star + h)[0] - P_star) / h
        # one-sided differences are O(h) off: P'' = kp (4 d^2 + 2 f) <= 8.7 inside, 2 kp L = 0.5 beyond
        assert abs(left - slope) < 0.5 * 8.7 * h * 1.01 and abs(right - slope) < 0.5 * 0.5 * h * 1.01
        gaps.append(abs(right - left))
    assert gaps[1] < 0.6 * gaps[0] and gaps[2] < 0.6 * gaps[1]   # the one-sided slopes meet: no kink
    # the gradient dXi is continuous across the threshold (it is the potential's derivative)
    below, above = _potential_along_x(system, d_star - 1e-9)[1], _potential_along_x(system, d_star + 1e-9)[1]
    assert np.allclose(below, above, rtol=1e-7)
    # far away the gradient is linear in the distance (bounded growth), not cubic
    g1, g2 = _potential_along_x(system, 2.0)[1][0], _potential_along_x(system, 4.0)[1][0]
    assert np.isclose(g2 / g1, 2.0, rtol=1e-12)


LIMIT_CASES = {
    "cube": CONFIGS / "cube.yaml",
    "pipe": CONFIGS / "pipe.yaml",
    "point_cube": configured("cube", controller={"type": "point"}),
    "point_pipe": configured("pipe", controller={"type": "point"}),
    "limited_ellipsoid_intersection": configured("cube", regions=[
        {"type": "intersection", "potential_limit": 0.05, "regions": [
            {"type": "ellipsoid", "semi_axes": [0.8, 0.4, 0.3], "kp": 50},
            {"type": "depth_band", "z_min": -0.3, "z_max": 0.3, "kp": 80}]},
        {"type": "box", "coordinates": ["phi", "theta", "psi"], "half_widths": [0.05] * 3, "kp": 200,
         "potential_limit": 0.003}],
        reference={"eta_o": ["5 - 0.1*t", "-2 + 0.2*sin(0.1*t)", 3, 0, 0, "0.02*t"],
                   "scaling": ["1 + 0.02*t", 1, "1 + 0.01*t", 1, 1, 1]}),
}


@pytest.mark.parametrize("name", list(LIMIT_CASES))
def test_lyapunov_identity_holds_for_the_bounded_gradient_shape(name):
    """dV/dt = -s^T Kv s - s^T D s - alpha dXi^T dXi (AD) on both sides of the threshold."""
    system = rt.build(LIMIT_CASES[name])
    F = vdot_function(system)
    rng = np.random.default_rng(12)
    n_beyond = n_quadratic = 0
    limits = np.array([x for r in system.regions for x in r.limits()])
    for t, x in cube_states(system, 150, seed=13):
        x[:3] = x[:3] + rng.normal(0, 1, 3) * rng.choice([0.01, 0.2, 1.5])
        if rng.uniform() < 0.3:   # next to eta_o: the point trackers' quadratic zone is ~2 mm wide
            eta_o = np.array(system.controller(t, x[:6], x[6:12], x[12:])[7]).ravel()
            x[:6] = eta_o + rng.uniform(-2.5e-3, 2.5e-3, 6) * np.r_[1, 1, 1, 1, 1, 1]
        f = np.array(system.controller(t, x[:6], x[6:12], x[12:])[6]).ravel()
        n_beyond += np.any(f > limits)
        n_quadratic += np.any((f > 0) & (f < limits))
        V_dot, bound, V = (float(z) for z in F(t, x))
        assert abs(V_dot - bound) <= 1e-9 * abs(bound), (name, V_dot, bound)
    assert n_beyond > 10 and n_quadratic > 10


# ----------------------------------------------------------------------------- Gauss-Markov current
def test_gauss_markov_samples_are_reproducible_bit_for_bit():
    a = gauss_markov_samples([0.1, 0.05, 0.0], 20.0, 0.1, 2000, seed=42)
    b = gauss_markov_samples([0.1, 0.05, 0.0], 20.0, 0.1, 2000, seed=42)
    c = gauss_markov_samples([0.1, 0.05, 0.0], 20.0, 0.1, 2000, seed=43)
    assert a.tobytes() == b.tobytes()
    assert not np.array_equal(a, c)
    assert np.all(a[:, 2] == 0)


def test_gauss_markov_statistics():
    """Stationary std sigma and lag-1 correlation exp(-dt/T) (the exact discretisation)."""
    sigma, T, dt = 0.08, 5.0, 0.1
    x = gauss_markov_samples([sigma, sigma, sigma], T, dt, 400_000, seed=1)
    assert np.allclose(x.std(axis=0), sigma, rtol=0.03)
    rho = np.mean(x[1:] * x[:-1], axis=0) / np.mean(x * x, axis=0)
    assert np.allclose(rho, np.exp(-dt / T), atol=2e-3)


def test_current_model_interpolates_the_seeded_table():
    model = CurrentModel([0.1, 0.2, 0.0], GaussMarkov([0.05, 0.05, 0.0], 10.0, seed=7, sample_time=0.5),
                         duration=20.0)
    t = ca.SX.sym("t")
    F = ca.Function("vc", [t], [model.earth_velocity(t, ca.SX(0))])
    grid = np.linspace(-1.0, 25.0, 301)
    got = np.array([np.array(F(ti)).ravel() for ti in grid])
    assert np.allclose(got, model.samples(grid), atol=1e-15)
    assert np.allclose(model.samples(model.table_times[3]), model.table[3], atol=0)
    again = CurrentModel([0.1, 0.2, 0.0], GaussMarkov([0.05, 0.05, 0.0], 10.0, seed=7, sample_time=0.5),
                         duration=20.0)
    assert again.table.tobytes() == model.table.tobytes()


def test_seeded_current_run_is_reproducible_bit_for_bit(tmp_path):
    def run(seed, cache):
        cfg = configured("cube", plant={"current": {"velocity": [0.1, 0.0, 0.0],
                                              "gauss_markov": {"sigma": [0.05, 0.05, 0.01], "seed": seed}},
                                  "thrusters": {}},
                   simulation={"duration": 5.0})
        return Simulator(rt.build(cfg), cache_dir=cache, progress=False).run()

    a, b = run(5, tmp_path / "a"), run(5, tmp_path / "b")    # separate caches: compiled twice
    c = run(6, tmp_path / "a")
    assert a.x.tobytes() == b.x.tobytes()
    assert a.outputs["current"].tobytes() == b.outputs["current"].tobytes()
    assert not np.array_equal(a.x, c.x)
    assert np.ptp(a.outputs["current"][:, 1]) > 0


def test_depth_dependent_current_in_the_closed_loop():
    system = rt.build(configured("cube", plant={"current": {"velocity": [0.2, 0, 0], "depth_factor": "exp(-z/10)"}}))
    t, x = cube_states(system, 1, seed=14)[0]
    current = np.array(system.plant_outputs(t, x)[3]).ravel()
    assert np.allclose(current, [0.2 * np.exp(-x[2] / 10), 0, 0], rtol=1e-14)
    tau = np.array(system.controller(t, x[:6], x[6:12], x[12:])[0]).ravel()
    ref = np.concatenate(np_in_current(x[:6], x[6:12], tau, lambda z: np.array([0.2 * np.exp(-z / 10), 0, 0]),
                                       lambda z: np.array([-0.02 * np.exp(-z / 10), 0, 0])))
    assert np.allclose(np.array(system.closed_loop(t, x)).ravel()[:12], ref, rtol=1e-12, atol=1e-12)


# ----------------------------------------------------------------------------- config
def test_plant_config_problems_are_reported():
    bad = configured("cube", plant={"added_mass": [65.46] * 5, "current": {"velocity": [0, 1]},
                              "thrusters": {"positions": [[0, 0, 0]]}})
    with pytest.raises(rt.ConfigError) as info:
        rt.load_config(bad)
    paths = {p for p, _ in info.value.problems}
    assert {"plant.added_mass", "plant.current.velocity", "plant.thrusters.positions"} <= paths
    with pytest.raises(rt.ConfigError, match="multiple of simulation.step"):
        rt.load_config(configured("cube", plant={"current": {"gauss_markov": {"sigma": 0.1, "sample_time": 0.0105}}}))
    with pytest.raises(rt.ConfigError, match="rigid-body"):
        rt.build(configured("cube", plant={"added_mass": [200, 0, 0, 0, 0, 0], "current": {}}))
    with pytest.raises(rt.ConfigError, match="not adapted parameters"):
        rt.load_config(configured("cube", adaptation={"projection": {"bounds": {"nope": [0, 1]}}}))


def test_cvodes_runs_the_extended_plant(tmp_path):
    cfg = configured("cube", plant={"current": {"velocity": [0.1, 0.1, 0.0],
                                          "gauss_markov": {"sigma": 0.03, "seed": 2}},
                              "thrusters": {"time_constant": 0.1}},
               simulation={"duration": 1.0, "integrator": "cvodes"})
    cvodes = Simulator(rt.build(cfg), cache_dir=tmp_path, progress=False).run()
    cfg["simulation"].update(integrator="rk4", step=1e-4)   # saturation and the lag: 1 ms RK4 is ~1e-4 off
    rk4 = Simulator(rt.build(cfg), cache_dir=tmp_path, progress=False).run()
    assert cvodes.status == rk4.status == "completed"
    assert np.allclose(cvodes.x[-1, :12], rk4.x[-1, :12], rtol=1e-5, atol=2e-5)


def test_metrics_of_an_extended_run(saturated_run):
    from regiontrack.metrics import compute_metrics, energy_metrics

    system, results = saturated_run
    m = compute_metrics(system.config, results)
    assert m["lyapunov"]["applicable"] is False
    plant = m["plant"]
    t, f = results.t, results.outputs["thrust"]
    y = np.sum(np.abs(f) ** 1.5, axis=1)
    assert np.isclose(plant["energy_thrust15"], np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)), rtol=1e-12)
    assert plant["peak_thrust"] <= 25.0 and 0 < plant["saturated_fraction"] < 1
    late = energy_metrics(system.config, results, t_from=10.0)
    assert late["duration_s"] == pytest.approx(5.0) and late["energy_tau2"] < plant["energy_tau2"]
