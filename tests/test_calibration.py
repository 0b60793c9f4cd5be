"""smc-pin calibrate: the robot's own dynamics identified, then used by the controller."""

from __future__ import annotations

import json
import math

import mujoco
import numpy as np
import pytest
import yaml

from smc_pin import ConfigError, load_robot
from smc_pin.apps.calibration import calibrate, prepare
from smc_pin.apps.run import run
from smc_pin.setup.build import load_setup
from smc_pin.sim.plants.mujoco import mujoco_urdf

from .conftest import REPO

CONFIG = REPO / "configs" / "two_link.yaml"
NOISE = ["sensor.noise_std=1e-5", f"sensor.quantization={2 * math.pi / 2**20}"]


@pytest.fixture(scope="module")
def two_link_calibration(tmp_path_factory):
    out = tmp_path_factory.mktemp("cal") / "two_link"
    summary = calibrate(CONFIG, out, NOISE, echo=lambda s: None, progress=False)
    return out, summary


@pytest.mark.slow  # full-length runs
def test_the_calibration_files_and_their_keys(two_link_calibration):
    out, summary = two_link_calibration
    for name in ("calibration.yaml", "calibrated.urdf", "summary.json", "report.md",
                 "validation.png"):  # fmt: skip
        assert (out / name).is_file(), name
    saved = json.loads((out / "summary.json").read_text())
    for key in ("condition_number", "n_base_parameters", "physically_consistent",
                "residual_rms_nominal", "residual_rms_calibrated",
                "validation_residual_rms_nominal", "validation_residual_rms_calibrated",
                "validation_residual_rms_plant"):  # fmt: skip
        assert key in saved, key
    assert saved["n_base_parameters"] == 10 and saved["physically_consistent"] is True
    assert saved["share_outliers"] < 0.01  # sensor noise is not an outlier
    settings = yaml.safe_load((out / "calibration.yaml").read_text())["settings"]
    assert settings["filter_hz"] == 15.0 and settings["outlier_threshold"] == 5.0
    # the calibrated model predicts the validation torques down to the noise floor
    calibrated = np.array(saved["validation_residual_rms_calibrated"])
    assert np.all(calibrated <= 1.5 * np.array(saved["validation_residual_rms_plant"]))
    assert np.all(calibrated < 0.2 * np.array(saved["validation_residual_rms_nominal"]))


def test_the_calibrated_urdf_loads_in_pinocchio_and_mujoco(two_link_calibration):
    out, _ = two_link_calibration
    robot = load_robot(out / "calibrated.urdf", payload_frame="tip")
    assert robot.nv == 2 and robot.physical_problems() == []
    mujoco.MjModel.from_xml_string(mujoco_urdf(robot))


@pytest.mark.slow  # full-length runs
def test_a_calibrated_two_link_identifies_its_payload(two_link_calibration):
    """The issue's target: the two-link as shipped (10% model error), calibrated with noise."""
    out, _ = two_link_calibration
    setup = load_setup(CONFIG, [f"model.calibration={out}"])
    _, s = run(setup)
    assert s["payload_error_rms"] <= 0.05, s["payload_error_rms"]
    assert s["disturbance_error_rms"][0] <= 0.3, s["disturbance_error_rms"]
    assert max(s["tracking_max"]) <= 1e-3, s["tracking_max"]
    assert s["model"].startswith("calibrated")
    _, before = run(load_setup(CONFIG))
    assert before["payload_error_rms"] > 1.0  # the uncalibrated run, for comparison


def test_from_a_csv_log(two_link_calibration, tmp_path):
    """Recorded data (here the excitation of a run, written as a robot would log it)."""
    setup = load_setup(CONFIG, [*NOISE, "sim.duration=12", "identifier.enabled=false",
                                "reference.q=['-0.5 + 0.6*sin(1.3*t) + 0.3*sin(3.1*t)', "
                                "'0.5*sin(1.7*t + 1) + 0.4*sin(4.3*t)']",
                                "reference.check_limits=false", "plant.payload_mass=0",
                                "plant.disturbance=['0']"])  # fmt: skip
    result = setup.closed_loop().run()
    log = result.log
    rows = ["t,q_joint1,q_joint2,tau_joint1,tau_joint2"]
    for k in range(len(log["t"])):
        q, u = log["q_meas"][k], log["u"][k]
        rows.append(",".join(repr(float(x)) for x in (log["t"][k], q[0], q[1], u[0], u[1])))
    path = tmp_path / "robot.csv"
    path.write_text("\n".join(rows) + "\n")
    summary = calibrate(CONFIG, tmp_path / "out", from_log=path, echo=lambda s: None,
                        progress=False)  # fmt: skip
    assert "validation_residual_rms_plant" not in summary  # no simulation: no floor
    assert np.all(np.array(summary["validation_residual_rms_calibrated"])
                  < 0.2 * np.array(summary["validation_residual_rms_nominal"]))  # fmt: skip
    bad = tmp_path / "bad.csv"
    bad.write_text("t,q_a,q_b,tau_a,tau_b\n0,0,0,0,0\n0.001,0,0,0,0\n0.002,0,0,0,0\n")
    with pytest.raises(ConfigError, match=r"column .q_a.: the robot has no joint .a."):
        calibrate(CONFIG, tmp_path / "out2", from_log=bad, echo=lambda s: None, progress=False)


def test_an_excitation_that_cannot_be_well_conditioned_is_refused(tmp_path):
    with pytest.raises(ConfigError, match=r"condition number of .* calibration\.max_condition"):
        calibrate(CONFIG, tmp_path / "c", ["calibration.max_condition=1.01",
                                           "calibration.candidates=2"],
                  echo=lambda s: None, progress=False)  # fmt: skip


def test_a_missing_calibration_folder_is_named(tmp_path):
    with pytest.raises(ConfigError, match=r"model\.calibration: .* is not a calibration folder"):
        load_setup(CONFIG, [f"model.calibration={tmp_path}"])


def test_another_nominal_urdf(tmp_path):
    text = (REPO / "urdf" / "two_link.urdf").read_text().replace('value="12.16"', 'value="13"')
    (tmp_path / "cad.urdf").write_text(text)
    setup = load_setup(CONFIG, [f"model.urdf={tmp_path / 'cad.urdf'}", "model.error=0"])
    assert setup.controller_model.model.inertias[1].mass == pytest.approx(13.0)
    assert setup.plant.model.model.inertias[1].mass == pytest.approx(12.16)


def test_velocity_and_acceleration_at_the_sample_instants():
    """Central differences are off by O(T²) (q̇ by T²/6 q⃛): corrected to the instants."""
    T, w = 1e-3, 2 * math.pi * 1.3
    t = np.arange(0, 6, T)
    q = np.column_stack([np.sin(w * t), 0.5 * np.cos(0.7 * w * t)])
    s = prepare(t, q, np.zeros_like(q), filter_hz=15.0)
    inner = slice(1000, -1000)
    v = np.column_stack([w * np.cos(w * t), -0.35 * w * np.sin(0.7 * w * t)])
    a = np.column_stack([-(w**2) * np.sin(w * t), -0.5 * (0.7 * w) ** 2 * np.cos(0.7 * w * t)])
    np.testing.assert_allclose(s.v[inner], v[inner], atol=1e-7 * w)
    np.testing.assert_allclose(s.a[inner], a[inner], atol=1e-7 * w**2)
    plain = np.gradient(q, T, axis=0)  # what the correction removes: ~T²/6 w³ = 9e-5 rad/s
    assert np.max(np.abs(plain[inner] - v[inner])) > 100 * np.max(np.abs(s.v[inner] - v[inner]))


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["ur3", "ur5", "ur10"])
def test_a_noise_free_calibration_reaches_the_plant_floor_on_every_joint(robot, tmp_path):
    """Without sensor noise the floor is the discretisation; a systematic O(T²) error there
    was absorbed by least squares and cost the UR5's wrist several times its floor. What is
    left is still tied to the trajectory: fitted on one, the UR3's wrist_1 validated at 1.9
    times its floor; on two stacked, within 1.5. The UR10's excitation, tracked on its
    10%-wrong model, has a short burst of motion above the filter's band once a period
    (1e-7 N·m): fitted, it costs the wrists up to 1.7 times their floor (8 on one trajectory);
    it is left out as an outlier."""
    s = calibrate(REPO / "configs" / "ur5.yaml", tmp_path / robot,
                  [f"robot.urdf={robot}", "model.error=0.1"], echo=lambda s: None,
                  progress=False)  # fmt: skip
    plant = np.array(s["validation_residual_rms_plant"])
    calibrated = np.array(s["validation_residual_rms_calibrated"])
    assert np.all(calibrated <= 1.5 * plant), calibrated / plant
    assert np.all(plant < 1e-6), plant  # N·m, against joint torques of up to ~40 N·m
    assert s["share_outliers"] < 0.2
    if robot == "ur10":
        assert s["share_outliers"] > 0.02  # the bursts
        kept = calibrate(REPO / "configs" / "ur5.yaml", tmp_path / "all",
                         ["robot.urdf=ur10", "model.error=0.1",
                          "calibration.outlier_threshold=null"],
                         echo=lambda s: None, progress=False)  # fmt: skip
        assert kept["share_outliers"] == 0.0
        worst = np.array(kept["validation_residual_rms_calibrated"]) / plant
        assert worst.max() > 1.5, worst  # what the bursts cost when fitted


@pytest.mark.slow
def test_a_robot_with_dry_friction_and_armature_on_mujoco(tmp_path):
    """MuJoCo's dry friction is a constraint that sticks near rest, not F_c sign(q̇): the
    equations near rest are left out, and the shipped 'robot that is not its model' calibrates
    to its plant's floor, physically, and then identifies its payload."""
    config = REPO / "configs" / "ur5_mujoco.yaml"
    nominal = ["model.calibration=null"]  # (it ships calibrated: configs/calibrations/)
    s = calibrate(config, tmp_path / "c", [*nominal, "calibration.armature=true"],
                  echo=lambda s: None, progress=False)  # fmt: skip
    assert s["physically_consistent"] is True
    assert np.all(np.array(s["share_fitted"]) < 0.95)  # some equations were left out
    plant = np.array(s["validation_residual_rms_plant"])
    assert np.all(np.array(s["validation_residual_rms_calibrated"]) <= 1.5 * plant)
    _, after = run(load_setup(config, [f"model.calibration={tmp_path / 'c'}"]))
    assert after["payload_error_rms"] < 0.02, after["payload_error_rms"]  # 0.39 kg uncalibrated
    with pytest.raises(ConfigError, match=r"calibration\.min_velocity = 100 rad/s"):
        calibrate(config, tmp_path / "d", [*nominal, "calibration.min_velocity=100"],
                  echo=lambda s: None, progress=False)  # fmt: skip


@pytest.mark.slow
def test_an_armature_the_data_cannot_separate_is_written_back_physical(tmp_path):
    """The two-link's joint 1: its armature and its link's inertia about the axis act as their
    sum; the minimum-norm correction split the 10% error between them (armature −0.18)."""
    s = calibrate(CONFIG, tmp_path / "c", ["calibration.armature=true"], echo=lambda s: None,
                  progress=False)  # fmt: skip
    assert s["physically_consistent"] is True
    doc = yaml.safe_load((tmp_path / "c" / "calibration.yaml").read_text())
    assert all(j["armature"] >= 0 for j in doc["joints"]), doc["joints"]
    plant = np.array(s["validation_residual_rms_plant"])
    assert np.all(np.array(s["validation_residual_rms_calibrated"]) <= 1.5 * plant)


@pytest.mark.slow
def test_a_first_order_mujoco_integrator_is_named(tmp_path):
    """Its O(timestep) error is in the data: named in the summary's warnings. Fitted on one
    trajectory, the unconstrained fit is not physical (the two-link's dry friction came back
    at -0.002 N·m, which stopped the calibration before): now the physical fit is written, its
    cost beside it."""
    overrides = ["plant.engine=mujoco", "plant.mujoco.integrator=implicitfast"]
    s = calibrate(CONFIG, tmp_path / "c", overrides, echo=lambda s: None, progress=False)
    assert any("implicitfast is first order" in w for w in s["warnings"]), s["warnings"]
    one = calibrate(CONFIG, tmp_path / "d", [*overrides, "calibration.excitations=1"],
                    echo=lambda s: None, progress=False)  # fmt: skip
    assert one["physically_consistent"] and not one["physical_problems"]
    assert any("implicitfast is first order" in w for w in one["warnings"]), one["warnings"]
    assert (tmp_path / "d" / "calibrated.urdf").is_file()


def test_a_calibration_that_fails_before_writing_leaves_no_folder(tmp_path):
    out = tmp_path / "never"
    with pytest.raises(ConfigError, match="no such file"):
        calibrate(REPO / "configs" / "two_link.yaml", out, from_log=tmp_path / "missing.csv",
                  echo=lambda s: None, progress=False)  # fmt: skip
    assert not out.exists()
