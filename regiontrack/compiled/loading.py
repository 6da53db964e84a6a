"""Loading compiled functions with :func:`casadi.external`, and checking the library's scalar types."""

from __future__ import annotations

import ctypes
import pathlib
from collections.abc import Sequence

import casadi

__all__ = ["check_scalar_types", "load_functions"]

# Shared libraries this process has handed to the dynamic loader.  A rebuilt
# library must not be written to one of these paths, or dlopen would return the
# stale handle instead of the new code.
_paths_loaded_in_this_process: set[str] = set()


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
