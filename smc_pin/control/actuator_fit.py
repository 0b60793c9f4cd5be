"""The actuator test of a detection: is the momentum residual r_j one joint's loss of gain?

An actuator delivering g times its command leaves r_j = (g − 1) u_j on its joint, through the
residual's first-order lag (the momentum residual of De Luca 2006 integrates the torque the model
misses). :class:`ActuatorFit` sums Σ r_j ū_j, Σ ū_j², Σ r_j² per joint over a window, ū the torque
lagged as r is from the detection's onset, and tells from them whether one joint's residual is a
gain: it dominates the others, the least-squares g explains it to ``ACTUATOR_FIT`` of its energy,
g is a plausible gain, g explains it ``EVIDENCE`` times better than a constant force does, and
(g − 1) is the same over both halves of the window (a loss of gain is there from its start; a
contact's force grows from zero whatever the torque). After the controller has compensated the
identified gain, the same sums refine it, or refute the fault (:func:`refuted`, :func:`rings`).
:class:`~smc_pin.control.detection.FaultDetector` owns two (over each window, and over the whole
detection); :class:`~smc_pin.control.actuator_rules.ActuatorRules`, a mixin of the detector over
its state, decides when to test, classifies and refines.
"""

from __future__ import annotations

import math

import numpy as np

from smc_pin.dynamics.interface import Array

#: the share of a joint's residual energy that (g − 1) u_j must explain for an actuator fault
ACTUATOR_FIT = 0.9
#: the gains an actuator fault can have: outside, the residual is something else
ACTUATOR_GAINS = (0.1, 1.5)
#: an actuator fault's joint carries this many times any other joint's share of its threshold
DOMINANCE = 3.0
#: (g − 1) fitted on each half of the window agree to this share for an actuator
HALVES_AGREE = 0.6
#: the gain leaves at most this share of the residual energy a constant leaves: over a window
#: this short a contact's force is nearly constant, and on a joint whose torque hardly varies
#: (gravity holding a shoulder) (g − 1) u_j is nearly constant too; the data must prefer the gain
EVIDENCE = 3.0
#: the largest correction of an accommodated gain at one refinement
REFIT_STEP = 1.6
#: s before a detection's opening the fault's onset is sought (the detection's delay, at most)
ONSET_BACK = 0.04
#: s of residual before the earliest onset sought that the fits are compared over (its floor)
ONSET_MARGIN = 0.02
#: s after which the residual's loop has forgotten a torque (its slowest pole: 33 /s on the UR5)
LOOP_MEMORY = 0.1
#: a refinement this close to 1 (a correction of 2% or less) settles the gain
SETTLED = 0.02
#: s from its classification an accommodated gain is refined at most with its detection held
#: open (its residual may clear while the gain is still off: the residual compensation takes
#: what it misses) and its joint's balance left out of the identifier
REFINE_MAX = 2.0
#: a residual share of the torque (r_j / u_j) this many times the one before the accommodation
#: refutes it (the accommodation made it worse; the first gain, fitted on 30 ms of a lagging
#: residual, may leave more than the share it saw: the Kinova's joint 3 at 30%, ĝ 0.71, then
#: −0.46 for −0.29, was refuted at 1.5 times and the arm diverged) ...
WORSE = 2.5
#: ... and so does one of the opposite sign, at least this share of the one before: the loss
#: went away as the accommodation came in (a contact on a joint whose torque hardly varies, as
#: gravity holds a shoulder, is (g − 1) u_j over a short window as a loss of gain is)
FLIPPED = 0.6
#: ... and so does a residual larger than before the accommodation of which a gain explains
#: less than this share: the joint rings (an accommodation ĝ of a healthy actuator drives it
#: 1/ĝ times too hard, and the residual compensation's loop through it has gain (1 − ĝ)/ĝ)
RINGING_FIT = 0.5


def refuted(c_after: float, c_before: float) -> bool:
    """Whether the residual's share of the torque after an accommodation, ``c_after``, refutes
    the actuator fault that had ``c_before`` (= g − 1): larger (``WORSE``), or of the opposite
    sign and comparable (``FLIPPED``: what was missing came back by itself)."""
    if abs(c_after) > WORSE * abs(c_before):
        return True
    return c_after * c_before < 0 and abs(c_after) >= FLIPPED * abs(c_before)


def rings(rms_after: float, rms_before: float, explained: float) -> bool:
    """Whether the joint's residual after an accommodation (RMS ``rms_after``, a gain's fit
    explaining ``explained`` of it) refutes the fault whose residual was ``rms_before``: it
    grew, and is no gain's (``RINGING_FIT``)."""
    return rms_after > rms_before and explained < RINGING_FIT


class ActuatorFit:
    """The sums of the least-squares fit r_j ≈ (g − 1) ū_j, per joint, over a window.

    Args:
        n: the number of joints.
        lag: the residual's first-order factor per sample (1 − e^{−K_O T}): ū follows u so.

    State: ``ru``, ``uu``, ``rr``, ``r_sum`` (Σ r ū, Σ ū², Σ r², Σ r per joint) over ``count``
    samples, ``u_on`` (ū), ``win_peak``
    (|r|'s peak over the window), and the first half's ``half`` (Σ r ū, Σ ū²) and
    ``half_peak``, taken by :meth:`snapshot_half`.
    """

    def __init__(self, n: int, lag: float) -> None:
        if not 0 < lag <= 1:
            raise ValueError(f"residual_lag must be in (0, 1], got {lag}")
        self.n, self.lag = int(n), float(lag)
        self.reset()

    def reset(self) -> None:
        self._zero_sums()
        self.u_on = np.zeros(self.n)
        self.half = (np.zeros(self.n), np.zeros(self.n))
        self.half_peak = np.zeros(self.n)
        self.win_peak = np.zeros(self.n)

    def _zero_sums(self) -> None:
        self.ru, self.uu, self.rr = np.zeros(self.n), np.zeros(self.n), np.zeros(self.n)
        self.r_sum, self.count = np.zeros(self.n), 0

    def start(self, r: Array, u: Array) -> None:
        """A detection opens on the residual ``r``, under the torque ``u``."""
        self.u_on = self.lag * u
        self.rebase(r)

    def add(self, r: Array, u: Array) -> None:
        """One more sample: ū follows ``u`` through the lag, the sums grow."""
        u_on = self.u_on = self.u_on + self.lag * (u - self.u_on)
        self.ru = self.ru + r * u_on
        self.uu = self.uu + u_on * u_on
        self.rr = self.rr + r * r
        self.r_sum = self.r_sum + r
        self.count += 1

    def track_peak(self, r: Array) -> None:
        """|r|'s peak over the window, with this sample."""
        np.maximum(self.win_peak, np.abs(r), out=self.win_peak)

    def rebase(self, r: Array) -> None:
        """The sums from this sample on (r crossed now), ū running on."""
        u_on = self.u_on
        self.ru, self.uu, self.rr = r * u_on, u_on * u_on, r * r
        self.r_sum, self.count = r.copy(), 1
        self.win_peak = np.abs(r)

    def new_window(self, r: Array) -> None:
        """A new window: the sums restart at zero, ū runs on."""
        self._zero_sums()
        self.win_peak = np.abs(r)

    def restart(self) -> None:
        """The sums and ū start anew: the gain stepped (an accommodation or its refinement)."""
        self._zero_sums()
        self.u_on = np.zeros(self.n)

    def snapshot_half(self) -> None:
        """The window's first half ends: its sums and peak are kept."""
        self.half = (self.ru.copy(), self.uu.copy())
        self.half_peak = self.win_peak.copy()

    def share(self, j: int) -> float | None:
        """r_j / ū_j by least squares over the window (None without torque)."""
        return float(self.ru[j] / self.uu[j]) if self.uu[j] > 0 else None

    def rms(self, j: int) -> float:
        """r_j's root mean square over the window (0 before any sample)."""
        return math.sqrt(self.rr[j] / self.count) if self.count else 0.0

    def explained(self, j: int) -> float:
        """The fit's R² (cos² between r_j and ū_j) on joint ``j``; 0 without signal."""
        if self.uu[j] <= 0 or self.rr[j] <= 0:
            return 0.0
        return float(self.ru[j] ** 2 / (self.uu[j] * self.rr[j]))

    def constant_explained(self, j: int) -> float:
        """The R² of a constant fitted to r_j over the window (a force that does not vary)."""
        if self.count == 0 or self.rr[j] <= 0:
            return 0.0
        return float(self.r_sum[j] ** 2 / (self.count * self.rr[j]))

    def classify(self, threshold: Array, size: Array) -> tuple[int, float] | None:
        """(j, g) when the window is joint j's actuator delivering g times its command: j
        dominates (its first half's peak the largest share of its threshold, ``DOMINANCE``
        times any other's), |r_j| (``size``: now, or the window's peak) is above its threshold,
        the fit explains ``ACTUATOR_FIT`` of r_j's energy with g within ``ACTUATOR_GAINS`` and
        leaves ``EVIDENCE`` times less of it than a constant does, and both halves' (g − 1)
        agree to ``HALVES_AGREE``; None otherwise."""
        # who dominates early: later the loop's own response spreads a fault over the arm
        share = self.half_peak / threshold
        j = int(np.argmax(share))
        others = np.delete(share, j)
        if others.size and share[j] < DOMINANCE * others.max():
            return None  # several joints loaded: a force on a link, not one actuator
        c = self.share(j)
        if c is None or self.rr[j] <= 0 or size[j] < threshold[j]:
            return None
        g = 1.0 + c
        explained = self.explained(j)
        if explained < ACTUATOR_FIT or not ACTUATOR_GAINS[0] <= g <= ACTUATOR_GAINS[1]:
            return None
        if 1.0 - self.constant_explained(j) < EVIDENCE * (1.0 - explained):
            return None  # a constant force explains it about as well
        ru1, uu1 = self.half[0][j], self.half[1][j]
        ru2, uu2 = self.ru[j] - ru1, self.uu[j] - uu1
        if uu1 <= 0 or uu2 <= 0:
            return None
        c1, c2 = ru1 / uu1, ru2 / uu2
        if c1 * c2 <= 0 or abs(c1 - c2) > HALVES_AGREE * max(abs(c1), abs(c2)):
            return None
        return j, float(g)
