"""An actuator's bias: a detection that does not clear, told from a floor by its pattern."""

from __future__ import annotations

import json

import numpy as np
import pytest

from smc_pin.apps.run import run
from smc_pin.control.actuator_bias import constant_on_one_joint
from smc_pin.control.actuator_fit import ActuatorFit
from smc_pin.control.detection import FaultDetector
from smc_pin.setup.build import load_setup

from .conftest import REPO

T = 1e-3
NAMES = ["a", "b", "c", "d", "e", "f"]
PHI = np.array([-4.0, -3.0, -1.0, -0.5, -0.2, -0.05])  # a payload column (N·m per kg)
B_D = np.ones((6, 1))


def _persistent(pattern: np.ndarray, seed: int = 0) -> FaultDetector:
    """A detector past its warm-up, then ``pattern`` (N·m per joint) added from t = 2 s on."""
    rng = np.random.default_rng(seed)
    d = FaultDetector(joint_names=NAMES, period=T, disturbance_input=B_D, decoupled=False)
    for t in np.arange(0.0, 4.5, T):
        r = 0.02 * rng.standard_normal(6) + (pattern if t >= 2.0 else 0.0)
        d.step(t, r, np.full(6, 5.0), PHI, 1.0)
    return d


def test_one_joints_constant_and_an_estimate_that_took_part_of_it_is_a_bias():
    # 2 N·m on joint c, of which the identifier took 0.3 kg and 0.1 N·m of d along φ_m, B_d
    pattern = np.eye(6)[2] * 2.0 - 0.3 * PHI - 0.1
    d = _persistent(pattern)
    found = d._last  # the detection opened at 2 s
    assert (
        found is not None
        and found.kind == "actuator"
        and found.joint_name == "c"
        and found.magnitude == 1.0
    )
    assert found.details["bias"] == pytest.approx(2.0, abs=0.02)
    assert found.end_t == pytest.approx(found.details["classified"]) and d.relearnt == []
    assert d.reclassified == [found]  # the controller compensates it


def test_a_held_contact_on_several_joints_is_a_floor_learnt_again():
    d = _persistent(np.array([0.8, -1.2, 1.0, -0.9, 0.6, 0.3]))  # J^T F of a held push
    found = d._last
    assert found is not None and found.kind == "collision" and found.details.get("persistent")
    assert len(d.relearnt) == 1 and d.reclassified == []


def test_the_bias_test_needs_a_steady_residual_and_joints_beyond_the_unknowns():
    fit = ActuatorFit(6, 0.1)
    threshold = np.full(6, 0.1)
    columns = np.column_stack([PHI, B_D])
    one = np.eye(6)[1]
    for _ in range(30):  # steady: 1 N·m on joint b
        fit.add(one, np.zeros(6))
    assert constant_on_one_joint(fit, threshold, columns, 0.5) == (1, pytest.approx(1.0))
    fit.add(3.0 * one, np.zeros(6))  # a jump within the window
    assert constant_on_one_joint(fit, threshold, columns, 0.5) is None
    four = ActuatorFit(4, 0.1)  # 4 joints, 3 unknowns (b, m_p, d): nearly any pattern fits
    four.add(one[:4], np.zeros(4))
    assert constant_on_one_joint(four, threshold[:4], columns[:4], 0.5) is None


@pytest.mark.slow  # a 10 s run of the UR5
def test_an_actuators_bias_is_identified_compensated_and_the_identifier_recovers():
    fault = {"kind": "actuator", "t": 5.0, "joint": "elbow_joint", "bias": -5.0}
    setup = load_setup(
        REPO / "configs" / "ur5.yaml",
        ["sensor.noise_std=1e-5", f"plant.faults=[{json.dumps(fault)}]"],
    )
    result, s = run(setup)
    (event,) = s["faults"]["events"]
    assert event["detected_kind"] == "actuator" and event["detected_joint"] == "elbow_joint"
    assert event["delay"] < 0.03 and event["bias_estimate"] == pytest.approx(-5.0, rel=0.02)
    assert s["faults"]["false_alarms"] == 0 and s["faults"]["relearnt"] == []
    log, t = result.log, result.log["t"]
    np.testing.assert_allclose(log["p_hat"][-1], log["p_true"][-1], atol=0.05)
    err = np.abs(log["q"] - log["q_ref"])
    assert err[t >= 8].max() < 3 * err[(t >= 3) & (t < 5)].max()  # tracking back
