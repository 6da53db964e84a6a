"""Asymmetric limits, dead band and saturation-aware allocation (regiontrack.thrusters), against
scipy's bounded least squares (lsq_linear, a solver outside the compiled loop) as the oracle."""

import casadi as ca
import numpy as np
import pytest
import yaml
from pathlib import Path
from scipy.optimize import lsq_linear

import regiontrack as rt
from regiontrack.config import ConfigError
from regiontrack.thrusters import ThrusterModel, allocation_matrix
from regiontrack.vehicles import load_preset

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
SETTINGS = load_preset("bluerov2_heavy").thruster_settings()
B = allocation_matrix(np.array(SETTINGS["positions"]), np.array(SETTINGS["directions"]))
LO, HI = -40.0 * np.ones(8), 50.0 * np.ones(8)
SCALE = np.array([120, 120, 150, 30, 30, 25])   # N, N m: demands that often saturate


def allocator(**options):
    thr = ThrusterModel(B, 50.0, reverse_limit=40.0, allocation="saturation_aware", **options)
    tau = ca.SX.sym("tau", 6)
    return thr, ca.Function("alloc", [tau], [thr.command(tau), thr.saturate(thr.allocate(tau)),
                                             thr.produced(thr.command(tau))])


def objective(f, tau):
    """1/2 (B f - tau)' (B B')^-1 (B f - tau), written out with a solve."""
    r = B @ f - tau
    return 0.5 * r @ np.linalg.solve(B @ B.T, r)


def optimum(tau):
    L = np.linalg.cholesky(np.linalg.inv(B @ B.T))   # L L' = (B B')^-1
    return lsq_linear(L.T @ B, L.T @ tau, bounds=(LO, HI), tol=1e-13).x


def demands(n, seed=0):
    rng = np.random.default_rng(seed)
    return rng.normal(0, 1, (n, 6)) * SCALE


def test_bounds_hold_and_the_optimum_is_reached():
    _, fn = allocator()
    saturating = 0
    for tau in demands(150):
        f, clipped, _ = (np.array(x).ravel() for x in fn(tau))
        assert np.all(f >= LO) and np.all(f <= HI)
        if np.all(clipped == np.linalg.pinv(B) @ tau):
            continue
        saturating += 1
        J, J_clip, J_opt = objective(f, tau), objective(clipped, tau), objective(optimum(tau), tau)
        assert J <= J_clip * (1 + 1e-12) + 1e-12          # never worse than pseudo-inverse + clip
        assert J - J_opt <= 1e-4 * (J_clip - J_opt) + 1e-9 * max(J_opt, 1.0), (J, J_clip, J_opt)
    assert saturating > 100


def test_pseudo_inverse_bit_for_bit_when_nothing_saturates():
    _, fn = allocator()
    B_pinv = np.linalg.pinv(B)
    for tau in demands(100, seed=1) * 0.1:
        f0 = B_pinv @ tau
        assert np.all((f0 > LO) & (f0 < HI))
        f = np.array(fn(tau)[0]).ravel()
        assert np.array_equal(f, np.array(ca.DM(B_pinv) @ ca.DM(tau)).ravel())


def test_null_space_absorbs_a_saturation_the_pseudo_inverse_cannot():
    """A feasible demand whose minimum-norm thrusts saturate: the iteration meets it exactly."""
    rng = np.random.default_rng(4)
    met = 0
    _, fn = allocator()
    for _ in range(200):
        f_feasible = rng.uniform(LO, HI)
        tau = B @ f_feasible
        if np.all((np.linalg.pinv(B) @ tau >= LO) & (np.linalg.pinv(B) @ tau <= HI)):
            continue
        f, clipped, _ = (np.array(x).ravel() for x in fn(tau))
        assert np.linalg.norm(B @ f - tau) <= 1e-3 * np.linalg.norm(tau) + 1e-9
        assert np.linalg.norm(B @ clipped - tau) > np.linalg.norm(B @ f - tau)
        met += 1
    assert met > 20


def test_dead_band_removes_small_thrusts_continuously():
    thr = ThrusterModel(B, 50.0, reverse_limit=40.0, dead_band=2.0)
    f = ca.SX.sym("f", 8)
    fn = ca.Function("p", [f], [thr.produced(f)])
    x = np.array([-40, -2.0, -1.0, 0.0, 0.5, 2.0, 2.5, 50.0])
    np.testing.assert_array_equal(np.array(fn(x)).ravel(), [-38, 0, 0, 0, 0, 0, 0.5, 48])


def test_config_with_the_preset_thrusters(tmp_path):
    cfg = yaml.safe_load((CONFIGS / "bluerov2_cube.yaml").read_text())
    cfg["plant"] = {"thrusters": {"allocation": "saturation_aware"}}
    loaded = rt.load_config(cfg)
    tc = loaded.plant.thrusters
    assert (tc.limit, tc.reverse_limit, tc.dead_band) == (50.0, 40.0, None) and len(tc.positions) == 8
    assert load_preset("bluerov2_heavy").thruster_settings(dead_band=True)["dead_band"] == 2.0
    system = rt.build(loaded)
    assert np.allclose(system.thrusters.B, B) and np.all(system.thrusters.lower == -40.0)
    cfg["plant"]["thrusters"]["dead_band"] = 45.0
    with pytest.raises(ConfigError, match="dead_band"):
        rt.load_config(cfg)
    cfg["plant"]["thrusters"].update(dead_band=1.0, reverse_limit=[40.0] * 7)
    with pytest.raises(ConfigError, match="reverse_limit"):
        rt.load_config(cfg)


def test_thrust_curve_compensated_and_not():
    """von Benzon's F(u) (about +-30 N at |u| = 1): compensated, the thrusters make what was
    allocated (bisection to 2^-40 of the command); uncompensated, F(f / F(1))."""
    coefficients = load_preset("bluerov2_heavy").thrust_curve()

    def F(u):
        return sum(c * u ** (k + 1) for k, c in enumerate(coefficients))   # written out again

    f = ca.SX.sym("f", 8)
    x = np.array([-30.0, -12.5, -0.3, 0.0, 0.01, 7.0, 16.6, 30.0])
    for compensated, expected in ((True, x), (False, F(np.where(x >= 0, x / F(1.0), x / -F(-1.0))))):
        thr = ThrusterModel(B, 30.0, thrust_curve=coefficients, curve_compensated=compensated)
        produced = np.array(ca.Function("p", [f], [thr.produced(f)])(x)).ravel()
        np.testing.assert_allclose(produced, expected, rtol=0, atol=1e-9)
    assert not np.allclose(expected, x, atol=0.5)   # the uncompensated curve is a real nonlinearity
    with pytest.raises(ValueError, match="exceed what the thrust curve reaches"):
        ThrusterModel(B, 50.0, reverse_limit=40.0, thrust_curve=coefficients)
    cfg = yaml.safe_load((CONFIGS / "bluerov2_cube.yaml").read_text())
    cfg["plant"]["thrusters"].update(thrust_curve=coefficients)
    with pytest.raises(ConfigError, match="plant.thrusters.*thrust curve"):
        rt.build(cfg)
    cfg["plant"]["thrusters"].update(limit=30.0, reverse_limit=30.0)
    assert rt.build(cfg).thrusters.thrust_curve == coefficients
