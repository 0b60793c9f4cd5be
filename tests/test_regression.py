"""The loop gives the same log as the reference runs recorded before it was optimised."""

from __future__ import annotations

import numpy as np
import pytest

from smc_pin.apps.run import build, run
from smc_pin.setup.loading import load_config

from .conftest import REPO

REFERENCE = np.load(REPO / "tests" / "data" / "reference_runs.npz")
CASES = {
    "two_link": ("two_link", ["sim.duration=1"]),
    # recorded with the paper's identifier, which configs/panda.yaml used then (it now ships
    # the momentum identifier with residual compensation): the same loop, pinned to that
    "panda": (
        "panda",
        [
            "sim.duration=0.5",
            "identifier.method=paper",
            "controller.residual_compensation=false",
            "observer.gamma1=100",
            "observer.gamma2=5000",
        ],
    ),  # fmt: skip
    "two_link_error": (
        "two_link",
        ["sim.duration=1", "model.error=0.1", "identifier.pairing=current"],
    ),  # fmt: skip
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_log_matches_the_reference_run(case):
    config, overrides = CASES[case]
    cfg, base = load_config(REPO / "configs" / f"{config}.yaml", overrides)
    result, _ = run(build(cfg, base))
    for key in ("q", "dq", "u", "p_hat", "dq_hat", "eta"):
        ref = REFERENCE[f"{case}/{key}"]
        scale = max(1.0, float(np.abs(ref).max()))
        np.testing.assert_allclose(result.log[key], ref, rtol=0, atol=1e-9 * scale, err_msg=key)
