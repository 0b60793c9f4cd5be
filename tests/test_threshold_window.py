"""The thresholds' learning window checked: a transient in it is reported, a floor is not."""

from __future__ import annotations

import numpy as np
import pytest

from smc_pin.apps.run import run
from smc_pin.apps.run_checks import fault_warnings
from smc_pin.control.detection import FaultDetector
from smc_pin.setup.build import load_setup

from .conftest import REPO

T = 1e-3
NAMES = ["a", "b", "c"]


def _residual(t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A fault-free floor that moves with the motion (up to 3x over the window) and noise."""
    floor = 0.05 * rng.standard_normal((len(t), 3))
    return floor + np.outer(0.2 + 0.15 * np.sin(2.0 * t), [1.0, 0.6, 0.3])


def _learn(r: np.ndarray, t: np.ndarray, allowed: np.ndarray | None = None) -> FaultDetector:
    d = FaultDetector(joint_names=NAMES, period=T, decoupled=False)
    for k, tk in enumerate(t):
        d.step(tk, r[k], np.zeros(3), allowed=None if allowed is None else allowed[k])
    return d


def test_a_contact_in_the_warm_up_stands_out_and_a_moving_floor_does_not():
    t = np.arange(0.0, 1.6, T)
    r = _residual(t, np.random.default_rng(3))
    clean = _learn(r, t)
    assert clean.armed and clean.standouts == []
    bump = np.where((t >= 1.0) & (t < 1.08), np.sin(np.pi * (t - 1.0) / 0.08), 0.0)
    hit = r + np.outer(bump, [0.2, 0.5, 4.0])  # a contact on the last link at t = 1 s
    d = _learn(hit, t)
    (s,) = d.standouts
    assert s["joint"] == "c" and s["window"] == [0.5, 1.5]
    assert s["t"][0] <= 1.0 and s["t"][1] >= 1.08 and s["t"][1] - s["t"][0] <= 0.3 + 1e-9
    assert s["peak"] == pytest.approx(np.abs(hit[(t >= 0.5) & (t < 1.5), 2]).max())
    assert s["ratio"] > 4 and s["threshold"] == pytest.approx(d.threshold[2])
    assert s["threshold_rest"] < s["threshold"] / 4  # what the rest of the window gives
    (warning,) = fault_warnings({"events": [], "false_alarms": 0, "standouts": d.standouts})
    assert "on c peaked at" in warning and "detection.warmup" in warning
    # what a reversal's dry friction may leave (the stiction allowance's) is no transient
    excused = _learn(hit, t, allowed=hit - np.outer(bump, [0.2, 0.5, 4.0]))
    assert excused.standouts == [] and excused.threshold[2] == pytest.approx(d.threshold[2])


def test_a_start_up_transient_stands_out_and_a_window_learnt_again_is_checked_too():
    t = np.arange(0.0, 4.6, T)
    rng = np.random.default_rng(4)
    r = _residual(t, rng)
    r[:, 0] += 12.0 * np.exp(-(t - 0.5) / 0.04) * (t >= 0.5)  # decaying from the window's start
    d = FaultDetector(joint_names=NAMES, period=T, decoupled=False)
    for k, tk in enumerate(t):
        if k == int(3.0 / T):
            d.relearn(tk, "offset", tk)  # over [3, 4] s, with a contact in it at 3.5 s
        x = r[k] + (np.array([0.0, 3.0, 0.0]) if 3.5 <= tk < 3.55 else 0.0)
        d.step(tk, x, np.zeros(3))
    first, again = d.standouts
    assert first["joint"] == "a" and first["t"][0] == 0.5 and first["window"] == [0.5, 1.5]
    assert again["joint"] == "b" and again["window"] == [3.0, 4.0]
    assert again["t"][0] <= 3.5 < again["t"][1]


@pytest.mark.slow  # two 1.6 s runs of the UR5
def test_a_fault_injected_in_the_warm_up_is_said_at_set_up_and_after_the_run():
    contact = "{kind: collision, t: 1.0, duration: 0.1, frame: wrist_1_link, force: [0, 0, -40]}"
    over = ["sim.duration=1.6", "sensor.noise_std=0"]
    setup = load_setup(REPO / "configs" / "ur5_faults.yaml", [*over, f"plant.faults=[{contact}]"])
    (said,) = [w for w in setup.warnings if "detection.warmup" in w]
    assert said.startswith("plant.faults[0]: the collision fault at t = 1 s")
    _, s = run(setup)
    (standout,) = s["faults"]["standouts"]
    assert standout["t"][0] <= 1.0 < standout["t"][1]
    assert standout["threshold"] > 4 * standout["threshold_rest"]
    assert any("peaked at" in w for w in s["warnings"])
    setup = load_setup(REPO / "configs" / "ur5_faults.yaml", [*over, "plant.faults=[]"])
    assert not [w for w in setup.warnings if "detection.warmup" in w]
    late = load_setup(REPO / "configs" / "ur5_faults.yaml", ["detection.warmup=[5, 12]"])
    (said, *faults) = [w for w in late.warnings if "detection.warmup" in w]
    assert said.startswith("detection.warmup: [5, 12] s does not end before sim.duration = 10 s")
    assert [w.split(":")[0] for w in faults] == ["plant.faults[1]", "plant.faults[2]"]
    _, s = run(setup)
    assert s["faults"]["standouts"] == []
