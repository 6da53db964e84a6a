"""The samples of a run and how it ended: :class:`Results`, saved as ``results.npz``."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["Results"]


@dataclass
class Results:
    """Samples of a run (one row per output time) and how the run ended."""

    t: np.ndarray
    x: np.ndarray
    outputs: dict[str, np.ndarray]
    parameter_names: list[str]
    status: str = "completed"            # completed | diverged | interrupted | failed
    message: str = ""
    timings: dict[str, float] = field(default_factory=dict)
    inside: np.ndarray | None = None     # per sample and region function, with tolerance
    entry_tolerance: float = 0.0
    #: dop853/auto: steps per method, switch times and reasons (metrics.json "integrator")
    integrator_log: dict = field(default_factory=dict)

    @property
    def eta(self):
        return self.x[:, :6]

    @property
    def v(self):
        return self.x[:, 6:12]

    @property
    def theta_hat(self):
        return self.x[:, 12:12 + len(self.parameter_names)]

    @property
    def extra_states(self):
        """States after theta_hat (the thrusts, with a thruster lag); empty otherwise."""
        return self.x[:, 12 + len(self.parameter_names):]

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays of ``results.npz``."""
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

    def save(self, path: str | Path) -> Path:
        """Write ``results.npz`` atomically (temporary file, then rename)."""
        path = Path(path)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **{k: v for k, v in self.arrays().items() if v is not None})
        os.replace(tmp, path)
        return path
