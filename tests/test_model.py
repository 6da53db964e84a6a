"""The ODIN model of eq. (2) and the regressor of eqs. (3)/(16), against NumPy: C(v) and g(eta)
from first principles (tests/oracles.py: Kirchhoff's equations, weight and buoyancy), D(v) and
the regressor's columns as written in shared/research/odin.md (sections 3 and 4.2)."""

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import regiontrack as rt
from regiontrack.config import ConfigError
from regiontrack.model import ODIN_PARAMETERS, VehicleModel, coriolis_matrix
from regiontrack.parameters import (
    DEFAULT_ADAPTED,
    NonlinearParametrizationError,
    regressor,
    split_parameters,
)

import oracles
from conftest import minimal_config

# ----------------------------------------------------------------------------- NumPy model
CONFIGS = Path(__file__).resolve().parents[1] / "configs"
ODIN = {name: value for name, (value, _, _) in ODIN_PARAMETERS.items()}


def np_mass(P):
    return np.diag([P["m_T"]] * 3 + [P["I_T"]] * 3)


def np_damping(P, v):
    dL = np.array([P["d_Lt"]] * 3 + [P["d_Lr"]] * 3)
    dQ = np.array([P["d_Qh"], P["d_Qh"], P["d_Qz"]] + [P["d_Qr"]] * 3)
    return np.diag(dL + dQ * np.abs(v))


def np_restoring(P, eta):
    """g(eta) of weight and buoyancy with the lumped coefficients W - B and W r_g - B r_b."""
    return oracles.restoring(P["W_minus_B"], [P["xgW_minus_xbB"], P["ygW_minus_ybB"], P["zgW_minus_zbB"]], eta)


def np_inverse_dynamics(P, eta, v, vr, a, M=None):
    M = np_mass(P) if M is None else M
    return M @ a + oracles.kirchhoff_matrix(M, v) @ vr + np_damping(P, v) @ vr + np_restoring(P, eta)


def np_regressor9(eta, v, vr, a):
    """The nine columns of odin.md 4.2, written out row by row."""
    u, vv, w, p, q, r = v
    ur, vr_, wr, pr, qr, rr = vr
    ph, th = eta[3], eta[4]
    Y = np.zeros((6, 9))
    Y[:, 0] = [a[0] + qr * w - rr * vv, a[1] + rr * u - pr * w, a[2] + pr * vv - qr * u,
               vr_ * w - wr * vv, wr * u - ur * w, ur * vv - vr_ * u]
    Y[:, 1] = [0, 0, 0, a[3] + qr * r - rr * q, a[4] + rr * p - pr * r, a[5] + pr * q - qr * p]
    Y[:, 2] = [ur, vr_, wr, 0, 0, 0]
    Y[:, 3] = [abs(u) * ur, abs(vv) * vr_, 0, 0, 0, 0]
    Y[:, 4] = [0, 0, abs(w) * wr, 0, 0, 0]
    Y[:, 5] = [0, 0, 0, pr, qr, rr]
    Y[:, 6] = [0, 0, 0, abs(p) * pr, abs(q) * qr, abs(r) * rr]
    Y[:, 7] = [np.sin(th), -np.cos(th) * np.sin(ph), -np.cos(th) * np.cos(ph), 0, 0, 0]
    Y[:, 8] = [0, 0, 0, np.cos(th) * np.sin(ph), np.sin(th), 0]
    return Y


def random_state(rng):
    eta = np.r_[rng.uniform(-10, 10, 3), rng.uniform(-1.2, 1.2, 3)]
    return eta, rng.normal(0, 1.5, 6), rng.normal(0, 1.5, 6), rng.normal(0, 3.0, 6)


def rel(a, b):
    return np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(np.asarray(b))


# ----------------------------------------------------------------------------- configs
NONLINEAR_VEHICLE = {"parameters": {"m": 125, "k": 1.5},
                     "structure": {"mass": ["m*k", "m*k", "m*k", "I_T", "I_T", "I_T"]}}


@pytest.fixture(scope="module")
def odin_model():
    return VehicleModel(ODIN)


@pytest.fixture(scope="module")
def cube():
    return rt.build(CONFIGS / "paper_cube.yaml")


@pytest.fixture(scope="module")
def model_functions(odin_model):
    p = ca.SX.sym("p", len(odin_model.parameter_names))
    v = ca.SX.sym("v", 6)
    eta = ca.SX.sym("eta", 6)
    return ca.Function("mcdg", [p, eta, v], [
        odin_model.mass_matrix(p), odin_model.coriolis_matrix(p, v),
        odin_model.damping_matrix(p, v), odin_model.restoring_forces(p, eta)])


# ----------------------------------------------------------------------------- properties
def test_mass_matrix_symmetric_positive_definite(odin_model, model_functions):
    M = np.array(model_functions(odin_model.parameter_values, np.zeros(6), np.zeros(6))[0])
    assert np.array_equal(M, M.T)
    assert np.all(np.linalg.eigvalsh(M) > 0)
    assert np.allclose(M, np_mass(ODIN), rtol=1e-15)


def test_coriolis_skew_symmetric_and_powerless(odin_model, model_functions):
    rng = np.random.default_rng(7)
    for _ in range(50):
        eta, v, _, _ = random_state(rng)
        C = np.array(model_functions(odin_model.parameter_values, eta, v)[1])
        assert np.array_equal(C, -C.T)
        assert abs(v @ C @ v) <= 1e-12 * np.linalg.norm(v) ** 2 * np.abs(C).max()
        s = rng.normal(size=6)
        assert abs(s @ C @ s) <= 1e-12 * np.linalg.norm(s) ** 2 * np.abs(C).max()
        assert np.allclose(C, oracles.kirchhoff_matrix(np_mass(ODIN), v), rtol=1e-14, atol=1e-12)
        assert np.allclose(C @ v, oracles.kirchhoff_force(np_mass(ODIN), v), rtol=1e-13, atol=1e-12)


def test_coriolis_of_a_full_mass_matrix():
    """m2c for a general (non-diagonal, even unsymmetrised) M: skew and equal to the NumPy form."""
    rng = np.random.default_rng(8)
    vs = ca.SX.sym("v", 6)
    Ms = ca.SX.sym("M", 6, 6)
    fn = ca.Function("C", [Ms, vs], [coriolis_matrix(Ms, vs)])
    for _ in range(20):
        A = rng.normal(size=(6, 6))
        M = A @ A.T + 6 * np.eye(6) + 0.1 * rng.normal(size=(6, 6))
        v = rng.normal(size=6)
        C = np.array(fn(M, v))
        assert np.allclose(C, -C.T, atol=1e-14)
        assert abs(v @ C @ v) < 1e-12 * np.abs(C).max()
        assert np.allclose(C, oracles.kirchhoff_matrix(M, v), rtol=1e-13, atol=1e-13)
        # Kirchhoff's equations: C(v) v from T = v'Mv/2 by AD, not from the matrix's formula
        assert np.allclose(C @ v, oracles.kirchhoff_force(M, v), rtol=1e-13, atol=1e-12)


def test_damping_positive_definite(odin_model, model_functions):
    rng = np.random.default_rng(9)
    for _ in range(50):
        eta, v, _, _ = random_state(rng)
        D = np.array(model_functions(odin_model.parameter_values, eta, 10 * v)[2])
        assert np.all(np.linalg.eigvalsh(0.5 * (D + D.T)) > 0)
        assert np.allclose(D, np_damping(ODIN, 10 * v), rtol=1e-15)


def test_restoring_forces_match_gvect(odin_model, model_functions):
    rng = np.random.default_rng(10)
    P = dict(ODIN, xgW_minus_xbB=1.7, ygW_minus_ybB=-0.9)  # all four lumps nonzero
    m = VehicleModel(P)
    p = ca.SX.sym("p", len(m.parameter_names))
    eta_s = ca.SX.sym("eta", 6)
    fn = ca.Function("g", [p, eta_s], [m.restoring_forces(p, eta_s)])
    for _ in range(20):
        eta = random_state(rng)[0]
        assert np.allclose(np.array(fn(m.parameter_values, eta)).ravel(), np_restoring(P, eta),
                           rtol=1e-14, atol=1e-13)
    # upright and level: only the net weight acts (heave), no moments
    g0 = np.array(model_functions(odin_model.parameter_values, np.zeros(6), np.zeros(6))[3]).ravel()
    assert np.allclose(g0, [0, 0, -ODIN["W_minus_B"], 0, 0, 0], atol=1e-15)


def test_forward_dynamics_satisfy_eq2(cube):
    rng = np.random.default_rng(11)
    for _ in range(20):
        eta, v, _, tau = random_state(rng)
        tau = 100 * tau
        theta = cube.theta_true * rng.uniform(0.5, 1.5, cube.n_theta)
        P = dict(ODIN, **dict(zip(cube.parameter_names, theta)))
        eta_dot, v_dot = (np.array(z).ravel() for z in cube.dynamics(eta, v, tau, theta))
        residual = np_inverse_dynamics(P, eta, v, v, v_dot) - tau
        assert np.linalg.norm(residual) <= 1e-12 * np.linalg.norm(tau)
        ph, th, ps = eta[3:]
        J1 = np.array([[np.cos(ps), -np.sin(ps), 0], [np.sin(ps), np.cos(ps), 0], [0, 0, 1]]) \
            @ np.array([[np.cos(th), 0, np.sin(th)], [0, 1, 0], [-np.sin(th), 0, np.cos(th)]]) \
            @ np.array([[1, 0, 0], [0, np.cos(ph), -np.sin(ph)], [0, np.sin(ph), np.cos(ph)]])
        J2 = np.array([[1, np.sin(ph) * np.tan(th), np.cos(ph) * np.tan(th)],
                       [0, np.cos(ph), -np.sin(ph)],
                       [0, np.sin(ph) / np.cos(th), np.cos(ph) / np.cos(th)]])
        assert np.allclose(eta_dot, np.r_[J1 @ v[:3], J2 @ v[3:]], rtol=1e-13, atol=1e-14)


# ----------------------------------------------------------------------------- regressor
def test_default_adapted_set_is_the_odin_md_list(cube):
    assert list(DEFAULT_ADAPTED) == ["m_T", "I_T", "d_Lt", "d_Qh", "d_Qz", "d_Lr", "d_Qr",
                                     "W_minus_B", "zgW_minus_zbB"]
    assert cube.parameter_names == list(DEFAULT_ADAPTED)
    assert np.array_equal(cube.theta_true, [190.46, 6.20, 25, 94, 125, 5, 3, -9.81, 61.31])


def test_regressor_reproduces_the_inverse_dynamics(cube):
    """Yd theta_d + y0 = M vr' + C(v) vr + D(v) vr + g(eta), at the true and at random theta."""
    rng = np.random.default_rng(12)
    worst = 0.0
    for _ in range(100):
        eta, v, vr, a = random_state(rng)
        Yd, y0 = (np.array(z) for z in cube.regressor(eta, v, vr, a))
        y0 = y0.ravel()
        worst = max(worst, rel(Yd @ cube.theta_true + y0, np_inverse_dynamics(ODIN, eta, v, vr, a)))
        theta = cube.theta_true * rng.uniform(-2, 2, cube.n_theta)
        P = dict(ODIN, **dict(zip(cube.parameter_names, theta)))
        worst = max(worst, rel(Yd @ theta + y0, np_inverse_dynamics(P, eta, v, vr, a)))
        assert np.all(y0 == 0)  # the 9 parameters cover every term (x_g, y_g lumps are 0)
    assert worst < 1e-12


def test_regressor_columns_match_odin_md(cube):
    rng = np.random.default_rng(13)
    for _ in range(100):
        eta, v, vr, a = random_state(rng)
        Yd = np.array(cube.regressor(eta, v, vr, a)[0])
        expected = np_regressor9(eta, v, vr, a)
        assert Yd.shape == (6, 9)
        for j, name in enumerate(cube.parameter_names):
            assert np.allclose(Yd[:, j], expected[:, j], rtol=1e-14, atol=1e-13), name


def test_regressor_of_a_reordered_subset():
    """The regressor is derived for whatever set is named: columns follow the given order."""
    m = VehicleModel(ODIN)
    names = ["d_Qz", "m_T", "W_minus_B"]
    split = split_parameters(m, names)
    eta, v, vr, a = (ca.SX.sym(n, 6) for n in ("eta", "v", "vr", "a"))
    Yd, y0 = regressor(m.inverse_dynamics(split.full, eta, v, vr, a), split)
    fn = ca.Function("Y", [eta, v, vr, a], [Yd, y0])
    rng = np.random.default_rng(14)
    for _ in range(20):
        s = random_state(rng)
        Y, y = (np.array(z) for z in fn(*s))
        full = np_regressor9(*s)
        assert np.allclose(Y, full[:, [4, 0, 7]], rtol=1e-14, atol=1e-13)
        # y0 is everything else, at the true values
        rest = [j for j in range(9) if j not in (4, 0, 7)]
        assert np.allclose(y.ravel(), full[:, rest] @ np.array(split_parameters(m, DEFAULT_ADAPTED).true_values)[rest],
                           rtol=1e-13, atol=1e-12)
        assert np.linalg.norm(y) > 0


def test_nonlinear_parametrization_is_rejected_by_the_regressor():
    m = VehicleModel(dict(ODIN, m=125.0, k=1.5), {"mass": ["m*k"] * 3 + ["I_T"] * 3})
    split = split_parameters(m, ["m", "k"])
    eta, v, vr, a = (ca.SX.sym(n, 6) for n in ("eta", "v", "vr", "a"))
    with pytest.raises(NonlinearParametrizationError, match=r"not linear.*\['k', 'm'\]"):
        regressor(m.inverse_dynamics(split.full, eta, v, vr, a), split)


def test_nonlinear_parametrization_config_raises_a_clear_error():
    cfg = minimal_config(vehicle=NONLINEAR_VEHICLE, adaptation={"parameters": ["m", "k"]})
    rt.load_config(cfg)  # the schema itself is fine
    with pytest.raises(ConfigError) as info:
        rt.build(cfg)
    (path, reason), = info.value.problems
    assert path == "adaptation.parameters"
    assert "not linear" in reason and "'m'" in reason and "'k'" in reason


def test_same_structure_adapting_one_factor_builds_with_a_correct_regressor():
    cfg = minimal_config(vehicle=NONLINEAR_VEHICLE, adaptation={"parameters": ["m"]})
    system = rt.build(cfg)
    assert system.parameter_names == ["m"]
    assert np.array_equal(system.theta_true, [125.0])
    P = dict(ODIN, m_T=125.0 * 1.5)  # the plant's translational mass is m*k
    rng = np.random.default_rng(15)
    for _ in range(30):
        eta, v, vr, a = random_state(rng)
        Yd, y0 = (np.array(z) for z in system.regressor(eta, v, vr, a))
        y0 = y0.ravel()
        assert rel(Yd @ [125.0] + y0, np_inverse_dynamics(P, eta, v, vr, a)) < 1e-12
        full = np_regressor9(eta, v, vr, a)
        assert np.allclose(Yd[:, 0], 1.5 * full[:, 0], rtol=1e-14, atol=1e-13)  # d/dm of m*k*(...)
        # linear in m: any value of m reproduces the model with m_T = 1.5 m
        m_val = rng.uniform(50, 200)
        assert rel(Yd @ [m_val] + y0, np_inverse_dynamics(dict(ODIN, m_T=1.5 * m_val), eta, v, vr, a)) < 1e-12
