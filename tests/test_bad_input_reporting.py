"""Bad input and silent failures: no silent NaN, no silent success, every URDF defect named."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from smc_pin import ConfigError, RobotLoadError, load_robot
from smc_pin.apps.results import format_summary
from smc_pin.apps.run import run
from smc_pin.apps.sweep import run_sweep
from smc_pin.setup.build import load_setup
from smc_pin.setup.loading import apply_overrides, load_config

from .conftest import REPO

CONFIG = REPO / "configs" / "two_link.yaml"
TWO_LINK = (REPO / "urdf" / "two_link.urdf").read_text()


def _cli(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "smc_pin", *args], capture_output=True,
                          text=True, check=False, cwd=cwd)  # fmt: skip


def _urdf(tmp_path, text: str):
    path = tmp_path / "arm.urdf"
    path.write_text(text)
    return path


# -- URDFs -----------------------------------------------------------------------------------
def test_a_misspelt_element_is_named_with_its_line_and_no_cpp_noise(tmp_path):
    path = _urdf(tmp_path, TWO_LINK.replace('<mass value="2.02"/>', '<mas value="2.02"/>'))
    with pytest.raises(RobotLoadError, match=r"line \d+: <mas> is not a URDF element.*mass\?"):
        load_robot(path, payload_frame="tip")
    config = tmp_path / "c.yaml"
    config.write_text(CONFIG.read_text().replace("../urdf/two_link.urdf", str(path)))
    done = _cli("run", str(config), "-q", "--out", str(tmp_path / "out"))
    assert done.returncode == 2 and "robot.urdf" in done.stderr and "<mas>" in done.stderr
    assert "link.cpp" not in done.stderr and "urdf_parser" not in done.stderr  # no C++ noise
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "old, new, words",
    [
        ('<mass value="2.02"/>', '<mass value="-2.02"/>', r"link 'link2': mass -2.02 kg"),
        ('ixy="0.0"', 'ixy="5.0"', r"link 'link1': its inertia is not positive semi-definite"),
    ],
)
def test_impossible_inertials_name_the_link_and_the_condition(tmp_path, old, new, words):
    with pytest.raises(RobotLoadError, match=words):
        load_robot(_urdf(tmp_path, TWO_LINK.replace(old, new, 1)), payload_frame="tip")


def test_a_broken_triangle_inequality_is_said(tmp_path):
    text = TWO_LINK
    for old, new in (
        ('ixx="0.676793103448"', 'ixx="0.0001"'),
        ('iyy="0.676793103448"', 'iyy="0.0001"'),
        ('izz="0.001616"', 'izz="0.5"'),
    ):
        text = text.replace(old, new)  # link2: principal moments 1e-4, 1e-4, 0.5
    robot = load_robot(_urdf(tmp_path, text), payload_frame="tip")
    assert any("link 'link2'" in n and "triangle inequality" in n for n in robot.notes)


def test_a_massless_body_on_a_moving_joint_names_its_joint(tmp_path):
    text = re.sub(r'(<link name="link2">)\s*<inertial>.*?</inertial>', r"\1", TWO_LINK, flags=re.S)
    with pytest.raises(RobotLoadError, match=r"H\(q\) is singular.*joint 'joint2'"):
        load_robot(_urdf(tmp_path, text), payload_frame="tip")
    # a massless leaf on a fixed joint (the two-link's tip) is fine, and so is model.error=0
    setup = load_setup(CONFIG, ["model.error=0", "sim.duration=0.05"])
    result = setup.closed_loop().run()
    assert not result.diverged and np.all(np.isfinite(result.log["u"]))


@pytest.mark.parametrize("seed", range(12))
def test_seeded_model_errors_stay_physical(seed):
    setup = load_setup(
        REPO / "configs" / "ur5.yaml", ["robot.urdf=ur10", "model.error=0.15", f"model.seed={seed}"]
    )
    assert setup.controller_model.physical_problems() == []


def test_what_nothing_reads_is_said_once():
    notes = load_setup(REPO / "configs" / "panda.yaml").notes
    assert len([n for n in notes if "safety_controller" in n]) == 1
    assert load_robot("so101").notes  # an <origin> directly in a link


def test_suggested_payload_frames_are_tools_not_fingers():
    assert load_robot("so101").suggested_payload_frame() == "gripper_frame_link"
    assert "tool" in load_robot("talos_arm").suggested_payload_frame()
    assert load_robot("panda").suggested_payload_frame() == "panda_hand_tcp"


# -- runs that "succeed" with nothing to show ---------------------------------------------------
def test_an_identifier_that_never_worked_is_said_and_not_scored():
    setup = load_setup(CONFIG, ["model.error=0", "identifier.min_rcond=0.999", "sim.duration=3"])
    _, summary = run(setup)
    assert any("ill-conditioned" in w for w in summary["warnings"])
    assert any("never left" in w for w in summary["warnings"])
    assert summary["payload_error_rms"] != summary["payload_error_rms"]  # NaN: null in JSON


def test_a_run_shorter_than_metrics_after_says_why():
    setup = load_setup(CONFIG, ["sim.duration=1"])
    assert any("metrics.after" in w for w in setup.warnings)


@pytest.mark.parametrize("text", ["0/0", "1/(t - t)", "t/(t-t)"])
def test_undefined_signals_are_refused(text):
    with pytest.raises(ConfigError, match=r"plant\.payload_mass: .*not a finite number"):
        load_config(CONFIG, [f"plant.payload_mass='{text}'"])


@pytest.mark.parametrize(
    "overrides, words",
    [
        (["plant.q0=[5, 0]", "reference.check_limits=false"], r"plant\.q0: 5 on joint 'joint1'"),
        (["plant.dq0=[0, 100]"], r"plant\.dq0: 100 on joint 'joint2' is outside its limits"),
        (["velocity.source=finite_difference", "velocity.cutoff_hz=500"], "Nyquist"),
    ],
)
def test_starts_and_settings_beyond_the_robot_or_the_sampling_are_refused(overrides, words):
    with pytest.raises(ConfigError, match=words):
        load_setup(CONFIG, overrides)


def test_leaving_the_position_limits_is_reported():
    over = ["reference.check_limits=false", "sim.duration=2", "reference.q=['2.0*t', '0']",
            "identifier.enabled=false"]  # fmt: skip
    _, summary = run(load_setup(CONFIG, over))
    (excursion,) = summary["limit_excursions"]
    assert excursion["joint"] == "joint1" and excursion["by"] > 0.1 and 0 < excursion["t"] < 2
    assert any(
        "left its position limits" in w and "no joint stops" in w for w in summary["warnings"]
    )


# -- sweeps, compare, --set ---------------------------------------------------------------------
def _sweep(tmp_path, grid, metric="tracking_max_max"):
    return run_sweep(CONFIG, grid, [], 0, 1, None, tmp_path / "sw", False, ["sim.duration=0.3"],
                     metric, echo=lambda s: None)  # fmt: skip


def test_a_misspelt_swept_key_is_refused_before_any_run(tmp_path):
    with pytest.raises(ConfigError, match=r"(?s)'controler\.psi'.*unknown key"):
        _sweep(tmp_path, ["controler.psi=10,20"])
    assert not (tmp_path / "sw").exists()


def test_an_unknown_metric_is_refused_with_the_list(tmp_path):
    with pytest.raises(ConfigError, match=r"--metric 'tracking_maxx'.*tracking_max_max"):
        _sweep(tmp_path, ["controller.psi=10,20"], metric="tracking_maxx")


def test_a_sweep_where_every_run_fails_exits_1_and_keeps_the_errors(tmp_path):
    assert _sweep(tmp_path, ["controller.psi=600,700"]) == 1
    md = (tmp_path / "sw" / "sweep.md").read_text()
    assert "psi * control_dt" in md and "cannot hold" in md  # the whole message, not cut


def test_set_indexes_lists():
    cfg, _ = load_config(CONFIG, ["observer.gamma1[1]=20"])
    assert cfg.observer.gamma1 == [10.0, 20.0]
    with pytest.raises(ConfigError, match="index 5 is out of range"):
        apply_overrides({"a": [1, 2]}, ["a[5]=1"])


@pytest.mark.parametrize(
    "override, words",
    [
        ("robot.payload_inertia=[[1,0,0],[0,-1,0],[0,0,1]]", r"^robot\.payload_inertia: "),
        ("robot.friction=[1, 2, 3]", r"^robot\.friction: "),
        ("identifier.p0=[1, 2, 3]", r"expected 2 values \[m_p, d1\], got 3"),
    ],
)
def test_errors_name_their_own_key(override, words):
    with pytest.raises(ConfigError, match=words):
        load_setup(CONFIG, [override])


def test_compare_titles_name_the_robot(tmp_path):
    done = _cli("compare", str(REPO / "configs" / "ur5.yaml"), "--controllers", "computed_torque",
                "--set", "sim.duration=0.2", "--out", str(tmp_path / "cmp"))  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "cmp" / "comparison.md").read_text().startswith("# ur5 (ur5.yaml)")


# -- smaller --------------------------------------------------------------------------------------
def test_prismatic_joints_are_in_metres_and_newtons(tmp_path):
    text = TWO_LINK.replace('type="revolute"', 'type="prismatic"', 1)
    robot = load_robot(_urdf(tmp_path, text), payload_frame="tip")
    assert robot.joint_units == ["m", "rad"]
    summary = {"joint_names": robot.joint_names, "joint_units": robot.joint_units,
               "metrics_after_s": 0.0, "payload_error_rms": 0.0, "disturbance_error_rms": [0.0],
               "ill_conditioned_steps": 0, "steps": 1, "sim_time_s": 0.0,
               "loop_wall_time_s": 0.0, "diverged": False,
               **{k: [0.0, 0.0] for k in ("tracking_rms", "tracking_max", "velocity_error_rms",
                                          "control_tv_per_s", "max_abs_torque",
                                          "saturation_fraction")}}  # fmt: skip
    text = format_summary(summary)
    assert "tracking_max (rad; m for prismatic joints)" in text
    assert "max_abs_torque (N·m; N for prismatic joints)" in text


def test_export_writes_the_log_as_csv(tmp_path):
    out = tmp_path / "run"
    assert _cli("run", str(CONFIG), "-q", "--no-html", "--set", "sim.duration=0.1",
                "--out", str(out)).returncode == 0  # fmt: skip
    done = _cli("export", str(out))
    assert done.returncode == 0, done.stderr
    lines = (out / "log.csv").read_text().splitlines()
    head = lines[0].split(",")
    assert head[0] == "t" and "q[joint1]" in head and "p_hat[m_p]" in head and len(lines) == 101
    assert json.loads((out / "summary.json").read_text())["steps"] == 100
    assert _cli("export", str(tmp_path)).returncode == 2  # not a results folder
