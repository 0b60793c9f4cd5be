"""The common sample's test: nothing open or pending, every residual under its threshold, so the
detector's step would change nothing (a mixin of :class:`~smc_pin.control.detection.FaultDetector`
over its state; the test runs on Python floats, numpy's calls cost more on an arm's few joints).
"""

from __future__ import annotations

import operator

import numpy as np

from smc_pin.control.events import Detection
from smc_pin.dynamics.interface import Array

__all__ = ["QuietSample", "under"]


class QuietSample:
    """:meth:`quiet` and the threshold test :meth:`step` starts with; the state is the
    detector's."""

    threshold: Array | None
    threshold_decoupled: Array | None
    active: Detection | None
    _pending: list[tuple[Detection, float, float, Array, Array]]
    _m_hat: float
    _now: float
    #: (threshold, threshold_decoupled, both stacked in a list), for :meth:`_limits`
    _stacked: tuple[Array | None, Array | None, list[float]]

    def quiet(self, t: float, stacked: Array, m_hat: float = 0.0) -> bool:
        """Whether the sample at ``t`` needs no :meth:`step` (it would return None and change
        nothing): thresholds set, nothing open or pending, and ``stacked`` under them — r, or
        [r; w] when thresholds on w are set (what
        :meth:`~smc_pin.control.decoupled.DecoupledResidual.stacked` gives). Records ``t`` and
        ``m_hat`` as :meth:`step` does; False (also on a NaN): call :meth:`step`."""
        self._m_hat, self._now = m_hat, t
        threshold, th_w = self.threshold, self.threshold_decoupled
        if self.active is not None or self._pending or threshold is None:
            return False
        values, limits = stacked.tolist(), self._limits(threshold, th_w)
        return len(values) == len(limits) and under(values, limits)

    def _limits(self, threshold: Array, th_w: Array | None) -> list[float]:
        """The thresholds of r, and of w when set, stacked in a list: kept, and made again
        only when either is another array (learnt again, or given by a user)."""
        kept = self._stacked
        if kept[0] is not threshold or kept[1] is not th_w:
            both = threshold if th_w is None else np.concatenate((threshold, th_w))
            self._stacked = kept = (threshold, th_w, both.tolist())
        return kept[2]

    def _over(self, r: Array, w: Array | None, threshold: Array, th_w: Array | None) -> bool:
        """Whether r, or w, may exceed its threshold on some joint (True on a NaN: the caller
        tests each joint)."""
        if th_w is None or w is None:
            return not under(r.tolist(), self._limits(threshold, None))
        return not under([*r.tolist(), *w.tolist()], self._limits(threshold, th_w))


def under(values: list[float], limits: list[float]) -> bool:
    """Whether |x| ≤ its limit for every x of ``values``, a C-level map on Python floats
    (numpy's calls cost more on an arm's few joints); a NaN or an infinity is not."""
    return all(map(operator.le, map(abs, values), limits))
