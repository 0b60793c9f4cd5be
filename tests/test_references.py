"""Reference generators: exact derivatives, and validation against joint limits."""

from __future__ import annotations

import numpy as np
import pytest

from smc_pin import ConfigError, load_robot
from smc_pin.sim.references import (
    ExpressionReference,
    SinusoidReference,
    WaypointReference,
    check_limits,
)

from .test_config import build_with

T = np.linspace(0.05, 5.95, 400)
H = 1e-5


def _fd(reference, t):
    yp, dyp, _ = reference.sample(t + H)
    ym, dym, _ = reference.sample(t - H)
    return (yp - ym) / (2 * H), (dyp - dym) / (2 * H)


@pytest.mark.parametrize(
    "reference",
    [
        SinusoidReference([0.1, -1.0, 2.0], [0.5, 0.2, 0.3], [0.25, 1.0, 0.4], [0.0, 1.0, -1.57]),
        ExpressionReference(["sin(2*t) * exp(-0.1*t)", "0.3*t**2 - t", "tanh(t - 2)"]),
        WaypointReference([0.0, 1.0, 2.5, 4.0], [[0, 0], [1, -1], [0.5, 0.2], [2, 2]]),
        WaypointReference([0.5, 1.5, 3.0], [[0, 1], [1, 0], [-1, 0.5]], repeat=True),
    ],
)
def test_derivatives_match_finite_differences(reference):
    y, dy, ddy = reference.sample(T)
    fd_dy, fd_ddy = _fd(reference, T)
    np.testing.assert_allclose(dy, fd_dy, atol=1e-6)
    np.testing.assert_allclose(ddy, fd_ddy, atol=1e-4)
    assert y.shape == dy.shape == ddy.shape == (T.size, reference.n)


def test_waypoints_are_reached_at_rest_and_held():
    ref = WaypointReference([1.0, 2.0, 4.0], [[0.0, 1.0], [1.0, -1.0], [3.0, 0.0]])
    y, dy, ddy = ref.sample(np.array([0.0, 1.0, 2.0, 4.0, 9.0]))
    np.testing.assert_allclose(y, [[0, 1], [0, 1], [1, -1], [3, 0], [3, 0]], atol=1e-12)
    np.testing.assert_allclose(dy, 0.0, atol=1e-12)
    np.testing.assert_allclose(ddy, 0.0, atol=1e-12)
    # minimum-jerk midpoint: half way, at peak velocity 15/8 Δq/T
    y, dy, _ = ref.sample(np.array([1.5]))
    np.testing.assert_allclose(y, [[0.5, 0.0]])
    np.testing.assert_allclose(dy, [[1.875, -3.75]])


def test_repeated_waypoints_cycle():
    ref = WaypointReference([0.0, 1.0], [[0.0], [1.0]], repeat=True)
    y, _, _ = ref.sample(np.array([0.0, 1.0, 2.0, 3.0, 4.0]))
    np.testing.assert_allclose(y[:, 0], [0, 1, 0, 1, 0], atol=1e-12)


def test_bad_waypoints():
    with pytest.raises(ValueError, match="strictly increasing"):
        WaypointReference([0.0, 0.0], [[0.0], [1.0]])
    with pytest.raises(ValueError, match="at least 2"):
        WaypointReference([0.0], [[0.0]])


def test_limit_check_names_joint_time_and_limit():
    panda = load_robot("panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"])
    ref = SinusoidReference(np.zeros(7), [0, 0, 0, 0, 0, 0, 0.1], 0.1, 0.0)  # joint4 at 0 > -0.07
    with pytest.raises(
        ValueError, match=r"position reference of joint 'panda_joint4' is 0 at t = 0"
    ):
        check_limits(ref, T, panda.position_lower, panda.position_upper, panda.velocity_limit,
                     panda.joint_names)  # fmt: skip
    fast = SinusoidReference([0, 0, 0, -1.5, 0, 1.5, 0], [0, 0, 0, 0, 0, 0, 0.5], 1.0, 0.0)
    with pytest.raises(ValueError, match=r"velocity reference of joint 'panda_joint7'.*2\.61"):
        check_limits(fast, T, panda.position_lower, panda.position_upper, panda.velocity_limit,
                     panda.joint_names)  # fmt: skip


def test_config_reference_errors():
    with pytest.raises(ConfigError, match="give exactly one of q"):
        build_with("reference.sinusoid={amplitude: 0.1, frequency: 1}")
    with pytest.raises(ConfigError, match=r"reference: the position reference of joint 'joint2'"):
        build_with("reference.q=['0', '4']")
    setup = build_with("reference.q=['0', '4']", "reference.check_limits=false")
    assert setup.reference.n == 2
    with pytest.raises(ConfigError, match=r"reference\.waypoints\.q\[1\]: expected 2 values"):
        build_with("reference={waypoints: {t: [0, 1], q: [[0, 0], [1]]}}")
    with pytest.raises(
        ConfigError, match=r"reference\.sinusoid\.amplitude: expected a scalar or 2"
    ):
        build_with("reference={sinusoid: {amplitude: [1, 2, 3], frequency: 1}}")


def test_start_on_the_reference_by_default():
    setup = build_with("plant.q0=null", "reference={sinusoid: {offset: [0.2, -0.3], "
                       "amplitude: 0.1, frequency: 0.5, phase: -1.5707963}}")  # fmt: skip
    np.testing.assert_allclose(setup.q0, [0.1, -0.4], atol=1e-7)
