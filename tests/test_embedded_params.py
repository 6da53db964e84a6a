"""Runtime parameters in the firmware export: rt_params_t and rt_controller_set_params.

A small C program (written here) links the exported controller, evaluates tau at random
states with the default parameters, after rt_controller_set_params with a variant, and after
invalid sets (which must be refused and change nothing); the numbers are checked against the
Python controller at the same p.  The example main.c runs with its mid-run change of a region
and a waypoint, and without it (--keep-params) matches the Python runner.
"""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import regiontrack as rt
from regiontrack.export import export_controller, read_csv
from regiontrack.simulation import Simulator

sys.path.insert(0, str(Path(__file__).parent))
from test_parametric import VARIANT, waypoint_cube  # noqa: E402

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")

N_STATES = 8
PROGRAM = r"""
#include <stdio.h>
#include "regiontrack_controller.h"
#include "states.h"

static rt_real work[RT_CONTROLLER_WORK_REALS];
static rt_int iwork[RT_CONTROLLER_WORK_INTS];

static void print_tau(rt_controller_t *ctrl)
{
    rt_controller_output_t out;
    int k, i;
    for (k = 0; k < N_STATES; ++k) {
        if (rt_controller_eval(ctrl, T[k], ETA[k], V[k], TH[k], &out) != RT_OK) printf("eval failed\n");
        for (i = 0; i < 6; ++i) printf("%.17g%s", out.tau[i], i < 5 ? "," : "\n");
    }
}

int main(void)
{
    static rt_controller_t ctrl;
    rt_params_t prm;
    int bad, status;
    rt_controller_init(&ctrl, work, RT_CONTROLLER_WORK_REALS, iwork, RT_CONTROLLER_WORK_INTS, NULL);
    print_tau(&ctrl);                                   /* defaults */
    rt_params_unpack(P_VARIANT, &prm);
    status = rt_controller_set_params(&ctrl, &prm, &bad);
    printf("status %d %d\n", status, bad);
    print_tau(&ctrl);                                   /* the variant */
    prm.controller_Kv[2] = -1;                          /* not positive */
    status = rt_controller_set_params(&ctrl, &prm, &bad);
    printf("status %d %d\n", status, bad);
    rt_params_unpack(P_VARIANT, &prm);
    prm.reference_waypoints_times[2] = prm.reference_waypoints_times[1];   /* not increasing */
    status = rt_controller_set_params(&ctrl, &prm, &bad);
    printf("status %d %d\n", status, bad);
    prm.reference_waypoints_times[2] = P_VARIANT[RT_P_OFFSET_reference_waypoints_times + 2];
    prm.regions_0_half_widths[1] = 0.0 / 0.0;           /* NaN */
    status = rt_controller_set_params(&ctrl, &prm, &bad);
    printf("status %d %d\n", status, bad);
    print_tau(&ctrl);                                   /* still the variant */
    return 0;
}
"""


def c_array(name, values, dims):
    values = np.atleast_1d(np.asarray(values, dtype=float))
    rows = [values] if values.ndim == 1 else list(values)
    body = ", ".join("{" + ", ".join(repr(float(v)) for v in row) + "}" for row in rows)
    return f"static const rt_real {name}{dims} = {{{body if values.ndim > 1 else body[1:-1]}}};"


@pytest.fixture(scope="module")
def export(tmp_path_factory):
    out = tmp_path_factory.mktemp("params_export")
    cfg = waypoint_cube(duration=10.0)
    export_controller(cfg, out, precision="double", measure=False)
    return out, cfg


def test_set_params_matches_python_and_refuses_invalid_sets(export):
    out, cfg = export
    system = rt.build(cfg)
    rng = np.random.default_rng(3)
    p_default, p_variant = system.parameter_vector(), system.parameter_vector(VARIANT)
    t = rng.uniform(0, 10, N_STATES)
    x = np.array([system.x0 + np.r_[rng.normal(0, 0.5, 6), rng.normal(0, 0.3, 6), np.zeros(system.n_theta)]
                  for _ in range(N_STATES)])
    header = "\n".join([f"#define N_STATES {N_STATES}", c_array("T", t, f"[{N_STATES}]"),
                        c_array("ETA", x[:, :6], f"[{N_STATES}][6]"), c_array("V", x[:, 6:12], f"[{N_STATES}][6]"),
                        c_array("TH", x[:, 12:], f"[{N_STATES}][{system.n_theta}]"),
                        c_array("P_VARIANT", p_variant, f"[{system.n_p}]")])
    (out / "src/states.h").write_text(header + "\n")
    (out / "params_test.c").write_text(PROGRAM)
    exe = out / "params_test"
    subprocess.run(["gcc", "-std=c99", "-O2", "-Wall", "-Werror", "-Isrc", "params_test.c",
                    "src/regiontrack_controller.c", "src/rt_controller_gen.c", "-lm", "-o", str(exe)],
                   cwd=out, check=True, capture_output=True)
    lines = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.splitlines()
    blocks = [np.array([[float(v) for v in line.split(",")] for line in lines[k:k + N_STATES]])
              for k in (0, N_STATES + 1, 2 * N_STATES + 4)]
    statuses = [line for line in lines if line.startswith("status")]
    assert statuses == ["status 0 -1", "status -6 2", "status -6 11", "status -6 7"]   # index in p

    def python_tau(p):
        return np.array([np.array(system.controller(ti, xi[:6], xi[6:12], xi[12:], p)[0]).ravel()
                         for ti, xi in zip(t, x)])

    for got, p in zip(blocks, (p_default, p_variant, p_variant)):
        ref = python_tau(p)
        assert np.max(np.abs(got - ref)) <= 1e-10 * np.max(np.abs(ref))
    assert np.max(np.abs(python_tau(p_default) - python_tau(p_variant))) > 1.0


def test_example_changes_a_region_and_a_waypoint_mid_run(export, cache_dir):
    out, cfg = export
    subprocess.run(["make", "-s", "host"], cwd=out, check=True, capture_output=True)
    changed = subprocess.run(["./build/host/example"], cwd=out, capture_output=True, text=True, check=True)
    assert "rt_controller_set_params(regions[0].half_widths[0] x 1.5, reference.waypoints.poses[3][0] + 0.5 m) -> 0" \
        in changed.stderr
    assert "-> -6 (bad index 0), previous kept" in changed.stderr
    subprocess.run(["make", "-s", "run", "EXAMPLE_ARGS=--keep-params"], cwd=out, check=True, capture_output=True)
    _, kept = read_csv(out / "build/host/trajectory.csv")
    (out / "changed.csv").write_text(changed.stdout)
    _, moved = read_csv(out / "changed.csv")
    half = np.flatnonzero(kept[:, 0] <= 5.0 + 1e-9)
    assert np.array_equal(kept[half], moved[half])                 # the same until the change
    assert np.max(np.abs(kept[-1, 1:4] - moved[-1, 1:4])) > 1e-3    # and it acts after it
    python = Simulator(rt.build(cfg), cache_dir=cache_dir, progress=False).run()
    assert np.max(np.abs(kept[:, 1:1 + python.x.shape[1]] - python.x)) < 1e-9


@pytest.mark.skipif(shutil.which("qemu-system-arm") is None or shutil.which("arm-none-eabi-gcc") is None,
                    reason="needs qemu-system-arm and arm-none-eabi-gcc (make embedded-tools)")
def test_processor_in_the_loop_one_second(tmp_path):
    """1 s of configs/cube.yaml with the controller on the emulated Cortex-M4F (float, 200 Hz)."""
    from regiontrack.export.pil import run_pil

    report = run_pil(Path(__file__).resolve().parents[1] / "configs/cube.yaml", duration=1.0, step=0.005,
                     precision="float", out_dir=tmp_path / "pil")
    assert report.steps == 200 and report.t[-1] == pytest.approx(1.0)
    assert not any(report.statuses)
    assert 500 < min(report.instructions_per_call) and max(report.instructions_per_call) < 20000
    moved = np.max(np.abs(report.x_desktop[-1, :3] - report.x_desktop[0, :3]))
    assert moved > 1e-3                                   # the loop does something in 1 s
    assert report.max_position_difference < 1e-4 * moved  # float on the target vs double on the desktop
    assert 0 < report.max_tau_relative_difference < 1e-4
