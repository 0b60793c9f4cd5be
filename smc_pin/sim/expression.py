"""The expression tree of a signal: nodes that evaluate vectorised over time and differentiate
symbolically, and constructors that fold constants so that derivatives stay small. Parsing text
into a tree is :mod:`smc_pin.sim.signals`."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from smc_pin.dynamics.interface import Array
from smc_pin.errors import SignalError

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
