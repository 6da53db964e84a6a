"""No module over 500 lines and no function over 80 lines in regiontrack/, benchmarks/ and scripts/
(issue 10; templates are data, not code, and are not counted).

Today's offenders are listed in ALLOWLIST, each with the issue that owns its split.  The list only
shrinks: an entry that no longer offends fails the test too, so whoever splits a module or a function
deletes its entry in the same commit.  docs/architecture.md states the limits.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
FOLDERS = ("regiontrack", "benchmarks", "scripts")
MODULE_LINES = 500
FUNCTION_LINES = 80

#: "path" (a module over MODULE_LINES) or "path:Qualified.name" (a function over FUNCTION_LINES),
#: each with its owner; delete an entry once it is split
ALLOWLIST: set[str] = set()


def _modules() -> Iterator[Path]:
    for folder in FOLDERS:
        for path in sorted((REPO / folder).rglob("*.py")):
            if "templates" not in path.relative_to(REPO).parts:
                yield path


def _functions(node: ast.AST, prefix: str = "") -> Iterator[tuple[str, int]]:
    """(qualified name, lines from ``def`` to the last line) of every function, nested ones too."""
    for child in ast.iter_child_nodes(node):
        if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
            name = prefix + child.name
            yield name, (child.end_lineno or child.lineno) - child.lineno + 1
            yield from _functions(child, name + ".")
        elif isinstance(child, ast.ClassDef):
            yield from _functions(child, prefix + child.name + ".")
        else:
            yield from _functions(child, prefix)


def _sizes() -> dict[str, tuple[int, int]]:
    """Every module and function of the walked folders -> (its lines, its limit)."""
    sizes = {}
    for path in _modules():
        relative = path.relative_to(REPO).as_posix()
        text = path.read_text()
        sizes[relative] = (len(text.splitlines()), MODULE_LINES)
        for name, lines in _functions(ast.parse(text, filename=relative)):
            sizes[f"{relative}:{name}"] = (lines, FUNCTION_LINES)
    return sizes


def test_no_module_or_function_over_the_limit():
    too_long = [f"{name}: {lines} lines (limit {limit})" for name, (lines, limit) in _sizes().items()
                if lines > limit and name not in ALLOWLIST]
    assert too_long == [], ("split these by concept (or, for another issue's file, add it to ALLOWLIST with "
                            f"its owner): {too_long}")


def test_allowlist_only_shrinks():
    sizes = _sizes()
    gone = sorted(name for name in ALLOWLIST if name not in sizes)
    fixed = sorted(f"{name}: {sizes[name][0]} lines" for name in ALLOWLIST
                   if name in sizes and sizes[name][0] <= sizes[name][1])
    assert gone == [] and fixed == [], ("delete these entries from ALLOWLIST in tests/test_code_size.py: "
                                        f"no longer in the tree {gone}; now within the limit {fixed}")


def test_the_walk_sees_what_it_must():
    """The walk is not vacuous: it finds this repository's known long function and a nested function."""
    sizes = _sizes()
    assert len([n for n in sizes if ":" not in n]) > 50
    assert any("." in n.partition(":")[2] for n in sizes)          # module:Class.method, module:outer.inner
    lines, limit = sizes["regiontrack/controller.py:time_derivative"]
    assert 3 <= lines <= limit
