"""The group law (regiontrack.fleet, docs/fleet.md): identity, pair term, packing limit, runner.

- the group Lyapunov identity (G8): dV/dt along the group closed loop by AD equals
  -sum s'(Kv + D)s - alpha sum |dXi + (gamma/alpha) dRho|^2 - (gamma/alpha) sum rho' S^-1 S' dEta
  at random group states with active pair terms, for a shrinking diagonal S, a time-varying
  non-symmetric S, gamma != alpha and vehicles with different parameters; and by central
  differences of V along x_dot;
- rho_i = dW/d eta_i (AD) against the hand formula -2k sum_j max(0, r^2 - d_ij^2)(p_i - p_j),
  and sum_i rho_i = 0 (equal and opposite pair forces, which is what cancels eta_o' in V');
- the packing limit: three vehicles r apart cannot fit a sphere of radius 0.2 r; the run settles
  with dXi_i != 0 while V' -> 0 (dXi_i + (gamma/alpha) dRho_i -> 0), and validate warns;
- a group config through the CLI (compiled RK4), result layout and metrics.
"""

from __future__ import annotations

import json
import subprocess
import sys
from functools import lru_cache

import casadi as ca
import numpy as np
import pytest
import yaml

import regiontrack as rt
from regiontrack.fleet import build_fleet, packing_warnings

from conftest import lyapunov_derivative, minimal_config
from test_controller import ORIENTATION_BOX, S_FULL_T   # S_FULL_T: time-varying, non-diagonal, non-symmetric

IDENTITY_RTOL = 1e-9
CASES = {
    "shrinking_sphere": minimal_config(
        reference={"eta_o": ["5 - 0.1*t", -2, "3 + 0.1*sin(0.2*t)", 0, 0, 0],
                   "scaling": ["1 + 0.1*t"] * 3 + [1, 1, 1]},
        regions=[{"type": "sphere", "radius": 1.2, "kp": 20}, {**ORIENTATION_BOX, "kp": 20}],
        fleet={"count": 3, "min_distance": 1.0, "neighbour_radius": 1.3, "pair_gain": 2, "gamma": 0.7}),
    "full_S_mixed_vehicles": minimal_config(
        reference={"eta_o": ["5 - 0.1*t", "-2", "3 + 0.2*sin(0.3*t)", 0, 0, 0], "scaling": S_FULL_T},
        regions=[{"type": "box", "coordinates": ["x", "y", "z"], "half_widths": [0.8, 0.6, 0.5], "kp": 30,
                  "potential_limit": 0.05}, ORIENTATION_BOX],
        controller={"Kv": [300, 200, 100, 20, 10, 5], "alpha": 2.5},
        fleet={"min_distance": 0.9, "pair_gain": 3, "gamma": 4.0,
               "vehicles": [{}, {"parameters": {"m_T": 180.0, "d_Lt": 50.0}, "hull_radius": 0.3},
                            {"parameters": {"xgW_minus_xbB": 0.4}}]}),
    "bluerov2_presets": minimal_config(   # per-vehicle presets (the same adapted names in both)
        vehicle={"preset": "bluerov2_heavy"},
        reference={"eta_o": ["1 + 0.1*t", 0, "2 + 0.1*sin(0.2*t)", 0, 0, "0.05*t"],
                   "scaling": ["1 + 0.05*t"] * 3 + [1, 1, 1]},
        regions=[{"type": "ellipsoid", "semi_axes": [1.5, 1.0, 0.8], "kp": 30}, {**ORIENTATION_BOX, "kp": 20}],
        fleet={"min_distance": 0.9, "pair_gain": 2,
               "vehicles": [{}, {"preset": "bluerov2_heavy_wu2018", "parameters": {"m": 13.0}}, {"name": "third"}]}),
}


@lru_cache(maxsize=None)
def fleet(name):
    return build_fleet(CASES[name])


def group_states(system, n, seed, spread=0.55, slip=None):
    """n random (t, x): vehicles scattered around eta_o(t), so that many pairs are closer than r;
    with ``slip`` the velocities are v_r plus noise of that size (small s: the region and pair
    terms of (G8), the shrink work among them, are then not swamped by s'(Kv + D)s)."""
    rng = np.random.default_rng(seed)
    eta_o_fn = ca.Function("eta_o", [system.law.t], [system.law.eta_o])
    states = []
    for _ in range(n):
        t = rng.uniform(0, system.config.simulation.duration / 2)
        eta_o = np.array(eta_o_fn(t)).ravel()
        x = system.vehicle_states(system.x0.copy())
        for i in range(system.count):
            x[i, :6] = eta_o + rng.normal(0, 1, 6) * np.r_[spread, spread, spread, 0.05, 0.05, 0.05]
            x[i, 6:12] = rng.normal(0, 1, 6) * np.r_[0.5, 0.5, 0.5, 0.2, 0.2, 0.2]
            x[i, 12:] = system.vehicles[i].split.true_values * rng.uniform(0.2, 1.8, system.n_theta)
        if slip is not None:
            vr = np.array(system.controller(t, x.ravel())[3]).reshape(system.count, 6)
            x[:, 6:12] = vr + slip * rng.normal(0, 1, (system.count, 6))
        states.append((t, x.ravel()))
    return states


def outputs_at(system, t, x):
    fn = system.output_function()
    return {k: np.array(v).ravel() for k, v in fn.call({"t": t, "x": x}).items()}


@pytest.mark.parametrize("name", list(CASES))
def test_group_lyapunov_identity_holds_by_ad(name):
    """dV/dt (AD, along closed_loop) = right side of (G8), at states with and without active pairs."""
    system = fleet(name)
    F = lyapunov_derivative(system)
    residuals, active, shrinking = [], 0, 0
    for t, x in group_states(system, 75, seed=1) + group_states(system, 75, seed=11, spread=0.3, slip=1e-3):
        V_dot, bound, V = (float(z) for z in F(t, x))
        out = outputs_at(system, t, x)
        active += bool(np.any(out["pair_distance"] < system.pairs.min_distance))
        shrinking += abs(float(out["shrink_work"][0])) > 1e-3 * abs(bound)
        residuals.append(abs(V_dot - bound) / abs(bound))
        assert V >= 0
    # states where the shrink work of (G8) is >= 1e-3 of V': the identity checks it to 1e-6
    assert active >= 60 and shrinking >= {"shrinking_sphere": 20, "full_S_mixed_vehicles": 5, "bluerov2_presets": 5}[name], (active, shrinking)
    assert max(residuals) < IDENTITY_RTOL, max(residuals)


def test_group_lyapunov_identity_by_finite_differences():
    """The same identity without AD: central differences of V along the straight line x + h x_dot."""
    system = fleet("shrinking_sphere")
    checked = 0
    for t, x in group_states(system, 60, seed=2):
        out = outputs_at(system, t, x)
        gaps = system.pairs.min_distance - out["pair_distance"]
        to_boundary = np.abs(out["task_f"]) / out["task_grad_norm"]
        if np.min(np.abs(gaps)) < 1e-2 or np.min(to_boundary) < 1e-3:   # away from the C^1 kinks
            continue
        V, bound = (float(z) for z in system.lyapunov(t, x))
        x_dot = np.array(system.closed_loop(t, x)).ravel()
        h = 1e-5 * abs(V / bound)
        Vp = float(system.lyapunov(t + h, x + h * x_dot)[0])
        Vm = float(system.lyapunov(t - h, x - h * x_dot)[0])
        assert abs((Vp - Vm) / (2 * h) - bound) <= 1e-6 * abs(bound), (t, bound)
        checked += 1
    assert checked >= 8


def test_pair_gradient_matches_the_hand_formula_and_sums_to_zero():
    system = fleet("shrinking_sphere")
    law = system.law
    x_sym = ca.vertcat(*[ca.vertcat(e, v, th) for e, v, th in zip(law.eta, law.v, law.theta_hat)])
    rho_fn = ca.Function("rho", [law.t, x_sym], [ca.horzcat(*law.pair_gradient)])
    k, r = system.pairs.gain, system.pairs.min_distance
    for t, x in group_states(system, 30, seed=3):
        rho = np.array(rho_fn(t, x))                      # 6 x N
        p = system.vehicle_states(x)[:, :3]
        expected = np.zeros((6, system.count))
        for i, j in system.pairs.pairs:
            force = -2 * k * max(0.0, r**2 - np.sum((p[i] - p[j]) ** 2)) * (p[i] - p[j])
            expected[:3, i] += force
            expected[:3, j] -= force
        assert np.allclose(rho, expected, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(expected).max()))
        assert np.allclose(rho.sum(axis=1), 0, atol=1e-12 * max(1.0, np.abs(rho).max()))


def test_k_nearest_graph_keeps_only_those_pairs():
    cfg = dict(CASES["shrinking_sphere"])
    cfg["fleet"] = {"count": 5, "min_distance": 1.0, "pair_gain": 10, "neighbours": 1,
                    "initial": {"layout": "list", "positions": [[0, 0, 0], [1.1, 0, 0], [5, 0, 0], [6, 0, 0],
                                                                [12, 0, 0]]}}
    system = build_fleet(cfg)
    assert system.pairs.pairs == [(0, 1), (2, 3), (3, 4)]


# ----------------------------------------------------------------------------- packing limit
PACKING = minimal_config(
    reference={"eta_o": [5, -2, 3, 0, 0, 0]},
    controller={"Kv": [300, 300, 300, 20, 20, 20], "alpha": 1},
    regions=[{"type": "sphere", "radius": 0.2, "kp": 20}, {**ORIENTATION_BOX, "kp": 200}],
    initial_state={"eta": [5, -2, 3, 0, 0, 0]},
    simulation={"duration": 60},
    fleet={"count": 3, "min_distance": 1.0, "pair_gain": 20, "initial": {"layout": "grid", "spacing": 1.5}},
)


def test_packing_limit_some_region_error_stays_while_V_dot_vanishes():
    """Three vehicles 1 m apart in a 0.2 m sphere: the group settles with every vehicle outside
    (|dXi_i| stays > 0), balanced by the pair term (dXi_i + dRho_i -> 0, V' -> 0)."""
    system = build_fleet(PACKING)
    t, x = ca.SX.sym("t"), ca.SX.sym("x", system.nx)
    integrator = ca.integrator("packing", "cvodes", {"t": t, "x": x, "ode": system.closed_loop(t, x)},
                               0.0, [1.0, 60.0], {"abstol": 1e-10, "reltol": 1e-10})
    X = np.array(integrator(x0=system.x0)["xf"])
    early, late = outputs_at(system, 1.0, X[:, 0]), outputs_at(system, 60.0, X[:, 1])
    dxi = late["dxi"].reshape(3, 6)
    combined = dxi + system.law.weight * late["drho"].reshape(3, 6)
    assert np.linalg.norm(dxi[:, :3], axis=1).min() > 1.0           # every vehicle held outside (|dXi| ~ 5.8)
    assert np.abs(combined).max() < 1e-3 * np.abs(dxi).max()         # the pair term balances it
    assert abs(late["V_dot_bound"][0]) < 1e-4 * abs(early["V_dot_bound"][0])   # V' -> 0 (1e-5 at 60 s)
    assert late["pair_distance"].min() < 1.0 and late["V_pair"][0] > 0
    assert packing_warnings(rt.load_config(PACKING))


def test_packing_bound_warns_only_when_too_small():
    """fleet_sphere ends with R = 3.6 / (3 - 2 exp(-6)) m; balls of r/2 fill at most pi/sqrt(18) of
    the sphere grown by r/2, so N <= 0.7405 ((R + r/2) / (r/2))^3 = 29.2 at r = 1 m."""
    from conftest import CONFIGS

    base = yaml.safe_load((CONFIGS / "fleet_sphere.yaml").read_text())
    R = 3.6 / (3 - 2 * np.exp(-6.0))
    limit = np.pi / np.sqrt(18) * ((R + 0.5) / 0.5) ** 3
    assert int(limit) == 29
    for count, warned in ((8, False), (int(limit), False), (int(limit) + 1, True)):
        base["fleet"]["count"] = count
        warnings = packing_warnings(rt.load_config(base))
        assert bool(warnings) == warned, (count, warnings)
    assert "sphere 0" in warnings[0] and f"fleet.count = {int(limit) + 1}" in warnings[0]
    assert packing_warnings(rt.load_config(CONFIGS / "fleet_pipe.yaml")) == []


# ----------------------------------------------------------------------------- config
@pytest.mark.parametrize("fleet_block, message", [
    ({"min_distance": 1.0, "pair_gain": 1}, "give count or a list of vehicles"),
    ({"count": 2, "vehicles": [{}], "min_distance": 1.0, "pair_gain": 1}, "count = 2 but 1 vehicles"),
    ({"count": 2, "min_distance": 1.0, "neighbour_radius": 0.5, "pair_gain": 1}, "must be >= min_distance"),
    ({"count": 2, "min_distance": 1.0, "pair_gain": 1, "initial": {"layout": "list"}}, "needs initial.positions"),
    ({"count": 2, "min_distance": -1.0, "pair_gain": 1}, "fleet.min_distance"),
])
def test_bad_fleet_blocks_are_named(fleet_block, message):
    with pytest.raises(rt.ConfigError, match=message):
        rt.load_config(minimal_config(fleet=fleet_block))


def test_unknown_vehicle_parameter_is_named():
    cfg = minimal_config(fleet={"min_distance": 1, "pair_gain": 1, "vehicles": [{}, {"parameters": {"mass": 3}}]})
    with pytest.raises(rt.ConfigError, match=r"fleet.vehicles\[1\].parameters"):
        build_fleet(cfg)
    cfg["fleet"]["vehicles"][1] = {"preset": "bluerov2_heavy"}   # ODIN's adapted names are not BlueROV2's
    with pytest.raises(rt.ConfigError, match=r"fleet.vehicles\[1\]"):
        build_fleet(cfg)
    cfg["fleet"]["vehicles"][1] = {"preset": "no_such_vehicle"}
    with pytest.raises(rt.ConfigError, match=r"fleet.vehicles\[1\]"):
        build_fleet(cfg)


def test_the_models_are_each_vehicles_own():
    """Per-vehicle presets and parameters reach the plants: M_i differs, theta_hat_i(0) scales with it."""
    system = fleet("bluerov2_presets")
    masses = [float(v.model.parameters["m"]) for v in system.vehicles]
    assert masses[1] == 13.0 and masses[0] == masses[2] != 13.0
    assert [v.name for v in system.vehicles] == ["vehicle 0", "vehicle 1", "third"]
    est = system.vehicle_states(system.x0)[:, 12:]
    names = system.parameter_names
    assert est[1, names.index("m")] == pytest.approx(0.5 * 13.0)


# ----------------------------------------------------------------------------- the runner
def test_fleet_config_runs_through_the_cli(tmp_path, cache_dir, monkeypatch):
    cfg = minimal_config(
        name="fleet_cli", reference={"eta_o": ["5 - 0.1*t", -2, 3, 0, 0, 0], "scaling": ["1 + 0.2*t"] * 3 + [1, 1, 1]},
        controller={"Kv": [300, 300, 300, 20, 20, 20], "alpha": 1},
        adaptation={"parameters": ["m_T", "d_Lt"]},   # a small regressor: fast to compile
        regions=[{"type": "sphere", "radius": 2.0, "kp": 1, "potential_limit": 0.25}],
        initial_state={"eta": [5, -2, 3, 0, 0, 0]},
        simulation={"duration": 4, "step": 0.002, "output_step": 0.02},
        fleet={"count": 2, "min_distance": 1.0, "pair_gain": 60,
               "initial": {"layout": "list", "positions": [[5.6, -2, 3], [4.4, -2, 3]]}})
    path = tmp_path / "fleet.yaml"
    path.write_text(yaml.safe_dump(cfg))
    run = subprocess.run([sys.executable, "-m", "regiontrack", "run", str(path), "--out", str(tmp_path / "out")],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert "min pair distance" in run.stdout
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    data = np.load(tmp_path / "out" / "results.npz")
    assert data["eta"].shape == (201, 2, 6) and data["pair_distance"].shape == (201, 1)
    # the two vehicles start 1.2 m apart and the region (radius 2/(1 + 0.2 t)) squeezes them to r
    d = np.linalg.norm(data["eta"][:, 0, :3] - data["eta"][:, 1, :3], axis=1)
    assert np.allclose(d, data["pair_distance"][:, 0], rtol=1e-12)
    group = metrics["fleet"]
    assert group["pair_distance"]["min_m"] == pytest.approx(d.min())
    assert 0.9 < d.min() < 1.0 and group["hull_collisions"]["collision_free"]
    assert group["lyapunov"]["non_increasing"]
    assert set(metrics["vehicles"]) == {"vehicle 0", "vehicle 1"}
    for name in ("fleet_paths", "fleet_pairs", "fleet_region", "fleet_lyapunov"):
        assert (tmp_path / "out" / f"{name}.png").stat().st_size > 0
    # a second run into the same folder that fails before it has results loses nothing of the first
    before = {name: (tmp_path / "out" / name).read_bytes() for name in ("results.npz", "metrics.json", "fleet_paths.png")}
    from regiontrack.fleet import experiment as fleet_experiment

    def fail(self):
        raise RuntimeError("simulated failure before results")

    monkeypatch.setattr(fleet_experiment.FleetSimulator, "run", fail)
    with pytest.raises(RuntimeError, match="simulated failure"):
        fleet_experiment.run_fleet_experiment(path, tmp_path / "out", plots=False, cache_dir=cache_dir, progress=False)
    assert {name: (tmp_path / "out" / name).read_bytes() for name in before} == before
    assert not [p for p in (tmp_path / "out").iterdir() if p.name.startswith(".regiontrack-run-")]


def test_divergence_names_the_vehicle():
    """The group's sanity checks look at every vehicle and say which one failed (no compile needed)."""
    from regiontrack.fleet.simulation import FleetSimulator

    system = fleet("shrinking_sphere")
    sim = FleetSimulator(system, progress=False)
    clean = np.r_[system.x0, 0.0]
    assert sim.first_divergent(np.vstack([clean, clean])) == (None, "")
    for column, value, words in ((2 * system.vehicle_nx + 7, np.nan, "vehicle 2: a state became non-finite"),
                                 (system.vehicle_nx + 8, 1e9, "vehicle 1: a velocity exceeds"),
                                 (system.vehicle_nx + 4, np.pi / 2, "vehicle 1: its pitch"),
                                 (0, 1e6, "vehicle 0: it is")):
        bad = clean.copy()
        bad[column] = value
        row, reason = sim.first_divergent(np.vstack([clean, bad]))
        assert row == 1 and reason.startswith(words), reason


@pytest.mark.parametrize("count", [1, 2, 5, 8, 27])
def test_layouts_keep_their_spacing(count):
    from regiontrack.fleet.layout import initial_positions

    base = minimal_config(fleet={"count": count, "min_distance": 1.0, "pair_gain": 1,
                                 "initial": {"layout": "grid", "spacing": 1.3, "center": [1, 2, 3]}})
    grid = initial_positions(rt.load_config(base))
    assert grid.shape == (count, 3) and np.allclose(grid.mean(axis=0), [1, 2, 3])
    if count > 1:
        d = np.linalg.norm(grid[:, None] - grid[None], axis=2)[np.triu_indices(count, 1)]
        assert d.min() == pytest.approx(1.3)
    base["fleet"]["initial"] = {"layout": "random", "seed": 4}
    first, again = (initial_positions(rt.load_config(base)) for _ in range(2))
    assert np.array_equal(first, again)
    if count > 1:
        assert np.linalg.norm(first[:, None] - first[None], axis=2)[np.triu_indices(count, 1)].min() >= 1.0
    if count > 8:
        base["fleet"]["initial"] = {"layout": "random", "extent": 0.5}
        with pytest.raises(rt.ConfigError, match="fleet.initial.extent"):
            initial_positions(rt.load_config(base))
