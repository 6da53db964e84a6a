"""Tests for regiontrack.compiled: generate, compile, cache and load C code."""

from __future__ import annotations

import gc
import json
import logging
import os
import pathlib
import subprocess
import sys
import time

import casadi as ca
import numpy as np
import pytest

from regiontrack import compiled as compiled_module
from regiontrack.compiled import (
    CompilationError,
    compile_functions,
    default_cache_dir,
    find_compiler,
    generate_source,
)

REPO_ROOT = pathlib.Path(__file__).resolve().parents[1]
TESTS_DIR = pathlib.Path(__file__).resolve().parent
LIBRARY_NAME = "rt_test_lib"
TOLERANCE = dict(rtol=1e-12, atol=1e-12)


# --------------------------------------------------------------------------
# Functions under test (also imported by the child processes)
# --------------------------------------------------------------------------

def make_nonlinear_function(trig=ca.sin) -> ca.Function:
    """A small SX function with named inputs/outputs and non-smooth parts."""
    x = ca.SX.sym("x", 3)
    p = ca.SX.sym("p", 2)
    y = ca.vertcat(trig(x[0]) * ca.exp(-p[0] * x[1]),
                   ca.fmax(x[1], x[2] * p[1]),
                   x[0] * x[2] + ca.cos(p[1]))
    cost = ca.sumsqr(y) + ca.log(1 + x[0] ** 2)
    return ca.Function("nonlinear", [x, p], [y, cost], ["x", "p"], ["y", "cost"])


def make_rk4_step(dt: float = 0.05) -> ca.Function:
    """One RK4 step of a damped, driven pendulum."""
    state = ca.SX.sym("state", 2)
    u = ca.SX.sym("u")

    def ode(s):
        return ca.vertcat(s[1], -ca.sin(s[0]) - 0.1 * s[1] + ca.tanh(u))

    k1 = ode(state)
    k2 = ode(state + dt / 2 * k1)
    k3 = ode(state + dt / 2 * k2)
    k4 = ode(state + dt * k3)
    next_state = state + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("rk4_step", [state, u], [next_state], ["x0", "u"], ["xf"])


def make_functions() -> list[ca.Function]:
    """The function set compiled by most tests.

    ``mapaccum`` over 25 steps keeps its name; over 100 steps CasADi nests two
    blocks of 10 and names the result ``rk4_step_acc10_acc10``.
    """
    step = make_rk4_step()
    return [make_nonlinear_function(), step, step.mapaccum("rollout", 25),
            step.mapaccum("rollout_long", 100)]


def random_inputs(function: ca.Function, rng: np.random.Generator) -> list:
    """Random dense inputs of the right shapes for ``function``."""
    return [rng.standard_normal(function.size_in(i))
            for i in range(function.n_in())]


def assert_matches_virtual_machine(compiled: ca.Function,
                                   reference: ca.Function, seed: int = 0,
                                   draws: int = 5) -> None:
    """Compare a compiled function with CasADi's own evaluation."""
    rng = np.random.default_rng(seed)
    for _ in range(draws):
        inputs = random_inputs(reference, rng)
        expected = reference.call(inputs)
        actual = compiled.call(inputs)
        for want, got in zip(expected, actual):
            np.testing.assert_allclose(np.array(got), np.array(want), **TOLERANCE)


def assert_library_correct(library, functions=None) -> None:
    """Every function of ``library`` agrees with the virtual machine."""
    for reference in functions or make_functions():
        assert_matches_virtual_machine(library[reference.name()], reference)


def mapped_files() -> set[str] | None:
    """Files mapped into this process, or None where /proc is unavailable."""
    try:
        maps = pathlib.Path("/proc/self/maps").read_text()
    except OSError:
        return None
    return {line.split(None, 5)[5] for line in maps.splitlines()
            if len(line.split(None, 5)) == 6}


def release(library) -> None:
    """Drop every reference to a library so the loader unmaps it."""
    library.functions.clear()
    gc.collect()


# --------------------------------------------------------------------------
# Correctness
# --------------------------------------------------------------------------

def test_compiled_functions_match_virtual_machine(tmp_path):
    functions = make_functions()
    library = compile_functions(functions, LIBRARY_NAME, cache_dir=tmp_path)

    assert not library.cache_hit
    assert library.compile_seconds > 0
    assert set(library.functions) == {f.name() for f in functions}
    assert library.path.parent.name == f"{LIBRARY_NAME}-{library.key[:16]}"
    assert library.path.name == f"{LIBRARY_NAME}.so"
    assert library.source_path.read_text() == generate_source(functions, LIBRARY_NAME)
    for reference in functions:
        compiled = library[reference.name()]
        assert compiled.name_in() == reference.name_in()
        assert compiled.name_out() == reference.name_out()
        assert_matches_virtual_machine(compiled, reference, draws=20)


def test_mapaccum_rollout_matches_repeated_steps(tmp_path):
    step = make_rk4_step()
    rollout = step.mapaccum("rollout", 25)
    library = compile_functions([rollout], "rt_rollout", cache_dir=tmp_path)
    rng = np.random.default_rng(1)
    state, controls = rng.standard_normal(2), rng.standard_normal(25)

    trajectory = np.array(library["rollout"](state, controls))

    for k in range(25):
        state = np.array(step(state, controls[k])).ravel()
        np.testing.assert_allclose(trajectory[:, k], state, **TOLERANCE)


def test_unknown_function_name_lists_available(tmp_path):
    library = compile_functions([make_rk4_step()], "rt_lookup", cache_dir=tmp_path)
    with pytest.raises(KeyError, match="rk4_step"):
        library["missing"]


# --------------------------------------------------------------------------
# Caching
# --------------------------------------------------------------------------

def test_second_compile_is_cache_hit_without_compiler(tmp_path, monkeypatch):
    first = compile_functions(make_functions(), LIBRARY_NAME, cache_dir=tmp_path)
    def refuse(*args, **kwargs):
        raise AssertionError(f"compiler invoked on a cache hit: {args!r}")
    monkeypatch.setattr(subprocess, "run", refuse)

    second = compile_functions(make_functions(), LIBRARY_NAME, cache_dir=tmp_path)

    assert second.cache_hit
    assert second.compile_seconds == 0
    assert second.key == first.key
    assert second.path == first.path
    assert second.load_seconds > 0 and second.generate_seconds > 0
    assert_library_correct(second)


def test_changing_flags_changes_the_entry(tmp_path):
    functions = [make_rk4_step()]
    optimised = compile_functions(functions, "rt_flags", cache_dir=tmp_path)
    unoptimised = compile_functions(functions, "rt_flags", cache_dir=tmp_path,
                                    flags=("-O0",))
    assert not unoptimised.cache_hit
    assert unoptimised.key != optimised.key
    assert unoptimised.path.parent != optimised.path.parent


def test_checksum_file_describes_current_library(tmp_path):
    library = compile_functions([make_rk4_step()], "rt_sum", cache_dir=tmp_path)
    record = (library.path.parent / "rt_sum.so.sha256").read_text().split()
    assert record == [compiled_module.file_sha256(library.path), library.path.name]
    leftovers = [p.name for p in library.path.parent.iterdir()
                 if p.name.startswith(".")]
    assert leftovers == []


# --------------------------------------------------------------------------
# Corruption
# --------------------------------------------------------------------------

def test_truncated_library_is_rebuilt(tmp_path, caplog):
    first = compile_functions(make_functions(), LIBRARY_NAME, cache_dir=tmp_path)
    old_path = first.path
    release(first)
    mapped = mapped_files()
    if mapped is not None:
        # Truncating a mapped library in place would crash this process.
        assert str(old_path) not in mapped
    data = old_path.read_bytes()
    old_path.write_bytes(data[: len(data) // 2])

    with caplog.at_level(logging.WARNING, logger="regiontrack.compiled"):
        rebuilt = compile_functions(make_functions(), LIBRARY_NAME,
                                    cache_dir=tmp_path)

    assert not rebuilt.cache_hit
    assert rebuilt.compile_seconds > 0
    assert "checksum" in caplog.text
    assert rebuilt.path != old_path and not old_path.exists()
    assert_library_correct(rebuilt)
    again = compile_functions(make_functions(), LIBRARY_NAME, cache_dir=tmp_path)
    assert again.cache_hit and again.path == rebuilt.path


def test_garbled_library_is_rebuilt_and_new_code_is_loaded(tmp_path, monkeypatch):
    """Rebuild while the old copy is still loaded in this process.

    The rebuild is compiled with ``-Dsin=cos`` so its numbers differ from the
    old library's: getting them proves the new file was really loaded, not a
    stale handle kept by the dynamic loader.
    """
    functions = [make_nonlinear_function()]
    first = compile_functions(functions, "rt_garble", cache_dir=tmp_path)
    old_path = first.path
    garbled = bytearray(old_path.read_bytes())
    garbled[len(garbled) // 3: len(garbled) // 3 + 64] = os.urandom(64)
    # Replace rather than overwrite: the old file is mapped by `first`.
    replacement = old_path.with_suffix(".garbled")
    replacement.write_bytes(bytes(garbled))
    os.replace(replacement, old_path)

    real_compile = compiled_module.compile_shared_library
    def compile_with_cosine(compiler, flags, source, library):
        real_compile(compiler, [*flags, "-Dsin=cos"], source, library)
    # compile_functions (regiontrack/compiled/library.py) calls the builder through its own module
    monkeypatch.setattr(compiled_module.library, "compile_shared_library", compile_with_cosine)
    rebuilt = compile_functions(functions, "rt_garble", cache_dir=tmp_path)

    assert not rebuilt.cache_hit
    assert rebuilt.path != old_path
    mapped = mapped_files()
    if mapped is not None:
        assert str(rebuilt.path) in mapped
    assert_matches_virtual_machine(rebuilt["nonlinear"],
                                   make_nonlinear_function(trig=ca.cos))
    assert_matches_virtual_machine(first["nonlinear"], functions[0])


def test_missing_checksum_is_rebuilt(tmp_path, caplog):
    first = compile_functions(make_functions(), LIBRARY_NAME, cache_dir=tmp_path)
    (first.path.parent / f"{LIBRARY_NAME}.so.sha256").unlink()

    with caplog.at_level(logging.WARNING, logger="regiontrack.compiled"):
        rebuilt = compile_functions(make_functions(), LIBRARY_NAME,
                                    cache_dir=tmp_path)

    assert not rebuilt.cache_hit
    assert "checksum" in caplog.text
    assert rebuilt.path != first.path
    assert_library_correct(rebuilt)


def test_unloadable_library_with_matching_checksum_is_rebuilt(tmp_path, caplog):
    functions = [make_rk4_step()]
    first = compile_functions(functions, "rt_junk", cache_dir=tmp_path)
    release(first)
    junk = first.path.parent / "rt_junk-junk.so"
    junk.write_bytes(b"this is not an ELF file\n" * 100)
    compiled_module.write_checksum_record(first.path.parent / "rt_junk.so.sha256", junk)

    with caplog.at_level(logging.WARNING, logger="regiontrack.compiled"):
        rebuilt = compile_functions(functions, "rt_junk", cache_dir=tmp_path)

    assert not rebuilt.cache_hit
    assert "failed to load" in caplog.text
    assert rebuilt.path not in (junk, first.path) and not junk.exists()
    assert_library_correct(rebuilt, functions)


# --------------------------------------------------------------------------
# Concurrency
# --------------------------------------------------------------------------

CHILD_SCRIPT = """
import json, os, pathlib, sys, time
import numpy as np
sys.path[:0] = [{repo!r}, {tests!r}]
from test_compiled import LIBRARY_NAME, make_functions
from regiontrack.compiled import compile_functions
cache_dir, ready, go = sys.argv[1:4]
functions = make_functions()
pathlib.Path(ready).touch()
while not os.path.exists(go):
    time.sleep(0.001)
library = compile_functions(functions, LIBRARY_NAME, cache_dir=cache_dir)
rng = np.random.default_rng(42)
outputs = {{}}
for f in functions:
    inputs = [rng.standard_normal(f.size_in(i)) for i in range(f.n_in())]
    outputs[f.name()] = [np.array(o).tolist() for o in library[f.name()].call(inputs)]
print(json.dumps({{"cache_hit": library.cache_hit, "path": str(library.path),
                  "outputs": outputs}}))
"""


def test_concurrent_builds_of_same_key_both_succeed(tmp_path):
    script = CHILD_SCRIPT.format(repo=str(REPO_ROOT), tests=str(TESTS_DIR))
    cache_dir, go = tmp_path / "cache", tmp_path / "go"
    ready = [tmp_path / f"ready-{i}" for i in range(2)]
    children = [subprocess.Popen(
        [sys.executable, "-c", script, str(cache_dir), str(flag), str(go)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for flag in ready]
    deadline = time.monotonic() + 30
    while not all(flag.exists() for flag in ready):
        assert time.monotonic() < deadline, "children did not start"
        assert all(child.poll() is None for child in children), \
            [child.communicate() for child in children]
        time.sleep(0.005)
    go.touch()
    results = []
    for child in children:
        stdout, stderr = child.communicate(timeout=60)
        assert child.returncode == 0, stderr
        results.append(json.loads(stdout.strip().splitlines()[-1]))

    rng = np.random.default_rng(42)
    for reference in make_functions():
        inputs = [rng.standard_normal(reference.size_in(i))
                  for i in range(reference.n_in())]
        expected = reference.call(inputs)
        for result in results:
            for want, got in zip(expected, result["outputs"][reference.name()]):
                np.testing.assert_allclose(np.array(got).reshape(want.shape),
                                           np.array(want), **TOLERANCE)
    for result in results:
        assert pathlib.Path(result["path"]).exists()
    # Whatever the interleaving, the entry is now consistent and reusable.
    final = compile_functions(make_functions(), LIBRARY_NAME, cache_dir=cache_dir)
    assert final.cache_hit
    assert_library_correct(final)


# --------------------------------------------------------------------------
# Errors and configuration
# --------------------------------------------------------------------------

def test_compile_error_contains_compiler_output(tmp_path):
    with pytest.raises(CompilationError) as caught:
        compile_functions([make_rk4_step()], "rt_bad_flag", cache_dir=tmp_path,
                          flags=("-this-flag-does-not-exist",))
    error = caught.value
    message = str(error)
    assert error.stderr.strip()
    assert error.stderr.strip().splitlines()[0] in message
    assert "this-flag-does-not-exist" in error.stderr
    assert str(error.source_path) in message
    assert error.source_path.exists()
    entry = error.source_path.parent
    assert not list(entry.glob("*.so")) and not list(entry.glob(".*"))


def test_named_compiler_that_does_not_exist(tmp_path):
    with pytest.raises(RuntimeError, match="no-such-cc-xyz"):
        compile_functions([make_rk4_step()], "rt_nocc", cache_dir=tmp_path,
                          compiler="no-such-cc-xyz")


def test_cc_environment_variable_is_used(monkeypatch):
    monkeypatch.setenv("CC", "no-such-cc-from-env")
    with pytest.raises(RuntimeError, match=r"no-such-cc-from-env.*\$CC"):
        find_compiler()


def test_no_compiler_on_path_names_candidates(monkeypatch, tmp_path):
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(RuntimeError) as caught:
        find_compiler()
    assert "gcc" in str(caught.value) and "cc" in str(caught.value)


def test_float_library_is_refused(tmp_path):
    with pytest.raises(ValueError, match="casadi_real"):
        compile_functions([make_rk4_step()], "rt_float", cache_dir=tmp_path,
                          codegen_options={"casadi_real": "float"})


def test_invalid_names_are_rejected():
    step = make_rk4_step()
    with pytest.raises(ValueError, match="C identifier"):
        generate_source([step], "not a name")
    with pytest.raises(ValueError, match="distinct"):
        generate_source([step, step], "twice")
    with pytest.raises(ValueError, match="at least one"):
        generate_source([], "empty")


def test_generate_source_passes_options_through():
    step = make_rk4_step()
    source = generate_source([step], "rt_src", options={"casadi_real": "float",
                                                        "with_header": True})
    assert "#define casadi_real float" in source
    assert "rk4_step" in source
    assert generate_source(step, "rt_src") == generate_source([step], "rt_src")


def test_default_cache_dir_precedence(monkeypatch, tmp_path):
    monkeypatch.setenv("REGIONTRACK_CACHE", str(tmp_path / "explicit"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert default_cache_dir() == tmp_path / "explicit"
    monkeypatch.delenv("REGIONTRACK_CACHE")
    assert default_cache_dir() == tmp_path / "xdg" / "regiontrack"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert default_cache_dir() == tmp_path / "home" / ".cache" / "regiontrack"
