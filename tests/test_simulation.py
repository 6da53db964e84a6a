"""The compiled closed loop against independent integrations of the same equations."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import regiontrack as rt
from regiontrack.compiled import compile_functions
from regiontrack.metrics import compute_metrics
from regiontrack.simulation import Simulator, output_function, rk4_step

from conftest import config_dict


@pytest.fixture(scope="module")
def cube(cache_dir):
    system = rt.build(config_dict("cube"))
    simulator = Simulator(system, cache_dir=cache_dir, progress=False)
    simulator.compile()
    # the run compiles only what it calls in C; the building blocks are compiled here to check them too
    blocks = compile_functions([system.controller, system.dynamics, system.closed_loop, system.lyapunov,
                                rk4_step(system.closed_loop, system.nx)], "rt_cube_blocks", cache_dir=cache_dir)
    simulator.compiled = {**simulator.library.functions, **blocks.functions}
    return system, simulator


def _random_states(system, n, rng):
    x = np.tile(system.x0, (n, 1))
    x[:, :6] += rng.normal(scale=[1, 1, 1, 0.2, 0.2, 0.3], size=(n, 6))
    x[:, 6:12] += rng.normal(scale=0.5, size=(n, 6))
    x[:, 12:] *= rng.uniform(0.2, 2.0, size=(n, system.n_theta))
    return x


def test_compiled_functions_match_the_casadi_virtual_machine(cube):
    system, simulator = cube
    lib = simulator.compiled
    rng = np.random.default_rng(1)
    step_vm = rk4_step(system.closed_loop, system.nx)
    outputs_vm = output_function(system)
    states = _random_states(system, 40, rng)
    times = rng.uniform(0, 65, size=40)
    for t, x in zip(times, states):
        xt = np.r_[x, t]
        a = np.array(lib["rk4_step"](xt, 1e-3)).ravel()
        b = np.array(step_vm(xt, 1e-3)).ravel()
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * np.abs(b).max())
    k = simulator.samples_per_chunk
    ts, xs = rng.uniform(0, 65, size=k), _random_states(system, k, rng)
    compiled = lib["outputs_chunk"](t=ts, x=xs.T)
    for i in range(0, k, 17):
        vm = outputs_vm(t=ts[i], x=xs[i])
        for name in ("tau", "dxi", "f", "V", "V_dot_bound", "vr"):
            c = np.array(compiled[name])[:, i]
            v = np.array(vm[name]).ravel()
            np.testing.assert_allclose(c, v, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(v).max()))


def test_rollout_in_c_matches_python_rk4_over_the_same_functions(cube):
    """One call into C (all steps of a chunk) against a Python RK4 loop over closed_loop."""
    system, simulator = cube
    h, steps = system.config.simulation.step, simulator.steps_per_sample
    chunk = np.array(simulator.library["rollout_chunk"](np.r_[system.x0, 0.0], h)[0]).T
    f = system.closed_loop
    x, t = system.x0.copy(), 0.0
    for sample in range(30):
        for _ in range(steps):
            k1 = np.array(f(t, x)).ravel()
            k2 = np.array(f(t + h / 2, x + h / 2 * k1)).ravel()
            k3 = np.array(f(t + h / 2, x + h / 2 * k2)).ravel()
            k4 = np.array(f(t + h, x + h * k3)).ravel()
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            t += h
        np.testing.assert_allclose(chunk[sample, :-1], x, rtol=1e-10, atol=1e-10)
        assert chunk[sample, -1] == pytest.approx(t, abs=1e-12)


@pytest.fixture(scope="module")
def dop853_reference(cube):
    """scipy's DOP853 (rtol = atol = 1e-10) on closed_loop from x0 to t = 5 s."""
    system, _ = cube
    f = system.closed_loop
    reference = solve_ivp(lambda t, x: np.array(f(t, x)).ravel(), (0.0, 5.0), system.x0,
                          method="DOP853", rtol=1e-10, atol=1e-10)
    assert reference.success
    return reference.y[:, -1]


@pytest.mark.parametrize("step, tolerance", [(1e-3, 1e-4), (2.5e-4, 1e-5)])
def test_tuned_cube_matches_an_independent_dop853_integration(cube, dop853_reference, step, tolerance):
    """RK4 in C against DOP853 at t = 5 s.

    The right side is discontinuous where a region function crosses 0 or its
    potential limit (v_r' jumps there, eq. 12), so fixed-step RK4 is only
    first-order accurate across those crossings: measured 4e-5 m at h = 1 ms,
    2.3e-5 at 0.5 ms, 6.6e-6 at 0.25 ms.  Hence 1e-5 needs h = 0.25 ms.
    """
    system, simulator = cube
    cfg = config_dict("cube", duration=5.0, step=step)
    results = Simulator(rt.build(cfg), cache_dir=simulator.cache_dir, progress=False).run()
    assert results.status == "completed"
    assert results.t[-1] == pytest.approx(5.0)
    np.testing.assert_allclose(results.x[-1, :12], dop853_reference[:12], rtol=0, atol=tolerance)
    rel = np.abs(results.x[-1, 12:] - dop853_reference[12:]) / np.abs(dop853_reference[12:])
    assert rel.max() < tolerance


@pytest.mark.parametrize("name", ["cube", "pipe", "paper_cube", "paper_pipe"])
def test_each_shipped_config_runs(name, cache_dir):
    cfg = config_dict(name, duration=2.0)
    results = Simulator(rt.build(cfg), cache_dir=cache_dir, progress=False).run()
    assert results.status == "completed", results.message
    assert results.t[-1] == pytest.approx(2.0)
    assert np.all(np.isfinite(results.x))
    # no disturbance and the true plant: V must not increase (eq. 22) beyond integration error,
    # judged per step against the value it rises from (a bound of V(0) would hide a late rise)
    V = results.outputs["V"].ravel()
    assert np.all(np.diff(V) <= 1e-6 * np.abs(V[:-1]) + 1e-9), np.max(np.diff(V) / np.abs(V[:-1]))


@pytest.fixture(scope="module")
def tuned_metrics(cache_dir):
    out = {}
    for name in ("cube", "pipe"):
        cfg = rt.load_config(config_dict(name))
        results = Simulator(rt.build(cfg), cache_dir=cache_dir, progress=False).run()
        out[name] = compute_metrics(cfg, results)
    return out


def test_tuned_cube_reproduces_the_papers_claim(tuned_metrics):
    """Sim 1: every error inside its bound within about 10 s, yaw last."""
    m = tuned_metrics["cube"]
    settle = {label.split(".")[-1]: v["settle_s"] for label, v in m["region_functions"].items()}
    assert all(s is not None and s <= 10.0 for s in settle.values()), settle
    assert settle["psi"] == max(settle.values())
    assert m["lyapunov"]["non_increasing"]


def test_tuned_pipe_passes_with_positive_clearance(tuned_metrics):
    m = tuned_metrics["pipe"]
    assert m["status"] == "completed"
    assert m["pipe_clearance"]["positive_throughout"]
    assert m["pipe_clearance"]["min_m"] > 0.1
    assert m["region_functions"]["regions[0] (sphere)"]["settle_s"] is not None


def test_divergence_is_detected_and_earlier_samples_kept(cache_dir):
    """The paper's gains with fixed-step RK4 diverge even at h = 1e-5 s (as the issue says)."""
    cfg = config_dict("paper_cube", integrator="rk4", step=1e-5, output_step=1e-4, duration=0.05)
    results = Simulator(rt.build(cfg), cache_dir=cache_dir, progress=False).run()
    assert results.status == "diverged"
    assert "diverged at t =" in results.message and "cvodes" in results.message
    assert any(name in results.message for name in ("eta[", "v[", "theta_hat["))
    assert len(results.t) >= 1 and np.all(np.isfinite(results.x))
    assert results.t[-1] < 0.05


def test_ctrl_c_keeps_the_samples_computed_so_far(cube, monkeypatch):
    system, simulator = cube
    calls = {"n": 0}
    original = Simulator._rk4_chunk

    def interrupted(self, xt):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return original(self, xt)

    monkeypatch.setattr(Simulator, "_rk4_chunk", interrupted)
    results = Simulator(system, cache_dir=simulator.cache_dir, progress=False).run()
    assert results.status == "interrupted"
    assert results.t[-1] == pytest.approx(2 * system.config.simulation.chunk)
    assert len(results.outputs["tau"]) == len(results.t)


def test_second_build_is_a_cache_hit(cube):
    system, simulator = cube
    again = Simulator(system, cache_dir=simulator.cache_dir, progress=False).compile()
    assert again.cache_hit and again.compile_seconds == 0


def test_a_sanity_bound_stops_the_run_with_its_name(cache_dir):
    cfg = config_dict("cube", duration=3.0)
    cfg["simulation"]["sanity"] = {"max_position_error": 1.0, "max_speed": 1e3, "max_parameter": 1e8}
    results = Simulator(rt.build(cfg), cache_dir=cache_dir, progress=False).run()
    # the cube run starts 3.5 m from eta_o: stopped at once, with the bound named
    assert results.status == "diverged"
    assert "max_position_error" in results.message
    cfg["simulation"]["sanity"] = {"max_position_error": 10.0, "max_speed": 0.5, "max_parameter": 1e8}
    results = Simulator(rt.build(cfg), cache_dir=cache_dir, progress=False).run()
    assert results.status == "diverged" and "max_speed" in results.message
    speeds = np.abs(results.v)
    assert speeds.max() <= 0.5 and 0 < results.t[-1] < 3.0   # kept: everything before the violation


def test_compiled_controller_plant_and_rhs_match_the_virtual_machine(cube):
    system, simulator = cube
    lib = simulator.compiled
    rng = np.random.default_rng(7)
    for x in _random_states(system, 25, rng):
        t = rng.uniform(0, 65)
        for name, args in (("controller", (t, x[:6], x[6:12], x[12:])),
                           ("dynamics", (x[:6], x[6:12], rng.normal(size=6) * 100, system.theta_true)),
                           ("closed_loop", (t, x)), ("lyapunov", (t, x))):
            compiled, vm = lib[name](*args), getattr(system, name)(*args)
            compiled = compiled if isinstance(compiled, (list, tuple)) else [compiled]
            vm = vm if isinstance(vm, (list, tuple)) else [vm]
            for c, v in zip(compiled, vm):
                c, v = np.array(c), np.array(v)
                np.testing.assert_allclose(c, v, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(v).max()))


def test_recorded_outputs_are_the_controller_at_the_recorded_states(cube):
    """What a run saves (through the zero-copy buffers) is what the VM computes at the saved state."""
    system, simulator = cube
    results = Simulator(rt.build(config_dict("cube", duration=2.5)), cache_dir=simulator.cache_dir,
                        progress=False).run()
    for k in (0, 1, 57, 149, len(results.t) - 1):
        t, x = results.t[k], results.x[k]
        vm = system.controller(t=t, eta=x[:6], v=x[6:12], theta_hat=x[12:])
        for name, key in (("tau", "tau"), ("dxi", "dxi"), ("f", "f"), ("s", "s"), ("eta_o", "eta_o")):
            np.testing.assert_allclose(results.outputs[key][k], np.array(vm[name]).ravel(), rtol=1e-12, atol=1e-12)
        V, Vb = system.lyapunov(t, x)
        assert results.outputs["V"][k, 0] == pytest.approx(float(V), rel=1e-12)
        assert results.outputs["V_dot_bound"][k, 0] == pytest.approx(float(Vb), rel=1e-12)


@pytest.mark.parametrize("t", [0.0, 30.0, 65.0])
def test_inside_tolerance_is_a_world_distance_even_when_s_scales_the_region(t):
    """f / |df/d eta| is the distance past the boundary in eta (m), whatever S(t) (pipe: 1 + 0.1 t)."""
    system = rt.build(config_dict("pipe"))
    eta_o = np.array(system.controller(t=t, eta=np.zeros(6), v=np.zeros(6),
                                       theta_hat=system.theta_true)["eta_o"]).ravel()
    radius = 1.2 / (1 + 0.1 * t)                      # the sphere's radius in eta
    for delta in (1e-4, 1e-3):
        eta = eta_o.copy()
        eta[0] += radius + delta
        out = system.task_region(t=t, eta=eta)
        distance = float(out["f"][0]) / float(out["grad_norm"][0])
        assert distance == pytest.approx(delta, rel=2 * delta / radius + 1e-9)


def test_point_tracking_entry_times_refer_to_the_task_region(cache_dir):
    cfg = rt.load_config(config_dict("cube", duration=20.0) | {"controller": {"type": "point", "Kv": [500, 500, 500, 20, 20, 20]}})
    results = Simulator(rt.build(cfg), cache_dir=cache_dir, progress=False).run()
    m = compute_metrics(cfg, results)
    err = np.abs(results.eta[-1] - results.outputs["eta_o"][-1])
    assert np.all(err < np.array([0.3, 0.3, 0.3, 0.05, 0.05, 0.05]))      # inside the task box ...
    assert all(v["settle_s"] is not None for v in m["region_functions"].values())   # ... and reported so


def test_a_late_rise_of_v_is_flagged_even_when_v0_is_huge(cube):
    """The V check is relative to the current value, not to V(0)."""
    system, simulator = cube
    results = Simulator(rt.build(config_dict("cube", duration=1.0)), cache_dir=simulator.cache_dir,
                        progress=False).run()
    assert compute_metrics(system.config, results)["lyapunov"]["non_increasing"]
    V = np.geomspace(1e6, 1.0, len(results.t))
    V[-1] = V[-2] + 0.01           # 1e-8 of V(0), but 1 % of the value it rises from
    results.outputs["V"] = V[:, None]
    assert not compute_metrics(system.config, results)["lyapunov"]["non_increasing"]


def test_lyapunov_terms_add_up_and_match_their_definitions(cube):
    system, simulator = cube
    rng = np.random.default_rng(3)
    M = np.diag(np.array(system.model.mass_matrix(system.model.parameter_values)).diagonal())
    for x in _random_states(system, 10, rng):
        t = rng.uniform(0, 65)
        terms = system.lyapunov_terms(t=t, x=x)
        c = system.controller(t=t, eta=x[:6], v=x[6:12], theta_hat=x[12:])
        s = np.array(c["s"]).ravel()
        dtheta = x[12:] - system.theta_true
        assert float(terms["V_kinetic"]) == pytest.approx(0.5 * s @ M @ s, rel=1e-12)
        assert float(terms["V_potential"]) == pytest.approx(float(c["P"]), rel=1e-12, abs=1e-300)
        assert float(terms["V_parameter"]) == pytest.approx(0.5 * dtheta @ np.linalg.solve(system.gains.Ld, dtheta), rel=1e-12)
        V = float(system.lyapunov(t, x)[0])
        assert V == pytest.approx(sum(float(v) for v in terms.values()), rel=1e-12)


def test_step_watch_codes_against_hand_evaluated_states():
    """The in-loop checks: cause codes for states built to fail each one."""
    from regiontrack.simulation import step_watch

    watch = step_watch(14, max_speed=2.0)
    x = np.zeros(14)

    def cause(**changes):
        nxt = x.copy()
        for index, value in changes.items():
            nxt[int(index[1:])] = value
        return int(watch(x, nxt))

    assert cause() == 0
    assert cause(i3=np.nan) == 1 and cause(i13=np.inf) == 1 and cause(i0=-np.inf) == 1
    assert cause(i4=np.pi / 2 - 1e-4) == 2          # |cos| < 1e-3
    assert cause(i4=2.0) == 2                       # crossed within the step: cos changed sign
    assert cause(i4=1.5) == 0                       # |cos 1.5| = 0.07: fine
    assert cause(i7=-2.5) == 3 and cause(i11=2.0) == 0
    assert cause(i4=np.nan, i7=5.0) == 1            # non-finite is named first


def test_a_pitch_crossing_90_deg_between_samples_stops_the_run_with_its_time(cache_dir):
    """Pitch 1.55 rad, pitch rate 10 rad/s: theta passes pi/2 within the first 10 ms sample.
    Checked only at the samples, the run went on to t = 0.31 s and blamed a NaN in x."""
    cfg = config_dict("cube", duration=2.0)
    cfg["initial_state"]["eta"][4] = 1.55
    cfg["initial_state"]["v"] = [0, 0, 0, 0, 10, 0]
    results = Simulator(rt.build(cfg), cache_dir=cache_dir, progress=False).run()
    assert results.status == "diverged"
    assert "Euler-angle singularity" in results.message and "between saved samples" in results.message
    # (pi/2 - 1.55) / 10 rad/s = 2.1 ms, plus a step: the stop time is the step's
    t_stop = float(results.message.split("at t = ")[1].split(" s")[0])
    assert 0.002 <= t_stop <= 0.004
    assert len(results.t) == 1 and np.all(np.isfinite(results.x))


def test_watching_the_steps_leaves_the_trajectory_bit_identical(cube, cache_dir):
    """The watched rollout's state rows equal a compiled plain fold of the same step, bit for bit."""
    from regiontrack.compiled import compile_functions
    from regiontrack.simulation import rollout_function

    system, simulator = cube
    h = system.config.simulation.step
    step = rk4_step(system.closed_loop, system.nx)
    plain = compile_functions([step, rollout_function(step, simulator.steps_per_sample, 20, "plain")],
                              "rt_plain_rollout", cache_dir=cache_dir)["plain"]
    xt0 = np.r_[system.x0, 0.0]
    expected = np.array(plain(xt0, h))
    XT, watch = simulator.library["rollout_chunk"](xt0, h)
    assert np.array(XT)[:, :20].tobytes() == expected.tobytes()
    assert np.all(np.array(watch)[1] == 0)
