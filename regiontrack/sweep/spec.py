"""The sweep file: a base config, axes over key paths, a run count and a seed.

A sweep file is YAML with a ``base`` key (a config file, relative to the sweep
file, or an inline config mapping)::

    name: cube_initial_poses
    base: ../cube.yaml
    seed: 2026
    runs: 1000                      # repetitions of every grid/zip cell (default 1)
    overrides:                      # fixed changes to the base, applied first
      simulation.duration: 65
    grid:                           # lists of values, crossed
      controller.Kv[3]: [10, 20]
    zip:                            # paired lists (all of one length), not crossed
      regions[0].half_widths: [[0.2, 0.2, 0.2], [0.3, 0.3, 0.3]]
      regions[0].kp: [30, 20]
    random:                         # drawn per run from the run's own seed
      initial_state.eta:
        uniform: {low: [2, -4, 0, -0.52, -0.52, -0.52], high: [8, 2, 6, 0.52, 0.52, 0.52]}
      plant.current.gauss_markov.seed: {seed: {}}

Runs are the cells of the grid crossed with the rows of the zip, each repeated
``runs`` times, numbered 0..N-1 in that order (cell-major).  Run i draws its
random values from ``numpy.random.SeedSequence(seed).spawn(N)[i]``, so a run's
values (and so its result) do not depend on worker count, batch size or
execution order.

Key paths are those of error messages: ``controller.Kv``, ``controller.Kv[0]``,
``regions[1].radius``, ``vehicle.parameters.m_T``.  A path must exist in the
resolved base config (defaults filled in; after ``overrides``).
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from ..config import ConfigError, format_validation_error, load_config
from ..config_source import SourceError, read_yaml
from ..parametric import KeyPathError, parse_key_path, walk_key_path

__all__ = ["SweepFile", "SweepRun", "Sweep", "load_sweep_file", "is_sweep_file", "sweep_of_configs", "parse_key_path",
           "set_key_path", "get_key_path", "STATE_KEYS"]

#: key paths under these prefixes only change the initial state x0, an input of the compiled rollout
STATE_KEYS = ("initial_state.eta", "initial_state.v")

def _walk(data: dict, path: str):
    """(container, last step) of ``path`` in ``data``, every step existing (KeyError naming the path)."""
    try:
        return walk_key_path(data, parse_key_path(path),
                             unset_hint=" in the base config (set the whole block in overrides)")
    except KeyPathError as exc:
        raise KeyPathError(f"{path}: {exc}") from None


def get_key_path(data: dict, path: str):
    """The value at ``path``; KeyError naming the path if it does not exist."""
    parent, last = _walk(data, path)
    return parent[last]


def set_key_path(data: dict, path: str, value) -> None:
    """Set ``path`` (which must exist) to ``value`` in place."""
    parent, last = _walk(data, path)
    parent[last] = value


# ----------------------------------------------------------------------------- schema
class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


Number = float | list[float]


class Uniform(_Strict):
    low: Number
    high: Number


class Normal(_Strict):
    mean: Number
    std: Number


class LogUniform(_Strict):
    low: Number
    high: Number


class Distribution(_Strict):
    """Exactly one of: uniform {low, high}, normal {mean, std}, log_uniform {low, high} (> 0),
    choice [values], seed {} (an integer from the run's own seed, e.g. for a noise seed)."""

    uniform: Uniform | None = None
    normal: Normal | None = None
    log_uniform: LogUniform | None = None
    choice: list[Any] | None = Field(default=None, min_length=1)
    seed: dict | None = None

    @model_validator(mode="after")
    def _one(self):
        given = [k for k in ("uniform", "normal", "log_uniform", "choice", "seed") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError("give exactly one of uniform, normal, log_uniform, choice, seed"
                             + (f" (got {', '.join(given)})" if given else ""))
        for name, pair in (("uniform", ("low", "high")), ("normal", ("mean", "std")),
                           ("log_uniform", ("low", "high"))):
            d = getattr(self, name)
            if d is None:
                continue
            a, b = (np.atleast_1d(np.asarray(getattr(d, k), dtype=float)) for k in pair)
            if a.shape != b.shape and a.size != 1 and b.size != 1:
                raise ValueError(f"{name}: {pair[0]} and {pair[1]} need the same number of entries")
            if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
                raise ValueError(f"{name}: values must be finite")
            if name != "normal" and np.any(a > b):
                raise ValueError(f"{name}: low must not exceed high")
            if name == "normal" and np.any(b < 0):
                raise ValueError("normal: std must be >= 0")
            if name == "log_uniform" and np.any(a <= 0):
                raise ValueError("log_uniform: low and high must be > 0")
        return self

    def draw(self, rng: np.random.Generator):
        if self.seed is not None:
            return int(rng.integers(0, 2**31 - 1))
        if self.choice is not None:
            return copy.deepcopy(self.choice[int(rng.integers(len(self.choice)))])
        if self.uniform is not None:
            lo, hi = np.asarray(self.uniform.low, float), np.asarray(self.uniform.high, float)
            value = rng.uniform(lo, hi, np.broadcast_shapes(lo.shape, hi.shape))
        elif self.normal is not None:
            mu, sd = np.asarray(self.normal.mean, float), np.asarray(self.normal.std, float)
            value = rng.normal(mu, sd, np.broadcast_shapes(mu.shape, sd.shape))
        else:
            if self.log_uniform is None:   # the model's validator requires exactly one distribution
                raise ValueError("a random axis without a distribution (uniform, normal or log_uniform)")
            lo, hi = np.log(self.log_uniform.low), np.log(self.log_uniform.high)
            value = np.exp(rng.uniform(lo, hi, np.broadcast_shapes(np.shape(lo), np.shape(hi))))
        return value.tolist() if value.ndim else float(value)


class Reduce(_Strict):
    """Extra columns computed on the worker from each run's results by a registered reducer
    (``regiontrack.sweep.engine.REDUCERS``, e.g. ``energy`` of the energy study), with its options."""

    name: str
    options: dict[str, Any] = Field(default_factory=dict)

    @field_validator("name")
    @classmethod
    def _known(cls, value):
        from .engine import REDUCERS

        if value not in REDUCERS:
            raise ValueError(f"unknown reducer {value!r} (known: {', '.join(sorted(REDUCERS))})")
        return value


class SweepFile(_Strict):
    """The schema of a sweep file (see the module docstring)."""

    name: str = "sweep"
    description: str = ""
    base: str | dict
    seed: int = Field(default=0, ge=0)
    runs: int = Field(default=1, ge=1)
    overrides: dict[str, Any] = Field(default_factory=dict)
    grid: dict[str, list[Any]] = Field(default_factory=dict)
    zip: dict[str, list[Any]] = Field(default_factory=dict)
    random: dict[str, Distribution] = Field(default_factory=dict)
    reduce: Reduce | None = None

    @field_validator("grid")
    @classmethod
    def _grid(cls, value):
        for key, values in value.items():
            if not values:
                raise ValueError(f"{key}: needs at least one value")
        return value

    @field_validator("zip")
    @classmethod
    def _zip(cls, value):
        lengths = {key: len(v) for key, v in value.items()}
        if len(set(lengths.values())) > 1:
            raise ValueError("the zip lists need one length, got " + ", ".join(f"{k}: {n}" for k, n in lengths.items()))
        if any(n == 0 for n in lengths.values()):
            raise ValueError("the zip lists need at least one value")
        return value

    @model_validator(mode="after")
    def _distinct(self):
        seen: dict[str, str] = {}
        for section in ("grid", "zip", "random"):
            for key in getattr(self, section):
                if key in seen:
                    raise ValueError(f"{section}.{key}: the key path is also swept in {seen[key]}")
                seen[key] = section
                try:
                    parse_key_path(key)
                except ValueError as exc:
                    raise ValueError(f"{section}.{key}: {exc}") from None
        return self


# ----------------------------------------------------------------------------- expansion
@dataclass
class SweepRun:
    """One run: its number, its seed and the values of every swept key path."""

    run_id: int
    seed: int                      # an integer derived from the run's SeedSequence (recorded per row)
    overrides: dict[str, Any]      # key path -> value (grid, zip and random axes)


class Sweep:
    """A validated sweep: the resolved base config (a dict) and the expansion into runs."""

    def __init__(self, spec: SweepFile, base: dict, source: Path | None):
        self.spec = spec
        self.base = base                 # resolved (defaults filled), overrides applied
        self.source = source
        self.name = spec.name

    # -- axes
    @property
    def axes(self) -> list[str]:
        return list(self.spec.grid) + list(self.spec.zip) + list(self.spec.random)

    @property
    def n_cells(self) -> int:
        grid = math.prod(len(v) for v in self.spec.grid.values()) if self.spec.grid else 1
        zipped = len(next(iter(self.spec.zip.values()))) if self.spec.zip else 1
        return grid * zipped

    def __len__(self) -> int:
        return self.n_cells * self.spec.runs

    def runs(self, ids=None) -> list[SweepRun]:
        """The runs (all, or those numbered in ``ids``), each with its values."""
        n = len(self)
        children = np.random.SeedSequence(self.spec.seed).spawn(n)
        grid_keys = list(self.spec.grid)
        cells = list(itertools.product(*self.spec.grid.values())) if grid_keys else [()]
        zip_keys = list(self.spec.zip)
        zip_rows = list(zip(*self.spec.zip.values())) if zip_keys else [()]
        wanted = range(n) if ids is None else sorted(set(ids))
        out = []
        for i in wanted:
            cell, _rep = divmod(i, self.spec.runs)
            g, z = divmod(cell, len(zip_rows))
            values = dict(zip(grid_keys, cells[g]))
            values.update(zip(zip_keys, zip_rows[z]))
            child = children[i]
            rng = np.random.default_rng(child)
            for key, dist in self.spec.random.items():
                values[key] = dist.draw(rng)
            seed = int(child.generate_state(1, np.uint32)[0])
            out.append(SweepRun(i, seed, copy.deepcopy(values)))
        return out

    def config_dict(self, run: SweepRun) -> dict:
        """The full config of one run (a dict, not yet validated)."""
        cfg = copy.deepcopy(self.base)
        for key, value in run.overrides.items():
            set_key_path(cfg, key, value)
        return cfg

    def fingerprint(self) -> str:
        """A hash of what determines the rows (base and sweep), to refuse resuming a different sweep."""
        spec = self.spec.model_dump(mode="json", exclude={"base", "description"})
        text = json.dumps({"spec": spec, "base": self.base}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def is_sweep_file(path: str | Path) -> bool:
    """True for a YAML mapping with a ``base`` key (configs have none)."""
    try:
        data = read_yaml(Path(path))
    except (OSError, SourceError):
        return False
    return isinstance(data, dict) and "base" in data


def load_sweep_file(source: str | Path | dict, *, check_values: bool = True) -> Sweep:
    """Load and validate a sweep file.

    Checks the schema, that every key path exists in the resolved base config,
    and (``check_values``) that the configs of the first run and of every grid
    and zip value validate.  Raises :class:`ConfigError` naming each problem's
    key path (e.g. ``grid.controller.Kv[0]``).
    """
    origin = None
    folder = Path.cwd()
    if isinstance(source, (str, Path)):
        path = Path(source)
        origin = str(path)
        folder = path.resolve().parent
        if not path.is_file():
            raise ConfigError([("", f"no such sweep file: {path}")], origin)
        try:
            data = read_yaml(path)   # UTF-8, YAML 1.2 floats, duplicate keys, bounded nesting and aliases
        except SourceError as exc:
            raise ConfigError([("", str(exc))], origin) from None
    else:
        data = source
    if not isinstance(data, dict):
        raise ConfigError([("", "a sweep file is a mapping with a 'base' key")], origin)
    try:
        spec = SweepFile.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc), origin) from None

    if isinstance(spec.base, str):
        base_path = Path(spec.base)
        base_path = base_path if base_path.is_absolute() else folder / base_path
        try:
            base_cfg = load_config(base_path)
        except ConfigError as exc:
            raise ConfigError([(f"base ({base_path}): {p}" if p else "base", r) for p, r in exc.problems],
                              origin) from None
    else:
        try:
            base_cfg = load_config(spec.base)
        except ConfigError as exc:
            raise ConfigError([(f"base.{p}" if p else "base", r) for p, r in exc.problems], origin) from None
    base = base_cfg.model_dump(mode="json")
    _refuse_fleets(spec, base, origin)
    problems = []
    for key, value in spec.overrides.items():
        try:
            set_key_path(base, key, value)
        except (KeyError, ValueError) as exc:
            problems.append((f"overrides.{key}", _reason(exc, key)))
    for section in ("grid", "zip", "random"):
        for key in getattr(spec, section):
            try:
                get_key_path(base, key)
            except (KeyError, ValueError) as exc:
                problems.append((f"{section}.{key}", _reason(exc, key)))
    if problems:
        raise ConfigError(problems, origin)
    if spec.overrides:
        try:
            base = load_config(base).model_dump(mode="json")
        except ConfigError as exc:
            raise ConfigError([(f"overrides -> {p}", r) for p, r in exc.problems], origin) from None
    sweep = Sweep(spec, base, Path(origin) if origin else None)
    if check_values:
        _check_values(sweep, origin)
    return sweep


def _refuse_fleets(spec: SweepFile, base: dict, origin) -> None:
    """The engine compiles and checks one vehicle per run: a ``fleet:`` config (regiontrack.fleet) is
    refused, naming where it comes from, rather than swept as a single vehicle."""
    reason = ("the sweep engine runs single-vehicle configs; a fleet (regiontrack.fleet) cannot be swept "
              "yet: run each fleet config with 'regiontrack run'")
    problems = [(f"{section}.{key}", reason) for section in ("overrides", "grid", "zip", "random")
                for key in getattr(spec, section) if parse_key_path(key)[0] == "fleet"]
    if base.get("fleet") is not None and not any(p.startswith("overrides.fleet") for p, _ in problems):
        where = f"base ({spec.base}): fleet" if isinstance(spec.base, str) else "base.fleet"
        problems.insert(0, (where, reason))
    if problems:
        raise ConfigError(problems, origin)


def _reason(exc: Exception, key: str) -> str:
    text = exc.args[0] if exc.args else str(exc)
    return text[len(key) + 2:] if text.startswith(f"{key}: ") else text


def _check_values(sweep: Sweep, origin) -> None:
    """Validate the first run's config and one config per grid and zip value."""
    first = sweep.runs([0])[0]
    samples = [("", first.overrides)]
    for section in ("grid", "zip"):
        for key, values in getattr(sweep.spec, section).items():
            for j, value in enumerate(values):
                samples.append((f"{section}.{key}[{j}]", {**first.overrides, key: value}))
    problems = []
    seen = set()
    for where, overrides in samples:
        text = json.dumps(overrides, sort_keys=True, default=str)
        if text in seen:
            continue
        seen.add(text)
        cfg = copy.deepcopy(sweep.base)
        for key, value in overrides.items():
            set_key_path(cfg, key, value)
        try:
            load_config(cfg)
        except ConfigError as exc:
            label = where or "run 0"
            problems += [(p, f"{r} (value from {label})") for p, r in exc.problems]
    if problems:
        unique = list(dict.fromkeys(problems))
        raise ConfigError(unique, origin)


def sweep_of_configs(name: str, base_path: str | Path, configs: list[dict], *, reduce: dict | None = None,
                     description: str = "") -> dict:
    """A sweep file (dict) whose run i is ``configs[i]`` (resolved config dicts of one base file): a
    ``zip`` over the top-level blocks that some config changes from the base (each run's whole block),
    so the engine groups, batches and resumes them like any sweep.  ``reduce``: {name, options}."""
    def plain(data):
        return json.loads(json.dumps(data, default=lambda x: x.tolist() if hasattr(x, "tolist") else str(x)))

    configs = [plain(c) for c in configs]
    base = load_config(Path(base_path)).model_dump(mode="json")   # what the base file resolves to
    changed = [key for key in base if key != "name" and any(c[key] != base[key] for c in configs)]
    data = {"name": name, "description": description or f"{len(configs)} configs of {Path(base_path).name}",
            "base": str(base_path), "seed": 0, "runs": 1, "zip": {key: [c[key] for c in configs] for key in changed}}
    if reduce is not None:
        data["reduce"] = plain(reduce)
    return data


def run_config(sweep_file: str | Path, run_id: int) -> dict:
    """The full config of run ``run_id`` of a sweep file (to reproduce one run alone)."""
    sweep = load_sweep_file(sweep_file, check_values=False)
    if not 0 <= run_id < len(sweep):
        raise ValueError(f"run {run_id} is not in the sweep (0..{len(sweep) - 1})")
    return sweep.config_dict(sweep.runs([run_id])[0])
