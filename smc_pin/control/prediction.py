"""The observer's steps without a measurement: a sample propagated on a prediction with the
torque held, the last steps remembered, and a fault found late undone (the observer's steps since
its onset replayed, the detections it opened withdrawn). A mixin of
:class:`~smc_pin.control.ObserverController` under
:class:`~smc_pin.control.loop_contract.LoopContract`, which calls it.
"""

from __future__ import annotations

import numpy as np

from smc_pin.control.measurement_check import Mask
from smc_pin.control.reactions import Reactions
from smc_pin.dynamics.interface import Array


class Prediction(Reactions):
    """The observer propagated, remembered and replayed."""

    __slots__ = ()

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
        self._set_residual(history[-late - 1][5])  # the last one computed before the onset

    def _replay_step(self, shift: Array, predicted: Mask) -> None:
        """The observer's step of the last sample again, from its state before it shifted by
        ``shift`` (rad per joint) and with the ``predicted`` joints' measurement its own
        prediction; the residual back to its value before that sample."""
        history = self._history
        entry = history[-1] if history else self._last_step
        if entry is None:
            return
        x_hat, theta, q, u, p_obs, r = entry
        x_hat = x_hat.copy()
        x_hat[0] += shift
        q_used = np.where(predicted, x_hat[0], q)
        observer = self.observer
        observer.x_hat, observer.theta = x_hat, theta
        observer.step(q_used, u, self.period, p_obs[0], p_obs[1:])
        if self._pinned is not None:
            self._pin_observer(q_used)
        self._set_residual(r)

    def _set_residual(self, r: Array) -> None:
        """The residual's torque r (N·m per joint) as the controller and the residual hold it."""
        self.residual_torque = r
        if self.residual is not None:
            self.residual.r = r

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
                if d.details.get("accommodated"):
                    # its accommodation taken back (a lock's torque, read first as a loss of
                    # gain, had left ĝ 0.12 on the UR5's elbow, hidden while the joint was held
                    # at zero torque, and drove it 8× too hard once released)
                    self._restore_gain(d)
