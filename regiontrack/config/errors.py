"""Config problems with key paths: the typed problems validators raise, :class:`ConfigError`, and
the translation of a pydantic ``ValidationError`` into (key path, reason) pairs."""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

from pydantic import ValidationError

from .regions import REGION_TYPES

__all__ = ["Problem", "Problems", "ConfigError", "format_validation_error"]


class Problem(NamedTuple):
    """One problem: its key path (``regions[1].radius``) and the reason.

    Inside a validator ``path`` is relative to the model or field the validator checks: a key
    (``structure.mass[0]``), an index (``[2]``) or ``""`` for the value itself; at the top level
    (:class:`regiontrack.config.Config`) it is the whole path.
    """

    path: str
    reason: str


class Problems(ValueError):
    """Raised by a validator with one or more :class:`Problem` s (pydantic keeps the exception, and
    :func:`format_validation_error` prefixes each path with the validator's own location)."""

    def __init__(self, problems: list[Problem] | Problem):
        self.problems = [problems] if isinstance(problems, Problem) else list(problems)
        super().__init__("; ".join(f"{p.path}: {p.reason}" if p.path else p.reason for p in self.problems))


class ConfigError(ValueError):
    """A config with one or more problems; ``problems`` lists (key path, reason)."""

    def __init__(self, problems: list[tuple[str, str]], source: str | None = None):
        self.problems = problems
        self.source = source
        head = f"invalid config {source}" if source else "invalid config"
        lines = [f"{head}: {len(problems)} problem{'s' if len(problems) != 1 else ''}"]
        lines += [f"  {path}: {reason}" if path else f"  {reason}" for path, reason in problems]
        super().__init__("\n".join(lines))


def _is_union_tag(item) -> bool:
    return isinstance(item, str) and (item in ("float", "str") or "[" in item or item.startswith("constrained-"))


def _union_noise(errors: Sequence[Mapping[str, Any]]) -> set[int]:
    """Indices of 'wrong type' errors from a union member when another member of the same
    union reports a specific problem (e.g. kp: [700, -1] is not 'a valid number', but its
    [1] must be > 0: only the second is worth reporting)."""
    def split(loc):
        for i, item in enumerate(loc):
            if _is_union_tag(item):
                return loc[:i], item
        return None, None

    noise = set()
    for i, a in enumerate(errors):
        prefix, tag = split(a["loc"])
        if prefix is None or not a["type"].endswith("_type"):
            continue
        for b in errors:
            p2, t2 = split(b["loc"])
            if p2 == prefix and t2 != tag and not b["type"].endswith("_type"):
                noise.add(i)
                break
    return noise


def _key_path(loc: tuple) -> str:
    parts: list[str] = []
    for i, item in enumerate(loc):
        if isinstance(item, int):
            parts.append(f"[{item}]")
        elif i > 0 and isinstance(loc[i - 1], int) and item in REGION_TYPES:
            continue  # the discriminator tag pydantic inserts for tagged unions
        elif _is_union_tag(item):
            continue  # the member tag pydantic inserts for plain unions ('float', 'list[...]')
        else:
            parts.append(("." if parts else "") + str(item))
    return "".join(parts)


def _join(path: str, sub: str) -> str:
    """``path`` one relative step deeper: ``[2]`` appends, a key appends after a dot."""
    if not sub:
        return path
    return path + sub if sub.startswith("[") or not path else f"{path}.{sub}"


#: validators of other schemas (sweep files) name a sub path in a plain message: '[2] reason' or 'key: reason'
_SUBPATH = re.compile(
    r"^(?:(?P<index>(?:\[\d+\])+) |(?P<key>[A-Za-z_]\w*(?:\[\d+\])*(?:\.[A-Za-z_]\w*(?:\[\d+\])*)*): )"
    r"(?P<reason>.*)$", re.S)
_BOUND_TYPES = {"greater_than": ("gt", "greater than"), "greater_than_equal": ("ge", "greater than or equal to"),
                "less_than": ("lt", "less than"), "less_than_equal": ("le", "less than or equal to")}


def _plain(path: str, message: str) -> Problem:
    """A plain message of a validator (no :class:`Problems`)."""
    if (m := _SUBPATH.match(message)) and (path or m.group("key")):
        return Problem(_join(path, m.group("index") or m.group("key")), m.group("reason"))
    return Problem(path, message)


def _message(item: Mapping[str, Any]) -> str:
    """pydantic's message for one error, in the config's words."""
    message = item["msg"]
    for prefix in ("Value error, ", "Assertion failed, "):
        if message.startswith(prefix):
            message = message[len(prefix):]
    kind, ctx = item["type"], item.get("ctx") or {}
    if kind == "extra_forbidden":
        return "unknown key (check its spelling; every key is in docs/config.md)"
    if kind == "missing":
        return "required value is missing"
    if kind == "union_tag_invalid":
        return f"unknown region type {ctx.get('tag', '?')!r}; use one of {', '.join(REGION_TYPES)}"
    if kind in _BOUND_TYPES and isinstance(ctx.get(_BOUND_TYPES[kind][0]), (int, float)):
        key, words = _BOUND_TYPES[kind]
        return f"Input should be {words} {ctx[key]:g}, got {item['input']!r}"[:300]
    if kind == "union_tag_not_found":
        return f"region needs a 'type' ({', '.join(REGION_TYPES)})"
    return message


def format_validation_error(error: ValidationError) -> list[tuple[str, str]]:
    """(key path, reason) for each problem in a pydantic ValidationError."""
    problems: list[tuple[str, str]] = []
    errors = error.errors()
    noise = _union_noise(errors)
    for index, item in enumerate(errors):
        if index in noise:
            continue
        path = _key_path(item["loc"])
        raised = (item.get("ctx") or {}).get("error")
        if isinstance(raised, Problems):
            problems += [Problem(_join(path, p.path), p.reason) for p in raised.problems]
        else:
            problems.append(_plain(path, _message(item)))
    return problems
