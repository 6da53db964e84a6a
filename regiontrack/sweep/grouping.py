"""Which runs share a compiled library: structure keys, runtime parameters, groups.

A run's overrides split in three kinds:

- the initial state (``initial_state.eta``, ``initial_state.v``): x0 is an input of the
  compiled rollout, so these never need a new library;
- runtime parameters: a swept key path that :mod:`regiontrack.parametric` can make an entry
  of the input ``p`` (gains, region sizes, theta_hat(0), vehicle parameters ...; see
  ``parametric.SUPPORTED_PATHS``) is marked in the group's ``parameters:``, so runs that
  differ only in such values share one library and each run passes its own p
  (``System.parameter_vector``), checked against the schema per run;
- everything else changes the generated C (structural), so runs are grouped by a hash of
  their config with the parametric values at the base's and without the initial state (and
  without name, description and plots, which do not reach the C); each group is compiled
  once (the compile cache, regiontrack.compiled, is content-hashed, so a group seen before
  costs no compile at all).

Which swept keys become runtime parameters is decided per structural group: a key is marked
if its values have the base value's shape and the build accepts the mark (``parametric``
refuses some combinations, e.g. vehicle parameters with ``plant.current``; such a key is
structural in that group).  It depends only on the sweep, never on which runs are left to do,
so a resumed sweep groups the same way.  A parametric run equals the run with the numbers
baked in to rounding (CasADi folds constants), and bit for bit the run of its reproduce file
(which keeps the ``parameters:`` marks).
"""

from __future__ import annotations

import copy
import hashlib
import json
import re
from dataclasses import dataclass, field

import numpy as np

from .spec import STATE_KEYS, Sweep, SweepRun, get_key_path, parse_key_path, set_key_path

__all__ = ["Group", "group_runs", "structure_key", "config_hash", "is_state_key", "parametric_candidates"]


def is_state_key(path: str) -> bool:
    """True if ``path`` only changes x0 (an input of the compiled rollout)."""
    return any(path == k or path.startswith(k + "[") for k in STATE_KEYS)


def structure_key(config: dict) -> str:
    """A hash of everything in a config that reaches the generated C (all but x0 and labels)."""
    reduced = {k: v for k, v in config.items() if k not in ("initial_state", "name", "description", "plots")}
    return hashlib.sha256(json.dumps(reduced, sort_keys=True).encode()).hexdigest()[:16]


def config_hash(config: dict) -> str:
    return hashlib.sha256(json.dumps(config, sort_keys=True).encode()).hexdigest()[:16]


@dataclass
class Group:
    """Runs that share one compiled library."""

    key: str
    config: dict                    # the group's config (structural overrides applied; base initial state;
                                    # the runtime parameters it marks in ``parameters``, at the base's values)
    runs: list[SweepRun] = field(default_factory=list)
    parametric: list[str] = field(default_factory=list)   # swept key paths passed as p


def _leaf_paths(value, path: str) -> list[str] | None:
    """The key paths of every number in ``value`` under ``path`` (None if it holds other things)."""
    from ..parametric import _constant, _format_path, _leaves

    if isinstance(value, bool) or value is None:
        return None
    leaves = _leaves(value, parse_key_path(path))
    if not leaves:
        return None
    if isinstance(value, (list, dict)):   # every entry a number (a string expression of t is structural)
        flat = value.values() if isinstance(value, dict) else value
        if any(_constant(v) is None and not isinstance(v, (list, dict)) for v in flat):
            return None
    return sorted(_format_path(p) for p, _ in leaves)


def parametric_candidates(sweep: Sweep) -> list[str]:
    """Swept key paths that could be runtime parameters: every number in them is of a supported
    kind (``parametric.SUPPORTED_PATHS``), and every run's value has the base value's shape."""
    from ..parametric import SUPPORTED_PATHS

    out = []
    for key in sweep.axes:
        if is_state_key(key):
            continue
        base = _leaf_paths(get_key_path(sweep.base, key), key)
        if not base or not all(any(re.fullmatch(pat, leaf) for pat in SUPPORTED_PATHS) for leaf in base):
            continue
        if key in sweep.spec.grid or key in sweep.spec.zip:
            values = sweep.spec.grid.get(key) or sweep.spec.zip.get(key) or []
            if any(_leaf_paths(v, key) != base for v in values):
                continue
        else:
            dist = sweep.spec.random[key]
            if dist.seed is not None or (dist.choice is not None
                                         and any(_leaf_paths(v, key) != base for v in dist.choice)):
                continue
            drawn = dist.draw(np.random.default_rng(0))
            if _leaf_paths(drawn, key) != base:
                continue
        out.append(key)
    return out


def _accepted(config: dict, candidates: list[str]) -> list[str]:
    """The candidates the build accepts as runtime parameters of ``config`` (greedily, in order)."""
    from ..config import ConfigError, load_config
    from ..parametric import symbolize

    marked = list(config.get("parameters") or [])

    def accepts(keys) -> bool:
        try:
            symbolize(load_config(dict(config, parameters=marked + keys)))
        except (ConfigError, ValueError):
            return False
        return True

    if not candidates or accepts(candidates):   # the usual case: one trial
        return list(candidates)
    accepted: list[str] = []
    for key in candidates:
        if accepts(accepted + [key]):
            accepted.append(key)
    return accepted


def group_runs(sweep: Sweep, runs: list[SweepRun]) -> list[Group]:
    """Group ``runs`` by structure, in order of their first run (see the module docstring)."""
    candidates = parametric_candidates(sweep)
    decided: dict[str, list[str]] = {}     # pre-group (structural overrides but candidates) -> accepted keys
    groups: dict[str, Group] = {}
    for run in runs:
        cfg = copy.deepcopy(sweep.base)
        for key, value in run.overrides.items():
            if not is_state_key(key) and key not in candidates:
                set_key_path(cfg, key, value)
        pre = structure_key(cfg)
        if pre not in decided:
            decided[pre] = _accepted(cfg, [k for k in candidates if k in run.overrides])
        accepted = decided[pre]
        for key in candidates:
            if key in run.overrides and key not in accepted:
                set_key_path(cfg, key, run.overrides[key])
        if accepted:
            cfg["parameters"] = list(cfg.get("parameters") or []) + accepted
        key = structure_key(cfg)
        if key not in groups:
            groups[key] = Group(key, cfg, parametric=accepted)
        groups[key].runs.append(run)
    return list(groups.values())
