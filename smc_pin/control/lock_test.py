"""A locked joint (a brake, a jammed gear: an actuator fault) from the measurement alone: a test
of the arm, not of the sensor, a base of
:class:`~smc_pin.control.measurement_check.MeasurementCheck`.

A joint whose value stays within a quarter of ``lock_distance`` of where it stopped (not bit
for bit: the encoder's noise goes on) while its reference moves ``lock_distance`` away from
there is **still**, a locked joint if the residual says a torque holds it (the caller's test,
then :meth:`~LockTest.lock`). It is tested every ``lock_every`` samples and reported in
``still`` (the joint's measurement is good: it is not ridden through). A locked joint that
moves a quarter of ``lock_distance`` from where it stopped (tested every sample: no torque is
asked of it, so only a release moves it: a brake let go, a jam cleared) is **unlocked**.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from smc_pin.dynamics.interface import Array

Mask = npt.NDArray[np.bool_]

#: rad, the default of ``lock_distance``: a joint this far behind its reference, still
LOCK_DISTANCE = 4e-3
#: s a joint must have stayed still to be locked: longer than a lagging joint dwells at its own
#: reversal while its reference moves on (2 sqrt(2 · band / acceleration): 50-75 ms for the
#: shipped references with a quarter of lock_distance as the band)
LOCK_STILL = 0.15
#: s after a lock during which no other joint is taken for locked: the lock's jolt may stall
#: the rest of the arm for a moment (its joints saturated, still while their references move)
LOCK_SETTLE = 1.0


class LockTest:
    """The lock test's state (see the module): ``stopped_at`` and ``stopped_t``, where and since
    when each joint has stayed still, ``locked``, the joints taken for locked; after a step,
    ``still`` and ``unlocked`` (or None). ``frozen``, the joints whose sensor is frozen (not
    tested), is the subclass's."""

    n: int
    frozen: Mask
    start: float

    def _init_lock_test(self, lock_distance: float | None, lock_every: int) -> None:
        if lock_distance is not None and not lock_distance > 0:
            raise ValueError(f"lock_distance must be positive (or None), got {lock_distance}")
        if lock_every < 1:
            raise ValueError(f"lock_every must be at least 1, got {lock_every}")
        self.lock_distance = lock_distance
        self._lock_band = lock_distance / 4 if lock_distance is not None else 0.0
        self.lock_every = int(lock_every)

    def _reset_lock_test(self, q: Array, y: Array) -> None:
        """Every joint stopped at ``q`` now (at the reset), its reference at ``y``."""
        # where each joint stopped (last moved by a quarter of lock_distance), when, and where
        # its reference was then
        self.stopped_at = np.array(q, dtype=np.float64)
        self.stopped_t = np.zeros(self.n)
        self._stopped_y = np.array(y, dtype=np.float64)
        self.locked: Mask = np.zeros(self.n, dtype=bool)
        self._any_locked = False
        self.still: Mask | None = None
        self.unlocked: Mask | None = None
        self._until_lock_test = self.lock_every
        self._no_lock_until = -math.inf

    def _lock_tests(self, t: float, q: Array, y: Array) -> None:
        """A sample's tests: the locked joints' release at every sample, a lock every
        ``lock_every`` once armed (from ``start``)."""
        if self._any_locked:
            self._unlock_step(t, q, y)
        self._until_lock_test -= 1
        if self._until_lock_test <= 0:
            self._until_lock_test = self.lock_every
            if t >= self.start and self.lock_distance is not None:
                self._lock_step(t, q, y)

    def _lock_step(self, t: float, q: Array, y: Array) -> None:
        """The joints that moved are where they stopped now; those that have stayed
        ``LOCK_STILL`` s while their reference moved ``lock_distance`` away (from its value
        then, and from the joint) are ``still`` (a frozen one is the sensor's, not a lock; none
        within ``LOCK_SETTLE`` of a lock)."""
        moved = abs(q - self.stopped_at) > self._lock_band
        # (the tests of a few joints as lists: numpy's reductions cost more than the work)
        if True in moved.tolist():
            self._stop_at(moved, t, q, y)
        if t < self._no_lock_until:
            return
        # still long enough (a joint that moved has stopped_t = t: not one); the common test
        # ends here, the rest only for such a joint
        long = (t - self.stopped_t) >= LOCK_STILL
        if True not in long.tolist():
            return
        distance = self.lock_distance if self.lock_distance is not None else math.inf
        away = (np.abs(y - self._stopped_y) >= distance) & (np.abs(y - self.stopped_at) >= distance)
        new = away & long & ~self.locked & ~self.frozen
        if new.any():
            self.still = new

    def lock(self, joints: Mask, t: float, q: Array) -> None:
        """Take ``joints`` (found ``still``) as locked from ``t`` on, where ``q`` has them now:
        not tested again, and no other joint taken for locked for ``LOCK_SETTLE`` s. (Where a
        joint last moved by the band is up to a band from where it stopped: a release is
        measured from where it is held, or its noise would soon "release" it.)"""
        np.putmask(self.stopped_at, joints, q)
        self.locked = self.locked | joints
        self._any_locked = True
        self._no_lock_until = t + LOCK_SETTLE

    def _unlock_step(self, t: float, q: Array, y: Array) -> None:
        """The locked joints that moved from where they stopped: ``unlocked``, no longer locked,
        stopped where they are now (a joint moving again is tested for a lock again)."""
        moved = self.locked & (np.abs(q - self.stopped_at) > self._lock_band)
        if not moved.any():
            return
        self.unlocked = moved
        self.locked = self.locked & ~moved
        self._any_locked = bool(self.locked.any())
        self._stop_at(moved, t, q, y)

    def _stop_at(self, joints: Mask, t: float, q: Array, y: Array) -> None:
        """``joints`` stopped now, where they are, their reference at ``y`` (in place: the
        arrays are the check's own)."""
        np.putmask(self.stopped_at, joints, q)
        np.putmask(self._stopped_y, joints, y)
        np.putmask(self.stopped_t, joints, t)
