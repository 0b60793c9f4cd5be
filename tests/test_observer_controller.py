"""The ObserverController: one object driven by measurements, whatever loop drives it."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from smc_pin import ObserverController
from smc_pin.apps.run import run
from smc_pin.setup.build import load_setup

from .conftest import REPO

CONFIGS = REPO / "configs"


def _own_loop(setup, steps):
    """A loop written against the public pieces: the controller and a plant, nothing else."""
    oc, plant = setup.controller, setup.plant
    oc.reset(setup.q0)
    plant.reset(setup.q0, setup.dq0)
    q_log = np.zeros((steps, plant.nv))
    for k in range(steps):
        q_log[k] = plant.q
        plant.advance(oc.update(k * oc.period, plant.q))
    return q_log


@pytest.mark.parametrize(
    "config, overrides",
    [
        ("two_link", ["sim.duration=1"]),
        ("two_link", ["sim.duration=1", "velocity.source=finite_difference"]),
        ("two_link", ["sim.duration=1", "controller.type=slotine_li"]),
        ("panda", ["sim.duration=0.3"]),
    ],
)
def test_own_loop_reproduces_the_run_exactly(config, overrides):
    reference, _ = run(load_setup(CONFIGS / f"{config}.yaml", overrides))
    q = _own_loop(load_setup(CONFIGS / f"{config}.yaml", overrides), reference.steps)
    np.testing.assert_array_equal(q, reference.log["q"])


def test_example_loop_reproduces_the_mujoco_run():
    spec = importlib.util.spec_from_file_location("own_loop", REPO / "examples/own_loop_mujoco.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    log = module.simulate(duration=2.0)
    result, _ = run(
        load_setup(CONFIGS / "two_link.yaml", ["sim.duration=2", "plant.engine=mujoco"])
    )
    np.testing.assert_allclose(log["q"], result.log["q"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(log["u"], result.log["u"], rtol=0, atol=1e-9)


def test_example_fault_loop_detects_rides_through_and_accommodates():
    """examples/own_loop_faults.py: a user's MuJoCo loop on the UR5 pushes the forearm, spoils
    five shoulder samples, runs a sample late and misses the next, and halves the elbow's
    torque. Each is detected (the callback hears every detection), the push within 30 ms, the
    loss within 200 ms with its gain within 10%, and the arm tracks after the accommodation
    within 5x of before the faults."""
    spec = importlib.util.spec_from_file_location("faults", REPO / "examples/own_loop_faults.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = module.simulate(duration=8.0)
    found = {d.kind: d for d in out["detections"]}
    assert set(found) == {"collision", "sensor", "actuator"}, out["detections"]
    assert 3.0 <= found["collision"].t <= 3.03
    assert found["sensor"].t == pytest.approx(4.0) and found["sensor"].magnitude == 5
    loss = found["actuator"]
    assert loss.joint_name == "elbow_joint" and 6.0 <= loss.t <= 6.2
    assert loss.magnitude == pytest.approx(0.5, rel=0.1)
    assert out["missed_samples"] == 1 and out["bad_samples"] == 5
    heard = {(t, kind) for t, kind, _ in out["heard"]}
    assert all((d.t, d.kind) in heard for d in out["detections"])
    t, err = out["t"], out["error"]
    before = err[(t >= 2.0) & (t < 3.0)].max()
    assert err[t >= 6.5].max() <= 5 * before


def test_from_config_is_ready_and_reports_its_state():
    oc = ObserverController.from_config(CONFIGS / "two_link.yaml", ["model.error=0"])
    assert oc.period == 1e-3 and oc.n == 2 and oc.n_p == 2
    u = oc.update(0.0, np.zeros(2))
    assert u.shape == (2,) and np.all(np.abs(u) <= oc.torque_limit)
    assert np.all(np.abs(oc.u_cmd) >= np.abs(u))
    for name in ("p_hat", "p_fed", "q_hat", "dq_hat", "eta"):
        assert np.all(np.isfinite(getattr(oc, name))), name
    assert oc.well_conditioned in (True, False)
    oc.update(1e-3, np.zeros(2))
    assert oc.t == pytest.approx(2e-3)


def test_calls_must_be_one_period_apart():
    oc = ObserverController.from_config(CONFIGS / "two_link.yaml")
    oc.update(0.0, np.zeros(2))
    with pytest.raises(ValueError, match=r"expected t = 0.001 s.*between two samples"):
        oc.update(0.0025, np.zeros(2))
    oc.update(0.001, np.zeros(2))  # the right time still works after a refused call


def test_update_before_reset_and_a_missing_measured_velocity_are_refused():
    setup = load_setup(CONFIGS / "two_link.yaml", ["velocity.source=measured"])
    fresh = ObserverController(
        controller=setup.controller.controller, observer=setup.controller.observer,
        reference=setup.reference, period=1e-3, torque_limit=np.inf,
        velocity_source="measured",
    )  # fmt: skip
    with pytest.raises(ValueError, match="before reset"):
        fresh.update(0.0, np.zeros(2))
    oc = setup.controller
    oc.reset(setup.q0)
    with pytest.raises(ValueError, match="pass velocity="):
        oc.update(0.0, setup.q0)
    assert oc.update(0.0, setup.q0, velocity=np.zeros(2)).shape == (2,)


def test_reset_starts_over_exactly():
    oc = ObserverController.from_config(CONFIGS / "two_link.yaml", ["model.error=0.1"])
    q = np.array([0.01, -0.02])
    first = [oc.update(k * 1e-3, q * k).copy() for k in range(50)]
    p_after = oc.p_hat.copy()
    oc.reset(np.zeros(2))
    again = [oc.update(k * 1e-3, q * k).copy() for k in range(50)]
    np.testing.assert_array_equal(np.array(first), np.array(again))
    np.testing.assert_array_equal(oc.p_hat, p_after)
    oc.reset(np.zeros(2), t0=5.0)
    oc.update(5.0, np.zeros(2))  # t0 moves the clock


def test_applied_torque_is_what_the_observer_sees():
    a = ObserverController.from_config(CONFIGS / "two_link.yaml")
    b = ObserverController.from_config(CONFIGS / "two_link.yaml")
    a.update(0.0, np.zeros(2))
    b.update(0.0, np.zeros(2), applied_torque=np.zeros(2))
    np.testing.assert_array_equal(a.u, b.u)  # the same command ...
    assert not np.array_equal(a.dq_hat, b.dq_hat)  # ... but the observer saw another torque


def test_slotine_li_reports_the_estimate_in_its_loop():
    setup = load_setup(
        CONFIGS / "two_link.yaml", ["sim.duration=0.5", "controller.type=slotine_li"]
    )
    oc = setup.controller
    result, summary = run(setup)
    # the reported estimate is the controller's own (what its torque uses) ...
    assert oc.p_hat is oc.controller.p_hat
    np.testing.assert_array_equal(result.log["p_hat"], result.log["p_fb"])
    assert np.any(result.log["p_hat"][-1] != result.log["p_hat"][0])  # it adapted
    # ... while the identifier beside it feeds the observer only
    assert oc.identifier is not None
    assert not np.array_equal(oc.observer_feedback.value, oc.p_hat)


def test_slotine_li_adapts_without_an_identifier():
    setup = load_setup(
        CONFIGS / "two_link.yaml",
        ["sim.duration=0.2", "controller.type=slotine_li", "identifier.enabled=false"],
    )
    oc = setup.controller
    assert oc.identifier is None
    setup.closed_loop().run()
    assert np.any(oc.p_hat != oc.controller.p0)


def test_from_config_builds_no_plant(monkeypatch):
    """A robot's loop has its own plant: from_config compiles no MuJoCo model."""
    import smc_pin.setup.build as build_module
    from smc_pin import ObserverController

    def refuse(*_args, **_kwargs):
        raise AssertionError("from_config built a plant")

    monkeypatch.setattr(build_module, "build_plant", refuse)
    oc = ObserverController.from_config(CONFIGS / "ur5_mujoco.yaml")
    assert oc.n == 6 and oc.t == 0.0
