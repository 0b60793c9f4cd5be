"""What a robot's loop gives the ObserverController: lists, jitter, overruns, NaN samples."""

from __future__ import annotations

import numpy as np
import pytest

from smc_pin import ObserverController
from smc_pin.apps.run import run
from smc_pin.setup.build import load_setup

from .conftest import REPO

CONFIG = REPO / "configs" / "two_link.yaml"


def _oc(*overrides: str) -> ObserverController:
    return ObserverController.from_config(CONFIG, ["model.error=0", *overrides])


def test_lists_and_array_likes_are_measurements():
    a, b = _oc(), _oc()
    u_list = a.update(0.0, [0.1, -0.2])
    u_array = b.update(0.0, np.array([0.1, -0.2]))
    np.testing.assert_array_equal(u_list, u_array)
    a.update(1e-3, (0.1, -0.2))  # a tuple too


def test_a_wrong_length_names_the_joints():
    oc = _oc()
    with pytest.raises(ValueError, match=r"q has shape \(3,\), expected 2 values.*joint1, joint2"):
        oc.update(0.0, [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="not an array of numbers"):
        oc.update(0.0, ["a", "b"])


def test_a_jittered_timestamp_is_its_sample():
    exact, jittered = _oc(), _oc()
    rng = np.random.default_rng(0)
    for k in range(50):
        q = np.array([0.01 * k, -0.02 * k])
        u1 = exact.update(k * 1e-3, q)
        u2 = jittered.update(k * 1e-3 + rng.uniform(-0.24, 0.24) * 1e-3, q)
        np.testing.assert_array_equal(u1, u2)  # the sample is at its nominal time
    assert jittered.missed_samples == 0


def test_a_repeated_timestamp_gets_the_same_torque():
    oc = _oc()
    oc.update(0.0, [0.0, 0.0])
    u = oc.update(1e-3, [0.0, 0.0]).copy()
    again = oc.update(1e-3, [0.5, 0.5])
    np.testing.assert_array_equal(u, again)
    assert oc.repeated_samples == 1 and oc.k == 2


def test_missed_samples_are_bridged_and_a_long_gap_is_refused():
    oc = _oc("identifier.method=momentum")
    for k in range(10):
        oc.update(k * 1e-3, [0.0, 0.0])
    u = oc.update(13e-3, [0.0, 0.0])  # samples 10, 11, 12 missed
    assert oc.missed_samples == 3 and oc.k == 14 and np.all(np.isfinite(u))
    with pytest.raises(ValueError, match=r"20 samples were missed.*max_missed_samples = 5"):
        oc.update(34e-3, [0.0, 0.0])
    with pytest.raises(ValueError, match="before the last sample"):
        oc.update(5e-3, [0.0, 0.0])


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_a_non_finite_sample_is_a_sensor_fault_ridden_through(bad):
    oc = _oc()
    for k in range(20):
        oc.update(k * 1e-3, [0.0, 0.0])
    held = oc.u.copy()
    u = oc.update(20e-3, [bad, 0.0])
    np.testing.assert_array_equal(u, held)  # the torque held
    assert np.all(np.isfinite(oc.q_hat)) and np.all(np.isfinite(oc.p_hat))
    u = oc.update(21e-3, [0.0, 0.0])
    assert np.all(np.isfinite(u)) and oc.bad_samples == 1
    (d,) = oc.detections
    assert (d.kind, d.joint, d.joint_name, d.t, d.end_t) == ("sensor", 0, "joint1", 0.02, 0.021)


def test_too_many_bad_samples_apply_the_sensor_reaction():
    oc = _oc()
    for k in range(5):
        oc.update(k * 1e-3, [0.1, 0.1])
    for k in range(5, 5 + oc.max_bad_samples + 2):
        oc.update(k * 1e-3, [np.nan, np.nan])
    assert oc.mode == "hold" and oc._hold is not None


def _tracking_max(setup, log):
    after = log["t"] >= 2.0
    return float(np.max(np.abs(log["q"][after] - log["q_ref"][after])))


@pytest.mark.slow  # two full 10 s runs of the main job
def test_a_burst_of_five_nan_samples_costs_at_most_twice_the_tracking_error():
    """Run the shipped main job by hand with a burst of five NaN samples in the loop."""
    setup = load_setup(CONFIG)
    clean, _ = run(setup)
    base = _tracking_max(setup, clean.log)
    setup = load_setup(CONFIG)
    loop = setup.closed_loop()
    oc, plant = loop.controller, loop.plant
    t_burst = 5.0
    qs = []
    for k in range(int(round(setup.settings.duration / setup.settings.control_dt))):
        t = k * setup.settings.control_dt
        q = plant.q.copy()
        qs.append(q)
        measured = np.full_like(q, np.nan) if t_burst <= t < t_burst + 0.005 - 1e-9 else q
        plant.advance(oc.update(t, measured))
    q = np.array(qs)
    t = np.arange(len(qs)) * setup.settings.control_dt
    y_r = setup.reference.sample(t)[0]
    burst = float(np.max(np.abs(q - y_r)[t >= 2.0]))
    assert oc.bad_samples == 5 and [d.kind for d in oc.detections] == ["sensor"]
    assert burst <= 2 * base, (burst, base)
