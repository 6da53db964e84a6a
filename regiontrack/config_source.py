"""Reading a config file: bytes -> UTF-8 text -> YAML -> a bounded plain structure.

Everything that can go wrong before the schema sees the data is reported here
as one (key path, reason) problem, never a traceback: a file that is not UTF-8,
YAML syntax, a key given twice, nesting deeper than :data:`MAX_DEPTH`, anchors
and aliases that expand a small file into more than :data:`MAX_NODES` values.
Numbers follow YAML 1.2 (``1e-3`` is a float; PyYAML's YAML 1.1 reads it as a
string).
"""

from __future__ import annotations

import re
from pathlib import Path

import yaml

__all__ = ["MAX_DEPTH", "MAX_NODES", "MAX_FILE_BYTES", "SourceError", "read_yaml", "check_size"]

#: deepest nesting of lists and mappings accepted (the schema's own is about 8)
MAX_DEPTH = 40
#: most values (scalars, lists, mappings) after anchors and aliases are expanded
MAX_NODES = 200_000
#: largest config file read
MAX_FILE_BYTES = 10 * 2**20


class SourceError(ValueError):
    """The file cannot be read as a config document; the message says why."""


class _Loader(yaml.SafeLoader):
    """SafeLoader with YAML 1.2 floats that rejects a key given twice in one mapping."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            try:
                duplicate = key in seen
            except TypeError:   # an unhashable key (a list or mapping as a key)
                raise yaml.constructor.ConstructorError(
                    None, None, f"a key must be a plain value, not {type(key).__name__} "
                    f"(line {key_node.start_mark.line + 1})", key_node.start_mark) from None
            if duplicate:
                raise yaml.constructor.ConstructorError(
                    None, None, f"the key {key!r} is given twice (line {key_node.start_mark.line + 1})",
                    key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


# YAML 1.2 core schema floats: 1e-3, 1E5, .5, 1.0 (YAML 1.1 needs a dot and a sign in the exponent)
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?(?:[eE][-+]?[0-9]+)?|\.[0-9_]+(?:[eE][-+]?[0-9]+)?)$"
               r"|^[-+]?\.(?:inf|Inf|INF)$|^\.(?:nan|NaN|NAN)$"),
    list("-+0123456789."))


def _depth_and_size(root) -> tuple[int, int]:
    """(nesting depth, expanded node count) of a loaded structure, without recursion.

    Aliased subtrees are counted once per reference (that is what validation would walk),
    using a memo so the count itself stays linear in the distinct nodes.
    """
    memo: dict[int, tuple[int, int]] = {}
    stack = [(root, False)]
    while stack:
        node, expanded = stack.pop()
        if not isinstance(node, (dict, list)) or id(node) in memo:
            continue
        children = list(node.values()) + list(node.keys()) if isinstance(node, dict) else node
        if not expanded:
            stack.append((node, True))
            stack.extend((c, False) for c in children if isinstance(c, (dict, list)) and id(c) not in memo)
            if len(stack) > 10 * MAX_NODES:
                return MAX_DEPTH + 1, MAX_NODES + 1
            continue
        depth, size = 1, 1
        for c in children:
            d, n = memo.get(id(c), (0, 1)) if isinstance(c, (dict, list)) else (0, 1)
            depth, size = max(depth, d + 1), size + n
        memo[id(node)] = (depth, min(size, 10 * MAX_NODES))
    return memo.get(id(root), (0, 1))


def check_size(data) -> None:
    """Raise SourceError when ``data`` nests deeper than MAX_DEPTH or expands past MAX_NODES."""
    depth, size = _depth_and_size(data)
    if depth > MAX_DEPTH:
        raise SourceError(f"nested more than {MAX_DEPTH} levels deep; a config nests at most {MAX_DEPTH} levels")
    if size > MAX_NODES:
        raise SourceError(f"expands to more than {MAX_NODES:,} values (anchors and aliases multiply); "
                          "a config has at most a few thousand")


def read_yaml(path: Path):
    """The YAML document in ``path`` as plain Python data (checked with :func:`check_size`)."""
    size = path.stat().st_size
    if size > MAX_FILE_BYTES:
        raise SourceError(f"the file is {size:,} bytes; a config is at most {MAX_FILE_BYTES:,}")
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise SourceError(f"not UTF-8 text: byte 0x{raw[exc.start]:02x} on line {line} "
                          "(save the file as UTF-8)") from None
    if "\x00" in text:
        raise SourceError("the file contains NUL bytes; a config is UTF-8 text")
    try:
        data = yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as exc:
        raise SourceError(f"not valid YAML: {' '.join(str(exc).split())}") from None
    except RecursionError:
        raise SourceError(f"nested too deeply; a config nests at most {MAX_DEPTH} levels") from None
    check_size(data)
    return data


def parse_yaml_text(text: str):
    """One YAML value from a string (as ``regiontrack run --set KEY=VALUE`` gives it), read like a file."""
    try:
        data = yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as exc:
        raise SourceError(f"not valid YAML: {' '.join(str(exc).split())}") from None
    check_size(data)
    return data
