"""Section 4 of the paper, end to end: the targets, the feedback stabilisation, the outputs."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

from smc_pin.apps.run import build, run
from smc_pin.setup.loading import load_config

from .conftest import REPO

pytestmark = pytest.mark.slow  # full runs, the browser or a cluster: CI runs them

CONFIG = REPO / "configs" / "two_link.yaml"
LIMITS = np.array([150.0, 75.0])


def run_case(*overrides: str):
    cfg, base = load_config(CONFIG, list(overrides))
    setup = build(cfg, base)
    result, summary = run(setup)
    return setup, result, summary


@pytest.fixture(scope="module")
def shipped():
    return run_case()


@pytest.fixture(scope="module")
def exact():
    return run_case("model.error=0")


def test_shipped_config_meets_its_targets(shipped):
    setup, result, s = shipped
    assert not s["diverged"] and s["steps"] == 10_000
    assert max(s["tracking_max"]) < 0.03
    assert max(s["control_tv_per_s"]) < 500
    assert np.all(np.abs(result.log["u"]) <= LIMITS)
    assert np.all(np.isfinite(result.log["p_hat"]))


def test_exact_model_meets_its_targets(exact):
    _, _, s = exact
    assert not s["diverged"]
    assert max(s["tracking_max"]) < 1e-3
    assert s["payload_error_rms"] < 0.05
    assert max(s["disturbance_error_rms"]) < 0.2
    assert max(s["control_tv_per_s"]) < 500


def test_model_error_biases_the_estimates_not_the_tracking(shipped, exact):
    # the 10% error has nowhere to go but into m̂_p and d̂ (n = n_p = 2): a bias, not a bug
    assert shipped[2]["payload_error_rms"] > 10 * exact[2]["payload_error_rms"]
    assert max(shipped[2]["tracking_max"]) < 0.03


def test_saturation_is_reported_during_the_transient(shipped):
    _, result, s = shipped
    assert max(s["saturation_fraction_all"]) > 0  # the start saturates (|u1| = 150)
    assert max(s["saturation_fraction"]) == 0  # after 2 s it does not


@pytest.mark.parametrize(
    ("overrides", "chatters"),
    [
        # the literal pairing with the raw estimate fed back: a dead-beat loop, chattering
        (("identifier.pairing=current", "identifier.feedback.controller.mode=raw"), True),
        # the same pairing with the low-pass: smooth
        (("identifier.pairing=current",), False),
        # the raw estimate in the observer's model chatters; the default low-pass does not
        (("identifier.feedback.observer.mode=raw",), True),
        (("identifier.feedback.observer.tau=0.05",), True),
    ],
)
def test_feedback_filter_is_what_keeps_the_torque_smooth(overrides, chatters):
    _, _, s = run_case("model.error=0", *overrides)
    tv = max(s["control_tv_per_s"])
    if chatters:
        assert tv > 500, tv
    else:
        assert tv < 100 and max(s["tracking_max"]) < 1e-3


def test_same_config_gives_bit_identical_logs(exact):
    _, again, _ = run_case("model.error=0")
    for key, arr in exact[1].log.items():
        np.testing.assert_array_equal(arr, again.log[key], err_msg=key)


def test_paper_closed_form_as_plant_and_model():
    _, _, s = run_case("plant.dynamics=paper_closed_form", "model.error=0")
    assert not s["diverged"]
    assert max(s["tracking_max"]) < 1e-3 and s["payload_error_rms"] < 0.05


def test_ill_conditioned_regression_is_counted_not_a_crash():
    # at rest, hanging down: the payload column of Φ is zero at every sample
    _, result, s = run_case(
        "reference.q=[0, 0]", "plant.payload_mass=1", "plant.disturbance=[0]", "sim.duration=0.5",
        "observer.dq_hat0=0", "metrics.after=0",
    )  # fmt: skip
    assert s["ill_conditioned_steps"] > 100
    assert not s["diverged"] and np.all(np.isfinite(result.log["p_hat"]))


def test_divergence_is_detected_and_reported():
    # a bandwidth the observer's estimate cannot support, with no torque limit to save it
    _, result, s = run_case(
        "controller.psi=300", "robot.torque_limit=.inf", "sim.duration=1",
        "identifier.enabled=false",
    )  # fmt: skip
    assert s["diverged"] and s["steps"] < 1000
    assert "joint" in s["divergence_reason"] and "t =" in s["divergence_reason"]
    assert len(result.log["t"]) == s["steps"]


def test_cli_run_writes_every_result(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "smc_pin", "run", str(CONFIG), "--out", str(out), "-q",
           "--set", "sim.duration=3", "--set", "model.error=0"]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    assert "tracking_max" in proc.stdout
    names = {p.name for p in out.iterdir()}
    assert {"config.yaml", "summary.json", "log.npz", "tracking.png", "identification.png"} <= names
    summary = json.loads((out / "summary.json").read_text())
    for key in ("tracking_rms", "tracking_max", "velocity_error_rms", "payload_error_rms",
                "disturbance_error_rms", "control_tv_per_s", "max_abs_torque",
                "saturation_fraction", "ill_conditioned_steps", "diverged", "steps",
                "sim_time_s", "wall_time_s"):  # fmt: skip
        assert key in summary, key
    assert len(summary["tracking_max"]) == 2 and summary["steps"] == 3000
    log = np.load(out / "log.npz")
    for key in ("t", "q", "dq", "q_ref", "dq_ref", "q_hat", "dq_hat", "u", "p_hat", "p_true",
                "theta1", "theta2", "eta"):  # fmt: skip
        assert log[key].shape[0] == 3000, key
    assert (out / "tracking.png").read_bytes()[:4] == b"\x89PNG"
    # the saved config is resolved and re-runs to the same numbers
    resolved = yaml.safe_load((out / "config.yaml").read_text())
    assert resolved["model"]["error"] == 0 and resolved["sim"]["duration"] == 3
    again = tmp_path / "again"
    proc = subprocess.run(
        [sys.executable, "-m", "smc_pin", "run", str(out / "config.yaml"), "--out", str(again),
         "-q"], capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    np.testing.assert_array_equal(np.load(again / "log.npz")["u"], log["u"])
    # an existing results folder is never overwritten
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert proc.returncode == 2 and "already exists" in proc.stderr
