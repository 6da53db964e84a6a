"""The whitelist expression parser against NumPy / Python arithmetic."""

import math

import casadi as ca
import numpy as np
import pytest

from regiontrack.expressions import ExpressionError, parse_expression

T = ca.SX.sym("t")
X = ca.SX.sym("x")
VARS = {"t": T, "x": X}


def value(text, t=0.7, x=-1.3):
    expr = parse_expression(text, VARS)
    return float(ca.Function("e", [T, X], [expr])(t, x))


# (text, NumPy reference as a function of t and x)
VALID = [
    ("1 + 2 * 3", lambda t, x: 7.0),
    ("(1 + 2) * 3", lambda t, x: 9.0),
    ("10 - 4 - 3", lambda t, x: 3.0),                      # left-assoc minus
    ("24 / 4 / 3", lambda t, x: 2.0),                      # left-assoc division
    ("2 - 3 * 4 / 6 + 1", lambda t, x: 2 - 3 * 4 / 6 + 1),
    ("-3", lambda t, x: -3.0),
    ("--3", lambda t, x: 3.0),
    ("-+-3", lambda t, x: 3.0),
    ("-2^2", lambda t, x: -4.0),                           # ^ binds tighter than unary minus
    ("(-2)^2", lambda t, x: 4.0),
    ("2^3^2", lambda t, x: 512.0),                         # right-assoc: 2^(3^2)
    ("(2^3)^2", lambda t, x: 64.0),
    ("2^-1", lambda t, x: 0.5),
    ("2**-1", lambda t, x: 0.5),
    ("2**3**2", lambda t, x: 512.0),
    ("2^-1^2", lambda t, x: 2.0 ** -(1.0**2)),
    ("3 * 2^2", lambda t, x: 12.0),
    ("-t^2", lambda t, x: -(t**2)),
    ("pi", lambda t, x: np.pi),
    ("pi/18", lambda t, x: np.pi / 18),
    ("-pi/12", lambda t, x: -np.pi / 12),
    ("1e3", lambda t, x: 1000.0),
    ("1.5E-2", lambda t, x: 0.015),
    ("2.5e+1", lambda t, x: 25.0),
    (".5", lambda t, x: 0.5),
    ("5.", lambda t, x: 5.0),
    ("  3  ", lambda t, x: 3.0),
    ("5 + sin(0.1*t)", lambda t, x: 5 + np.sin(0.1 * t)),
    ("-2 + cos(0.1*t)", lambda t, x: -2 + np.cos(0.1 * t)),
    ("3 + 0.05*t", lambda t, x: 3 + 0.05 * t),
    ("1 + 0.1*t", lambda t, x: 1 + 0.1 * t),
    ("tan(t) + exp(-t) - log(2 + t)", lambda t, x: np.tan(t) + np.exp(-t) - np.log(2 + t)),
    ("sqrt(abs(x)) * tanh(x)", lambda t, x: np.sqrt(abs(x)) * np.tanh(x)),
    ("sin(cos(t)^2)", lambda t, x: np.sin(np.cos(t) ** 2)),
    ("t*x - x/t", lambda t, x: t * x - x / t),
    ("((t))", lambda t, x: t),
]


@pytest.mark.parametrize("text, ref", VALID, ids=[v[0] for v in VALID])
def test_valid_expressions_match_numpy(text, ref):
    for t, x in [(0.7, -1.3), (3.1, 0.4), (-0.2, 2.5)]:
        assert value(text, t, x) == pytest.approx(ref(t, x), rel=1e-14, abs=1e-14)


def test_plain_numbers_are_accepted():
    assert float(ca.evalf(parse_expression(3, {}))) == 3.0
    assert float(ca.evalf(parse_expression(-2.5, {}))) == -2.5
    for bad in (float("nan"), float("inf"), True):
        with pytest.raises(ExpressionError):
            parse_expression(bad, {})


def test_expression_is_a_function_of_its_variable():
    # the derivative of the parsed expression is the analytic one
    expr = parse_expression("5 + sin(0.1*t) + t^3", {"t": T})
    d = ca.Function("d", [T], [ca.jacobian(expr, T)])
    for t in (0.0, 1.5, 40.0):
        assert float(d(t)) == pytest.approx(0.1 * math.cos(0.1 * t) + 3 * t**2, rel=1e-14)


# (text, a fragment the message must contain: the offending text)
INVALID = [
    ("__import__('os')", "__import__"),
    ("t.__class__", "."),
    ("t.__class__", "__class__"),
    ("os", "os"),
    ("x_unknown + 1", "x_unknown"),
    ("eval(1)", "eval"),
    ("open(t)", "open"),
    ("t; 1", ";"),
    ("lambda: 1", ":"),
    ("lambda t: t", "lambda"),
    ("", "empty"),
    ("   ", "empty"),
    ("(1 + 2", "')'"),
    ("1 + 2)", "')'"),
    ("((t)", "')'"),
    ("sin t", "sin"),
    ("sin", "sin"),
    ("1 +", "end"),
    ("2 3", "3"),
    ("t(1)", "t"),
    ("1 , 2", ","),
    ("[1]", "["),
    ("t == 1", "="),
    ("'a'", "'"),
    ("2 ^", "end"),
    ("* 2", "*"),
]


@pytest.mark.parametrize("text, fragment", INVALID, ids=[f"{v[0]!r}" for v in INVALID])
def test_invalid_expressions_raise_naming_the_text(text, fragment):
    with pytest.raises(ExpressionError) as info:
        parse_expression(text, VARS)
    message = str(info.value)
    assert repr(text) in message or text in message  # the whole expression is quoted
    assert fragment in message                        # and the offending piece is named
    assert info.value.text == text


def test_expression_error_is_a_value_error():
    assert issubclass(ExpressionError, ValueError)


def test_only_declared_variables_are_names():
    # 't' is not allowed where no variable is declared (e.g. initial pose entries)
    with pytest.raises(ExpressionError, match="'t'"):
        parse_expression("1 + t", {})
    assert float(ca.evalf(parse_expression("pi/2", {}))) == pytest.approx(np.pi / 2, rel=1e-15)


def test_numbers_that_overflow_are_rejected():
    with pytest.raises(ExpressionError, match="1e400"):
        parse_expression("1 + 1e400*t", VARS)
