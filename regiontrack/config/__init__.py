"""Experiment configuration: a YAML schema validated with pydantic.

Every problem in a config is reported at once, each with its key path
(``regions[1].radius``) and the reason; see :class:`ConfigError`.
Defaults are filled in, so ``Config.model_dump()`` is the resolved config a
run saves for reproducibility.

The package, by concept:

- ``schema.py``: :class:`Config`, the top level; one module per section beside it: ``vehicle.py``
  (vehicle, adaptation), ``regions.py``, ``controller.py``, ``reference.py`` (reference,
  initial_state), ``simulation.py`` (simulation, metrics, pipe, plots), ``plant.py``, ``fleet.py``;
  ``fields.py``: the field types and limits they share;
- ``checks.py``: the semantic checks across sections (typed problems with key paths);
- ``errors.py``: :class:`Problem`, :class:`ConfigError`, pydantic errors -> (key path, reason);
- ``loader.py``: :func:`load_config`; ``overrides.py``: :func:`apply_overrides` (``--set``).
"""

from .controller import ControllerConfig, DampingScheduleConfig, PointConfig, SlidingModeConfig
from .errors import ConfigError, Problem, Problems, format_validation_error
from .fields import (
                     MAX_CHUNK_SAMPLES,
                     MAX_MAGNITUDE,
                     MAX_REGIONS,
                     MAX_SAMPLES,
                     MAX_STEPS_PER_SAMPLE,
                     NAME_PATTERN,
                     Coordinate,
                     Expression,
                     FiniteFloat,
                     NonNegativeSix,
                     PositiveFloat,
                     PositiveSix,
                     _evaluate_constant,
                     check_safe_name,
)
from .fleet import FleetConfig, FleetInitialConfig, FleetVehicleConfig
from .loader import MAX_DURATION_ENV, load_config
from .overrides import apply_overrides
from .plant import CurrentConfig, GaussMarkovConfig, PlantConfig, ThrusterConfig
from .reference import InitialStateConfig, ReferenceConfig, WaypointsConfig
from .regions import (
                     REGION_TYPES,
                     BoxConfig,
                     CylinderConfig,
                     DepthBandConfig,
                     EllipsoidConfig,
                     HalfSpaceConfig,
                     IntersectionConfig,
                     RegionConfig,
                     SphereConfig,
)
from .schema import Config
from .simulation import MetricsConfig, PipeConfig, PlotConfig, SanityConfig, SimulationConfig
from .vehicle import (
                     AdaptationConfig,
                     HydrostaticsConfig,
                     LeakageConfig,
                     ProjectionConfig,
                     RigidBodyConfig,
                     StructureConfig,
                     VehicleConfig,
)

__all__ = ["AdaptationConfig", "BoxConfig", "Config", "ConfigError", "ControllerConfig", "Coordinate",
           "CurrentConfig", "CylinderConfig", "DampingScheduleConfig", "DepthBandConfig", "EllipsoidConfig",
           "Expression", "FiniteFloat", "FleetConfig", "FleetInitialConfig", "FleetVehicleConfig",
           "GaussMarkovConfig", "HalfSpaceConfig", "HydrostaticsConfig", "InitialStateConfig", "IntersectionConfig",
           "LeakageConfig", "MAX_CHUNK_SAMPLES", "MAX_DURATION_ENV", "MAX_MAGNITUDE", "MAX_REGIONS", "MAX_SAMPLES",
           "MAX_STEPS_PER_SAMPLE", "MetricsConfig", "NAME_PATTERN", "NonNegativeSix", "PipeConfig", "PlantConfig",
           "PlotConfig", "PointConfig", "PositiveFloat", "PositiveSix", "Problem", "Problems", "ProjectionConfig",
           "REGION_TYPES", "ReferenceConfig", "RegionConfig", "RigidBodyConfig", "SanityConfig", "SimulationConfig",
           "SlidingModeConfig", "SphereConfig", "StructureConfig", "ThrusterConfig", "VehicleConfig",
           "WaypointsConfig", "apply_overrides", "check_safe_name", "format_validation_error", "load_config",
           "_evaluate_constant"]
