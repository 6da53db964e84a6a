"""regiontrack.compiled.compile_program: an executable from generated C and a hand-written main,
through the content-hashed cache (the benchmarks' pure C loop is built this way)."""

from __future__ import annotations

import subprocess

import casadi as ca
import numpy as np
import pytest

from regiontrack.compiled import CompilationError, compile_program

MAIN = r"""
#include <stdio.h>
#include <stdlib.h>
typedef double casadi_real;
typedef long long int casadi_int;
int affine(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
int main(int argc, char** argv) {
  double x[2] = {atof(argv[1]), atof(argv[2])}, y[2];
  const casadi_real* arg[1] = {x};
  casadi_real* res[1] = {y};
  casadi_real w[16];
  casadi_int iw[16];
  if (affine(arg, res, iw, w, 0)) return 1;
  printf("%.17g %.17g %d\n", y[0], y[1], SCALE);
  return 0;
}
"""


def _affine():
    x = ca.SX.sym("x", 2)
    return ca.Function("affine", [x], [ca.vertcat(3 * x[0] + x[1], ca.sin(x[1]))])


def _run(program, *args):
    command = [str(program.path), *map(str, args)]
    return subprocess.run(command, capture_output=True, text=True, check=True).stdout.split()


@pytest.mark.parametrize("shared", [False, True])
def test_program_computes_the_generated_function_and_is_cached(tmp_path, shared):
    first = compile_program(_affine(), "prog", {"main.c": MAIN}, cache_dir=tmp_path, main_flags=["-DSCALE=7"],
                            shared_library=shared)
    out = _run(first, 0.5, -1.25)
    assert [float(v) for v in out[:2]] == [3 * 0.5 - 1.25, np.sin(-1.25)] and out[2] == "7"
    assert not first.cache_hit and first.compile_seconds > 0
    again = compile_program(_affine(), "prog", {"main.c": MAIN}, cache_dir=tmp_path, main_flags=["-DSCALE=7"],
                            shared_library=shared)
    assert again.cache_hit and again.path == first.path and again.compile_seconds == 0.0
    other = compile_program(_affine(), "prog", {"main.c": MAIN}, cache_dir=tmp_path, main_flags=["-DSCALE=8"],
                            shared_library=shared)   # the flags are part of the key
    assert not other.cache_hit and other.path != first.path and _run(other, 0, 0)[2] == "8"


def test_a_damaged_executable_is_rebuilt_not_run(tmp_path):
    first = compile_program(_affine(), "prog", {"main.c": MAIN}, cache_dir=tmp_path, main_flags=["-DSCALE=1"])
    first.path.write_bytes(first.path.read_bytes()[:100])        # truncated: the checksum no longer matches
    again = compile_program(_affine(), "prog", {"main.c": MAIN}, cache_dir=tmp_path, main_flags=["-DSCALE=1"])
    assert not again.cache_hit and float(_run(again, 1, 2)[0]) == 5.0


def test_compiler_errors_and_bad_names_are_reported(tmp_path):
    with pytest.raises(CompilationError, match="main.c"):
        compile_program(_affine(), "prog", {"main.c": MAIN.replace("return 0;", "return 0")}, cache_dir=tmp_path,
                        main_flags=["-DSCALE=1"])
    with pytest.raises(ValueError, match="plain file name"):
        compile_program(_affine(), "prog", {"../main.c": MAIN}, cache_dir=tmp_path)
    assert not list(tmp_path.glob("*/.prog-*.tmp"))                  # no partial executable left behind
