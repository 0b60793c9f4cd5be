"""Every shipped config runs in full and meets the any-URDF targets (10 s at 1 kHz)."""

from __future__ import annotations

import numpy as np
import pytest

from smc_pin.apps.run import build, run
from smc_pin.setup.loading import load_config

from .conftest import REPO

ARMS = ["ur5", "panda", "kinova"]


@pytest.mark.slow  # full-length runs
@pytest.mark.parametrize("name", ARMS)
def test_arm_config_meets_targets(name):
    cfg, base = load_config(REPO / "configs" / f"{name}.yaml")
    assert cfg.sim.duration == 10.0 and cfg.sim.control_dt == 1e-3 and cfg.model.error == 0
    setup = build(cfg, base)
    assert setup.warnings == []
    result, s = run(setup)
    assert not s["diverged"] and s["steps"] == 10_000
    assert max(s["tracking_max"]) < 0.01, s["tracking_max"]
    mean_mass = float(np.mean(result.log["p_true"][result.log["t"] >= 2.0, 0]))
    assert s["payload_error_rms"] < 0.05 * mean_mass
    assert max(s["control_tv_per_s"]) < 100, s["control_tv_per_s"]
    assert np.all(np.abs(result.log["u"]) <= setup.plant.torque_limit)
    assert s["ill_conditioned_steps"] == 0


@pytest.mark.slow  # full-length runs
def test_the_robot_that_is_not_its_model_runs_and_is_reported_honestly():
    """UR5 on MuJoCo with armature and dry friction the URDF lacks: it ships calibrated (its
    payload within 0.5%); on the nominal URDF it runs the whole 10 s within the torque limits
    and tracks what it tracks, far from the exact-model target."""
    cfg, base = load_config(REPO / "configs" / "ur5_mujoco.yaml")
    assert cfg.plant.engine == "mujoco" and cfg.model.calibration
    result, s = run(build(cfg, base))
    mean_payload = float(np.mean(result.log["p_true"][:, 0]))
    assert s["payload_error_rms"] <= 0.005 * mean_payload, s["payload_error_rms"]
    cfg, base = load_config(REPO / "configs" / "ur5_mujoco.yaml", ["model.calibration=null"])
    setup = build(cfg, base)
    assert setup.warnings == []
    result, nominal = run(setup)
    assert not nominal["diverged"] and nominal["steps"] == 10_000
    assert np.all(np.abs(result.log["u"]) <= setup.plant.torque_limit)
    assert nominal["payload_error_rms"] > 0.1 * mean_payload  # 0.39 kg: what calibration fixes
    # the same controller on the plant that is its model tracks far better: the gap is the
    # unmodelled armature and friction, which is what this config is for
    ur5 = run(build(*load_config(REPO / "configs" / "ur5.yaml")))[1]
    assert max(nominal["tracking_rms"]) > 10 * max(ur5["tracking_rms"])
    assert max(s["tracking_rms"]) < 0.1 * max(nominal["tracking_rms"])


def test_every_config_in_the_repo_is_tested():
    shipped = {p.stem for p in (REPO / "configs").glob("*.yaml")}
    # (ur5_faults: test_faults.py; panda_pick_place: test_motions.py)
    assert shipped == {"two_link", *ARMS, "ur5_mujoco", "ur5_faults", "panda_pick_place"}
