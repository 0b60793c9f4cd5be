"""Calibration from what real robots log: motor-side positions and torques through a coupled
transmission, currents, torque offsets, measured velocities, jittered timestamps and gaps, several
logs, a validation log of its own, an offline config with only the robot; and the physically
consistent fit where the data push the unconstrained one out of the physical set."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
import yaml

from smc_pin import ConfigError, load_robot
from smc_pin.apps.calibration import calibrate
from smc_pin.dynamics.parameters import Fit, fit, layout, nominal_parameters
from smc_pin.dynamics.physical import body_problems, physical_fit, pseudo_inertia
from smc_pin.dynamics.robot import RobotModel

RATIOS = np.array([100.0, 100.0, 80.0, 50.0, 50.0, 50.0])
ARMATURE = np.array([0.4, 0.4, 0.2, 0.05, 0.04, 0.03])  # N·m·s²/rad at each motor's joint
VISCOUS = np.array([3.0, 2.5, 1.5, 0.4, 0.3, 0.2])
OFFSET = np.array([0.8, -1.2, 0.5, 0.1, -0.2, 0.05])


def _transmission() -> np.ndarray:
    R = np.diag(RATIOS)
    R[5, 4] = RATIOS[5]  # motor 6 turns q5 + q6 (the TX40's wrist)
    return R


def _trajectory(n: int, rate: float, duration: float, seed: int) -> tuple[np.ndarray, ...]:
    """A sum of sines per joint: t, q, q̇, q̈ (exact)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration, 1.0 / rate)
    w = rng.uniform(0.4, 2.5, (n, 3))
    a = rng.uniform(0.15, 0.5, (n, 3)) / np.arange(1, 4)
    ph = rng.uniform(0, 2 * np.pi, (n, 3))
    arg = t[:, None, None] * w[None] + ph[None]
    q = np.sum(a * np.sin(arg), axis=2) + np.array([0.0, -1.2, 1.3, -1.6, -1.57, 0.0])[:n]
    dq = np.sum(a * w * np.cos(arg), axis=2)
    ddq = -np.sum(a * w**2 * np.sin(arg), axis=2)
    return t, q, dq, ddq


def _robot_log(robot: RobotModel, seed: int, rate: float = 500.0, duration: float = 16.0,
               coupled: bool = True) -> dict[str, np.ndarray]:  # fmt: skip
    """What a geared arm with a coupled wrist logs: motor positions, velocities and currents.
    The joint torque is rigid-body + each motor's rotor inertia and viscous friction (motor 6's
    on q5 and q6) + a constant offset; the motor torque is R⁻ᵀ of it."""
    R = _transmission() if coupled else np.diag(RATIOS)
    S = R / np.diag(R)[:, None]
    t, q, dq, ddq = _trajectory(robot.nv, rate, duration, seed)
    tau = np.array([robot.inverse_dynamics(q[k], dq[k], ddq[k]) for k in range(len(t))])
    tau += (ARMATURE * (ddq @ S.T) + VISCOUS * (dq @ S.T)) @ S + OFFSET
    return {"t": t, "q_motor": q @ R.T, "dq_motor": dq @ R.T, "tau_motor": tau @ np.linalg.inv(R),
            "q": q}  # fmt: skip


def _write_csv(path, robot, log, torque="tau", constants=None, velocities=False, rows=None):
    names = robot.joint_names
    cols = {"t": log["t"]}
    cols |= {f"q_{j}": log["q_motor"][:, i] for i, j in enumerate(names)}
    if velocities:
        cols |= {f"dq_{j}": log["dq_motor"][:, i] for i, j in enumerate(names)}
    if torque == "tau":
        cols |= {f"tau_{j}": log["tau_motor"][:, i] for i, j in enumerate(names)}
    else:
        cols |= {f"i_{j}": log["tau_motor"][:, i] / constants[i] for i, j in enumerate(names)}
    data = np.column_stack(list(cols.values()))
    if rows is not None:
        data = rows(data)
    lines = [",".join(cols)] + [",".join(repr(float(x)) for x in row) for row in data]
    path.write_text("\n".join(lines) + "\n")
    return path


def _config(tmp_path, robot_urdf="ur5", coupled=True, **calibration) -> object:
    """An offline config: the robot and the calibration only."""
    couplings = [{"motor": "wrist_3_joint", "joint": "wrist_2_joint", "ratio": float(RATIOS[5])}]
    cal = {
        "armature": True,
        "offset": True,
        "filter_hz": 10.0,
        "transmission": {"ratios": RATIOS.tolist(), "couplings": couplings if coupled else []},
    }
    cal.update(calibration)
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump({"robot": {"urdf": robot_urdf}, "calibration": cal}))
    return path


def _validation(summary: dict) -> tuple[np.ndarray, np.ndarray]:
    """The validation residuals per joint: (nominal, calibrated)."""
    keys = ("validation_residual_rms_nominal", "validation_residual_rms_calibrated")
    return np.array(summary[keys[0]]), np.array(summary[keys[1]])


def _joint_terms(summary_dir) -> dict[str, dict[str, float]]:
    doc = yaml.safe_load((summary_dir / "calibration.yaml").read_text())
    return {j["name"]: j for j in doc["joints"]}


@pytest.fixture(scope="module")
def ur5():
    return load_robot("ur5")


def test_a_coupled_wrist_from_motor_side_currents(ur5, tmp_path):
    """Motor positions and currents through gear ratios and a coupled wrist (motor 6 turns
    q5 + q6): the coupled motor's rotor inertia and friction are identified where they act, and
    the torque offsets; the validation residual is the noise-free floor's."""
    constants = np.array([0.1, 0.1, 0.08, 0.05, 0.05, 0.04])
    log = _robot_log(ur5, seed=1)
    csv = _write_csv(tmp_path / "log.csv", ur5, log, torque="i", constants=constants)
    cfg = _config(tmp_path, torque_constants=constants.tolist())
    s = calibrate(cfg, tmp_path / "out", from_log=csv, echo=lambda m: None, progress=False)
    assert s["physically_consistent"]
    nominal, calibrated = _validation(s)
    assert np.all(calibrated < 0.02 * nominal), (calibrated, nominal)
    joints = _joint_terms(tmp_path / "out")
    wrist3 = joints["wrist_3_joint"]
    # motor 6 acts on q5 and q6: its terms are separable from wrist 2's own
    assert wrist3["armature"] == pytest.approx(ARMATURE[5], rel=0.05)
    assert wrist3["viscous"] == pytest.approx(VISCOUS[5], rel=0.05)
    assert joints["wrist_2_joint"]["viscous"] == pytest.approx(VISCOUS[4], rel=0.05)
    offsets = np.array([joints[j]["offset"] for j in ur5.joint_names])
    np.testing.assert_allclose(offsets, OFFSET, atol=0.05)
    doc = yaml.safe_load((tmp_path / "out" / "calibration.yaml").read_text())
    assert doc["motor_coupling"][5][4] == pytest.approx(1.0)


def test_without_the_coupling_the_wrist_is_worse(ur5, tmp_path):
    """The same log read as if motor 6 turned q6 only: the coupled terms have no column, and
    wrist 2's validation residual shows it (the TX40's joint 5: 8.1 N·m against 0.94)."""
    log = _robot_log(ur5, seed=1)
    csv = _write_csv(tmp_path / "log.csv", ur5, log)
    right = calibrate(_config(tmp_path), tmp_path / "a", from_log=csv, echo=lambda m: None,
                      progress=False)  # fmt: skip
    (tmp_path / "b").mkdir()  # the same log, read without the coupling: q6 taken as q5 + q6
    wrong = calibrate(_config(tmp_path / "b", coupled=False), tmp_path / "b" / "out",
                      from_log=csv, echo=lambda m: None, progress=False)  # fmt: skip
    assert right["validation_residual_rms_calibrated"][4] < 0.2 * wrong[
        "validation_residual_rms_calibrated"][4]  # fmt: skip


def test_measured_velocities_jitter_gaps_and_several_logs(ur5, tmp_path):
    """dq columns are used; timestamps jittered by ±20% of the period are resampled (the
    jitter reported); a gap splits the log; two logs are stacked and a third validates."""
    rng = np.random.default_rng(3)

    def jitter(data):
        data = data.copy()
        data[1:-1, 0] += rng.uniform(-0.2, 0.2, len(data) - 2) / 500.0
        return np.delete(data, np.s_[3000:3400], axis=0)  # 0.8 s lost: a gap

    logs = [_write_csv(tmp_path / f"log{i}.csv", ur5, _robot_log(ur5, seed=i), velocities=True,
                       rows=jitter if i == 0 else None) for i in range(3)]  # fmt: skip
    s = calibrate(_config(tmp_path), tmp_path / "out", from_log=logs[:2], validate_on=logs[2],
                  echo=lambda m: None, progress=False)  # fmt: skip
    first = s["logs"][0]
    assert first["resampled"] and first["segments"] == 2 and len(first["gaps_at"]) == 1
    assert 0.05 / 500 < first["jitter_rms"] < 0.2 / 500
    assert not s["logs"][1]["resampled"] and s["logs"][2]["source"].endswith("log2.csv")
    assert s["validation_source"].endswith("log2.csv")
    nominal, calibrated = _validation(s)
    assert np.all(calibrated < 0.05 * nominal), (calibrated, nominal)


def test_an_offline_config_needs_only_the_robot_and_takes_a_link_without_inertia(ur5, tmp_path):
    """No reference, no payload frame, mesh files that do not exist, and a link with zero
    inertia (the TX40's link_6): identified; running a controller on the URDF is refused."""
    text = ur5.urdf_xml
    start = text.index('<link name="wrist_3_link"')
    inertial = re.search(r"<inertial>.*?</inertial>", text[start:], re.S)
    assert inertial is not None
    zero = ('<inertial><mass value="0.2"/><origin xyz="0 0 0"/><inertia ixx="0" ixy="0" '
            'ixz="0" iyy="0" iyz="0" izz="0"/></inertial>')  # fmt: skip
    text = text[:start] + text[start:].replace(inertial.group(0), zero, 1)
    text = re.sub(r'filename="[^"]*"', 'filename="package://nowhere/mesh.stl"', text)
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(text)
    with pytest.raises(Exception, match="singular"):
        load_robot(urdf)
    robot = load_robot(urdf, require_regular=False)
    csv = _write_csv(tmp_path / "log.csv", robot, _robot_log(robot, seed=4))
    s = calibrate(_config(tmp_path, robot_urdf=str(urdf)), tmp_path / "out", from_log=csv,
                  echo=lambda m: None, progress=False)  # fmt: skip
    assert s["physically_consistent"]
    bodies = yaml.safe_load((tmp_path / "out" / "calibration.yaml").read_text())["bodies"]
    assert bodies[-1]["joint"] == "wrist_3_joint"
    run_cfg = {"robot": {"urdf": str(urdf), "payload_frame": "tool0"},
               "reference": {"q": ["0"] * 6}}  # fmt: skip
    path = tmp_path / "run.yaml"
    path.write_text(yaml.safe_dump(run_cfg))
    from smc_pin.setup.build import load_setup

    with pytest.raises(ConfigError, match="singular"):
        load_setup(path)


@pytest.mark.parametrize(
    ("rows", "extra", "match"),
    [
        (lambda d: np.where(np.arange(len(d))[:, None] == 7, np.nan, d), {},
         r"row 8 \(line 9\), column t: not a finite number"),
        (lambda d: np.vstack([d[:5], d[3:4], d[5:]]), {},
         r"row 6 \(line 7\): t = .* does not come after"),
        (lambda d: d * np.r_[1.0, np.full(6, 180 / np.pi), np.ones(6)], {},
         r"column q_\w+ reaches .* rad from the middle of its range .* degrees\?"),
    ],
)  # fmt: skip
def test_bad_rows_are_named_and_nothing_is_written(ur5, tmp_path, rows, extra, match):
    csv = _write_csv(tmp_path / "log.csv", ur5, _robot_log(ur5, seed=5, duration=4.0), rows=rows)
    out = tmp_path / "out"
    with pytest.raises(ConfigError, match=match):
        calibrate(_config(tmp_path, **extra), out, from_log=csv, echo=lambda m: None,
                  progress=False)  # fmt: skip
    assert not out.exists()


def test_bad_columns_are_named(ur5, tmp_path):
    log = _robot_log(ur5, seed=5, duration=4.0)
    csv = _write_csv(tmp_path / "log.csv", ur5, log, torque="i", constants=np.ones(6))
    with pytest.raises(ConfigError, match=r"column i_shoulder_pan_joint: a motor current needs "
                                          r"calibration\.torque_constants"):  # fmt: skip
        calibrate(_config(tmp_path), tmp_path / "o1", from_log=csv, echo=lambda m: None,
                  progress=False)  # fmt: skip
    text = csv.read_text().replace("q_elbow_joint", "q_knee_joint", 1)
    (tmp_path / "b.csv").write_text(text)
    with pytest.raises(
        ConfigError, match=r"column 'q_knee_joint': the robot has no joint 'knee_joint'"
    ):
        calibrate(_config(tmp_path, torque_constants=[1.0] * 6), tmp_path / "o2",
                  from_log=tmp_path / "b.csv", echo=lambda m: None, progress=False)  # fmt: skip
    header, *body = csv.read_text().splitlines()
    cols = header.split(",")
    keep = [i for i, c in enumerate(cols) if c != "i_wrist_1_joint"]
    (tmp_path / "c.csv").write_text("\n".join(",".join(r.split(",")[i] for i in keep)
                                              for r in [header, *body]) + "\n")  # fmt: skip
    with pytest.raises(ConfigError, match=r"missing tau_wrist_1_joint"):
        calibrate(_config(tmp_path, torque_constants=[1.0] * 6), tmp_path / "o3",
                  from_log=tmp_path / "c.csv", echo=lambda m: None, progress=False)  # fmt: skip


# -- the physically consistent fit ---------------------------------------------------------------
def _unphysical_problem(robot: RobotModel, seed: int) -> tuple[Fit, object, np.ndarray]:
    """Torques of the nominal robot plus a systematic error no physical robot explains (a torque
    proportional to q̈ with the wrong sign on the last joint, larger than its inertia)."""
    lay = layout(robot)
    t, q, dq, ddq = _trajectory(robot.nv, 100.0, 20.0, seed)
    from smc_pin.dynamics.parameters import regressor

    Y = np.vstack([regressor(robot, q[k], dq[k], ddq[k]) for k in range(len(t))])
    tau = Y @ nominal_parameters(robot)
    tau = tau.reshape(-1, robot.nv)
    tau[:, -1] -= 0.5 * ddq[:, -1]  # a negative inertia about the last axis
    return fit(Y, tau.ravel(), nominal_parameters(robot), robot.nv), lay, Y


def test_the_constrained_fit_is_physical_and_reports_its_cost(ur5):
    result, lay, _ = _unphysical_problem(ur5, seed=6)
    assert body_problems(result.parameters, lay)  # the unconstrained fit is not physical
    solved = physical_fit(result, lay)
    assert solved.converged
    assert body_problems(solved.parameters, lay) == []
    assert solved.cost_increase > 0.01  # consistency costs, and says how much
    for b in range(len(lay.bodies)):  # PSD to round-off
        assert (
            np.linalg.eigvalsh(pseudo_inertia(solved.parameters[10 * b : 10 * b + 10]))[0] > -1e-9
        )


def test_a_body_on_the_boundary_within_round_off_is_physical(ur5):
    lay = layout(ur5)
    p = nominal_parameters(ur5)
    body = p[-10 - 2 * ur5.nv : -2 * ur5.nv]
    m, h = body[0], body[1:4]
    I_c = np.diag([1e-3, 1e-3, 2e-3 - 1e-8])  # the triangle inequality missed by 1e-8
    c = h / m
    I_o = I_c + m * (np.dot(c, c) * np.eye(3) - np.outer(c, c))
    body[4:] = [I_o[0, 0], I_o[0, 1], I_o[1, 1], I_o[0, 2], I_o[1, 2], I_o[2, 2]]
    assert body_problems(p, lay) == []
    I_c = np.diag([1e-3, 1e-3, 2e-3 + 1e-5])  # missed by 1e-5: not round-off
    I_o = I_c + m * (np.dot(c, c) * np.eye(3) - np.outer(c, c))
    body[4:] = [I_o[0, 0], I_o[0, 1], I_o[1, 1], I_o[0, 2], I_o[1, 2], I_o[2, 2]]
    assert any("triangle" in x for x in body_problems(p, lay))


def test_a_calibration_the_data_push_out_of_the_physical_set_is_written_physical(ur5, tmp_path):
    """What every real log hit before: the unconstrained fit is not physical. The calibration
    is written, physical, with the cost of consistency per joint beside the unconstrained fit."""
    log = _robot_log(ur5, seed=7, coupled=False)
    log["tau_motor"] = log["tau_motor"].copy()
    t, q, dq, ddq = _trajectory(ur5.nv, 500.0, 16.0, 7)
    log["tau_motor"][:, 5] -= 0.6 * ddq[:, 5] / RATIOS[5]  # a negative rotor inertia on wrist 3
    csv = _write_csv(tmp_path / "log.csv", ur5, log)
    s = calibrate(_config(tmp_path, coupled=False), tmp_path / "out", from_log=csv,
                  echo=lambda m: None, progress=False)  # fmt: skip
    assert s["physically_consistent"] and s["consistency"]["method"] == "conic"
    assert s["consistency"]["cost_increase"] > 0
    assert len(s["residual_rms_unconstrained"]) == ur5.nv
    assert s["residual_rms_calibrated"][5] > s["residual_rms_unconstrained"][5]
    assert any("no physical robot fits" in w for w in s["warnings"])
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["physically_consistent"]
