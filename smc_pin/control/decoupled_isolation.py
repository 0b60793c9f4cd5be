"""Isolation of a detection that only the decoupled residual w sees: which joints a force on the
arm must load to explain w (:class:`~smc_pin.control.detection.FaultDetector`'s, while r crosses
on no joint)."""

from __future__ import annotations

import numpy as np

from smc_pin.dynamics.interface import Array


def explaining_joint(w: Array, decoupling: Array, threshold: Array, floor: float) -> int:
    """The most distal joint (0-based) a contact must load to explain the decoupled residual w.

    A contact on link k acts on joints 0..k only: τ = [τ_0..k, 0], and w = M τ with
    M = diag(H) H⁻¹ (``decoupling``). H⁻¹ spreads that torque over every joint's w, so the most
    distal joint whose w crosses is no isolation (a contact on the Panda's first link near its
    singular posture puts w over its threshold on joint 5); r, which does not spread, may cross
    on no joint. Each hypothesis k is fitted by least squares in threshold units (w_j /
    threshold_j, where the noise is at most ``floor``, 1 / the thresholds' factor, over the
    warm-up): the answer is the smallest k whose misfit (its largest) is within twice that floor.
    """
    n = len(w)
    b = w / threshold
    a = decoupling / threshold[:, None]
    for k in range(1, n):
        tau = np.linalg.lstsq(a[:, :k], b, rcond=None)[0]
        if np.max(np.abs(b - a[:, :k] @ tau)) <= 2.0 * floor:
            return k - 1
    return n - 1


class DecoupledIsolation:
    """:meth:`_by_w`, a mixin of :class:`~smc_pin.control.detection.FaultDetector` over its
    state: this sample's w and the M it was taken with (set by its ``step``), and w at its
    largest crossing since the detection opened (``_w_peak``, None at the opening)."""

    threshold_decoupled: Array | None
    factor: float
    _w: Array | None
    _decoupling: Array | None
    _w_peak: Array | None

    def _by_w(self, ratio: Array) -> int:
        """A collision only w sees, isolated on w at its largest crossing so far
        (:func:`explaining_joint`); r's largest share ``ratio`` without w or its M."""
        w, m, th_w = self._w, self._decoupling, self.threshold_decoupled
        if w is None or m is None or th_w is None:
            return int(np.argmax(ratio))
        peak = self._w_peak
        if peak is None or np.max(np.abs(w) / th_w) > np.max(np.abs(peak) / th_w):
            peak = self._w_peak = w.copy()
        return explaining_joint(peak, m, th_w, 1.0 / self.factor)
