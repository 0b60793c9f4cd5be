"""Signals of time given as expression strings, parsed into a tree, never ``eval``-ed.

Grammar (numbers, ``t``, ``pi``, ``+ - * / **``, unary ``-``/``+``, parentheses, and the functions
``sin cos tan exp log sqrt tanh abs step``; step(x) is the Heaviside step, 1 for x ≥ 0)::

    expr   := term (("+" | "-") term)*
    term   := unary (("*" | "/") unary)*
    unary  := ("-" | "+") unary | power
    power  := atom ("**" unary)?          # right-associative, binds tighter than unary minus
    atom   := NUMBER | "t" | "pi" | FUNC "(" expr ")" | "(" expr ")"

Derivatives are symbolic (:meth:`Signal.derivative`), so a reference's velocity and acceleration
are exact. Evaluation is vectorised over numpy arrays of time.
"""

from __future__ import annotations

import math
import re

import numpy as np

from smc_pin.dynamics.interface import Array
from smc_pin.errors import SignalError
from smc_pin.sim.expression import (
    FUNCTIONS,
    Call,
    Const,
    Node,
    Time,
    _fold,
    _NonFinite,
    binary,
    neg,
)

MAX_LENGTH = 2000
MAX_DEPTH = 60


# -- the parser ----------------------------------------------------------------------------------
_TOKEN = re.compile(
    r"\s*(?:(?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)|(?P<name>[A-Za-z_][A-Za-z_0-9]*)"
    r"|(?P<op>\*\*|[-+*/()]))"
)


class _Parser:
    def __init__(self, text: str) -> None:
        self.text = text
        self.tokens: list[tuple[str, str, int]] = []
        pos = 0
        while pos < len(text):
            if text[pos:].strip() == "":
                break
            m = _TOKEN.match(text, pos)
            if m is None or m.end() == pos:
                col = pos + len(text[pos:]) - len(text[pos:].lstrip()) + 1
                ch = text[col - 1]
                hint = " (use ** for powers)" if ch == "^" else ""
                self.fail(f"unexpected character {ch!r}{hint}", col)
            assert m is not None  # self.fail raises
            kind = m.lastgroup or ""
            self.tokens.append((kind, m.group(kind), m.start(kind) + 1))
            pos = m.end()
        self.i = 0
        self.depth = 0

    def fail(self, message: str, col: int) -> None:
        caret = " " * (col - 1) + "^"
        raise SignalError(
            f"cannot parse signal {self.text!r}: {message} at column {col}\n    {self.text}\n"
            f"    {caret}\n  allowed: numbers, t, pi, + - * / **, parentheses, "
            f"{', '.join(FUNCTIONS)}"
        )

    def peek(self) -> tuple[str, str, int]:
        if self.i < len(self.tokens):
            return self.tokens[self.i]
        return ("end", "", len(self.text) + 1)

    def take(self) -> tuple[str, str, int]:
        tok = self.peek()
        self.i += 1
        return tok

    def parse(self) -> Node:
        if not self.tokens:
            self.fail("empty expression", 1)
        node = self.expr()
        kind, value, col = self.peek()
        if kind != "end":
            self.fail(f"unexpected {value!r}", col)
        return node

    def _enter(self, col: int) -> None:
        self.depth += 1
        if self.depth > MAX_DEPTH:
            self.fail(f"expression nested deeper than {MAX_DEPTH} levels", col)

    def expr(self) -> Node:
        node = self.term()
        while self.peek()[1] in ("+", "-") and self.peek()[0] == "op":
            op = self.take()[1]
            node = binary(op, node, self.term())
        return node

    def term(self) -> Node:
        node = self.unary()
        while self.peek()[1] in ("*", "/") and self.peek()[0] == "op":
            op = self.take()[1]
            node = binary(op, node, self.unary())
        return node

    def unary(self) -> Node:
        kind, value, col = self.peek()
        if kind == "op" and value in ("-", "+"):
            self.take()
            self._enter(col)
            arg = self.unary()
            self.depth -= 1
            return neg(arg) if value == "-" else arg
        return self.power()

    def power(self) -> Node:
        base = self.atom()
        kind, value, col = self.peek()
        if kind == "op" and value == "**":
            self.take()
            self._enter(col)
            exponent = self.unary()
            self.depth -= 1
            return binary("**", base, exponent)
        return base

    def atom(self) -> Node:
        kind, value, col = self.take()
        if kind == "num":
            return Const(float(value))
        if kind == "name":
            if value == "t":
                return Time()
            if value == "pi":
                return Const(math.pi)
            if value in FUNCTIONS:
                k2, v2, c2 = self.take()
                if v2 != "(":
                    self.fail(f"expected '(' after {value}", c2)
                self._enter(col)
                arg = self.expr()
                self.depth -= 1
                k3, v3, c3 = self.take()
                if v3 != ")":
                    self.fail("expected ')'", c3)
                return _fold(Call(value, arg))
            self.fail(f"unknown name {value!r}", col)
        if kind == "op" and value == "(":
            self._enter(col)
            node = self.expr()
            self.depth -= 1
            k2, v2, c2 = self.take()
            if v2 != ")":
                self.fail("expected ')'", c2)
            return node
        if kind == "end":
            self.fail("unexpected end of expression", col)
        self.fail(f"unexpected {value!r}", col)
        raise AssertionError  # pragma: no cover


def parse(text: str) -> Node:
    """Parse an expression string into a tree; raise :class:`SignalError` with the column."""
    if not isinstance(text, str):
        raise SignalError(f"a signal must be a string or a number, got {type(text).__name__}")
    if len(text) > MAX_LENGTH:
        raise SignalError(
            f"signal expression is {len(text)} characters long (at most {MAX_LENGTH})"
        )
    try:
        return _Parser(text).parse()
    except _NonFinite as exc:
        raise SignalError(
            f"signal {text!r}: {exc} is not a finite number for any t (a division by zero, an "
            "overflow or an undefined value)"
        ) from None


class Signal:
    """A scalar signal of time with exact derivatives.

    ``Signal("3 + exp(-0.5*t)")`` or ``Signal(2.0)``. ``signal(t)`` evaluates at a float or an array
    of times; ``signal.derivative(k)`` is the k-th time derivative, itself a :class:`Signal`.
    """

    def __init__(self, source: str | float | int | Node) -> None:
        if isinstance(source, Node):
            self.tree = source
            self.text = str(source)
        elif isinstance(source, bool):
            raise SignalError("a signal must be a string or a number, got a boolean")
        elif isinstance(source, (int, float)):
            if not math.isfinite(source):
                raise SignalError(f"signal value {source} is not finite")
            self.tree = Const(float(source))
            self.text = repr(float(source))
        else:
            self.tree = parse(source)
            self.text = source
        self._derivatives: dict[int, Signal] = {0: self}

    def __call__(self, t: float | Array) -> Array:
        return self.tree.evaluate(np.asarray(t, dtype=np.float64))

    def derivative(self, order: int = 1) -> Signal:
        if order not in self._derivatives:
            prev = self.derivative(order - 1)
            self._derivatives[order] = Signal(prev.tree.diff())
        return self._derivatives[order]

    def __repr__(self) -> str:
        return f"Signal({self.text!r})"
