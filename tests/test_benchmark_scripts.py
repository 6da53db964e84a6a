"""Every benchmark script still imports and parses its command line.

The benchmarks are run by hand (long, machine-dependent), so nothing in the
suite executes most of them: a refactor that moves a name they import breaks
them silently (compile_scaling.py imported ``region_config`` from speed.py
after it had moved to ``benchmarks/_speed/``).  Each script is loaded in a
fresh interpreter, as ``python benchmarks/NAME.py --help`` would, and must
print its usage and exit 0.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"
SCRIPTS = sorted(p.name for p in BENCHMARKS.glob("*.py") if not p.name.startswith("_"))


def test_every_script_is_listed():
    # the glob must find the scripts the README and docs talk about
    assert {"speed.py", "stiff.py", "sweep.py", "compile_scaling.py", "derivatives.py"} <= set(SCRIPTS)


@pytest.mark.parametrize("script", SCRIPTS)
def test_script_help_runs(script, tmp_path):
    # from another folder, as a user running a script by path would
    done = subprocess.run([sys.executable, str(BENCHMARKS / script), "--help"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, f"{script} --help exited {done.returncode}:\n{done.stderr[-2000:]}"
    assert "usage:" in done.stdout.lower(), f"{script} --help printed no usage:\n{done.stdout[:500]}"
