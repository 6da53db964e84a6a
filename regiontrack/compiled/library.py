"""The entry point of the compiled runtime: :func:`compile_functions` -> :class:`CompiledLibrary`."""

from __future__ import annotations

import logging
import os
import pathlib
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi

from ..atomic import write_text_atomically
from .build import compile_and_link, compile_shared_library
from .cache import (
    _checksum_path,
    _fresh_library_path,
    _remove_quietly,
    _touch,
    cache_key,
    entry_folder,
    look_up_cached_library,
    remove_orphans,
    write_checksum_record,
    write_entry_files,
)
from .compiler import compiler_version, find_compiler
from .loading import load_functions
from .source import _as_function_list, generate_source

__all__ = ["CompiledLibrary", "compile_functions"]

logger = logging.getLogger(__name__)


@dataclass
class CompiledLibrary:
    """A compiled shared library and the CasADi functions loaded from it.

    Attributes
    ----------
    name : str
        Library name, also the prefix of the generated C symbols.
    path : pathlib.Path
        The shared library the functions were loaded from.
    source_path : pathlib.Path
        The generated C file.
    functions : dict of str to casadi.Function
        The loaded functions, keyed by function name.
    cache_hit : bool
        True if the library was found in the cache and not recompiled.
    generate_seconds : float
        Time spent generating the C source (needed even on a hit, because the
        source is part of the cache key).
    compile_seconds : float
        Time spent in the compiler; 0 on a cache hit.
    load_seconds : float
        Time spent checking the library and loading its functions.
    key : str
        Full hexadecimal cache key.
    unit_seconds : dict of str to float
        CPU time of the compiler per C file when the library has several
        (they are compiled in parallel, so on idle cores ``compile_seconds``
        is about their maximum plus the link); empty for a one-file library
        or a cache hit.
    """

    name: str
    path: pathlib.Path
    source_path: pathlib.Path
    functions: dict[str, casadi.Function] = field(repr=False)
    cache_hit: bool
    generate_seconds: float
    compile_seconds: float
    load_seconds: float
    key: str
    unit_seconds: dict[str, float] = field(default_factory=dict)

    def __getitem__(self, name: str) -> casadi.Function:
        """Return the loaded function called ``name``."""
        try:
            return self.functions[name]
        except KeyError:
            available = ", ".join(sorted(self.functions)) or "none"
            raise KeyError(
                f"library {self.name!r} has no function {name!r}; "
                f"available: {available}") from None


def compile_functions(functions: Sequence[casadi.Function] | casadi.Function,
                      name: str, *,
                      cache_dir: str | os.PathLike | None = None,
                      flags: Sequence[str] = ("-O3",),
                      compiler: str | None = None,
                      codegen_options: Mapping | None = None,
                      cold_functions: Sequence[casadi.Function] = (),
                      cold_flags: Sequence[str] = ("-O1",),
                      c_sources: Mapping[str, str] | None = None) -> CompiledLibrary:
    """Compile CasADi functions to a shared library, using the cache.

    Parameters
    ----------
    functions : sequence of casadi.Function, or one casadi.Function
        Functions to compile (the hot ones, with ``flags``); their names must be distinct.
    name : str
        Library name (a C identifier).
    cache_dir : path-like, optional
        Cache root, default :func:`default_cache_dir`.
    flags : sequence of str, default ("-O3",)
        Compiler flags, added before ``-fPIC -shared``.
    compiler : str, optional
        C compiler; see :func:`find_compiler`.
    codegen_options : mapping, optional
        Options for :class:`casadi.CodeGenerator`.
    cold_functions : sequence of casadi.Function, optional
        Functions that run rarely (e.g. the outputs evaluated once per sample): generated into a
        second file ``<name>_cold.c`` compiled with ``cold_flags``, in parallel with the first.
    cold_flags : sequence of str, default ("-O1",)
        Compiler flags of the cold file.
    c_sources : mapping of file name to text, optional
        Hand-written C files (and the headers they include) built into the same library with
        ``flags``; they may call the generated functions.

    Returns
    -------
    CompiledLibrary
        The loaded functions with timing and cache information.

    Raises
    ------
    CompilationError
        If the compiler fails.
    RuntimeError
        If no compiler is found, or a freshly built library will not load.
    ValueError
        For invalid names, or a library CasADi cannot call (``casadi_real='float'``).

    Notes
    -----
    A corrupt cache entry (missing or mismatched checksum, or a library the loader rejects) is
    rebuilt with a warning; two processes building the same entry at once both succeed.
    """
    sources = LibrarySources.generate(functions, name, codegen_options, cold_functions, flags, cold_flags,
                                      c_sources)
    compiler_command = find_compiler(compiler)
    key = cache_key(sources.source, compiler_command, compiler_version(compiler_command), sources.flags,
                    sources.key_extra())
    entry_dir = entry_folder(cache_dir, name, key)
    start = time.perf_counter()
    cached = look_up_cached_library(entry_dir, name, sources.function_names, sources.prefixes)
    if cached.functions is not None and cached.library_path is not None:
        _touch(entry_dir)   # last use, for `regiontrack cache prune --older-than`
        return CompiledLibrary(name=name, path=cached.library_path, source_path=entry_dir / f"{name}.c",
                               functions=cached.functions, cache_hit=True, generate_seconds=sources.seconds,
                               compile_seconds=0.0, load_seconds=time.perf_counter() - start, key=key)
    start = time.perf_counter()
    library_path, unit_seconds = _build(entry_dir, compiler_command, sources)
    compile_seconds = time.perf_counter() - start
    if cached.library_path is not None and cached.library_path != library_path:
        _remove_quietly(cached.library_path)          # the corrupt library the rebuild replaces
    remove_orphans(entry_dir, name)
    start = time.perf_counter()
    loaded = load_functions(library_path, sources.prefixes, sources.function_names)
    load_seconds = time.perf_counter() - start
    logger.debug("compiled %s in %.3f s (generate %.3f s, load %.3f s)",
                 library_path, compile_seconds, sources.seconds, load_seconds)
    return CompiledLibrary(name=name, path=library_path, source_path=entry_dir / f"{name}.c", functions=loaded,
                           cache_hit=False, generate_seconds=sources.seconds, compile_seconds=compile_seconds,
                           load_seconds=load_seconds, key=key, unit_seconds=unit_seconds)


@dataclass
class LibrarySources:
    """The C of one library, generated from its functions: the hot file, the cold file (or None)
    and hand-written files, each with its flags; what the cache key is made of."""

    name: str
    function_names: list[str]
    source: str
    flags: list[str]
    cold_source: str | None
    cold_flags: list[str]
    c_sources: dict[str, str]
    seconds: float                  # generating the C (needed on a cache hit too: it is the key)

    @classmethod
    def generate(cls, functions, name: str, codegen_options: Mapping | None, cold_functions: Sequence,
                 flags: Sequence[str], cold_flags: Sequence[str], c_sources: Mapping[str, str] | None):
        """Check the names and generate the C (see :func:`compile_functions` for the arguments)."""
        function_list = _as_function_list(functions)
        cold_list = _as_function_list(cold_functions) if len(cold_functions) else []
        _as_function_list(function_list + cold_list)       # names distinct across both files
        start = time.perf_counter()
        source = generate_source(function_list, name, options=dict(codegen_options or {}))
        cold_source = (generate_source(cold_list, f"{name}_cold", options=dict(codegen_options or {}))
                       if cold_list else None)
        return cls(name, [function.name() for function in function_list + cold_list], source,
                   [str(flag) for flag in flags], cold_source, [str(flag) for flag in cold_flags],
                   dict(c_sources or {}), time.perf_counter() - start)

    @property
    def prefixes(self) -> list[str]:
        """The symbol prefix of each generated file."""
        return [self.name] + ([f"{self.name}_cold"] if self.cold_source is not None else [])

    def key_extra(self) -> dict[str, Any]:
        """The key's ingredients besides the hot file and its flags (none for a one-file library)."""
        extra: dict[str, Any] = {}
        if self.cold_source is not None:
            extra.update(cold_source=self.cold_source, cold_flags=self.cold_flags)
        if self.c_sources:
            extra["c_sources"] = self.c_sources
        return extra


def _build(entry_dir: pathlib.Path, compiler_command: list[str],
           sources: LibrarySources) -> tuple[pathlib.Path, dict[str, float]]:
    """Write the sources into a cache entry, compile them into a library nobody has loaded yet and
    record its checksum; returns the library and the compiler's CPU time per C file (several files)."""
    source_path = entry_dir / f"{sources.name}.c"
    write_text_atomically(source_path, sources.source)
    library_path = _fresh_library_path(entry_dir, sources.name)
    unit_seconds: dict[str, float] = {}
    if sources.cold_source is None and not sources.c_sources:
        compile_shared_library(compiler_command, sources.flags, source_path, library_path)
    else:
        units = [(source_path, sources.flags)]
        if sources.cold_source is not None:
            cold_path = entry_dir / f"{sources.name}_cold.c"
            write_text_atomically(cold_path, sources.cold_source)
            units.append((cold_path, sources.cold_flags))
        units += [(path, sources.flags) for path in write_entry_files(entry_dir, sources.c_sources, "c_sources")]
        unit_seconds = compile_and_link(compiler_command, units, library_path)
    write_checksum_record(_checksum_path(entry_dir, sources.name), library_path)
    return library_path, unit_seconds
