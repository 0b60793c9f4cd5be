"""Property-based tests (hypothesis): hostile configs, random expressions, random states."""

from __future__ import annotations

import ast
import copy
import math

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from smc_pin import SmcPinError, load_robot
from smc_pin.apps.run import build, run
from smc_pin.setup.loading import parse_config
from smc_pin.sim.signals import Signal

from .conftest import REPO

# -- 1. random mutations of the shipped configs: they run or give a config error -------------------
BASES = {name: yaml.safe_load((REPO / "configs" / f"{name}.yaml").read_text())
         for name in ("two_link", "ur5")}  # fmt: skip


def _leaves(node, path=()):
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _leaves(v, (*path, k))
    elif isinstance(node, list) and node and not all(isinstance(x, (int, float)) for x in node):
        for i, v in enumerate(node):
            yield from _leaves(v, (*path, i))
    yield path


VALUES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.lists(st.floats(-1e3, 1e3), max_size=8),
    st.lists(st.lists(st.floats(-10, 10), max_size=3), max_size=3),
    st.dictionaries(st.text(max_size=5), st.integers(), max_size=2),
    st.sampled_from(["sin(t)", "__import__('os')", "9**9**9", "t**t", "-1", "tool0", "inf"]),
)


@st.composite
def mutated_config(draw):
    name = draw(st.sampled_from(sorted(BASES)))
    data = copy.deepcopy(BASES[name])
    paths = [p for p in _leaves(data) if p]
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(paths))
        node = data
        for key in path[:-1]:  # an earlier mutation may have replaced part of this path
            try:
                node = node[key] if isinstance(node, (dict, list)) else None
            except (IndexError, KeyError, TypeError):
                node = None
            if node is None:
                break
        if isinstance(node, (dict, list)):
            try:
                old = node[path[-1]]
                if (
                    isinstance(old, (int, float))
                    and not isinstance(old, bool)
                    and draw(st.booleans())
                ):
                    node[path[-1]] = old * draw(st.floats(-3.0, 3.0))  # a plausible slip
                elif isinstance(old, list) and old and draw(st.booleans()):
                    node[path[-1]] = [x * draw(st.floats(0.0, 2.0)) if isinstance(x, float) else x
                                      for x in old]  # fmt: skip
                else:
                    node[path[-1]] = draw(VALUES)
            except (IndexError, KeyError, TypeError):
                pass
    data.setdefault("sim", {})
    if isinstance(data["sim"], dict):
        data["sim"]["duration"] = 0.03
    data.setdefault("viz", {})
    return data


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated_config())
def test_mutated_configs_run_or_give_a_config_error(data):
    try:
        setup = build(parse_config(data, "mutated"), REPO / "configs")
        _, summary = run(setup)
    except SmcPinError:
        return
    assert summary["steps"] > 0
    assert isinstance(summary["diverged"], bool)


# -- 2. random expressions: same value as an independent evaluator, or rejected ------------------
FUNCS = {"sin": math.sin, "cos": math.cos, "tan": math.tan, "exp": math.exp, "log": math.log,
         "sqrt": math.sqrt, "tanh": math.tanh, "abs": abs}  # fmt: skip


def reference_eval(text: str, t: float) -> float:
    """Evaluate with Python's own parser and a whitelist of AST nodes (floats only)."""
    tree = ast.parse(text, mode="eval")

    def ev(node):
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant) and type(node.value) in (int, float):
            return float(node.value)
        if isinstance(node, ast.Name) and node.id in ("t", "pi"):
            return t if node.id == "t" else math.pi
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            v = ev(node.operand)
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.BinOp):
            a, b = ev(node.left), ev(node.right)
            ops = {ast.Add: lambda: a + b, ast.Sub: lambda: a - b, ast.Mult: lambda: a * b,
                   ast.Div: lambda: a / b, ast.Pow: lambda: a**b}  # fmt: skip
            for op, fn in ops.items():
                if isinstance(node.op, op):
                    out = fn()
                    if isinstance(out, complex):
                        raise ValueError("complex")
                    return out
        call = isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
        if call and node.func.id in FUNCS and len(node.args) == 1 and not node.keywords:
            return float(FUNCS[node.func.id](ev(node.args[0])))
        raise ValueError(f"not in the grammar: {ast.dump(node)[:40]}")

    return ev(tree)


NUMBERS = st.one_of(
    st.integers(1, 999).map(str),
    st.floats(0.001, 99.0).map(lambda x: f"{x:.3g}"),
    st.sampled_from(["0", "0.5", "1e-3", "2.5e2", ".25"]),
)
TOKENS = st.one_of(
    NUMBERS,
    st.sampled_from(["t", "t", "pi", "+", "-", "*", "/", "**", "(", ")", "(", ")"]),
    st.sampled_from([f"{f}(" for f in FUNCS]),
    st.sampled_from(["^", "!", "[", "]", ",", "e", "x", "lambda", "import", ".", "'", ":"]),
)


@settings(max_examples=600, deadline=None)
@given(st.lists(TOKENS, min_size=1, max_size=14).map(" ".join))
def test_parser_agrees_with_an_independent_evaluator(text):
    t = 0.7
    try:
        ref = reference_eval(text, t)
        ref_ok = math.isfinite(ref)
    except (SyntaxError, ValueError, ZeroDivisionError, OverflowError, TypeError, RecursionError):
        ref_ok = False
    try:
        ours = float(Signal(text)(t))
    except SmcPinError:
        assert not ref_ok, f"{text!r} rejected, but it is valid and finite ({ref})"
        return
    if ref_ok:
        assert ours == pytest.approx(ref, rel=1e-9, abs=1e-12), text
    else:
        assert not math.isfinite(ours), f"{text!r} parsed to {ours} but is not in the grammar"


# -- 3. random states: H symmetric positive definite, the payload split exact --------------------
ROBOTS = {
    "two_link": load_robot("two_link", payload_frame="tip", payload_com=(0.01, 0.0, -0.02)),
    "ur5": load_robot(
        "ur5",
        payload_frame="tool0",
        payload_com=(0.0, 0.02, 0.05),
        payload_inertia=np.diag([1e-3, 2e-3, 3e-3]),
    ),  # fmt: skip
}


@st.composite
def robot_state(draw):
    name = draw(st.sampled_from(sorted(ROBOTS)))
    n = ROBOTS[name].nv
    angle = st.floats(-2 * math.pi, 2 * math.pi)
    q = np.array(draw(st.lists(angle, min_size=n, max_size=n)))
    v = np.array(draw(st.lists(st.floats(-10, 10), min_size=n, max_size=n)))
    m = draw(st.floats(0.0, 50.0))
    return name, q, v, m


@settings(max_examples=200, deadline=None)
@given(robot_state())
def test_mass_matrix_spd_and_split_exact(state):
    name, q, v, m = state
    robot = ROBOTS[name]
    H = robot.mass_matrix(q, m)
    np.testing.assert_array_equal(H, H.T)
    assert np.linalg.eigvalsh(H).min() > 0
    s = robot.payload_split(q, v)
    scale = max(1.0, np.abs(H).max())
    np.testing.assert_allclose(s.mass_matrix(m), H, atol=1e-10 * scale)
    C = robot.coriolis(q, v, m)
    np.testing.assert_allclose(s.coriolis(m), C, atol=1e-10 * max(1.0, np.abs(C).max()))
    G = robot.gravity(q, m)
    np.testing.assert_allclose(s.gravity(m), G, atol=1e-10 * max(1.0, np.abs(G).max()))
