"""What the runner needs of a system: :class:`SimulatedSystem`.

:class:`regiontrack.system.System` (one vehicle) and :class:`regiontrack.fleet.FleetSystem` (a
group) both satisfy it, so :class:`regiontrack.simulation.Simulator` runs either through the same
compiled loop.  What differs between them (the sample outputs, the per-step watch, the divergence
checks, the state names) is chosen by the simulator class: ``Simulator`` for a ``System``,
``FleetSimulator`` for a ``FleetSystem``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import casadi as ca
import numpy as np

if TYPE_CHECKING:
    from ..config import Config
    from ..parametric import ParameterLayout

__all__ = ["ReferenceLaw", "SimulatedSystem"]


class ReferenceLaw(Protocol):
    """The symbols of a control law the runner reads: time and the reference point eta_o(t) (eq. 5)."""

    @property
    def t(self) -> ca.SX: ...

    @property
    def eta_o(self) -> ca.SX: ...


class SimulatedSystem(Protocol):
    """A built closed loop x' = closed_loop(t, x[, p]) as the runner sees it.

    Attributes
    ----------
    config : Config
        The resolved config (``simulation`` settings, ``metrics.entry_tolerance``, the name).
    nx : int
        Length of the state x.
    n_p : int
        Number of runtime parameters p (0: the functions take no p).
    x0 : numpy.ndarray
        x(0) at the config's values.
    build_seconds : float
        Time the symbolic build took (recorded in the timings).
    closed_loop : casadi.Function
        ``(t, x[, p]) -> x_dot``.
    law : ReferenceLaw
        Its ``t`` and ``eta_o`` give the reference point for the position sanity check.
    parameter_names, extra_state_names : list of str
        Names of the adapted parameters and of the states after them (for messages).
    theta_true : numpy.ndarray
        The plant's true adapted parameters (recorded with the results).
    p : casadi.SX
        The runtime-parameter symbol (empty without runtime parameters).
    parameter_layout : ParameterLayout
        Where each runtime parameter sits in p (empty without runtime parameters).
    """

    @property
    def config(self) -> Config: ...

    @property
    def nx(self) -> int: ...

    @property
    def n_p(self) -> int: ...

    @property
    def x0(self) -> np.ndarray: ...

    @property
    def build_seconds(self) -> float: ...

    @property
    def closed_loop(self) -> ca.Function: ...

    @property
    def law(self) -> ReferenceLaw: ...

    @property
    def parameter_names(self) -> list[str]: ...

    @property
    def extra_state_names(self) -> list[str]: ...

    @property
    def theta_true(self) -> np.ndarray: ...

    @property
    def p(self) -> ca.SX: ...

    @property
    def parameter_layout(self) -> ParameterLayout: ...

    def x0_for(self, p=None) -> np.ndarray:
        """x(0) for runtime parameters p (default: the config's)."""
        ...

    def output_function(self) -> ca.Function:
        """``outputs(t, x[, p])``: what a result file records at one sample."""
        ...
