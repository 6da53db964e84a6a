"""Executables from generated C and a hand-written C ``main``, through the same content-hashed cache
as the shared libraries (:func:`compile_program`).

The benchmarks time a generated function from a C main with no Python in the loop
(``benchmarks/csrc/cloop.c``); building that program here keeps one compile-and-cache path.

Cache layout::

    <cache_dir>/<name>-<key[:16]>/
        <name>.c            generated source
        <main>.c ...        the hand-written sources
        lib<name>.so        the generated code as a shared library (``shared_library=True`` only)
        <name>              the executable
        <name>.sha256       "<sha256 of the executable>  <name>", written last
"""

from __future__ import annotations

import os
import pathlib
import subprocess
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import casadi

from ..atomic import write_text_atomically
from .build import _compilation_error, compile_shared_library
from .cache import (
    _remove_quietly,
    cache_key,
    entry_folder,
    file_sha256,
    read_checksum_record,
    write_checksum_record,
    write_entry_files,
)
from .compiler import compiler_version, find_compiler
from .source import generate_source

__all__ = ["CompiledProgram", "compile_program"]


@dataclass(frozen=True)
class CompiledProgram:
    """An executable built by :func:`compile_program`.

    Attributes
    ----------
    path : pathlib.Path
        The executable.
    source_path : pathlib.Path
        The generated C file it was built from.
    cache_hit : bool
        True if the cache already held a verified executable.
    compile_seconds : float
        Wall time of the compiler commands (0 on a hit).
    key : str
        The cache key (sha256 hex digest).
    """

    path: pathlib.Path
    source_path: pathlib.Path
    cache_hit: bool
    compile_seconds: float
    key: str


def compile_program(functions: Sequence[casadi.Function] | casadi.Function, name: str,
                    main_sources: Mapping[str, str], *, cache_dir: str | os.PathLike | None = None,
                    flags: Sequence[str] = ("-O3",), main_flags: Sequence[str] = (),
                    shared_library: bool = False, compiler: str | None = None) -> CompiledProgram:
    """Compile the generated C of ``functions`` with hand-written C files into an executable, using the cache.

    Parameters
    ----------
    functions : sequence of casadi.Function, or one casadi.Function
        Functions the program calls (generated into ``<name>.c``).
    name : str
        Program name (a C identifier): the executable's file name and the generated file's prefix.
    main_sources : mapping of file name to text
        The hand-written files (one of them defines ``main``) and the headers they include.
    cache_dir : path-like, optional
        Cache root, default :func:`default_cache_dir` (shared with :func:`compile_functions`).
    flags : sequence of str, default ("-O3",)
        Compiler flags of every command (the flags :func:`compile_functions` uses by default).
    main_flags : sequence of str, optional
        Further flags of the command that compiles the hand-written files, e.g. ``-D`` macros.
    shared_library : bool, default False
        Build the generated code as :func:`compile_functions` builds it (``-fPIC -shared``) and
        link the program against it (found through an rpath to the entry folder); otherwise one
        command compiles the hand-written and the generated files into the executable.
    compiler : str, optional
        C compiler; see :func:`find_compiler`.

    Raises
    ------
    CompilationError
        If a compiler command fails.
    """
    source = generate_source(functions, name)
    compiler_command = find_compiler(compiler)
    flags, main_flags = [str(f) for f in flags], [str(f) for f in main_flags]
    key = cache_key(source, compiler_command, compiler_version(compiler_command), flags,
                    {"program": dict(main_sources), "main_flags": main_flags, "shared_library": shared_library})
    entry_dir = entry_folder(cache_dir, name, key)
    executable, record = entry_dir / name, entry_dir / f"{name}.sha256"
    source_path = entry_dir / f"{name}.c"
    recorded = read_checksum_record(record)
    if recorded is not None and recorded[1] == name and executable.exists() and file_sha256(executable) == recorded[0]:
        return CompiledProgram(executable, source_path, True, 0.0, key)

    start = time.perf_counter()
    write_text_atomically(source_path, source)
    mains = write_entry_files(entry_dir, main_sources, "main_sources")
    if not mains:
        raise ValueError("main_sources: need at least one .c file (the one that defines main)")
    _build_executable(compiler_command, flags, main_flags, source_path, mains, executable, shared_library)
    write_checksum_record(record, executable)
    return CompiledProgram(executable, source_path, False, time.perf_counter() - start, key)


def _build_executable(compiler_command: Sequence[str], flags: list[str], main_flags: list[str],
                      source_path: pathlib.Path, mains: list[pathlib.Path], executable: pathlib.Path,
                      shared_library: bool) -> None:
    """Compile and link into a temporary file that is renamed to ``executable`` only after success."""
    descriptor, temporary = tempfile.mkstemp(dir=executable.parent, prefix=f".{executable.name}-", suffix=".tmp")
    os.close(descriptor)
    command = [*compiler_command, *flags, *main_flags, "-o", temporary, *map(str, mains)]
    if shared_library:
        folder = executable.parent
        compile_shared_library(compiler_command, flags, source_path, folder / f"lib{executable.name}.so")
        command += [f"-L{folder}", f"-l{executable.name}", f"-Wl,-rpath,{folder}", "-lm"]
    else:
        command += [str(source_path), "-lm"]
    try:
        completed = subprocess.run(command, capture_output=True, text=True)
        if completed.returncode != 0:
            raise _compilation_error(command, completed, mains[0])
        os.replace(temporary, executable)
    finally:
        _remove_quietly(pathlib.Path(temporary))
