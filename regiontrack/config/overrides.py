"""``regiontrack run --set KEY=VALUE``: assignments by key path on a raw config, checked against the schema."""

from __future__ import annotations

import copy
from typing import Annotated, Union, get_args, get_origin

from pydantic import BaseModel

from ..config_source import SourceError, parse_yaml_text
from ..parametric import parse_key_path, walk_key_path
from .errors import ConfigError
from .regions import RegionConfig
from .schema import Config

__all__ = ["apply_overrides"]

def _override_path(key: str) -> list[str | int] | None:
    """The tokens of a ``--set`` key path (the one key-path parser, :func:`regiontrack.parametric.parse_key_path`),
    or None when it is malformed; every dotted part starts with a name (``regions[1].radius``)."""
    try:
        tokens = parse_key_path(key)
    except ValueError:
        return None
    return None if key.startswith("[") or ".[" in key else tokens


def _unwrap(annotation) -> list:
    """The alternatives of an annotation, without Annotated/Optional wrappers."""
    if get_origin(annotation) is Annotated:
        return _unwrap(get_args(annotation)[0])
    if get_origin(annotation) is Union or type(annotation).__name__ == "UnionType":
        return [a for arg in get_args(annotation) for a in _unwrap(arg)]
    if isinstance(annotation, str) and annotation == "RegionConfig":   # the forward reference
        return _unwrap(RegionConfig)
    return [annotation]


def _resolve_key(alternatives: list, key, value, where: str) -> list:
    """The annotation alternatives one key (or list index) deeper; raises ValueError naming the path."""
    if isinstance(key, int):
        items = [get_args(a)[0] for a in alternatives if get_origin(a) is list]
        if not items:
            raise ValueError(f"{where or 'the config'} is not a list")
        if isinstance(value, list) and not 0 <= key < len(value):
            raise ValueError(f"index [{key}] is out of range: {where} has {len(value)} entries")
        return [a for item in items for a in _unwrap(item)]
    mappings = [get_args(a)[1] for a in alternatives if get_origin(a) is dict]
    if mappings:
        return [a for m in mappings for a in _unwrap(m)]
    models = [a for a in alternatives if isinstance(a, type) and issubclass(a, BaseModel)]
    if not models:
        raise ValueError(f"{where} is a value, not a mapping with keys")
    if len(models) > 1 and isinstance(value, dict) and "type" in value:   # a region: its type decides
        models = [m for m in models
                  if value["type"] in _unwrap(m.model_fields["type"].annotation)[0].__args__] or models
    fields = [m.model_fields[key].annotation for m in models if key in m.model_fields]
    if not fields:
        known = sorted({k for m in models for k in m.model_fields})
        raise ValueError(f"unknown key path: {where + '.' if where else ''}{key} is not a key "
                         f"(known here: {', '.join(known)})")
    return [a for f in fields for a in _unwrap(f)]


def apply_overrides(data: dict, overrides: list[str], source: str | None = None) -> dict:
    """A copy of the raw config ``data`` with each ``KEY=VALUE`` set (values parsed as YAML).

    Keys are paths as in error messages (``controller.Kv[0]``, ``regions[1].radius``,
    ``simulation.duration``); a path the schema does not have, or a list index out of
    range, is a :class:`ConfigError` naming it.  Missing mappings on the way are created.
    """
    data = copy.deepcopy(data)
    problems = []
    for assignment in overrides:
        key, sep, text = assignment.partition("=")
        key = key.strip()
        tokens = _override_path(key) if sep else None
        if tokens is None:
            problems.append(("--set", f"{assignment!r} is not KEY=VALUE with KEY a path such as "
                                      "simulation.duration or regions[1].radius"))
            continue
        try:
            value = parse_yaml_text(text) if text.strip() else None
        except SourceError as exc:
            problems.append((key, f"--set value {text!r} is not valid YAML: {exc}"))
            continue
        alternatives = [Config]

        def check_schema(token, node, where):   # the annotations one step deeper (ValueError naming the path)
            nonlocal alternatives
            alternatives = _resolve_key(alternatives, token, node, where)

        try:
            parent, last = walk_key_path(data, tokens, create=True, visit=check_schema)
            parent[last] = value
        except ValueError as exc:
            problems.append((key, f"--set: {exc}"))
    if problems:
        raise ConfigError(problems, source)
    return data
