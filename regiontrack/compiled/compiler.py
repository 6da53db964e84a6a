"""Finding the C compiler of the compiled runtime and its version (part of the cache key)."""

from __future__ import annotations

import functools
import os
import shlex
import shutil
import subprocess
from collections.abc import Sequence

__all__ = ["DEFAULT_COMPILER_CANDIDATES", "EnvironmentProblem", "compiler_version", "find_compiler"]

#: Compilers tried, in order, when neither ``compiler`` nor ``$CC`` is given.
DEFAULT_COMPILER_CANDIDATES = ("gcc", "cc")


class EnvironmentProblem(RuntimeError):
    """The machine cannot compile or cache: no C compiler, a bad ``$CC``, no home or cache folder.
    The message names the fix."""


def find_compiler(compiler: str | None = None) -> list[str]:
    """Return the command that invokes the C compiler.

    Parameters
    ----------
    compiler : str, optional
        Compiler to use, as a name on ``PATH``, a path, or a command with
        arguments (``"ccache gcc"``).  Defaults to ``$CC``, then the first of
        ``gcc`` and ``cc`` found on ``PATH``.

    Returns
    -------
    list of str
        Command words; the first is an absolute path to an executable.

    Raises
    ------
    RuntimeError
        If no compiler can be found; the message names what was tried.
    """
    if compiler is None:
        compiler = os.environ.get("CC") or None
        origin = "$CC"
    else:
        origin = "the compiler argument"
    if compiler is not None:
        words = shlex.split(compiler)
        executable = shutil.which(words[0]) if words else None
        if executable is None:
            raise EnvironmentProblem(
                f"C compiler {compiler!r} (from {origin}) was not found on PATH; "
                + ("unset CC or set it to an installed compiler such as gcc" if origin == "$CC"
                   else "name an installed compiler"))
        return [os.path.abspath(executable), *words[1:]]
    for candidate in DEFAULT_COMPILER_CANDIDATES:
        executable = shutil.which(candidate)
        if executable is not None:
            return [os.path.abspath(executable)]
    raise EnvironmentProblem(
        "no C compiler found: $CC is not set and none of "
        f"{', '.join(DEFAULT_COMPILER_CANDIDATES)} is on PATH; "
        "install one (e.g. apt-get install gcc) or set CC")


def compiler_version(command: Sequence[str]) -> str:
    """Return the first line of ``<compiler> --version``.

    The answer is remembered per executable (path, size and modification
    time), so repeated compiles in one process run the compiler only once.
    """
    status = os.stat(command[0])
    return _compiler_version_cached(tuple(command), status.st_size,
                                    status.st_mtime_ns)


@functools.cache
def _compiler_version_cached(command: tuple[str, ...], size: int,
                             mtime_ns: int) -> str:
    """Run ``--version``; ``size`` and ``mtime_ns`` only key the cache."""
    del size, mtime_ns
    try:
        completed = subprocess.run([*command, "--version"], capture_output=True,
                                   text=True, timeout=60)
    except (OSError, subprocess.SubprocessError) as error:
        return f"unknown ({error})"
    lines = (completed.stdout or completed.stderr).splitlines()
    return lines[0].strip() if lines else "unknown"
