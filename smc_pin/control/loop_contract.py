"""What a real robot's loop gives the controller side, handled: array-likes, scheduling jitter, a
repeated or late call, non-finite measurements. A mixin of
:class:`~smc_pin.control.ObserverController` over :class:`~smc_pin.control.loop_state.LoopState`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from smc_pin.control.detection import Detection
from smc_pin.control.measurement_check import NON_FINITE, Mask, MeasurementCheck
from smc_pin.control.reactions import Reactions
from smc_pin.dynamics.interface import Array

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

    def _propagate(self, q_used: Array) -> None:
        """The observer's step on ``q_used`` with the torque held; the identifier, the residual
        and the velocity filter skip the sample."""
        observer, T = self.observer, self.period
        p_obs = self.observer_feedback.value
        # told the torque r estimates, as on a measured sample: the model alone misses it
        u_obs = self._applied_prev + self.residual_torque if self.compensate_residual else (
            self._applied_prev)  # fmt: skip
        if self._history is not None:
            self._remember((observer.x_hat, observer.theta, q_used, u_obs, p_obs,
                            self.residual_torque))  # fmt: skip
        observer.step(q_used, u_obs, T, p_obs[0], p_obs[1:])
        if self._pinned is not None:
            self._pin_observer(q_used)
        if self.identifier is not None:
            self.identifier.skip()
        if self.residual is not None:
            self.residual.skip()
        self._previous = None
        self._dt_velocity += T
        self._dq_hat_prev = observer.x_hat[1]
        self.k += 1

    def _remember(self, entry: tuple[Array, Array, Array, Array, Array, Array]) -> None:
        """Keep a sample's observer step for a replay (:meth:`_replay_from`): a freeze is found
        late, and its replay starts at the sample before its first repeated value, so while no
        value repeats no replay can need more than this sample (the only one kept)."""
        history = self._history
        assert history is not None and self._measurement is not None
        if not self._measurement.repeating:  # the common sample: kept alone, outside the deque
            if history:
                history.clear()
            self._last_step = entry
            return
        if not history and self._last_step is not None:
            history.append(self._last_step)  # the sample before the first repeated value
        history.append(entry)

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
        if check.still is not None:
            self._lock(t, check, check.still)
        if check.unlocked is not None:
            self._unlock(t, q, y_r, check.unlocked)
        if check.released is not None:
            if check.offset is not None:  # a lasting offset: measured from now on, reacted to
                d = self._sensor_detection
                offset = float((q - self.observer.q_hat)[check.offset][0])
                if d is not None:
                    d.details["offset"] = d.magnitude = offset  # rad, identified
                self._react("sensor", q)
                if self.detector is not None:
                    # the model runs at a posture off by the offset: the residual's floor moves
                    self.detector.relearn(t + SENSOR_SETTLE, "offset", d.t if d else t)
            self.observer.x_hat[0, check.released] = q[check.released]
        if bad is None:
            return None
        self._measurement_mode = mode
        return np.where(bad, np.nan, q)

    def _lock(self, t: float, check: MeasurementCheck, still: Mask) -> None:
        """Joints ``still`` while their references move away: locked (an actuator fault) when
        the residual says a torque holds them (|r_j| above its threshold; a healthy joint
        lagging at its own reversal is still with no such torque). Each an ``actuator``
        detection of gain 0, dated now (``details``: where it stopped and since when), a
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
        check.lock(held, t)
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

    def _pin_observer(self, q: Array) -> None:
        """The observer's state on the locked joints where they are: x̂1 = q, x̂2 = 0. Its model
        has them free, moved by the torque r estimates; through the lag of r the lock's torque
        rang through every joint (measured, the UR5's elbow locked: r at 94–101 N·m rms on
        `shoulder_lift` and `elbow`, 23–61% of the samples saturated on two joints, as long
        as the lock lasted; pinned: 14 N·m, none)."""
        assert self._pinned is not None
        locked = ~np.isnan(self._pinned)
        x_hat = self.observer.x_hat
        x_hat[0, locked] = q[locked]
        x_hat[1, locked] = 0.0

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
        self.residual_torque = np.where(joints, 0.0, self.residual_torque)
        if self.residual is not None:
            self.residual.r = self.residual_torque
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

    def _replay_from(self, t: float, onset: float, bad: Array) -> None:
        """A fault found late (since ``onset``): the observer's steps since then replayed with
        the ``bad`` joints predicted instead of measured, and the residual as it was before."""
        history = self._history
        late = int(round((t - onset) / self.period))
        if history is None or not 0 < late < len(history):
            return
        observer, T = self.observer, self.period
        steps = list(history)[-late:]
        observer.x_hat, observer.theta = steps[0][0], steps[0][1]
        for _, _, q, u, p_obs, _ in steps:
            observer.step(np.where(bad, observer.x_hat[0], q), u, T, p_obs[0], p_obs[1:])
        self.residual_torque = history[-late - 1][5]  # the last one computed before the onset
        if self.residual is not None:
            self.residual.r = self.residual_torque

    def _withdraw_since(
        self, onset: float, cause: str = "a sensor fault", closed: bool = False,
        joint: int | None = None,
    ) -> None:  # fmt: skip
        """A detection the detector opened since a fault's onset (before the check could see
        the fault: a freeze takes ``freeze_distance`` of travel, a lock ``LOCK_STILL``) was the
        fault's effect: withdrawn from ``detections`` (its details say so). ``closed``: the
        collision and payload detections closed since then too (a lock's jolt, which the
        identifier's payload test would otherwise confirm later). ``joint``: the fault's (a
        lock's); an actuator fault classified on another joint, from that joint's own torque,
        is kept (withdrawn, a loss of gain that had made the other joint still was lost)."""
        if self.detector is None:
            return
        active = self.detector.active
        spared = (
            joint is not None and active is not None and active.kind == "actuator"
            and active.joint != joint
        )  # fmt: skip
        gone = [] if spared else [self.detector.withdraw_since(onset)]
        if closed:
            gone += self.detector.withdraw_pending_since(onset)
            gone += [d for d in self.detections
                     if d.t >= onset and d.kind in ("collision", "payload")]  # fmt: skip
        for d in gone:
            if d is not None and d in self.detections:
                self.detections.remove(d)
                d.details["withdrawn"] = cause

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
