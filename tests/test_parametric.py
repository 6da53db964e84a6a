"""Runtime parameters (config ``parameters:``) and the waypoint reference.

- a variant run through p matches a fresh build with those numbers baked in (RK4, 10 s);
- a second variant reuses the compiled library (same cache key, no compile);
- the layout, p from {key path: value} and the error messages;
- the natural cubic spline of ``reference.waypoints`` against SciPy's, its AD derivatives
  against finite differences, and continuity of value, slope and curvature at the knots.
"""

import copy
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import yaml
from scipy.interpolate import CubicSpline

import regiontrack as rt
from regiontrack.compiled import generate_source
from regiontrack.config import ConfigError
from regiontrack.simulation import Simulator
from regiontrack.waypoints import natural_cubic_spline, waypoint_reference

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
TIMES = [0.0, 4.0, 8.0, 12.0]
POSES = [[5, -1, 3, 0, 0, 0], [6, -2, 3.2, 0, 0, 0.2], [5.5, -3, 3.4, 0.05, 0, 0.1], [5, -2, 3.6, 0, 0, 0]]


def waypoint_cube(duration=10.0, parameters=("controller.Kv", "regions[0].half_widths", "reference.waypoints")):
    cfg = yaml.safe_load((CONFIGS / "cube.yaml").read_text())
    cfg["name"] = "cube_waypoints"
    cfg["simulation"]["duration"] = duration
    del cfg["reference"]["eta_o"]
    cfg["reference"]["waypoints"] = {"times": list(TIMES), "poses": copy.deepcopy(POSES)}
    cfg["parameters"] = list(parameters)
    return cfg


VARIANT = {"controller.Kv[0]": 300.0, "controller.Kv[4]": 35.0, "regions[0].half_widths[1]": 0.2,
           "reference.waypoints.poses[2]": [5.8, -3.2, 3.3, 0.0, 0.02, 0.15]}


def baked(cfg, overrides):
    """The config with ``overrides`` written into it and no runtime parameters."""
    from regiontrack.parametric import parse_key_path

    cfg = copy.deepcopy(cfg)
    cfg["parameters"] = []
    for key, value in overrides.items():
        *head, last = parse_key_path(key)
        node = cfg
        for part in head:
            node = node[part]
        node[last] = value
    return cfg


@pytest.fixture(scope="module")
def parametric(cache_dir):
    system = rt.build(waypoint_cube())
    simulator = Simulator(system, cache_dir=cache_dir, progress=False)
    return system, simulator, simulator.run()


def test_variant_through_p_matches_a_baked_build(parametric, cache_dir):
    """Done-when of issue 12: Kv, a region size and a waypoint changed through p, 10 s of RK4."""
    system, simulator, default = parametric
    p = system.parameter_vector(VARIANT)
    variant = simulator.run(p=p)
    reference = Simulator(rt.build(baked(waypoint_cube(), VARIANT)), cache_dir=cache_dir, progress=False).run()
    assert variant.status == reference.status == "completed"
    assert variant.t[-1] == pytest.approx(10.0)
    assert np.max(np.abs(variant.x - reference.x)) <= 1e-12
    for name in ("tau", "f", "eta_o", "V"):
        scale = max(1.0, np.max(np.abs(reference.outputs[name])))
        assert np.max(np.abs(variant.outputs[name] - reference.outputs[name])) <= 1e-12 * scale, name
    assert np.max(np.abs(variant.x - default.x)) > 1e-2   # the change matters


def test_a_second_variant_costs_no_compile(parametric, cache_dir):
    """Configs that differ only in marked numbers share one library (the C has no defaults)."""
    system, simulator, _ = parametric
    other = baked(waypoint_cube(), VARIANT)
    other["parameters"] = waypoint_cube()["parameters"]
    second = Simulator(rt.build(other), cache_dir=cache_dir, progress=False).compile()
    assert second.key == simulator.library.key
    assert second.cache_hit and second.compile_seconds == 0.0
    # while the same change baked in is another program
    plain = Simulator(rt.build(baked(waypoint_cube(), {})), progress=False)
    assert generate_source(plain.functions(), "x") != generate_source(simulator.functions(), "x")


def test_run_takes_x0_and_checks_p(parametric):
    system, simulator, default = parametric
    x0 = system.x0.copy()
    x0[0] += 0.5
    moved = simulator.run(x0=x0)
    assert np.array_equal(moved.x[0], x0) and not np.allclose(moved.x[-1], default.x[-1])
    with pytest.raises(ValueError, match=r"p needs \d+ entries"):
        simulator.run(p=np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        simulator.run(p=np.full(system.n_p, np.nan))
    assert np.array_equal(simulator.run(p=system.parameter_vector()).x, default.x)


def test_empty_parameters_generate_the_same_code():
    cfg = yaml.safe_load((CONFIGS / "cube.yaml").read_text())
    with_key = dict(cfg, parameters=[])
    a, b = (Simulator(rt.build(c), progress=False).functions() for c in (cfg, with_key))
    assert generate_source(a, "x") == generate_source(b, "x")
    assert rt.build(with_key).controller.n_in() == 4


def test_cvodes_run_with_p(cache_dir):
    """CVODES gets p after the chunk's start time in its parameter vector: the compiled run at
    p against CasADi's own CVODES on the uncompiled closed_loop(t, x, p)."""
    from regiontrack.simulation import cvodes_rhs

    cfg = yaml.safe_load((CONFIGS / "cube.yaml").read_text())
    cfg["simulation"] = {"duration": 0.2, "integrator": "cvodes", "rtol": 1e-10, "atol": 1e-10}
    cfg["parameters"] = ["controller.Kv", "regions[0].half_widths"]
    system = rt.build(cfg)
    p = system.parameter_vector({"controller.Kv[1]": 250.0, "regions[0].half_widths[2]": 0.4})
    run = Simulator(system, cache_dir=cache_dir, progress=False).run(p=p)
    assert run.status == "completed"
    x, t = ca.SX.sym("x", system.nx), ca.SX.sym("t")
    ode = ca.Function("ode", [t, x], [system.closed_loop(t, x, p)])
    vm = ca.integrator("vm", "cvodes", {"x": x, "t": t, "ode": ode(t, x)}, 0.0, run.t[1:],
                       {"abstol": 1e-11, "reltol": 1e-11})
    ref = np.array(vm(x0=system.x0)["xf"]).T
    assert np.max(np.abs(run.x[1:] - ref)) < 1e-6
    rhs = cvodes_rhs(system)   # the slot order, at one point
    assert np.allclose(np.array(rhs(0.3, system.x0, 0, np.r_[1.2, p], 0)[0]),
                       np.array(system.closed_loop(1.5, system.x0, p)))


# ----------------------------------------------------------------------------- layout and errors
def test_layout_names_slices_and_defaults():
    cfg = waypoint_cube(parameters=["controller.Kv", "regions[1]", "reference.waypoints.times",
                                    "vehicle.parameters.m_T", "initial_state.eta"])
    system = rt.build(cfg)
    layout = system.parameter_layout
    assert [e.key_path for e in layout] == cfg["parameters"]
    assert [e.name for e in layout] == ["controller_Kv", "regions_1", "reference_waypoints_times",
                                        "vehicle_parameters_m_T", "initial_state_eta"]
    stops = [e.slice.stop for e in layout]
    assert [e.slice.start for e in layout] == [0, *stops[:-1]] and layout.size == stops[-1]
    p = layout.defaults()
    assert np.array_equal(p[layout["controller.Kv"].slice], [500, 500, 500, 20, 20, 20])
    assert np.array_equal(p[layout["reference.waypoints.times"].slice], TIMES)
    assert p[layout["vehicle.parameters.m_T"].slice] == [190.46]
    assert np.allclose(p[layout["initial_state.eta"].slice], [7, -3, 1, np.pi / 18, -np.pi / 18, np.pi / 12])
    assert set(layout["regions[1]"].element_paths) >= {"regions[1].kp", "regions[1].half_widths[2]"}
    assert layout["vehicle.parameters.m_T"].unit == "kg"
    # x(0) follows p: eta(0) and theta_hat(0) = 0.5 m_T
    q = system.parameter_vector({"initial_state.eta[0]": 8.0, "vehicle.parameters.m_T": 100.0})
    x0 = system.x0_for(q)
    assert x0[0] == 8.0 and x0[12] == 50.0 and np.array_equal(system.x0_for(), system.x0)


@pytest.mark.parametrize("overrides, where", [
    ({"controller.Kv[2]": -1.0}, "controller.Kv[2]"),
    ({"regions[0].half_widths[0]": 0.0}, "regions[0].half_widths[0]"),
    ({"reference.waypoints.times[2]": 3.0}, "reference.waypoints.times"),
])
def test_p_is_validated_like_a_config(overrides, where):
    system = rt.build(waypoint_cube())
    with pytest.raises(ConfigError) as info:
        system.parameter_vector(overrides)
    assert any(path.startswith(where) for path, _ in info.value.problems), info.value.problems
    system.parameter_vector(overrides, validate=False)   # an expert may skip it


@pytest.mark.parametrize("parameters, message", [
    (["controller.Kw"], "names no value"),
    (["controller.Kv[9]"], "names no value"),
    (["simulation.step"], "cannot be a runtime parameter"),
    (["controller.Kv", "controller.Kv[1]"], "already marked"),
    (["regions[0"], "malformed key path"),
])
def test_bad_marks_are_named(parameters, message):
    with pytest.raises(ConfigError, match=message) as info:
        rt.build(waypoint_cube(parameters=parameters))
    assert info.value.problems[0][0].startswith("parameters")


def test_an_expression_cannot_be_marked():
    cfg = yaml.safe_load((CONFIGS / "cube.yaml").read_text())
    cfg["parameters"] = ["reference.eta_o[0]"]
    with pytest.raises(ConfigError, match="expression of t.*waypoints"):
        rt.build(cfg)
    cfg["parameters"] = ["reference.eta_o[3]"]   # a number inside eta_o is fine
    assert rt.build(cfg).n_p == 1


def test_unknown_override_is_named():
    system = rt.build(waypoint_cube())
    with pytest.raises(KeyError, match="controller.alpha is not a runtime parameter"):
        system.parameter_vector({"controller.alpha": 2.0})


# ----------------------------------------------------------------------------- waypoints
def spline_function(times, values):
    t = ca.SX.sym("t")
    y = natural_cubic_spline(t, times, values)
    d1 = ca.jacobian(y, t)
    return ca.Function("y", [t], [y, d1, ca.jacobian(d1, t)])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_spline_matches_scipy_natural_cubic_spline(seed):
    rng = np.random.default_rng(seed)
    n = rng.integers(3, 9)
    times = np.cumsum(rng.uniform(0.3, 3.0, n))
    values = rng.normal(size=n)
    f = spline_function(times.tolist(), values.tolist())
    oracle = CubicSpline(times, values, bc_type="natural")
    for tt in rng.uniform(times[0], times[-1], 50):
        y, d1, d2 = (float(v) for v in f(tt))
        assert y == pytest.approx(float(oracle(tt)), abs=1e-12)
        assert d1 == pytest.approx(float(oracle(tt, 1)), abs=1e-10)
        assert d2 == pytest.approx(float(oracle(tt, 2)), abs=1e-9)
    for tk, yk in zip(times, values):   # it interpolates
        assert float(f(tk)[0]) == pytest.approx(yk, abs=1e-12)


def test_spline_is_c2_at_the_knots_and_beyond_the_ends():
    rng = np.random.default_rng(5)
    times = [0.0, 1.0, 2.5, 3.0, 5.0]
    values = rng.normal(size=5).tolist()
    f = spline_function(times, values)
    eps = 1e-7
    for tk in times:
        left, right = (np.array([float(v) for v in f(tk + s)]) for s in (-eps, eps))
        assert np.allclose(left, right, atol=1e-5), (tk, left, right)
    # the end curvature is zero, and the continuation is the end tangent line
    assert float(f(times[0])[2]) == pytest.approx(0, abs=1e-12)
    y_end, slope_end, _ = (float(v) for v in f(times[-1]))
    for tt in (6.0, 9.0):
        y, d1, d2 = (float(v) for v in f(tt))
        assert y == pytest.approx(y_end + slope_end * (tt - times[-1]), abs=1e-12) and d1 == pytest.approx(slope_end)
        assert d2 == 0.0


def test_ad_derivatives_match_finite_differences():
    """eta_o' and eta_o'' from AD against central differences of eta_o (away from the knots)."""
    t = ca.SX.sym("t")
    eta_o = waypoint_reference(t, TIMES, POSES)
    d1 = ca.jacobian(eta_o, t)
    f = ca.Function("eta_o", [t], [eta_o, d1, ca.jacobian(d1, t)])
    rng = np.random.default_rng(7)
    h = 1e-4
    for tt in rng.uniform(-2, 14, 40):
        if min(abs(tt - tk) for tk in TIMES) < 3 * h:
            continue
        y, a, b = (np.array(v).ravel() for v in f(tt))
        yp, ym = (np.array(f(tt + s)[0]).ravel() for s in (h, -h))
        assert np.allclose(a, (yp - ym) / (2 * h), atol=1e-7)
        assert np.allclose(b, (yp - 2 * y + ym) / h**2, atol=1e-5)


def test_symbolic_waypoints_evaluate_like_numeric_ones():
    """With times and poses symbolic (runtime parameters), evaluated at random knots."""
    t = ca.SX.sym("t")
    T = ca.SX.sym("T", 4)
    Y = ca.SX.sym("Y", 4)
    f = ca.Function("y", [t, T, Y], [natural_cubic_spline(t, [T[i] for i in range(4)], [Y[i] for i in range(4)])])
    rng = np.random.default_rng(8)
    for _ in range(5):
        times = np.cumsum(rng.uniform(0.5, 2, 4))
        values = rng.normal(size=4)
        oracle = CubicSpline(times, values, bc_type="natural")
        for tt in rng.uniform(times[0], times[-1], 10):
            assert float(f(tt, times, values)) == pytest.approx(float(oracle(tt)), abs=1e-12)


def test_waypoint_config_errors():
    cfg = waypoint_cube()
    cfg["reference"]["waypoints"]["times"] = [0, 4, 4, 12]
    with pytest.raises(ConfigError, match="increase strictly"):
        rt.load_config(cfg)
    cfg = waypoint_cube()
    cfg["reference"]["eta_o"] = [0, 0, 0, 0, 0, 0]
    with pytest.raises(ConfigError, match="either eta_o .* or waypoints, not both"):
        rt.load_config(cfg)
    cfg = waypoint_cube()
    cfg["reference"]["waypoints"]["poses"][1] = [1, 2, 3]
    with pytest.raises(ConfigError, match="needs 6 entries"):
        rt.load_config(cfg)
