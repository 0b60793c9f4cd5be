"""smc-pin identify: the configured identifier replayed on a recorded log, and the payload's
first moments (identifier.payload: mass_com)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from smc_pin import ConfigError
from smc_pin.apps.cli import main
from smc_pin.apps.identify import identify
from smc_pin.apps.run import run
from smc_pin.setup.build import load_setup

from .conftest import REPO

UR5 = REPO / "configs" / "ur5.yaml"
COM = [0.01, -0.02, 0.05]  # m, in tool0: not on the flange's axis
EXACT = ["model.error=0", "plant.payload_mass=2", "sim.duration=8",
         f"robot.payload_com={json.dumps(COM)}", "viz.html=false"]  # fmt: skip


@pytest.fixture(scope="module")
def ur5_run(tmp_path_factory):
    """A run of the shipped UR5 (its disturbance d(t) on) with a 2 kg payload off-axis."""
    out = tmp_path_factory.mktemp("run")
    setup = load_setup(UR5, EXACT)
    result, _ = run(setup)
    path = out / "log.npz"
    np.savez(path, **result.log)
    return path, result.log


def test_the_replay_is_the_on_line_identifier(ur5_run, tmp_path):
    """Fed the logged q and torque, the replay's m̂ and d̂ are the run's own, sample by sample."""
    path, log = ur5_run
    s = identify(UR5, path, tmp_path / "id", EXACT, echo=lambda m: None, progress=False)
    replay = np.load(tmp_path / "id" / "log.npz")
    np.testing.assert_allclose(replay["p_hat"], log["p_hat"], rtol=0, atol=1e-9)
    assert s["payload_mass"] == pytest.approx(2.0, rel=0.01)
    for name in ("summary.json", "log.npz", "identification.png", "config.yaml"):
        assert (tmp_path / "id" / name).is_file()
    resolved = yaml.safe_load((tmp_path / "id" / "config.yaml").read_text())
    assert resolved["identifier"]["method"] == "momentum"


def test_the_payload_com_is_identified_with_its_mass(ur5_run, tmp_path):
    """The configured COM is wrong (the flange's axis); mass_com finds the true one from the
    log: three more columns of the same affine split."""
    path, _ = ur5_run
    wrong = [o if not o.startswith("robot.payload_com") else "robot.payload_com=[0, 0, 0.05]"
             for o in EXACT]  # fmt: skip
    s = identify(UR5, path, tmp_path / "id", [*wrong, "identifier.payload=mass_com"],
                 echo=lambda m: None, progress=False)  # fmt: skip
    assert s["payload_mass_batch"] == pytest.approx(2.0, rel=0.01)
    np.testing.assert_allclose(s["payload_com"], COM, atol=3e-3)


def test_identify_from_the_command_line(ur5_run, tmp_path, capsys):
    path, _ = ur5_run
    code = main(["identify", str(UR5), "--from-log", str(path), "--out", str(tmp_path / "c"),
                 "-q", *sum((["--set", o] for o in EXACT), [])])  # fmt: skip
    assert code == 0
    printed = capsys.readouterr().out
    assert "payload_mass (kg)" in printed and "results:" in printed


def test_what_identify_refuses(ur5_run, tmp_path):
    path, _ = ur5_run
    cfg = tmp_path / "no_frame.yaml"
    cfg.write_text(yaml.safe_dump({"robot": {"urdf": "ur5"}}))
    with pytest.raises(ConfigError, match=r"robot\.payload_frame: identify needs"):
        identify(cfg, path, tmp_path / "a", echo=lambda m: None, progress=False)
    with pytest.raises(ConfigError, match=r"velocity\.source: measured, but .* no dq_"):
        identify(UR5, path, tmp_path / "b", [*EXACT, "velocity.source=measured"],
                 echo=lambda m: None, progress=False)  # fmt: skip
    with pytest.raises(ConfigError, match="nothing to identify"):
        identify(UR5, path, tmp_path / "c", [*EXACT, "identifier.enabled=false"],
                 echo=lambda m: None, progress=False)  # fmt: skip
    assert not any((tmp_path / d).exists() for d in "abc")


@pytest.mark.slow  # a full-length run
def test_the_com_is_identified_on_line_with_the_momentum_method():
    """The plant's payload is off-axis, the controller assumes it on the axis: the momentum
    identifier with its three more columns finds the COM while the arm runs."""
    _, s = run(load_setup(UR5, [*EXACT, "robot.payload_com=[0, 0, 0.05]",
                                f"plant.payload_com={json.dumps(COM)}",
                                "identifier.payload=mass_com"]))  # fmt: skip
    assert not s["diverged"]
    np.testing.assert_allclose(s["payload_com_estimate"], COM, atol=5e-3)
    assert s["payload_com_true"] == COM
    assert s["payload_error_rms"] < 0.02


def test_mass_com_needs_the_momentum_method_and_enough_joints():
    with pytest.raises(ConfigError, match=r"mass_com is identified by the momentum method"):
        load_setup(UR5, ["identifier.payload=mass_com", "identifier.method=paper"])
    with pytest.raises(ConfigError, match=r"unknowns .* first moments .* equations"):
        load_setup(REPO / "configs" / "two_link.yaml",
                   ["identifier.payload=mass_com", "identifier.method=momentum"])  # fmt: skip
