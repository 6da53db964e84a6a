"""Every region type through every consumer: schema -> Region -> law, metrics, baselines, plotting, export,
the fleet's packing limit and the NumPy baseline of the speed benchmark.

One config holds one entry of each type (the intersection holds two more), so one build, one
point-tracker build and one compiled export cover them all.  Adding a region type means one
schema class (config) plus one Region class (regions) and its drawing (plotting.regions.DRAWINGS);
the first test fails until all three exist, the others until each consumer handles it.
"""

from __future__ import annotations

import typing

import casadi as ca
import numpy as np
import pytest

import regiontrack as rt
from regiontrack import config as config_module
from regiontrack import regions as rg
from regiontrack.baselines import point_regions
from regiontrack.metrics import compute_metrics, region_labels
from regiontrack.plotting.regions import DRAWINGS, coordinate_bounds, region_shapes, scaling_matrices

from conftest import minimal_config
from test_plotting import fabricated_results

#: one entry per region type; each confines only its own coordinates so that all overlap at d = 0
ENTRIES = {
    "box": {"type": "box", "coordinates": ["phi", "theta", "psi"], "half_widths": [0.05, 0.06, 0.07],
            "kp": [200, 210, 220], "potential_limit": 0.01},
    "sphere": {"type": "sphere", "radius": 0.8, "kp": 20, "potential_limit": 0.5, "center": [0.1, 0, 0]},
    "ellipsoid": {"type": "ellipsoid", "semi_axes": [1.0, 0.7, 0.5], "kp": 30, "potential_limit": 0.5},
    "cylinder": {"type": "cylinder", "axis": "x", "radius": 0.6, "kp": 40, "potential_limit": 0.3},
    "depth_band": {"type": "depth_band", "z_min": -0.4, "z_max": 0.3, "kp": 50, "potential_limit": 0.2},
    "half_space": {"type": "half_space", "normal": {"x": 1.0}, "offset": 0.5, "kp": 60},
    "intersection": {"type": "intersection", "potential_limit": 0.4, "regions": [
        {"type": "box", "coordinates": ["x", "y"], "half_widths": [0.9, 0.9], "kp": 70},
        {"type": "sphere", "radius": 1.2, "kp": 80}]},
}
#: (label, k_p) per region function in the order of f, written out from ENTRIES by hand
EXPECTED = [("regions[0].phi", 200), ("regions[0].theta", 210), ("regions[0].psi", 220),
            ("regions[1] (sphere)", 20), ("regions[2] (ellipsoid)", 30), ("regions[3] (cylinder)", 40),
            ("regions[4] (depth_band)", 50), ("regions[5] (half_space)", 60),
            ("regions[6].regions[0].x", 70), ("regions[6].regions[0].y", 70),
            ("regions[6].regions[1] (sphere)", 80)]


def _config(types):
    return rt.load_config(minimal_config(
        regions=[ENTRIES[k] for k in types], controller={"Kv": [500, 500, 500, 20, 20, 20]},
        reference={"eta_o": ["5 + sin(0.1*t)", "-2 + cos(0.1*t)", "3 + 0.05*t", 0, 0, 0],
                   "scaling": ["1 + 0.05*t", "1 + 0.05*t", "1 + 0.05*t", 1, 1, 1]},
        simulation={"duration": 4, "output_step": 0.5}, plots={"instants": [0, 2]}))


@pytest.fixture(scope="module")
def every_type():
    config = _config(ENTRIES)
    return config, rt.build(config)


def _leaf_classes(cls=rg.Region):
    out = set()
    for sub in cls.__subclasses__():
        out |= {sub} | _leaf_classes(sub)
    return out


def test_each_type_is_one_schema_class_and_one_region_class_with_a_drawing():
    schema = typing.get_args(typing.get_args(config_module.RegionConfig)[0])
    by_type = {typing.get_args(cls.model_fields["type"].annotation)[0]: cls for cls in schema}
    assert set(by_type) == set(rg.REGION_CLASSES) == set(config_module.REGION_TYPES) == set(ENTRIES)
    assert set(rg.REGION_CLASSES.values()) == _leaf_classes()     # no Region class outside the registry
    for kind, entry in ENTRIES.items():
        region = by_type[kind].model_validate(entry).to_region()
        assert type(region) is rg.REGION_CLASSES[kind] and region.kind == kind
        assert len(region.labels("r")) == region.size == len(region.limits()) == len(region.functions(ca.SX.sym("d", 6)))
    assert set(DRAWINGS) == set(rg.REGION_CLASSES.values()) - {rg.Intersection}   # drawn as its parts


def test_law_has_each_function_with_its_gain_label_and_limit(every_type):
    config, system = every_type
    assert region_labels(config) == [label for label, _ in EXPECTED]
    assert system.region_gains.tolist() == [k for _, k in EXPECTED]
    limits = [x for r in system.regions for x in r.limits()]
    assert limits == [0.01] * 3 + [0.5, 0.5, 0.3, 0.2, np.inf] + [0.4] * 3
    # the law's f at a random state is each entry's functions of dEtaS = S (eta - eta_o), in order
    rng = np.random.default_rng(0)
    t, eta = 1.5, rng.normal(size=6)
    out = system.controller(t=t, eta=eta, v=np.zeros(6), theta_hat=system.theta_hat0)
    d = np.diag(scaling_matrices(config, [t])[0]) * (eta - np.array(out["eta_o"]).ravel())
    # f by hand from ENTRIES (the oracle: the formulas of eqs. 6-7 for each shape)
    x, y, z, phi, theta, psi = d
    expected = [phi**2 - 0.05**2, theta**2 - 0.06**2, psi**2 - 0.07**2,
                (x - 0.1)**2 + y**2 + z**2 - 0.8**2, x**2 + (y / 0.7)**2 + (z / 0.5)**2 - 1,
                y**2 + z**2 - 0.6**2, (z + 0.05)**2 - 0.35**2, x - 0.5,
                x**2 - 0.9**2, y**2 - 0.9**2, x**2 + y**2 + z**2 - 1.2**2]
    np.testing.assert_allclose(np.array(out["f"]).ravel(), expected, rtol=1e-12, atol=1e-14)


def test_metrics_report_every_function(every_type):
    config, system = every_type
    results = fabricated_results(config, system)
    metrics = compute_metrics(config, results)
    assert list(metrics["region_functions"]) == [label for label, _ in EXPECTED]
    units = [(f, g) for _, f, g in rt.results.region_functions(config)]
    assert units == [("rad^2", "rad")] * 3 + [("m^2", "m"), ("1", "1/m"), ("m^2", "m"), ("m^2", "m"), ("m", "1"),
                                              ("m^2", "m"), ("m^2", "m"), ("m^2", "m")]


def test_point_tracker_shrinks_every_type_but_the_half_space(every_type):
    config, system = every_type
    types = [k for k in ENTRIES if k != "half_space"]
    data = _config(types).model_dump()
    data["controller"]["type"] = "point"
    shrunk = point_regions(rt.load_config(data))
    assert [type(r) for r in shrunk] == [rg.REGION_CLASSES[k] for k in types]
    eps, delta = 1e-3, 1e-3
    d = ca.SX.sym("d", 6)
    for region, kind in zip(shrunk, types):
        f = ca.Function("f", [d], [ca.vertcat(*region.functions(d))])
        centre = np.zeros(6)
        if kind == "sphere":
            centre[0] = 0.1
        if kind == "depth_band":
            centre[2] = -0.05
        assert np.all(np.array(f(centre)) < 0), kind                 # the centre is inside ...
        for j in range(6):                                            # ... and nothing 2 eps away along
            e = centre + 2 * eps * np.eye(6)[j]                       # a coordinate the region confines
            confined = {c for c, _, _ in region.bounds()}
            if rg.COORDINATES[j] in confined:
                assert np.max(np.array(f(e))) > 0, (kind, j)
        # far-field gradient kept: kp' L' equals kp L (ellipsoid: times c^2, c = eps / a_max)
        original = rt.load_config(data).regions[types.index(kind)].to_region()
        scale = (eps / max(original.semi_axes)) ** 2 if kind == "ellipsoid" else 1.0
        np.testing.assert_allclose(np.array(region.gains()) * np.array(region.limits()),
                                   np.array(original.gains()) * scale * np.array(original.limits()), rtol=1e-12)
    data["regions"] = [ENTRIES["half_space"] | {"potential_limit": 0.1}]
    with pytest.raises(rt.ConfigError, match="half-space"):
        point_regions(rt.load_config(data))


def test_plotting_draws_and_bounds_every_type(every_type):
    config, system = every_type
    bounds = coordinate_bounds(config, np.array([0.0, 2.0]))
    # one shaded bound per (leaf, coordinate) it confines: box 3 + sphere 3 + ellipsoid 3 + cylinder 2
    # + depth band 1 + half-space 1 + intersection's box 2 and sphere 3
    assert sum(len(v) for v in bounds.values()) == 18
    lower, upper, _ = bounds[5][0]                          # psi of the attitude box, S = 1
    np.testing.assert_array_equal(upper, [0.07, 0.07])
    lower, upper, _ = bounds[0][2]                          # the half-space: S_x x <= 0.5, S_x = 1 + 0.05 t
    assert np.all(np.isneginf(lower)) and np.allclose(upper, [0.5, 0.5 / 1.1], rtol=1e-14)
    eta_o = np.array([5.0, -2.0, 3.0, 0, 0, 0])
    view = (eta_o[:3] - 3, eta_o[:3] + 3)
    drawn = {shape.region for entry in config.regions for shape in region_shapes(entry, eta_o, np.eye(6), view)}
    assert drawn == set(ENTRIES) - {"intersection"}


def test_export_generates_c_for_every_type(every_type, tmp_path, cache_dir):
    from regiontrack.export import export_controller

    config, _ = every_type
    report = export_controller(config, tmp_path / "export", emulate=False, states=20, cache_dir=cache_dir)
    if report.tau_check is None:
        pytest.skip(f"no host C compiler: {report.messages}")
    assert report.tau_check["statuses_ok"] and report.tau_check["max_rel"] < 1e-12, report.tau_check


def test_packing_limit_bounds_every_type_that_bounds_the_position(every_type):
    """The capacity bound of each region (or intersection part) bounding x, y and z on its own, against the
    volumes written out by hand: vol(K + B(r/2)) <= 8 prod(a + r/2) for a box, (4/3) pi prod(a + r/2) for a
    sphere or an ellipsoid of semi-axes a."""
    from regiontrack.fleet.packing import KEPLER_DENSITY, _bounded_shapes, region_capacity

    config, _ = every_type
    shapes = list(_bounded_shapes(config))
    assert [label for _, _, label in shapes] == ["sphere 1", "ellipsoid 2", "sphere 1"]   # the last: a part
    r = 0.3
    for (fill, half, _), semi in zip(shapes, ([0.8] * 3, [1.0, 0.7, 0.5], [1.2] * 3)):
        np.testing.assert_allclose(half, semi, rtol=1e-15)
        volume = 4 / 3 * np.pi * np.prod(np.array(semi) + r / 2)
        np.testing.assert_allclose(region_capacity(fill, half, r), KEPLER_DENSITY * volume / (np.pi / 6 * r**3),
                                   rtol=1e-14)
    box = rt.load_config(minimal_config()).regions[0].to_region()      # x, y, z half-widths 0.3
    np.testing.assert_allclose(region_capacity(box.box_fill, np.full(3, 0.3), r),
                               KEPLER_DENSITY * 8 * 0.45**3 / (np.pi / 6 * r**3), rtol=1e-14)


def test_numpy_baseline_has_every_type_of_distance_form():
    """benchmarks/_numpy_closed_loop.py takes its regions from Region.distance_form: its closed loop (v_r' by
    the hand formula) equals the toolkit's for box, sphere, cylinder, depth band and an intersection of them;
    the ellipsoid and the half-space (no |d - c|^2 - r^2 form) are refused by name."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from _numpy_closed_loop import NumpyClosedLoop, compare_with_casadi

    types = ["box", "sphere", "cylinder", "depth_band", "intersection"]
    cfg = minimal_config(regions=[ENTRIES[k] for k in types], controller={"Kv": [500, 500, 500, 20, 20, 20]})
    model = NumpyClosedLoop(cfg)
    assert [f.r2 for f in model.functions] == pytest.approx(
        [0.05**2, 0.06**2, 0.07**2, 0.8**2, 0.6**2, 0.35**2, 0.9**2, 0.9**2, 1.2**2], rel=1e-15)
    rows = compare_with_casadi(rt.build(rt.load_config(cfg)), model, n_random=4)
    assert max(row["worst"] for row in rows) < 1e-9, rows
    assert sum(row["branches"][2] for row in rows) > 0          # some states on the linear part of P
    for kind in ("ellipsoid", "half_space"):
        with pytest.raises(NotImplementedError, match=kind):
            NumpyClosedLoop(minimal_config(regions=[ENTRIES[kind]]))
