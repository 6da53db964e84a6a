"""Region-based shape control of a group of AUVs on full 6-DOF models (docs/fleet.md).

>>> from regiontrack.fleet import build_fleet, FleetSimulator   # doctest: +SKIP
>>> results = FleetSimulator(build_fleet("configs/fleet_sphere.yaml")).run()   # doctest: +SKIP
"""

from .law import FleetVehicle, GroupLaw, PairTerm, build_group_law, group_lyapunov, pair_potential
from .packing import packing_warnings, region_capacity
from .system import FleetSystem, build_fleet, check_fleet_config

__all__ = ["FleetVehicle", "GroupLaw", "PairTerm", "build_group_law", "group_lyapunov", "pair_potential",
           "FleetSystem", "build_fleet", "check_fleet_config", "packing_warnings", "region_capacity"]
