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
:class:`~smc_pin.control.detection.FaultDetector` owns one; :class:`ActuatorRules`, a mixin of the
detector over its state, decides when to test, classifies and refines.
"""

from __future__ import annotations

import math

import numpy as np

from smc_pin.control.events import Detection
from smc_pin.control.residual_response import KeptSamples, ResidualResponse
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


class ActuatorRules:
    """When the detector tests a detection for an actuator fault, and what it does with the
    answer (see the module); the state is the detector's."""

    n: int
    joint_names: list[str]
    threshold: Array | None
    hysteresis: float
    _now: float
    persist_samples: int
    lasting_samples: int
    refit_samples: int
    active: Detection | None
    _last: Detection | None
    _actuator: Detection | None
    _fit: ActuatorFit
    _whole: ActuatorFit
    _whole_marks: list[tuple[int, Array, Array, Array]]
    _early_peak: Array | None
    period: float
    #: the last samples an actuator's gain is fitted over (None: not kept), and the residual's
    #: loop
    torques: KeptSamples | None
    residual_response: ResidualResponse | None
    _run: int
    _first: int | None
    _peak: Array

    def _residue(self, ratio: Array, crossed: Array) -> bool:
        """Only w crossed, on the joint of an actuator fault already accommodated: what its
        identified gain leaves (w weighs a single joint's torque by H_jj (H⁻¹)_jj ≥ 1), not a
        new fault. The actuator's detection re-opens, its gain refined again."""
        d = self._actuator
        if d is None or d.kind != "actuator" or (ratio > 1.0).any():
            return False
        if int(np.argmax(crossed)) != d.joint:
            return False
        d.end_t = None
        self.active = self._last = d
        self._restart_fit()
        return True

    def _restart_fit(self) -> None:
        """The actuator fit starts anew (the sums, the peak, the lagged torque): a step of the
        gain, from the accommodation or the re-opening of its detection."""
        self._run = 0
        self._peak = np.zeros(self.n)
        self._fit.restart()
        self._whole.restart()
        self._whole_marks = []
        self._early_peak = None

    def _actuator_window(self, d: Detection, r: Array) -> None:
        """The actuator test of a collision detection: ``persist`` after r crossed, and again
        over each ``persist`` window once it has lasted ``LASTING``."""
        fit, whole = self._fit, self._whole
        fit.track_peak(r)
        whole.track_peak(r)
        run, p, first = self._run, self.persist_samples, self._first
        if first is not None and run <= first:
            if run == first - p + p // 2:
                fit.snapshot_half()
            if run == first:
                self._early_peak = fit.half_peak  # who dominated early (the whole test's)
                self._classify_actuator(d, np.abs(r))
            return
        if run < self.lasting_samples or d.details.get("undone"):
            return
        w = (run - self.lasting_samples) % p  # samples into the window
        if w == 0:
            if run > self.lasting_samples:
                self._classify_actuator(d, fit.win_peak)
                if d.kind != "collision":
                    return
                self._classify_whole(d)
                if d.kind != "collision":
                    return
            # a new window: the sums restart (the lagged torque runs on)
            fit.new_window(r)
            self._whole_marks.append((whole.count, whole.ru.copy(), whole.uu.copy(),
                                      whole.win_peak.copy()))  # fmt: skip
        elif w == p // 2:
            fit.snapshot_half()

    def actuator_refit(self) -> float | None:
        """While an actuator fault is active: every ``REFIT`` s, the gain still missing since the
        last call (g' = 1 + Σ r_j u_j / Σ u_j² of the torque the controller now believes acts),
        for the controller to fold into its accommodation; None in between, or when the window
        is not explained by a gain (R² below ``ACTUATOR_FIT``) or asks for more than a
        ``REFIT_STEP`` correction (the loop's own transient after the accommodation). When the
        window refutes the fault (:func:`~smc_pin.control.actuator_fit.refuted`, or the joint
        rings: :func:`~smc_pin.control.actuator_fit.rings`), ``details["refuted"]`` is set: the
        controller undoes the accommodation and the detection is a collision."""
        d = self.active
        if d is None or d.kind != "actuator" or d.joint is None:
            return None
        if self._run < self.refit_samples:
            return None
        j = d.joint
        c, explained = self._fit.share(j), self._fit.explained(j)
        rms = self._fit.rms(j)
        # ringing grows: above the residual before the accommodation and the last window's
        # (a transient the accommodation ends decays from window to window)
        before = max(d.details.get("rms", math.inf), d.details.get("rms_last", 0.0))
        if (c is not None and refuted(c, d.details.get("c", 0.0))) or rings(rms, before, explained):
            d.details["refuted"] = True  # not an actuator: a collision
            return None
        d.details["rms_last"] = rms
        self._restart_fit()  # the accommodation changed the gain: a new step
        loop = self._loop_refit(d, j)
        if loop is not None:  # on the residual's own loop, over the steps of the gain
            c, explained = loop
        if c is None or explained < ACTUATOR_FIT:
            assert self.threshold is not None
            if rms <= self.hysteresis * self.threshold[j]:
                d.details["settled"] = True  # no gain's residual left above the floor
            return None
        if abs(c) <= SETTLED:
            d.details["settled"] = True
        return float(min(max(1.0 + c, 1.0 / REFIT_STEP), REFIT_STEP))

    def _loop_refit(self, d: Detection, j: int) -> tuple[float, float] | None:
        """(the correction's c = g / ĝ − 1, R²) of the accommodated gain ĝ fitted on the
        residual's loop (:meth:`~smc_pin.control.residual_response.ResidualResponse.gain_fit`)
        over the last ``REFIT`` s, from the onset the first gain found; None without the loop,
        that onset, or the samples."""
        kept, response, onset = self.torques, self.residual_response, d.details.get("onset")
        if not kept or response is None or onset is None:
            return None
        r, u, gains, t_last = kept.tail(j)
        start, rows = kept.index(onset, len(r), t_last), self.refit_samples
        if start < 0:  # the onset before the samples kept: they must outlast the loop's memory
            if len(r) < rows + round(LOOP_MEMORY / self.period):
                return None
            start = 0
        fit = response.gain_fit(j, r, u, u / gains, min(rows, len(r)), start)
        if fit is None:
            return None
        return fit[0] / float(gains[-1]) - 1.0, fit[1]

    def refining(self, t: float) -> bool:
        """Whether the active detection is an accommodated actuator fault whose gain is still
        refined at ``t`` (not ``settled``, classified less than ``REFINE_MAX`` s ago): it stays
        open when its residuals clear, its joint's balance is left out of the identifier, and
        no other joint is taken for locked meanwhile."""
        d = self.active
        return (
            d is not None and d.kind == "actuator" and "accommodated" in d.details
            and not d.details.get("settled")
            and t - d.details.get("classified", d.t) < REFINE_MAX
        )  # fmt: skip

    def _gain_from_onset(self, d: Detection, j: int, g: float) -> float:
        """The gain fitted on the residual's own loop from the fault's onset
        (:meth:`~smc_pin.control.residual_response.ResidualResponse.onset_fit`, onsets up to
        ``ONSET_BACK`` s before the detection opened, over the torques and residuals kept in
        ``torques``), when the detector has that loop and has kept the samples; ``g`` (the
        first-order fit from the opening) otherwise, or when the fit gives no plausible gain.
        ``details``: ``g_lag`` (``g``) and ``onset`` (s) when it is used."""
        kept, response = self.torques, self.residual_response
        if not kept or response is None:  # (None, or nothing kept: a caller's own loop)
            return g
        r, u, _, t_last = kept.tail(j)
        opened, back = kept.index(d.t, len(r), t_last), round(ONSET_BACK / self.period)
        first = opened - back - round(ONSET_MARGIN / self.period)  # the span compared over
        if first < 0:
            return g  # classified long after its opening, or a gap since: no sample before
        candidates = range(opened - back - first, opened - first + 1)
        fit = response.onset_fit(j, r[first:], u[first:], candidates)
        if fit is None or not ACTUATOR_GAINS[0] <= 1.0 + fit[1] <= ACTUATOR_GAINS[1]:
            return g
        d.details["g_lag"] = g
        d.details["onset"] = t_last - (len(r) - 1 - first - fit[0]) * self.period
        return 1.0 + fit[1]

    def _classify_actuator(self, d: Detection, size: Array) -> None:
        """The actuator test (:meth:`ActuatorFit.classify`, ``size`` the residual now or the
        window's peak): an actuator fault of joint j delivering g times its command, the
        detection re-classified and its fit restarted for the accommodation."""
        assert self.threshold is not None
        found = self._fit.classify(self.threshold, size)
        if found is not None:
            self._take_actuator(d, *found, self._fit.rms(found[0]))

    def _classify_whole(self, d: Detection) -> None:
        """The actuator test over the whole detection since r crossed (its halves split at the
        window's end nearest its middle): a joint's torque that hardly varies over one window
        (a wrist's, 2.6 N·m for a second) makes a loss of gain and a constant force alike
        there; over the whole detection its change tells them apart."""
        whole, marks = self._whole, self._whole_marks
        if not marks or self.threshold is None:
            return
        count, ru, uu, _ = min(marks, key=lambda m: abs(2 * m[0] - whole.count))
        if not 0 < count < whole.count or self._early_peak is None:
            return
        # the halves split there; the joint that dominates is the one that did early (later
        # the loop's own response spreads a fault over the arm)
        whole.half, whole.half_peak = (ru, uu), self._early_peak
        found = whole.classify(self.threshold, whole.win_peak)
        if found is not None:
            d.details["whole"] = True  # classified over the whole detection
            self._take_actuator(d, *found, whole.rms(found[0]))

    def _take_actuator(self, d: Detection, j: int, g: float, rms: float) -> None:
        """Joint ``j``'s actuator delivering ``g`` times its command (the fit's residual RMS
        ``rms``): the detection re-classified and its fit restarted for the accommodation."""
        d.kind, d.joint, d.joint_name = "actuator", j, self.joint_names[j]
        self._actuator = d
        g = self._gain_from_onset(d, j, g)
        d.magnitude = g
        d.details["peak"] = float(self._peak.max())  # the collision's size, if refuted
        d.details["c"] = g - 1.0  # r_j / u_j before the accommodation
        d.details["rms"] = rms  # the residual's size before it
        d.details["classified"] = self._now
        self._restart_fit()  # the accommodation changed the gain: a new step
