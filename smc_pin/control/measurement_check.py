"""A joint measurement that is frozen or jumps: a sensor fault the measurement itself shows.

A non-finite sample is one without doubt (:class:`~smc_pin.control.ObserverController` rides
through it). Two more a real encoder chain gives are finite:

- **frozen**: a joint's value repeats, bit for bit, while its reference travels more than
  ``freeze_distance`` rad (a stalled bus, a driver that resends its last frame). An encoder
  at rest repeats legitimately, and a coarse one repeats between counts while it moves slowly:
  ``freeze_distance`` must exceed a few counts (the default 2e-3 rad is five counts of a 14-bit
  encoder, 3.8e-4 rad). Before the check is armed it reads each joint's smallest change, its
  encoder's count when the encoder is quantized, and from then on a repeat must outlast
  ``FREEZE_COUNTS`` (5) counts of travel where that is more than ``freeze_distance`` (a 12-bit
  encoder: 7.7 mrad). A joint frozen while its reference rests cannot be told from one at rest.
- **jumping**: a joint's value is more than ``jump`` rad from its own extrapolation, the last
  good value plus the last good rate (a glitch, a lost count burst, an offset). Between two
  samples that extrapolation errs by the acceleration times T² (1e-3 rad at 1000 rad/s² and
  1 kHz), far below ``jump``: a jump is the sensor, not the arm. The test needs no model and no
  observer (an observer's own error grows with a fault it does not model: an actuator's).

A step below ``jump`` (a few lost or spurious counts, a glitch of a sample) is not ridden
through, and its effect on the observer's velocity would open a collision detection on every
joint the residual couples it to (a 2 mrad step of the UR5's elbow: a 39 N·m residual,
collisions on its wrist). It is **stepped**: a joint's value more than its ``step_limit`` from
its extrapolation (a quarter of ``jump``, or ``STEP_COUNTS`` encoder counts when that is more)
and, at the next sample, as far back the other way or more (a step leaves the extrapolation's
rate off by it for one sample: +Δ then −Δ; a glitch of one sample +Δ, −2Δ). The arm cannot
make that pattern: a stop as a lock's or an impact's is one sample off the extrapolation, then
none (−vT, 0), and an acceleration of 1000 rad/s² is 1e-3 rad off it at 1 kHz. The caller
reports it, and keeps the detector from reading the transient as a collision.

A third test is of the arm, not of the sensor: a locked joint (:mod:`~smc_pin.control.lock_test`,
a base of the check).

A bad joint is ridden through as a non-finite one (the observer predicts it). A frozen joint is
released when its value changes, a jumping one when it has stayed away from its extrapolation
for ``max_jump_samples`` samples in a row (a lasting offset: the measurement is taken as it is,
the fault reported); the caller re-anchors the observer on a released joint (x̂1 = q).
"""

from __future__ import annotations

import math

import numpy as np

from smc_pin.control.lock_test import LOCK_DISTANCE, LockTest, Mask
from smc_pin.dynamics.interface import Array

__all__ = ["NON_FINITE", "Mask", "MeasurementCheck"]


#: the mode :meth:`MeasurementCheck.step` gives a sample that is not finite
NON_FINITE = "non-finite"
#: the encoder counts of the reference's travel a joint's repeated value must outlast to be
#: frozen, at least (its count read before the check is armed: the smallest change it made)
FREEZE_COUNTS = 5
#: a step's least size, as a share of ``jump`` (see the module)
STEP_SHARE = 0.25
#: |back| / |step| from which a step is a glitch of one sample (−2Δ) rather than an offset (−Δ)
GLITCH = 1.5
#: a step's least size in encoder counts (a quantized value's extrapolation errs by up to two
#: counts at a slow joint's reversal)
STEP_COUNTS = 3


class MeasurementCheck(LockTest):
    """Frozen and jumping joint measurements (see the module), per joint, sample by sample.

    State: the last value and the reference's travel since it changed, per joint, and when it
    last changed; which joints are frozen; for how many samples each has jumped. After
    :meth:`step`: ``released``, the joints whose fault ended at this sample (or None),
    ``offset``, those of them taken with a lasting offset (or None), ``onset``, when the
    bad joints' fault began (a freeze: its first repeated sample), ``repeating``, whether
    some joint's value repeats (a freeze found later reaches back to its first repeat), and
    ``still``, the joints found still at this sample as a locked joint is (or None; ``locked``:
    those taken for locked, ``stopped_at`` and ``stopped_t``: where and since when each joint
    has stayed still), and ``unlocked``, the locked joints that moved at this sample (or None:
    released, no longer ``locked``); ``changed``: whether any of ``released``, ``offset``,
    ``still`` and ``unlocked`` is set.
    """

    def __init__(
        self, n: int, *, freeze_distance: float | None = 2e-3, jump: float | None = 0.01,
        max_jump_samples: int = 10, start: float = 0.0,
        lock_distance: float | None = LOCK_DISTANCE,
        lock_every: int = 10,
    ) -> None:  # fmt: skip
        if freeze_distance is not None and not freeze_distance > 0:
            raise ValueError(f"freeze_distance must be positive (or None), got {freeze_distance}")
        if jump is not None and not jump > 0:
            raise ValueError(f"jump must be positive (or None), got {jump}")
        self.n = n
        self._init_lock_test(lock_distance, lock_every)
        self.freeze_distance = freeze_distance
        self.jump = jump
        self.max_jump_samples = int(max_jump_samples)
        #: s after the loop's start it is armed from (past the observer's own transient)
        self.arm_after = float(start)
        self._jump2 = jump * jump if jump is not None else math.inf
        self.reset(np.zeros(n), np.zeros(n))

    def reset(self, q: Array, y: Array, t0: float = 0.0) -> None:
        """Start over at the measurement ``q`` with the reference at ``y``, the loop starting
        at ``t0`` (s; armed from ``t0 + start``)."""
        self.start = float(t0) + self.arm_after  # s: armed from then on
        self._last = np.array(q, dtype=np.float64)
        self._y = np.array(y, dtype=np.float64)
        self._travel = np.zeros(self.n)
        self._since = np.zeros(self.n)  # s: each value's first repeat (while it repeats)
        self._repeats = np.zeros(self.n, dtype=np.int64)  # samples each value has repeated
        self.frozen: Mask = np.zeros(self.n, dtype=bool)
        self._jumps = np.zeros(self.n, dtype=np.int64)
        # the extrapolation: the last good value, its rate per sample, samples since it
        self._base = np.array(q, dtype=np.float64)
        self._rate = np.zeros(self.n)
        self._gap = np.ones(self.n)
        self._gapped = False  # some gap above one sample
        self.released: Mask | None = None
        self.offset: Mask | None = None
        #: whether the last step set ``released``, ``offset``, ``still`` or ``unlocked``
        self.changed = False
        self.onset = 0.0
        #: some joint's value repeating (bit for bit, the reference moving or not): a freeze may
        #: be found later, reaching back to its first repeat
        self.repeating = False
        self._jumping = False  # some joint jumping
        #: rad per joint: the smallest change of its value seen before the check is armed (an
        #: encoder's count, when it is quantized; inf for none), and the travel a repeat must
        #: outlast to be frozen from then on: ``freeze_distance``, or ``FREEZE_COUNTS`` counts
        #: when that is more (None before the check is armed)
        self.count = np.full(self.n, math.inf)
        self.freeze_limit: Array | None = None
        #: rad per joint: the least step (see the module), set when the check is armed (None
        #: before, and without a jump test)
        self.step_limit: Array | None = None
        #: the step found at this sample: (when it was made, its joints, its size per joint,
        #: which of them were a glitch: the value back at this sample)
        self.stepped: tuple[float, Mask, Array, Mask] | None = None
        self._step_pending: tuple[float, Mask, Array] | None = None  # a candidate, last sample
        # the common sample's bound on the squared distance from the extrapolation: a jump's,
        # and from arming the least step's
        self._quiet2 = self._jump2
        self._first = True  # no measurement taken yet (the reset's q is the caller's, not one)
        self._reset_lock_test(q, y)

    def suspects(self) -> Mask | None:
        """The joints whose value has repeated for two samples or more while the reference
        moved (not yet ``freeze_distance``): frozen, if something else says so too (the fault
        detector opening a detection meanwhile); None when there is none, and while a step's
        candidate waits for the next sample (a step's own effect on the residual opens a
        detection: a joint sitting on one count of a coarse encoder meanwhile is no freeze)."""
        if self.freeze_distance is None or not self._repeats.any():
            return None
        if self._step_pending is not None:
            return None
        suspect = (self._repeats >= 2) & (self._travel > 0.0) & ~self.frozen
        return suspect if suspect.any() else None

    def freeze(self, joints: Mask) -> None:
        """Take ``joints`` as frozen from now on (released when their value changes)."""
        self.frozen = self.frozen | joints
        self.repeating = True

    def skip(self) -> None:
        """A sample without a measurement (non-finite): the extrapolation one sample on."""
        self._gap = self._gap + 1.0
        self._gapped = True

    def step(self, t: float, q: Array, y: Array) -> tuple[Mask | None, str]:
        """The joints whose sample ``q`` at ``t`` is bad (None: all good) and why (``freeze``
        or ``jump``, of the first bad one), given the reference ``y`` at this sample. A ``q``
        that is not finite on some joint (NaN, an infinity, or so large that its square
        overflows) is ``non-finite`` (no mask: the caller tells the joints) and not taken: the
        state is left as it was, the last sample's ``released`` and the like included (the
        caller rides through it and calls :meth:`skip`)."""
        d = q - self._base  # the change since the last good value
        if self._gapped:
            e = d - self._rate * self._gap
        else:  # the common case: the last sample was good on every joint
            e = d - self._rate
        distance2 = e.dot(e)  # (the base and the rate are finite: a test of q's finiteness too)
        if not math.isfinite(distance2):
            return None, NON_FINITE
        if self.freeze_limit is None:  # (not armed yet: the encoder's count is read)
            self._read_count(t, d)
        if (
            self._until_lock_test > 1 and distance2 <= self._quiet2
            and not (self.changed or self._gapped or self.repeating or self._jumping
                     or self._any_locked or self._step_pending is not None)
            and 0.0 not in d.tolist()
        ):  # fmt: skip
            # the common sample: no lock test due, nothing reported at the last one, no joint
            # gapped, locked, repeating or jumping, every value changed and none near a jump
            # (what the full step below would find, in fewer operations)
            self._until_lock_test -= 1
            self._y, self._last, self._rate, self._base = y, q, d, q
            return None, ""
        self.stepped = None
        if self._step_pending is not None:
            e = self._step_back(e)
            distance2 = e.dot(e)
        result = self._full_step(t, q, y, d, e, distance2)
        if self.stepped is not None:  # a glitch's step, which the rate now carries, taken off
            _, _, size, glitch = self.stepped
            self._rate = np.where(glitch, self._rate + size, self._rate)
        elif self.step_limit is not None and distance2 > self._quiet2:
            self._step_candidate(t, e, result[0])  # (the limit is set when the check is armed)
        self.changed = not (
            self.released is None and self.offset is None and self.still is None
            and self.unlocked is None and self.stepped is None
        )  # fmt: skip
        return result

    def _read_count(self, t: float, d: Array) -> None:
        """Before the check is armed, each joint's smallest change (its encoder's count); at
        arming, the freeze limit it gives (a coarse encoder repeats between counts while its
        joint moves slowly: a 12-bit one's count is 1.5 mrad, and 2 mrad of reference travel
        took a slow joint's repeats at a reversal for a frozen sensor)."""
        if t < self.start:
            if self._first:  # (the change from the reset's q is no encoder's)
                self._first = False
                return
            change = abs(d)
            np.minimum(self.count, np.where(change > 0.0, change, math.inf), out=self.count)
            return
        base = self.freeze_distance if self.freeze_distance is not None else math.inf
        counts = np.where(np.isfinite(self.count), self.count, 0.0)
        self.freeze_limit = np.maximum(base, FREEZE_COUNTS * counts)
        if self.jump is not None:
            self.step_limit = np.maximum(STEP_SHARE * self.jump, STEP_COUNTS * counts)
            self._quiet2 = float(np.min(self.step_limit)) ** 2

    def _full_step(
        self, t: float, q: Array, y: Array, d: Array, e: Array, distance2: float
    ) -> tuple[Mask | None, str]:
        """:meth:`step` past the test of finiteness, ``d`` the change since the last good value,
        ``e`` the distance from the extrapolation, ``distance2`` its squared norm."""
        self.released = self.offset = self.still = self.unlocked = None
        y_prev, self._y = self._y, y
        self._lock_tests(t, q, y)
        armed = t >= self.start
        # every value changed (d has no zero: a list's test, cheaper than numpy's reduction on a
        # few joints) and none is near a jump
        repeats = (
            armed and self.freeze_distance is not None and (self.repeating or 0.0 in d.tolist())
        )
        near = armed and self.jump is not None and (self._jumping or distance2 > self._jump2)
        if not (repeats or near):
            if self._gapped:
                self._take(q, d, None)
            else:  # _take's common case, inline (the hot path)
                self._last, self._rate, self._base = q, d, q
            return None, ""
        bad: Mask | None = None
        mode = ""
        if repeats:
            bad = self._freeze_step(t, q == self._last, np.abs(y - y_prev))
            mode = "freeze" if bad is not None else ""
        if near:
            jumping = self._jump_step(np.abs(e))
            if jumping is not None:
                if bad is None:
                    bad, mode, self.onset = jumping, "jump", t
                else:
                    bad = bad | jumping
        self._take(q, d, bad)
        return bad, mode

    def _step_back(self, e: Array) -> Array:
        """The sample after a step's candidate (see the module): its joints back the other way
        by half its size or more are ``stepped`` (by twice or so: a glitch); returned, ``e``
        with their distance as the extrapolation without the step gives it (an offset's step
        carried once by the rate: e + Δ; a glitch's by the value and the rate: e + 2Δ), so
        that a glitch above half of ``jump`` (back by −2Δ) is no jump. Not across missed
        samples (the extrapolation over a gap carries the step once per sample: an offset
        looks as a glitch does): such a step is not told, as before this test."""
        assert self._step_pending is not None
        onset, joints, size = self._step_pending
        self._step_pending = None
        back = joints & ~self.frozen & ~self.locked & (e * size < 0.0)
        back &= np.abs(e) >= 0.5 * np.abs(size)
        if self._gapped:  # a sample missed since: its pattern is not a step's (not told)
            back &= self._gap == 1.0
        if not back.any():
            return e
        glitch = back & (np.abs(e) >= GLITCH * np.abs(size))
        self.stepped = (onset, back, size, glitch)
        return np.where(back, e + np.where(glitch, 2.0, 1.0) * size, e)

    def _step_candidate(self, t: float, e: Array, bad: Mask | None) -> None:
        """A joint off its extrapolation by more than its ``step_limit`` and no more than
        ``jump`` (a jump is the jump test's): a step, if the next sample comes back
        (:meth:`_step_back`; ``bad``: the joints frozen or jumping at this sample, not
        candidates, nor one back from a freeze, whose value moves at once)."""
        assert self.step_limit is not None and self.jump is not None
        good = ~self.frozen & ~self.locked
        if bad is not None:
            good &= ~bad
        if self.released is not None:
            good &= ~self.released
        away = np.abs(e)
        big = (away > self.step_limit) & (away <= self.jump) & good
        if big.any():
            self._step_pending = (t, big, e.copy())

    def _take(self, q: Array, d: Array, bad: Mask | None) -> None:
        """The good joints' values become the extrapolation's base (a released one keeps its
        rate from before the fault); the bad ones' gap grows."""
        self._last = q
        if bad is None and not self._gapped and self.released is None:
            self._rate, self._base = d, q
            return
        good = ~bad if bad is not None else np.ones(self.n, dtype=bool)
        measured = good if self.released is None else good & ~self.released
        self._rate = np.where(measured, d / self._gap, self._rate)
        self._base = np.where(good, q, self._base)
        self._gap = np.where(good, 1.0, self._gap + 1.0)
        self._gapped = bool((self._gap != 1.0).any())

    def _freeze_step(self, t: float, same: Mask, moved: Array) -> Mask | None:
        """The repeats, the reference's travel since, the frozen joints (returned, or None)."""
        new_run = same & (self._repeats == 0)
        if new_run.any():
            self._since[new_run] = t
        self._repeats = np.where(same, self._repeats + 1, 0)
        self._travel = np.where(same, self._travel + moved, 0.0)
        was = self.frozen
        distance = self.freeze_limit if self.freeze_limit is not None else math.inf
        self.frozen = same & (was | (self._travel > distance))
        ended = was & ~same
        if ended.any():
            self.released = ended
        self.repeating = bool(self._repeats.any())
        if not self.frozen.any():
            return None
        self.onset = float(np.min(self._since[self.frozen]))
        return self.frozen.copy()

    def _jump_step(self, away: Array) -> Mask | None:
        """The joints away from the prediction (returned, or None); a lasting one released
        as an offset."""
        if self.released is not None:
            away[self.released] = 0.0  # back from a freeze: re-anchored, not a jump
        away[self.frozen] = 0.0  # a frozen value drifts from the prediction: not a jump
        jumping = away > (self.jump if self.jump is not None else math.inf)
        self._jumps = np.where(jumping, self._jumps + 1, 0)
        lasting = self._jumps > self.max_jump_samples
        if lasting.any():  # an offset that stays: taken as it is
            self.offset = lasting
            self.released = lasting if self.released is None else self.released | lasting
            self._jumps[lasting] = 0
            jumping &= ~lasting
        self._jumping = bool(self._jumps.any())
        return jumping if jumping.any() else None
