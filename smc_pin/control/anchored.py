"""The residual against the estimate from before a fault: what a detection is isolated on.

The momentum residual r is the lagged y − φ_m m̂_p − B_d d̂, against the estimate p̂ = [m̂_p, d̂]
the controller is fed (:class:`~smc_pin.control.momentum.MomentumResidual`). While a detection
is open and the estimate is not held (a push first read as a payload change: the identifier
goes on adapting), p̂ takes part of the fault, and r loses it on the joints the fault loads
and gains φ_m Δm̂_p + B_d Δd̂ on every joint the payload column and B_d reach, joints the
contact may not load: a push on the UR5's wrist_1_link put 1.1 thresholds on wrist_2 and
wrist_3 in its first 50 ms. The lag being linear, the residual an estimate frozen at p_a would
have left is

    r_a = r + lag(Φ (p̂ − p_a)),    Φ = [φ_m | B_d],

which :class:`AnchoredResidual` keeps from its :meth:`~AnchoredResidual.start`, its anchor p_a
the estimate then or, as the owner of the estimates' history sets it, from before the fault's
onset (what a collision's hold restores). The detector reads it on a detection that opens as
a payload change (:class:`~smc_pin.control.detection.FaultDetector`), also once it is found a
collision (the hold then restores about p_a, and r_a is what r becomes once its lag has
settled); a detection that opens as a collision is held from its opening, an actuator's is
accommodated, and their r is read as it is.
"""

from __future__ import annotations

import numpy as np

from smc_pin.dynamics.interface import Array

__all__ = ["AnchoredResidual"]


class AnchoredResidual:
    """r_a = r + lag(Φ (p̂ − p_a)), from :meth:`start` on (see the module).

    Args:
        disturbance_input: B_d (n × k), the identifier's disturbance columns.
        lag: the residual's first-order factor per sample (1 − e^{−K_O T}).
    """

    def __init__(self, disturbance_input: Array, lag: float) -> None:
        self._b_d = np.asarray(disturbance_input, dtype=np.float64)
        if self._b_d.ndim != 2:
            raise ValueError(f"disturbance_input: expected n × k, got shape {self._b_d.shape}")
        if not 0.0 < lag <= 1.0:
            raise ValueError(f"lag: expected in (0, 1], got {lag}")
        self.lag = float(lag)
        #: the estimate [m_p, d] r_a is against (None: r_a is r)
        self.anchor: Array | None = None
        #: lag(Φ (p̂ − p_a)), N·m per joint
        self.absorbed = np.zeros(self._b_d.shape[0])

    def start(self, estimate: Array | None) -> None:
        """Anchored at ``estimate`` (None: not anchored), nothing absorbed yet."""
        self.anchor = None if estimate is None else self._checked(estimate).copy()
        self.absorbed = np.zeros_like(self.absorbed)

    def move_anchor(self, estimate: Array) -> None:
        """The anchor moved to an earlier ``estimate`` (from before the fault's onset: its
        owner keeps the history); what was absorbed so far is kept."""
        self.anchor = self._checked(estimate).copy()

    def step(self, r: Array, phi_m: Array | None, estimate: Array | None) -> Array:
        """One sample: r, the payload column it was measured with and the estimate p̂ it was
        measured against; returns r_a (``r`` itself when not anchored, or without a column or
        an estimate)."""
        anchor = self.anchor
        if anchor is None or phi_m is None or estimate is None:
            return r
        dp = self._checked(estimate) - anchor
        drive = phi_m * dp[0]
        if dp.size > 1:
            drive += self._b_d.dot(dp[1:])
        self.absorbed += self.lag * (drive - self.absorbed)
        return r + self.absorbed

    def _checked(self, estimate: Array) -> Array:
        p = np.asarray(estimate, dtype=np.float64)
        if p.shape != (1 + self._b_d.shape[1],):
            raise ValueError(
                f"estimate: expected [m_p, d] of {1 + self._b_d.shape[1]} values, "
                f"got shape {p.shape}"
            )
        return p
