"""Loading a config: a YAML file, a dict or a :class:`Config`, with ``--set`` overrides, into a validated
:class:`Config` or one :class:`ConfigError` listing every problem."""

from __future__ import annotations

import os
from pathlib import Path

from pydantic import ValidationError

from ..config_source import SourceError, check_size, read_yaml
from .errors import ConfigError, format_validation_error
from .overrides import apply_overrides
from .schema import Config

__all__ = ["load_config", "MAX_DURATION_ENV"]

#: environment variable: a cap (s) on simulation.duration of every config loaded, so that the
#: README's commands can be run verbatim (tests/test_readme.py) in seconds; unset: no cap
MAX_DURATION_ENV = "REGIONTRACK_MAX_DURATION"


def load_config(source: str | Path | dict | Config, overrides: list[str] | None = None) -> Config:
    """Load and validate a config from a YAML file, a YAML string's dict, or a dict.

    ``overrides``: ``KEY=VALUE`` assignments applied before validation (see
    :func:`apply_overrides`), as ``regiontrack run --set`` passes them.

    Raises
    ------
    ConfigError
        Listing every problem with its key path.
    """
    if isinstance(source, Config):
        if not overrides:
            return source
        source = source.model_dump(mode="json")
    name = None
    if isinstance(source, (str, Path)):
        path = Path(source)
        name = str(path)
        if not path.is_file():
            raise ConfigError([("", f"no such config file: {path}")], name)
        try:
            data = read_yaml(path)
        except SourceError as exc:
            raise ConfigError([("", str(exc))], name) from None
        except OSError as exc:
            raise ConfigError([("", f"cannot read the file: {exc.strerror or exc}")], name) from None
    else:
        data = source
        try:
            check_size(data)
        except SourceError as exc:
            raise ConfigError([("", str(exc))], name) from None
    if data is None:
        raise ConfigError([("", "the config is empty")], name)
    if not isinstance(data, dict):
        raise ConfigError([("", f"the config must be a mapping of keys to values, not a {type(data).__name__}")],
                          name)
    if overrides:
        data = apply_overrides(data, overrides, name)
    data = _cap_duration(data)
    try:
        return Config.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc), name) from None
    except (ArithmeticError, RecursionError) as exc:   # a safety net: numbers the bounds above did not catch
        raise ConfigError([("", f"the config's numbers cannot be checked ({type(exc).__name__}: {exc})")],
                          name) from None


def _cap_duration(data: dict) -> dict:
    """``data`` with simulation.duration at most ``$REGIONTRACK_MAX_DURATION`` (when set)."""
    cap = os.environ.get(MAX_DURATION_ENV)
    simulation = data.get("simulation")
    if not cap or not isinstance(simulation, dict) or not isinstance(simulation.get("duration"), (int, float)):
        return data
    try:
        limit = float(cap)
    except ValueError:
        raise ConfigError([("", f"${MAX_DURATION_ENV} = {cap!r} is not a number of seconds")]) from None
    if simulation["duration"] <= limit:
        return data
    return {**data, "simulation": {**simulation, "duration": limit}}
