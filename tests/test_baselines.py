"""Baselines: adaptive point tracking (the region law on shrunk regions) and PD + gravity compensation.

Checked against: the region tracker's own far-field gradient (the point tracker must keep it),
the Slotine-Li form dXi = K d with K = 2 kp L, and the PD + g formula written out in NumPy.
"""

from pathlib import Path

import numpy as np
import pytest

import regiontrack as rt
from regiontrack.baselines import point_regions
from conftest import configured

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def outputs(system, t, eta, v=None, theta_hat=None):
    v = np.zeros(6) if v is None else v
    theta_hat = system.theta_hat0 if theta_hat is None else theta_hat
    names = system.controller.name_out()
    return dict(zip(names, (np.array(z).ravel() for z in system.controller(t, eta, v, theta_hat))))


def eta_o(system, t):
    return outputs(system, t, system.x0[:6])["eta_o"]


@pytest.mark.parametrize("name", ["cube", "pipe"])
def test_point_tracker_keeps_the_far_field_gradient(name):
    region = rt.build(CONFIGS / f"{name}.yaml")
    point = rt.build(configured(name, controller={"type": "point"}))
    rng = np.random.default_rng(0)
    for _ in range(50):
        t = rng.uniform(0, 60)
        # every coordinate well beyond its region's linear threshold
        offset = rng.choice([-1, 1], 6) * rng.uniform(1.0, 3.0, 6) * np.r_[1, 1, 1, 0.2, 0.2, 0.2]
        eta = eta_o(region, t) + offset
        a, b = outputs(region, t, eta), outputs(point, t, eta)
        assert np.allclose(b["dxi"], a["dxi"], rtol=1e-12, atol=1e-12)
        assert np.allclose(b["tau"], a["tau"], rtol=1e-9)


def test_point_tracker_is_slotine_li_near_the_point():
    """dXi = K d per coordinate with K = 2 kp L of the cube's boxes, from ~2 mm to far away."""
    point = rt.build(configured("cube", controller={"type": "point"}))
    K = np.r_[[2 * 20 * 0.0125] * 3, [2 * 200 * 0.003] * 3]
    eps_delta = 2e-3
    rng = np.random.default_rng(1)
    for _ in range(50):
        t = rng.uniform(0, 60)
        d = rng.choice([-1, 1], 6) * np.exp(rng.uniform(np.log(3e-3), np.log(2.0), 6)) * np.r_[1, 1, 1, .1, .1, .1]
        d = np.where(np.abs(d) < eps_delta * 1.01, np.sign(d) * eps_delta * 1.01, d)
        out = outputs(point, t, eta_o(point, t) + d)
        # P = kp' L' (d^2 - eps^2) - kp' L'^2 / 2 beyond the transition: dXi = 2 kp' L' d = K d
        assert np.allclose(out["dxi"], K * d, rtol=1e-10, atol=1e-14)
    # inside the 2 mm ball it is softer (quartic) and zero at the point itself
    out = outputs(point, 0.0, eta_o(point, 0.0))
    assert np.all(out["dxi"] == 0)


def test_point_tracker_measures_the_task_region():
    region = rt.build(CONFIGS / "cube.yaml")
    point = rt.build(configured("cube", controller={"type": "point"}))
    rng = np.random.default_rng(2)
    for _ in range(20):
        t = rng.uniform(0, 60)
        eta = eta_o(region, t) + rng.normal(0, 0.3, 6) * np.r_[1, 1, 1, 0.1, 0.1, 0.1]
        f_region = outputs(region, t, eta)["f"]
        assert np.array_equal(np.array(point.task_region(t, eta)[0]).ravel(), f_region)
        assert np.array_equal(np.array(region.task_region(t, eta)[0]).ravel(), f_region)
        assert np.all(outputs(point, t, eta)["f"] >= f_region)      # the shrunk region is inside


def test_point_transform_of_ellipsoids_depth_bands_and_intersections():
    cfg = configured("cube", regions=[
        {"type": "intersection", "potential_limit": 0.05, "regions": [
            {"type": "ellipsoid", "semi_axes": [0.8, 0.4, 0.3], "kp": 50},
            {"type": "depth_band", "z_min": -0.3, "z_max": 0.3, "kp": 80}]},
        {"type": "cylinder", "axis": "x", "radius": 0.5, "kp": 30, "potential_limit": 0.02}])
    region = rt.build(cfg)
    cfg["controller"]["type"] = "point"
    shrunk = point_regions(rt.load_config(cfg))
    ell, band = shrunk[0].regions
    assert max(ell.semi_axes) == pytest.approx(1e-3) and band.z_max - band.z_min == pytest.approx(2e-3)
    assert 0.5 * (band.z_min + band.z_max) == pytest.approx(0.0, abs=1e-15)
    point = rt.build(cfg)
    rng = np.random.default_rng(3)
    for _ in range(30):
        t = rng.uniform(0, 60)
        d = rng.choice([-1, 1], 6) * rng.uniform(2.0, 4.0, 6) * np.r_[1, 1, 1, 0, 0, 0]
        eta = eta_o(region, t) + d
        assert np.allclose(outputs(point, t, eta)["dxi"], outputs(region, t, eta)["dxi"], rtol=1e-9)


@pytest.mark.parametrize("regions, message", [
    ([{"type": "half_space", "normal": {"x": 1.0}, "kp": 10, "potential_limit": 0.1}], "half-space"),
    ([{"type": "sphere", "radius": 1.0, "kp": 10}], "potential_limit"),
])
def test_point_transform_refuses_what_it_cannot_shrink(regions, message):
    with pytest.raises(rt.ConfigError, match=message):
        rt.build(configured("cube", controller={"type": "point"}, regions=regions))


from oracles import J as np_J  # noqa: E402


def test_pd_plus_gravity_is_the_documented_law():
    Kp, Kd = [250, 250, 250, 24, 24, 24], [500, 500, 400, 20, 20, 10]
    pd = rt.build(configured("cube", controller={"type": "pd", "Kp": Kp, "Kd": Kd}))
    from test_plant import np_g
    rng = np.random.default_rng(4)
    for _ in range(30):
        t = rng.uniform(0, 60)
        eta = eta_o(pd, t) + rng.normal(0, 0.5, 6) * np.r_[1, 1, 1, 0.2, 0.2, 0.2]
        v = rng.normal(0, 0.3, 6)
        theta_hat = pd.theta_true * rng.uniform(0.3, 1.7, pd.n_theta)
        out = outputs(pd, t, eta, v, theta_hat)
        J = np_J(eta)
        expected = np_g(eta) - J.T @ (np.diag(Kp) @ (eta - out["eta_o"]) + np.diag(Kd) @ (J @ v))
        assert np.allclose(out["tau"], expected, rtol=1e-12, atol=1e-10)
        assert np.all(out["theta_hat_dot"] == 0)
    # Kd defaults to Kv
    pd_default = rt.build(configured("cube", controller={"type": "pd", "Kp": Kp}))
    Kv = pd_default.config.controller.Kv
    eta = eta_o(pd_default, 1.0) + 0.1
    v = np.full(6, 0.2)
    J = np_J(eta)
    expected = np_g(eta) - J.T @ (np.diag(Kp) @ (eta - eta_o(pd_default, 1.0)) + np.diag(Kv) @ (J @ v))
    assert np.allclose(outputs(pd_default, 1.0, eta, v)["tau"], expected, rtol=1e-12)


def test_controller_type_config_checks():
    with pytest.raises(rt.ConfigError, match="needs Kp"):
        rt.load_config(configured("cube", controller={"type": "pd"}))
    with pytest.raises(rt.ConfigError, match="only by controller.type pd"):
        rt.load_config(configured("cube", controller={"Kp": [1] * 6}))
    assert rt.load_config(CONFIGS / "cube.yaml").controller.type == "region"
