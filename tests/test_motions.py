"""Motions a robot user writes: waypoints under limits (Ruckig), sampled trajectories (a file, a
plan), Cartesian paths by differential IK (pink)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from smc_pin import load_robot
from smc_pin.dynamics.catalog import ARMS, SHORT_NAMES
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


@pytest.mark.slow  # two 5 s closed-loop runs
@pytest.mark.parametrize(("config", "frame", "q0", "points"), [
    ("ur5", "tool0", [0.0, -1.2, 1.3, -1.6, -1.57, 0.0],
     [[0.5, 0.1, 0.4], [0.5, -0.1, 0.4], [0.4, 0.0, 0.5]]),
    ("panda", "panda_hand_tcp", [0.0, -0.4, 0.0, -2.2, 0.0, 1.9, 0.8],
     [[0.45, 0.1, 0.35], [0.45, -0.1, 0.45], [0.35, 0.0, 0.3]]),
])  # fmt: skip
def test_a_cartesian_path_is_tracked_within_2_mm(config, frame, q0, points):
    """The shipped controller on an exact model tracks a Cartesian reference: the measured frame
    within 2 mm of the reference's at every sample (measured: 1.55 mm on the UR5 and 1.41 mm on
    the Panda in the disturbance's first half second, 0.05 mm after)."""
    import json

    from smc_pin.apps.run import run
    from smc_pin.setup.build import load_setup

    from .conftest import REPO

    ref = {"cartesian": {"frame": frame, "start": q0, "points": points, "max_velocity": 0.2,
                         "max_acceleration": 0.8}}  # fmt: skip
    overrides = [
        "model.error=0",
        f"reference={json.dumps(ref)}",
        "sim.duration=5",
        "viz.html=false",
    ]
    setup = load_setup(REPO / "configs" / f"{config}.yaml", overrides)
    result, s = run(setup)
    assert not s["diverged"]
    model, data = setup.robot.model, setup.robot.model.createData()
    fid = model.getFrameId(frame)
    for k in range(0, len(result.log["t"]), 10):
        pin.framesForwardKinematics(model, data, result.log["q"][k])
        measured = data.oMf[fid].translation.copy()
        pin.framesForwardKinematics(model, data, result.log["q_ref"][k])
        assert np.linalg.norm(measured - data.oMf[fid].translation) < 2e-3, k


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


# -- from the config -----------------------------------------------------------------------------
def _config(tmp_path, reference, robot="ur5", frame="tool0", **extra):
    import yaml

    data = {"robot": {"urdf": robot, "payload_frame": frame}, "reference": reference,
            "sim": {"duration": 3.0}, "viz": {"html": False}, **extra}  # fmt: skip
    path = tmp_path / "motion.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


UR5_Q0 = [0.0, -1.2, 1.3, -1.6, -1.57, 0.0]


def test_limited_waypoints_from_the_config_run_and_track(tmp_path):
    from smc_pin.apps.run import run
    from smc_pin.setup.build import load_setup

    q = [UR5_Q0, [0.4, -1.0, 1.1, -1.4, -1.3, 0.5], UR5_Q0]
    path = _config(tmp_path, {"waypoints": {"q": q, "max_velocity": 1.0,
                                            "max_acceleration": [3, 3, 3, 5, 5, 5],
                                            "max_jerk": 30}})  # fmt: skip
    setup = load_setup(path, ["sim.duration=4"])
    assert isinstance(setup.reference, LimitedWaypointReference)
    _, s = run(setup)
    assert not s["diverged"] and max(s["tracking_max"]) < 5e-3


@pytest.mark.parametrize(("reference", "match"), [
    ({"waypoints": {"q": [UR5_Q0, [9.0, 0, 0, 0, 0, 0]], "max_velocity": 1,
                    "max_acceleration": 1}},
     r"reference\.waypoints\.q\[1\]: joint 'shoulder_pan_joint' at 9 rad is outside"),
    ({"waypoints": {"q": [UR5_Q0, UR5_Q0], "max_velocity": 0, "max_acceleration": 1}},
     r"reference\.waypoints\.max_velocity"),
    ({"waypoints": {"q": [UR5_Q0, UR5_Q0], "t": [0, 1], "max_velocity": 1}},
     r"give the times or the limits, not both"),
    ({"cartesian": {"frame": "tool0", "start": UR5_Q0, "points": [[2.0, 0.0, 0.5]],
                    "max_velocity": 0.2, "max_acceleration": 1.0}},
     r"reference\.cartesian\.points\[0\] \[2\.0, 0\.0, 0\.5\]: the frame 'tool0' stays"),
    ({"cartesian": {"frame": "tool0", "points": [[0.4, 0.1, 0.4]], "max_velocity": 0.2,
                    "max_acceleration": 1.0}},
     r"reference\.cartesian\.start: the joint configuration"),
    ({"cartesian": {"frame": "tool0", "start": UR5_Q0, "points": [[0.4, 0.1, 0.4]],
                    "max_velocity": -1, "max_acceleration": 1.0}},
     r"reference\.cartesian\.max_velocity"),
])  # fmt: skip
def test_bad_motions_are_named(tmp_path, reference, match):
    from smc_pin import ConfigError
    from smc_pin.setup.build import load_setup

    with pytest.raises(ConfigError, match=match):
        load_setup(_config(tmp_path, reference))


def _trajectory_csv(path, names, t, q, header_extra=()):
    rows = [",".join(["t", *(f"q_{j}" for j in names), *header_extra])]
    rows += [",".join(repr(float(x)) for x in (tk, *qk)) for tk, qk in zip(t, q, strict=True)]
    path.write_text("\n".join(rows) + "\n")
    return path


def test_a_trajectory_file_is_replayed_equal_to_its_rows(tmp_path):
    """Rows at 37 Hz (not the control rate): the reference equals the file at its rows."""
    from smc_pin.setup.build import load_setup

    robot = load_robot("ur5")
    t = np.arange(0.0, 3.0, 1 / 37)
    q = np.array(UR5_Q0) + 0.3 * np.sin(np.outer(t, np.linspace(0.5, 1.5, 6)))
    path = _trajectory_csv(
        tmp_path / "traj.csv", list(reversed(robot.joint_names)), t, q[:, ::-1]
    )  # fmt: skip  (columns in another order: matched by name)
    setup = load_setup(_config(tmp_path, {"file": str(path)}))
    y = setup.reference.sample(t)[0]
    np.testing.assert_allclose(y, q, rtol=0, atol=1e-9)


@pytest.mark.parametrize(("edit", "match"), [
    (lambda t, q: (np.r_[t[:5], t[4], t[6:]], q), r"row 6: t = .* repeats"),
    (lambda t, q: (t, q[:, :5]), r"missing q_wrist_3_joint"),
])  # fmt: skip
def test_bad_trajectory_files_are_named(tmp_path, edit, match):
    from smc_pin import ConfigError
    from smc_pin.setup.build import load_setup

    robot = load_robot("ur5")
    t = np.arange(0.0, 1.0, 0.1)
    q = np.tile(UR5_Q0, (t.size, 1))
    t2, q2 = edit(t, q)
    path = _trajectory_csv(tmp_path / "bad.csv", robot.joint_names[: q2.shape[1]], t2, q2)
    with pytest.raises(ConfigError, match=match):
        load_setup(_config(tmp_path, {"file": str(path)}))
    text = path.read_text().replace("t,", "t,q_knee,", 1).replace("\n0.", "\n0,0.")
    (tmp_path / "knee.csv").write_text(text)
    with pytest.raises(ConfigError, match=r"column 'q_knee': the robot has no joint 'knee'"):
        load_setup(_config(tmp_path, {"file": str(tmp_path / "knee.csv")}))


def test_the_torque_a_reference_needs_is_checked_error_or_warning(tmp_path):
    from smc_pin import ConfigError
    from smc_pin.setup.build import load_setup

    fast = {"sinusoid": {"offset": UR5_Q0, "amplitude": 0.2, "frequency": 1.5,
                         "phase": -1.5707963267948966}, "check_limits": True}  # fmt: skip
    with pytest.raises(ConfigError, match=r"the torque the reference needs on joint .* beyond"):
        load_setup(_config(tmp_path, fast), ["robot.torque_limit=5"])
    setup = load_setup(_config(tmp_path, {**fast, "on_limit": "warn"}), ["robot.torque_limit=5"])
    assert any("the torque the reference needs" in w for w in setup.warnings)


@pytest.mark.slow  # a full-length run
def test_the_shipped_pick_and_place():
    """The payload attaches at the grasp and leaves at the place: a payload event within 0.3 s
    of each change; m̂_p within 2% of the 1 kg from 0.5 s after each change until the next (or
    the end); the TCP within 2 mm of its path throughout; no fault alarm (a grasp is not a
    collision)."""
    from smc_pin.apps.run import run
    from smc_pin.setup.build import load_setup

    from .conftest import REPO

    setup = load_setup(REPO / "configs" / "panda_pick_place.yaml", ["viz.html=false"])
    result, s = run(setup)
    log, t = result.log, result.log["t"]
    m = log["p_true"][:, 0]
    changes = t[np.flatnonzero(np.diff(m) != 0) + 1]
    assert len(changes) == 2 and len(s["payload_events"]) == 2
    ends = [*changes[1:], np.inf]
    for change, event, end in zip(changes, s["payload_events"], ends, strict=True):
        assert 0 <= event["t"] - change <= 0.3
        window = (t >= change + 0.5) & (t < end)
        assert np.max(np.abs(log["p_hat"][window, 0] - m[window])) <= 0.02
    assert s["faults"]["false_alarms"] == 0
    model, data = setup.robot.model, setup.robot.model.createData()
    fid = model.getFrameId("panda_hand_tcp")
    for k in range(0, len(t), 50):  # the measured TCP against the reference's
        pin.framesForwardKinematics(model, data, log["q"][k])
        measured = data.oMf[fid].translation.copy()
        pin.framesForwardKinematics(model, data, log["q_ref"][k])
        deviation = np.linalg.norm(measured - data.oMf[fid].translation)
        assert deviation < 2e-3, (t[k], deviation)


def test_the_arms_are_shipped_robots():
    assert set(ARMS) <= set(SHORT_NAMES) and len(ARMS) == len(set(ARMS))


@pytest.mark.slow  # a run per arm (every arm `smc-pin robots` lists)
@pytest.mark.parametrize("name", ARMS)
def test_init_writes_a_config_that_runs_and_tracks(tmp_path, name):
    from smc_pin.apps.init import write_starter
    from smc_pin.apps.run import run
    from smc_pin.setup.build import load_setup

    path = write_starter(name, tmp_path / f"{name}.yaml")
    assert path is not None
    setup = load_setup(path, ["sim.duration=4", "viz.html=false"])
    _, s = run(setup)
    assert not s["diverged"]
    # tracking: the error's rms at most a tenth of each joint's motion
    amplitude = np.array(setup.config.reference.sinusoid.amplitude)
    assert np.all(np.array(s["tracking_rms"]) < 0.1 * amplitude), (s["tracking_rms"], amplitude)
    with pytest.raises(Exception, match="exists"):
        write_starter(name, path)


def test_init_scales_the_detection_to_the_robot():
    """A starter config's thresholds are learnt over a period of its slowest joint's motion
    (a warm-up over part of it left postures unseen: fault-free false alarms on 9 of 30 starter
    runs of the 15 arms, with and without encoder noise), relearnt over 1 s, and their floor
    is at most 2.5% of the largest torque its reference needs (the default 0.05 N·m was more
    than a finger's whole torque: a loss of half of it went unseen)."""
    import yaml

    from smc_pin.apps.init import starter_config

    for name, floor in (("finger_edu", 0.0047), ("ur5", None)):
        cfg = yaml.safe_load(starter_config(name))
        frequency = np.array(cfg["reference"]["sinusoid"]["frequency"])
        start, end = cfg["detection"]["warmup"]
        assert end - start >= 1.0 / frequency.min() and cfg["sim"]["duration"] >= end + 10.0
        assert cfg["detection"]["relearn_window"] == 1.0
        assert cfg["detection"].get("min_threshold") == floor, name


@pytest.mark.slow  # four 15.5 s runs
@pytest.mark.parametrize("name", ["kinova", "asr_twodof"])
@pytest.mark.parametrize("noise", [0.0, 1e-5])
def test_a_starter_config_run_fault_free_has_no_false_alarm(tmp_path, name, noise):
    """The two arms whose starter configs had the most fault-free false alarms (3-5 each, on
    the decoupled residual's floor and a reversal's friction at postures a 1 s warm-up did not
    visit): none, as written."""
    from smc_pin.apps.init import write_starter
    from smc_pin.apps.run import run
    from smc_pin.setup.build import load_setup

    path = write_starter(name, tmp_path / f"{name}.yaml")
    assert path is not None
    _, s = run(load_setup(path, ["viz.html=false", f"sensor.noise_std={noise}"]))
    assert not s["diverged"]
    assert s["faults"]["false_alarms"] == 0, s["faults"]["false_alarm_detections"]
