"""The expression parser: values, exact derivatives, and what it refuses."""

from __future__ import annotations

import math

import numpy as np
import pytest

from smc_pin import SignalError
from smc_pin.sim.signals import Signal

CASES = {
    "3 + exp(-0.5*t)": lambda t: 3 + math.exp(-0.5 * t),
    "-1 + 0.7*sin(3*t)": lambda t: -1 + 0.7 * math.sin(3 * t),
    "-0.5 + 0.3*sin(t - 0.3)": lambda t: -0.5 + 0.3 * math.sin(t - 0.3),
    "2**-t * cos(pi*t) / (1 + t**2)": lambda t: 2**-t * math.cos(math.pi * t) / (1 + t**2),
    "-t**2": lambda t: -(t**2),
    "sqrt(1 + t) * log(2 + t) - tanh(t) + abs(t - 1.5) + tan(0.3*t)": lambda t: (
        math.sqrt(1 + t) * math.log(2 + t) - math.tanh(t) + abs(t - 1.5) + math.tan(0.3 * t)
    ),
    "(1 + t)**(0.5*t)": lambda t: (1 + t) ** (0.5 * t),
    "1e-3 * t + .5": lambda t: 1e-3 * t + 0.5,
    "2 ** 3 ** 0.5": lambda t: 2 ** (3**0.5),
}


@pytest.mark.parametrize("text", list(CASES))
def test_values_match_python(text):
    s = Signal(text)
    for t in (0.0, 0.37, 1.2, 2.9):
        assert float(s(t)) == pytest.approx(CASES[text](t), rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("text", list(CASES))
def test_derivatives_match_finite_differences(text):
    s = Signal(text)
    t = np.array([0.37, 1.2, 2.9])  # away from the kink of abs at 1.5
    h = 1e-4
    for order in (1, 2):
        f = s.derivative(order - 1)
        fd = (f(t + h) - f(t - h)) / (2 * h)
        np.testing.assert_allclose(s.derivative(order)(t), fd, rtol=1e-6, atol=1e-6)


def test_vectorised_and_constant_signals():
    t = np.linspace(0, 1, 5)
    assert Signal(2.5)(t).shape == (5,)
    assert np.all(Signal("2*pi")(t) == 2 * math.pi)
    assert np.all(Signal("sin(t)").derivative(3)(t) == -np.cos(t))


@pytest.mark.parametrize(
    "text",
    [
        "__import__('os')",
        "t.real",
        "lambda: 1",
        "[x for x in (1,)]",
        "open('/etc/passwd')",
        "t; 1",
        "2^3",
        "sin t",
        "foo(t)",
        "(t",
        "t)",
        "",
        "3 +",
        "1 2",
        "((((" * 30 + "t" + "))))" * 30,
        "t" + "+t" * 3000,
    ],
)
def test_rejected(text):
    with pytest.raises(SignalError):
        Signal(text)


def test_error_names_the_column():
    with pytest.raises(SignalError, match="column 11"):
        Signal("1 + sin(t ! 2)")


@pytest.mark.parametrize("text", ["9**9**9", "log(0)", "1/0", "sqrt(-1)", "(2*3)**999"])
def test_non_finite_constants_are_rejected_at_parse_time(text):
    # 9**9**9 as an integer would take forever; as a float it overflows, and is refused at once
    with pytest.raises(SignalError, match="not a finite number"):
        Signal(text)


def test_signals_that_blow_up_in_time_are_left_to_the_config_check():
    assert math.isinf(float(Signal("exp(1000*t)")(1.0)))
