"""How a sample's identification runs, one path chosen at construction: eq. (32) on the
observer's x̂2 (the paper), eq. (32) on another velocity paired with the previous sample, the
momentum identifier and residual before the control, or the observer fed a self-adapting
controller's estimate. A mixin of :class:`~smc_pin.control.ObserverController` over
:class:`~smc_pin.control.loop_state.LoopState`.
"""

from __future__ import annotations

from collections.abc import Callable

from smc_pin.control.base import Identifier
from smc_pin.control.reactions import Reactions
from smc_pin.dynamics.interface import Array

#: s before a collision's detection whose fed estimate is restored and held while it lasts (the
#: detection's delay: the identifier has taken part of the contact since its onset)
HOLD_LOOKBACK = 0.03
#: s of fed estimates kept: a detection opened as a payload change may become a collision this
#: late (``PAYLOAD_CONFIRM`` of the detector), and the estimate from before its opening is held
HOLD_HISTORY = 0.6
#: s: a hold starting this soon after its detection opened restores the estimate from before the
#: opening; later (r crossed long after the decoupled residual did), from ``HOLD_LOOKBACK``
#: before now (an estimate that old has missed how the disturbance moved since)
RESTORE_SPAN = 0.15
#: s a collision's hold lasts at most: a contact that lasts is a push the identifier may take,
#: and a payload change taken for a collision must not stay unidentified
HOLD_MAX = 0.3


class IdentificationPaths(Reactions):
    """The identification of one sample."""

    __slots__ = ()

    # -- the identification paths (one chosen at construction: _choose_path) -----------------
    def _choose_path(self) -> Callable[[Array, Array, Array, Array, int], None]:
        """What runs after the observer's step: eq. (32) on x̂2 (the paper), eq. (32) on another
        velocity (paired with the previous sample), the observer fed a self-adapting controller's
        estimate, or nothing (the momentum identifier ran before the control)."""
        if self.identifier is None:
            return self._feed_own_estimate
        if self._momentum:
            return self._after_momentum
        if self._from_observer and (self.consistent or not self._residual_after):
            return self._eq32_on_observer
        if self._residual_after:
            raise ValueError(
                "a residual on eq. (32)'s regression (TorqueBalance) needs the observer's "
                "velocity and the consistent pairing"
            )
        return self._eq32_on_previous

    def _before_control(self, t: float, q: Array, v_c: Array) -> Array:
        """The momentum path, from sample k's velocity and u[k−1] (known before u[k]): the
        momentum identifier's step and the residual r; returns r."""
        identifier, u_prev = self.identifier, self._applied_prev  # held over [t_{k−1}, t_k]
        if self.k < self._settle_k:  # after a bad measurement run: the observer re-anchoring
            if identifier is not None:
                identifier.skip()
            if self.residual is not None:
                self.residual.skip()
            return self.residual_torque
        if self._momentum:
            assert identifier is not None
            self._accept(identifier.step(q, v_c, None, u_prev), identifier)
        if self.residual is None:
            return self.residual_torque
        return self._residual_sample(t, q, v_c, u_prev)

    def _residual_sample(
        self, t: float, q: Array, v: Array, u: Array, friction_velocity: Array | None = None
    ) -> Array:
        """The residual r of the sample (``u`` the torque its regression pairs; its friction
        taken at ``friction_velocity`` when given), the detector's step on it and the hold of
        the estimate; returns r."""
        assert self.residual is not None
        # what the identifier's estimate leaves unexplained (beside a self-adapting controller
        # too: measured against its own estimate, the residual and the adaptation integrate the
        # same error and drift apart)
        p_res = (
            self.feedback.value if self.identifier is not None or not self._adaptive
            else self.p_hat
        )  # fmt: skip
        self.residual_torque = r = self.residual.step(q, v, u, p_res, friction_velocity)
        if self.detector is not None:
            kept = self.detector.torques
            if kept is not None:  # what an actuator's gain is fitted on from its onset, at the
                # sample's time on the schedule (the gains in force: never changed in place)
                kept.append((self.t0 + self.k * self.period, r, u, self._gain))
            seen, allowed = r, None
            if self._stiction is not None:
                # what a reversal's dry friction may leave is no fault, once the thresholds are
                # set (they are learnt on the residual itself, its floor at reversals included)
                allowed = self._stiction.step(v, r)
                if self.detector.armed:
                    seen = allowed
            new = self._detect(t, q, seen, u, p_res, allowed)
            if self._fed_before is not None:
                if new is not None and self._fed_before:
                    # isolated on r against the estimate from before the fault's onset (what a
                    # collision's hold restores), not on what the identifier took of it since
                    self.detector.anchor_estimate(self._fed_at(self._looked_back(t, new.t))[1])
                self._hold_estimate(t)
        return r

    def _hold_estimate(self, t: float) -> None:
        """While a collision detection lasts (``HOLD_MAX`` s at most, from its joint's residual
        crossing), the fed estimate is held, at its value ``HOLD_LOOKBACK`` s before the
        detection opened, or before now when that crossing came more than ``RESTORE_SPAN`` s
        after the opening (what the identifier has taken of the contact since its onset is not
        fed; a detection opened as a payload change and found a collision later is held from
        before its opening too). The hold spans the detection's refractory: a contact's tail
        that clears and re-opens it is one hold, not a release in between (the estimate fed
        meanwhile would take the contact in, and be restored later)."""
        assert self.detector is not None and self._fed_before is not None
        active = self.detector.active
        if active is None and not self._held:  # the common sample: nothing held or to hold
            self._held_until = -1
            return
        # from r's crossing (the restore reaches back before the opening): an actuator's loss
        # opened by the decoupled residual is classified when r crosses, and is not held
        held = active is not None and active.kind == "collision" and self.detector.isolated
        if self._held and self.detector.settling:
            held = True  # through the refractory: the contact's tail may re-open the detection
        if held and not self._held:
            assert active is not None
            if self._held_until >= 0:  # held for HOLD_MAX already: the identifier takes it
                return
            self._held_until = self.k + max(1, int(round(HOLD_MAX / self.period)))
            self._restore_fed(self._looked_back(t, active.t if t - active.t <= RESTORE_SPAN else t))
        elif held and self.k >= self._held_until:
            held = False
        elif not held:
            self._held_until = -1
        self._held = held

    def _looked_back(self, t: float, opened: float) -> int:
        """The sample ``HOLD_LOOKBACK`` s before ``opened`` (s), sample k being at ``t``: the
        estimate from before a fault's onset (its detection's delay)."""
        return self.k - int(round((t - opened + HOLD_LOOKBACK) / self.period))

    def _fed_at(self, since: int) -> tuple[int, Array, Array]:
        """The newest kept (sample, fed estimate, observer's) at or before sample ``since``,
        else the oldest kept (there is one)."""
        assert self._fed_before
        for entry in reversed(self._fed_before):
            if entry[0] <= since:
                return entry
        return self._fed_before[0]

    def _restore_fed(self, since: int) -> None:
        """The fed estimates back to what they were at sample ``since`` (the newest kept entry
        at or before it, else the oldest kept)."""
        if not self._fed_before:
            return
        before = self._fed_at(since)
        self.feedback.value = before[1].copy()
        self.observer_feedback.value = before[2].copy()

    def _eq32_on_observer(
        self, q: Array, v_c: Array, dq_hat_k: Array, applied: Array, k: int
    ) -> None:
        """Eq. (32) on x̂2 with the acceleration of the pairing (see the identifier's module)."""
        if not (self.consistent or k > 0):
            self.well_conditioned = True
            return
        T, identifier = self.period, self.identifier
        assert identifier is not None
        if self.consistent:
            a = (self.observer.x_hat[1] - dq_hat_k) / T
        else:
            a = (dq_hat_k - self._dq_hat_prev) / T
        self._accept(identifier.step(q, dq_hat_k, a, applied), identifier)
        if self._residual_after and k >= self._settle_k:  # r of eq. (32)'s own regression
            # its friction at x̂1'[k], which follows q̇ where x̂2 lags it (see MomentumResidual)
            self._residual_sample(self.t0 + k * T, q, dq_hat_k, applied, self.observer.rate[0])

    def _eq32_on_previous(
        self, q: Array, v_c: Array, dq_hat_k: Array, applied: Array, k: int
    ) -> None:
        """Eq. (32) on the velocity the controller uses: the backward difference at k paired
        with the sample it was taken from, k − 1 (the "consistent" pairing)."""
        self.well_conditioned = True
        if self._previous is not None:
            identifier = self.identifier
            assert identifier is not None
            q_prev, v_prev, u_old = self._previous
            a = (v_c - v_prev) / self.period
            self._accept(identifier.step(q_prev, v_prev, a, u_old), identifier)
        self._previous = (q, v_c.copy(), applied)

    def _feed_own_estimate(
        self, q: Array, v_c: Array, dq_hat_k: Array, applied: Array, k: int
    ) -> None:
        """No identifier: a self-adapting controller's estimate feeds the observer."""
        self.well_conditioned = True
        if self._adaptive:
            self.observer_feedback.step(self.controller.p_hat, self.period)

    def _after_momentum(
        self, q: Array, v_c: Array, dq_hat_k: Array, applied: Array, k: int
    ) -> None:
        """The momentum identifier ran before the control (:meth:`_before_control`)."""

    def _accept(self, p_hat: Array, identifier: Identifier) -> None:
        """A new estimate: its conditioning, and what the controller and the observer are fed."""
        T = self.period
        self.well_conditioned = identifier.last_well_conditioned
        if self._held:  # a collision: the estimate fed is held (see _hold_estimate)
            return
        self.feedback.step(p_hat, T)
        self.observer_feedback.step(p_hat, T)
        if self._fed_before is not None:
            self._fed_before.append((self.k, self.feedback.value, self.observer_feedback.value))
