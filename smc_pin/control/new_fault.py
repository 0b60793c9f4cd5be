"""A new fault while another's detection is open: its own detection, not part of the open one.

A detection lasts while its residuals are above the hysteresis (a contact, and the loop's
response to it), an accommodated actuator's while its gain is refined (up to 2 s), and a
crossing within ``REFRACTORY`` of a collision's end re-opens it as its tail. A second fault in
that time went into the first's detection, unseen: a contact 1 s after a loss of gain, a
contact 0.05-0.3 s after another. What tells a new fault from the open one's residue is a
fresh rise: a joint's residual from under the hysteresis to several times its threshold within
the isolation's span (50 ms), where the open fault leaves none. A mixin of
:class:`~smc_pin.control.detection.FaultDetector` over its state.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from smc_pin.control.events import Detection
from smc_pin.dynamics.interface import Array

#: s after an accommodated actuator's gain steps during which a crossing on another joint is
#: the step's own transient (the residual's loop rings over the arm: the UR5's elbow at 50%,
#: 10 thresholds on it and 6.9 on `shoulder_lift` 0.1 s after its accommodation), not a new fault
GAIN_SETTLE = 0.3
#: times its threshold another joint's residual must rise to, from under the hysteresis within
#: the isolation's span (50 ms), to be a new fault while an actuator's detection is active
#: (the two-link's 10% model error after an accommodation: 1.1-1.5 thresholds on the other
#: joint, 0.3 s after)
RISE = 2.0
#: the same on r, on a joint beyond the one a collision is isolated to (a contact on link i
#: loads joints 1..i only), once that contact's joints have fallen under their thresholds: the
#: tails that re-open a contact's detection reach 2.2-3.2 thresholds on a joint beyond its own
#: in 4 of the 294 re-openings of 400 UR5/Panda collision draws (the loop's response spreads
#: over the arm)
RISE_CONTACT = 4.0


class NewFaultRules:
    """When a crossing while a detection is open is a new fault (see the module); the state is
    the detector's."""

    n: int
    hysteresis: float
    period: float
    isolation_samples: int
    #: B_d, the identifier's disturbance columns (their count: the unknowns besides m_p)
    _b_d: Array
    #: when each joint's residual was last under the hysteresis
    _low: Array
    #: when the accommodated actuator's gain last stepped
    _gain_step: float
    #: whether the open collision's joints up to its own have fallen under their thresholds
    _fallen: bool
    _quiet_until: float
    # the detector's own steps (see FaultDetector)
    _open: Callable[[float, Array, Array, Array, Array | None], Detection | None]
    _close: Callable[[float, Detection], None]
    _along: Callable[[Array, Array | None], bool]

    def _split(
        self, t: float, r: Array, u: Array, ratio: Array, phi_m: Array | None, d: Detection
    ) -> Detection | None:
        """``d`` ended by a new fault at ``t``, whose detection opens (returned)."""
        d.details["ended_by_new"] = t
        self._close(t, d)
        self._quiet_until = t  # (no refractory: what crossed is not its tail)
        return self._open(t, r, u, ratio, phi_m)

    def _another_crossing(
        self, t: float, crossed: Array, ratio: Array, d: Detection, r: Array,
        phi_m: Array | None,
    ) -> bool:  # fmt: skip
        """Whether, while ``d`` is open, a joint rises from under the hysteresis (``crossed``:
        the larger of |r| and |w| over their thresholds) to ``RISE`` times its threshold within
        the isolation's span (50 ms): a joint other than an accommodated actuator's own whose
        gain has settled and not stepped for ``GAIN_SETTLE`` s (its own joint's residual is the
        accommodation's residue, which the refinements read); or, on r alone (``ratio``: w
        couples a contact over every joint), once the joints up to the one a collision is
        isolated to have fallen under their thresholds (its contact fading, or its detection
        re-opened), a joint beyond that one from under the hysteresis to ``RISE_CONTACT`` times
        its threshold, off the payload column ``phi_m`` (along it, ``r`` is the identifier
        giving back what it took of the contact for a payload). Not where the joints
        do not outnumber the unknowns [m_p, d]: the identifier solves any residue into them,
        and it reaches the other joints (the two-link, its model 10% off: a false collision
        0.35 s after each accommodation)."""
        if d.joint is None or d.kind not in ("actuator", "collision"):
            return False
        if self.n <= 1 + self._b_d.shape[1]:
            return False
        span = self.isolation_samples * self.period
        if d.kind == "actuator":
            if not d.details.get("settled"):
                return False  # (a contact taken for a loss rings once accommodated: refuted)
            np.copyto(self._low, t, where=crossed < self.hysteresis)
            if t - self._gain_step < GAIN_SETTLE:
                return False
            rose = (crossed > RISE) & (t - self._low <= span)
            rose[d.joint] = False
            return bool(rose.any())
        np.copyto(self._low, t, where=ratio < self.hysteresis)
        if not self._fallen:
            self._fallen = t - d.t >= span and bool((ratio[: d.joint + 1] < 1.0).all())
            return False
        rose = (ratio > RISE_CONTACT) & (t - self._low <= span)
        return bool(rose[d.joint + 1 :].any()) and not self._along(r, phi_m)
