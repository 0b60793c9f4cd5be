"""When the fault detector tests a detection for an actuator fault, and what it does with the
answer: the test (:class:`~smc_pin.control.actuator_fit.ActuatorFit`'s) over each ``persist``
window and over the whole detection, the gain from the fault's onset, its refinements while it
is accommodated, and its refutation. A mixin of :class:`~smc_pin.control.detection.FaultDetector`
over its state.
"""

from __future__ import annotations

import math

import numpy as np

from smc_pin.control.actuator_fit import (
    ACTUATOR_FIT,
    ACTUATOR_GAINS,
    LOOP_MEMORY,
    ONSET_BACK,
    ONSET_MARGIN,
    REFINE_MAX,
    REFIT_STEP,
    SETTLED,
    ActuatorFit,
    refuted,
    rings,
)
from smc_pin.control.events import Detection
from smc_pin.control.residual_response import KeptSamples, ResidualResponse
from smc_pin.dynamics.interface import Array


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
    _gain_step: float

    # -- the fits' sums: over each window (``_fit``) and over the whole detection (``_whole``)
    def _reset_fits(self) -> None:
        self._fit.reset()
        self._whole.reset()
        #: (samples, Σ r ū, Σ ū², |r|'s peak) of the whole detection's sums at each window's end
        self._whole_marks = []
        self._early_peak = None  # |r|'s peak at the first actuator test

    def _start_fits(self, r: Array, u: Array) -> None:
        """A detection opens on ``r`` under ``u``."""
        self._fit.start(r, u)
        self._whole.start(r, u)
        self._whole_marks, self._early_peak = [], None

    def _add_fits(self, r: Array, u: Array) -> None:
        self._fit.add(r, u)
        self._whole.add(r, u)

    def _rebase_fits(self, r: Array) -> None:
        """The sums from this sample on: r crossed now (the detection opened on w)."""
        self._fit.rebase(r)
        self._whole.rebase(r)
        self._whole_marks = []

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
        self._gain_step = self._now  # the controller steps the gain by it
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
        self._gain_step = self._now
        self._restart_fit()  # the accommodation changed the gain: a new step
