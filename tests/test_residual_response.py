"""The residual's loop when the observer is told r, and an actuator's gain fitted on it."""

from __future__ import annotations

import json

import numpy as np
import pytest

from smc_pin.apps.run import run
from smc_pin.control.residual_response import ResidualResponse
from smc_pin.setup.build import load_setup

from .conftest import REPO

T = 1e-3


def _ur5_loop(length: int = 400) -> ResidualResponse:
    """The UR5's observer (Γ1 400, Γ2 4e4) told its residual (K_O 150), two joints."""
    return ResidualResponse.told_observer(
        np.full(2, 400.0), np.full(2, 4e4), 150.0, period=T, length=length
    )


def test_the_told_observer_loop_has_unit_gain_and_rings():
    """r follows a constant missed torque to its value (the loop's DC gain is 1) and overshoots
    it on the way (damping 0.25), where a first-order lag never would."""
    h = _ur5_loop().impulse[0]
    step = np.cumsum(h)
    assert step[-1] == pytest.approx(1.0, abs=1e-3)
    assert step.max() > 1.3  # the overshoot of a lightly damped loop
    assert h[0] == pytest.approx(0.0, abs=1e-3)  # third order: r starts flat


def test_the_onset_fit_finds_the_onset_and_the_gain(rng):
    """r = (g − 1) ū from an onset the fit is not told, plus noise: both come back."""
    loop = _ur5_loop(200)
    k = np.arange(120)
    u = 2.0 + np.sin(0.05 * k)
    onset, c = 37, -0.4
    r = np.zeros(len(k))
    r[onset:] = c * loop.respond(0, u[onset:])
    r += rng.normal(0.0, 0.01, len(k))
    found = loop.onset_fit(0, r, u, range(20, 60))
    assert found is not None
    assert abs(found[0] - onset) <= 1 and found[1] == pytest.approx(c, rel=0.02)
    assert loop.onset_fit(0, r, u, range(20, 130)) is None  # candidates beyond the samples


def test_the_gain_fit_reads_through_the_steps_of_an_accommodation():
    """The gain identified 0.4 then 0.55 while the true one is 0.5: the fit over the samples
    since the onset, across both steps of what is sent, gives 0.5."""
    loop = _ur5_loop(400)
    k = np.arange(350)
    u = 3.0 + np.cos(0.02 * k)
    accommodated = np.where(k < 40, 1.0, np.where(k < 200, 0.4, 0.55))
    sent = u / accommodated
    onset, g = 10, 0.5
    missed = np.where(k >= onset, g * sent - u, 0.0)
    r = loop.respond(0, missed)
    fit = loop.gain_fit(0, r, u, sent, rows=200, start=onset)
    assert fit is not None
    assert fit[0] == pytest.approx(g, rel=1e-9) and fit[1] == pytest.approx(1.0, abs=1e-9)
    # taken as if the onset were the first sample, the fit no longer holds exactly
    wrong = loop.gain_fit(0, r, u, sent, rows=340, start=0)
    assert wrong is not None and wrong[1] < 1.0 - 1e-6


def test_a_lost_actuator_on_a_light_wrist_joint_is_identified_from_its_onset():
    """The UR5's wrist_2 at 50% from 5 s (its first-order fit from the detection said 0.41):
    the onset found within 2 ms, the gain within 10%, and the accommodated arm tracks."""
    fault = {"kind": "actuator", "t": 5.0, "joint": "wrist_2_joint", "gain": 0.5}
    setup = load_setup(REPO / "configs" / "ur5.yaml",
                       [f"plant.faults=[{json.dumps(fault)}]", "sim.duration=6"])  # fmt: skip
    _, s = run(setup)
    event = s["faults"]["events"][0]
    assert event["detected_kind"] == "actuator" and event["detected_joint"] == "wrist_2_joint"
    assert event["magnitude_estimate"] == pytest.approx(0.5, rel=0.1)
    d = next(d for d in setup.controller.detections if d.kind == "actuator")
    assert abs(d.details["onset"] - 5.0) <= 2e-3
    assert abs(d.details["g_lag"] - 0.5) > abs(event["magnitude_estimate"] - 0.5)


def test_the_fits_read_only_the_samples_since_the_last_gap():
    """A sample ridden through is not kept: the samples before it, a period apart from none of
    the later ones, are left out (the fits take one sample a period)."""
    from smc_pin.control.detection import FaultDetector

    detector = FaultDetector(joint_names=["a", "b"], period=T, residual_response=_ur5_loop(200))
    assert detector.torques is not None
    steps = [k for k in range(100) if not 40 <= k < 45]  # five samples ridden through
    for k in steps:
        detector.torques.append((k * T, np.array([k, 0.0]), np.array([1.0, 2.0]), None))
    r, u, gains, t_last = detector.torques.tail(0)
    assert list(r) == list(range(45, 100)) and np.all(u == 1.0) and np.all(gains == 1.0)
    assert t_last == pytest.approx(99 * T)
    assert detector.torques.index(60 * T, len(r), t_last) == 15
