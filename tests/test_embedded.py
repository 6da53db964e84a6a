"""Tests of regiontrack.export: the self-contained C export of the controller.

One double and one float export are built once per module (host, and
Cortex-M4F/QEMU when the tools are installed) and shared by the tests.
Cortex-M4F tests are skipped with the reason when ``arm-none-eabi-gcc`` or
``qemu-system-arm`` is missing (Debian: gcc-arm-none-eabi,
libnewlib-arm-none-eabi, qemu-system-arm).
"""

from __future__ import annotations

import json
import pathlib
import platform
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest

import regiontrack as rt
from regiontrack import export as em

REPO = pathlib.Path(__file__).resolve().parents[1]
ARM_GCC = shutil.which("arm-none-eabi-gcc")
ARM_NM = shutil.which("arm-none-eabi-nm")
QEMU = shutil.which("qemu-system-arm")
NM = shutil.which("nm")
OBJDUMP = shutil.which("objdump")
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]

try:
    from regiontrack.compiled import find_compiler

    HOST_CC = find_compiler()
except RuntimeError as exc:  # pragma: no cover - every CI image has gcc
    HOST_CC = None
    pytestmark = pytest.mark.skip(reason=f"no host C compiler: {exc}")

needs_arm = pytest.mark.skipif(
    ARM_GCC is None, reason="arm-none-eabi-gcc not installed (Debian: apt-get install gcc-arm-none-eabi "
                            "libnewlib-arm-none-eabi; .ci/run installs it)")
needs_qemu = pytest.mark.skipif(
    ARM_GCC is None or QEMU is None,
    reason="qemu-system-arm and arm-none-eabi-gcc needed to emulate a Cortex-M4F (Debian: apt-get install "
           "qemu-system-arm gcc-arm-none-eabi libnewlib-arm-none-eabi; .ci/run installs them)")

HEAP_SYMBOLS = {"malloc", "calloc", "realloc", "free", "aligned_alloc", "posix_memalign", "_sbrk", "sbrk",
                "_malloc_r", "_free_r", "_calloc_r", "_realloc_r"}
DOUBLE_MATH = {"sin", "cos", "tan", "sqrt", "fmax", "fmin", "fabs", "exp", "log", "pow", "atan2", "sincos"}


def rk4_test_config() -> dict:
    """configs/cube.yaml if it exists and uses RK4, else paper_cube with moderate gains and RK4 at 1 kHz."""
    tuned = REPO / "configs" / "cube.yaml"
    if tuned.exists():
        cfg = rt.load_config(tuned)
        if cfg.simulation.integrator == "rk4":
            return cfg.model_dump()
    data = rt.load_config(REPO / "configs" / "paper_cube.yaml").model_dump()
    data["name"] = "cube_rk4_test"
    data["description"] = "paper_cube with kp = [2, 2, 2, 40, 40, 40] and RK4 at 1 kHz (embedded tests)"
    data["regions"][0]["kp"] = [2, 2, 2, 40, 40, 40]
    data["simulation"].update(integrator="rk4", step=0.001, duration=65)
    return data


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    return tmp_path_factory.mktemp("embedded")


@pytest.fixture(scope="module")
def config():
    return rk4_test_config()


@pytest.fixture(scope="module")
def system(config):
    return rt.build(config)


@pytest.fixture(scope="module")
def exports(workspace, config):
    """{precision: ExportReport}, measured (host, and Cortex-M4F/QEMU where installed)."""
    return {p: em.export_controller(config, workspace / p, precision=p, target="host" if p == "double" else
                                    "cortex-m4f", measure=True, emulate=True)
            for p in em.PRECISIONS}


@pytest.fixture(scope="module")
def python_run(system, workspace):
    return em.python_trajectory(system, cache_dir=workspace / "cache")


@pytest.fixture(scope="module")
def trajectories(exports):
    """{precision: CSV data} of `make run` in each export."""
    out = {}
    for precision, report in exports.items():
        subprocess.run(["make", "--no-print-directory", "run"], cwd=report.out_dir, check=True,
                       capture_output=True, timeout=120)
        out[precision] = em.read_csv(report.out_dir / "build/host/trajectory.csv")
    return out


@pytest.fixture(scope="module")
def random_inputs(system):
    return em.random_states(system, 100, seed=0)


# ----------------------------------------------------------------------------- layout and API
def test_export_writes_the_documented_files(exports):
    for precision, report in exports.items():
        out = report.out_dir
        for name in ("README.md", "Makefile", "CMakeLists.txt", "export.json", "src/regiontrack_controller.h",
                     "src/regiontrack_controller.c", "src/rt_controller_gen.c", "src/rt_controller_gen.h",
                     "src/rt_plant_gen.c", "src/rt_plant_gen.h", "src/rt_plant_rk4_gen.c",
                     "src/rt_plant_rk4_gen.h", "examples/main.c", "m4/startup.S", "m4/m4.ld",
                     "cmake/arm-none-eabi-cortex-m4f.cmake"):
            assert (out / name).is_file(), f"{precision}: {name} missing"
        assert set(report.files) >= {"README.md", "src/rt_controller_gen.c"}
        header = (out / "src/rt_controller_gen.h").read_text()
        assert "#ifndef RT_CONTROLLER_GEN_H" in header
        real = "float" if precision == "float" else "double"
        assert f"#define casadi_real {real}" in header and "#define casadi_int int" in header


def test_no_heap_in_the_sources(exports):
    for report in exports.values():
        for path in (report.out_dir / "src").glob("*.[ch]"):
            text = path.read_text()
            assert not re.search(r"\b(malloc|calloc|realloc|free)\s*\(", text), path


def test_work_macros_come_from_the_generated_work_function(exports, system):
    report = exports["double"]
    api = (report.out_dir / "src/regiontrack_controller.h").read_text()
    work = report.work[em.CONTROLLER]
    for key in ("sz_arg", "sz_res", "sz_iw", "sz_w"):
        value = int(re.search(rf"#define RT_CONTROLLER_{key.upper()} (\d+)", api).group(1))
        assert value == work[key]
    # and they agree with the macros CasADi put in the generated header, checked by the C compiler
    probe = report.out_dir / "build" / "macro_check.c"
    probe.write_text('#include "regiontrack_controller.h"\n'
                     + "".join(f"#if RT_CONTROLLER_{k} != rt_controller_gen_{k}\n#error {k}\n#endif\n"
                               for k in ("SZ_ARG", "SZ_RES", "SZ_IW", "SZ_W"))
                     + "int rt_macro_check;\n")
    subprocess.run([*HOST_CC, *STRICT, "-fsyntax-only", "-Isrc", str(probe)], cwd=report.out_dir, check=True,
                   timeout=60)
    assert f"#define RT_N_THETA {system.n_theta}" in api
    for i, name in enumerate(system.parameter_names):
        assert re.search(rf"#define RT_THETA_{name} {i}\b", api)


def test_host_sources_compile_with_strict_c99(exports):
    for precision, report in exports.items():
        assert report.host_build
        extra = ["-Wdouble-promotion", "-Wfloat-conversion"] if precision == "float" else []
        out = report.out_dir
        sources = sorted(str(p.relative_to(out)) for p in (out / "src").glob("*.c"))
        sources += ["examples/main.c", "tools/eval.c", "tools/bench.c"]
        for source in sources:
            flags = STRICT + (extra if source.startswith("src/") else [])
            completed = subprocess.run([*HOST_CC, *flags, "-O2", "-fsyntax-only", "-Isrc", "-Im4", "-Iexamples",
                                        source], cwd=out, capture_output=True, text=True, timeout=60)
            assert completed.returncode == 0, f"{precision} {source}:\n{completed.stderr}"


def test_init_rejects_missing_work_and_null_arguments(exports):
    report = exports["float"]
    out = report.out_dir
    program = out / "build" / "api_check.c"
    program.write_text(r'''
#include <math.h>
#include <stdio.h>
#include "regiontrack_controller.h"
int main(void) {
    static rt_controller_t c;
    static rt_real w[RT_CONTROLLER_WORK_REALS];
    static rt_int iw[RT_CONTROLLER_WORK_INTS];
    rt_controller_output_t out;
    rt_real eta[6] = {0}, v[6] = {0}, th[RT_N_THETA_ALLOC] = RT_THETA_NOMINAL_INIT;
    int fails = 0;
    fails += rt_controller_init(NULL, w, RT_CONTROLLER_WORK_REALS, iw, RT_CONTROLLER_WORK_INTS, NULL) != RT_ERR_ARGUMENT;
    fails += rt_controller_eval(&c, 0, eta, v, th, &out) != RT_ERR_NOT_INITIALIZED;
    fails += rt_controller_init(&c, w, RT_CONTROLLER_WORK_REALS, iw, RT_CONTROLLER_WORK_INTS, NULL) != RT_OK;
    fails += rt_controller_eval(&c, 0, NULL, v, th, &out) != RT_ERR_ARGUMENT;
    fails += rt_controller_eval(&c, 0, eta, v, th, &out) != RT_OK;
    fails += rt_controller_step(&c, 0, eta, v, 0.01f, &out) != RT_OK;
    eta[0] = NAN;  /* e.g. a navigation filter failure */
    fails += rt_controller_eval(&c, 0, eta, v, th, &out) != RT_ERR_NOT_FINITE;
    fails += rt_controller_parameter_name(RT_N_THETA) != NULL;
    printf("%s %d\n", rt_controller_parameter_name(0), fails);
    return fails;
}
''')
    exe = out / "build" / "api_check"
    subprocess.run([*HOST_CC, *STRICT, "-Isrc", str(program), "src/rt_controller_gen.c",
                    "src/regiontrack_controller.c", "-lm", "-o", str(exe)], cwd=out, check=True, timeout=60)
    completed = subprocess.run([str(exe)], capture_output=True, text=True, timeout=30)
    assert completed.returncode == 0, completed.stdout
    assert completed.stdout.split()[0] == report.parameter_names[0]


# ----------------------------------------------------------------------------- accuracy of tau
def test_double_tau_matches_casadi_at_100_random_states(exports, system, random_inputs):
    out = exports["double"].out_dir
    result = em.run_eval(out, random_inputs, system.n_theta)
    reference = em.reference_outputs(system, random_inputs)
    assert np.all(result["status"] == 0)
    check = em.compare_tau(result["tau"], reference["tau"])
    assert check["states"] == 100
    assert check["max_rel"] <= em.TAU_TOLERANCE["double"], check
    for key in ("theta_hat_dot", "dxi", "s"):
        assert em.compare_tau(result[key], reference[key])["max_rel"] <= 1e-12, key


def test_float_tau_matches_casadi_within_documented_tolerance(exports, system, random_inputs):
    out = exports["float"].out_dir
    states = em.round_states(random_inputs, "float")   # the float controller sees float inputs
    result = em.run_eval(out, states, system.n_theta)
    reference = em.reference_outputs(system, states)
    assert np.all(result["status"] == 0)
    check = em.compare_tau(result["tau"], reference["tau"])
    assert check["max_rel"] <= em.TAU_TOLERANCE["float"], check
    # it is float rounding, not a different law: clearly worse than double, far better than 1e-3
    assert check["max_rel"] > 1e-9
    assert em.compare_tau(result["theta_hat_dot"], reference["theta_hat_dot"])["max_rel"] <= 1e-4
    assert exports["float"].tau_check["max_rel"] == pytest.approx(check["max_rel"])


# ----------------------------------------------------------------------------- closed-loop example
def _state_columns(header):
    assert header[0] == "t"
    assert header[1:7] == [f"eta_{n}" for n in em.ETA_NAMES]
    assert header[-6:] == [f"tau_{n}" for n in em.TAU_NAMES]


def test_double_csv_matches_python_runner(trajectories, python_run):
    header, data = trajectories["double"]
    _state_columns(header)
    assert python_run.status == "completed"
    cmp = em.compare_trajectories(data, python_run.t, python_run.x)
    assert cmp["rows_csv"] == cmp["rows_python"] == len(python_run.t)
    assert cmp["max_abs_time"] <= 1e-12
    assert cmp["max_abs_position"] <= em.TRAJECTORY_POSITION_TOLERANCE["double"], cmp
    assert cmp["max_abs_angle"] <= 1e-9 and cmp["max_abs_velocity"] <= 1e-9, cmp
    assert cmp["max_rel_theta_hat"] <= 1e-9, cmp
    # tau columns match the runner's recorded tau as well
    tau = data[:, -6:]
    assert np.abs(tau - python_run.outputs["tau"]).max() <= 1e-6 * max(1.0, np.abs(tau).max())


def test_float_csv_within_documented_tolerance(exports, trajectories, python_run):
    header, data = trajectories["float"]
    _state_columns(header)
    cmp = em.compare_trajectories(data, python_run.t, python_run.x)
    assert cmp["rows_csv"] == len(python_run.t)
    assert cmp["max_abs_position"] <= em.TRAJECTORY_POSITION_TOLERANCE["float"], cmp
    assert cmp["max_abs_angle"] <= 1e-5, cmp
    assert cmp["max_abs_position"] > 1e-12   # really float
    # the plain (uncompensated) float RK4 update: rounding of small increments dominates
    out = exports["float"].out_dir
    subprocess.run(["make", "--no-print-directory", "run-plain"], cwd=out, check=True, capture_output=True,
                   timeout=120)
    _, plain = em.read_csv(out / "build/host/trajectory_plain.csv")
    cmp_plain = em.compare_trajectories(plain, python_run.t, python_run.x)
    assert cmp_plain["max_abs_position"] <= em.TRAJECTORY_POSITION_TOLERANCE["float-plain"], cmp_plain
    assert cmp_plain["max_abs_position"] >= cmp["max_abs_position"]


def test_compensated_step_keeps_small_float_increments(exports):
    """rt_controller_step sums theta_hat += dt * theta_hat_dot with compensation: 10^5 increments close
    to the float resolution of theta_hat add up to the right change; plain float summation does not."""
    out = exports["float"].out_dir
    program = out / "build" / "kahan_check.c"
    program.write_text(r"""
#include <stdio.h>
#include "regiontrack_controller.h"
int main(void) {
    static rt_controller_t c;
    static rt_real w[RT_CONTROLLER_WORK_REALS];
    static rt_int iw[RT_CONTROLLER_WORK_INTS];
    rt_controller_output_t out;
    /* a fixed state off the region: theta_hat_dot = -Ld Yd^T s does not depend on theta_hat */
    rt_real eta[6] = {6.0f, -1.5f, 3.5f, 0.1f, -0.05f, 0.2f}, v[6] = {0.3f, -0.2f, 0.1f, 0.05f, 0.02f, -0.03f};
    rt_real th0[RT_N_THETA_ALLOC], th[RT_N_THETA_ALLOC], plain[RT_N_THETA_ALLOC];
    const rt_real dt = 1e-5f;
    long k;
    int i;
    if (rt_controller_init(&c, w, RT_CONTROLLER_WORK_REALS, iw, RT_CONTROLLER_WORK_INTS, NULL) != RT_OK) return 1;
    rt_controller_get_theta_hat(&c, th0);
    rt_controller_get_theta_hat(&c, plain);
    for (k = 0; k < 100000; ++k) {
        if (rt_controller_step(&c, 1.0f, eta, v, dt, &out) != RT_OK) return 1;
        for (i = 0; i < RT_N_THETA; ++i) plain[i] = plain[i] + dt * out.theta_hat_dot[i];
    }
    rt_controller_get_theta_hat(&c, th);
    for (i = 0; i < RT_N_THETA; ++i) {
        printf("%.9g %.9g %.9g %.9g\n", (double)th0[i], (double)out.theta_hat_dot[i], (double)th[i],
               (double)plain[i]);
    }
    return 0;
}
""")
    exe = out / "build" / "kahan_check"
    subprocess.run([*HOST_CC, *STRICT, "-O2", "-Isrc", str(program), "src/rt_controller_gen.c",
                    "src/regiontrack_controller.c", "-lm", "-o", str(exe)], cwd=out, check=True, timeout=60)
    rows = np.loadtxt(subprocess.run([str(exe)], capture_output=True, text=True, timeout=60,
                                     check=True).stdout.splitlines(), ndmin=2)
    start, rate, stepped, plain = rows.T
    exact = start + 1.0 * rate                   # 1e5 steps of 1e-5 s
    ulp = np.spacing(np.abs(exact).astype(np.float32)).astype(float)
    error_comp, error_plain = np.abs(stepped - exact), np.abs(plain - exact)
    assert np.all(error_comp <= 4 * ulp + 1e-6 * np.abs(rate)), (error_comp / ulp)
    assert error_plain.max() > 100 * max(error_comp.max(), ulp.min())


def test_zoh_mode_stays_close_to_the_rk4_loop(exports, trajectories):
    """--zoh: the firmware-style loop (controller once per step, tau held, generated plant RK4 step,
    compensated explicit-Euler adaptation) at 5 kHz ends close to the stage-wise RK4 loop."""
    out = exports["double"].out_dir
    example = str(out / "build/host/example")
    completed = subprocess.run([example, "--zoh", "--step", "0.0002", "--duration", "20"], capture_output=True,
                               text=True, timeout=120)
    assert completed.returncode == 0, completed.stderr
    rows = np.loadtxt(completed.stdout.splitlines()[1:], delimiter=",", ndmin=2)
    _, reference = trajectories["double"]
    assert len(rows) == 2001 and np.all(np.isfinite(rows))
    assert np.abs(rows[-1, 1:4] - reference[2000, 1:4]).max() < 0.05
    usage = subprocess.run([example, "--bogus"], capture_output=True, text=True, timeout=30)
    assert usage.returncode == 64 and "usage" in usage.stderr


def test_example_stops_like_the_runner_on_divergence(config, tmp_path):
    data = dict(config, name="sanity_stop")
    data["simulation"] = dict(config["simulation"], duration=1.0)
    data["simulation"]["sanity"] = dict(config["simulation"].get("sanity") or {}, max_speed=1e-3)
    report = em.export_controller(data, tmp_path / "stop", measure=False)
    subprocess.run(["make", "--no-print-directory", "build/host/example"], cwd=report.out_dir, check=True,
                   capture_output=True, timeout=120)
    completed = subprocess.run([str(report.out_dir / "build/host/example")], capture_output=True, text=True,
                               timeout=60)
    assert completed.returncode == 2
    assert "diverged at t = 0.01 s" in completed.stderr and "sanity" in completed.stderr
    assert completed.stdout.count("\n") == 2     # header and t = 0; the bad sample is not printed


@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake not installed")
def test_cmake_host_build_matches_make(exports, workspace):
    report = exports["float"]
    build = workspace / "cmake-float"
    subprocess.run(["cmake", "-S", str(report.out_dir), "-B", str(build), f"-DCMAKE_C_COMPILER={HOST_CC[0]}"],
                   check=True, capture_output=True, timeout=120)
    subprocess.run(["cmake", "--build", str(build)], check=True, capture_output=True, timeout=300)
    cmake_run = subprocess.run([str(build / "regiontrack_example"), "--duration", "2"], capture_output=True,
                               text=True, timeout=60, check=True).stdout
    make_run = subprocess.run([str(report.out_dir / "build/host/example"), "--duration", "2"], capture_output=True,
                              text=True, timeout=60, check=True).stdout
    assert cmake_run.count("\n") == 202
    np.testing.assert_allclose(np.loadtxt(cmake_run.splitlines()[1:], delimiter=","),
                               np.loadtxt(make_run.splitlines()[1:], delimiter=","), rtol=0, atol=1e-6)


# ----------------------------------------------------------------------------- symbols
def _undefined(nm: str, path: pathlib.Path) -> set[str]:
    text = subprocess.run([nm, "-u", str(path)], capture_output=True, text=True, check=True).stdout
    return {line.split()[-1].split("@")[0] for line in text.splitlines() if line.strip()}


@pytest.mark.skipif(NM is None, reason="nm not installed")
def test_host_objects_have_no_heap_and_float_has_no_double_math(exports):
    for precision, report in exports.items():
        assert report.symbols_ok, report.messages
        objects = sorted((report.out_dir / "build/host").glob("r*.o"))
        assert len(objects) == 5
        for obj in objects:
            undefined = _undefined(NM, obj)
            assert not undefined & HEAP_SYMBOLS, (obj, undefined)
            if precision == "float":
                assert not undefined & DOUBLE_MATH, (obj, undefined)
        gen = _undefined(NM, report.out_dir / "build/host/rt_controller_gen.o")
        if precision == "float":
            assert "sinf" in gen or "sincosf" in gen, gen
        else:
            assert "sin" in gen or "sincos" in gen, gen


@pytest.mark.skipif(OBJDUMP is None or platform.machine() not in ("x86_64", "AMD64"),
                    reason="needs objdump on x86-64")
def test_float_host_objects_execute_no_double_instructions(exports):
    out = exports["float"].out_dir
    for name in ("rt_controller_gen.o", "regiontrack_controller.o", "rt_plant_gen.o", "rt_plant_rk4_gen.o"):
        text = subprocess.run([OBJDUMP, "-d", str(out / "build/host" / name)], capture_output=True, text=True,
                              check=True).stdout
        double_ops = re.findall(r"\b(v?(?:add|sub|mul|div|sqrt|max|min)sd|v?cvtss2sd|v?cvtsd2ss|v?u?comisd)\b",
                                text)
        assert not double_ops, (name, sorted(set(double_ops)))


def test_single_precision_rewrite():
    source = ("casadi_real casadi_fabs(casadi_real x) {\n  return fabs(x);\n}\n"
              "  a001=sin(a000);\n  a003=5.0000000000000003e-02;\n  a006=(2.*a002);\n"
              "  a007=casadi_fmax(a004,fmax(a1, 1e-3));\n  a008=a017+.5;\n  if (res[8]!=0) res[8][0]=a007;\n"
              "/* CasADi 3.8.2 */\n  #if __STDC_VERSION__ < 199901L\n")
    rewritten = em.to_single_precision(source)
    assert "fabsf(x)" in rewritten and "casadi_fabs(" in rewritten
    assert "sinf(a000)" in rewritten and "5.0000000000000003e-02f" in rewritten and "(2.f*a002)" in rewritten
    assert "fmaxf(a1, 1e-3f)" in rewritten and ".5f" in rewritten and "res[8][0]=a007" in rewritten
    assert "CasADi 3.8.2" in rewritten and "199901L" in rewritten and "a001=" in rewritten


def test_unused_parameters_are_voided():
    source = ("static int casadi_f0(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, "
              "int mem) {\n  res[0][0]=arg[0][0];\n  return 0;\n}\n"
              "CASADI_SYMBOL_EXPORT void f_release(int mem) {\n}\n"
              "CASADI_SYMBOL_EXPORT int f_checkout(void) {\n  return 0;\n}\n")
    out = em.silence_unused_parameters(source)
    assert "  (void)iw; (void)w; (void)mem;\n" in out
    assert "f_release(int mem) {\n  (void)mem;\n}" in out
    assert "(void)void" not in out


# ----------------------------------------------------------------------------- Cortex-M4F
@needs_arm
def test_m4_cross_compile_sizes_and_symbols(exports):
    sizes = {p: r.arm_controller_size for p, r in exports.items()}
    for precision, report in exports.items():
        assert report.arm_sizes, report.messages
        assert report.arm_symbols_ok, report.messages
        for name in ("rt_controller_gen.o", "regiontrack_controller.o"):
            undefined = _undefined(ARM_NM, report.out_dir / "build/m4" / name)
            assert not undefined & HEAP_SYMBOLS
            if precision == "float":
                soft_double = {s for s in undefined if s.startswith("__aeabi_d") or s in DOUBLE_MATH
                               or re.fullmatch(r"__\w+df\d", s) or s in ("__aeabi_f2d", "__aeabi_d2f")}
                assert not soft_double, (name, soft_double)
            else:
                assert any(s.startswith("__aeabi_d") for s in _undefined(ARM_NM, report.out_dir
                                                                          / "build/m4/rt_controller_gen.o"))
    assert 1000 < sizes["float"]["text"] < 32 * 1024, sizes
    assert sizes["float"]["text"] < sizes["double"]["text"], sizes
    assert sizes["float"]["data"] == 0 and sizes["float"]["bss"] == 0
    assert exports["float"].arm_stack["call_chain_static"] > 0


@needs_arm
@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake not installed")
def test_cmake_cross_build_of_the_controller_library(exports, workspace):
    report = exports["float"]
    build = workspace / "cmake-m4"
    subprocess.run(["cmake", "-S", str(report.out_dir), "-B", str(build),
                    "-DCMAKE_TOOLCHAIN_FILE=cmake/arm-none-eabi-cortex-m4f.cmake"], cwd=report.out_dir,
                   check=True, capture_output=True, timeout=120)
    subprocess.run(["cmake", "--build", str(build)], check=True, capture_output=True, timeout=300)
    library = build / "libregiontrack_controller.a"
    assert library.exists()
    assert not _undefined(ARM_NM, library) & (HEAP_SYMBOLS | DOUBLE_MATH)


@needs_qemu
def test_m4_float_tau_matches_host_on_emulated_cortex_m4f(exports, system):
    report = exports["float"]
    m4 = report.m4
    assert m4 is not None, report.messages
    assert m4["exit_status"] == 0 and m4["verdict"] == "PASS", m4
    tau_m4 = np.array(m4["tau"])
    assert tau_m4.shape == (em.TEST_VECTOR_STATES, 6)
    # the same states on the host, through the host float build
    text = (report.out_dir / "m4/test_vectors.h").read_text()

    def table(name, width):
        body = re.search(rf"{name}\[RT_TV_N\](?:\[\w+\])? = \{{(.*?)\}};", text, re.S).group(1)
        values = [float(v.rstrip("f")) for v in re.findall(r"-?[\d.]+(?:e[+-]?\d+)?f?", body)]
        return np.array(values).reshape(em.TEST_VECTOR_STATES, width)

    states = {"t": table("rt_tv_t", 1)[:, 0], "eta": table("rt_tv_eta", 6), "v": table("rt_tv_v", 6),
              "theta_hat": table("rt_tv_theta_hat", max(1, system.n_theta))[:, :system.n_theta]}
    host = em.run_eval(report.out_dir, states, system.n_theta)
    reference = em.reference_outputs(system, states)
    assert em.compare_tau(tau_m4, host["tau"])["max_rel"] <= em.TAU_TOLERANCE["float"]
    assert em.compare_tau(tau_m4, reference["tau"])["max_rel"] <= em.TAU_TOLERANCE["float"]
    assert m4["max_rel_vs_reference"] <= em.TAU_TOLERANCE["float"]
    # instruction counts: exact trace and SysTick (-icount shift=0) agree within the loop overhead
    exact, systick = m4["instructions_per_call_exact"], m4["instructions_per_call_systick"]
    assert exact and 200 < exact < 200_000, m4
    assert abs(systick - exact) < 0.1 * exact + 50, (systick, exact)
    assert 0 < m4["stack_bytes"] < 16384


@needs_qemu
def test_m4_double_runs_with_soft_double(exports):
    m4 = exports["double"].m4
    assert m4["exit_status"] == 0 and m4["verdict"] == "PASS", m4
    assert m4["max_rel_vs_reference"] <= 1e-12
    assert m4["instructions_per_call_exact"] > exports["float"].m4["instructions_per_call_exact"]


# ----------------------------------------------------------------------------- report, README, CLI
def test_readme_documents_units_layout_and_measured_numbers(exports, system):
    for precision, report in exports.items():
        readme = (report.out_dir / "README.md").read_text()
        for needle in ("rt_controller_init", "rt_controller_step", "| `tau` | 6 |", "N m", "rad/s",
                       "Parameter vector layout", "## Memory", "## Code size", "## Time", "## Accuracy",
                       "instructions, not Cortex-M4 cycles" if report.m4 else "## Time"):
            assert needle in readme, (precision, needle)
        for name in system.parameter_names:
            assert f"`{name}`" in readme
        assert f"{report.host_ns_per_call:.0f} ns" in readme
        if report.arm_controller_size:
            assert f"**{report.arm_controller_size['text']}**" in readme
        if report.m4:
            assert f"**{report.m4['instructions_per_call_exact']} instructions**" in readme
        assert "not measured" not in readme or ARM_GCC is None or QEMU is None
    assert "Float precision notes" in (exports["float"].out_dir / "README.md").read_text()


def test_makefile_targets_and_default_goal(exports):
    makefile = (exports["float"].out_dir / "Makefile").read_text()
    assert ".DEFAULT_GOAL := m4" in makefile
    assert "-mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard" in makefile
    assert "-std=c99 -Wall -Wextra -Werror -pedantic" in makefile
    assert ".DEFAULT_GOAL := host" in (exports["double"].out_dir / "Makefile").read_text()
    assert "timeout $(QEMU_TIMEOUT)" in makefile and "mps2-an386" in makefile


def test_cli_main_writes_an_export(tmp_path, capsys):
    sys.path.insert(0, str(REPO / "codegen"))
    try:
        import export_controller as entry
    finally:
        sys.path.pop(0)
    status = entry.main([str(REPO / "configs/paper_cube.yaml"), "--out", str(tmp_path / "paper"),
                         "--precision", "float", "--target", "cortex-m4f", "--no-measure"])
    assert status == 0
    assert "paper_cube" in capsys.readouterr().out
    header = (tmp_path / "paper/src/rt_controller_gen.h").read_text()
    assert "#define casadi_real float" in header
    assert "not measured" in (tmp_path / "paper/README.md").read_text()
    assert em.main([str(tmp_path / "missing.yaml"), "--out", str(tmp_path / "x"), "--no-measure"]) == 2
    with pytest.raises(SystemExit):
        em.main([str(REPO / "configs/paper_cube.yaml"), "--out", str(tmp_path / "y"), "--precision", "half"])


def test_export_controller_validates_choices(tmp_path):
    with pytest.raises(ValueError, match="precision"):
        em.export_controller(REPO / "configs/paper_cube.yaml", tmp_path, precision="half", measure=False)
    with pytest.raises(ValueError, match="target"):
        em.export_controller(REPO / "configs/paper_cube.yaml", tmp_path, target="avr", measure=False)


@pytest.fixture(scope="module")
def ocean_export(workspace):
    """configs/cube_ocean.yaml (current and thrusters), measured on the host only."""
    return em.export_controller(REPO / "configs" / "cube_ocean.yaml", workspace / "ocean", precision="double",
                                measure=True, emulate=False)


def test_a_config_with_current_and_thrusters_exports_its_controller(workspace, ocean_export):
    """The plant extensions are not exported (the note says so); the controller and example still build."""
    cfg = rt.load_config(REPO / "configs" / "cube_ocean.yaml")
    system = rt.build(cfg)
    assert system.nx > 12 + system.n_theta      # thruster lag states
    report = ocean_export
    assert report.host_build and report.tau_check["max_rel"] < 1e-12
    assert any("not exported" in m for m in report.messages)
    with pytest.raises(em.EmbeddedExportError, match="--verify"):
        em.export_controller(cfg, workspace / "ocean2", measure=True, emulate=False, verify_trajectory=True)


# ----------------------------------------------------------------------------- README numbers = export.json
#: The template's own fixed text that holds numbers (equation numbers, the bench and m4 programs' loop
#: counts, worked examples); every other number in an exported README must be a value of its export.json.
README_STATIC_PHRASES = (
    "eqs. (8)-(18)", "ICARCV 2010", "(eq. 1)", "eq. (17)", "eq. (18)", "eq. (10)", "eq. (13)", "`RT_OK` (0)",
    "+-90 deg", "2^-23 t (about 8 us at t = 65 s, 0.5 ms at 1 h, 8 ms at 18 h)", "101 batches of 2000 calls",
    "over 100 calls", "x 4 B", "(0-2)", "(3-5)", "QEMU 7.2", "~15 float ulps", "| 1 |", "| 6 |",
    "x += h/6 (k1 + 2 k2 + 2 k3 + k4)", "exit status 2", "C99", " x 8 B", " x 4 B",
)
NUMBER = re.compile(r"(?<![\w.^/-])-?\d+(?:\.\d+)?(?:e[-+]?\d+)?(?!\w)(?!\.\d)")


def _readme_numbers(readme: str) -> list[str]:
    """Number tokens of a README outside code (fenced blocks and `spans`) and the static phrases."""
    text = re.sub(r"```.*?```", " ", readme, flags=re.S)
    text = re.sub(r"`[^`]*`", " ", text)
    for phrase in README_STATIC_PHRASES:
        text = text.replace(phrase, " ")
    return sorted(set(m.group(0) for m in NUMBER.finditer(text)))


def _export_json_numbers(data) -> set[str]:
    """Every number of export.json (and inside its strings) as the README may print it, plus the two
    values the README derives: the work memory in bytes and the number of adapted parameters."""
    found: set[str] = set()

    def walk(value):
        if isinstance(value, dict):
            for v in value.values():
                walk(v)
        elif isinstance(value, list):
            for v in value:
                walk(v)
        elif isinstance(value, str):
            found.update(m.group(0) for m in NUMBER.finditer(value))
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            found.update({f"{value:.2g}", f"{value:.3g}", f"{value:.6g}", f"{value:g}", f"{value:.0f}", repr(value)})

    walk(data)
    work = data["work"]["rt_controller_gen"]
    real_bytes = 4 if data["precision"] == "float" else 8
    found.add(str(max(1, work["sz_w"]) * real_bytes + max(1, work["sz_iw"]) * 4))
    found.add(str(len(data["parameter_names"])))
    return found


def _unexplained_numbers(readme: str, data) -> list[str]:
    allowed = _export_json_numbers(data)
    return [n for n in _readme_numbers(readme) if n not in allowed]


def test_exported_readme_states_only_numbers_of_its_export_json(exports, ocean_export, tmp_path):
    """The class of the stale "configs/cube.yaml: 5e-7 m over 65 s" in every README: the README is a
    function of export.json alone, and each number in it is one of export.json's, for four exports of
    three configs (cube measured in double and float with QEMU, cube_ocean measured on the host,
    paper_pipe not measured)."""
    unmeasured = em.export_controller(REPO / "configs" / "paper_pipe.yaml", tmp_path / "pipe", measure=False)
    reports = [*exports.values(), ocean_export, unmeasured]
    assert len({r.config_name for r in reports}) == 3
    for report in reports:
        readme = (report.out_dir / "README.md").read_text()
        data = json.loads((report.out_dir / "export.json").read_text())
        assert readme == em.render_readme(data), report.out_dir
        assert len(_readme_numbers(readme)) > 15, report.out_dir          # the scan does see the numbers
        assert _unexplained_numbers(readme, data) == [], (report.config_name, report.precision)
        for row in data["about"]["parameters"]:
            assert f"| {row['index']} | `{row['macro']}` | `{row['name']}` |" in readme
        assert data["about"]["duration"] == rt.load_config(REPO / "configs" / (
            "paper_pipe.yaml" if report is unmeasured else "cube_ocean.yaml" if report is ocean_export
            else "cube.yaml")).simulation.duration
    # the check fails on the sentence it was written for, and on a number that changed after the export
    data = json.loads((exports["float"].out_dir / "export.json").read_text())
    stale = em.render_readme(data) + "\n(configs/cube.yaml: 5e-7 m over 65 s; `make run-plain`: 1.5e-4 m)\n"
    assert set(_unexplained_numbers(stale, data)) == {"5e-7", "1.5e-4"}
    allowed = _export_json_numbers(data)
    ns = next(x for x in range(int(data["host_ns_per_call"]) + 1, 10**9) if str(x) not in allowed)
    changed = dict(data, host_ns_per_call=float(ns))     # a time no other number of export.json happens to equal
    assert _unexplained_numbers(em.render_readme(changed), data) == [str(ns)]


def test_readme_template_is_strict():
    """A name missing from export.json is an error, not an empty string in the README."""
    import jinja2

    with pytest.raises(jinja2.UndefinedError):
        em.render_readme({"precision": "double", "config_name": "x"})
