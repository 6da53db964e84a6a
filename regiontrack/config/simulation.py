"""The ``simulation``, ``metrics``, ``pipe`` and ``plots`` sections: how a run is integrated, judged and drawn."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from .errors import Problem, Problems
from .fields import MAX_CHUNK_SAMPLES, MAX_SAMPLES, MAX_STEPS_PER_SAMPLE, FiniteFloat, PositiveFloat, _entries, _Strict

__all__ = ["SanityConfig", "SimulationConfig", "MetricsConfig", "PipeConfig", "PlotConfig"]


class SanityConfig(_Strict):
    """Bounds past which a run is declared divergent (and stopped).

    All are checked at every saved sample (``simulation.output_step``). With RK4,
    finiteness of the state, the pitch singularity (|cos theta| < 1e-3 or theta
    crossing +-90 deg) and ``max_speed`` are also checked after every integration
    step inside the compiled loop, so a transient between two samples is caught
    with the time of the step.
    """

    max_position_error: PositiveFloat = 1e3   # m, |eta_1..3 - eta_o|
    max_speed: PositiveFloat = 1e3            # m/s or rad/s, |v_i|
    max_parameter: PositiveFloat = 1e8        # |theta_hat_i|


class SimulationConfig(_Strict):
    duration: PositiveFloat
    #: rk4 (fixed step), cvodes (BDF), dop853 (compiled embedded RK 8(5,3)), auto (dop853, switching
    #: to CVODES BDF while Hairer's test says stiff); regiontrack run replaces an rk4 certain to diverge by auto
    integrator: Literal["rk4", "cvodes", "dop853", "auto"] = "rk4"
    step: PositiveFloat = 1e-3          # s, RK4 step
    output_step: PositiveFloat = 0.01   # s, sampling of the saved results
    rtol: Annotated[float, Field(gt=0, lt=1)] = 1e-8          # cvodes, dop853, auto: relative
    atol: Annotated[float, Field(gt=0, le=1)] = 1e-8          # cvodes, dop853, auto: absolute (m, rad, m/s, ...)
    max_num_steps: Annotated[int, Field(gt=0, le=10**10)] = 10_000_000   # cvodes, per output interval
    #: s of simulated time per call into C (default: 1 s for rk4, 5 s for cvodes, whose BDF
    #: history restarts at every chunk)
    chunk: PositiveFloat | None = None
    sanity: SanityConfig = Field(default_factory=SanityConfig)

    @model_validator(mode="after")
    def _steps(self):
        if self.chunk is None:
            self.chunk = 1.0 if self.integrator == "rk4" else 5.0
        if self.integrator == "rk4":
            ratio = self.output_step / self.step
            if not ratio <= MAX_STEPS_PER_SAMPLE:
                raise Problems(Problem("step", f"{self.step} s is {ratio:.3g} RK4 steps per output_step "
                                               f"({self.output_step} s); at most {MAX_STEPS_PER_SAMPLE:g}"))
            if abs(ratio - round(ratio)) > 1e-9 * ratio:
                raise Problems(Problem("output_step", f"{self.output_step} must be a multiple of step ({self.step})"))
        if self.output_step > self.duration:
            raise Problems(Problem("output_step", f"{self.output_step} exceeds duration ({self.duration})"))
        samples = self.duration / self.output_step
        if not samples <= MAX_SAMPLES:
            raise Problems(Problem("duration", f"{self.duration:g} s at output_step {self.output_step:g} s is "
                                               f"{samples:.3g} saved samples; at most {MAX_SAMPLES:g} (raise "
                                               "output_step or shorten the run)"))
        chunk_samples = self.chunk / self.output_step
        if not chunk_samples <= MAX_CHUNK_SAMPLES:
            raise Problems(Problem("chunk", f"{self.chunk:g} s is {chunk_samples:.3g} samples per call into C, whose "
                                            f"memory grows with it; at most {MAX_CHUNK_SAMPLES:g} (chunk <= "
                                            f"{MAX_CHUNK_SAMPLES * self.output_step:g} s)"))
        if abs(samples - round(samples)) > 1e-9 * samples:
            raise Problems(Problem("duration", f"{self.duration} s is not a whole number of output steps "
                                               f"({self.output_step} s)"))
        return self


class MetricsConfig(_Strict):
    #: distance-like tolerance for "inside": f_i <= entry_tolerance * |grad f_i| (m or rad)
    entry_tolerance: PositiveFloat = 1e-3


class PipeConfig(_Strict):
    """A pipe of two diameters joined at x = joint_x, for plots and the clearance metric."""

    large_diameter: PositiveFloat
    small_diameter: PositiveFloat
    joint_x: FiniteFloat
    center: Annotated[list[FiniteFloat], _entries(2, "y, z of the axis")] = Field(
        default_factory=lambda: [-2.0, 3.0])  # (y, z) of the axis
    x_start: FiniteFloat = 8.0
    x_end: FiniteFloat = -2.0


class PlotConfig(_Strict):
    #: s; one snapshot figure per instant (default: four evenly spaced)
    instants: list[FiniteFloat] = Field(default_factory=list)
    #: draw the NED z axis increasing upward, as the paper's figures do (default: depth downward)
    z_up: bool = False
    error_window: PositiveFloat | None = None   # s shown in the error plots (paper: 20 s)
    pdf: bool = False

