"""Generate C code from CasADi functions, compile it and cache the result: the compiled runtime.

Not to be confused with ``regiontrack codegen``, the firmware export (:mod:`regiontrack.export`).

The entry point is :func:`compile_functions`.  It turns a set of
:class:`casadi.Function` objects into one C file, compiles that file into a
shared library, and loads the functions back with :func:`casadi.external`.
Libraries are cached on disk under a key derived from everything that
influences the binary (generated source, compiler, compiler version, flags,
CasADi version), so a second call with the same inputs only has to load the
library.

Cache layout::

    <cache_dir>/<name>-<key[:16]>/
        <name>.c            generated source
        <name>.so           compiled library (first build of the entry)
        <name>-<hex>.so     library rebuilt after the previous one was corrupt
        <name>.so.sha256    "<sha256 of the current .so>  <its file name>"

The checksum file is written last and always atomically, so it names the
library that is current and lets a reader check the bytes before handing them
to the dynamic loader (loading a truncated library can kill the process with
SIGBUS, so an unverified file is never loaded).

Rebuilds never reuse the file name of a library that may already be loaded:
the dynamic loader keeps one handle per path, so reloading a rebuilt library
from the same path in the same process would silently return the old code.
"""

from .build import MAX_DIAGNOSTIC_LINES, CompilationError, compile_and_link, compile_shared_library
from .cache import (
    CACHE_FORMAT_VERSION,
    STALE_TEMPORARY_SECONDS,
    CacheLookup,
    cache_info,
    cache_key,
    default_cache_dir,
    file_sha256,
    look_up_cached_library,
    prune_cache,
    read_checksum_record,
    remove_orphans,
    write_checksum_record,
)
from .compiler import DEFAULT_COMPILER_CANDIDATES, EnvironmentProblem, compiler_version, find_compiler
from .library import CompiledLibrary, compile_functions
from .loading import check_scalar_types, load_functions
from .program import CompiledProgram, compile_program
from .source import generate_source

__all__ = [
    "CACHE_FORMAT_VERSION",
    "CompilationError",
    "EnvironmentProblem",
    "cache_info",
    "prune_cache",
    "remove_orphans",
    "CompiledLibrary",
    "compile_functions",
    "default_cache_dir",
    "find_compiler",
    "generate_source",
    "CompiledProgram",
    "compile_program",
    # the building blocks, importable from here as before the package split
    "DEFAULT_COMPILER_CANDIDATES",
    "MAX_DIAGNOSTIC_LINES",
    "STALE_TEMPORARY_SECONDS",
    "CacheLookup",
    "cache_key",
    "check_scalar_types",
    "compile_and_link",
    "compile_shared_library",
    "compiler_version",
    "file_sha256",
    "load_functions",
    "look_up_cached_library",
    "read_checksum_record",
    "write_checksum_record",
]
