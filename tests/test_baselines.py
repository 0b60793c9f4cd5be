"""Baseline controllers, velocity sources, sensor realism and smc-pin compare."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from smc_pin import load_robot
from smc_pin.apps.compare import compare, write_comparison
from smc_pin.apps.run import build, run
from smc_pin.control import CONTROLLERS, ComputedTorque, SlidingModeController
from smc_pin.control.velocity import FilteredDifference
from smc_pin.setup.loading import load_config
from smc_pin.sim.sensors import DelayLine, PositionSensor

from .conftest import REPO

CONFIG = REPO / "configs" / "two_link.yaml"
LIMITS = np.array([150.0, 75.0])


def run_case(*overrides: str):
    cfg, base = load_config(CONFIG, list(overrides))
    setup = build(cfg, base)
    return setup, *run(setup)


@pytest.mark.parametrize("controller", CONTROLLERS.names())
def test_each_controller_runs_with_finite_bounded_torque(controller):
    _, result, s = run_case(f"controller.type={controller}", "sim.duration=2", "metrics.after=1.2")
    assert not s["diverged"] and s["steps"] == 2000
    assert np.all(np.isfinite(result.log["u"])) and np.all(np.abs(result.log["u"]) <= LIMITS)
    assert max(s["tracking_max"]) < 0.05


def test_computed_torque_is_the_adaptive_law_with_eta_zero(rng):
    model = load_robot(REPO / "urdf" / "two_link.urdf", payload_frame="tip")
    ct = ComputedTorque(model, psi=[20, 15])
    smc = SlidingModeController(model, psi=[20, 15], k=1.0, adaptive=True, lambda_c=0, rho_c=0)
    smc.reset(0.0)
    for _ in range(20):
        q, dq, y, dy, ddy = rng.normal(size=(5, 2))
        d = rng.normal(size=1)
        a = ct.step(q, dq, y, dy, ddy, 1e-3, 3.1, d)
        b = smc.step(q, dq, y, dy, ddy, 1e-3, 3.1, d)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


@pytest.mark.slow  # full-length runs
def test_classical_sign_smc_chatters_a_hundred_times_more():
    _, _, adaptive = run_case("model.error=0")
    _, _, sign = run_case("model.error=0", "controller.type=sign_smc")
    ratio = min(np.array(sign["control_tv_per_s"]) / np.array(adaptive["control_tv_per_s"]))
    assert ratio >= 100, ratio


@pytest.mark.parametrize("source", ["finite_difference", "measured"])
def test_velocity_sources(source):
    setup, result, s = run_case(f"velocity.source={source}", "model.error=0", "sim.duration=3")
    assert not s["diverged"] and max(s["tracking_max"]) < 5e-3
    if source == "measured":
        np.testing.assert_array_equal(result.log["dq_used"], result.log["dq"])
    else:
        lag = np.abs(result.log["dq_used"] - result.log["dq"])[1000:].max()
        assert 0 < lag < 0.2


def test_position_noise_statistics_and_seed():
    sigma = np.array([1e-3, 5e-4])
    sensor = PositionSensor(sigma, np.zeros(2), seed=3)
    y = np.array([sensor.measure(np.zeros(2)) for _ in range(20000)])
    np.testing.assert_allclose(y.mean(axis=0), 0.0, atol=4 * sigma.max() / np.sqrt(20000))
    np.testing.assert_allclose(y.std(axis=0), sigma, rtol=0.03)
    again = PositionSensor(sigma, np.zeros(2), seed=3)
    np.testing.assert_array_equal(again.measure(np.zeros(2)), y[0])


def test_quantisation_is_whole_counts_within_half_a_count():
    res = np.array([1e-3, 2e-3])
    sensor = PositionSensor(np.zeros(2), res, seed=0)
    q = np.random.default_rng(1).uniform(-1, 1, size=(500, 2))
    y = np.array([sensor.measure(x) for x in q])
    counts = y / res
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)
    assert np.all(np.abs(y - q) <= res / 2 + 1e-12)


def test_delay_line_and_the_loop_apply_the_torque_late():
    line = DelayLine(2, 1)
    out = [line.push(np.array([float(i)]))[0] for i in range(1, 6)]
    assert out == [0.0, 0.0, 1.0, 2.0, 3.0]
    _, result, _ = run_case("sensor.delay=3", "sim.duration=0.2")
    u, u_cmd = result.log["u"], result.log["u_cmd"]
    np.testing.assert_array_equal(u[:3], 0.0)
    np.testing.assert_array_equal(u[3:], np.clip(u_cmd[:-3], -LIMITS, LIMITS))


def test_filtered_difference_tracks_a_ramp():
    f = FilteredDifference(20.0, np.zeros(1))
    for k in range(1, 2000):
        v = f.step(np.array([0.5 * k * 1e-3]), 1e-3)
    np.testing.assert_allclose(v, [0.5], rtol=1e-6)


def test_compare_writes_its_outputs(tmp_path):
    records = compare(CONFIG, ["adaptive_smc", "sign_smc"], ["observer"], ["sim.duration=1",
                      "metrics.after=0.5"])  # fmt: skip
    files = write_comparison(tmp_path, records, "test")
    names = {p.name for p in files}
    assert {"comparison.csv", "comparison.md", "tracking_error.png", "torque.png",
            "identification.png"} <= names  # fmt: skip
    rows = list(csv.DictReader((tmp_path / "comparison.csv").open()))
    assert [r["run"] for r in rows] == ["adaptive_smc", "sign_smc"]
    assert float(rows[1]["control_tv_per_s[joint1]"]) > 10 * float(
        rows[0]["control_tv_per_s[joint1]"]
    )
    md = (tmp_path / "comparison.md").read_text()
    assert "| adaptive_smc |" in md and "| sign_smc |" in md


def test_compare_cli_rejects_unknown_controller(tmp_path):
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, "-m", "smc_pin", "compare", str(CONFIG), "--controllers", "pid",
         "--out", str(tmp_path / "o")], capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert proc.returncode == 2 and "unknown 'pid'" in proc.stderr and "slotine_li" in proc.stderr
