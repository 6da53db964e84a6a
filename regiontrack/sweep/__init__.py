"""Sweeps and Monte Carlo studies: many runs of one config, batched in compiled C.

>>> import regiontrack as rt
>>> out = rt.run_sweep("configs/sweeps/cube_initial_poses.yaml", "results/sweeps/cube")   # doctest: +SKIP
>>> frame = rt.load_sweep("results/sweeps/cube")                                          # doctest: +SKIP

See docs/sweeps.md for the sweep file format and the execution options.
"""

from .runner import SweepOutput, run_sweep
from .spec import Sweep, SweepFile, is_sweep_file, load_sweep_file, run_config
from .store import load_sweep

__all__ = ["Sweep", "SweepFile", "SweepOutput", "is_sweep_file", "load_sweep", "load_sweep_file", "run_config",
           "run_sweep"]
