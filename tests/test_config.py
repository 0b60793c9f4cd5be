"""Config errors name the key and what was expected."""

from __future__ import annotations

import subprocess
import sys

import pytest
import yaml

from smc_pin import ConfigError
from smc_pin.apps.run import build
from smc_pin.setup.loading import apply_overrides, load_config, parse_config

from .conftest import REPO

CONFIG = REPO / "configs" / "two_link.yaml"


def base() -> dict:
    return yaml.safe_load(CONFIG.read_text())


def build_with(*overrides: str):
    data = apply_overrides(base(), list(overrides))
    return build(parse_config(data, "test"), CONFIG.parent)


@pytest.mark.parametrize(
    ("overrides", "pattern"),
    [
        (("controller.gains=3",), r"controller\.gains: unknown key \(allowed: type, psi"),
        (("robot.payload=1",), r"robot\.payload: unknown key"),
        (("observer.theta1_0=[-10, 5]",), r"observer\.theta1_0: every value must be negative"),
        (("observer.theta2_0=0",), r"observer\.theta2_0: every value must be negative"),
        (("controller.eta0=1",), r"controller\.eta0: every value must be <= 0"),
        (("observer.k=0",), r"observer\.k: Input should be greater than 0"),
        (("controller.k=-1",), r"controller\.k: Input should be greater than 0"),
        (("observer.gamma1=[10, -1]",), r"observer\.gamma1: every value must be positive"),
        (("observer.gamma2=0",), r"observer\.gamma2: every value must be positive"),
        (
            ("sim.control_dt=-0.001",),
            r"sim\.control_dt: Input should be greater than or equal to 0\.00001",
        ),
        (
            ("controller.type=pid",),
            r"controller\.type: unknown controller 'pid' \(allowed: adaptive_smc",
        ),
        (("reference.q=['sin(t']",), r"reference\.q\[0\]: cannot parse.*column 6"),
        (("plant.payload_mass='3 + exp(-0.5*t'",), r"plant\.payload_mass: cannot parse"),
        (("plant.disturbance=['__import__(1)']",), r"plant\.disturbance\[0\]: cannot parse"),
        (("identifier.feedback.controller.mode=kalman",), r"mode: Input should be 'lowpass'"),
        (("robot=null",), r"robot: Input should be a valid dictionary"),
        (  # a fault's key named without the union's tag
            ("plant.faults=[{kind: actuator, t: 1, joint: j, gain: -2}]",),
            r"plant\.faults\[0\]\.gain: Input should be greater than or equal to 0",
        ),
    ],
)
def test_schema_errors_name_the_key(overrides, pattern):
    with pytest.raises(ConfigError, match=pattern):
        build_with(*overrides)


@pytest.mark.parametrize(
    ("overrides", "pattern"),
    [
        (("observer.gamma1=[1, 2, 3]",), r"observer\.gamma1: expected a scalar or 2 values"),
        (("controller.psi=[20]",), r"controller\.psi: expected a scalar or 2 values"),
        (("plant.q0=[0, 0, 0]",), r"plant\.q0: expected a scalar or 2 values"),
        (("reference.q=['0']",), r"reference\.q: expected 2 signals .*joint1, joint2"),
        (("identifier.p0=[1]",), r"identifier\.p0: expected 2 values"),
        (
            (
                "plant.disturbance=[0, 1]",
                "plant.disturbance_input=[[1, 0], [0, 1]]",
                "identifier.p0=null",
                "identifier.p_min=null",
                "identifier.p_max=null",
            ),
            r"plant\.disturbance: 2 channel\(s\) make n_p = 3 unknowns for 2 equations",
        ),
        (
            ("plant.disturbance_input=[[1, 1]]",),
            r"disturbance_input: expected 2 x 1 \(joints x channels\)",
        ),
        (("robot.payload_frame=hand",), r"robot\.payload_frame: .*no frame 'hand'.*tip"),
        (("robot.urdf=missing.urdf",), r"robot\.urdf: URDF file not found"),
        (("robot.urdf=ur55",), r"robot\.urdf: unknown robot 'ur55'.*Did you mean: ur5"),
        (("robot.locked_joints=[elbow]",), r"robot\.locked_joints: .*no joint 'elbow'"),
        (("identifier.p_min=[5, 0]", "identifier.p_max=[1, 1]"), r"p_min must not exceed p_max"),
        (("observer.gamma2=20000",), r"observer\.gamma2: gamma2 \* control_dt = 20 is not below"),
        (("controller.psi=1e12",), r"controller\.psi: 1e\+12 is beyond the sane range"),
        (("controller.psi=600",), r"controller\.psi: psi \* control_dt = 0\.6"),
        (("plant.payload_mass='1 - t'",), r"plant\.payload_mass: negative .* at t = 1\.001 s"),
        (("plant.disturbance=['exp(1000*t)']",), r"plant\.disturbance\[0\]: not a finite number"),
        # a slip of the exponent: 3 million samples for 0.03 s (a test's random config ran
        # for minutes on it); a run whose log would hold more than MAX_SAMPLES
        (("sim.control_dt=1e-8",), r"sim\.control_dt: .*greater than or equal to 0\.00001"),
        (("sim.duration=20000",), r"sim: duration / control_dt = 20000 / 0\.001 = 2e\+07 samples"),
        (
            ("reference.q=['1/(t-1)', '0']", "reference.check_limits=false"),
            r"reference: not a finite number at t = 1 s",
        ),
    ],
)
def test_robot_dependent_errors_name_the_key(overrides, pattern):
    with pytest.raises(ConfigError, match=pattern):
        build_with(*overrides)


def test_yaml_syntax_error_gives_line_and_column(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("robot:\n  urdf: [a, b\nreference: {}\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml: YAML syntax error at line \d+, column \d+"):
        load_config(bad)


def test_missing_and_empty_config(tmp_path):
    with pytest.raises(ConfigError, match="config file not found"):
        load_config(tmp_path / "nope.yaml")
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    with pytest.raises(ConfigError, match="empty"):
        load_config(empty)
    listy = tmp_path / "list.yaml"
    listy.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="mapping"):
        load_config(listy)


def test_set_overrides_are_parsed_as_yaml():
    data = apply_overrides({"a": {"b": 1}}, ["a.b=[1, 2]", "a.c=0.5", "d.e=text"])
    assert data == {"a": {"b": [1, 2], "c": 0.5}, "d": {"e": "text"}}
    with pytest.raises(ConfigError, match="KEY=VALUE"):
        apply_overrides({}, ["novalue"])
    nested = apply_overrides({"p": {"f": [{"x": [0, 0]}]}}, ["p.f[0].x[1]=2"])
    assert nested == {"p": {"f": [{"x": [0, 2]}]}}
    # an item's list not given yet: the message names the whole path to give it at
    with pytest.raises(ConfigError, match=r"--set p\.f\[0\]\.y=\[\.\.\.\]"):
        apply_overrides({"p": {"f": [{"x": [0, 0]}]}}, ["p.f[0].y[1]=2"])


def test_weak_observer_feedback_is_warned_about():
    setup = build_with("identifier.feedback.observer.tau=0.05")  # gamma1 = 10: 0.5 <= 1
    assert any("tau > 1/gamma1" in w for w in setup.warnings)
    assert build_with().warnings == []  # the shipped tau = 0.2: 2 > 1


def test_yaml_off_means_off():
    cfg = parse_config(apply_overrides(base(), ["identifier.feedback.observer.mode=off"]), "test")
    assert cfg.identifier.feedback.observer.mode == "off"


def test_cli_prints_one_paragraph_without_traceback(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "smc_pin", "run", str(CONFIG), "--out", str(tmp_path / "x"),
         "--set", "observer.k=-3"], capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert proc.returncode == 2
    assert "observer.k" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "x").exists()  # nothing written
