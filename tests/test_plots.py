"""The figures' own pieces (the figures as a whole are drawn by the run tests)."""

from __future__ import annotations

import numpy as np
import pytest

from smc_pin.output.plots import _envelope, _power_of_ten


@pytest.mark.parametrize(
    ("value", "label"),
    [(0.0, "0"), (1.0, "10⁰"), (1e-3, "10⁻³"), (-0.01, "−10⁻²"), (1e3, "10³"), (2e-3, "")],
)
def test_symlog_tick_labels_are_plain_powers_of_ten(value, label):
    assert _power_of_ten(value) == label


def test_envelope_keeps_each_buckets_extremes():
    t = np.arange(10_000) * 1e-3
    y = np.sin(40 * t)
    y[5_000] = 7.0  # a one-sample spike must survive the decimation
    tt, yy = _envelope(t, y, max_points=500)
    assert len(tt) <= 502
    assert yy.max() == 7.0 and yy.min() == pytest.approx(y.min())
    assert np.all(np.diff(tt) >= 0)
