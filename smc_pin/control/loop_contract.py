"""What a real robot's loop gives the controller side, handled: array-likes, scheduling jitter, a
repeated or late call, non-finite measurements. A mixin of
:class:`~smc_pin.control.ObserverController` over :class:`~smc_pin.control.loop_state.LoopState`
(the observer's steps without a measurement: :mod:`~smc_pin.control.prediction`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from smc_pin.control.detection import Detection
from smc_pin.control.measurement_check import NON_FINITE, Mask, MeasurementCheck
from smc_pin.control.prediction import Prediction
from smc_pin.dynamics.interface import Array

#: s after a measurement's step during which the fault detector opens nothing: the observer's
#: step at the stepped sample is replayed without it, but the controller acted on it (its
#: torque at that sample) and the identifier took it in
STEP_SETTLE = 0.05
#: s after a bad measurement run during which the fault detector opens nothing: the observer
#: re-anchors on the measurement and the residual settles (K_O = 150 1/s: 7 ms; Γ1 = 400)
SENSOR_SETTLE = 0.1
#: s after a lock's release before the thresholds are learnt again, no detection opening
#: meanwhile: the joint's torque, back, rings through the observer and the residual (learnt from
#: 0.1 s after it, the thresholds came out up to 75 times those before the lock on the Kinova,
#: 14 on the UR5; from 0.5 s, within 1.33 times on the UR5, the Panda and the Kinova)
RELEASE_SETTLE = 0.5
#: s a released locked joint's reference takes at least to blend back to its own
REJOIN = 1.0
#: rad/s: the blend's peak speed toward a reference far away (it takes longer then)
REJOIN_SPEED = 0.5
#: s after a bad measurement run during which the identifier and the residual skip their
#: samples: the observer's velocity re-converging on the measurement (5/Γ1 at Γ1 = 400: 12.5 ms)
REANCHOR = 0.02


def _finite(x: Array) -> bool:
    return math.isfinite(x.dot(x))


class LoopContract(Prediction):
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

    def _applied(self, applied_torque: Array, acting: Array) -> Array:
        """The torque a caller says acts over the period, a NaN or infinite joint's replaced by
        the one returned (a measured torque's glitch would poison the observer for good)."""
        if math.isfinite(applied_torque.dot(applied_torque)):
            return applied_torque
        self.bad_torque_samples += 1
        return np.where(np.isfinite(applied_torque), applied_torque, acting)

    def _off_schedule(self, t: float) -> int:
        """The sample a call at ``t`` is: −1 for the last one again, else k after bridging the
        samples missed since the last call (counted in ``missed_samples``)."""
        if math.isnan(self.t0):
            raise ValueError("ObserverController.update before reset(q0): the state is not set")
        if not math.isfinite(t):
            raise ValueError(f"update: t must be a finite time (s), got {t!r}")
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
        restarts at the next measured sample, and the measurement check's extrapolation runs one
        sample on (else the next measurement, a few samples' travel from the last, would be a
        jump: 5 missed samples at 2.5 rad/s are 0.0125 rad)."""
        if self._measurement is not None:
            self._measurement.skip()
        self._propagate(self.observer.q_hat)

    def _checked(self, t: float, q: Array, y_r: Array, bad: Mask | None, mode: str) -> Array | None:
        """After the measurement check's step on ``q`` gave ``bad`` and ``mode`` (``update``
        makes it): the measurement with its frozen or jumping joints made NaN (to ride
        through), or None when it is good (``y_r``: the reference at this sample), ``q`` itself
        when it is not finite (``_measurement_mode`` says which: the check tests that); a joint
        whose fault ended re-anchors the observer (x̂1 = q); a joint still or unlocked is acted
        on."""
        check = self._measurement
        assert check is not None
        if bad is None and mode == NON_FINITE:  # (the check's test of q's finiteness)
            self._measurement_mode = mode
            return q
        if check.stepped is not None:
            self._sensor_step(t, check.stepped)
        if check.still is not None:
            self._lock(t, q, check, check.still)
        if check.unlocked is not None:
            self._unlock(t, q, y_r, check.unlocked)
        if check.released is not None:
            if check.offset is not None:  # a lasting offset: measured from now on, reacted to
                d = self._sensor_detection
                offset = float((q - self.observer.q_hat)[check.offset][0])
                if d is not None:
                    d.details["offset"] = d.magnitude = offset  # rad, identified
                    d.details["mode"] = "offset"
                self._react("sensor", q)
                if self.detector is not None:
                    # the model runs at a posture off by the offset: the residual's floor moves
                    self.detector.relearn(t + SENSOR_SETTLE, "offset", d.t if d else t)
            self.observer.x_hat[0, check.released] = q[check.released]
        if bad is None:
            return None
        self._measurement_mode = mode
        return np.where(bad, np.nan, q)

    def _sensor_step(self, t: float, stepped: tuple[float, Mask, Array, Mask]) -> None:
        """A step of a joint's measurement below ``jump``, found at ``t``, one sample after it
        was made (the check's ``stepped``: when, its joints, its size, which were a glitch): a
        ``sensor`` detection of mode ``step`` (``glitch``: the value back at once) on its
        largest joint, its size (rad) the magnitude, ended at once; the observer's step at the
        stepped sample replayed without it (an offset: the observer shifted by it, as if it had
        always been there, the measurement taken as it is from then on; a glitch: that sample
        predicted), the residual as it was before it, a detection opened since withdrawn; after
        an offset the thresholds learnt again, as after a lasting jump's. No reaction: the
        measurement is good from the step on."""
        onset, joints, size, glitch = stepped
        j = int(np.argmax(np.where(joints, np.abs(size), 0.0)))
        self._withdraw_since(onset, "a sensor step")
        self._replay_step(np.where(joints & ~glitch, size, 0.0), glitch)
        self._detected(Detection(
            t=t, kind="sensor", joint=j, joint_name=self.controller.model.joint_names[j],
            magnitude=float(size[j]), end_t=t,
            details={"mode": "glitch" if glitch[j] else "step", "onset": onset},
        ))  # fmt: skip
        if self.detector is not None:
            self.detector.hold_off(t + STEP_SETTLE)
            if (joints & ~glitch).any():
                # an offset: the model runs at a posture off by it, the residual's floor moves
                # (a lasting jump's, below); measured, the Kinova's joint 3 off by 5 mrad: w's
                # floor on joint 4 over its threshold 0.75 s later
                self.detector.relearn(t + SENSOR_SETTLE, "offset", onset)

    def _lock(self, t: float, q: Array, check: MeasurementCheck, still: Mask) -> None:
        """Joints ``still`` while their references move away: locked (an actuator fault) when
        the residual says a torque holds them (|r_j| above its threshold; a healthy joint
        lagging at its own reversal is still with no such torque). Each an ``actuator``
        detection of gain 0, dated now (``details``: where it is held, its measurement now,
        and since when it stopped), a
        detection opened since it stopped withdrawn (the lock's torque), its reference held
        where it stopped (the controller no longer asks it to move, and the rest of the arm is
        controlled with it still), the thresholds learnt again."""
        # (while they are learnt again after a release, those before the lock)
        threshold = self.detector.threshold_in_force if self.detector is not None else None
        if threshold is None:  # no residual's floor to tell a lock's torque by (yet)
            return
        held = still & (np.abs(self.residual_torque) > threshold)
        if self.detector is not None and self.detector.refining(t):
            # a loss of gain being accommodated makes the joints beside it lag, still, and
            # their residuals cross (the Kinova's joint 5 beside joint 4 at 30%, with noise);
            # its own joint may be found locked (a lock read as a loss of gain at first)
            assert self.detector.active is not None
            held &= np.arange(self.n) == self.detector.active.joint
        if not held.any():
            return
        check.lock(held, t, q)
        names = self.controller.model.joint_names
        pinned = self._pinned if self._pinned is not None else np.full(self.n, np.nan)
        for j in np.flatnonzero(held):
            onset, at = float(check.stopped_t[j]), float(check.stopped_at[j])
            # it stopped since the lock test before the one that found it still
            self._withdraw_since(
                onset - check.lock_every * self.period, "a locked joint", True, int(j)
            )
            self._detected(Detection(
                t=t, kind="actuator", joint=int(j), joint_name=names[j], magnitude=0.0,
                details={"locked": True, "position": at, "onset": onset},
            ))  # fmt: skip
            pinned[j] = at
        # a joint locked again while it blends back after a release: held, no longer blended
        self._rejoin = [entry for entry in self._rejoin if not held[entry[0]]]
        if self.detector is not None:
            self.detector.hold_off(t + SENSOR_SETTLE)
            self.detector.relearn(t + SENSOR_SETTLE, "locked", float(check.stopped_t[held][0]))
        self._pinned, self._special = pinned, True
        self._identifier_rows()  # its lock's torque is no payload or disturbance
        self._react("actuator", self.observer.q_hat)

    def _unlock(self, t: float, q: Array, y_r: Array, joints: Mask) -> None:
        """Locked joints that moved again (released): controlled again, their reference blended
        from where they are to their own over ``REJOIN`` s at least (longer for a reference
        far away: ``REJOIN_SPEED``), the identifier given their torque balance back, their lock's
        detection ended (``details["released"]``), and the thresholds learnt again, never below
        those before the lock (the lock's torque had raised them)."""
        pinned = self._pinned
        if pinned is None:
            return
        for j in np.flatnonzero(joints):
            pinned[j] = np.nan
            gap = abs(float(y_r[j] - q[j]))
            span = max(REJOIN, 1.875 * gap / REJOIN_SPEED)  # 1.875: the quintic's peak slope
            self._rejoin.append((int(j), t, span, float(q[j])))
            for d in reversed(self.detections):
                if d.joint == j and d.details.get("locked") and "released" not in d.details:
                    d.end_t = t
                    d.details["released"] = t
                    break
        # the lock's torque is gone with it: the residual restarts from zero on those joints
        # (rejected, its lag would push the joint with the lock's torque once more)
        self._set_residual(np.where(joints, 0.0, self.residual_torque))
        self._identifier_rows()
        if self.detector is not None:
            self.detector.hold_off(t + RELEASE_SETTLE)
            self.detector.relearn(
                t + RELEASE_SETTLE,
                "released",
                t,
                never_below=self.detector.thresholds_before("locked"),
            )

    def _ride_through(self, t: float, q: Array, mode: str = NON_FINITE) -> Array:
        """A bad measurement (non-finite, or NaN where a joint is frozen or jumps): a sensor
        fault. The observer predicts the bad joints (the good ones still measured), the torque
        is held; after ``max_bad_samples`` in a row the ``sensor`` reaction applies, and the
        controller acts on the prediction (a lasting fault is not flown on one torque)."""
        self.bad_samples += 1
        self._bad_run += 1
        if mode == NON_FINITE and self._measurement is not None:
            self._measurement.skip()  # (the check did not see this sample)
        if self._bad_run == 1:
            onset = self._onset(t, mode)
            if mode != NON_FINITE:
                self._withdraw_since(onset)
                self._replay_from(t, onset, ~np.isfinite(q))
            bad = np.flatnonzero(~np.isfinite(q))
            joint = int(bad[0]) if bad.size else None
            self._sensor_detection = self._detected(Detection(
                t=t, kind="sensor", joint=joint,
                joint_name=None if joint is None else self.controller.model.joint_names[joint],
                magnitude=1.0, details={"mode": mode, "onset": onset},
            ))  # fmt: skip
        elif self._sensor_detection is not None:
            self._sensor_detection.magnitude = float(self._bad_run)
        q_used = np.where(np.isfinite(q), q, self.observer.q_hat)
        if self._bad_run == self.max_bad_samples + 1:
            self._react("sensor", q_used)
        if self._bad_run == self._max_blind_samples + 1 and not self.stopped:
            # blind too long: a prediction does not hold a light joint for seconds (measured: a
            # Panda wrist frozen for good spun off by 126 rad); the run ends with zero torque
            self._applied_reaction("sensor", "stop")
            self.mode, self._special, self.stopped = "stop", True, True
            if self._sensor_detection is not None:
                self._sensor_detection.details["stopped"] = t
        if self.mode in ("compliant", "stop"):
            self.u, _ = self._reacted(q_used, self.u_cmd, self.feedback.value,
                                      self.observer.x_hat[1])  # fmt: skip
        elif self._bad_run > self.max_bad_samples:
            self._control_on_prediction(q_used)
        self._propagate(q_used)
        return self.u

    def _control_on_prediction(self, q_used: Array) -> None:
        """The controller's step on the observer's prediction of the bad joints (x̂2 as the
        velocity), toward the held posture under ``hold``; the identification waits."""
        # the residual as it was before the fault (restored at its onset)
        y, dy, ddy = self.reference_at(self.k)
        self.u_cmd, self.u, self._applied_prev = self._command(
            q_used, self.observer.x_hat[1], y, dy, ddy, self.feedback.value, self.residual_torque
        )

    def _onset(self, t: float, mode: str) -> float:
        """When the bad run's fault began: a freeze before it was seen."""
        return self._measurement.onset if mode == "freeze" and self._measurement else t

    def _end_bad_run(self, t: float) -> None:
        if self._sensor_detection is not None:
            self._sensor_detection.end_t = t
        self._sensor_detection = None
        self._bad_run = 0
        # the observer re-anchors: the identification waits, the detector longer (the residual
        # settles)
        self._settle_k = self.k + max(1, round(REANCHOR / self.period))
        if self.detector is not None:
            self.detector.hold_off(t + SENSOR_SETTLE)

    def _refuse(self, t: float, why: str) -> None:
        expected = self.t0 + self.k * self.period
        raise ValueError(
            f"update at t = {t:.9g} s, expected t = {expected:.9g} s (sample {self.k}, period "
            f"T = {self.period:g} s from t0 = {self.t0:g} s): {why}"
        )
