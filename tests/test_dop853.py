"""The compiled DOP853 driver, its stiffness switch and the RK4 stability check, against independent oracles."""

from __future__ import annotations

import json
from types import SimpleNamespace

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import regiontrack as rt
from regiontrack.compiled import compile_functions
from regiontrack.dop853 import (Dop853, HybridStepper, IntegrationStopped, c_sources, dop853_rhs, rk4_amplification,
                               rk4_stability)
from regiontrack.simulation import Simulator

from conftest import config_dict


def _library(rhs: ca.Function, name: str, cache_dir, with_cvodes=False):
    """A library with the driver and ``rhs`` (t, x) as regiontrack_rhs (+ its CVODES form)."""
    funcs = [dop853_rhs(rhs)]
    if with_cvodes:
        t, x, p = ca.SX.sym("t"), ca.SX.sym("x", rhs.size1_in(1)), ca.SX.sym("p")
        e = ca.SX(0, 1)
        dae = ca.Function("cvodes_rhs", [t, x, e, p, e], [rhs(t + p, x), e, e, e], ca.dyn_in(), ca.dyn_out())
        funcs += [dae, dae.jacobian()]
    return compile_functions(funcs, name, cache_dir=cache_dir, c_sources=c_sources())


def _function(name, n, expr):
    t, x = ca.SX.sym("t"), ca.SX.sym("x", n)
    return ca.Function(name, [t, x], [expr(t, x)])


@pytest.fixture(scope="module")
def arenstorf(cache_dir):
    """The restricted three-body problem of Hairer, Norsett & Wanner I, II.0 (a periodic orbit)."""
    mu = 0.012277471

    def f(t, y):
        mu_ = 1 - mu
        d1 = ((y[0] + mu) ** 2 + y[1] ** 2) ** 1.5
        d2 = ((y[0] - mu_) ** 2 + y[1] ** 2) ** 1.5
        return ca.vertcat(y[2], y[3], y[0] + 2 * y[3] - mu_ * (y[0] + mu) / d1 - mu * (y[0] - mu_) / d2,
                          y[1] - 2 * y[2] - mu_ * y[1] / d1 - mu * y[1] / d2)

    lib = _library(_function("arenstorf", 4, f), "rt_test_arenstorf", cache_dir)
    y0 = np.array([0.994, 0.0, 0.0, -2.00158510637908252240537862224])
    period = 17.0652165601579625588917206249
    return lib, y0, period, mu


def _np_arenstorf(y, mu):
    mu_ = 1 - mu
    d1 = ((y[0] + mu) ** 2 + y[1] ** 2) ** 1.5
    d2 = ((y[0] - mu_) ** 2 + y[1] ** 2) ** 1.5
    return np.array([y[2], y[3], y[0] + 2 * y[3] - mu_ * (y[0] + mu) / d1 - mu * (y[0] - mu_) / d2,
                     y[1] - 2 * y[2] - mu_ * y[1] / d1 - mu * y[1] / d2])


def _driver(lib, n, rtol, atol=None, stop_when_stiff=False, **kw):
    return Dop853(lib.path, n, rtol, atol if atol is not None else rtol, 1e300, stop_when_stiff,
                  speed_states=(0, 0), pitch_index=-1, **kw)


def test_the_orbit_closes_and_the_error_follows_the_tolerance(arenstorf):
    """Arenstorf's orbit returns to y0 after one period: the end error shrinks with rtol (8th order)."""
    lib, y0, period, _ = arenstorf
    errors, steps = [], []
    for tol in (1e-7, 1e-10, 1e-13):
        d = _driver(lib, 4, tol)
        _, x, status = d.run(y0, np.array([period]))
        assert status == 0 and d.state.t == period
        errors.append(np.abs(x - y0).max())
        steps.append(d.state.n_accepted)
    assert errors[2] < 1e-8 and errors[1] < errors[0] / 30 and errors[2] < errors[1] / 30
    # Hairer reports 1e2..1e3 steps for this orbit over this range of tolerances (Fig. II.4.2 / dop853)
    assert 50 < steps[0] < steps[1] < steps[2] < 2000


def test_dense_output_matches_an_independent_dop853_on_the_grid(arenstorf):
    """Values between steps (Hairer's 7th-order interpolant) against scipy's DOP853 at rtol 1e-13."""
    lib, y0, period, mu = arenstorf
    grid = np.linspace(0.1, period, 1000)
    d = _driver(lib, 4, 1e-11)
    rows, x, status = d.run(y0, grid)
    assert status == 0 and rows.shape == (1000, 4) and d.state.n_accepted < 300  # most grid times are interpolated
    ref = solve_ivp(lambda t, y: _np_arenstorf(y, mu), (0, period), y0, method="DOP853", rtol=1e-13, atol=1e-13,
                    t_eval=grid).y.T
    assert np.abs(rows - ref).max() < 1e-6
    np.testing.assert_array_equal(rows[-1], x)                                       # the last grid time is a step end


def test_hairers_test_flags_a_stiff_problem_and_not_a_non_stiff_one(cache_dir):
    """y' = -1e6 (y - cos t) is stiff at any accurate step; the orbit above is not (no detection)."""
    lib = _library(_function("stiff_linear", 1, lambda t, x: -1e6 * (x - ca.cos(t))), "rt_test_stiff", cache_dir)
    d = _driver(lib, 1, 1e-6, stop_when_stiff=True)
    _, x, status = d.run(np.array([0.0]), np.array([1.0]))
    assert status == 1 and d.state.t < 1e-3 and d.state.h_lambda > 6.1
    assert abs(x[0] - np.cos(d.state.t)) < 1e-5                                     # accurate when it stops
    # counting only: integrates to the end, with the detections counted
    d = _driver(lib, 1, 1e-6, stop_when_stiff=False)
    _, x, status = d.run(np.array([0.0]), np.array([0.1]))
    assert status == 0 and d.state.n_stiff_detections > 0 and abs(x[0] - np.cos(0.1)) < 1e-5


def test_the_orbit_is_not_called_stiff(arenstorf):
    lib, y0, period, _ = arenstorf
    d = _driver(lib, 4, 1e-10, stop_when_stiff=True)
    assert d.run(y0, np.array([3 * period]))[2] == 0 and d.state.n_stiff_detections == 0


def test_per_step_sanity_checks_stop_with_time_and_cause(cache_dir):
    """x_i' = x_i from 1: |x| = e^t passes 100 at t = ln 100; theta' = cos theta: cos theta = 1 / cosh t."""
    def grow(t, x):
        return ca.vertcat(x[:4], ca.cos(x[4]), x[5:])
    lib = _library(_function("grow", 12, grow), "rt_test_grow", cache_dir)
    x0 = np.ones(12)
    x0[4] = 0.0
    d = Dop853(lib.path, 12, 1e-10, 1e-10, 100.0, False)
    _, x, status = d.run(x0, np.array([10.0]))
    assert status == 4 and d.state.bad_index == 6 and d.state.bad_value > 100
    assert np.log(100) < d.state.t < np.log(100) + 0.5 and np.isclose(x[6], np.exp(d.state.t), rtol=1e-8)
    d = Dop853(lib.path, 12, 1e-10, 1e-10, 1e300, False)
    _, x, status = d.run(x0, np.array([10.0]))
    assert status == 3 and d.state.bad_index == 4 and abs(np.cos(x[4])) < 1e-3
    assert np.arccosh(1e3) < d.state.t < np.arccosh(1e3) + 0.5                      # the first step past it
    blow = _library(_function("blow", 1, lambda t, x: x ** 2), "rt_test_blow", cache_dir)   # x = 1 / (1 - t)
    d = _driver(blow, 1, 1e-8)
    _, x, status = d.run(np.array([1.0]), np.array([2.0]))
    assert status in (2, 5) and d.state.t < 1.0 + 1e-6                                     # not finite / step too small


KINK_DAMPING = 0.3


def _kinked_reference(t_end: float):
    """x'' = -x - c |x'|: the state at t_end and the zero crossings of x', by scipy's DOP853 at 1e-13 on
    each smooth piece (|x'| = sigma x' with sigma fixed between crossings, located as events)."""
    y, t0, crossings, sigma = np.array([1.0, 0.0]), 0.0, 0, -1.0     # x' goes negative first
    while True:
        def crossing(t, y):
            return y[1]
        crossing.terminal, crossing.direction = True, -sigma
        sol = solve_ivp(lambda t, y, s=sigma: [y[1], -y[0] - KINK_DAMPING * s * y[1]], (t0, t_end), y,
                        method="DOP853", rtol=1e-13, atol=1e-13, events=crossing)
        y, t0 = sol.y[:, -1].copy(), sol.t[-1]
        if sol.status == 0:
            return y, crossings
        y[1], crossings, sigma = 0.0, crossings + 1, -sigma


def test_steps_land_on_the_kinks_of_the_right_side(cache_dir):
    """x'' = -x - c |x'| has a kink where x' changes sign (as |v| v_r in the paper's regressor): a step
    across it has an O(h^2) error.  With kink_states the driver ends a step on each zero (one landing
    per crossing, counted by an independent event-located reference), is more accurate than without
    at every tolerance and rejects far fewer steps."""
    f = _function("kinked", 2, lambda t, x: ca.vertcat(x[1], -x[0] - KINK_DAMPING * ca.fabs(x[1])))
    lib = _library(f, "rt_test_kinked", cache_dir)
    t_end = 60.0
    ref, crossings = _kinked_reference(t_end)
    assert crossings > 15
    for tol, bound in ((1e-8, 1e-6), (1e-12, 1e-11)):
        runs = {}
        for kinks in ((1, 2), (0, 0)):
            d = _driver(lib, 2, tol, kink_states=kinks)
            _, x, status = d.run(np.array([1.0, 0.0]), np.array([t_end]))
            assert status == 0
            runs[kinks] = (np.abs(x - ref).max(), d.state)
        (err, landed), (err_off, plain) = runs[(1, 2)], runs[(0, 0)]
        assert landed.n_kink_landings == crossings and plain.n_kink_landings == 0
        assert err < bound < err_off, (tol, err, err_off)
        assert landed.n_rejected <= 2 * crossings < plain.n_rejected / 3


def test_the_stiffness_test_fires_where_the_jacobian_puts_dop853_at_its_stability_limit(cache_dir):
    """paper_cube at 1e-10: where Hairer's test stops DOP853, h times the spectral radius of the
    closed loop's Jacobian (CasADi AD + NumPy eigenvalues at that state) is at the edge of DOP853's
    stability region on the negative real axis (from the tableau: R(z) = 1 + z b^T (I - z A)^-1 1);
    in the first microsecond the steps are far inside it (not stiff, only fast)."""
    cfg = config_dict("paper_cube", integrator="auto", duration=0.01, output_step=0.005)
    system = rt.build(cfg)
    lib = Simulator(system, cache_dir=cache_dir, progress=False).compile()
    t, x = ca.SX.sym("t"), ca.SX.sym("x", system.nx)
    jac = ca.Function("closed_loop_jacobian", [t, x], [ca.jacobian(system.closed_loop(t, x), x)])

    def h_rho(d, x):
        return d.state.h * np.abs(np.linalg.eigvals(np.array(jac(d.state.t, x)))).max()

    edge = _dop853_real_stability_edge()
    assert 5.5 < edge < 7.0                                  # Hairer's 6.1 is this edge
    d = Dop853(lib.path, system.nx, 1e-10, 1e-10, 1e5, stop_when_stiff=True)
    _, x, status = d.run(system.x0, np.array([1e-6]))
    assert status == 0 and h_rho(d, x) < 0.2 * edge
    _, x, status = d.run(x, np.array([0.01]))
    assert status == 1 and 1e-4 < d.state.t < 2e-3
    assert 0.7 * edge < h_rho(d, x) < 1.5 * edge, (h_rho(d, x), edge)


def _dop853_real_stability_edge() -> float:
    """Where |R(-r)| of DOP853 first exceeds 1 on the negative real axis, R from the tableau's A and b
    (read from the C header)."""
    import re
    from importlib import resources

    text = (resources.files("regiontrack") / "csrc" / "dop853_tableau.h").read_text()
    body = re.search(r"dop853_a\[16\]\[16\] = \{(.*?)\};", text, re.S).group(1)
    rows = [[float(v) for v in row.split(",")] for row in re.findall(r"\{([^{}]*)\}", body)]
    a, b = np.array(rows)[:12, :12], np.array(rows)[12, :12]

    def amplification(z):
        return abs(1 + z * b @ np.linalg.solve(np.eye(12) - z * a, np.ones(12)))

    r = np.linspace(0.01, 10, 2000)
    return float(r[np.argmax([amplification(-v) > 1 for v in r])])


def test_auto_switches_to_bdf_when_stiff_and_back_when_the_stiffness_is_gone(cache_dir, monkeypatch):
    """y' = -lambda(t) (y - sin t), lambda from 1e5 down to 1 near t = 1: BDF while stiff, DOP853 after
    (a probe without a stiff verdict whose steps reached PROBE_GONE_H_LAMBDA keeps BDF: with that bound
    at 0 nothing switches back, and the result is as accurate)."""
    def lam(t):
        return 1 + 0.5e5 * (1 - ca.tanh(20 * (t - 1)))
    lib = _library(_function("fading", 1, lambda t, x: -lam(t) * (x - ca.sin(t))), "rt_test_fading", cache_dir,
                   with_cvodes=True)
    sim = SimpleNamespace(integrator="auto", rtol=1e-9, atol=1e-9, output_step=0.01, max_num_steps=100000,
                          sanity=SimpleNamespace(max_speed=1e300))
    stepper = HybridStepper(lib, sim, 1, 50, ["y"], speed_states=(0, 0), pitch_index=-1)
    xt, rows = np.array([0.0, 0.0]), []
    for _ in range(6):                                            # 3 s in chunks of 0.5 s
        chunk = stepper(xt)
        rows.append(chunk)
        xt = chunk[-1]
    rows = np.vstack(rows)
    assert rows.shape == (300, 2) and np.allclose(rows[:, -1], 0.01 * np.arange(1, 301))
    report = stepper.report()
    json.dumps(report)
    to = [s["to"] for s in report["switches"]]
    assert to[:2] == ["bdf", "dop853"], report
    assert report["switches"][0]["t_s"] < 0.01 and 1.0 < report["switches"][1]["t_s"] < 2.0
    assert report["bdf"]["steps"] > 0 and report["dop853"]["accepted_steps"] > 0
    ref = solve_ivp(lambda t, y: -(1 + 0.5e5 * (1 - np.tanh(20 * (t - 1)))) * (y - np.sin(t)), (0, 3), [0.0],
                    method="Radau", rtol=1e-12, atol=1e-12, t_eval=rows[:, -1]).y[0]
    assert np.abs(rows[:, 0] - ref).max() < 1e-6
    assert report["bdf"]["probes_at_the_stability_limit"] == 0

    monkeypatch.setattr("regiontrack.dop853.PROBE_GONE_H_LAMBDA", 0.0)
    stepper = HybridStepper(lib, sim, 1, 50, ["y"], speed_states=(0, 0), pitch_index=-1)
    xt, rows = np.array([0.0, 0.0]), []
    for _ in range(6):
        rows.append(stepper(xt))
        xt = rows[-1][-1]
    report = stepper.report()
    assert [s["to"] for s in report["switches"]] == ["bdf"] and report["bdf"]["probes_at_the_stability_limit"] >= 2
    assert np.abs(np.vstack(rows)[:, 0] - ref).max() < 1e-6


def test_rk4_stability_at_t0_matches_what_rk4_does():
    """|R(h lambda)| of RK4 against the growth of an actual RK4 run on x' = lambda x."""
    def run_rk4(lam, h, steps=200):
        x = 1.0
        for _ in range(steps):
            k1 = lam * x
            k2 = lam * (x + h / 2 * k1)
            k3 = lam * (x + h / 2 * k2)
            k4 = lam * (x + h * k3)
            x += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return abs(x)

    for lam, unstable in ((-3000.0, True), (-2000.0, False), (5.0, False), (-1e5, True)):
        f = _function("lin", 2, lambda t, x: ca.vertcat(lam * x[0], -x[1]))
        check = rk4_stability(f, np.array([1.0, 1.0]), 1e-3)
        assert check.unstable == unstable, (lam, check)
        assert not run_rk4(lam, 1e-3) < 1e6 if unstable else run_rk4(lam, 1e-3) < 10   # (nan: overflowed)
        assert rk4_amplification(np.array([lam * 1e-3]))[0] == pytest.approx(
            abs(1 + lam * 1e-3 + (lam * 1e-3) ** 2 / 2 + (lam * 1e-3) ** 3 / 6 + (lam * 1e-3) ** 4 / 24))


def test_the_paper_cube_start_agrees_across_methods(cache_dir):
    """The first 1.5 ms of the literal gains: auto (DOP853, then BDF once stiff) against DOP853 throughout.

    Past the switch the two are independent methods (BDF vs stability-limited explicit steps); CVODES
    from t = 0 would take ~10 s here (its 1e6 steps of the first millisecond) and is itself ~1e-5 off
    (benchmarks/results/stiff.md), so the full comparison lives in benchmarks/stiff.py.
    """
    results = {}
    for method in ("auto", "dop853"):
        cfg = config_dict("paper_cube", integrator=method, duration=0.0015, output_step=0.0005, rtol=1e-10,
                          atol=1e-10)
        results[method] = Simulator(rt.build(cfg), cache_dir=cache_dir, progress=False).run()
    auto, dop = results["auto"], results["dop853"]
    for r in (auto, dop):
        assert r.status == "completed" and np.allclose(r.t, 0.0005 * np.arange(4), rtol=0, atol=1e-15)
    np.testing.assert_allclose(auto.eta, dop.eta, atol=1e-7)
    np.testing.assert_allclose(auto.theta_hat, dop.theta_hat, rtol=1e-5)
    log = auto.integrator_log
    assert log["method"] == "auto" and log["dop853"]["accepted_steps"] > 1000 and log["bdf"]["steps"] > 0
    assert [s["to"] for s in log["switches"]] == ["bdf"] and 1e-5 < log["switches"][0]["t_s"] < 1.5e-3
    assert "stiffness" in log["switches"][0]["reason"]
    assert dop.integrator_log["dop853"]["stiffness_detections"] > 0 and dop.integrator_log["switches"] == []


def _jump_library(J, cache_dir):
    """x'' = J H(t - 0.505): a jump of the right side that DOP853 cannot step over at 1e-14 (its step
    collapses to the rounding limit of t), with the exact solution beside it."""
    t_jump = 0.505
    f = _function(f"jump{J:.0e}".replace("+", ""), 2, lambda t, x: ca.vertcat(x[1], ca.if_else(t > t_jump, J, 0.0)))

    def exact(t):
        after = np.maximum(t - t_jump, 0.0)
        return np.column_stack([t + J / 2 * after ** 2, 1 + J * after])

    return _library(f, f"rt_test_jump{J:.0e}".replace("+", ""), cache_dir, with_cvodes=True), exact


@pytest.fixture(scope="module")
def jump(cache_dir):
    return _jump_library(1e4, cache_dir)


def _jump_stepper(lib):
    sim = SimpleNamespace(integrator="auto", rtol=1e-14, atol=1e-14, output_step=0.01, max_num_steps=100000,
                          sanity=SimpleNamespace(max_speed=1e300))
    return HybridStepper(lib, sim, 2, 25, ["x", "x'"], n_samples=100, bdf_tolerance=(1e-10, 1e-10),
                         speed_states=(0, 0), pitch_index=-1)


def _run_chunks(stepper, chunks=4):
    xt, rows = np.array([0.0, 1.0, 0.0]), []
    for _ in range(chunks):
        rows.append(stepper(xt))
        xt = rows[-1][-1]
    return np.vstack(rows)


def test_auto_hands_over_when_one_method_fails_and_stops_only_when_both_do(jump, monkeypatch, cache_dir):
    """DOP853's step collapses at the jump: BDF goes on from there (and DOP853 again once the probe finds
    nothing stiff). A CVODES failure (injected here: the real one is paper_pipe's t + h = t at 1e-12,
    benchmarks/results/stiff.md) is redone by output interval and the failing interval goes to DOP853.
    Where both fail, DOP853 crosses that interval at a looser tolerance; only where that fails too does
    the run stop, and the advice does not suggest the auto it is already using."""
    lib, exact = jump
    stepper = _jump_stepper(lib)
    rows = _run_chunks(stepper)
    assert rows.shape == (100, 3) and np.allclose(rows[:, -1], 0.01 * np.arange(1, 101))
    report = stepper.report()
    first, *rest = report["switches"]
    assert first["to"] == "bdf" and "collapsed" in first["reason"] and abs(first["t_s"] - 0.505) < 1e-9
    assert [s["to"] for s in rest[:1]] == ["dop853"] and "stiffness gone" in rest[0]["reason"]
    np.testing.assert_allclose(rows[:, :2], exact(rows[:, -1]), rtol=1e-8, atol=1e-9)

    # CVODES fails on every call that spans t = 0.605: the chunk call, then the interval [0.60, 0.61]
    real = HybridStepper._cvodes

    def failing(self, x, t_start, times):
        if t_start < 0.605 < times[-1]:
            raise RuntimeError('CVode returned "CV_ERR_FAILURE" (injected)')
        return real(self, x, t_start, times)

    monkeypatch.setattr(HybridStepper, "_cvodes", failing)
    stepper = _jump_stepper(lib)
    rows = _run_chunks(stepper)
    report = stepper.report()
    assert report["bdf"]["intervals_rescued_by_dop853"] == 1
    assert [r["failure"] for r in report["bdf"]["retried_by_interval"]] == ["CV_ERR_FAILURE"]
    rescue = [s for s in report["switches"] if s["reason"].startswith("CVODES BDF failed")]
    assert len(rescue) == 1 and rescue[0]["t_s"] == pytest.approx(0.60) and rescue[0]["to"] == "dop853"
    back = report["switches"][report["switches"].index(rescue[0]) + 1]
    assert back["to"] == "bdf" and back["t_s"] == pytest.approx(0.61)
    np.testing.assert_allclose(rows[:, :2], exact(rows[:, -1]), rtol=1e-8, atol=1e-9)

    # a long CVODES call fails where short ones do not (the by-interval retry of a 200,000-step budget):
    # BDF goes back to long calls (spans doubling) instead of one call per interval to the chunk's end
    calls = []

    def failing_long(self, x, t_start, times):
        calls.append((t_start, len(times)))
        if t_start < 0.605 < times[-1] and len(times) > 10:
            raise RuntimeError('CVode returned "CV_TOO_MUCH_WORK" (injected)')
        return real(self, x, t_start, times)

    monkeypatch.setattr(HybridStepper, "_cvodes", failing_long)
    stepper = _jump_stepper(lib)
    rows = _run_chunks(stepper)
    in_chunk = [c for c in calls if 0.5 <= c[0] < 0.75]
    assert stepper.report()["bdf"]["intervals_rescued_by_dop853"] == 0 and len(in_chunk) <= 7, in_chunk
    assert sum(n for _, n in in_chunk[1:]) == 25                  # after the failed call, each interval once
    np.testing.assert_allclose(rows[:, :2], exact(rows[:, -1]), rtol=1e-8, atol=1e-9)

    # CVODES fails everywhere: the jump's interval, where DOP853's step collapses too, is crossed at a
    # looser tolerance (and says so); every later interval goes to DOP853
    monkeypatch.setattr(HybridStepper, "_cvodes", lambda self, x, t_start, times: (_ for _ in ()).throw(
        RuntimeError('CVode returned "CV_TOO_CLOSE"')))
    stepper = _jump_stepper(lib)
    rows = _run_chunks(stepper)
    loosened = [s for s in stepper.report()["switches"] if "did at rtol/atol 1e-12/1e-12" in s["reason"]]
    assert len(loosened) == 1 and loosened[0]["t_s"] == pytest.approx(0.505) and "CV_TOO_CLOSE" in loosened[0]["reason"]
    np.testing.assert_allclose(rows[:, :2], exact(rows[:, -1]), rtol=1e-8, atol=1e-9)

    # a jump no tolerance up to 1e-6 steps over, and CVODES failing: a failed run (the Simulator keeps
    # the chunks before this one), whose advice is not the auto it is already using
    lib, _ = _jump_library(1e12, cache_dir)
    with pytest.raises(IntegrationStopped) as stop:
        _run_chunks(_jump_stepper(lib))
    message = stop.value.message
    assert stop.value.status == "failed" and "CV_TOO_CLOSE" in message and "step too small" in message
    assert "integrator: auto" not in message and "looser simulation.rtol/atol" in message
    assert "stopped at t = 0.505 s" in message and stop.value.rows.shape == (0, 3)   # (in [0.50, 0.51])
