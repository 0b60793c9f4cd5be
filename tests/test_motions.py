"""Motions a robot user writes: waypoints under limits (Ruckig), sampled trajectories (a file, a
plan), Cartesian paths by differential IK (pink)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from smc_pin import load_robot
from smc_pin.sim.cartesian import plan_cartesian
from smc_pin.sim.planning import LimitedWaypointReference
from smc_pin.sim.trajectory import SampledReference


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_limited_waypoints_keep_their_limits_and_rest_on_each_waypoint(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 7))
    q = rng.uniform(-1.5, 1.5, (int(rng.integers(2, 6)), n))
    vmax, amax, jmax = rng.uniform(0.3, 2.0, n), rng.uniform(0.5, 5.0, n), rng.uniform(5, 50, n)
    ref = LimitedWaypointReference(q, vmax, amax, jmax)
    t = np.linspace(0.0, ref.duration + 0.5, 20001)
    _, dy, ddy = ref.sample(t)
    assert np.all(np.abs(dy) <= vmax * (1 + 1e-6)) and np.all(np.abs(ddy) <= amax * (1 + 1e-6))
    y, dy, ddy = ref.sample(ref.times)
    np.testing.assert_allclose(y, q, atol=1e-9)
    np.testing.assert_allclose(dy, 0.0, atol=1e-9)
    np.testing.assert_allclose(ddy, 0.0, atol=1e-9)
    # time-optimal: some joint reaches a limit on each segment
    for a, b in zip(ref.times[:-1], ref.times[1:], strict=True):
        _, dys, ddys = ref.sample(np.linspace(a, b, 2001))
        share = np.max(np.maximum(np.abs(dys) / vmax, np.abs(ddys) / amax))
        assert share > 0.99


def test_limited_waypoints_refuse_bad_limits():
    with pytest.raises(ValueError, match=r"waypoints\.max_velocity: every limit must be > 0"):
        LimitedWaypointReference([[0.0], [1.0]], 0.0, 1.0)
    with pytest.raises(ValueError, match=r"at least 2 waypoints"):
        LimitedWaypointReference([[0.0]], 1.0, 1.0)


def test_a_sampled_trajectory_passes_through_its_rows_and_is_c2():
    t = np.sort(np.random.default_rng(3).uniform(0, 5, 40))
    q = np.column_stack([np.sin(t), np.cos(2 * t)])
    dq = np.column_stack([np.cos(t), -2 * np.sin(2 * t)])
    for ref in (SampledReference(t, q), SampledReference(t, q, dq)):
        y, _, _ = ref.sample(t)
        np.testing.assert_allclose(y, q, atol=1e-12)
        eps = 1e-7  # q̈ continuous across every inner row
        _, _, left = ref.sample(t[1:-1] - eps)
        _, _, right = ref.sample(t[1:-1] + eps)
        assert np.max(np.abs(left - right)) < 1e-4
    with pytest.raises(ValueError, match=r"row 3: t = .* does not come after"):
        SampledReference([0.0, 1.0, 1.0], np.zeros((3, 1)))


@pytest.mark.parametrize(("name", "frame", "q0"), [
    ("ur5", "tool0", [0.0, -1.2, 1.3, -1.6, -1.57, 0.0]),
    ("panda", "panda_hand_tcp", [0.0, -0.4, 0.0, -2.2, 0.0, 1.9, 0.8]),
])  # fmt: skip
def test_a_cartesian_path_passes_its_points_and_stays_on_its_lines(name, frame, q0):
    robot = load_robot(name, locked_joints=["panda_finger_joint1", "panda_finger_joint2"]
                       if name == "panda" else ())  # fmt: skip
    model, data = robot.model, robot.model.createData()
    fid = model.getFrameId(frame)
    pin.framesForwardKinematics(model, data, np.array(q0))
    p0 = data.oMf[fid].translation.copy()
    points = [p0 + [0.08, 0.0, 0.0], p0 + [0.08, 0.1, -0.06], p0 + [-0.02, 0.05, 0.03]]
    plan = plan_cartesian(robot, np.array(q0), frame, points, 0.2, 0.6)

    def position(q):
        pin.framesForwardKinematics(model, data, q)
        return data.oMf[fid].translation.copy()

    for tp, point in zip(plan.arrivals[1:], points, strict=True):
        assert np.linalg.norm(position(plan.sample(np.array([tp]))[0][0]) - point) < 1e-3
    t = np.linspace(0, plan.arrivals[-1], 1500)
    y = plan.sample(t)[0]
    anchors = np.vstack([p0, points])
    for k in range(0, len(t), 5):  # the distance to the segment the motion is on
        i = min(int(np.searchsorted(plan.arrivals, t[k], side="right")) - 1, len(points) - 1)
        a, b = anchors[i], anchors[i + 1]
        p = position(y[k])
        s = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0, 1)
        assert np.linalg.norm(p - (a + s * (b - a))) < 2e-3


def test_an_unreachable_point_is_named():
    robot = load_robot("ur5")
    q0 = np.array([0.0, -1.2, 1.3, -1.6, -1.57, 0.0])
    with pytest.raises(ValueError, match=r"cartesian\.points\[1\] \[2\.0, 0\.0, 0\.5\]: the frame"):
        plan_cartesian(robot, q0, "tool0", [[0.4, 0.1, 0.4], [2.0, 0.0, 0.5]], 0.3, 1.0)


# -- the calibration's excitation, planned and replayed ------------------------------------------
@pytest.mark.slow  # three 20 s runs and two calibrations
def test_a_planned_excitation_replayed_by_file_calibrates_as_calibrate_does(tmp_path):
    """`calibrate --plan` writes the excitations; each tracked through reference.file (as a
    real robot would track it), logged, and calibrated with --from-log / --validate-on gives
    the calibration `smc-pin calibrate` computes running them itself."""
    import json

    import yaml

    from smc_pin.apps.calibration import calibrate
    from smc_pin.apps.calibration.excitation import excitation_overrides
    from smc_pin.apps.calibration.plan import plan
    from smc_pin.apps.run import run
    from smc_pin.setup.build import load_setup
    from smc_pin.setup.loading import load_config
    from smc_pin.sim.references import ExpressionReference

    from .conftest import REPO

    config = REPO / "configs" / "two_link.yaml"
    doc = plan(config, tmp_path / "plan", echo=lambda m: None)
    cfg, _ = load_config(config)
    logs = {}
    for name, exc in doc["excitations"].items():
        path = tmp_path / "plan" / exc["file"]
        t, *_ = np.loadtxt(path, delimiter=",", skiprows=1, max_rows=2).T[:1]
        y0, dy0, _ = ExpressionReference(exc["expressions"]).sample(np.zeros(1))
        overrides = [o for o in excitation_overrides(cfg, exc["expressions"], y0[0], dy0[0])
                     if not o.startswith("reference.q=")]  # fmt: skip
        setup = load_setup(config, [*overrides, "reference.q=null", f"reference.file={path}"])
        ref = setup.reference.sample(np.loadtxt(path, delimiter=",", skiprows=1)[:, 0])
        rows = np.loadtxt(path, delimiter=",", skiprows=1)
        np.testing.assert_allclose(ref[0], rows[:, 1:3], rtol=0, atol=1e-9)  # the file's rows
        result, _ = run(setup)
        logs[name] = tmp_path / f"{name}.npz"
        np.savez(logs[name], **result.log)
    fresh = calibrate(config, tmp_path / "a", echo=lambda m: None, progress=False)
    replayed = calibrate(config, tmp_path / "b", from_log=[logs["fit"], logs["fit_2"]],
                         validate_on=logs["validation"], echo=lambda m: None,
                         progress=False)  # fmt: skip
    a = yaml.safe_load((tmp_path / "a" / "calibration.yaml").read_text())
    b = yaml.safe_load((tmp_path / "b" / "calibration.yaml").read_text())
    for body_a, body_b in zip(a["bodies"], b["bodies"], strict=True):
        np.testing.assert_allclose(body_b["mass"], body_a["mass"], rtol=1e-6)
        np.testing.assert_allclose(body_b["inertia"], body_a["inertia"], rtol=1e-6, atol=1e-6)
    # (both at the noise-free floor, 2e-8 N·m: equal there, to its own round-off)
    np.testing.assert_allclose(replayed["validation_residual_rms_calibrated"],
                               fresh["validation_residual_rms_calibrated"],
                               rtol=0, atol=1e-8)  # fmt: skip
    assert json.loads((tmp_path / "plan" / "excitation.json").read_text())["joint_names"]
