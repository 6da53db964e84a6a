"""The samples of a run and how it ended: :class:`Results`, saved as ``results.npz``.

A :class:`Results` holds the state x = [eta; v; theta_hat (; extra plant states)] and
every output of :func:`regiontrack.simulation.output_function` at the saved sample
times, the resolved config and the run's status.  Every component has a name
(python-control style):

>>> res["psi"]                          # doctest: +SKIP   (yaw, eta[5], rad)
>>> res.signal("tau.X")                 # doctest: +SKIP   (surge force, N)
>>> res.region_function("regions[1].psi")   # doctest: +SKIP   (f_i of that box face)
>>> res.between(5, 20).to_pandas()      # doctest: +SKIP

``results.npz`` records its own schema (array -> column names, units, meaning;
:data:`FORMAT_VERSION`), the resolved config and the timings, so
:func:`load_results` rebuilds the same object a run returned, bit for bit.
Files written before the schema existed (format 1) are refused with that reason.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .atomic import atomic_path
from .regions import COORDINATES, POSE_UNITS
from .state import ETA, StateLayout, V

if TYPE_CHECKING:   # (config imports nothing from here; the annotation only)
    from .config import Config

__all__ = ["Results", "ResultsFormatError", "load_results", "FORMAT_VERSION", "region_functions"]

#: version of the results.npz layout this module writes (1: before the schema was recorded)
FORMAT_VERSION = 2

VELOCITY_NAMES = ("u", "v", "w", "p", "q", "r")
VELOCITY_UNITS = ("m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s")
FORCE_NAMES = ("X", "Y", "Z", "K", "M", "N")
FORCE_UNITS = ("N", "N", "N", "N m", "N m", "N m")

#: arrays of results.npz that are not outputs of the output function
_STATE_KEYS = ("t", "eta", "v", "theta_hat", "extra_states")
_META_KEYS = ("inside_each", "inside", "parameter_names", "status", "message", "entry_tolerance",
              "schema", "config", "timings", "theta_true")
#: keys config.resolved.yaml adds to the config itself
_RESOLVED_META = ("regiontrack_version", "overrides")

#: (columns, units, meaning) of the arrays whose columns do not depend on the config
_FIXED = {
    "t": (["t"], ["s"], "sample time"),
    "eta": (list(COORDINATES), list(POSE_UNITS), "pose eta = [x y z phi theta psi], earth-fixed NED (eq. 1)"),
    "v": (list(VELOCITY_NAMES), list(VELOCITY_UNITS), "body velocity v = [u v w p q r] (eq. 1)"),
    "tau": (list(FORCE_NAMES), list(FORCE_UNITS), "commanded force and torque tau (eq. 17)"),
    "tau_applied": (list(FORCE_NAMES), list(FORCE_UNITS), "force and torque the plant receives"),
    "dxi": (list(COORDINATES), list(FORCE_UNITS), "region error dXi (eq. 10)"),
    "s": (list(VELOCITY_NAMES), list(VELOCITY_UNITS), "sliding vector s = v - v_r (eq. 13)"),
    "vr": (list(VELOCITY_NAMES), list(VELOCITY_UNITS), "reference velocity v_r (eq. 11)"),
    "eta_o": (list(COORDINATES), list(POSE_UNITS), "reference point eta_o(t)"),
    "V": (["V"], ["J"], "Lyapunov-like function V (eq. 20)"),
    "V_dot_bound": (["V_dot_bound"], ["W"], "right side of eq. (22), -s'Kv s - s'D s - alpha dXi'dXi"),
    "pitch_margin": (["pitch_margin"], ["1"], "cos(theta), distance from the Euler singularity"),
    "V_kinetic": (["V_kinetic"], ["J"], "s'Ms/2, the kinetic term of V"),
    "V_potential": (["V_potential"], ["J"], "P, the region potential (eq. 8)"),
    "V_parameter": (["V_parameter"], ["J"], "dTheta' Ld^-1 dTheta / 2, the parameter-error term of V"),
    "current": (["north", "east", "down"], ["m/s"] * 3, "ocean current, earth frame"),
    "inside": (["inside"], ["bool"], "inside every region function (with metrics.entry_tolerance)"),
}
#: per region function arrays: meaning and unit rule (see :func:`region_functions`)
_PER_FUNCTION = {
    "f": "region function f_i of the controller (<= 0 inside, eq. 4)",
    "grad_norm": "|df_i/d dEtaS| of the controller's functions",
    "task_f": "region function f_i of the config's regions (<= 0 inside)",
    "task_grad_norm": "|df_i/d eta| of the config's regions, world units",
    "inside_each": "inside region function i (f_i <= entry_tolerance |df_i/d eta|)",
}


class ResultsFormatError(ValueError):
    """A results.npz that cannot be read, with the reason and what to do."""


# ----------------------------------------------------------------------------- names
def region_functions(config) -> list[tuple[str, str, str]]:
    """(label, unit of f_i, unit of |grad f_i|) per region function, in the order of f.

    Labels are the config's key paths: ``regions[0].x`` for each coordinate of a box,
    ``regions[1] (sphere)`` for a one-function region (:meth:`regiontrack.regions.Region.labels`).
    """
    return [label for i, r in enumerate(config.regions) for label in r.to_region().labels(f"regions[{i}]")]


def _schema(results: Results) -> dict:
    """names, units and meaning of every array of :meth:`Results.arrays`."""
    arrays = {}
    config = results.config
    n_f = results.inside.shape[1] if results.inside is not None else results.outputs["task_f"].shape[1]
    if config is not None:
        functions = region_functions(config)
    else:
        functions = [(f"f[{i}]", "", "") for i in range(n_f)]
    labels = [f[0] for f in functions]
    try:
        from .model import ODIN_PARAMETERS
    except ImportError:  # pragma: no cover
        ODIN_PARAMETERS = {}
    for name, value in results.arrays().items():
        if value is None:
            continue
        if name in _FIXED:
            columns, units, meaning = _FIXED[name]
        elif name == "theta_hat":
            columns = list(results.parameter_names)
            units = [ODIN_PARAMETERS.get(p, (0, ""))[1] for p in columns]
            meaning = "adapted parameter estimates theta_hat (eq. 18)"
        elif name in _PER_FUNCTION:
            columns = labels
            if name in ("f", "task_f"):
                units = [f[1] for f in functions]
            elif name == "task_grad_norm":
                units = [f[2] for f in functions]
            elif name == "inside_each":
                units = ["bool"] * len(labels)
            else:
                units = [""] * len(labels)
            meaning = _PER_FUNCTION[name]
            if name in ("f", "grad_norm") and config is not None and config.controller.type == "point":
                meaning += " (the regions shrunk to their centre, controller.type point)"
            if value is not None and value.shape[1] != len(columns):   # e.g. a point tracker's f
                columns = [f"f[{i}]" for i in range(value.shape[1])]
                units = [""] * len(columns)
        elif name in ("thrust", "thrust_demand"):
            columns = [f"{name}[{j}]" for j in range(value.shape[1])]
            units = ["N"] * len(columns)
            meaning = "thrust per thruster" if name == "thrust" else "allocated thrust B^+ tau, before saturation"
        elif name == "extra_states":
            columns = [f"x[{results.state.extra.start + j}]" for j in range(value.shape[1])]
            if config is not None and config.plant.thrusters is not None:
                columns = [f"thrust[{j}]" for j in range(value.shape[1])]
            units = ["N"] * len(columns)
            meaning = "extra plant states (thruster thrusts with a lag)"
        elif name in ("parameter_names", "status", "message", "entry_tolerance"):
            continue
        else:
            width = 1 if value.ndim == 1 else value.shape[1]
            columns, units, meaning = [f"{name}[{j}]" for j in range(width)], [""] * width, ""
        arrays[name] = {"columns": list(columns), "units": list(units), "meaning": meaning}
    if results.theta_true is not None:
        arrays["theta_true"] = {**arrays["theta_hat"], "meaning": "the plant's true values of the adapted parameters"}
    return {"format": "regiontrack.results", "version": FORMAT_VERSION, "arrays": arrays}


# ----------------------------------------------------------------------------- results
@dataclass
class Results:
    """Samples of a run (one row per output time) and how the run ended.

    ``config`` is the resolved :class:`regiontrack.config.Config` (None if unknown),
    ``theta_true`` the plant's true adapted parameters.  :attr:`metrics` are those
    saved beside a loaded result, else computed from the samples on first use.
    """

    t: np.ndarray
    x: np.ndarray
    outputs: dict[str, np.ndarray]
    parameter_names: list[str]
    status: str = "completed"            # completed | diverged | interrupted | failed
    message: str = ""
    timings: dict[str, float] = field(default_factory=dict)
    inside: np.ndarray | None = None     # per sample and region function, with tolerance
    entry_tolerance: float = 0.0
    #: dop853/auto: steps per method, switch times and reasons; cvodes: its step counts (metrics.json "integrator")
    integrator_log: dict = field(default_factory=dict)
    config: Config | None = None         # the resolved Config
    theta_true: np.ndarray | None = None
    saved_metrics: dict | None = field(default=None, repr=False)

    @property
    def state(self) -> StateLayout:
        """Where eta, v, theta_hat and the extra states sit in the columns of x."""
        return StateLayout(len(self.parameter_names), self.x.shape[1] - len(self.parameter_names) - V.stop)

    @property
    def eta(self):
        return self.x[:, ETA]

    @property
    def v(self):
        return self.x[:, V]

    @property
    def theta_hat(self):
        return self.x[:, self.state.theta_hat]

    @property
    def extra_states(self):
        """States after theta_hat (the thrusts, with a thruster lag); empty otherwise."""
        return self.x[:, self.state.extra]

    @property
    def metrics(self) -> dict:
        """The run's metrics (:func:`regiontrack.metrics.compute_metrics`)."""
        if self.saved_metrics is None:
            if self.config is None:
                raise ValueError("metrics need the run's config (Results.config is None)")
            from .metrics import compute_metrics

            self.saved_metrics = compute_metrics(self.config, self)
        return self.saved_metrics

    # -- named signals
    @property
    def schema(self) -> dict:
        """Names, units and meaning of every saved array (also stored in results.npz)."""
        return _schema(self)

    def _index(self) -> dict[str, tuple[str, int]]:
        """signal name -> (array, column); full names 'array.column' and unique short names."""
        index: dict[str, tuple[str, int]] = {}
        arrays = self.schema["arrays"]
        for name, spec in arrays.items():
            if name == "theta_true":      # constants, not signals over time
                continue
            for j, column in enumerate(spec["columns"]):
                index[f"{name}.{column}"] = (name, j)
            if len(spec["columns"]) == 1:
                index[name] = (name, 0)
        # short names: the pose, the velocities (except 'v', the whole velocity) and the parameters
        for j, c in enumerate(COORDINATES):
            index[c] = ("eta", j)
        for j, c in enumerate(VELOCITY_NAMES):
            if c != "v":
                index[c] = ("v", j)
        for j, p in enumerate(self.parameter_names):
            index.setdefault(p, ("theta_hat", j))
        return index

    @property
    def signal_names(self) -> list[str]:
        """Every full signal name ('eta.x', 'tau.X', 'task_f.regions[1].psi', ...)."""
        return [f"{array}.{column}" for array, spec in self.schema["arrays"].items()
                if array not in ("t", "theta_true") for column in spec["columns"]]

    def unit(self, name: str) -> str:
        array, j = self._lookup(name)
        return self.schema["arrays"][array]["units"][j]

    def _lookup(self, name: str) -> tuple[str, int]:
        index = self._index()
        if name not in index:
            close = [n for n in index if name.lower() in n.lower()][:8]
            hint = f"; did you mean {', '.join(close)}?" if close else "; see Results.signal_names"
            raise KeyError(f"no signal named {name!r}{hint}")
        return index[name]

    def _array(self, name: str) -> np.ndarray:
        if name in ("t", "eta", "v", "theta_hat", "extra_states"):
            return getattr(self, name)
        if name in ("inside_each", "inside"):
            if self.inside is None:
                raise KeyError(f"{name}: these results have no 'inside' flags")
            return self.inside if name == "inside_each" else np.all(self.inside, axis=1)
        return self.outputs[name]

    def signal(self, name: str) -> np.ndarray:
        """One named component as a 1-D array over the samples, e.g. ``signal('tau.X')``."""
        array, j = self._lookup(name)
        values = self._array(array)
        return values if values.ndim == 1 else values[:, j]

    def __getitem__(self, name: str) -> np.ndarray:
        """A named signal (1-D), or a whole array by its results.npz name ('eta', 'tau', 'v')."""
        if name in ("eta", "v", "theta_hat", "extra_states") or (
                name in self.outputs and self.outputs[name].ndim == 2 and self.outputs[name].shape[1] != 1):
            return self._array(name)
        return self.signal(name)

    def region_function(self, label: str, what: str = "f") -> np.ndarray:
        """A region function of the config's regions by its key path.

        ``label``: ``regions[1].psi`` (a box coordinate) or ``regions[0]`` / ``regions[0] (sphere)``.
        ``what``: ``f`` (f_i, <= 0 inside), ``grad_norm`` (|df_i/d eta|), ``distance``
        (f_i / |df_i/d eta|, the first-order signed distance to the boundary, m or rad)
        or ``inside``.
        """
        labels = self.schema["arrays"]["task_f"]["columns"]
        matches = [i for i, lab in enumerate(labels) if lab == label or lab.split(" (")[0] == label]
        if not matches:
            raise KeyError(f"no region function {label!r}; the run has {', '.join(labels)}")
        i = matches[0]
        if what == "f":
            return self.outputs["task_f"][:, i]
        if what == "grad_norm":
            return self.outputs["task_grad_norm"][:, i]
        if what == "distance":
            return self.outputs["task_f"][:, i] / np.maximum(self.outputs["task_grad_norm"][:, i], 1e-300)
        if what == "inside":
            if self.inside is None:
                raise KeyError("inside: these results have no 'inside' flags")
            return self.inside[:, i]
        raise ValueError(f"what must be f, grad_norm, distance or inside, not {what!r}")

    # -- slicing and export
    def between(self, t_start: float, t_end: float) -> Results:
        """The samples with t_start <= t <= t_end (metrics are recomputed for the slice)."""
        keep = (self.t >= t_start - 1e-9) & (self.t <= t_end + 1e-9)
        if not keep.any():
            raise ValueError(f"no samples between {t_start} and {t_end} s (the run covers "
                             f"{self.t[0]:g}..{self.t[-1]:g} s)")
        return replace(self, t=self.t[keep], x=self.x[keep], outputs={k: v[keep] for k, v in self.outputs.items()},
                       inside=None if self.inside is None else self.inside[keep], saved_metrics=None)

    def to_pandas(self):
        """A DataFrame with one column per named signal ('eta.x', 'tau.X', ...), indexed by t [s].

        Units are in ``df.attrs['units']`` (column -> unit).
        """
        import pandas as pd

        columns, units = {}, {}
        for name, spec in self.schema["arrays"].items():
            if name in ("t", "theta_true"):
                continue
            values = self._array(name)
            values = values[:, None] if values.ndim == 1 else values
            for j, (c, u) in enumerate(zip(spec["columns"], spec["units"])):
                key = name if len(spec["columns"]) == 1 and c == name else f"{name}.{c}"
                columns[key] = values[:, j]
                units[key] = u
        df = pd.DataFrame(columns, index=pd.Index(self.t, name="t"))
        df.attrs["units"] = units
        df.attrs["status"] = self.status
        return df

    def to_csv(self, path: str | Path) -> Path:
        """Write :meth:`to_pandas` as CSV (full precision; header: t and the signal names)."""
        path = Path(path)
        self.to_pandas().to_csv(path, float_format="%.17g")
        return path

    # -- saving
    def arrays(self) -> dict[str, np.ndarray | None]:
        """The arrays of ``results.npz`` (without the schema and the config); None: not recorded."""
        out = {"t": self.t, "eta": self.eta, "v": self.v, "theta_hat": self.theta_hat}
        if self.extra_states.shape[1]:
            out["extra_states"] = self.extra_states
        out.update(self.outputs)
        out["inside_each"] = self.inside
        out["inside"] = self.inside.all(axis=1) if self.inside is not None else None
        out["parameter_names"] = np.array(self.parameter_names)
        out["status"] = np.array(self.status)
        out["message"] = np.array(self.message)
        out["entry_tolerance"] = np.array(self.entry_tolerance)
        return out

    def save(self, path: str | Path, compress: bool = False) -> Path:
        """Write ``results.npz`` atomically (temporary file, then rename).

        ``compress``: zlib-deflate the arrays (``np.savez_compressed``): ~20 % smaller
        files for ~15x the time (benchmarks/results_io.py).
        """
        path = Path(path)
        arrays = {k: v for k, v in self.arrays().items() if v is not None}
        arrays["schema"] = np.array(json.dumps(self.schema))
        if self.config is not None:
            arrays["config"] = np.array(json.dumps(self.config.model_dump(mode="json")))
        arrays["timings"] = np.array(json.dumps(self.timings))
        if self.theta_true is not None:
            arrays["theta_true"] = np.asarray(self.theta_true, dtype=float)
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            # numpy's stubs check **kwds against savez's own allow_pickle: bool; these are arrays by name
            (np.savez_compressed if compress else np.savez)(fh, **arrays)  # type: ignore[arg-type]
        return path


# ----------------------------------------------------------------------------- loading
def _resolved_config(data: dict, where: str):
    from .config import ConfigError, load_config

    data = {k: v for k, v in data.items() if k not in _RESOLVED_META}
    try:
        return load_config(data)
    except ConfigError as exc:
        raise ResultsFormatError(
            f"{where}: the config saved with these results does not validate with this regiontrack "
            f"version ({exc}); pass config= to load_results to read the arrays with a config of your own"
        ) from None


def load_results(path: str | Path, config=None) -> Results:
    """Load a run saved by ``regiontrack run`` (or :meth:`Results.save`).

    ``path``: the run's folder or its ``results.npz``.  The config is the one stored
    in the file, else ``config.resolved.yaml`` beside it (or ``config``, which wins);
    metrics come from ``metrics.json`` beside it when present.

    Raises
    ------
    ResultsFormatError
        Naming what is missing or unreadable and why.
    """
    path = Path(path)
    folder = path if path.is_dir() else path.parent
    file = path / "results.npz" if path.is_dir() else path
    if not file.is_file():
        raise ResultsFormatError(f"{file}: no such results file" + (
            " (the folder has no results.npz; was the run made with --no-save?)" if path.is_dir() else ""))
    try:
        npz = np.load(file, allow_pickle=False)
        data = {k: npz[k] for k in npz.files}
    except (OSError, ValueError, EOFError) as exc:
        raise ResultsFormatError(f"{file}: not a readable .npz file ({exc})") from None
    where = str(file)
    if "schema" not in data:
        raise ResultsFormatError(f"{where}: records no schema (results format 1, written before regiontrack "
                                 "0.1 recorded one); re-run the config to get a loadable file")
    schema = json.loads(str(data["schema"]))
    version = schema.get("version")
    if not isinstance(version, int) or version > FORMAT_VERSION:
        raise ResultsFormatError(
            f"{where}: written in results format {version}, newer than this regiontrack reads "
            f"({FORMAT_VERSION}); upgrade regiontrack to load it")
    required = ("t", "eta", "v", "theta_hat", "parameter_names", "status", "task_f")
    missing = [k for k in required if k not in data]
    if missing:
        raise ResultsFormatError(
            f"{where}: lacks {', '.join(missing)} (results format {version}); files of regiontrack "
            "before 0.1 did not record them: re-run the config to get a loadable file")
    if config is None and "config" in data:
        config = _resolved_config(json.loads(str(data["config"])), where)
    elif config is None and (folder / "config.resolved.yaml").is_file():
        import yaml

        config = _resolved_config(yaml.safe_load((folder / "config.resolved.yaml").read_text()),
                                  str(folder / "config.resolved.yaml"))
    elif config is not None:
        from .config import load_config

        config = load_config(config)
    if config is None:
        warnings.warn(f"{where}: no config stored or beside it; region-function names and metrics "
                      "are unavailable", stacklevel=2)
    names = [str(n) for n in data["parameter_names"]]
    blocks = [data["eta"], data["v"], data["theta_hat"]]
    if "extra_states" in data:
        blocks.append(data["extra_states"])
    x = np.hstack(blocks)
    outputs = {k: v for k, v in data.items() if k not in _STATE_KEYS + _META_KEYS}
    timings = json.loads(str(data["timings"])) if "timings" in data else {}
    metrics = None
    if (folder / "metrics.json").is_file():
        metrics = json.loads((folder / "metrics.json").read_text())
    theta_true = data.get("theta_true")
    return Results(t=data["t"], x=x, outputs=outputs, parameter_names=names, status=str(data["status"]),
                   message=str(data.get("message", "")), timings=timings,
                   inside=data.get("inside_each"), entry_tolerance=float(data.get("entry_tolerance", 0.0)),
                   config=config, theta_true=theta_true, saved_metrics=metrics)
