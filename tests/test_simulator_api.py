"""The Simulator's public pieces (issue 10): the checks of a chunk, the shared reference, the output
evaluation and the solver statistics, each against an independent computation."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import yaml

import regiontrack as rt
from regiontrack.simulation import CvodesChunks, Divergence, Simulator, output_function

from conftest import config_dict

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


@pytest.fixture(scope="module")
def cube(cache_dir):
    system = rt.build(config_dict("cube"))
    simulator = Simulator(system, cache_dir=cache_dir, progress=False)
    simulator.compile()
    return system, simulator


def _clean_chunk(system, simulator, n=40):
    """n samples of [x; t] near the start (x0 at the first n sample times): every check passes."""
    t = simulator.sim.output_step * np.arange(1, n + 1)
    return np.column_stack([np.tile(system.x0, (n, 1)), t])


def _watch(chunk, failed_row=None, cause=3):
    """A rollout's watch rows for ``chunk``: no failure, or ``cause`` recorded from ``failed_row`` on."""
    watch = np.zeros((len(chunk), chunk.shape[1] + 1))
    if failed_row is not None:
        x_bad = chunk[failed_row, :-1].copy()
        x_bad[6] = 1e3                                             # u far beyond max_speed
        watch[failed_row:] = np.r_[chunk[failed_row, -1] - 1e-4, cause, x_bad]
    return watch


def test_check_chunk_finds_the_first_bad_sample_and_the_earlier_of_the_two_checks(cube):
    system, simulator = cube
    chunk = _clean_chunk(system, simulator)
    assert simulator.check_chunk(chunk) is None
    assert simulator.check_chunk(chunk, step_watch=_watch(chunk)) is None

    bad = chunk.copy()
    bad[7, 8] = np.nan                                             # v[2] (w) at sample 7
    bad[20, 12] = 1e9                                              # and an estimate later
    found = simulator.check_chunk(bad)
    assert isinstance(found, Divergence)
    assert found.row == 7 and found.t == bad[7, -1]
    assert "v[2] (w) became nan" in found.reason
    assert found.message == f"simulation diverged at t = {bad[7, -1]:.6g} s: {found.reason}"

    # a failed step before the bad sample stops the run there, with the step's own time
    earlier = simulator.check_chunk(bad, step_watch=_watch(bad, failed_row=3))
    assert earlier.row == 3 and earlier.t == pytest.approx(bad[3, -1] - 1e-4)
    assert "max_speed" in earlier.reason and "integration step" in earlier.message
    # a failed step after it does not
    assert simulator.check_chunk(bad, step_watch=_watch(bad, failed_row=12)).row == 7
    # a tie goes to the step (it happened before the sample at the end of its interval)
    assert "integration step" in simulator.check_chunk(bad, step_watch=_watch(bad, failed_row=7)).message


def test_check_chunk_sees_a_pitch_crossing_between_chunks(cube):
    system, simulator = cube
    chunk = _clean_chunk(system, simulator, 5)
    chunk[:, 4] = 1.4                                              # theta below +90 deg ...
    assert simulator.check_chunk(chunk, previous_pitch=1.4) is None
    crossed = simulator.check_chunk(chunk, previous_pitch=np.pi - 1.4)   # ... after one beyond it
    assert crossed.row == 0 and "singularity" in crossed.reason


def test_reference_at_is_eta_o_and_shared_between_calls_with_the_same_times(cube):
    system, simulator = cube
    eta_o = ca.Function("eta_o", [system.law.t], [system.law.eta_o])
    times = np.linspace(0.0, 3.0, 25)
    expected = np.array([np.array(eta_o(t)).ravel() for t in times])
    calls = []
    real = simulator._reference
    simulator._reference = lambda *args: calls.append(1) or real(*args)
    try:
        first = simulator.reference_at(times)
        np.testing.assert_allclose(first, expected, rtol=1e-14, atol=1e-14)
        np.testing.assert_array_equal(simulator.reference_at(times.copy()), first)
        assert len(calls) == 1                                     # the same times: evaluated once
        simulator.reference_at(times + 1.0)
        assert len(calls) == 2
    finally:
        simulator._reference = real


def test_evaluate_outputs_are_the_output_function_at_each_sample(cube):
    system, simulator = cube
    rng = np.random.default_rng(3)
    n = simulator.samples_per_chunk + 7                            # two calls into C, the second padded
    t = np.sort(rng.uniform(0, 65, n))
    x = np.tile(system.x0, (n, 1)) + rng.normal(scale=0.1, size=(n, system.nx))
    outputs = simulator.evaluate_outputs(t, x)
    vm = output_function(system)
    for i in (0, 5, n - 1):
        at = vm(t=t[i], x=x[i])
        for name in ("tau", "f", "V", "task_f"):
            np.testing.assert_allclose(outputs[name][i], np.array(at[name]).ravel(), rtol=1e-12, atol=1e-12)
    assert all(len(value) == n for value in outputs.values())


def _cvodes_config():
    cfg = yaml.safe_load((CONFIGS / "cube.yaml").read_text())
    # the configuration of test_parametric.test_cvodes_run_with_p: its compiled library is reused
    cfg["simulation"] = {"duration": 0.2, "integrator": "cvodes", "rtol": 1e-10, "atol": 1e-10}
    cfg["parameters"] = ["controller.Kv", "regions[0].half_widths"]
    return cfg


def _counts(library, sim, x0, p, t0, grid):
    """CVODES's own counters for one chunk, from an integrator made here."""
    integrator = ca.integrator("check", "cvodes", library["cvodes_rhs"], 0.0, grid,
                               {"abstol": sim.atol, "reltol": sim.rtol, "max_num_steps": sim.max_num_steps,
                                "linear_solver": "csparse", "newton_scheme": "direct"})
    xf = np.array(integrator(x0=x0, p=np.r_[t0, p])["xf"]).T
    stats = integrator.stats()
    return xf, (stats["nsteps"], stats["nfevals"], stats["nlinsetups"])


def test_cvodes_statistics_sum_casadis_counters_over_the_chunks(cache_dir):
    system = rt.build(_cvodes_config())
    simulator = Simulator(system, cache_dir=cache_dir, progress=False)
    p = system.parameter_layout.defaults()
    results = simulator.run()
    assert results.status == "completed"
    library, sim = simulator.library, simulator.sim
    grid = sim.output_step * np.arange(1, simulator.samples_per_chunk + 1)
    _, (steps, rhs, setups) = _counts(library, sim, system.x0, p, 0.0, grid)
    expected = {"steps": steps, "rhs_evaluations": rhs, "jacobian_setups": setups, "chunks": 1}
    assert results.integrator_log == {"method": "cvodes", "cvodes": expected}
    assert simulator.solver_statistics == {"method": "cvodes", "cvodes": expected}
    assert steps > 10 and rhs >= steps

    # two chunks of 10 samples, the second from where the first ended
    stepper = CvodesChunks(library, sim, 10, p)
    short = sim.output_step * np.arange(1, 11)
    xf, first = _counts(library, sim, system.x0, p, 0.0, short)
    _, second = _counts(library, sim, xf[-1], p, short[-1], short)
    rows = stepper(np.r_[system.x0, 0.0])
    stepper(rows[-1])
    np.testing.assert_array_equal(rows[:, :-1], xf)
    assert stepper.statistics == {"steps": first[0] + second[0], "rhs_evaluations": first[1] + second[1],
                                  "jacobian_setups": first[2] + second[2], "chunks": 2}


def test_a_fleet_runs_through_the_simulator_protocol():
    """FleetSystem has what the runner asks of every system (regiontrack.simulation.SimulatedSystem)."""
    from regiontrack.fleet.system import build_fleet
    from regiontrack.simulation.protocol import SimulatedSystem

    fleet = build_fleet(rt.load_config(CONFIGS / "fleet_sphere.yaml"))
    wanted = [name for name in dir(SimulatedSystem) if not name.startswith("_")]
    assert {"nx", "n_p", "x0_for", "law", "closed_loop"} <= set(wanted)
    assert all(hasattr(fleet, name) for name in wanted)
    assert fleet.n_p == 0 and fleet.p.numel() == 0 and fleet.parameter_layout.size == 0
    np.testing.assert_array_equal(fleet.x0_for(), fleet.x0)
    with pytest.raises(ValueError, match="no runtime parameters"):
        fleet.x0_for([1.0])
