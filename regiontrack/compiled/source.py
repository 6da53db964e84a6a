"""Generating one C file from CasADi functions (:class:`casadi.CodeGenerator`)."""

from __future__ import annotations

import re
from collections.abc import Sequence

import casadi

__all__ = ["generate_source"]

_C_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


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
