"""The pure C loop: ``benchmarks/csrc/cloop.c`` (a C main timing a generated function with
``clock_gettime``) built with the generated C of the functions it calls by the project's one
compile-and-cache path (:func:`regiontrack.compiled.compile_program`), and run as a child."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np

from regiontrack.compiled import compile_program

from .common import FLAGS, HERE

MAIN = HERE / "csrc" / "cloop.c"


class PureCLoop:
    """Generated C of ``functions`` plus ``csrc/cloop.c`` calling ``entry`` in a loop, compiled with
    the library's flags into an executable (``shared``: the generated code built as
    ``compile_functions`` builds it, ``-fPIC -shared``, and the main linked against it)."""

    def __init__(self, functions, nxt: int, cache: Path, tag: str, entry="rk4_step", steps_per_call=1,
                 out_cols=1, shared=False):
        self.steps_per_call = steps_per_call
        defines = [f"-DENTRY={entry}", f"-DNXT={nxt}", f"-DSTEPS_PER_CALL={steps_per_call}",
                   f"-DOUT_COLS={out_cols}"]
        program = compile_program(list(functions), f"cloop_{tag}_{entry}{'_so' if shared else ''}",
                                  {"cloop.c": MAIN.read_text()}, cache_dir=cache, flags=FLAGS, main_flags=defines,
                                  shared_library=shared)
        self.exe = program.path
        self.compile_seconds = program.compile_seconds

    def run(self, xt0, h, steps, reps):
        """(ns per step of each repeat, final [x; t])."""
        assert steps % self.steps_per_call == 0
        stdin = " ".join(repr(float(v)) for v in xt0)
        out = subprocess.run([str(self.exe), repr(float(h)), str(int(steps)), str(int(reps))], input=stdin,
                             capture_output=True, text=True, check=True).stdout.split("\n")
        ns = [float(line.split()[1]) for line in out if line.startswith("ns_per_step")]
        final = np.array([float(v) for v in next(line for line in out if line.startswith("x ")).split()[1:]])
        return ns, final
