"""Fault detection from the momentum residual: detection, isolation, classification and
identification (the pipeline of Haddadin, De Luca and Albu-Schäffer, 2017).

The momentum residual r (:class:`~smc_pin.control.momentum.MomentumResidual`, De Luca 2006) is,
per joint, the torque the model misses after the identified payload and disturbance
(y − φ_m m̂_p − B_d d̂, through a first-order lag of bandwidth K_O). Without a fault it stays at a
floor set by the model error, friction and noise; :class:`FaultDetector` learns that floor per
joint over a warm-up window (or is given thresholds) and then:

- **detects** a joint whose |r_j| crosses its threshold, or whose decoupled residual |w_j|
  (w = diag(H) H⁻¹ r, :class:`~smc_pin.control.decoupled.DecoupledResidual`: the noise of r is
  coupled over the joints by H, that of w is each joint's own) crosses its own, learnt the same
  way (hysteresis: it clears when both are below ``hysteresis`` times their thresholds);
- **isolates** a collision to the most distal joint above threshold (a contact on link i acts on
  joints 1..i only);
- **classifies**: ``payload`` when r lies along the payload column φ_m (a grasp loads every joint
  as a mass at the payload frame does: it is never a collision), ``actuator`` when the residual
  stays on one joint for ``persist`` seconds and is proportional to that joint's own torque
  (r_j ≈ (g − 1) u_j for an actuator delivering g times its command: the test is
  :class:`~smc_pin.control.actuator_fit.ActuatorFit`'s), ``collision`` otherwise;
  ``sensor`` detections come from the measurement itself (see
  :class:`~smc_pin.control.ObserverController`);
- **identifies** the external torque (the residual at its peak, N·m) or the actuator's gain g.

The rules about the payload column are :mod:`~smc_pin.control.payload_rules`'s, when and how an
actuator fault is tested :mod:`~smc_pin.control.actuator_rules`'s, how the thresholds are learnt
(and learnt again after a detection that cannot clear) :mod:`~smc_pin.control.thresholds`'s
(mixins of the detector); a :class:`Detection` is defined in :mod:`~smc_pin.control.events`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from smc_pin.control.actuator_bias import BiasRules
from smc_pin.control.actuator_fit import ActuatorFit
from smc_pin.control.actuator_rules import ActuatorRules
from smc_pin.control.anchored import AnchoredResidual
from smc_pin.control.decoupled_isolation import DecoupledIsolation
from smc_pin.control.events import DETECTION_KINDS, Detection, DetectionKind
from smc_pin.control.new_fault import NewFaultRules
from smc_pin.control.payload_rules import PAYLOAD_CONFIRM, PayloadRules, implied_mass
from smc_pin.control.quiet_sample import QuietSample
from smc_pin.control.residual_response import KeptSamples, ResidualResponse
from smc_pin.control.thresholds import RELEARN_AFTER, ThresholdLearning
from smc_pin.dynamics.interface import Array

__all__ = ["DETECTION_KINDS", "Detection", "DetectionKind", "FaultDetector"]

#: s after a detection's onset over which a more distal joint crossing moves its isolation
ISOLATION = 0.05
#: s after which a collision detection still open is no transient: its residual is tested for an
#: actuator fault again, over each ``persist`` window and over the whole detection (the first
#: test, ``persist`` after the onset, may have come before the faulty joint's residual crossed)
LASTING = 0.3
#: s between refinements of an accommodated actuator's gain
REFIT = 0.2
#: s after a detection clears during which a new crossing is the same fault's tail (or the
#: identifier settling back after it): the detection re-opens instead of a new one
REFRACTORY = 0.3


class FaultDetector(QuietSample, PayloadRules, ActuatorRules, BiasRules, NewFaultRules,
                    ThresholdLearning, DecoupledIsolation):  # fmt: skip
    """Thresholds on the momentum residual, per joint, and the classification above.

    Args:
        joint_names: the controller's joints, in order (base to tip).
        period: the control period T (s).
        threshold: N·m per joint (or one for all); None: learnt as ``factor`` times the
            residual's largest magnitude over the warm-up window, and at least ``min_threshold``.
        warmup: (start, end) s of the fault-free window the thresholds are learnt over, after
            the loop's start (:meth:`reset`'s ``t0``: a robot's clock starts where it starts).
        factor: the margin over the warm-up floor.
        min_threshold: N·m, the smallest threshold learnt.
        hysteresis: a detection clears when every residual is below this share of its threshold.
        persist: s a residual must last, dominated by one joint and proportional to its torque,
            to be an actuator fault (a collision is over sooner).
        alignment: |cos| between r and the payload column above which a detection is a payload.
        residual_response: the residual's loop (an observer told r): an actuator's gain is then
            fitted on it from the fault's onset, and refined, over the (t, r, u, gains in force)
            the caller appends to :attr:`torques`; None: first-order fits from the opening.
        relearn_after: s a collision detection may stay open with learnt thresholds: then it is
            no transient but the floor of a motion the warm-up did not see (a model error): it
            closes, ``details["persistent"]`` set, and the thresholds are learnt again over
            ``relearn_window``, never below what they were (:attr:`relearnt`; no detection
            meanwhile). None: it stays open until the residuals clear.
        relearn_window: s each relearning lasts (after a persistent detection, a lock, a
            sensor's offset); None: the warm-up's length.
        residual_lag: the residual's first-order factor per sample (1 − e^{−K_O T}): the torque
            is lagged the same way before it is compared with r (r of an actuator fault is the
            lagged (g − 1) u).
        decoupled: also detect on the decoupled residual w passed to :meth:`step` (its
            thresholds learnt over the warm-up as r's are; not with given thresholds).
        disturbance_input: B_d (n × k), the identifier's disturbance columns: a crossing just
            after a payload change in the span of the payload column and B_d is the identifier
            re-converging (one detection), else a new fault. None: the payload column alone.
    """

    def __init__(
        self, *, joint_names: Sequence[str], period: float,
        threshold: float | Sequence[float] | None = None, warmup: tuple[float, float] = (0.5, 1.5),
        factor: float = 4.0, min_threshold: float = 0.05, hysteresis: float = 0.5,
        persist: float = 0.03, alignment: float = 0.9, residual_lag: float = 1.0,
        decoupled: bool = True, disturbance_input: Array | None = None,
        relearn_after: float | None = RELEARN_AFTER,
        residual_response: ResidualResponse | None = None,
        relearn_window: float | None = None,
    ) -> None:  # fmt: skip
        self.joint_names = list(joint_names)
        n = len(self.joint_names)
        if not (period > 0 and factor > 0 and min_threshold >= 0 and 0 < hysteresis <= 1):
            raise ValueError(
                "detection: period, factor > 0, min_threshold >= 0, hysteresis in (0, 1]"
            )
        if not 0 <= warmup[0] < warmup[1]:
            raise ValueError(f"detection.warmup: expected 0 <= start < end, got {list(warmup)}")
        self.n, self.period = n, float(period)
        self.given = None if threshold is None else np.broadcast_to(
            np.asarray(threshold, dtype=np.float64), (n,)).copy()  # fmt: skip
        if self.given is not None and np.any(~(self.given > 0)):
            raise ValueError("detection.threshold: every value must be positive")
        self.warmup = (float(warmup[0]), float(warmup[1]))
        self.factor, self.min_threshold = float(factor), float(min_threshold)
        self.hysteresis, self.alignment = float(hysteresis), float(alignment)
        self.persist_samples = max(1, int(round(persist / period)))
        self.isolation_samples = max(1, int(round(ISOLATION / period)))
        self.lasting_samples = max(self.persist_samples + 1, int(round(LASTING / period)))
        self.refit_samples = max(self.persist_samples, int(round(REFIT / period)))
        self.residual_lag = float(residual_lag)
        if relearn_after is not None and not relearn_after > 0:
            raise ValueError(f"detection.relearn_after: expected > 0 s, got {relearn_after}")
        self.relearn_after = None if relearn_after is None else float(relearn_after)
        if relearn_window is not None and not relearn_window > 0:
            raise ValueError(f"detection.relearn_window: expected > 0 s, got {relearn_window}")
        self.relearn_window = (
            self.warmup[1] - self.warmup[0] if relearn_window is None else float(relearn_window)
        )
        self._fit = ActuatorFit(n, self.residual_lag)  # over each window (checks the lag)
        self._whole = ActuatorFit(n, self.residual_lag)  # over the whole detection
        self.residual_response = residual_response
        if residual_response is not None and residual_response.impulse.shape[0] != n:
            raise ValueError(
                f"residual_response: {residual_response.impulse.shape[0]} joints, {n} expected"
            )
        self.decoupled = bool(decoupled) and self.given is None
        self._b_d = (
            np.zeros((n, 0)) if disturbance_input is None
            else np.asarray(disturbance_input, dtype=np.float64).reshape(n, -1)
        )  # fmt: skip
        self._anchored = AnchoredResidual(self._b_d, self.residual_lag)
        self.reset()

    def reset(self, t0: float = 0.0) -> None:
        """Back to learning the floor (or to the given thresholds), nothing detected; the loop
        starts at ``t0`` (s: the warm-up is from ``t0 + warmup[0]`` to ``t0 + warmup[1]``)."""
        self.t0 = float(t0)
        self._reset_thresholds()
        self._stacked = (None, None, [])  # (see QuietSample._limits)
        self._isolated = True  # whether the active collision's joint crossed on r
        self._w = self._decoupling = self._w_peak = None  # (see DecoupledIsolation)
        self._first: int | None = None  # see _open
        self.active: Detection | None = None
        self._quiet_until = -math.inf
        self._now = -math.inf
        self._m_hat = self._m_before = 0.0
        self._pending: list[tuple[Detection, float, float, Array, Array]] = []
        #: (a payload detection still pending, a collision opened within its refractory): the
        #: push's tail if the payload is refuted (see PayloadRules._confirm_payload)
        self._after_payload: list[tuple[Detection, Detection]] = []
        self._departing = 0
        # (see _another_crossing: each joint last under the hysteresis, the gain's last step)
        self._low, self._gain_step, self._fallen = np.full(self.n, -math.inf), -math.inf, False
        self._along_peak = (0.0, 0.0)  # a payload detection's residual along φ_m: (peak, when)
        self._last: Detection | None = None
        #: (when, and the end it had) a cleared payload detection re-opened in its refractory
        self._reopened: tuple[float, float | None] | None = None
        self._peak, self._run = np.zeros(self.n), 0  # |r|'s peak, samples of the active detection
        self._onset_peak = self._peak  # |r|'s peak over its first ISOLATION s
        self._reset_fits()  # the actuator test's sums
        response = self.residual_response
        self.torques: KeptSamples | None = (
            None if response is None else KeptSamples(response.impulse.shape[1], self.period)
        )  # the caller appends each sample's (t, r, u, gains): see :meth:`_gain_from_onset`
        self._hold_until = -math.inf
        self._actuator: Detection | None = None  # the last actuator fault classified
        #: detections whose kind changed since the caller last emptied this (a payload change
        #: found a collision, a collision an actuator's bias): it reacts as to a new one
        self.reclassified: list[Detection] = []
        self._phi: Array | None = None  # the payload column at the last sample stepped
        self._estimate: Array | None = None  # the estimate r was measured against, last sample
        self._anchored.start(None)

    @property
    def armed(self) -> bool:
        """Whether thresholds are set (after the warm-up, or given)."""
        return self.threshold is not None

    def step(
        self, t: float, r: Array, u: Array, phi_m: Array | None = None, m_hat: float = 0.0,
        w: Array | None = None, allowed: Array | None = None, estimate: Array | None = None,
        decoupling: Array | None = None,
    ) -> Detection | None:  # fmt: skip
        """One sample of the residual ``r``, the torque ``u`` it was measured under, the
        payload column ``phi_m``, the identified payload mass ``m_hat`` and the decoupled
        residual ``w`` (used when ``decoupled``); returns a detection that starts now, if any
        (the active one is updated in place and closed when the residuals clear).
        ``allowed``: r less what a reversal's dry friction may leave
        (:class:`~smc_pin.control.stiction.StictionAllowance`), read while the thresholds are
        learnt (by the check of the window: a reversal is no transient). ``estimate``: the
        [m̂_p, d̂] r was measured against: a detection that opens as a payload change (whose
        estimate is not held) is isolated, and its torque identified, on r against the
        estimate it opened on (:class:`~smc_pin.control.anchored.AnchoredResidual`; see
        :meth:`anchor_estimate`), not on what the identifier has taken of the fault since,
        also once it is found a collision; None: on r. ``decoupling``: the diag(H) H⁻¹ w came
        from (a collision only w sees is isolated on it: :mod:`.decoupled_isolation`).

        A residual along the payload column is a payload change when the identified mass has
        moved by ``PAYLOAD_MIN`` kg when it clears, else a push along the same pattern (a
        downward force near the tool): a collision. One that leaves the column while young is
        that push, unless its part along the column rose and fell as a step's
        (``STEP_PEAK``, ``STEP_DECAY``): then a payload change, and the departure a new
        detection."""
        self._m_hat, self._now, self._phi, self._estimate = m_hat, t, phi_m, estimate
        self._w, self._decoupling = w, decoupling
        threshold = self.threshold
        if threshold is None:
            self._learn(t, r, w, allowed)
            return None
        th_w = self.threshold_decoupled
        if self.active is None and not self._pending and not self._over(r, w, threshold, th_w):
            return None  # the common sample: nothing open, nothing crossed
        ratio = np.abs(r) / threshold
        # the larger of the two shares on each joint: either statistic detects, and a
        # detection clears when both are below the hysteresis
        crossed = ratio if th_w is None or w is None else np.maximum(ratio, np.abs(w) / th_w)
        if self._pending and t >= self._pending[0][1]:
            self._confirm_payload(*self._pending.pop(0))
        active = self.active
        if active is not None:
            # r against the estimate a payload detection opened on (r itself for the others)
            seen = self._anchored.step(r, phi_m, estimate)
            if active.kind == "payload" and self._departs(r, phi_m, ratio):
                return self._departed(t, r, u, (ratio, crossed), phi_m, active, seen)
            if self._another_crossing(t, crossed, ratio, active, r, phi_m):  # a new fault
                return self._split(t, r, u, ratio, phi_m, active)
            self._continue(t, r, u, ratio, crossed, active, seen)
            return None
        if not (crossed > 1.0).any() or t < self._hold_until:
            return None
        if self._reopens(t, r, phi_m) or self._residue(ratio, crossed):
            return None
        return self._open(t, r, u, ratio, phi_m)

    def anchor_estimate(self, estimate: Array) -> None:
        """An open detection that opened as a payload change is read against ``estimate`` from
        here (the [m̂_p, d̂] from before the fault's onset, kept by the caller, which a
        collision's hold restores: what the identifier took of the fault before the opening
        is then not lost either)."""
        if self.active is not None and self._anchored.anchor is not None:
            self._anchored.move_anchor(estimate)

    def withdraw_since(self, t0: float) -> Detection | None:
        """The active detection if it opened at ``t0`` or later (a sensor fault caused it):
        dropped and returned; None otherwise."""
        d = self.active
        if d is None or d.t < t0:
            return None
        self.active = self._last = None
        self._pending = [p for p in self._pending if p[0] is not d]
        return d

    def withdraw_pending_since(self, t0: float) -> list[Detection]:
        """The closed payload detections opened at ``t0`` or later whose confirmation is still
        pending: dropped (never confirmed, as a payload or a collision) and returned."""
        gone = [p[0] for p in self._pending if p[0].t >= t0]
        if gone:
            self._pending = [p for p in self._pending if p[0].t < t0]
            self._after_payload = [x for x in self._after_payload if x[0].t < t0]
            self._last = None if self._last in gone else self._last
        return gone

    def hold_off(self, until: float) -> None:
        """Open no detection before ``until`` (s): the residual settling after a sensor fault."""
        self._hold_until = max(self._hold_until, until)

    def _open(
        self, t: float, r: Array, u: Array, ratio: Array, phi_m: Array | None
    ) -> Detection | None:
        """A new detection at ``t``: isolated to the most distal joint above threshold on r
        (or, when only w crossed, provisionally on w until a joint crosses: :meth:`_by_w`)."""
        above = ratio > 1.0
        self._isolated = bool(above.any())
        self._w_peak = None
        joint = int(np.flatnonzero(above)[-1]) if self._isolated else self._by_w(ratio)
        kind = "payload" if self._along(r, phi_m) else "collision"
        if kind == "payload" and t < self._quiet_until:
            return None  # the identifier re-converging after a fault, not a new payload
        self.active = Detection(t=t, kind=kind, joint=None if kind == "payload" else joint,
                                joint_name=None if kind == "payload" else self.joint_names[joint],
                                magnitude=0.0)  # fmt: skip
        last = self._last
        if (
            kind == "collision" and last is not None and last.kind == "payload"
            and t < self._quiet_until and any(p[0] is last for p in self._pending)
        ):  # fmt: skip
            self._after_payload.append((last, self.active))
        self._last, self._reopened, self._m_before = self.active, None, self._m_hat
        # a payload detection's estimate is not held: read against the one it opened on (its
        # owner may move the anchor earlier); a collision's is held, an actuator's accommodated
        self._anchored.start(self._estimate if kind == "payload" else None)
        self._peak = self._onset_peak = np.abs(r).copy()  # (the same until ISOLATION)
        if kind == "collision":
            self.active.take_torque_peak(self._peak)
        elif phi_m is not None:  # kg, until confirmed (then the identified change)
            self.active.magnitude = self.active.details["residual_mass"] = implied_mass(r, phi_m)
        self._run = 1
        self._low, self._fallen = np.full(self.n, t), False  # (see _another_crossing)
        # the first actuator test, ``persist`` after r crossed (None: r has not crossed yet)
        self._first = self.persist_samples if self._isolated else None
        self._start_fits(r, u)
        self._departing, self._along_peak = 0, (0.0, t)
        return self.active

    def _continue(
        self, t: float, r: Array, u: Array, ratio: Array, crossed: Array, d: Detection,
        seen: Array,
    ) -> None:  # fmt: skip
        """``seen``: r against the estimate the detection opened on (its peaks and its
        isolation's; the actuator's tests are on r, the torque the loop misses now)."""
        self._run += 1
        np.maximum(self._peak, np.abs(seen), out=self._peak)
        if seen is not r:
            assert self.threshold is not None
            ratio = np.abs(seen) / self.threshold
        if self._run == self.isolation_samples + 1:  # the onset's peak: kept from here
            self._onset_peak = self._peak.copy()
        self._add_fits(r, u)
        if d.kind == "collision" and d.joint is not None:
            above = np.flatnonzero(ratio > 1.0)
            if not self._isolated and above.size:
                # opened by w, r crosses now: isolated here, tested for an actuator from here
                d.joint = int(above[-1])
                d.joint_name = self.joint_names[d.joint]
                self._isolated = True
                self._rebase_fits(r)
                self._first = self._run + self.persist_samples - 1
            elif self._run <= self.isolation_samples:
                if above.size and above[-1] > d.joint:
                    # a more distal joint crossed as the contact builds up: the link is further
                    # out (later, the loop's own response spreads residual over the arm)
                    d.joint = int(above[-1])
                    d.joint_name = self.joint_names[d.joint]
                elif not self._isolated:
                    assert self.threshold is not None
                    d.joint = self._by_w(self._peak / self.threshold)
                    d.joint_name = self.joint_names[d.joint]
            d.take_torque_peak(self._peak)
            self._actuator_window(d, r)
        if np.all(crossed < self.hysteresis):
            if not self.refining(t):  # (d is the active detection)
                self._close(t, d)
            return
        if (
            d.kind == "collision" and self.relearn_after is not None and self.given is None
            and t - d.t >= self.relearn_after
        ):  # fmt: skip
            self._close(t, d)
            if not self._actuator_bias(t, d):  # (an actuator's bias: identified, closed)
                d.details["persistent"] = True  # no transient: the floor is learnt again
                self._relearn(t, d)

    @property
    def settling(self) -> bool:
        """Whether a collision detection cleared less than ``REFRACTORY`` s ago (a crossing now
        would be its tail, re-opening it)."""
        last = self._last
        return (
            self.active is None and last is not None and last.kind == "collision"
            and self._now < self._quiet_until
        )  # fmt: skip

    @property
    def isolated(self) -> bool:
        """Whether the active detection's residual r has crossed on some joint (a detection
        the decoupled residual opened waits for it)."""
        return self.active is not None and self._isolated

    def _close(self, t: float, d: Detection) -> None:
        d.end_t = t
        self.active = None
        self._quiet_until = t + REFRACTORY
        self._relearn_deferred(self._quiet_until)
        if d.kind == "payload" and all(p[0] is not d for p in self._pending):
            # confirmed once the identified mass has had time to settle
            self._pending.append((d, max(t, d.t + PAYLOAD_CONFIRM), self._m_before,
                                  self._peak.copy(), self._onset_peak.copy()))  # fmt: skip
