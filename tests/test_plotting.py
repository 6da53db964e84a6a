"""Figures for every region type: each renders, is not blank, and has the artists it should
(region shapes, bounds, distance lines, vehicle, pipe); the drawn region boundaries lie on
the region (f_i = 0 there, evaluated with the system's own region functions)."""

from __future__ import annotations

import casadi as ca
import matplotlib.pyplot as plt
import numpy as np
import pytest

import regiontrack as rt
from regiontrack.plotting import figure_names, plot_run
from regiontrack.plotting.regions import region_shapes, scaling_matrices
from regiontrack.plotting.scene import plot_snapshot, scene_view
from regiontrack.plotting.timeseries import plot_distance, plot_errors, plot_forces
from regiontrack.results import Results
from regiontrack.simulation import output_function

from conftest import minimal_config

BOX = {"type": "box", "half_widths": [0.3, 0.3, 0.3], "coordinates": ["x", "y", "z"], "kp": 20,
       "potential_limit": 0.0125}
ATTITUDE = {"type": "box", "coordinates": ["phi", "theta", "psi"], "half_widths": [0.05] * 3, "kp": 200}
REGIONS = {
    "box": [BOX, ATTITUDE],
    "sphere": [{"type": "sphere", "radius": 0.8, "kp": 20}],
    "ellipsoid": [{"type": "ellipsoid", "semi_axes": [1.0, 0.5, 0.3], "kp": 20}],
    "cylinder": [{"type": "cylinder", "axis": "x", "radius": 0.6, "kp": 20}],
    "depth_band": [{"type": "depth_band", "z_min": -0.4, "z_max": 0.2, "kp": 20}],
    "half_space": [{"type": "half_space", "normal": {"x": 1.0, "z": 0.5}, "offset": 0.2, "kp": 20}],
    "intersection": [{"type": "intersection", "regions": [
        {"type": "sphere", "radius": 1.0, "kp": 20},
        {"type": "depth_band", "z_min": -0.3, "z_max": 0.3, "kp": 20},
        {"type": "half_space", "normal": {"y": 1.0}, "offset": 0.4, "kp": 20}]}],
}
#: coordinates along which the error figure must shade bounds
BOUNDED = {"box": "x y z phi theta psi", "sphere": "x y z", "ellipsoid": "x y z", "cylinder": "y z",
           "depth_band": "z", "half_space": "", "intersection": "x y z"}


def _config(regions, **sections):
    return rt.load_config(minimal_config(
        regions=regions, controller={"Kv": [500, 500, 500, 20, 20, 20]},
        reference={"eta_o": ["5 + sin(0.1*t)", "-2 + cos(0.1*t)", "3 + 0.05*t", 0, 0, 0],
                   "scaling": ["1 + 0.05*t", "1 + 0.05*t", "1 + 0.05*t", 1, 1, 1]},
        simulation={"duration": 10, "output_step": 0.5}, plots={"instants": [0, 5, 10]}, **sections))


def fabricated_results(config, system=None) -> Results:
    """Outputs evaluated (CasADi VM, no compile) along a made-up path that decays onto eta_o."""
    system = rt.build(config) if system is None else system
    t = np.arange(0.0, config.simulation.duration + 1e-9, config.simulation.output_step)
    eta_o = np.array(ca.Function("eta_o", [system.law.t], [system.law.eta_o]).map(len(t))(t)).T
    eta = eta_o + (system.x0[:6] - eta_o[0]) * np.exp(-t / 2)[:, None]
    x = np.tile(system.x0, (len(t), 1))
    x[:, :6] = eta
    fn = output_function(system)
    values = fn.map(len(t))(t, x.T)
    outputs = {name: np.array(v).T for name, v in zip(fn.name_out(), values)}
    inside = outputs["task_f"] <= 1e-3 * outputs["task_grad_norm"]
    return Results(t=t, x=x, outputs=outputs, parameter_names=system.parameter_names, inside=inside,
                   entry_tolerance=1e-3, config=config, theta_true=system.theta_true)


@pytest.fixture(scope="module", params=list(REGIONS))
def case(request):
    config = _config(REGIONS[request.param])
    system = rt.build(config)
    return request.param, config, fabricated_results(config, system), system


def _gids(fig) -> set[str]:
    found = set()
    for ax in fig.axes:
        for artist in ax.get_children():
            if artist.get_gid():
                found.add(artist.get_gid())
    return found


def _not_blank(fig):
    fig.set_dpi(40)
    fig.canvas.draw()
    pixels = np.asarray(fig.canvas.buffer_rgba())[..., :3]
    assert pixels.std() > 5, "the figure is blank"


def test_snapshot_draws_the_region_and_the_vehicle(case):
    kind, config, results, system = case
    fig = plot_snapshot(results, 5)
    gids = _gids(fig)
    expected = {r["type"] for r in REGIONS[kind][0].get("regions", REGIONS[kind])}
    assert {f"region:{k}" for k in expected} <= gids, gids
    assert {"vehicle", "vehicle:axis", "path", "reference"} <= gids
    _not_blank(fig)
    plt.close(fig)


def test_error_figure_shades_the_bounds_each_region_implies(case):
    kind, config, results, system = case
    fig = plot_errors(results)
    bounds = {g.split(":")[1] for g in _gids(fig) if g.startswith("bounds:")}
    assert bounds == set(BOUNDED[kind].split()), bounds
    _not_blank(fig)
    plt.close(fig)


def test_distance_figure_has_one_line_per_region_function(case):
    kind, config, results, system = case
    fig = plot_distance(results)
    lines = {g for g in _gids(fig) if g.startswith("distance:")}
    assert lines == {f"distance:{label}" for label in rt.metrics.region_labels(config)}
    _not_blank(fig)
    plt.close(fig)


def test_drawn_boundaries_lie_on_the_region(case):
    """Every drawn boundary point p has max_i f_i(p) = 0 for its region (the system's own f)."""
    kind, config, results, system = case
    if kind == "intersection":
        pytest.skip("members are drawn separately; their surfaces are not the intersection's boundary")
    view = scene_view(results)
    for k in (0, len(results.t) - 1):
        t = results.t[k]
        eta_o = results.outputs["eta_o"][k]
        S = scaling_matrices(config, [t])[0]
        for region_index, region in enumerate(config.regions):
            shapes = region_shapes(region, eta_o, S, view)
            if region.type == "box" and region.coordinates == ["phi", "theta", "psi"]:
                assert shapes == []          # nothing to draw in position space
                continue
            assert shapes, region.type
            labels = rt.metrics.region_labels(config)
            own = [i for i, lab in enumerate(labels) if lab.startswith(f"regions[{region_index}]")]
            for shape in shapes:
                if shape.kind == "arrow":
                    continue
                pts = np.vstack([np.reshape(p, (-1, 3)) for p in (
                    shape.points if isinstance(shape.points, list) else [shape.points])])
                for p in pts[:: max(1, len(pts) // 40)]:
                    eta = np.r_[p, eta_o[3:]]
                    f = np.array(system.task_region(t, eta)[0]).ravel()[own]
                    scale = np.array(system.task_region(t, eta)[1]).ravel()[own]
                    assert np.max(f / scale) == pytest.approx(0.0, abs=1e-9), (region.type, shape.kind, p)


@pytest.mark.parametrize("kind", ["box", "intersection"])   # the other types: per-figure tests above
def test_every_figure_renders_at_low_dpi(kind, tmp_path):
    results = fabricated_results(_config(REGIONS[kind]))
    written = plot_run(results, tmp_path, dpi=30)
    names = {p.stem for p in written}
    assert names == set(figure_names(results))
    assert {"errors", "distance", "forces", "velocities", "lyapunov", "parameters", "snapshots",
            "snapshot_t0", "snapshot_t5", "snapshot_t10", "path3d"} <= names
    assert all(p.stat().st_size > 2000 for p in written)


def test_pipe_is_drawn_with_its_diameters_and_z_up_flips_the_axis():
    config = _config(REGIONS["sphere"], pipe={"large_diameter": 3.8, "small_diameter": 2.0, "joint_x": 5.0,
                                              "center": [-2, 3], "x_start": 8, "x_end": 2})
    results = fabricated_results(config)
    fig = plot_snapshot(results, 3)
    ax = fig.axes[0]
    labels = sorted(a.get_text() for a in ax.texts if a.get_gid() == "pipe:label")
    assert labels == ["Ø 2 m", "Ø 3.8 m"]
    assert "pipe" in _gids(fig)
    lo, hi = ax.get_zlim()
    assert lo > hi and "increasing downward" in ax.get_zlabel()     # NED: depth grows downward
    plt.close(fig)
    fig = plot_snapshot(results, 3, z_up=True)
    lo, hi = fig.axes[0].get_zlim()
    assert lo < hi and "upward" in fig.axes[0].get_zlabel()
    plt.close(fig)


def test_forces_show_thruster_limits_when_thrusters_are_on():
    config = _config(REGIONS["sphere"], plant={"thrusters": {"limit": 60.0}})
    results = fabricated_results(config)
    fig = plot_forces(results)
    gids = _gids(fig)
    assert {"tau", "tau_applied", "thrust", "thrust_limit"} <= gids
    limit_lines = [a for a in fig.axes[2].get_lines() if a.get_gid() == "thrust_limit"]
    assert sorted(line.get_ydata()[0] for line in limit_lines) == [-60.0, 60.0]
    plt.close(fig)


def test_animation_writes_a_gif_with_one_frame_per_sample_drawn(tmp_path):
    from PIL import Image

    from regiontrack.plotting.animation import animate

    config = _config(REGIONS["box"])
    results = fabricated_results(config).between(0, 2)
    (gif,) = animate(results, tmp_path, fps=2, dpi=30, progress=False, mp4=False)
    with Image.open(gif) as im:
        assert im.n_frames == 5       # t = 0, 0.5, ..., 2.0 s at 2 fps
        assert im.info["duration"] == 500
