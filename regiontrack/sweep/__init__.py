"""Sweeps and Monte Carlo studies: many runs of one config, batched in compiled C.

>>> import regiontrack as rt
>>> out = rt.run_sweep("configs/sweeps/cube_initial_poses.yaml", "results/sweeps/cube")   # doctest: +SKIP
>>> frame = rt.load_sweep("results/sweeps/cube")                                          # doctest: +SKIP

See docs/sweeps.md for the sweep file format and the execution options.
"""

_HOMES = {"SweepOutput": "runner", "run_sweep": "runner", "Sweep": "spec", "SweepFile": "spec",
          "is_sweep_file": "spec", "load_sweep_file": "spec", "run_config": "spec", "load_sweep": "store"}


def __getattr__(name):
    """Import on first use, so ``regiontrack`` commands that do not sweep do not pay for it."""
    if name in _HOMES:
        import importlib

        return getattr(importlib.import_module(f".{_HOMES[name]}", __name__), name)
    raise AttributeError(f"module 'regiontrack.sweep' has no attribute {name!r}")

__all__ = ["Sweep", "SweepFile", "SweepOutput", "is_sweep_file", "load_sweep", "load_sweep_file", "run_config",
           "run_sweep"]
