"""Building shared libraries: one C file in one command, or several compiled in parallel and linked.

The compiler always writes to a unique temporary file that is renamed into place only after
success, so other processes never see a partial library.
"""

from __future__ import annotations

import os
import pathlib
import shlex
import subprocess
import tempfile
from collections.abc import Sequence

from .cache import _remove_quietly

__all__ = ["MAX_DIAGNOSTIC_LINES", "CompilationError", "compile_and_link", "compile_shared_library"]

#: How many lines of compiler diagnostics an error message shows.
MAX_DIAGNOSTIC_LINES = 40


class CompilationError(RuntimeError):
    """The C compiler rejected the generated source.

    Attributes
    ----------
    command : list of str
        The command line that failed.
    stderr : str
        Everything the compiler wrote to its standard error.
    source_path : pathlib.Path
        The C file that was being compiled.
    """

    def __init__(self, message: str, *, command: list[str], stderr: str,
                 source_path: pathlib.Path) -> None:
        super().__init__(message)
        self.command = command
        self.stderr = stderr
        self.source_path = source_path


def compile_shared_library(compiler_command: Sequence[str],
                           flags: Sequence[str], source_path: pathlib.Path,
                           library_path: pathlib.Path) -> None:
    """Compile ``source_path`` into the shared library ``library_path``.

    The compiler writes to a unique temporary file in the same directory,
    which is renamed into place only after a successful compile, so other
    processes never see a partial library.

    Raises
    ------
    CompilationError
        If the compiler fails; the message has its diagnostics and the source
        path.
    """
    descriptor, temporary = tempfile.mkstemp(dir=library_path.parent,
                                             prefix=f".{library_path.stem}-",
                                             suffix=".so.tmp")
    os.close(descriptor)
    command = [*compiler_command, *flags, "-fPIC", "-shared", "-o", temporary,
               str(source_path), "-lm"]
    try:
        try:
            completed = subprocess.run(command, capture_output=True, text=True)
        except OSError as error:
            raise CompilationError(
                f"could not run the C compiler {command[0]!r}: {error}\n"
                f"source: {source_path}",
                command=command, stderr=str(error),
                source_path=source_path) from error
        if completed.returncode != 0:
            raise _compilation_error(command, completed, source_path)
        os.replace(temporary, library_path)
    finally:
        _remove_quietly(pathlib.Path(temporary))


def compile_and_link(compiler_command: Sequence[str],
                     units: Sequence[tuple[pathlib.Path, Sequence[str]]],
                     library_path: pathlib.Path) -> dict[str, float]:
    """Compile several C files in parallel, each with its own flags, and link one shared library.

    Each ``(source, flags)`` unit becomes an object file next to its source
    (``-fPIC``, ``-I`` its folder, so hand-written files find their headers);
    the compilers run at the same time, then one link writes a unique
    temporary file that is renamed to ``library_path`` (as in
    :func:`compile_shared_library`).

    Returns
    -------
    dict of str to float
        CPU time (user + system) of each compiler process, keyed by source file name.

    Raises
    ------
    CompilationError
        If a compiler or the link fails.
    """
    running = []
    objects = []
    seconds: dict[str, float] = {}
    try:
        for source_path, unit_flags in units:
            descriptor, obj = tempfile.mkstemp(dir=source_path.parent,
                                               prefix=f".{source_path.stem}-", suffix=".o.tmp")
            os.close(descriptor)
            objects.append(pathlib.Path(obj))
            command = [*compiler_command, *unit_flags, "-fPIC", "-I", str(source_path.parent),
                       "-c", "-o", obj, str(source_path)]
            diagnostics = tempfile.TemporaryFile(mode="w+")   # not a pipe: no deadlock on long output
            try:
                process = subprocess.Popen(command, stdout=diagnostics, stderr=subprocess.STDOUT, text=True)
            except OSError as error:
                raise CompilationError(
                    f"could not run the C compiler {command[0]!r}: {error}\nsource: {source_path}",
                    command=command, stderr=str(error), source_path=source_path) from error
            running.append((process, command, source_path, diagnostics))
        failure = None
        for process, command, source_path, diagnostics in running:
            # wait4: the compiler's own CPU time (user + system), which load on a shared machine
            # inflates far less than its wall time
            _, status, usage = os.wait4(process.pid, 0)
            process.returncode = os.waitstatus_to_exitcode(status)
            seconds[source_path.name] = usage.ru_utime + usage.ru_stime
            diagnostics.seek(0)
            output = diagnostics.read()
            diagnostics.close()
            if process.returncode != 0 and failure is None:
                failure = _compilation_error(
                    command, subprocess.CompletedProcess(command, process.returncode, "", output),
                    source_path)
        if failure is not None:
            raise failure
        descriptor, temporary = tempfile.mkstemp(dir=library_path.parent,
                                                 prefix=f".{library_path.stem}-", suffix=".so.tmp")
        os.close(descriptor)
        objects.append(pathlib.Path(temporary))
        command = [*compiler_command, "-shared", "-o", temporary, *map(str, objects[:-1]), "-lm"]
        completed = subprocess.run(command, capture_output=True, text=True)
        if completed.returncode != 0:
            raise _compilation_error(command, completed, units[0][0])
        os.replace(temporary, library_path)
    finally:
        for process, *_ in running:
            if process.returncode is None:
                process.kill()
                process.wait()
        for object_path in objects:
            _remove_quietly(object_path)
    return seconds


def _compilation_error(command: list[str],
                       completed: subprocess.CompletedProcess,
                       source_path: pathlib.Path) -> CompilationError:
    """Build the error raised for a failed compile."""
    diagnostics = (completed.stderr or "") + (completed.stdout or "")
    lines = diagnostics.rstrip().splitlines()
    shown = "\n".join(lines[:MAX_DIAGNOSTIC_LINES])
    if len(lines) > MAX_DIAGNOSTIC_LINES:
        shown += f"\n... ({len(lines) - MAX_DIAGNOSTIC_LINES} more lines)"
    message = (
        f"C compiler failed with exit status {completed.returncode}\n"
        f"source: {source_path}\n"
        f"command: {shlex.join(command)}\n"
        f"compiler output:\n{shown}")
    return CompilationError(message, command=command,
                            stderr=completed.stderr or "",
                            source_path=source_path)
