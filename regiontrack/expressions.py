"""Safe parsing of user expressions such as ``"5 + sin(0.1*t)"`` into CasADi.

Configs describe the moving reference eta_o(t) and the scaling S(t) of the
paper's eq. (5) as strings.  They are parsed by a small recursive-descent
parser with a fixed whitelist -- numbers, the named variables (``t`` by
default), ``+ - * / ^`` (``**`` is accepted as ``^``), parentheses, ``pi``
and the functions in :data:`FUNCTIONS` -- and never handed to Python's
``eval``.

Grammar (``^`` binds tighter than unary minus, and is right-associative)::

    expr   := term (('+' | '-') term)*
    term   := unary (('*' | '/') unary)*
    unary  := ('+' | '-') unary | power
    power  := atom ('^' unary)?
    atom   := NUMBER | NAME | NAME '(' expr ')' | '(' expr ')'
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping

import casadi as ca

__all__ = ["ExpressionError", "FUNCTIONS", "parse_expression", "expression_names"]

#: Whitelisted functions, each of one argument.
FUNCTIONS = {
    "sin": ca.sin,
    "cos": ca.cos,
    "tan": ca.tan,
    "exp": ca.exp,
    "log": ca.log,
    "sqrt": ca.sqrt,
    "abs": ca.fabs,
    "tanh": ca.tanh,
}

#: Longest expression accepted (characters).
MAX_LENGTH = 2000

#: Named constants.
CONSTANTS = {"pi": math.pi}

_TOKEN = re.compile(   # ASCII: no Unicode digits or letters in numbers and names
    r"\s*(?:"
    r"(?P<number>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)"
    r"|(?P<name>[A-Za-z_][A-Za-z_0-9]*)"
    r"|(?P<op>\*\*|[-+*/^(),])"
    r")", re.ASCII
)


class ExpressionError(ValueError):
    """An expression string that the whitelist parser rejects."""

    def __init__(self, text: str, reason: str, position: int | None = None):
        where = "" if position is None else f" at position {position}"
        super().__init__(f"cannot parse expression {text!r}: {reason}{where}")
        self.text = text
        self.reason = reason
        self.position = position


def _tokenize(text: str) -> list[tuple[str, str, int]]:
    tokens = []
    pos = 0
    stripped_end = len(text.rstrip())
    while pos < stripped_end:
        match = _TOKEN.match(text, pos)
        if match is None or match.end() == pos:
            bad = text[pos:].lstrip()
            raise ExpressionError(
                text, f"unexpected character {bad[:1]!r} in {bad[:20]!r}",
                len(text) - len(bad),
            )
        kind = match.lastgroup
        assert kind is not None, "every alternative of _TOKEN is a named group"
        tokens.append((kind, match.group(kind), match.start(kind)))
        pos = match.end()
    tokens.append(("end", "", len(text)))
    return tokens


class _Parser:
    def __init__(self, text: str, variables: Mapping[str, ca.SX]):
        if not isinstance(text, str):
            raise ExpressionError(str(text), "an expression must be a string or a number")
        self.text = text
        self.variables = variables
        self.tokens = _tokenize(text)
        self.index = 0

    def peek(self) -> tuple[str, str, int]:
        return self.tokens[self.index]

    def take(self) -> tuple[str, str, int]:
        token = self.tokens[self.index]
        self.index += 1
        return token

    def expect(self, value: str) -> None:
        kind, got, pos = self.take()
        if got != value:
            found = "end of expression" if kind == "end" else repr(got)
            raise ExpressionError(self.text, f"expected {value!r}, found {found}", pos)

    def parse(self) -> ca.SX:
        if self.peek()[0] == "end":
            raise ExpressionError(self.text, "empty expression")
        value = self.expr()
        kind, got, pos = self.peek()
        if kind != "end":
            raise ExpressionError(self.text, f"unexpected {got!r}", pos)
        return value

    def expr(self) -> ca.SX:
        value = self.term()
        while self.peek()[1] in ("+", "-"):
            op = self.take()[1]
            rhs = self.term()
            value = value + rhs if op == "+" else value - rhs
        return value

    def term(self) -> ca.SX:
        value = self.unary()
        while self.peek()[1] in ("*", "/"):
            op = self.take()[1]
            rhs = self.unary()
            value = value * rhs if op == "*" else value / rhs
        return value

    def unary(self) -> ca.SX:
        if self.peek()[1] in ("+", "-"):
            op = self.take()[1]
            operand = self.unary()
            return operand if op == "+" else -operand
        return self.power()

    def power(self) -> ca.SX:
        base = self.atom()
        if self.peek()[1] in ("^", "**"):
            self.take()
            exponent = self.unary()
            return base**exponent
        return base

    def atom(self) -> ca.SX:
        kind, value, pos = self.take()
        if kind == "number":
            number = float(value)
            if not math.isfinite(number):
                raise ExpressionError(self.text, f"the number {value!r} is too large (not finite)", pos)
            return ca.SX(number)
        if value == "(":
            inner = self.expr()
            self.expect(")")
            return inner
        if kind == "name":
            if self.peek()[1] == "(":
                if value not in FUNCTIONS:
                    raise ExpressionError(
                        self.text,
                        f"unknown function {value!r} (allowed: {', '.join(sorted(FUNCTIONS))})",
                        pos,
                    )
                self.take()
                argument = self.expr()
                self.expect(")")
                return FUNCTIONS[value](argument)
            if value in self.variables:
                return self.variables[value]
            if value in CONSTANTS:
                return ca.SX(CONSTANTS[value])
            if value in FUNCTIONS:
                raise ExpressionError(self.text, f"function {value!r} needs an argument in parentheses", pos)
            allowed = sorted(self.variables) + sorted(CONSTANTS)
            raise ExpressionError(
                self.text, f"unknown name {value!r} (allowed names: {', '.join(allowed)})", pos
            )
        if kind == "end":
            raise ExpressionError(self.text, "expression ends too early", pos)
        raise ExpressionError(self.text, f"unexpected {value!r}", pos)


def parse_expression(text: str | float | int, variables: Mapping[str, ca.SX]) -> ca.SX:
    """Parse ``text`` into a CasADi SX expression of the given variables.

    Parameters
    ----------
    text : str or float
        The expression, e.g. ``"5 + sin(0.1*t)"``.  A plain number is accepted.
    variables : mapping of str to casadi.SX
        The names the expression may use, e.g. ``{"t": t}``.

    Returns
    -------
    casadi.SX
        A scalar expression.

    Raises
    ------
    ExpressionError
        For any text outside the whitelist grammar, naming the offending text.
    """
    if isinstance(text, ca.SX):   # a runtime parameter in place of a number (regiontrack.parametric)
        return text
    if isinstance(text, bool):
        raise ExpressionError(str(text), "a boolean is not an expression")
    if isinstance(text, (int, float)):
        if not math.isfinite(text):
            raise ExpressionError(str(text), "the number is not finite")
        return ca.SX(float(text))
    if len(text) > MAX_LENGTH:
        raise ExpressionError(text[:40] + "...", f"longer than {MAX_LENGTH} characters")
    try:
        return _Parser(text, variables).parse()
    except RecursionError:
        raise ExpressionError(text[:40] + ("..." if len(text) > 40 else ""), "nested too deeply") from None


def expression_names(text: str | float | int) -> set[str]:
    """Names (variables or constants) used in ``text``; functions excluded."""
    if isinstance(text, (int, float)):
        return set()
    tokens = _tokenize(text)
    names = set()
    for i, (kind, value, _) in enumerate(tokens):
        if kind == "name" and tokens[i + 1][1] != "(":
            names.add(value)
    return names
