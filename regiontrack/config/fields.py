"""The field types of the config schema: numbers with bounds, expressions, names, and the limits
that bound a run's memory and work."""

from __future__ import annotations

import re
from typing import Annotated, Literal

import casadi as ca
from pydantic import AfterValidator, BaseModel, ConfigDict, Field

from ..expressions import ExpressionError, parse_expression

Coordinate = Literal["x", "y", "z", "phi", "theta", "psi"]
Expression = float | str
#: no config number is physical beyond this magnitude; the bound keeps squares, products and
#: fourth powers of config numbers finite in double precision (1.35e154 squared overflows)
MAX_MAGNITUDE = 1e30
PositiveFloat = Annotated[float, Field(gt=0, le=MAX_MAGNITUDE, allow_inf_nan=False)]
FiniteFloat = Annotated[float, Field(ge=-MAX_MAGNITUDE, le=MAX_MAGNITUDE, allow_inf_nan=False)]
#: limits that bound a run's memory and the work of one sample (see SimulationConfig)
MAX_SAMPLES = 2_000_000          # saved samples of a run (duration / output_step)
MAX_CHUNK_SAMPLES = 100_000      # samples per call into C (chunk / output_step)
MAX_STEPS_PER_SAMPLE = 1_000_000  # RK4 steps per saved sample (output_step / step)
MAX_REGIONS = 500                # region entries in a list (each is compiled into every RK4 step)
#: a name that enters file paths, C identifiers and C comments
NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$"


def _entries(n: int, meaning: str):
    """A validator: the list has exactly ``n`` entries (``meaning`` names them in the message)."""

    def check(value):
        if value is not None and len(value) != n:
            raise ValueError(f"needs {n} entries ({meaning}), got {len(value)}")
        return value

    return AfterValidator(check)


#: one positive number per degree of freedom, e.g. a gain
PositiveSix = Annotated[list[PositiveFloat], _entries(6, "surge, sway, heave, roll, pitch, yaw")]
#: six non-negative numbers, one per degree of freedom (a damping gain that may be zero)
NonNegativeSix = Annotated[list[Annotated[float, Field(ge=0, allow_inf_nan=False)]],
                           _entries(6, "surge, sway, heave, roll, pitch, yaw")]


class _Strict(BaseModel):
    # strict: a number must be a number ("1.5", true and Unicode digits are not silently converted)
    model_config = ConfigDict(extra="forbid", validate_default=True, strict=True)


def _check_expression(value, variables: tuple[str, ...]):
    symbols = {name: ca.SX.sym(name) for name in variables}
    try:
        parse_expression(value, symbols)
    except ExpressionError as exc:
        raise ValueError(str(exc)) from None
    return value


def _evaluate_constant(value) -> float:
    expr = parse_expression(value, {})
    return float(ca.evalf(expr))


def check_safe_name(value: str) -> str:
    """A name that enters file paths, C identifiers and C comments: 1-64 ASCII letters, digits, '_', '-'."""
    if not re.fullmatch(NAME_PATTERN, value):
        raise ValueError(f"{value[:80]!r} is not a safe name: use 1-64 ASCII letters, digits, '_' or '-', "
                         "starting with a letter or digit (it names the output folder results/<name> and "
                         "the compiled library)")
    return value
