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
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from smc_pin.errors import SignalError

Array = NDArray[np.float64]

MAX_LENGTH = 2000
MAX_DEPTH = 60
FUNCTIONS = ("sin", "cos", "tan", "exp", "log", "sqrt", "tanh", "abs", "step")


# -- the tree -------------------------------------------------------------------------------------
class Node:
    """An expression node: ``evaluate(t)`` and ``diff()`` (d/dt)."""

    def evaluate(self, t: Array) -> Array:  # pragma: no cover - abstract
        raise NotImplementedError

    def diff(self) -> Node:  # pragma: no cover - abstract
        raise NotImplementedError

    def depends_on_t(self) -> bool:  # pragma: no cover - abstract
        raise NotImplementedError


@dataclass(frozen=True)
class Const(Node):
    value: float

    def evaluate(self, t: Array) -> Array:
        return np.full(np.shape(t), self.value)

    def diff(self) -> Node:
        return ZERO

    def depends_on_t(self) -> bool:
        return False

    def __str__(self) -> str:
        return repr(self.value) if self.value >= 0 else f"({self.value!r})"


ZERO, ONE = Const(0.0), Const(1.0)


@dataclass(frozen=True)
class Time(Node):
    def evaluate(self, t: Array) -> Array:
        return np.asarray(t, dtype=np.float64).copy()

    def diff(self) -> Node:
        return ONE

    def depends_on_t(self) -> bool:
        return True

    def __str__(self) -> str:
        return "t"


@dataclass(frozen=True)
class Binary(Node):
    op: str
    left: Node
    right: Node

    def evaluate(self, t: Array) -> Array:
        a, b = self.left.evaluate(t), self.right.evaluate(t)
        with np.errstate(all="ignore"):
            if self.op == "+":
                return a + b
            if self.op == "-":
                return a - b
            if self.op == "*":
                return a * b
            if self.op == "/":
                return a / b
            return np.power(a, b)

    def diff(self) -> Node:
        f, g = self.left, self.right
        df, dg = f.diff(), g.diff()
        if self.op in "+-":
            return binary(self.op, df, dg)
        if self.op == "*":
            return add(mul(df, g), mul(f, dg))
        if self.op == "/":
            return binary("/", binary("-", mul(df, g), mul(f, dg)), binary("**", g, Const(2.0)))
        # power
        if not g.depends_on_t():  # d(f^c) = c f^(c-1) f'
            return mul(mul(g, binary("**", f, binary("-", g, ONE))), df)
        # d(f^g) = f^g (g' log f + g f'/f)
        return mul(self, add(mul(dg, Call("log", f)), binary("/", mul(g, df), f)))

    def depends_on_t(self) -> bool:
        return self.left.depends_on_t() or self.right.depends_on_t()

    def __str__(self) -> str:
        return f"({self.left} {self.op} {self.right})"


@dataclass(frozen=True)
class Neg(Node):
    arg: Node

    def evaluate(self, t: Array) -> Array:
        return -self.arg.evaluate(t)

    def diff(self) -> Node:
        return neg(self.arg.diff())

    def depends_on_t(self) -> bool:
        return self.arg.depends_on_t()

    def __str__(self) -> str:
        return f"(-{self.arg})"


_NUMPY: dict[str, Callable[[Array], Array]] = {
    "sin": np.sin,
    "cos": np.cos,
    "tan": np.tan,
    "exp": np.exp,
    "log": np.log,
    "sqrt": np.sqrt,
    "tanh": np.tanh,
    "abs": np.abs,
    "sign": np.sign,  # only produced by differentiating abs
    "step": lambda x: np.heaviside(x, 1.0),  # Heaviside: 0 for x < 0, 1 for x >= 0
}


@dataclass(frozen=True)
class Call(Node):
    func: str
    arg: Node

    def evaluate(self, t: Array) -> Array:
        with np.errstate(all="ignore"):
            return _NUMPY[self.func](self.arg.evaluate(t))

    def diff(self) -> Node:
        x, dx = self.arg, self.arg.diff()
        f = self.func
        if f == "sin":
            outer: Node = Call("cos", x)
        elif f == "cos":
            outer = neg(Call("sin", x))
        elif f == "tan":
            outer = add(ONE, binary("**", self, Const(2.0)))
        elif f == "exp":
            outer = self
        elif f == "log":
            outer = binary("/", ONE, x)
        elif f == "sqrt":
            outer = binary("/", Const(0.5), self)
        elif f == "tanh":
            outer = binary("-", ONE, binary("**", self, Const(2.0)))
        elif f == "abs":
            outer = Call("sign", x)
        elif f == "step":
            raise SignalError(
                f"{self} has no derivative (it jumps): step() is for payloads and disturbances, "
                "not where a velocity or an acceleration is needed (a reference)"
            )
        else:  # sign: derivative zero almost everywhere
            return ZERO
        return mul(outer, dx)

    def depends_on_t(self) -> bool:
        return self.arg.depends_on_t()

    def __str__(self) -> str:
        return f"{self.func}({self.arg})"


# -- constructors that fold constants, so derivatives stay small ---------------------------------
class _NonFinite(Exception):
    """A constant sub-expression that overflows or is undefined (e.g. 9**9**9, log(0))."""


def _fold(node: Node) -> Node:
    if not node.depends_on_t() and not isinstance(node, Const):
        value = float(node.evaluate(np.zeros(())))
        if not math.isfinite(value):
            raise _NonFinite(str(node))
        return Const(value)
    return node


def add(a: Node, b: Node) -> Node:
    return binary("+", a, b)


def mul(a: Node, b: Node) -> Node:
    return binary("*", a, b)


def neg(a: Node) -> Node:
    if isinstance(a, Const):
        return Const(-a.value)
    return Neg(a)


def binary(op: str, a: Node, b: Node) -> Node:
    if op == "+":
        if a == ZERO:
            return b
        if b == ZERO:
            return a
    elif op == "-":
        if b == ZERO:
            return a
        if a == ZERO:
            return neg(b)
        if a == b:  # the same expression: t - t is 0 (and 1/(t - t) then undefined)
            return ZERO
    elif op == "*":
        if ZERO in (a, b):
            return ZERO
        if a == ONE:
            return b
        if b == ONE:
            return a
    elif op == "/":
        if b == ZERO:  # 0/0 and x/0 alike: undefined for every t
            raise _NonFinite(f"({a} / 0)")
        if a == ZERO:
            return ZERO
        if b == ONE:
            return a
    elif op == "**":
        if b == ONE:
            return a
        if b == ZERO:
            return ONE
    return _fold(Binary(op, a, b))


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
