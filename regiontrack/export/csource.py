"""C post-processing of CasADi's generated code, and C text helpers for the export's documents.

CasADi's :class:`casadi.CodeGenerator` writes the source; this module makes it strict C99
(``-Wall -Wextra -Werror -pedantic``), optionally all single precision, and reads the work
sizes out of it.
"""

from __future__ import annotations

import math
import os
import re
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from .errors import EmbeddedExportError

__all__ = ["PRECISIONS", "MATH_FUNCTIONS", "generate_c", "to_single_precision", "silence_unused_parameters",
           "work_sizes", "c_real", "c_list", "c_matrix", "c_comment", "c_string", "check_choice"]

PRECISIONS = ("double", "float")

#: C math functions renamed to their float versions in a float build.
MATH_FUNCTIONS = (
    "sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh", "asinh", "acosh",
    "atanh", "exp", "expm1", "log", "log1p", "log10", "log2", "pow", "sqrt", "cbrt", "hypot", "fabs",
    "fmax", "fmin", "fmod", "floor", "ceil", "round", "trunc", "erf", "erfc", "copysign", "remainder",
)

_FLOAT_LITERAL = re.compile(
    r"(?<![\w.])((?:\d+\.\d*|\.\d+)(?:[eE][+-]?\d+)?|\d+[eE][+-]?\d+)(?![\w.])")
_MATH_CALL = re.compile(r"\b(" + "|".join(MATH_FUNCTIONS) + r")\s*\(")
_FUNCTION_HEAD = re.compile(r"^(?P<head>[A-Za-z_][^;()]*?\b(?P<name>\w+))\((?P<params>[^()]*)\)\s*\{\s*$")


def check_choice(what: str, value: str, allowed: Sequence[str]) -> None:
    """ValueError naming ``what`` unless ``value`` is one of ``allowed``."""
    if value not in allowed:
        raise ValueError(f"{what} must be one of {', '.join(allowed)}, got {value!r}")


def to_single_precision(source: str) -> str:
    """Rewrite generated C so that it does all arithmetic in float.

    Calls of C math functions become their ``f`` versions (``sin`` -> ``sinf``,
    ``fmax`` -> ``fmaxf``, ...), and floating literals get an ``f`` suffix
    (``2.`` -> ``2.f``), so no operand is promoted to double.  Identifiers such
    as ``casadi_fabs`` or ``a012`` are left alone.
    """
    lines = []
    for line in source.splitlines(keepends=True):
        stripped = line.lstrip()
        if stripped.startswith(("#include", "/*", "*", "//")):
            lines.append(line)
            continue
        line = _MATH_CALL.sub(lambda m: f"{m.group(1)}f(", line)
        line = _FLOAT_LITERAL.sub(lambda m: m.group(1) + "f", line)
        lines.append(line)
    return "".join(lines)


def _unused_parameters(params: str, body: str) -> list[str]:
    unused = []
    for param in params.split(","):
        words = re.findall(r"\w+", param)
        if not words or words == ["void"]:
            continue
        name = words[-1]
        if not re.search(rf"\b{re.escape(name)}\b", body):
            unused.append(name)
    return unused


def silence_unused_parameters(source: str) -> str:
    """Insert ``(void)name;`` for the parameters a generated function does not use.

    CasADi's generated functions take ``iw``, ``w`` and ``mem`` whether or not
    they need them, which ``-Wextra -Werror`` rejects.
    """
    lines = source.splitlines(keepends=True)
    out: list[str] = []
    for i, line in enumerate(lines):
        out.append(line)
        match = _FUNCTION_HEAD.match(line.rstrip("\n"))
        if match is None or line.startswith((" ", "\t")):
            continue
        end = i + 1
        while end < len(lines) and lines[end].rstrip("\n") != "}":
            end += 1
        unused = _unused_parameters(match.group("params"), "".join(lines[i + 1:end]))
        if unused:
            out.append("  " + " ".join(f"(void){name};" for name in unused) + "\n")
    return "".join(out)


def work_sizes(source: str, name: str) -> dict[str, int]:
    """sz_arg, sz_res, sz_iw, sz_w as the generated ``<name>_work`` function returns them."""
    match = re.search(rf"int {re.escape(name)}_work\(casadi_int \*sz_arg.*?\{{(.*?)\n\}}", source, re.S)
    if match is None:
        raise EmbeddedExportError(f"generated code has no {name}_work function")
    sizes = {}
    for key in ("sz_arg", "sz_res", "sz_iw", "sz_w"):
        found = re.search(rf"if \({key}\) \*{key} = (\d+);", match.group(1))
        if found is None:
            raise EmbeddedExportError(f"cannot read {key} from {name}_work")
        sizes[key] = int(found.group(1))
    return sizes


def generate_c(function: ca.Function, precision: str = "double") -> tuple[str, str, dict[str, int]]:
    """C source, header and work sizes of one function, post-processed for strict C99.

    The file name and the C symbol are both ``function.name()``.
    """
    check_choice("precision", precision, PRECISIONS)
    name = function.name()
    options: dict[str, Any] = {"with_header": True, "casadi_int": "int",
                               "casadi_real": "float" if precision == "float" else "double"}
    generator = ca.CodeGenerator(name, options)
    generator.add(function)
    with tempfile.TemporaryDirectory(prefix="rt_export_") as tmp:
        generator.generate(tmp + os.sep)
        source = Path(tmp, f"{name}.c").read_text()
        header = Path(tmp, f"{name}.h").read_text()
    source = silence_unused_parameters(source)
    if precision == "float":
        source = to_single_precision(source)
        header = to_single_precision(header)
    guard = f"{name.upper()}_H"
    banner = (f"/* {name}.h - generated by CasADi {ca.CasadiMeta.version()} through regiontrack.export; "
              f"{precision} precision. */\n")
    header = f"{banner}#ifndef {guard}\n#define {guard}\n\n{header.rstrip()}\n\n#endif /* {guard} */\n"
    return source, header, work_sizes(source, name)


# ----------------------------------------------------------------------------- C text
def c_real(value: float, precision: str) -> str:
    """A finite number as a C literal that round-trips (``f`` suffix in float)."""
    value = float(value)
    if not math.isfinite(value):
        raise EmbeddedExportError(f"cannot write the non-finite value {value} into C code")
    text = repr(value)
    if "e" not in text and "." not in text:
        text += ".0"
    return text + ("f" if precision == "float" else "")


def c_list(values, precision: str, per_line: int = 6, indent: str = "    ") -> str:
    """Comma-separated C literals, ``per_line`` to a line (a lone 0 for no values)."""
    items = [c_real(v, precision) for v in np.ravel(values)]
    if not items:
        return c_real(0.0, precision)
    rows = [", ".join(items[i:i + per_line]) for i in range(0, len(items), per_line)]
    return (",\n" + indent).join(rows)


def c_matrix(matrix, precision: str, width: int) -> str:
    """A C initializer ``{ {..}, .. }`` of the rows of ``matrix``, each padded with zeros to ``width``."""
    matrix = np.asarray(matrix, dtype=float).reshape(len(matrix), -1)
    rows = []
    for row in matrix:
        values = list(row) if row.size else []
        values += [0.0] * (width - len(values))
        rows.append("    { " + ", ".join(c_real(v, precision) for v in values) + " }")
    return "{\n" + ",\n".join(rows) + "\n}"


def c_comment(text: str) -> str:
    """``text`` safe inside a C block comment: printable ASCII only, no ``*/`` or ``/*``."""
    text = "".join(ch if " " <= ch <= "~" else f"\\u{ord(ch):04x}" for ch in str(text))
    return text.replace("*/", "* /").replace("/*", "/ *")


def c_string(text: str) -> str:
    """``text`` as a C string literal (printable ASCII; everything else as octal escapes)."""
    out = []
    for byte in str(text).encode("utf-8"):
        ch = chr(byte)
        out.append("\\" + ch if ch in '"\\' else ch if 32 <= byte < 127 and ch != "?" else f"\\{byte:03o}")
    return '"' + "".join(out) + '"'
