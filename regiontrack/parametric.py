"""Runtime parameters: numbers of a config that become an input ``p`` of the compiled functions.

A config marks numbers with key paths, as error messages spell them::

    parameters: [controller.Kv, regions[0].half_widths, reference.waypoints, vehicle.parameters.m_T]

A path may name a scalar, a list or a whole block (every number in it).  :func:`symbolize`
turns the validated config into a *symbolic* copy in which each marked number is an entry of
one ``casadi.SX`` vector ``p``, and returns the :class:`ParameterLayout` saying which slice of
``p`` holds which key path and its default (the config's own value).  :func:`regiontrack.build`
then builds the closed loop from the symbolic copy, so the generated C takes ``p`` as an input
and does not depend on the marked values: every variant that differs only in marked numbers
shares one compiled library.

Layout API (kept stable for the sweep engine, see ``System.parameter_layout``):

- ``layout.entries``: :class:`ParameterEntry` (name, key_path, slice, default, unit), in ``p`` order;
- ``layout.size``, ``layout.defaults()`` (= p of the config itself);
- ``layout.vector({"controller.Kv": [...], "regions[0].half_widths[1]": 0.2})``: p with overrides,
  validated against the config schema (the same messages as a config file would get).
"""

from __future__ import annotations

import copy
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from pydantic import BaseModel

from .expressions import ExpressionError, parse_expression

__all__ = ["ParameterEntry", "ParameterLayout", "parse_key_path", "walk_key_path", "KeyPathError", "symbolize",
           "is_symbolic", "column", "SUPPORTED_PATHS"]

#: Key paths that can be runtime parameters (regular expressions on the full path of a number).
SUPPORTED_PATHS = {
    r"controller\.(Kv|Kp|Kd)(\[\d+\])?": "controller gains",
    r"controller\.alpha": "controller alpha (eq. 11)",
    r"adaptation\.gain(\[\d+\])?": "adaptation gain Ld (eq. 18)",
    r"adaptation\.initial_estimate(\.\w+)?": "theta_hat(0)",
    r"vehicle\.parameters\.\w+": "vehicle parameters (the plant's true values and the known part of the model)",
    r"regions(\[\d+\]\.regions)*\[\d+\]\.(half_widths|kp|center|radius|semi_axes|z_min|z_max|offset"
    r"|normal\.\w+|potential_limit)(\[\d+\])?": "region sizes, centres, gains",
    r"reference\.(eta_o|scaling)(\[\d+\])+": "numeric entries of the reference and scaling",
    r"reference\.waypoints\.(times|poses)(\[\d+\])*": "waypoint times and poses",
    r"initial_state\.(eta|v)(\[\d+\])?": "the initial state",
}

_UNITS = [
    (r"controller\.(Kv|Kd)", "N s/m (surge..heave), N m s/rad (roll..yaw)"),
    (r"controller\.Kp", "N/m, N m/rad"),
    (r"controller\.alpha", "1/s"),
    (r"adaptation\.gain", "parameter units^2 per (N m) s (Ld)"),
    (r"regions.*\.(half_widths|center|radius|semi_axes|z_min|z_max|offset)", "m or rad (scaled error)"),
    (r"regions.*\.kp", "per unit of f^2"),
    (r"regions.*\.potential_limit", "units of f"),
    (r"reference\.waypoints\.times", "s"),
    (r"reference\.waypoints\.poses", "m (x, y, z), rad (phi, theta, psi)"),
    (r"reference\.eta_o", "m or rad"),
    (r"initial_state\.eta", "m or rad"),
    (r"initial_state\.v", "m/s or rad/s"),
]

_TOKEN = re.compile(r"([A-Za-z_]\w*)|\[(\d+)\]")


def parse_key_path(path: str) -> list[str | int]:
    """``'regions[0].half_widths[1]'`` -> ``['regions', 0, 'half_widths', 1]``; ValueError if malformed.

    The one parser of key paths for runtime parameters and sweep axes.
    """
    parts: list[str | int] = []
    for name in path.split("."):
        if not name:
            raise ValueError(f"malformed key path {path!r}: empty name")
        pos = 0
        while pos < len(name):
            m = _TOKEN.match(name, pos)
            if m is None or (m.group(1) and pos > 0):
                raise ValueError(f"malformed key path {path!r} (write names and [index], e.g. regions[0].kp)")
            parts.append(m.group(1) if m.group(1) else int(m.group(2)))
            pos = m.end()
    return parts


def _format_path(parts: Iterable[str | int]) -> str:
    out = ""
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else p)
    return out


class KeyPathError(KeyError, ValueError):
    """A key path that does not lead where it should (its message names the step)."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


def walk_key_path(data, tokens: list[str | int], *, create: bool = False, visit=None, unset_hint: str = ""):
    """The container of the last step of ``tokens`` (:func:`parse_key_path`) in ``data`` (nested
    dicts and lists), and that step: ``(container, token)``.

    The one walker of key paths: sweep axes and overrides (every step must exist) and
    ``regiontrack run --set`` (``create``: a missing or null mapping on the way becomes ``{}``, the
    last key may be new).  ``visit(token, node, where)`` runs before each step (``--set`` checks
    the schema there).  Raises :class:`KeyPathError` naming the step; ``unset_hint`` follows
    "is not set" for a null block on the way.
    """
    node = data
    for depth, token in enumerate(tokens):
        where = _format_path(tokens[:depth])
        if visit is not None:
            visit(token, node, where)
        here, last = where or "the config", depth == len(tokens) - 1
        if isinstance(token, int):
            if not isinstance(node, list):
                raise KeyPathError(f"{here} is not a list")
            if not 0 <= token < len(node):
                raise KeyPathError(f"index [{token}] is out of range ({here} has {len(node)} entries)")
        elif not isinstance(node, dict):
            raise KeyPathError(f"{here} is not set{unset_hint}" if node is None
                               else f"{here} is a value, not a mapping with keys")
        elif create and not last and node.get(token) is None:
            node[token] = {}
        elif token not in node and not (create and last):
            known = ", ".join(sorted(map(str, node)))
            raise KeyPathError(f"unknown key {token!r} under {here} (known: {known})")
        if last:
            return node, token
        node = node[token]
    raise KeyPathError("an empty key path")


def _c_name(path: str) -> str:
    return re.sub(r"_+", "_", re.sub(r"[^A-Za-z0-9]", "_", path)).strip("_")


def is_symbolic(value) -> bool:
    """True for a casadi SX/MX that is not a constant."""
    return isinstance(value, (ca.SX, ca.MX)) and not value.is_constant()


def _get(node, part):
    if isinstance(node, BaseModel):
        if not isinstance(part, str) or part not in type(node).model_fields:
            raise KeyError(part)
        return getattr(node, part)
    if isinstance(node, dict):
        if part not in node:
            raise KeyError(part)
        return node[part]
    if isinstance(node, list):
        if not isinstance(part, int) or part >= len(node):
            raise KeyError(part)
        return node[part]
    raise KeyError(part)


def _set(node, part, value):
    if isinstance(node, BaseModel):
        object.__setattr__(node, part, value)   # no validation: the value is symbolic
    else:
        node[part] = value


def _constant(value) -> float | None:
    """A number, or a constant expression such as ``'pi/18'``; None otherwise."""
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, str):
        try:
            expr = parse_expression(value, {})
        except ExpressionError:
            return None
        return float(ca.evalf(expr))
    return None


def _leaves(value, prefix: list) -> list[tuple[list, float]]:
    """(path, number) of every number in ``value`` (a number, list, dict or model)."""
    number = _constant(value)
    if number is not None:
        return [(prefix, number)]
    items: list[tuple[Any, Any]]
    if isinstance(value, BaseModel):
        items = [(k, getattr(value, k)) for k in type(value).model_fields]
    elif isinstance(value, dict):
        items = list(value.items())
    elif isinstance(value, list):
        items = list(enumerate(value))
    else:
        return []
    return [leaf for k, v in items if v is not None and not isinstance(v, bool)
            for leaf in _leaves(v, prefix + [k])]


@dataclass(frozen=True)
class ParameterEntry:
    """One marked key path: ``p[slice]`` holds its numbers, in ``element_paths`` order."""

    name: str                    # a C identifier (the firmware struct field)
    key_path: str                # as marked in the config
    slice: slice
    default: np.ndarray          # the config's own values
    element_paths: tuple[str, ...]
    unit: str = ""

    @property
    def size(self) -> int:
        return self.slice.stop - self.slice.start


@dataclass
class ParameterLayout:
    """Where each marked number lives in ``p``; see the module docstring."""

    entries: list[ParameterEntry]
    config: Any = None           # the validated numeric Config the defaults come from

    @property
    def size(self) -> int:
        return self.entries[-1].slice.stop if self.entries else 0

    def __len__(self) -> int:
        return len(self.entries)

    def __iter__(self):
        return iter(self.entries)

    def __getitem__(self, key_path: str) -> ParameterEntry:
        for e in self.entries:
            if e.key_path == key_path or e.name == key_path:
                return e
        raise KeyError(f"{key_path!r} is not a runtime parameter (marked: {[e.key_path for e in self.entries]})")

    @property
    def element_paths(self) -> list[str]:
        """The key path of every entry of ``p``, in order."""
        return [p for e in self.entries for p in e.element_paths]

    def defaults(self) -> np.ndarray:
        """p of the config itself."""
        return np.concatenate([e.default for e in self.entries]) if self.entries else np.zeros(0)

    def vector(self, overrides: Mapping[str, Any] | None = None, validate: bool = True) -> np.ndarray:
        """p with ``overrides`` {key path: value} applied over the defaults.

        A key path may be a marked path (``controller.Kv``, a list), a number inside one
        (``controller.Kv[2]``) or a sub-block.  With ``validate`` the overridden config is
        checked against the schema (ConfigError names the key path, as for a config file).
        """
        p = self.defaults()
        if not overrides:
            return p
        index = {path: i for i, path in enumerate(self.element_paths)}
        for key, value in overrides.items():
            parts = parse_key_path(key)
            leaves = _leaves(value if not isinstance(value, np.ndarray) else value.tolist(), parts)
            if not leaves:
                raise ValueError(f"{key}: {value!r} has no numbers")
            for leaf_path, number in leaves:
                path = _format_path(leaf_path)
                if path not in index:
                    raise KeyError(f"{path} is not a runtime parameter of this system "
                                   f"(marked: {[e.key_path for e in self.entries]})")
                p[index[path]] = number
        if validate and self.config is not None:
            self.config_for(p)
        return p

    def config_for(self, p) -> Any:
        """The validated numeric Config with the numbers of ``p`` (ConfigError if invalid)."""
        from .config import load_config

        p = np.asarray(p, dtype=float).ravel()
        if p.size != self.size:
            raise ValueError(f"p needs {self.size} entries ({self.element_paths}), got {p.size}")
        data = self.config.model_dump()
        for path, value in zip(self.element_paths, p):
            parts = parse_key_path(path)
            node = data
            for part in parts[:-1]:
                node = node[part]
            node[parts[-1]] = float(value)
        return load_config(data)

    def table(self) -> str:
        """A Markdown table of the layout."""
        lines = ["| name | key path | p slice | default | unit |", "|---|---|---|---|---|"]
        for e in self.entries:
            default = ", ".join(f"{v:g}" for v in e.default)
            lines.append(f"| `{e.name}` | `{e.key_path}` | {e.slice.start}:{e.slice.stop} | {default} | {e.unit} |")
        return "\n".join(lines)


def _unit(path: str) -> str:
    if path.startswith("vehicle.parameters."):
        from .model import ODIN_PARAMETERS

        return ODIN_PARAMETERS.get(path.split(".")[-1], (0, "SI"))[1]
    return next((u for pattern, u in _UNITS if re.match(pattern, path)), "")


def symbolize(cfg):
    """(symbolic config copy, :class:`ParameterLayout`, p) for the config's ``parameters``.

    Each marked number is replaced by an entry of ``p`` (a casadi.SX column); the rest of the
    copy is the config itself.  Raises ConfigError for unknown, unsupported, overlapping or
    non-numeric paths.
    """
    from .config import ConfigError

    paths = list(getattr(cfg, "parameters", None) or [])
    if not paths:
        return cfg, ParameterLayout([], cfg), ca.SX(0, 1)
    problems = []
    resolved = []
    for i, path in enumerate(paths):
        where = f"parameters[{i}]"
        try:
            parts = parse_key_path(path)
        except ValueError as exc:
            problems.append((where, str(exc)))
            continue
        node = cfg
        try:
            for part in parts:
                node = _get(node, part)
        except KeyError:
            problems.append((where, f"{path!r} names no value of this config"))
            continue
        leaves = _leaves(node, parts)
        if not leaves:
            what = "an expression of t, not a number" if isinstance(node, str) else "no number"
            hint = " (use reference.waypoints for a path that can change)" if isinstance(node, str) else ""
            problems.append((where, f"{path!r} holds {what}; only numbers can be runtime parameters{hint}"))
            continue
        bad = sorted({_format_path(lp) for lp, _ in leaves
                      if not any(re.fullmatch(pat, _format_path(lp)) for pat in SUPPORTED_PATHS)})
        if bad:
            problems.append((where, f"{bad[0]} cannot be a runtime parameter (supported: "
                                    + "; ".join(SUPPORTED_PATHS.values()) + ")"))
            continue
        resolved.append((where, path, parts, leaves))
    seen: dict[str, str] = {}
    for where, path, _, leaves in resolved:
        for lp, _ in leaves:
            p = _format_path(lp)
            if p in seen:
                problems.append((where, f"{p} is already marked by {seen[p]!r}"))
                break
            seen[p] = path
    problems += _structural_conflicts(cfg, set(seen))
    if problems:
        raise ConfigError(problems)

    sym = cfg.model_copy(deep=True)
    entries, columns, start = [], [], 0
    for _, path, parts, leaves in resolved:
        name = _c_name(path)
        p_k = ca.SX.sym(name, len(leaves))
        columns.append(p_k)
        node = sym
        for part in parts[:-1]:
            node = _get(node, part)
        value = copy.deepcopy(_get(node, parts[-1]))
        for k, (lp, _) in enumerate(leaves):
            rel = lp[len(parts):]
            if not rel:
                value = p_k[k]
                continue
            target = value
            for part in rel[:-1]:
                target = _get(target, part)
            _set(target, rel[-1], p_k[k])
        _set(node, parts[-1], value)
        entries.append(ParameterEntry(name=name, key_path=path, slice=slice(start, start + len(leaves)),
                                      default=np.array([v for _, v in leaves], dtype=float),
                                      element_paths=tuple(_format_path(lp) for lp, _ in leaves),
                                      unit=_unit(path)))
        start += len(leaves)
    return sym, ParameterLayout(entries, cfg), ca.vertcat(*columns)


def _structural_conflicts(cfg, marked: set[str]) -> list[tuple[str, str]]:
    """Marks the build cannot honour without baking a default (say so instead of guessing)."""
    problems = []
    # leakage targets and fractional projection bounds ([a, b] x nominal) are built from the values;
    # absolute bounds (name: [lo, hi]) are not
    projection = cfg.adaptation.projection
    robust = cfg.adaptation.leakage is not None or (projection is not None and not isinstance(projection.bounds, dict))
    if robust and any(p.startswith(("adaptation.", "vehicle.parameters")) for p in marked):
        problems.append(("parameters", "adaptation and vehicle parameters cannot be runtime parameters together "
                                       "with adaptation.leakage or fractional adaptation.projection.bounds "
                                       "(their targets and bounds are built from those values; absolute "
                                       "bounds name: [lo, hi] can)"))
    kind = cfg.controller.type
    if kind in ("point", "smc", "stsmc") and any(p.startswith("regions") for p in marked):
        problems.append(("parameters", f"controller.type {kind} shrinks the regions at build time: "
                                       "regions cannot be runtime parameters with it"))
    scheduled = getattr(cfg.controller, "damping_schedule", None) is not None
    if (kind in ("smc", "stsmc") or scheduled) and any(p.startswith(("controller.", "vehicle.parameters"))
                                                         for p in marked):
        what = f"controller.type {kind}" if kind in ("smc", "stsmc") else "controller.damping_schedule"
        problems.append(("parameters", f"with {what} the gains and vehicle parameters are built in: "
                                       "they cannot be runtime parameters"))
    return problems


def column(values) -> ca.DM | ca.SX:
    """A column of numbers as ca.DM, or as ca.SX when some are runtime parameters."""
    values = list(values)
    if any(isinstance(v, (ca.SX, ca.MX)) for v in values):
        return ca.vertcat(*values)
    return ca.DM(values)
