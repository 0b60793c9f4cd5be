"""Fault detection from the momentum residual: detection, isolation, classification and
identification (the pipeline of Haddadin, De Luca and Albu-Schäffer, 2017).

The momentum residual r (:class:`~smc_pin.control.momentum.MomentumResidual`, De Luca 2006) is,
per joint, the torque the model misses after the identified payload and disturbance
(y − φ_m m̂_p − B_d d̂, through a first-order lag of bandwidth K_O). Without a fault it stays at a
floor set by the model error, friction and noise; :class:`FaultDetector` learns that floor per
joint over a warm-up window (or is given thresholds) and then:

- **detects** a joint whose |r_j| crosses its threshold, or whose decoupled residual |w_j|
  (w = diag(H) H⁻¹ r, :class:`~smc_pin.control.momentum.DecoupledResidual`: the noise of r is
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
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, get_args

import numpy as np

from smc_pin.control.actuator_fit import ACTUATOR_FIT, REFIT_STEP, ActuatorFit, refuted, rings
from smc_pin.dynamics.interface import Array

DetectionKind = Literal["collision", "payload", "actuator", "sensor"]
DETECTION_KINDS: tuple[str, ...] = get_args(DetectionKind)
#: kg the identified mass must have moved for a residual along the payload column to be a payload,
#: PAYLOAD_CONFIRM s after its onset (at least when it clears)
PAYLOAD_MIN, PAYLOAD_CONFIRM = 0.1, 0.5
#: samples off the payload column, above threshold, that end a payload detection for a new one
DEPART = 3
#: a young payload detection whose residual along the payload column peaked within this many of
#: the residual's time constants (1/K_O) of its onset and has since fallen to ``STEP_DECAY`` of
#: that peak saw a step (a grasp: the residual's lag rising, the identifier taking it): its
#: residual leaving the column then is a new fault, not a push that looked like a payload (whose
#: residual follows the push's rise)
STEP_PEAK, STEP_DECAY = 3.0, 0.8
#: s after a detection's onset over which a more distal joint crossing moves its isolation
ISOLATION = 0.05
#: s after which a collision detection still open is no transient: its residual is tested for an
#: actuator fault again, over each ``persist`` window (the first test, ``persist`` after the
#: onset, may have come before the faulty joint's own residual crossed)
LASTING = 0.3
#: s between refinements of an accommodated actuator's gain
REFIT = 0.2
#: s after a detection clears during which a new crossing is the same fault's tail (or the
#: identifier settling back after it): the detection re-opens instead of a new one
REFRACTORY = 0.3


@dataclass
class Detection:
    """One detected fault.

    ``t``: when it was detected (s); ``kind``: one of :data:`DETECTION_KINDS`; ``joint``: the
    isolated joint (0-based, in the controller's joint order; None for a payload change, which
    loads them all) and ``joint_name``; ``magnitude``: the identified size, N·m for a collision
    (the peak external joint torque on ``joint``), the gain g for an actuator, kg for a payload
    (the change of m̂_p the residual implies, when the detector knows it), and for a sensor the
    number of bad samples; ``end_t``: when it cleared (None while it lasts).
    """

    t: float
    kind: str
    joint: int | None
    joint_name: str | None
    magnitude: float
    end_t: float | None = None
    details: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {
            "t": self.t, "kind": self.kind, "joint": self.joint, "joint_name": self.joint_name,
            "magnitude": self.magnitude, "end_t": self.end_t,
        }  # fmt: skip


class FaultDetector:
    """Thresholds on the momentum residual, per joint, and the classification above.

    Args:
        joint_names: the controller's joints, in order (base to tip).
        period: the control period T (s).
        threshold: N·m per joint (or one for all); None: learnt as ``factor`` times the
            residual's largest magnitude over the warm-up window, and at least ``min_threshold``.
        warmup: (start, end) s of the fault-free window the thresholds are learnt over.
        factor: the margin over the warm-up floor.
        min_threshold: N·m, the smallest threshold learnt.
        hysteresis: a detection clears when every residual is below this share of its threshold.
        persist: s a residual must last, dominated by one joint and proportional to its torque,
            to be an actuator fault (a collision is over sooner).
        alignment: |cos| between r and the payload column above which a detection is a payload.
        residual_lag: the residual's first-order factor per sample (1 − e^{−K_O T}): the torque
            is lagged the same way before it is compared with r (r of an actuator fault is the
            lagged (g − 1) u).
        decoupled: also detect on the decoupled residual w passed to :meth:`step` (its
            thresholds learnt over the warm-up as r's are; not with given thresholds).
        disturbance_input: B_d (n × k), the identifier's disturbance columns: a crossing just
            after a payload change that lies in the span of the payload column and B_d is the
            identifier re-converging (one detection), else a new fault. None: the payload
            column alone.
    """

    def __init__(
        self, *, joint_names: Sequence[str], period: float,
        threshold: float | Sequence[float] | None = None, warmup: tuple[float, float] = (0.5, 1.5),
        factor: float = 4.0, min_threshold: float = 0.05, hysteresis: float = 0.5,
        persist: float = 0.03, alignment: float = 0.9, residual_lag: float = 1.0,
        decoupled: bool = True, disturbance_input: Array | None = None,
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
        self._fit = ActuatorFit(n, self.residual_lag)  # checks the lag
        self.decoupled = bool(decoupled) and self.given is None
        self._b_d = (
            np.zeros((n, 0)) if disturbance_input is None
            else np.asarray(disturbance_input, dtype=np.float64).reshape(n, -1)
        )  # fmt: skip
        self.reset()

    def reset(self) -> None:
        """Back to learning the floor (or to the given thresholds), nothing detected."""
        self.threshold: Array | None = None if self.given is None else self.given.copy()
        #: N·m per joint on the decoupled residual w (None: not used)
        self.threshold_decoupled: Array | None = None
        #: (threshold, threshold_decoupled, both stacked), for :meth:`_over`
        self._stacked: tuple[Array | None, Array | None, Array] = (None, None, np.empty(0))
        self._floor = np.zeros(self.n)
        self._floor_w = np.zeros(self.n)
        self._isolated = True  # whether the active collision's joint crossed on r
        self._first: int | None = None  # see _open
        self.active: Detection | None = None
        self._quiet_until = -math.inf
        self._now = -math.inf
        self._m_hat = self._m_before = 0.0
        self._pending: list[tuple[Detection, float, float, Array]] = []
        self._departing = 0
        self._along_peak = (0.0, 0.0)  # a payload detection's residual along φ_m: (peak, when)
        self._last: Detection | None = None
        #: (when, and the end it had) a cleared payload detection re-opened in its refractory
        self._reopened: tuple[float, float | None] | None = None
        self._peak = np.zeros(self.n)
        self._run = 0  # samples of the active detection
        self._fit.reset()  # the actuator test's sums over its window
        self._hold_until = -math.inf
        self._actuator: Detection | None = None  # the last actuator fault classified

    @property
    def armed(self) -> bool:
        """Whether thresholds are set (after the warm-up, or given)."""
        return self.threshold is not None

    def step(
        self, t: float, r: Array, u: Array, phi_m: Array | None = None, m_hat: float = 0.0,
        w: Array | None = None,
    ) -> Detection | None:  # fmt: skip
        """One sample of the residual ``r``, the torque ``u`` it was measured under, the
        payload column ``phi_m``, the identified payload mass ``m_hat`` and the decoupled
        residual ``w`` (used when ``decoupled``); returns a detection that starts now, if any
        (the active one is updated in place and closed when the residuals clear).

        A residual along the payload column is a payload change when the identified mass has
        moved by ``PAYLOAD_MIN`` kg when it clears, else a push along the same pattern (a
        downward force near the tool): a collision. One that leaves the column while young is
        that push, unless its part along the column rose and fell as a step's
        (``STEP_PEAK``, ``STEP_DECAY``): then a payload change, and the departure a new
        detection."""
        self._m_hat, self._now = m_hat, t
        threshold = self.threshold
        if threshold is None:
            self._learn(t, r, w)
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
            if active.kind == "payload" and self._departs(r, phi_m, ratio):
                return self._departed(t, r, u, (ratio, crossed), phi_m, active)
            self._continue(t, r, u, ratio, crossed, active)
            return None
        if not (crossed > 1.0).any() or t < self._hold_until:
            return None
        if self._reopens(t, r, phi_m) or self._residue(ratio, crossed):
            return None
        return self._open(t, r, u, ratio, phi_m)

    def quiet(self, t: float, stacked: Array, m_hat: float = 0.0) -> bool:
        """Whether the sample at ``t`` needs no :meth:`step` (it would return None and change
        nothing): thresholds set, nothing open or pending, and ``stacked`` under them — r, or
        [r; w] when thresholds on w are set (what
        :meth:`~smc_pin.control.momentum.DecoupledResidual.stacked` gives). Records ``t`` and
        ``m_hat`` as :meth:`step` does; False (also on a NaN): call :meth:`step`."""
        self._m_hat, self._now = m_hat, t
        threshold, th_w = self.threshold, self.threshold_decoupled
        if self.active is not None or self._pending or threshold is None:
            return False
        limits = threshold if th_w is None else self._limits(threshold, th_w)
        return len(limits) == len(stacked) and _under(stacked, limits)

    def _limits(self, threshold: Array, th_w: Array | None) -> Array:
        """The thresholds of r, and of w when set, stacked (once for each pair set: learnt or
        given, a user may replace them)."""
        if th_w is None:
            return threshold
        stacked = self._stacked
        if stacked[0] is not threshold or stacked[1] is not th_w:
            self._stacked = stacked = (threshold, th_w, np.concatenate((threshold, th_w)))
        return stacked[2]

    def _over(self, r: Array, w: Array | None, threshold: Array, th_w: Array | None) -> bool:
        """Whether r, or w, may exceed its threshold on some joint (True on a NaN: the caller
        tests each joint)."""
        if th_w is None or w is None:
            return not _under(r, threshold)
        return not _under(np.concatenate((r, w)), self._limits(threshold, th_w))

    def _learn(self, t: float, r: Array, w: Array | None) -> None:
        """The warm-up: the floors of r (and w) per joint, the thresholds set at its end."""
        start, end = self.warmup
        if t >= start:
            np.maximum(self._floor, np.abs(r), out=self._floor)
            if w is not None and self.decoupled:
                np.maximum(self._floor_w, np.abs(w), out=self._floor_w)
        if t >= end:
            self.threshold = np.maximum(self.factor * self._floor, self.min_threshold)
            if self.decoupled and self._floor_w.any():
                self.threshold_decoupled = np.maximum(
                    self.factor * self._floor_w, self.min_threshold
                )

    def _departed(
        self, t: float, r: Array, u: Array, shares: tuple[Array, Array], phi_m: Array | None,
        d: Detection,
    ) -> Detection | None:  # fmt: skip
        """The residual left the payload column while a payload detection lasts: a new
        detection (returned) on a settled payload change, or after one that re-opened (the
        collision dates from the re-opening); else the same event, a collision. ``shares``:
        |r| and the larger of |r| and |w| over their thresholds."""
        ratio, crossed = shares
        if t - d.t >= PAYLOAD_CONFIRM:  # a new fault on a settled payload change
            self._close(t, d)
            return self._open(t, r, u, ratio, phi_m)
        if self._reopened is not None:
            # re-opened along the payload column after it had cleared, and off it now: the
            # payload change had ended, a collision started at the re-opening
            t_re, d.end_t = self._reopened
            self.active = None
            return self._open(t_re, r, u, ratio, phi_m)
        if self._stepped(d, r, phi_m):  # young, but a step's: a payload change, then a new fault
            self._close(t, d)
            return self._open(t, r, u, ratio, phi_m)
        over = np.flatnonzero(ratio > 1.0)  # young: the same event, not a payload
        j = int(over[-1]) if over.size else int(np.argmax(ratio))
        d.kind, d.joint, d.joint_name = "collision", j, self.joint_names[j]
        self._continue(t, r, u, ratio, crossed, d)
        return None

    def _reopens(self, t: float, r: Array, phi_m: Array | None) -> bool:
        """A crossing within ``REFRACTORY`` of the last detection's end is that fault's tail:
        the detection re-opens (not a sensor's; after a payload change, a crossing the
        identifier's columns do not explain is something new)."""
        last = self._last
        if last is None or t >= self._quiet_until or last.kind == "sensor":
            return False
        if last.kind == "payload" and not self._explained(r, phi_m):
            return False
        self._reopened = (t, last.end_t) if last.kind == "payload" else None
        last.end_t = None
        self.active = last
        return True

    def _residue(self, ratio: Array, crossed: Array) -> bool:
        """Only w crossed, on the joint of an actuator fault already accommodated: what its
        identified gain leaves (w weighs a single joint's torque by H_jj (H⁻¹)_jj ≥ 1), not a
        new fault. The actuator's detection re-opens, its gain refined again."""
        d = self._actuator
        if d is None or d.kind != "actuator" or (ratio > 1.0).any():
            return False
        if int(np.argmax(crossed)) != d.joint:
            return False
        d.end_t = None
        self.active = self._last = d
        self._restart_fit()
        return True

    def _restart_fit(self) -> None:
        """The actuator fit starts anew (the sums, the peak, the lagged torque): a step of the
        gain, from the accommodation or the re-opening of its detection."""
        self._run = 0
        self._peak = np.zeros(self.n)
        self._fit.restart()

    def withdraw_since(self, t0: float) -> Detection | None:
        """The active detection, when it opened at ``t0`` or later: dropped (a sensor fault
        found since caused it) and returned; None otherwise."""
        d = self.active
        if d is None or d.t < t0:
            return None
        self.active = self._last = None
        self._pending = [p for p in self._pending if p[0] is not d]
        return d

    def hold_off(self, until: float) -> None:
        """Open no detection before ``until`` (s): the observer re-anchored after a sensor
        fault, the residual settling."""
        self._hold_until = max(self._hold_until, until)

    def _open(
        self, t: float, r: Array, u: Array, ratio: Array, phi_m: Array | None
    ) -> Detection | None:
        """A new detection at ``t``: isolated to the most distal joint above threshold on r
        (or, when only w crossed, provisionally to r's largest share until a joint crosses)."""
        above = ratio > 1.0
        self._isolated = bool(above.any())
        joint = int(np.flatnonzero(above)[-1]) if self._isolated else int(np.argmax(ratio))
        kind = "payload" if self._along(r, phi_m) else "collision"
        if kind == "payload" and t < self._quiet_until:
            return None  # the identifier re-converging after a fault, not a new payload
        self.active = Detection(
            t=t, kind=kind, joint=None if kind == "payload" else joint,
            joint_name=None if kind == "payload" else self.joint_names[joint],
            magnitude=float(abs(r[joint])),
        )  # fmt: skip
        self._last = self.active
        self._reopened = None
        self._m_before = self._m_hat
        self._peak = np.abs(r).copy()
        self._run = 1
        # the first actuator test, ``persist`` after r crossed (None: r has not crossed yet)
        self._first = self.persist_samples if self._isolated else None
        self._fit.start(r, u)
        self._departing = 0
        self._along_peak = (0.0, t)
        return self.active

    def _continue(
        self, t: float, r: Array, u: Array, ratio: Array, crossed: Array, d: Detection
    ) -> None:
        self._run += 1
        np.maximum(self._peak, np.abs(r), out=self._peak)
        self._fit.add(r, u)
        if d.kind == "collision" and d.joint is not None:
            above = np.flatnonzero(ratio > 1.0)
            if not self._isolated and above.size:
                # opened by w, r crosses now: isolated here, tested for an actuator from here
                d.joint = int(above[-1])
                d.joint_name = self.joint_names[d.joint]
                self._isolated = True
                self._fit.rebase(r)
                self._first = self._run + self.persist_samples - 1
            elif self._run <= self.isolation_samples:
                if above.size and above[-1] > d.joint:
                    # a more distal joint crossed as the contact builds up: the link is further
                    # out (later, the loop's own response spreads residual over the arm)
                    d.joint = int(above[-1])
                    d.joint_name = self.joint_names[d.joint]
                elif not self._isolated:
                    assert self.threshold is not None
                    d.joint = int(np.argmax(self._peak / self.threshold))
                    d.joint_name = self.joint_names[d.joint]
            d.magnitude = float(self._peak[d.joint])
            self._actuator_window(d, r)
        if np.all(crossed < self.hysteresis):
            self._close(t, d)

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

    def _actuator_window(self, d: Detection, r: Array) -> None:
        """The actuator test of a collision detection: ``persist`` after r crossed, and again
        over each ``persist`` window once it has lasted ``LASTING``."""
        fit = self._fit
        fit.track_peak(r)
        run, p, first = self._run, self.persist_samples, self._first
        if first is not None and run <= first:
            if run == first - p + p // 2:
                fit.snapshot_half()
            if run == first:
                self._classify_actuator(d, np.abs(r))
            return
        if run < self.lasting_samples or d.details.get("undone"):
            return
        w = (run - self.lasting_samples) % p  # samples into the window
        if w == 0:
            if run > self.lasting_samples:
                self._classify_actuator(d, fit.win_peak)
                if d.kind != "collision":
                    return
            # a new window: the sums restart (the lagged torque runs on)
            fit.new_window(r)
        elif w == p // 2:
            fit.snapshot_half()

    def _close(self, t: float, d: Detection) -> None:
        d.end_t = t
        self.active = None
        self._quiet_until = t + REFRACTORY
        if d.kind == "payload" and all(p[0] is not d for p in self._pending):
            # confirmed once the identified mass has had time to settle
            self._pending.append((d, max(t, d.t + PAYLOAD_CONFIRM), self._m_before,
                                  self._peak.copy()))  # fmt: skip

    def _confirm_payload(self, d: Detection, _t: float, m_before: float, peak: Array) -> None:
        """A payload detection whose identified mass came back is a push along the payload's
        pattern (a downward force near the tool): a collision, isolated from its peaks."""
        change = self._m_hat - m_before
        if abs(change) >= PAYLOAD_MIN:
            d.magnitude = float(change)
            return
        assert self.threshold is not None
        above = np.flatnonzero(peak > self.threshold)
        j = int(above[-1]) if above.size else int(np.argmax(peak / self.threshold))
        d.kind, d.joint, d.joint_name = "collision", j, self.joint_names[j]
        d.magnitude = float(peak[j])

    def _departs(self, r: Array, phi_m: Array | None, ratio: Array) -> bool:
        """While a payload detection lasts: the residual above threshold and off the payload
        column for ``DEPART`` samples in a row (something else happens)."""
        if phi_m is not None:
            along = _column_part(r, phi_m)
            if along > self._along_peak[0]:
                self._along_peak = (along, self._now)
        if ratio.max() > 1.0 and not self._along(r, phi_m):
            self._departing += 1
        else:
            self._departing = 0
        return self._departing >= DEPART

    def _stepped(self, d: Detection, r: Array, phi_m: Array | None) -> bool:
        """Whether a payload detection's residual along φ_m rose as a step's does (its peak
        within ``STEP_PEAK`` time constants of the onset) and has fallen since (``r`` now at
        most ``STEP_DECAY`` of the peak): a payload change, whatever follows it."""
        peak, when = self._along_peak
        if phi_m is None or not peak > 0.0:
            return False
        lag = self.residual_lag
        constant = self.period / -math.log(1.0 - lag) if lag < 1.0 else self.period
        return when - d.t <= STEP_PEAK * constant and _column_part(r, phi_m) <= STEP_DECAY * peak

    def actuator_refit(self) -> float | None:
        """While an actuator fault is active: every ``REFIT`` s, the gain still missing since the
        last call (g' = 1 + Σ r_j u_j / Σ u_j² of the torque the controller now believes acts),
        for the controller to fold into its accommodation; None in between, or when the window
        is not explained by a gain (R² below ``ACTUATOR_FIT``) or asks for more than a
        ``REFIT_STEP`` correction (the loop's own transient after the accommodation). When the
        window refutes the fault (:func:`~smc_pin.control.actuator_fit.refuted`, or the joint
        rings: :func:`~smc_pin.control.actuator_fit.rings`), ``details["refuted"]`` is set: the
        controller undoes the accommodation and the detection is a collision."""
        d = self.active
        if d is None or d.kind != "actuator" or d.joint is None:
            return None
        if self._run < self.refit_samples:
            return None
        j = d.joint
        c, explained = self._fit.share(j), self._fit.explained(j)
        if (c is not None and refuted(c, d.details.get("c", 0.0))) or rings(
            self._fit.rms(j), d.details.get("rms", math.inf), explained
        ):
            d.details["refuted"] = True  # not an actuator: a collision
            return None
        self._restart_fit()  # the accommodation changed the gain: a new step
        if c is None or explained < ACTUATOR_FIT:
            return None
        return float(min(max(1.0 + c, 1.0 / REFIT_STEP), REFIT_STEP))

    def _classify_actuator(self, d: Detection, size: Array) -> None:
        """The actuator test (:meth:`ActuatorFit.classify`, ``size`` the residual now or the
        window's peak): an actuator fault of joint j delivering g times its command, the
        detection re-classified and its fit restarted for the accommodation."""
        assert self.threshold is not None
        found = self._fit.classify(self.threshold, size)
        if found is None:
            return
        j, g = found
        d.kind, d.joint, d.joint_name = "actuator", j, self.joint_names[j]
        self._actuator = d
        d.magnitude = g
        d.details["peak"] = float(self._peak[j])
        d.details["c"] = g - 1.0  # r_j / u_j before the accommodation
        d.details["rms"] = self._fit.rms(j)  # the residual's size before it
        self._restart_fit()  # the accommodation changed the gain: a new step

    def _explained(self, r: Array, phi_m: Array | None) -> bool:
        """Whether r lies in the span of the payload column and B_d (the share of its norm
        there at least ``alignment``): what m̂_p and d̂ re-converging leave. On an arm with as
        many joints as columns everything does."""
        if phi_m is None:
            return False
        columns = np.column_stack([phi_m, self._b_d])
        coef = np.linalg.lstsq(columns, r, rcond=None)[0]
        norm = float(np.linalg.norm(r))
        return norm > 0 and float(np.linalg.norm(columns @ coef)) >= self.alignment * norm

    def _along(self, r: Array, phi_m: Array | None) -> bool:
        if phi_m is None:
            return False
        denom = math.sqrt(float(r.dot(r)) * float(phi_m.dot(phi_m)))
        return denom > 0 and abs(float(r.dot(phi_m))) / denom >= self.alignment


def _column_part(r: Array, phi_m: Array) -> float:
    """|r · φ_m| / |φ_m|: the size of r's part along the payload column (N·m)."""
    return abs(float(r.dot(phi_m))) / max(math.sqrt(float(phi_m.dot(phi_m))), 1e-300)


def _under(x: Array, limits: Array) -> bool:
    """Whether |x| ≤ ``limits`` on every element, as a Python max over the list (numpy's
    reductions cost several elementwise operations on an arm's few joints). A NaN is not above
    its limit, as in ``np.abs(x) > limits``; first in x, it makes the answer False (a caller
    then tests each element)."""
    return max((np.abs(x) - limits).tolist()) <= 0.0
