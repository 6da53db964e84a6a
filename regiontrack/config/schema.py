"""The config file's top level, :class:`Config`: one key per section, in the order of a config file.

The sections' schemas live beside it (``vehicle.py``, ``regions.py``, ``controller.py``,
``reference.py``, ``simulation.py``, ``plant.py``, ``fleet.py``); the checks across sections are in
``checks.py``. ``docs/config.md`` is rendered from these classes (``python -m regiontrack.config_docs``).
"""

from __future__ import annotations

from typing import Annotated

from pydantic import Field, field_validator, model_validator

from ..vehicles import PresetError, load_preset
from .checks import config_problems
from .controller import ControllerConfig
from .errors import Problems
from .fields import MAX_REGIONS, _Strict, check_safe_name
from .fleet import FleetConfig
from .plant import PlantConfig
from .reference import InitialStateConfig, ReferenceConfig
from .regions import RegionConfig
from .simulation import MetricsConfig, PipeConfig, PlotConfig, SimulationConfig
from .vehicle import AdaptationConfig, VehicleConfig

__all__ = ["Config"]


class Config(_Strict):
    """A whole experiment."""

    #: names the default output folder results/<name> and the compiled library: 1-64 ASCII
    #: letters, digits, '_' or '-', starting with a letter or digit
    name: str = "experiment"
    description: Annotated[str, Field(max_length=10_000)] = ""
    vehicle: VehicleConfig = Field(default_factory=VehicleConfig)
    adaptation: AdaptationConfig = Field(default_factory=AdaptationConfig)
    controller: ControllerConfig
    reference: ReferenceConfig
    regions: list[RegionConfig] = Field(min_length=1, max_length=MAX_REGIONS)
    initial_state: InitialStateConfig
    simulation: SimulationConfig
    metrics: MetricsConfig = Field(default_factory=MetricsConfig)
    pipe: PipeConfig | None = None
    plots: PlotConfig = Field(default_factory=PlotConfig)
    plant: PlantConfig = Field(default_factory=PlantConfig)
    fleet: FleetConfig | None = None   # a group of vehicles (regiontrack.fleet)
    #: numbers that are runtime parameters (an input p of the compiled functions), as key paths:
    #: ``[controller.Kv, regions[0].half_widths, reference.waypoints]``; see :mod:`regiontrack.parametric`
    parameters: list[str] = Field(default_factory=list)

    @model_validator(mode="before")
    @classmethod
    def _preset_defaults(cls, data):
        """A vehicle preset also supplies the default adapted set and, for ``plant.thrusters``
        without positions, its thruster layout, limits and dead band."""
        vehicle = data.get("vehicle") if isinstance(data, dict) else None
        if not isinstance(vehicle, dict) or vehicle.get("preset") is None:
            return data
        try:
            preset = load_preset(str(vehicle["preset"]))
        except PresetError:
            return data   # reported at vehicle.preset
        data = dict(data)
        adaptation = data.get("adaptation")
        if adaptation is None or isinstance(adaptation, dict):
            data["adaptation"] = {"parameters": list(preset.adapted), **(adaptation or {})}
        plant = data.get("plant")
        if isinstance(plant, dict) and isinstance(plant.get("thrusters"), dict):
            thrusters = plant["thrusters"]
            if thrusters.get("positions") is None and thrusters.get("directions") is None and preset.thrusters:
                data["plant"] = {**plant, "thrusters": {**preset.thruster_settings(), **thrusters}}
        return data

    @field_validator("name")
    @classmethod
    def _safe_name(cls, value):
        return check_safe_name(value)

    @model_validator(mode="after")
    def _cross_checks(self):
        problems = config_problems(self)
        if problems:
            raise Problems(problems)
        return self
