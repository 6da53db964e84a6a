"""regiontrack: adaptive region tracking control for AUVs (Li, Hou & Cheah, ICARCV 2010).

>>> import regiontrack as rt
>>> system = rt.build(rt.load_config("configs/paper_cube.yaml"))   # doctest: +SKIP
"""

from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _version

from .config import Config, ConfigError, load_config
from .results import Results, ResultsFormatError, load_results
from .system import System, build

try:
    __version__ = _version("regiontrack")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0+unknown"


def __getattr__(name):
    if name in ("run_sweep", "load_sweep"):   # imported on first use: `regiontrack run` does not pay for it
        from . import sweep

        return getattr(sweep, name)
    raise AttributeError(f"module 'regiontrack' has no attribute {name!r}")


__all__ = ["Config", "ConfigError", "Results", "ResultsFormatError", "System", "build", "load_config",
           "load_results", "load_sweep", "run_sweep", "__version__"]
