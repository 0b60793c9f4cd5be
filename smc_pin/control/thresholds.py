"""How :class:`~smc_pin.control.detection.FaultDetector` learns its thresholds: ``factor`` times
the residual's floor per joint over the fault-free warm-up (on r, and on the decoupled residual
w), at least ``min_threshold``; and again, over a window of the warm-up's length, after a
collision detection has stayed open ``relearn_after`` s (no transient: a contact held that long,
or the floor of a motion the warm-up did not see, a model error) or a sensor's lasting offset was
taken as measured (the model then runs at a posture off by it), never below what they were.
A mixin of the detector over its state.

A learning window is trusted to be fault-free and settled; whether it was is checked at its
end: cut into ``SEGMENTS`` equal parts, a part whose peak on some joint exceeds ``factor`` times
that joint's peak over the parts not next to it (it alone would have crossed the thresholds the
rest of the window gives) *stands out*: a contact, a payload change or a start-up transient the
window should not have seen, which set the thresholds that high. It is recorded in
:attr:`standouts` (the thresholds are still learnt on the whole window: a floor that peaks at one
phase of the motion cannot be told from a fault by its size, and thresholds below it would raise
false alarms on every later pass).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from smc_pin.control.events import Detection
from smc_pin.dynamics.interface import Array

#: s a collision detection may last before it is taken for the floor of a model the warm-up did
#: not see (the default of ``relearn_after``): no contact of the kind detected lasts that long
RELEARN_AFTER = 2.0
#: parts a learning window is cut into to find a peak that stands out of the rest of it
SEGMENTS = 10


class ThresholdLearning:
    """The warm-up and the relearning (see the module); the state is the detector's."""

    n: int
    joint_names: list[str]
    warmup: tuple[float, float]
    #: s a relearning lasts (the warm-up's length unless given)
    relearn_window: float
    factor: float
    min_threshold: float
    decoupled: bool
    threshold: Array | None
    threshold_decoupled: Array | None
    given: Array | None
    relearnt: list[dict[str, Any]]
    standouts: list[dict[str, Any]]
    _peaks: Array
    _learning: tuple[float, float]
    _before: tuple[Array, Array | None] | None
    _fallback: Array | None
    _floor: Array
    _floor_w: Array
    _quiet_until: float
    _now: float
    active: Detection | None
    #: the onset of a sensor offset whose relearning waits for the collision open when it came
    #: to close, or None
    _deferred: float | None

    t0: float

    def _reset_thresholds(self) -> None:
        """Back to learning the floors over the warm-up from ``t0`` (or to the given
        thresholds), nothing learnt again."""
        self.threshold = None if self.given is None else self.given.copy()
        #: N·m per joint on the decoupled residual w (None: not used)
        self.threshold_decoupled = None
        #: each time the thresholds were learnt again (:meth:`relearn`): ``t`` and ``until``
        #: (s, the window), ``cause``, ``detection_t`` (its onset), the thresholds before
        #: (``threshold``, ``threshold_decoupled``; lists, None when unset) and, once learnt,
        #: on r after (``threshold_after``), with the joint raised most and by what factor
        #: (``raised_most``, ``raised_by``)
        self.relearnt = []
        #: the window the floors are learnt over (on the loop's clock)
        self._learning = (self.t0 + self.warmup[0], self.t0 + self.warmup[1])
        self._before = None  # the thresholds before it
        self._fallback = None  # see threshold_in_force
        self._floor = np.zeros(self.n)
        self._floor_w = np.zeros(self.n)
        self._peaks = np.zeros((SEGMENTS, self.n))  # |r| per part of the learning window
        #: each learning window's part that stood out of the rest (see the module): a
        #: transient the window should not have seen
        self.standouts = []
        self._deferred = None

    def _relearn_deferred(self, t: float) -> None:
        """The relearning an offset asked for while a collision was open (:meth:`relearn`),
        from ``t``, now that it closed."""
        if self._deferred is not None:
            self.relearn(t, "offset", self._deferred)

    @property
    def threshold_in_force(self) -> Array | None:
        """The thresholds on r; while they are learnt again after a released lock, the ones
        before the lock (``never_below``: the healthy floor, which the release has not moved;
        a lock meanwhile is still told by its torque); else None while they are learnt (after
        an offset or a persistent detection the floor itself moved)."""
        if self.threshold is not None:
            return self.threshold
        return self._fallback

    def thresholds_before(self, cause: str) -> tuple[Array, Array | None] | None:
        """The (r, w) thresholds in force when the last relearning of ``cause`` began (None
        when there was none)."""
        e = next((e for e in reversed(self.relearnt) if e["cause"] == cause), None)
        if e is None:
            return None
        th_w = e["threshold_decoupled"]
        return np.asarray(e["threshold"]), None if th_w is None else np.asarray(th_w)

    def _learn(self, t: float, r: Array, w: Array | None, allowed: Array | None = None) -> None:
        """The warm-up (or a window of its length after a persistent detection): the floors of
        r (and w) per joint, the thresholds set at its end (after a persistent detection, never
        below what they were). ``allowed``: r less what a reversal's dry friction may leave
        (the stiction allowance's), which the check for a part that stands out reads."""
        start, end = self._learning
        if t >= start:
            a = np.abs(r)
            np.maximum(self._floor, a, out=self._floor)
            if w is not None and self.decoupled:
                np.maximum(self._floor_w, np.abs(w), out=self._floor_w)
            part = self._peaks[min(int((t - start) * SEGMENTS / (end - start)), SEGMENTS - 1)]
            np.maximum(part, a if allowed is None else np.abs(allowed), out=part)
        if t < end:
            return
        threshold = np.maximum(self.factor * self._floor, self.min_threshold)
        th_w = (
            np.maximum(self.factor * self._floor_w, self.min_threshold)
            if self.decoupled and self._floor_w.any() else None
        )  # fmt: skip
        if self._before is not None:
            before, before_w = self._before
            np.maximum(threshold, before, out=threshold)
            if th_w is not None and before_w is not None:
                np.maximum(th_w, before_w, out=th_w)
            self._before = None
            raised = np.divide(threshold, before, out=np.ones(self.n), where=before > 0)
            j = int(np.argmax(raised))
            self.relearnt[-1].update(
                threshold_after=threshold.tolist(),
                raised_most=self.joint_names[j],
                raised_by=float(raised[j]),
            )
        self.threshold, self.threshold_decoupled = threshold, th_w
        self._check_window(start, end, threshold)

    def _check_window(self, start: float, end: float, threshold: Array) -> None:
        """The part of the window just learnt over that stands out most (see the module),
        recorded in :attr:`standouts`: ``window`` (s), ``t`` (its parts, s: with those next to
        it above the same bar), ``joint``, their ``peak`` and the ``rest``'s (N·m: the parts
        not next to the one that stood out most), their ``ratio``, the ``threshold`` learnt and
        the one the ``rest`` gives (``threshold_rest``)."""
        peaks = self._peaks  # (zeroed where a window starts: reset, relearn)
        worst: tuple[float, int, int, float] | None = None  # (ratio, part, joint, rest)
        for i in range(SEGMENTS):
            rest = np.delete(peaks, range(max(0, i - 1), min(SEGMENTS, i + 2)), axis=0).max(0)
            over = (peaks[i] > self.factor * rest) & (peaks[i] >= self.min_threshold)
            for k in np.flatnonzero(over).tolist():
                ratio = float(peaks[i, k] / rest[k]) if rest[k] > 0 else math.inf
                if worst is None or ratio > worst[0]:
                    worst = (ratio, i, k, float(rest[k]))
        if worst is None:
            return
        ratio, i, j, rest_j = worst
        # the parts around it above the same bar: one transient over several parts
        first, last = i, i
        while first > 0 and peaks[first - 1, j] > self.factor * rest_j:
            first -= 1
        while last < SEGMENTS - 1 and peaks[last + 1, j] > self.factor * rest_j:
            last += 1
        peak = float(peaks[first : last + 1, j].max())
        part = (end - start) / SEGMENTS
        self.standouts.append({
            "window": [start, end], "t": [start + first * part, start + (last + 1) * part],
            "joint": self.joint_names[j], "peak": peak, "rest": rest_j,
            "ratio": peak / rest_j if rest_j > 0 else ratio, "threshold": float(threshold[j]),
            "threshold_rest": max(self.factor * rest_j, self.min_threshold),
        })  # fmt: skip

    def _relearn(self, t: float, d: Detection) -> None:
        """After the collision detection ``d`` closed at ``t``, open ``relearn_after`` s (no
        transient, but a floor the warm-up did not see)."""
        self._quiet_until = t
        self.relearn(t, "persistent", d.t)

    def relearn(
        self, t: float, cause: str, since: float,
        never_below: tuple[Array, Array | None] | None = None,
    ) -> None:  # fmt: skip
        """Learn the floors again from ``t``, over a warm-up's length, the thresholds never
        below what they are (nothing is detected meanwhile; learnt thresholds only, and not
        while they are being learnt). ``cause`` (``persistent``: a collision detection that
        did not clear; ``offset``: a sensor's lasting offset taken as measured, the model now
        at a posture off by it; ``locked``: a joint locked; ``released``: a locked joint moving
        again) and ``since`` (s, its onset) are recorded in :attr:`relearnt`. ``never_below``:
        the (r, w) thresholds the new ones may not go under instead of the present ones (a
        released lock: those before it); with it, a learning in progress starts again. An
        ``offset`` while a collision detection is open waits for it to close (a contact's
        detection is not cut short, nor its identified torque; the open detection was opened
        before the offset, which withdrew those it made)."""
        if self.given is not None:
            return
        if self.threshold is None and (never_below is None or self._before is None):
            return
        active = self.active
        if cause == "offset" and active is not None and active.kind == "collision":
            self._deferred = since
            return
        self._deferred = None
        if active is not None:  # open on the floor that moved: ended now
            active.end_t = self._now
            self.active = None
        # those in force until now (a learning in progress: the ones it started from)
        if self.threshold is not None:
            in_force = (self.threshold, self.threshold_decoupled)
        else:
            assert self._before is not None
            in_force = self._before
            self.relearnt[-1]["interrupted"] = t  # started again before it set them
        self._before = in_force if never_below is None else never_below
        self._fallback = None if never_below is None else never_below[0]
        threshold, th_w = in_force
        span = self.relearn_window
        self._learning = (t, t + span)
        self.relearnt.append({
            "t": t, "until": t + span, "cause": cause, "detection_t": since,
            "threshold": threshold.tolist(),
            "threshold_decoupled": None if th_w is None else th_w.tolist(),
        })  # fmt: skip
        if never_below is not None:
            self.relearnt[-1]["never_below"] = never_below[0].tolist()
        self.threshold = self.threshold_decoupled = None
        self._floor, self._floor_w = np.zeros(self.n), np.zeros(self.n)
        self._peaks = np.zeros((SEGMENTS, self.n))
