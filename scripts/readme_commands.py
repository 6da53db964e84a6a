"""The commands the README shows, extracted from README.md, so that what runs them follows the README.

``python scripts/readme_commands.py [README.md]`` prints them, one per line: every command of every
```` ```sh ```` block (comments and continuation lines removed), then those of plain ```` ``` ````
blocks whose lines start with ``regiontrack``; the Python snippets (```` ```python ```` blocks) come
from :func:`python_snippets`. Used by tests/test_readme.py (the fast verbatim run in the suite) and
scripts/readme_verbatim.sh (the whole run from a fresh clone, as CI would do it).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

FENCE = re.compile(r"^```([A-Za-z]*)[ \t]*\n(.*?)^```[ \t]*$", re.M | re.S)


def _blocks(text: str) -> list[tuple[str, str]]:
    """(language, body) of every fenced block, in order."""
    return [(m.group(1).lower(), m.group(2)) for m in FENCE.finditer(text)]


def _commands(body: str) -> list[str]:
    """The command lines of a shell block: '#' comments (outside quotes) and blank lines dropped."""
    out = []
    for line in body.replace("\\\n", " ").splitlines():
        command = _strip_comment(line).strip()
        if command:
            out.append(command)
    return out


def _strip_comment(line: str) -> str:
    quote = None
    for i, ch in enumerate(line):
        if quote:
            quote = None if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch == "#" and (i == 0 or line[i - 1].isspace()):
            return line[:i]
    return line


def shell_commands(text: str) -> list[str]:
    """Every command of the ```sh blocks, in README order."""
    return [c for lang, body in _blocks(text) if lang in ("sh", "bash", "shell") for c in _commands(body)]


def plain_commands(text: str) -> list[str]:
    """Commands of plain ``` blocks whose lines are regiontrack commands (e.g. the fleet section)."""
    return [c for lang, body in _blocks(text) if lang == "" for c in _commands(body) if c.startswith("regiontrack ")]


def python_snippets(text: str) -> list[str]:
    """The bodies of the ```python blocks."""
    return [body for lang, body in _blocks(text) if lang in ("python", "py")]


def makefile_recipe(makefile: str, target: str) -> list[str]:
    """The recipe lines of ``target`` (tab-indented), with ``$(VENV)/bin/`` dropped (the venv is on PATH)."""
    lines = makefile.splitlines()
    start = next(i for i, line in enumerate(lines) if re.match(rf"^{re.escape(target)}\s*:", line))
    recipe = []
    for line in lines[start + 1:]:
        if not line.startswith("\t"):
            break
        recipe.append(line.strip().replace("$(VENV)/bin/", ""))
    return recipe


if __name__ == "__main__":
    readme = Path(sys.argv[1] if len(sys.argv) > 1 else "README.md").read_text()
    for command in shell_commands(readme) + plain_commands(readme):
        print(command)
