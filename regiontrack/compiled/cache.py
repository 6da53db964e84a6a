"""The content-hashed cache of compiled libraries: location, key, checksum records, lookup,
and housekeeping (orphans, ``regiontrack cache info`` / ``prune``).

The layout of an entry is described in :mod:`regiontrack.compiled`.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import pathlib
import re
import secrets
import shutil
import time
from collections.abc import Mapping, Sequence
from typing import NamedTuple

import casadi

from ..atomic import write_text_atomically
from .compiler import EnvironmentProblem
from .loading import _paths_loaded_in_this_process, load_functions

__all__ = ["CACHE_FORMAT_VERSION", "STALE_TEMPORARY_SECONDS", "CacheLookup", "cache_info", "cache_key",
           "default_cache_dir", "entry_folder", "file_sha256", "look_up_cached_library", "prune_cache",
           "read_checksum_record", "remove_orphans", "write_checksum_record", "write_entry_files"]

logger = logging.getLogger(__name__)

#: Bumped whenever the cache layout or the compile command changes.
CACHE_FORMAT_VERSION = 1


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


def entry_folder(cache_dir: str | os.PathLike | None, name: str, key: str) -> pathlib.Path:
    """The cache entry of a build (created if missing): ``<cache root>/<name>-<key[:16]>``, the
    root ``cache_dir`` or :func:`default_cache_dir`."""
    root = pathlib.Path(cache_dir) if cache_dir is not None else default_cache_dir()
    entry_dir = root.expanduser().resolve() / f"{name}-{key[:16]}"
    entry_dir.mkdir(parents=True, exist_ok=True)
    return entry_dir


def write_entry_files(entry_dir: pathlib.Path, files: Mapping[str, str], argument: str) -> list[pathlib.Path]:
    """Write hand-written sources (``{file name: text}``) into a cache entry; returns the ``.c``
    files among them, in order.  ``argument`` names where they came from in the error for a
    name that is not a plain file name."""
    c_files = []
    for file_name, text in files.items():
        if os.path.basename(file_name) != file_name:
            raise ValueError(f"{argument}: {file_name!r} must be a plain file name")
        write_text_atomically(entry_dir / file_name, text)
        if file_name.endswith(".c"):
            c_files.append(entry_dir / file_name)
    return c_files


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
# Looking up an entry
# --------------------------------------------------------------------------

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
