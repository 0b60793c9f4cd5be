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


def test_the_fault_figures_thresholds_step_where_they_were_learnt_again():
    """Before a relearning its thresholds, none over its window, the new ones after; the final
    ones alone without one, and none when the run ended inside a window."""
    from smc_pin.output.plots import _threshold_steps, faults_figure

    again = {"t": 4.0, "until": 5.0, "threshold": [1.0, 2.0], "threshold_after": [3.0, 4.0]}
    faults = {"thresholds": [3.0, 4.0], "relearnt": [again], "events": [], "detections": []}
    assert _threshold_steps(faults, 0.0, 10.0) == [(0.0, 4.0, [1.0, 2.0]), (5.0, 10.0, [3.0, 4.0])]
    assert _threshold_steps({"thresholds": [1.0, 2.0]}, 0.0, 10.0) == [(0.0, 10.0, [1.0, 2.0])]
    learnt = {"thresholds": [1.0, 2.0], "thresholds_from": 1.5}  # over the warm-up, none
    assert _threshold_steps(learnt, 0.0, 10.0) == [(1.5, 10.0, [1.0, 2.0])]
    ended = {"thresholds": [1.0, 2.0], "relearnt": [again]}
    assert _threshold_steps(ended, 0.0, 4.5) == [(0.0, 4.0, [1.0, 2.0])]
    t = np.arange(0, 10, 0.01)
    log = {"t": t, "residual": np.zeros((len(t), 2))}
    fig = faults_figure(log, faults, ["a", "b"])
    dashed = [c for c in fig.axes[1].collections if c.get_linestyle()[0][1] is not None]
    levels = sorted({round(abs(float(seg[0][1])), 6) for c in dashed for seg in c.get_segments()})
    assert levels == [2.0, 4.0]
