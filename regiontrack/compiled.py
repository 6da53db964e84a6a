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

from __future__ import annotations

import ctypes
import functools
import hashlib
import json
import logging
import os
import pathlib
import re
import secrets
import shlex
import shutil
import subprocess
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import casadi

from .atomic import write_text_atomically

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
]

logger = logging.getLogger(__name__)

#: Bumped whenever the cache layout or the compile command changes.
CACHE_FORMAT_VERSION = 1

#: Compilers tried, in order, when neither ``compiler`` nor ``$CC`` is given.
DEFAULT_COMPILER_CANDIDATES = ("gcc", "cc")

#: How many lines of compiler diagnostics an error message shows.
MAX_DIAGNOSTIC_LINES = 40

_C_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")

# Shared libraries this process has handed to the dynamic loader.  A rebuilt
# library must not be written to one of these paths, or dlopen would return the
# stale handle instead of the new code.
_paths_loaded_in_this_process: set[str] = set()


class EnvironmentProblem(RuntimeError):
    """The machine cannot compile or cache: no C compiler, a bad ``$CC``, no home or cache folder.
    The message names the fix."""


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


# --------------------------------------------------------------------------
# Cache location
# --------------------------------------------------------------------------

def default_cache_dir() -> pathlib.Path:
    """Return the directory where compiled libraries are cached by default.

    Returns
    -------
    pathlib.Path
        ``$REGIONTRACK_CACHE`` if set, else ``$XDG_CACHE_HOME/regiontrack``,
        else ``~/.cache/regiontrack``.  The directory is not created.
    """
    explicit = os.environ.get("REGIONTRACK_CACHE")
    if explicit:
        return pathlib.Path(explicit).expanduser()
    xdg_cache_home = os.environ.get("XDG_CACHE_HOME")
    if xdg_cache_home:
        return pathlib.Path(xdg_cache_home).expanduser() / "regiontrack"
    try:
        return pathlib.Path.home() / ".cache" / "regiontrack"
    except (RuntimeError, KeyError):
        raise EnvironmentProblem("no folder for the compiled-C cache: HOME is not set; set HOME or "
                                 "REGIONTRACK_CACHE (or pass --cache-dir)") from None


# --------------------------------------------------------------------------
# Source generation
# --------------------------------------------------------------------------

def generate_source(functions: Sequence[casadi.Function] | casadi.Function,
                    name: str, *, options: dict | None = None) -> str:
    """Generate one C file that contains all ``functions``.

    Parameters
    ----------
    functions : sequence of casadi.Function, or one casadi.Function
        Functions to generate; their names must be distinct.
    name : str
        Name of the generated file without extension, also used as the prefix
        of its internal symbols.  Must be a C identifier.
    options : dict, optional
        Options for :class:`casadi.CodeGenerator`, passed through unchanged,
        e.g. ``{"with_header": True}`` or ``{"casadi_real": "float"}``.

    Returns
    -------
    str
        The C source text.
    """
    function_list = _as_function_list(functions)
    _check_library_name(name)
    generator = casadi.CodeGenerator(name, dict(options or {}))
    for function in function_list:
        generator.add(function)
    return generator.dump()


def _as_function_list(functions) -> list[casadi.Function]:
    """Return ``functions`` as a non-empty list with distinct names."""
    if isinstance(functions, casadi.Function):
        functions = [functions]
    function_list = list(functions)
    if not function_list:
        raise ValueError("need at least one casadi.Function to generate")
    names = [function.name() for function in function_list]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ValueError(f"function names must be distinct, repeated: {duplicates}")
    return function_list


def _check_library_name(name: str) -> None:
    """Raise ValueError unless ``name`` can be a file name and a C prefix."""
    if not _C_IDENTIFIER.match(name):
        raise ValueError(
            f"library name {name!r} must be a C identifier "
            "(letters, digits and underscores, not starting with a digit)")


# --------------------------------------------------------------------------
# Compiler discovery
# --------------------------------------------------------------------------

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


# --------------------------------------------------------------------------
# Cache key and files
# --------------------------------------------------------------------------

def cache_key(source: str, compiler_command: Sequence[str], version: str,
              flags: Sequence[str], extra: Mapping | None = None) -> str:
    """Return the sha256 hex digest identifying one compiled library.

    Parameters
    ----------
    source : str
        Generated C source.
    compiler_command : sequence of str
        Compiler command as returned by :func:`find_compiler`.
    version : str
        First line of the compiler's ``--version`` output.
    flags : sequence of str
        Compiler flags.
    extra : mapping, optional
        Further ingredients (the cold file and its flags, hand-written C
        sources); absent for a one-file library, whose key is unchanged.

    Returns
    -------
    str
        64 hexadecimal characters.
    """
    ingredients = {
        "cache_format": CACHE_FORMAT_VERSION,
        "casadi": casadi.CasadiMeta.version(),
        "compiler": list(compiler_command),
        "compiler_version": version,
        "flags": list(flags),
        "source": source,
    }
    if extra:
        ingredients["extra"] = dict(extra)
    encoded = json.dumps(ingredients, sort_keys=True).encode("utf-8")
    return hashlib.sha256(encoded).hexdigest()


def file_sha256(path: pathlib.Path) -> str:
    """Return the sha256 hex digest of the bytes in ``path``."""
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _remove_quietly(path: pathlib.Path) -> None:
    """Delete ``path`` if it exists, ignoring errors."""
    try:
        path.unlink()
    except OSError:
        pass


def _checksum_path(entry_dir: pathlib.Path, name: str) -> pathlib.Path:
    """Return the checksum record of an entry."""
    return entry_dir / f"{name}.so.sha256"


def read_checksum_record(record_path: pathlib.Path) -> tuple[str, str] | None:
    """Return ``(sha256, library file name)`` from a checksum record.

    Returns None if the record is missing or malformed.
    """
    try:
        text = record_path.read_text(encoding="utf-8")
    except OSError:
        return None
    parts = text.split()
    if len(parts) != 2 or not re.fullmatch(r"[0-9a-f]{64}", parts[0]):
        return None
    digest, library_name = parts
    if os.path.basename(library_name) != library_name:
        return None
    return digest, library_name


def write_checksum_record(record_path: pathlib.Path,
                          library_path: pathlib.Path) -> str:
    """Record the checksum of ``library_path`` (in ``sha256sum`` format).

    Returns
    -------
    str
        The recorded sha256 hex digest.
    """
    digest = file_sha256(library_path)
    write_text_atomically(record_path, f"{digest}  {library_path.name}\n")
    return digest


# --------------------------------------------------------------------------
# Compiling and loading
# --------------------------------------------------------------------------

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


def load_functions(library_path: pathlib.Path, name: str | Sequence[str],
                   function_names: Sequence[str]) -> dict[str, casadi.Function]:
    """Load ``function_names`` from a compiled library.

    Parameters
    ----------
    library_path : pathlib.Path
        Shared library built from :func:`generate_source` output.
    name : str or sequence of str
        Library name given to :func:`generate_source` (the symbol prefix), or
        the names of each generated file of a library built from several.
    function_names : sequence of str
        Functions to load.

    Returns
    -------
    dict of str to casadi.Function

    Raises
    ------
    RuntimeError
        If the dynamic loader or CasADi cannot load the library.
    ValueError
        If the library was built with scalar types CasADi cannot call.
    """
    _paths_loaded_in_this_process.add(str(library_path))
    functions = {fname: casadi.external(fname, str(library_path))
                 for fname in function_names}
    for prefix in ([name] if isinstance(name, str) else name):
        check_scalar_types(library_path, prefix)
    return functions


def check_scalar_types(library_path: pathlib.Path, name: str) -> None:
    """Raise ValueError unless the library uses double and 64-bit integers.

    :func:`casadi.external` does not check this itself: a library generated
    with ``casadi_real='float'`` loads without complaint and returns garbage.
    """
    expected = {"casadi_real": ctypes.sizeof(ctypes.c_double),
                "casadi_int": ctypes.sizeof(ctypes.c_longlong)}
    library = ctypes.CDLL(str(library_path))
    try:
        for type_name, expected_size in expected.items():
            probe = getattr(library, f"{name}_{type_name}_size", None)
            if probe is None:
                continue
            probe.restype = ctypes.c_int
            actual_size = probe()
            if actual_size != expected_size:
                raise ValueError(
                    f"{library_path} uses a {actual_size}-byte {type_name}, "
                    f"but casadi.external needs {expected_size} bytes; "
                    f"generate with the default {type_name} to load it "
                    "from Python")
    finally:
        _release_ctypes_handle(library)


def _release_ctypes_handle(library: ctypes.CDLL) -> None:
    """Drop the reference ctypes holds on a library (ctypes never does).

    Otherwise the library would stay mapped for the life of the process even
    after every CasADi function using it is gone.
    """
    import _ctypes

    close = getattr(_ctypes, "dlclose", None) or getattr(_ctypes, "FreeLibrary", None)
    if close is not None:
        close(library._handle)


class CacheLookup(NamedTuple):
    """What :func:`look_up_cached_library` found in a cache entry.

    Attributes
    ----------
    functions : dict of str to casadi.Function, or None
        The loaded functions, or None if the entry must be (re)built.
    library_path : pathlib.Path or None
        The library that was loaded, or the corrupt library to be replaced,
        or None if the entry holds no library.
    """

    functions: dict[str, casadi.Function] | None
    library_path: pathlib.Path | None


def look_up_cached_library(entry_dir: pathlib.Path, name: str,
                           function_names: Sequence[str],
                           prefixes: Sequence[str] | None = None) -> CacheLookup:
    """Load the library of a cache entry if its checksum matches.

    The bytes are checked before the library reaches the dynamic loader:
    loading a truncated library can crash the process instead of raising.
    Every problem is logged as a warning and reported as a miss.
    """
    record_path = _checksum_path(entry_dir, name)
    record = read_checksum_record(record_path)
    if record is None:
        if (entry_dir / f"{name}.so").exists():
            logger.warning("cached library in %s has no valid checksum record "
                           "%s; rebuilding", entry_dir, record_path.name)
        return CacheLookup(None, None)
    recorded_digest, library_name = record
    library_path = entry_dir / library_name
    try:
        actual_digest = file_sha256(library_path)
    except OSError as error:
        logger.warning("cached library %s is unreadable (%s); rebuilding",
                       library_path, error)
        return CacheLookup(None, None)
    if actual_digest != recorded_digest:
        logger.warning("cached library %s does not match its checksum "
                       "(expected %s..., found %s...); rebuilding", library_path,
                       recorded_digest[:16], actual_digest[:16])
        return CacheLookup(None, library_path)
    try:
        functions = load_functions(library_path, prefixes or name, function_names)
    except RuntimeError as error:
        logger.warning("cached library %s failed to load (%s); rebuilding",
                       library_path, _first_line(str(error)))
        return CacheLookup(None, library_path)
    return CacheLookup(functions, library_path)


def _first_line(text: str) -> str:
    """Return the first non-empty line of ``text``."""
    return next((line.strip() for line in text.splitlines() if line.strip()), "")


def _fresh_library_path(entry_dir: pathlib.Path, name: str) -> pathlib.Path:
    """Return a library path nobody can have loaded yet.

    The first build of an entry goes to ``<name>.so``; every rebuild gets a new
    random suffix, so the dynamic loader cannot confuse it with a stale
    handle, and concurrent rebuilds cannot overwrite each other.
    """
    conventional = entry_dir / f"{name}.so"
    if (not conventional.exists()
            and str(conventional) not in _paths_loaded_in_this_process):
        return conventional
    while True:
        candidate = entry_dir / f"{name}-{secrets.token_hex(4)}.so"
        if not candidate.exists():
            return candidate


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
        Functions to compile (the hot ones, with ``flags``); their names must
        be distinct.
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
        Functions that run rarely (e.g. the outputs evaluated once per
        sample): generated into a second file ``<name>_cold.c`` compiled with
        ``cold_flags``, in parallel with the first.
    cold_flags : sequence of str, default ("-O1",)
        Compiler flags of the cold file.
    c_sources : mapping of file name to text, optional
        Hand-written C files (and the headers they include) built into the
        same library with ``flags``; they may call the generated functions.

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
        For invalid names, or a library CasADi cannot call (e.g. built with
        ``casadi_real='float'``).

    Notes
    -----
    A corrupt cache entry (missing or mismatched checksum, or a library the
    loader rejects) is rebuilt with a warning.  Two processes building the same
    entry at once both succeed; each loads a complete library.  Without
    ``cold_functions`` and ``c_sources`` the library is one file compiled in
    one command, exactly as before they existed.
    """
    function_list = _as_function_list(functions)
    cold_list = _as_function_list(cold_functions) if len(cold_functions) else []
    function_names = [function.name() for function in function_list + cold_list]
    _as_function_list(function_list + cold_list)       # names distinct across both files
    flags = [str(flag) for flag in flags]
    cold_flags = [str(flag) for flag in cold_flags]
    c_sources = dict(c_sources or {})
    cold_name = f"{name}_cold"

    start = time.perf_counter()
    source = generate_source(function_list, name,
                             options=dict(codegen_options or {}))
    cold_source = (generate_source(cold_list, cold_name, options=dict(codegen_options or {}))
                   if cold_list else None)
    generate_seconds = time.perf_counter() - start

    compiler_command = find_compiler(compiler)
    extra: dict[str, Any] = {}
    if cold_source is not None:
        extra.update(cold_source=cold_source, cold_flags=cold_flags)
    if c_sources:
        extra["c_sources"] = c_sources
    key = cache_key(source, compiler_command, compiler_version(compiler_command),
                    flags, extra)
    root = pathlib.Path(cache_dir) if cache_dir is not None else default_cache_dir()
    entry_dir = root.expanduser().resolve() / f"{name}-{key[:16]}"
    entry_dir.mkdir(parents=True, exist_ok=True)
    source_path = entry_dir / f"{name}.c"
    prefixes = [name] + ([cold_name] if cold_source is not None else [])

    start = time.perf_counter()
    cached = look_up_cached_library(entry_dir, name, function_names, prefixes)
    if cached.functions is not None and cached.library_path is not None:
        _touch(entry_dir)   # last use, for `regiontrack cache prune --older-than`
        return CompiledLibrary(
            name=name, path=cached.library_path, source_path=source_path,
            functions=cached.functions, cache_hit=True,
            generate_seconds=generate_seconds, compile_seconds=0.0,
            load_seconds=time.perf_counter() - start, key=key)
    corrupt_library = cached.library_path

    start = time.perf_counter()
    write_text_atomically(source_path, source)
    library_path = _fresh_library_path(entry_dir, name)
    unit_seconds: dict[str, float] = {}
    if cold_source is None and not c_sources:
        compile_shared_library(compiler_command, flags, source_path, library_path)
    else:
        units = [(source_path, flags)]
        if cold_source is not None:
            cold_path = entry_dir / f"{cold_name}.c"
            write_text_atomically(cold_path, cold_source)
            units.append((cold_path, cold_flags))
        for file_name, text in c_sources.items():
            if os.path.basename(file_name) != file_name:
                raise ValueError(f"c_sources: {file_name!r} must be a plain file name")
            write_text_atomically(entry_dir / file_name, text)
            if file_name.endswith(".c"):
                units.append((entry_dir / file_name, flags))
        unit_seconds = compile_and_link(compiler_command, units, library_path)
    write_checksum_record(_checksum_path(entry_dir, name), library_path)
    compile_seconds = time.perf_counter() - start
    if corrupt_library is not None and corrupt_library != library_path:
        _remove_quietly(corrupt_library)
    remove_orphans(entry_dir, name)

    start = time.perf_counter()
    loaded = load_functions(library_path, prefixes, function_names)
    load_seconds = time.perf_counter() - start
    logger.debug("compiled %s in %.3f s (generate %.3f s, load %.3f s)",
                 library_path, compile_seconds, generate_seconds, load_seconds)
    return CompiledLibrary(
        name=name, path=library_path, source_path=source_path, functions=loaded,
        cache_hit=False, generate_seconds=generate_seconds,
        compile_seconds=compile_seconds, load_seconds=load_seconds, key=key,
        unit_seconds=unit_seconds)


# --------------------------------------------------------------------------
# Cache housekeeping: orphans, info, prune
# --------------------------------------------------------------------------

#: a temporary file of a compile this old is a leftover of a killed process (s)
STALE_TEMPORARY_SECONDS = 3600.0


def _touch(path: pathlib.Path) -> None:
    try:
        os.utime(path)
    except OSError:
        pass


def remove_orphans(entry_dir: pathlib.Path, name: str) -> list[pathlib.Path]:
    """Remove libraries of an entry that its checksum record no longer names (left by rebuilds)
    and compile temporaries older than :data:`STALE_TEMPORARY_SECONDS`; returns what went.

    A library another process still has loaded stays mapped after the unlink (POSIX), and
    one loaded by this process is kept.
    """
    record = read_checksum_record(_checksum_path(entry_dir, name))
    current = record[1] if record else None
    removed = []
    now = time.time()
    for path in entry_dir.iterdir():
        try:
            age = now - path.stat().st_mtime
        except OSError:
            continue
        # a library younger than a minute may be another process's rebuild about to be recorded
        orphan = (path.suffix == ".so" and current is not None and path.name != current and age > 60.0
                  and str(path) not in _paths_loaded_in_this_process)
        if orphan or (path.name.endswith(".tmp") and age > STALE_TEMPORARY_SECONDS):
            _remove_quietly(path)
            removed.append(path)
    return removed


def _entries(root: pathlib.Path) -> list[pathlib.Path]:
    if not root.is_dir():
        return []
    return sorted(p for p in root.iterdir() if p.is_dir() and re.fullmatch(r".+-[0-9a-f]{16}", p.name))


def _size(path: pathlib.Path) -> int:
    total = 0
    for item in path.rglob("*"):
        try:
            total += item.stat().st_size if item.is_file() else 0
        except OSError:
            pass
    return total


def cache_info(cache_dir: str | os.PathLike | None = None) -> dict:
    """Where the cache is, its entries, their total size and ages (s since last use)."""
    root = (pathlib.Path(cache_dir) if cache_dir is not None else default_cache_dir()).expanduser()
    entries = _entries(root)
    now = time.time()
    ages = [now - e.stat().st_mtime for e in entries]
    orphans = 0
    for entry in entries:
        name = entry.name.rsplit("-", 1)[0]
        record = read_checksum_record(_checksum_path(entry, name))
        orphans += sum(1 for p in entry.glob("*.so") if record is None or p.name != record[1])
        orphans += sum(1 for p in entry.glob(".*.tmp"))
    return {"path": str(root), "entries": len(entries), "bytes": sum(_size(e) for e in entries),
            "orphans": orphans, "oldest_s": max(ages) if ages else None,
            "newest_s": min(ages) if ages else None}


def prune_cache(cache_dir: str | os.PathLike | None = None, *, older_than_days: float | None = None,
                everything: bool = False) -> dict:
    """Remove orphans from every entry, and whole entries unused for ``older_than_days`` (or all,
    with ``everything``).  Returns counts of what went and the bytes freed."""
    root = (pathlib.Path(cache_dir) if cache_dir is not None else default_cache_dir()).expanduser()
    removed_entries = removed_files = freed = 0
    now = time.time()
    for entry in _entries(root):
        age_days = (now - entry.stat().st_mtime) / 86400.0
        if everything or (older_than_days is not None and age_days > older_than_days):
            freed += _size(entry)
            shutil.rmtree(entry, ignore_errors=True)
            removed_entries += 1
            continue
        for _ in remove_orphans(entry, entry.name.rsplit("-", 1)[0]):
            removed_files += 1
    if root.is_dir():   # temporaries of killed compiles at the top level
        for path in root.glob(".*.tmp"):
            _remove_quietly(path)
            removed_files += 1
    return {"path": str(root), "entries_removed": removed_entries, "files_removed": removed_files,
            "bytes_freed": freed}
