"""The CVODES stepper (``simulation.integrator: cvodes``): a chunk per call, BDF over the compiled right side."""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..compiled import CompiledLibrary
from ..config import SimulationConfig

__all__ = ["CvodesChunks"]

#: CasADi's names of the CVODES counters -> the names of :attr:`CvodesChunks.statistics`
COUNTERS = {"nsteps": "steps", "nfevals": "rhs_evaluations", "nlinsetups": "jacobian_setups"}


class CvodesChunks:
    """``stepper(xt) -> rows``: the next chunk of samples of [x; t], integrated by CVODES (BDF) from
    the chunk's start with the compiled ``cvodes_rhs`` (see :func:`regiontrack.simulation.cvodes_rhs`).

    ``integrator`` is the CasADi integrator (its ``stats()`` describe the last chunk);
    :attr:`statistics` sums its counters over every chunk integrated so far.
    """

    def __init__(self, library: CompiledLibrary, sim: SimulationConfig, samples_per_chunk: int,
                 p: np.ndarray | None = None):
        self.grid = sim.output_step * np.arange(1, samples_per_chunk + 1)
        self.p = p
        self.integrator = ca.integrator(
            "chunk", "cvodes", library["cvodes_rhs"], 0.0, self.grid,
            {"abstol": sim.atol, "reltol": sim.rtol, "max_num_steps": sim.max_num_steps,
             "linear_solver": "csparse", "newton_scheme": "direct"},
        )
        self.chunks = 0
        self.totals = dict.fromkeys(COUNTERS.values(), 0)

    def __call__(self, xt: np.ndarray) -> np.ndarray:
        t0 = float(xt[-1])
        try:
            with np.errstate(all="ignore"):
                xf = np.array(self.integrator(x0=xt[:-1], p=np.r_[t0, self.p] if self.p is not None else t0)["xf"])
        finally:
            self._count()
        return np.vstack([xf, t0 + self.grid]).T

    def _count(self) -> None:
        try:
            stats = self.integrator.stats()
        except RuntimeError:                     # no statistics of a call that failed early
            stats = {}
        self.chunks += 1
        for casadi_name, name in COUNTERS.items():
            self.totals[name] += int(stats.get(casadi_name, 0))

    @property
    def statistics(self) -> dict:
        """CVODES steps, right-hand-side evaluations and Jacobian setups summed over the chunks."""
        return {**self.totals, "chunks": self.chunks}

    def report(self) -> dict:
        """The record for ``Results.integrator_log`` and metrics.json's ``integrator``."""
        return {"method": "cvodes", "cvodes": self.statistics}
