"""What a real robot's loop gives the controller side, handled: array-likes, scheduling jitter, a
repeated or late call, non-finite measurements. A mixin of
:class:`~smc_pin.control.ObserverController` over :class:`~smc_pin.control.loop_state.LoopState`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from smc_pin.control.detection import Detection
from smc_pin.control.reactions import Reactions
from smc_pin.dynamics.interface import Array


def _finite(x: Array) -> bool:
    return math.isfinite(x.dot(x))


class LoopContract(Reactions):
    """Off-schedule calls and bad measurements (see :meth:`ObserverController.update`)."""

    __slots__ = ()

    # -- the loop's contract: off-schedule calls, bad measurements ----------------------------
    def _as_joints(self, x: Sequence[float] | Array, what: str) -> Array:
        """``x`` as n float64 values, or a ValueError that names the joints expected."""
        try:
            arr = np.asarray(x, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"update: {what} is not an array of numbers ({exc})") from None
        if arr.shape != self._shape:
            names = ", ".join(self.controller.model.joint_names)
            raise ValueError(
                f"update: {what} has shape {arr.shape}, expected {self.n} values, one per joint "
                f"({names})"
            )
        return arr

    def _off_schedule(self, t: float) -> int:
        """The sample a call at ``t`` is: −1 for the last one again, else k after bridging the
        samples missed since the last call (counted in ``missed_samples``)."""
        if math.isnan(self.t0):
            raise ValueError("ObserverController.update before reset(q0): the state is not set")
        T = self.period
        j = round((t - self.t0) / T)
        if abs(t - (self.t0 + j * T)) > self._t_tol:
            self._refuse(t, "it is between two samples")
        if j == self.k - 1:
            self.repeated_samples += 1
            return -1
        if j < self.k:
            self._refuse(t, "it is before the last sample")
        missed = j - self.k
        if missed > self.max_missed_samples:
            self._refuse(
                t, f"{missed} samples were missed, more than max_missed_samples = "
                f"{self.max_missed_samples} (reset at the robot's state to go on)",
            )  # fmt: skip
        for _ in range(missed):
            self._predict()
        self.missed_samples += missed
        return self.k

    def _predict(self) -> None:
        """One sample without a measurement: the observer propagates with the torque held
        (its own x̂1 as the measurement, so it integrates its model); the identification
        restarts at the next measured sample."""
        self._propagate(self.observer.q_hat)

    def _propagate(self, q_used: Array) -> None:
        """The observer's step on ``q_used`` with the torque held; the identifier, the residual
        and the velocity filter skip the sample."""
        observer, T = self.observer, self.period
        p_obs = self.observer_feedback.value
        observer.step(q_used, self._applied_prev, T, p_obs[0], p_obs[1:])
        if self.identifier is not None:
            self.identifier.skip()
        if self.residual is not None:
            self.residual.skip()
        self._previous = None
        self._dt_velocity += T
        self._dq_hat_prev = observer.x_hat[1]
        self.k += 1

    def _ride_through(self, t: float, q: Array) -> Array:
        """A non-finite measurement: a sensor fault. The observer predicts through it (the good
        joints still measured), the torque is held; after ``max_bad_samples`` in a row the
        ``sensor`` reaction applies."""
        self.bad_samples += 1
        self._bad_run += 1
        if self._bad_run == 1:
            bad = np.flatnonzero(~np.isfinite(q))
            joint = int(bad[0]) if bad.size else None
            self._sensor_detection = self._detected(Detection(
                t=t, kind="sensor", joint=joint,
                joint_name=None if joint is None else self.controller.model.joint_names[joint],
                magnitude=1.0, details={"mode": "non-finite"},
            ))  # fmt: skip
        elif self._sensor_detection is not None:
            self._sensor_detection.magnitude = float(self._bad_run)
        q_used = np.where(np.isfinite(q), q, self.observer.q_hat)
        if self._bad_run == self.max_bad_samples + 1:
            self._react("sensor", q_used)
        if self.mode in ("compliant", "stop"):
            self.u, _ = self._reacted(q_used, self.u_cmd, self.feedback.value)
        self._propagate(q_used)
        return self.u

    def _end_bad_run(self, t: float) -> None:
        if self._sensor_detection is not None:
            self._sensor_detection.end_t = t
        self._sensor_detection = None
        self._bad_run = 0

    def _refuse(self, t: float, why: str) -> None:
        expected = self.t0 + self.k * self.period
        raise ValueError(
            f"update at t = {t:.9g} s, expected t = {expected:.9g} s (sample {self.k}, period "
            f"T = {self.period:g} s from t0 = {self.t0:g} s): {why}"
        )
