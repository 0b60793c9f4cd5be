"""What the controller side does on a detection: the reactions (hold, compliant, stop) and the
accommodation of an actuator's identified gain; the detector's sample. A mixin of
:class:`~smc_pin.control.ObserverController` over :class:`~smc_pin.control.loop_state.LoopState`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Literal, get_args

import numpy as np

from smc_pin.control.controller import saturate
from smc_pin.control.detection import DETECTION_KINDS, Detection
from smc_pin.control.loop_state import LoopState
from smc_pin.dynamics.interface import Array

#: what the controller does on a detection
Reaction = Literal["none", "hold", "compliant", "stop"]


REACTIONS: tuple[str, ...] = get_args(Reaction)


def _reactions(given: Mapping[str, str] | None) -> dict[str, str]:
    """The reaction per detection kind: the defaults, updated by ``given`` (checked)."""
    out = {"collision": "none", "payload": "none", "actuator": "none", "sensor": "hold"}
    for kind, mode in (given or {}).items():
        if kind not in DETECTION_KINDS:
            raise ValueError(
                f"reactions: unknown kind {kind!r} (allowed {', '.join(DETECTION_KINDS)})"
            )
        if mode not in REACTIONS:
            raise ValueError(f"reactions.{kind}: {mode!r} (allowed {', '.join(REACTIONS)})")
        out[kind] = mode
    return out


class Reactions(LoopState):
    """Detections recorded and reacted to."""

    __slots__ = ()

    # -- detection and reaction -------------------------------------------------------------
    def _detected(self, d: Detection) -> Detection:
        self.detections.append(d)
        if self.on_detection is not None:
            self.on_detection(d)
        return d

    def _reclassified(self, d: Detection) -> None:
        """A detection whose kind changed after it opened (a payload detection found a
        collision, a collision found an actuator fault or back): ``on_detection`` is called
        with it again (the same object, its new kind) and its kind's reaction applies."""
        if self.on_detection is not None:
            self.on_detection(d)
        if "bias" in d.details and self.accommodate and d.joint is not None:
            # an actuator's bias (a collision that did not clear): compensated, and the model
            # told the actuator adds it (the identifier and the residual re-converge)
            bias = np.zeros(self.n) if self._bias is None else self._bias.copy()
            bias[d.joint] += float(d.details["bias"])
            self._bias, self._special = bias, True
        self._react(d.kind, self.observer.q_hat)

    def _react(self, kind: str, q: Array) -> None:
        """Apply the reaction configured for ``kind``."""
        mode = self.reactions.get(kind, "none")
        if mode == "none":
            return
        self._applied_reaction(kind, mode)
        self.mode = mode
        self._special = True
        if mode == "hold" and self._hold is None:
            self._hold = np.array(q, dtype=np.float64)
        if mode == "stop":
            self.stopped = True

    def _applied_reaction(self, kind: str, mode: str) -> None:
        """Record the reaction ``mode`` taking effect now on a detection of ``kind`` (not again
        while it is the one in force): after it the arm no longer follows its reference, and a
        run's tracking metrics measure the reaction, not the controller."""
        if mode != self.mode:
            t = self.t0 + self.k * self.period  # (the sample's time on the schedule)
            self.reactions_applied.append({"t": t, "kind": kind, "mode": mode})

    def _tracked_reference(self, q: Array, y_r: Array) -> Array:
        """The posture the arm is driven to at this sample: the one held under ``hold``, the
        measurement itself under ``compliant`` or ``stop`` (no reference is tracked: nothing
        it does tells a lock or a frozen sensor), else the user's reference ``y_r``."""
        if self._hold is not None:
            return self._hold
        if self.mode in ("compliant", "stop"):
            return q
        return y_r

    def _command(
        self, q: Array, v: Array, y_r: Array, dy_r: Array, ddy_r: Array, p_ctrl: Array, r: Array
    ) -> tuple[Array, Array, Array]:
        """(u_cmd, the torque returned, the torque the model says acts) of the controller's step
        toward the reference (the posture held under the reaction ``hold``), the residual ``r``
        rejected per joint when it is compensated."""
        pinned = self._pinned  # where locked joints are held (NaN: free)
        free = None if pinned is None else np.isnan(pinned)
        if self._hold is not None:  # the reaction "hold": the reference frozen
            y_r, dy_r, ddy_r = self._hold, self._zeros, self._zeros
        elif pinned is not None and free is not None:  # locked joints: held where they stopped
            y_r = np.where(free, y_r, pinned)
            dy_r, ddy_r = np.where(free, dy_r, 0.0), np.where(free, ddy_r, 0.0)
            if self._rejoin:  # released ones: back to their reference
                y_r, dy_r, ddy_r = self._rejoined(y_r, dy_r, ddy_r)
        u_cmd = self.controller.step(q, v, y_r, dy_r, ddy_r, self.period, p_ctrl[0], p_ctrl[1:])
        if self.compensate_residual:
            u_cmd = u_cmd - r  # reject, per joint, the torque the model misses
        if self._special:
            u, acting = self._reacted(q, u_cmd, p_ctrl, v)
            if free is not None:  # a locked joint: no torque asked of it, none acts
                u, acting = np.where(free, u, 0.0), np.where(free, acting, 0.0)
        else:
            u = acting = saturate(u_cmd, self.torque_limit, self._neg_limit)
        return u_cmd, u, acting

    def _rejoined(self, y_r: Array, dy_r: Array, ddy_r: Array) -> tuple[Array, Array, Array]:
        """The reference of each released locked joint blended from where it was released to its
        own, y = a + s (y_r − a) with s the quintic 10τ³ − 15τ⁴ + 6τ⁵ of τ = (t − t_0) / D (no
        step in position, velocity or acceleration at either end); a blend that has ended is
        dropped, and with no joint held or blending the reference is the user's again."""
        t = self.t0 + self.k * self.period
        y_r, dy_r, ddy_r = y_r.copy(), dy_r.copy(), ddy_r.copy()
        going = []
        for entry in self._rejoin:
            j, t0, span, a = entry
            tau = min(max((t - t0) / span, 0.0), 1.0)
            s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
            ds = 30.0 * tau**2 * (1.0 - tau) ** 2 / span
            dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / span**2
            gap = y_r[j] - a
            ddy_r[j] = s * ddy_r[j] + 2.0 * ds * dy_r[j] + dds * gap
            dy_r[j] = s * dy_r[j] + ds * gap
            y_r[j] = a + s * gap
            if tau < 1.0:
                going.append(entry)
        self._rejoin = going
        if not going and self._pinned is not None and np.isnan(self._pinned).all():
            self._pinned = None
        return y_r, dy_r, ddy_r

    def _reacted(self, q: Array, u_cmd: Array, p_ctrl: Array, v: Array) -> tuple[Array, Array]:
        """(the torque returned, the torque the model says acts) under the active reaction and
        the actuators' identified gains (``v``: the velocity the controller uses)."""
        mode = self.mode
        if mode == "stop":
            return self._zeros.copy(), self._zeros.copy()
        if mode == "compliant":  # gravity and payload compensation (and the damping asked)
            u_cmd = self.controller.model.gravity(q, float(p_ctrl[0])) - self.compliant_damping * v
        gain, bias = self._gain, self._bias
        if bias is not None:  # an actuator adding b to its command: ask for u − b
            u_cmd = u_cmd - bias
        if gain is None:
            u = saturate(u_cmd, self.torque_limit, self._neg_limit)
            return u, u if bias is None else u + bias
        # an actuator delivering g times its command: ask for u/g, within the limits
        u = saturate(u_cmd / gain, self.torque_limit, self._neg_limit)
        return u, gain * u if bias is None else gain * u + bias

    def _detect(
        self, t: float, q: Array, r: Array, u_prev: Array, estimate: Array,
        allowed: Array | None = None,
    ) -> Detection | None:  # fmt: skip
        """The detector's sample, ``estimate`` the [m̂_p, d̂] the residual ``r`` was measured
        against (the fed one: held through a collision, a payload change is confirmed on its
        mass; ``allowed``: r less the stiction allowance, while the thresholds are learnt): a
        new detection is recorded, reacted to and returned; an actuator fault is accommodated
        as soon as it is classified (its gain divides the joint's command)."""
        m_hat = float(estimate[0])
        detector, decoupler = self.detector, self._decoupler
        assert detector is not None and self.residual is not None
        if self._untrusted is not None:
            self._check_trust(t)
        # w while its floor is learnt, and after only when its thresholds came out
        if decoupler is not None and (
            detector.threshold is None or detector.threshold_decoupled is not None
        ):
            raw = self.residual_torque
            stacked = decoupler.stacked(q, raw, m_hat)  # [r; w]
            if r is not raw and self._stiction is not None:  # r less a reversal's allowance
                stacked = decoupler.allowed(stacked, r, self._stiction.allowance)
        else:
            stacked = r
        if detector.quiet(t, stacked, m_hat):  # the common sample: nothing open, nothing crossed
            return None
        w = stacked[self.n :] if stacked is not r else None
        phi_m = self.residual.regression.phi_m
        decoupling = decoupler.matrix if w is not None and decoupler is not None else None
        new = detector.step(t, r, u_prev, phi_m, m_hat, w, allowed, estimate, decoupling)
        if detector.reclassified:  # a payload detection a collision, a collision a bias
            found, detector.reclassified = detector.reclassified, []
            for d in found:
                self._reclassified(d)
        if new is not None and self._measurement is not None:
            suspects = self._measurement.suspects()
            if suspects is not None and np.any(r[suspects] != 0.0):
                # a detection opening (a residual crossing, on any joint) while a joint's value
                # repeats as its reference moves: that sensor is frozen (the next sample rides
                # through it), not a collision
                detector.withdraw_since(new.t)
                self._measurement.freeze(suspects)
                return None
        if new is not None:
            self._detected(new)
            self._react(new.kind, self.observer.q_hat)
            return new
        active = detector.active
        if active is not None and active.kind == "actuator" and active.joint is not None:
            self._accommodation(t, active)
        return None

    def _accommodation(self, t: float, active: Detection) -> None:
        """The active actuator fault: accommodated once classified (its gain ĝ divides the
        joint's command), ĝ refined while the residual says part of the loss is still there,
        undone when refuted."""
        detector = self.detector
        assert detector is not None and active.joint is not None
        if not active.details.get("accommodated"):
            active.details["accommodated"] = True
            self._reclassified(active)  # (opened as a collision)
            g = active.magnitude
        else:
            refit = detector.actuator_refit()
            if active.details.get("refuted"):  # not an actuator after all: undo, a collision
                self._undo_accommodation(active)
                return
            if refit is None:
                return
            g = refit
        if self.accommodate:
            self._distrust(active, t)
            # a new array (the detector keeps the gains in force with the torques)
            gain = self._gain.copy() if self._gain is not None else np.ones(self.n)
            before = gain[active.joint]
            gain[active.joint] = min(max(before * g, 0.1), 1.0)
            self._gain, self._special = gain, True
            applied = active.details.get("applied", 1.0) * gain[active.joint] / before
            active.details["applied"] = applied
            active.magnitude = float(gain[active.joint])  # the actuator's gain, identified
            if gain[active.joint] >= 1.0:  # refined back to its full gain: there was no loss
                self._undo_accommodation(active)

    def _distrust(self, active: Detection, t: float) -> None:
        """While an accommodated gain is refined, the identifier leaves its joint's balance out:
        what the gain still misses, (g − ĝ) u_j, is no payload or disturbance, and taken in by
        them it would be spread over every joint (eq. (32) solves each sample afresh; the light
        wrist joints felt it most) and hidden from the residual the refinement reads. Trusted
        again once the gain is ``settled`` (a refinement corrects by ``SETTLED`` or less, or no
        gain's residual is left), after ``REFINE_MAX`` s, or when the fault is refuted or its
        detection ends (:meth:`_check_trust`); never when the rest of the joints would not
        outnumber the unknowns."""
        j = active.joint
        assert j is not None
        if self._untrusted is None:
            if not active.details.get("distrusted"):  # the first accommodation
                trusted = self.n - 1 - (0 if self._pinned is None else
                                        int((~np.isnan(self._pinned)).sum()))  # fmt: skip
                if self.identifier is not None and trusted > self.n_p:
                    mask = np.zeros(self.n, dtype=bool)
                    mask[j] = True
                    self._untrusted = mask
                    active.details["distrusted"] = t
                    self._identifier_rows()
            return
        if self._untrusted[j] and active.details.get("settled"):
            self._trust_again()

    def _check_trust(self, t: float) -> None:
        """The accommodated joint's balance back in the identifier once its gain is no longer
        refined (:meth:`~smc_pin.control.detection.FaultDetector.refining`: settled, refined for
        ``REFINE_MAX`` s, or its detection ended: refuted, cleared, another fault)."""
        assert self._untrusted is not None and self.detector is not None
        if not self.detector.refining(t):
            self._trust_again()

    def _trust_again(self) -> None:
        """The accommodated joint's balance back in the identifier."""
        if self._untrusted is not None:
            self._untrusted = None
            self._identifier_rows()

    def _identifier_rows(self) -> None:
        """The joints whose torque balance the identifier solves with: all but the locked ones
        and the one whose accommodation is being refined."""
        if self.identifier is None:
            return
        trusted = np.ones(self.n, dtype=bool)
        if self._pinned is not None:
            trusted &= np.isnan(self._pinned)
        if self._untrusted is not None:
            trusted &= ~self._untrusted
        self.identifier.rows = None if trusted.all() else trusted

    def _restore_gain(self, d: Detection) -> None:
        """The accommodation of the actuator fault ``d`` taken back: its joint's gain restored
        (by what it applied) and the joint's balance trusted again."""
        assert d.joint is not None
        self._trust_again()
        if self._gain is not None:
            self._gain = self._gain.copy()  # (not in place: see _accommodation)
            self._gain[d.joint] /= d.details.get("applied", 1.0)
        for key in ("accommodated", "applied"):
            d.details.pop(key, None)

    def _undo_accommodation(self, active: Detection) -> None:
        """An actuator fault refuted: its gain restored, the detection a collision (its peak
        residual), never tested for an actuator again."""
        self._restore_gain(active)
        active.details.pop("refuted", None)
        active.details["undone"] = True
        active.details["classified"] = self.t0 + self.k * self.period  # (the sample's time)
        active.kind, active.magnitude = "collision", active.details["peak"]
        self._reclassified(active)
