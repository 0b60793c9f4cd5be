"""The calibrations shipped in configs/calibrations/ are what scripts/calibrate_shipped.py
writes: regenerated here and compared with the shipped files."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest
import yaml

from .conftest import REPO


def _script():
    script = REPO / "scripts" / "calibrate_shipped.py"
    spec = importlib.util.spec_from_file_location("calibrate_shipped", script)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _numbers(doc: dict) -> np.ndarray:
    """Every fitted number of a calibration.yaml: bodies (mass, COM, inertia) and joints."""
    out = []
    for body in doc["bodies"]:
        out += [body["mass"], *body["com"], *np.ravel(body["inertia"])]
    for joint in doc["joints"]:
        out += [joint["viscous"], joint["coulomb"], joint["armature"]]
    return np.array(out, dtype=float)


@pytest.mark.slow  # a calibration on MuJoCo: three 20 s excitations
def test_regenerating_the_shipped_calibrations_reproduces_them(tmp_path):
    module = _script()
    written = module.regenerate(tmp_path, progress=False)
    assert set(written) == set(module.SHIPPED)
    for config, folder in module.SHIPPED.items():
        shipped = yaml.safe_load((REPO / "configs" / folder / "calibration.yaml").read_text())
        fresh = yaml.safe_load((written[config] / "calibration.yaml").read_text())
        assert [b["joint"] for b in fresh["bodies"]] == [b["joint"] for b in shipped["bodies"]]
        np.testing.assert_allclose(_numbers(fresh), _numbers(shipped), rtol=1e-6, atol=1e-9)
        cfg = yaml.safe_load((REPO / "configs" / config).read_text())
        assert cfg["model"]["calibration"] == folder  # the config uses what the script writes
