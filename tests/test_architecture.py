"""docs/architecture.md names real code: every `file:function` of its paper-equation table exists,
the table covers eqs. (1)-(22), and every file of its package table is in the tree."""

from __future__ import annotations

import ast
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / "docs" / "architecture.md"


def _section(title: str) -> str:
    text = DOC.read_text()
    start = text.index(f"## {title}")
    end = text.find("\n## ", start + 1)
    return text[start:end if end > 0 else None]


def _definitions(path: Path) -> set[str]:
    """Names defined in a module: top-level functions and classes, and Class.method."""
    names: set[str] = set()
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            names.add(node.name)
        if isinstance(node, ast.ClassDef):
            names.update(f"{node.name}.{item.name}" for item in node.body if isinstance(item, ast.FunctionDef))
    return names


def _equation_rows() -> dict[str, str]:
    rows = {}
    for line in _section("Paper equation -> code").splitlines():
        match = re.match(r"\| \(([\d\-()]+)\) \|", line)
        if match:
            rows[match.group(1)] = line
    return rows


def test_equation_table_covers_eqs_1_to_22():
    covered: set[int] = set()
    for label in _equation_rows():
        numbers = [int(n) for n in re.findall(r"\d+", label)]
        covered.update(range(numbers[0], numbers[-1] + 1))
    assert covered == set(range(1, 23)), sorted(set(range(1, 23)) - covered)


def test_every_listed_file_function_exists():
    references = re.findall(r"`(regiontrack/[\w/]+\.py):([\w.]+)`", _section("Paper equation -> code"))
    assert len(references) >= 30
    missing = []
    for relative, name in references:
        path = REPO / relative
        if not path.is_file() or name not in _definitions(path):
            missing.append(f"{relative}:{name}")
    assert missing == [], missing
    # rows that name no function say so in words (eqs. 14 and 21 are steps of the proof)
    for label, row in _equation_rows().items():
        assert "regiontrack/" in row or "not computed" in row, label


def test_package_table_names_existing_files():
    table = "\n".join(line for line in _section("Packages and modules").splitlines() if line.startswith("|"))
    paths = re.findall(r"`((?:regiontrack|benchmarks)/[\w/.]*)`", table)
    assert len(paths) >= 25
    for relative in paths:
        assert (REPO / relative).exists(), relative
    for short in re.findall(r", `(\w+\.py)`", table):       # "`regiontrack/damping.py`, `sliding_mode.py`"
        assert (REPO / "regiontrack" / short).exists(), short
    export = _section("Packages and modules").split("`regiontrack/export/`:", 1)[1].split("\n\n")[0]
    for short in re.findall(r"`(\w+\.py)`", export):
        assert (REPO / "regiontrack" / "export" / short).exists(), short
