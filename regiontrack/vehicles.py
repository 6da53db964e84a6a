"""Vehicle presets: cited parameter sets shipped as data files (``regiontrack/presets/*.yaml``).

A preset gives, per physical parameter, its value, unit, source and table
(``m: {value: 13.5, unit: kg, source: vonbenzon2022, table: A1}``), the model
structure that combines them (see :class:`regiontrack.model.VehicleModel`),
the default adapted set, the hull radius and optionally the thruster layout.
A config selects one with ``vehicle.preset: bluerov2_heavy`` and may override
any number (``vehicle.parameters``), structure entry or thruster setting.

Presets: ``odin`` (the paper's vehicle, lumped form; what a config without a
preset uses), ``bluerov2_heavy`` (von Benzon et al. 2022, Table A1) and
``bluerov2_heavy_wu2018`` (Wu 2018, Tables 5.1-5.2).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from importlib import resources

import casadi as ca
import numpy as np
import yaml

from .expressions import parse_expression

__all__ = ["Preset", "PresetError", "PRESET_NAMES", "load_preset", "preset_names", "thruster_layout"]

#: the fields every cited number carries
CITATION_FIELDS = ("value", "unit", "source", "table")


class PresetError(ValueError):
    """A preset that does not exist or whose data file is malformed."""


@dataclass(frozen=True)
class Preset:
    """One vehicle preset (see the module docstring)."""

    name: str
    description: str
    sources: dict
    parameters: dict          # name -> {value, unit, source, table, meaning?}
    structure: dict
    adapted: list
    hull_radius: dict         # {value, unit, source, table}
    thrusters: dict | None

    @property
    def values(self) -> dict[str, float]:
        """Parameter values (SI), in the file's order (the order of the parameter vector)."""
        return {name: float(entry["value"]) for name, entry in self.parameters.items()}

    def info(self, name: str) -> tuple[str, str]:
        """(unit, meaning) of a parameter, the meaning falling back to its citation."""
        entry = self.parameters[name]
        meaning = entry.get("meaning") or f"{self.sources.get(entry['source'], entry['source'])}, {entry['table']}"
        return entry["unit"], meaning

    def thruster_settings(self, dead_band: bool = False) -> dict:
        """The preset's thrusters as ``plant.thrusters`` keys: positions, directions, limits and,
        with ``dead_band``, its dead band (an uncompensated ESC dead band is opt-in: set
        ``plant.thrusters.dead_band``; so is the thrust curve, :meth:`thrust_curve`)."""
        if self.thrusters is None:
            return {}
        positions, directions = thruster_layout(self.thrusters["groups"])
        out = {"positions": positions.tolist(), "directions": directions.tolist()}
        for key in ("limit", "reverse_limit") + (("dead_band",) if dead_band else ()):
            if key in self.thrusters:
                out[key] = float(self.thrusters[key]["value"])
        return out

    def thrust_curve(self) -> list[float] | None:
        """The preset's command -> thrust polynomial (coefficients of u^1, u^2, ...), if any."""
        entry = (self.thrusters or {}).get("thrust_curve")
        return None if entry is None else [float(c) for c in entry["value"]]


def preset_names() -> list[str]:
    """Names of the shipped presets."""
    folder = resources.files("regiontrack") / "presets"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))


def _number(value) -> float:
    """A number or a constant expression such as ``pi/2``."""
    if isinstance(value, (int, float)):
        return float(value)
    return float(ca.evalf(parse_expression(str(value), {})))


def thruster_layout(groups) -> tuple[np.ndarray, np.ndarray]:
    """(positions, directions), n x 3, of groups {r0, d0, alpha, beta}: r_j = R_z(alpha_j) r0,
    d_j = R_z(beta_j) d0 (the form in which the BlueROV2 Heavy geometry is published)."""
    positions: list[np.ndarray] = []
    directions: list[np.ndarray] = []
    for group in groups:
        r0, d0 = np.array([_number(x) for x in group["r0"]]), np.array([_number(x) for x in group["d0"]])
        for alpha, beta in zip(group["alpha"], group["beta"], strict=True):
            for angle, vector, out in ((alpha, r0, positions), (beta, d0, directions)):
                c, s = np.cos(_number(angle)), np.sin(_number(angle))
                out.append(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ vector)
    return np.array(positions), np.array(directions)


@functools.cache
def load_preset(name: str) -> Preset:
    """The preset ``name`` (a file ``regiontrack/presets/<name>.yaml``).

    Raises
    ------
    PresetError
        If there is no such preset or an entry lacks a citation field.
    """
    names = preset_names()
    if name not in names:
        raise PresetError(f"unknown vehicle preset {name!r}; the presets are {', '.join(names)}")
    text = (resources.files("regiontrack") / "presets" / f"{name}.yaml").read_text()
    data = yaml.safe_load(text)
    sources = data.get("sources", {})
    cited = dict(data["parameters"])
    cited["hull_radius"] = data["hull_radius"]
    for key in ("limit", "reverse_limit", "dead_band", "thrust_curve"):
        if key in (data.get("thrusters") or {}):
            cited[f"thrusters.{key}"] = data["thrusters"][key]
    for key, entry in cited.items():
        missing = [f for f in CITATION_FIELDS if f not in entry]
        if missing:
            raise PresetError(f"preset {name}: {key} lacks {missing} (every number needs value, unit, source, table)")
        if entry["source"] not in sources:
            raise PresetError(f"preset {name}: {key} cites {entry['source']!r}, which is not under 'sources'")
    return Preset(name=data["name"], description=data.get("description", ""), sources=sources,
                  parameters=data["parameters"], structure=data["structure"], adapted=list(data["adapted"]),
                  hull_radius=data["hull_radius"], thrusters=data.get("thrusters"))


PRESET_NAMES = ("odin", "bluerov2_heavy", "bluerov2_heavy_wu2018")
