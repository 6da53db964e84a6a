"""Config validation through load_config / rt.build: every problem with its key path and a reason."""

import copy
from pathlib import Path

import numpy as np
import pytest

import regiontrack as rt
from regiontrack.config import ConfigError, load_config

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def base_config(**overrides):
    """A minimal valid config (the paper's pipe, sphere + orientation box)."""
    cfg = {
        "controller": {"Kv": [300, 300, 300, 50, 50, 50], "alpha": 1},
        "reference": {"eta_o": ["5 - 0.1*t", -2, 3, 0, 0, 0],
                      "scaling": ["1 + 0.1*t", "1 + 0.1*t", "1 + 0.1*t", 1, 1, 1]},
        "regions": [
            {"type": "sphere", "radius": 1.2, "kp": 2000},
            {"type": "box", "coordinates": ["phi", "theta", "psi"], "half_widths": [0.05, 0.05, 0.05],
             "kp": [700, 700, 700]},
        ],
        "initial_state": {"eta": [7, -1.2, 3.6, "pi/36", "-pi/36", "pi/18"]},
        "simulation": {"duration": 65},
    }
    cfg.update(copy.deepcopy(overrides))
    return cfg


def edit(cfg, path, value=None, delete=False):
    """Set (or delete) cfg[path[0]][path[1]]... and return cfg."""
    node = cfg
    for key in path[:-1]:
        node = node[key]
    if delete:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return cfg


def problems_of(cfg, build=False):
    with pytest.raises(ConfigError) as info:
        (rt.build if build else load_config)(cfg)
    problems = info.value.problems
    assert problems, "a ConfigError must list its problems"
    for path, reason in problems:
        assert isinstance(path, str) and isinstance(reason, str) and reason
        assert path in str(info.value) and reason in str(info.value)  # the message shows them all
    return problems


def assert_problem(problems, path, *fragments):
    matching = [reason for p, reason in problems if p == path]
    assert matching, f"no problem at {path!r}: {problems}"
    assert any(all(f.lower() in r.lower() for f in fragments) for r in matching), (path, fragments, matching)


# ----------------------------------------------------------------------------- valid configs
def test_base_config_is_valid_and_builds():
    cfg = load_config(base_config())
    assert cfg.simulation.duration == 65
    system = rt.build(base_config())
    assert system.nx == 21
    assert np.allclose(system.x0[:6], [7, -1.2, 3.6, np.pi / 36, -np.pi / 36, np.pi / 18], rtol=1e-15)


@pytest.mark.parametrize("name", ["paper_cube.yaml", "paper_pipe.yaml"])
def test_shipped_paper_configs_are_valid(name):
    cfg = load_config(CONFIGS / name)
    assert cfg.adaptation.parameters == ["m_T", "I_T", "d_Lt", "d_Qh", "d_Qz", "d_Lr", "d_Qr",
                                         "W_minus_B", "zgW_minus_zbB"]


def test_defaults_are_filled_in():
    cfg = load_config(base_config())
    assert cfg.vehicle.parameters["m_T"] == 190.46
    assert cfg.adaptation.gain == 10.0
    assert cfg.initial_state.v == [0.0] * 6


def test_full_scaling_matrix_is_accepted():
    S = np.eye(6)
    S[0, 1], S[4, 3] = 0.3, -0.2
    load_config(base_config(reference={"eta_o": [0] * 6, "scaling": S.tolist()}))


# ----------------------------------------------------------------------------- single problems
def test_unknown_key():
    assert_problem(problems_of(edit(base_config(), ["controller", "Kvv"], [1] * 6)), "controller.Kvv", "unknown key")
    assert_problem(problems_of(edit(base_config(), ["colour"], "red")), "colour", "unknown key")
    cfg = base_config()
    cfg["regions"][0]["radios"] = 1.0
    assert_problem(problems_of(cfg), "regions[0].radios", "unknown key")


def test_wrong_type():
    assert_problem(problems_of(edit(base_config(), ["controller", "alpha"], "fast")), "controller.alpha", "number")
    assert_problem(problems_of(edit(base_config(), ["simulation", "duration"], [65])), "simulation.duration", "number")
    assert_problem(problems_of(edit(base_config(), ["regions"], {"type": "sphere"})), "regions", "list")


def test_missing_required_value():
    assert_problem(problems_of(edit(base_config(), ["controller", "Kv"], delete=True)), "controller.Kv", "missing")
    assert_problem(problems_of(edit(base_config(), ["simulation"], delete=True)), "simulation", "missing")
    cfg = base_config()
    del cfg["regions"][0]["radius"]
    assert_problem(problems_of(cfg), "regions[0].radius", "missing")


@pytest.mark.parametrize("path, value, where", [
    (["controller", "Kv"], [300, -300, 300, 50, 50, 50], "controller.Kv[1]"),
    (["controller", "alpha"], -1, "controller.alpha"),
    (["controller", "alpha"], 0, "controller.alpha"),
    (["regions", 0, "kp"], -2000, "regions[0].kp"),
    (["regions", 1, "kp"], [700, -700, 700], "regions[1].kp[1]"),
    (["adaptation"], {"gain": -10}, "adaptation.gain"),
])
def test_negative_gain(path, value, where):
    problems = problems_of(edit(base_config(), path, value))
    assert_problem(problems, where, "greater than 0")
    # and nothing about union members ('constrained-float', 'list[...]') leaks into key paths
    assert all("constrained" not in p and "list[" not in p for p, _ in problems), problems


def test_singular_scaling_within_the_run():
    cfg = base_config(reference={"eta_o": [0] * 6, "scaling": ["1 - 0.1*t", 1, 1, 1, 1, 1]})
    assert_problem(problems_of(cfg), "reference.scaling", "singular", "t = 10")
    # the same S over a shorter run is fine
    load_config(edit(copy.deepcopy(cfg), ["simulation", "duration"], 9.5))
    # also when det S(t) touches zero without changing sign, off the sampling grid
    cfg = base_config(reference={"eta_o": [0] * 6, "scaling": ["(t - 10.01)^2", 1, 1, 1, 1, 1]})
    assert_problem(problems_of(cfg), "reference.scaling", "singular")
    cfg = base_config(reference={"eta_o": [0] * 6, "scaling": [0, 1, 1, 1, 1, 1]})
    assert_problem(problems_of(cfg), "reference.scaling", "singular", "t = 0")


def test_singular_full_scaling_matrix():
    S = np.eye(6).tolist()
    S[2] = [0, 0, "1 - 0.05*t", 0, 0, 0]
    cfg = base_config(reference={"eta_o": [0] * 6, "scaling": S})
    assert_problem(problems_of(cfg), "reference.scaling", "singular", "t = 20")


@pytest.mark.parametrize("region, where, fragment", [
    ({"type": "sphere", "radius": 0, "kp": 1}, "regions[0].radius", "greater than 0"),
    ({"type": "cylinder", "axis": "z", "radius": 0.0, "kp": 1}, "regions[0].radius", "greater than 0"),
    ({"type": "box", "coordinates": ["x", "y"], "half_widths": [0.3, 0], "kp": 1}, "regions[0].half_widths[1]",
     "greater than 0"),
    ({"type": "ellipsoid", "semi_axes": [1, -1, 1], "kp": 1}, "regions[0].semi_axes[1]", "greater than 0"),
    ({"type": "depth_band", "z_min": 2, "z_max": 2, "kp": 1}, "regions[0]", "no interior"),
    ({"type": "depth_band", "z_min": 3, "z_max": 1, "kp": 1}, "regions[0]", "z_min"),
    ({"type": "half_space", "normal": {"x": 0}, "kp": 1}, "regions[0].normal", "nonzero"),
    ({"type": "torus", "kp": 1}, "regions[0]", "unknown region type"),
    ({"type": "intersection", "regions": [{"type": "sphere", "radius": -1, "kp": 1}]},
     "regions[0].regions[0].radius", "greater than 0"),
])
def test_region_with_no_interior(region, where, fragment):
    assert_problem(problems_of(base_config(regions=[region])), where, fragment)


@pytest.mark.parametrize("regions", [
    [{"type": "intersection", "regions": [
        {"type": "half_space", "normal": {"x": 1}, "offset": -1, "kp": 1},    # x <= -1
        {"type": "half_space", "normal": {"x": -1}, "offset": -1, "kp": 1}]}],  # x >= 1
    [{"type": "half_space", "normal": {"x": 1}, "offset": -1, "kp": 1},
     {"type": "half_space", "normal": {"x": -1}, "offset": -1, "kp": 1}],
    [{"type": "sphere", "radius": 1, "kp": 1, "center": [0, 0, 0]},
     {"type": "sphere", "radius": 1, "kp": 1, "center": [3, 0, 0]}],
    [{"type": "depth_band", "z_min": 0, "z_max": 1, "kp": 1},
     {"type": "box", "coordinates": ["z"], "half_widths": [0.2], "center": [2.0], "kp": 1}],
])
def test_disjoint_regions_are_rejected_at_build(regions):
    cfg = base_config(regions=regions)
    load_config(cfg)  # each region on its own is fine
    assert_problem(problems_of(cfg, build=True), "regions", "no common interior")


def test_touching_but_overlapping_regions_build():
    cfg = base_config(regions=[{"type": "sphere", "radius": 1, "kp": 1, "center": [0, 0, 0]},
                               {"type": "sphere", "radius": 1, "kp": 1, "center": [1.9, 0, 0]}])
    rt.build(cfg)


@pytest.mark.parametrize("pitch", ["pi/2", "-pi/2", 1.5707963, "pi/2 - 1e-4"])
def test_initial_pitch_at_the_singularity(pitch):
    cfg = edit(base_config(), ["initial_state", "eta", 4], pitch)
    assert_problem(problems_of(cfg), "initial_state.eta[4]", "singular")


def test_initial_pitch_near_but_off_the_singularity_is_fine():
    load_config(edit(base_config(), ["initial_state", "eta", 4], "pi/2 - 0.01"))


@pytest.mark.parametrize("path, text, where", [
    (["reference", "eta_o", 0], "sin t", "reference.eta_o[0]"),
    (["reference", "eta_o", 2], "__import__('os')", "reference.eta_o[2]"),
    (["reference", "eta_o", 1], "t.__class__", "reference.eta_o[1]"),
    (["reference", "eta_o", 1], "x + 1", "reference.eta_o[1]"),
    (["reference", "scaling", 3], "1 + (t", "reference.scaling[3]"),
    (["initial_state", "eta", 0], "7 + t", "initial_state.eta[0]"),
    (["initial_state", "eta", 5], "", "initial_state.eta[5]"),
])
def test_bad_expression(path, text, where):
    problems = problems_of(edit(base_config(), path, text))
    assert_problem(problems, where, "cannot parse", text)


def test_bad_expression_in_a_full_scaling_matrix():
    S = np.eye(6).tolist()
    S[1][4] = "lambda: 1"
    problems = problems_of(base_config(reference={"eta_o": [0] * 6, "scaling": S}))
    assert_problem(problems, "reference.scaling[1][4]", "cannot parse", "lambda")


def test_bad_expression_in_the_vehicle_structure():
    cfg = base_config(vehicle={"structure": {"mass": ["m_T", "m_T", "m_T*zz", "I_T", "I_T", "I_T"]}})
    assert_problem(problems_of(cfg), "vehicle.structure.mass[2]", "unknown name", "zz")


def test_adapting_an_unknown_parameter():
    cfg = base_config(adaptation={"parameters": ["m_T", "m_X"]})
    assert_problem(problems_of(cfg), "adaptation.parameters", "m_X")


def test_nonlinear_adapted_set_is_a_config_error():
    cfg = base_config(vehicle={"parameters": {"m": 125, "k": 1.5},
                               "structure": {"mass": ["m*k", "m*k", "m*k", "I_T", "I_T", "I_T"]}},
                      adaptation={"parameters": ["m", "k"]})
    assert_problem(problems_of(cfg, build=True), "adaptation.parameters", "not linear")
    cfg["adaptation"]["parameters"] = ["m"]
    assert rt.build(cfg).parameter_names == ["m"]


# ----------------------------------------------------------------------------- many problems at once
def test_several_problems_are_reported_at_once():
    cfg = base_config()
    cfg["controller"]["Kv"][0] = -5                    # negative gain
    cfg["regions"][0]["radius"] = 0                    # no interior
    cfg["bogus"] = 1                                   # unknown key
    cfg["initial_state"]["eta"][4] = "pi/2"            # singular pitch
    cfg["reference"]["eta_o"][1] = "t; 1"              # bad expression
    del cfg["simulation"]["duration"]                  # missing value
    cfg["regions"][1]["half_widths"] = "wide"          # wrong type
    problems = problems_of(cfg)
    assert_problem(problems, "controller.Kv[0]", "greater than 0")
    assert_problem(problems, "regions[0].radius", "greater than 0")
    assert_problem(problems, "bogus", "unknown key")
    assert_problem(problems, "initial_state.eta[4]", "singular")
    assert_problem(problems, "reference.eta_o[1]", "cannot parse", "t; 1")
    assert_problem(problems, "simulation.duration", "missing")
    assert_problem(problems, "regions[1].half_widths", "list")
    assert len(problems) == 7, problems


def test_cross_checks_report_several_problems():
    cfg = base_config(adaptation={"parameters": ["m_T", "m_T", "nope"], "gain": [1, 2],
                                  "initial_estimate": {"d_Lt": 3.0}},
                      reference={"eta_o": [0] * 6, "scaling": ["1 - 0.1*t", 1, 1, 1, 1, 1]})
    problems = problems_of(cfg)
    assert_problem(problems, "adaptation.parameters", "nope")
    assert_problem(problems, "adaptation.parameters", "twice")
    assert_problem(problems, "adaptation.gain", "entries")
    assert_problem(problems, "adaptation.initial_estimate", "d_Lt")
    assert_problem(problems, "reference.scaling", "singular")


def test_not_a_mapping():
    assert_problem(problems_of([1, 2, 3]), "", "mapping")


@pytest.mark.parametrize("key, index, text", [
    ("eta_o", 0, "5 + 1/0"), ("eta_o", 1, "5 + log(t)"), ("eta_o", 2, "sqrt(t)"), ("scaling", 0, "1 + sqrt(t)")])
def test_reference_and_scaling_must_be_smooth_over_the_run(key, index, text):
    from conftest import minimal_config

    cfg = minimal_config()
    cfg["reference"].setdefault("scaling", [1, 1, 1, 1, 1, 1])
    cfg["reference"][key][index] = text
    with pytest.raises(ConfigError) as info:
        rt.load_config(cfg)
    assert any(path == f"reference.{key}[{index}]" for path, _ in info.value.problems), info.value.problems


def test_initial_pose_must_be_finite():
    from conftest import minimal_config

    cfg = minimal_config()
    cfg["initial_state"]["eta"][0] = "pi/0"
    with pytest.raises(ConfigError) as info:
        rt.load_config(cfg)
    assert info.value.problems[0][0] == "initial_state.eta[0]"
