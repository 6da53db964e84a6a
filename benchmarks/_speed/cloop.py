"""The pure C loop: ``benchmarks/csrc/cloop.c`` (a C main timing a generated function with
``clock_gettime``) compiled with the generated C of the functions it calls, and run as a child."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import time
from pathlib import Path

import numpy as np

from regiontrack.compiled import find_compiler, generate_source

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
        source = generate_source(list(functions), "rkloop")
        main = MAIN.read_text()
        compiler = find_compiler()
        key = hashlib.sha256(json.dumps([source, main, compiler, FLAGS, defines, shared]).encode()).hexdigest()[:16]
        self.dir = cache / f"cloop-{tag}-{entry}{'-so' if shared else ''}-{key}"
        self.exe = self.dir / "cloop"
        self.compile_seconds = 0.0
        self.cached = self.exe.exists()
        if not self.cached:
            self.dir.mkdir(parents=True, exist_ok=True)
            (self.dir / "rkloop.c").write_text(source)
            (self.dir / "main.c").write_text(main)
            start = time.perf_counter()
            _build(compiler, defines, self.dir, shared)
            self.compile_seconds = time.perf_counter() - start

    def run(self, xt0, h, steps, reps):
        """(ns per step of each repeat, final [x; t])."""
        assert steps % self.steps_per_call == 0
        stdin = " ".join(repr(float(v)) for v in xt0)
        out = subprocess.run([str(self.exe), repr(float(h)), str(int(steps)), str(int(reps))], input=stdin,
                             capture_output=True, text=True, check=True).stdout.split("\n")
        ns = [float(line.split()[1]) for line in out if line.startswith("ns_per_step")]
        final = np.array([float(v) for v in next(line for line in out if line.startswith("x ")).split()[1:]])
        return ns, final


def _build(compiler, defines, folder: Path, shared: bool) -> None:
    tmp = folder / "cloop.tmp"
    if shared:
        subprocess.run([*compiler, *FLAGS, "-fPIC", "-shared", "-o", str(folder / "librkloop.so"),
                        str(folder / "rkloop.c"), "-lm"], check=True, capture_output=True, text=True)
        subprocess.run([*compiler, *FLAGS, *defines, "-o", str(tmp), str(folder / "main.c"), f"-L{folder}",
                        "-lrkloop", f"-Wl,-rpath,{folder}", "-lm"], check=True, capture_output=True, text=True)
    else:
        subprocess.run([*compiler, *FLAGS, *defines, "-o", str(tmp), str(folder / "main.c"), str(folder / "rkloop.c"),
                        "-lm"], check=True, capture_output=True, text=True)
    os.replace(tmp, folder / "cloop")
