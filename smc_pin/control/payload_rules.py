"""When a residual along the payload column is a payload change: the rules of
:class:`~smc_pin.control.detection.FaultDetector` about the payload column φ_m (a grasp loads every
joint as a mass at the payload frame does), a mixin of the detector over its state.

A detection whose residual lies along φ_m is a payload change once the identified mass has
moved (``PAYLOAD_MIN`` kg, ``PAYLOAD_CONFIRM`` s after its onset), the way and by at least
``PAYLOAD_SHARE`` of the change the residual's peak along the column implied, else a push
along the same pattern. A residual leaving the column while the detection lasts (``DEPART``
samples off it) is something else; while the detection is young, a step's shape along the
column (``STEP_PEAK``, ``STEP_DECAY``) says the payload change stands. A crossing just after a
detection cleared re-opens it, unless after a payload change the identifier's columns do not
explain it.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from smc_pin.control.anchored import AnchoredResidual
from smc_pin.control.events import Detection
from smc_pin.dynamics.interface import Array

#: kg the identified mass must have moved for a residual along the payload column to be a payload,
#: PAYLOAD_CONFIRM s after its onset (at least when it clears)
PAYLOAD_MIN, PAYLOAD_CONFIRM = 0.1, 0.5
#: share of the mass change the residual's peak along the payload column implies that the
#: identified mass must have moved by, the same way, for a payload: a grasp's residual is the
#: mass the identifier has not yet taken (at most the change it then takes), a push's is its
#: force, which the identified mass gives back when it ends
PAYLOAD_SHARE = 0.5
#: samples off the payload column, above threshold, that end a payload detection for a new one
DEPART = 3
#: a young payload detection whose residual along the payload column peaked within this many of
#: the residual's time constants (1/K_O) of its onset and has since fallen to ``STEP_DECAY`` of
#: that peak saw a step (a grasp: the residual's lag rising, the identifier taking it): its
#: residual leaving the column then is a new fault, not a push that looked like a payload (whose
#: residual follows the push's rise)
STEP_PEAK, STEP_DECAY = 3.0, 0.8


class PayloadRules:
    """The payload column's rules (see the module); the state is the detector's."""

    joint_names: list[str]
    reclassified: list[Detection]
    period: float
    alignment: float
    residual_lag: float
    threshold: Array | None
    active: Detection | None
    _last: Detection | None
    _reopened: tuple[float, float | None] | None
    _low: Array
    _fallen: bool
    #: |r|'s peak over a detection's first ``ISOLATION`` s
    _onset_peak: Array
    _isolated: bool
    _quiet_until: float
    _now: float
    _m_hat: float
    _departing: int
    _along_peak: tuple[float, float]
    _b_d: Array
    _after_payload: list[tuple[Detection, Detection]]
    _anchored: AnchoredResidual
    _estimate: Array | None
    _run: int
    _first: int | None
    persist_samples: int
    # the detector's own steps (see FaultDetector)
    _open: Callable[[float, Array, Array, Array, Array | None], Detection | None]
    _close: Callable[[float, Detection], None]
    _continue: Callable[[float, Array, Array, Array, Array, Detection, Array], None]
    _rebase_fits: Callable[[Array], None]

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
        # (a payload's r against the estimate it re-opens on)
        self._anchored.start(self._estimate if last.kind == "payload" else None)
        self._low.fill(t)  # (a rise from here may be a new fault's: see _another_crossing)
        self._fallen = True
        return True

    def _confirm_payload(
        self, d: Detection, _t: float, m_before: float, peak: Array, onset: Array
    ) -> None:
        """A payload detection whose identified mass came back, or moved less than
        ``PAYLOAD_SHARE`` of what the residual's peak along the column implied (or the other
        way), is a push along the payload's pattern (a downward force near the tool): a
        collision, isolated from its peaks over its first ``ISOLATION`` s (``onset``; the
        identifier took part of it for a payload since, and spread the rest over the arm)."""
        change = self._m_hat - m_before
        implied = d.details.get("residual_mass")  # kg, at r's peak along the column
        followed = implied is None or (
            change * implied > 0 and abs(change) >= PAYLOAD_SHARE * abs(implied)
        )
        after = [x for x in self._after_payload if x[0] is d]
        self._after_payload = [x for x in self._after_payload if x[0] is not d]
        if abs(change) >= PAYLOAD_MIN and followed:
            d.magnitude = float(change)
            return
        assert self.threshold is not None
        d.take_torque_peak(peak)
        self._found_collision(d, self._now, onset / self.threshold, peak / self.threshold)
        for _, later in after:
            # opened in its refractory as something new because it was a payload's (a step's
            # fall, or a crossing the identifier's columns did not explain): a collision's
            # would have re-opened it, the push's tail
            if later.kind == "collision":
                later.details["tail_of"] = d.t

    def _found_collision(self, d: Detection, when: float, *shares: Array) -> bool:
        """The payload detection ``d`` found a collision at ``when``, isolated to the most
        distal joint whose share of its threshold passes 1 in the first of ``shares`` where one
        does, else to the largest share of the last; whether one did."""
        j, found = int(np.argmax(shares[-1])), False
        for share in shares:
            above = np.flatnonzero(share > 1.0)
            if above.size:
                j, found = int(above[-1]), True
                break
        d.kind, d.joint, d.joint_name = "collision", j, self.joint_names[j]
        d.details["classified"] = when
        self.reclassified.append(d)
        return found

    def _departed(
        self, t: float, r: Array, u: Array, shares: tuple[Array, Array], phi_m: Array | None,
        d: Detection, seen: Array,
    ) -> Detection | None:  # fmt: skip
        """The residual left the payload column while a payload detection lasts: a new
        detection (returned) on a settled payload change, or after one that re-opened (the
        collision dates from the re-opening); else the same event, a collision. ``shares``:
        |r| and the larger of |r| and |w| over their thresholds; ``seen``: r against the
        estimate the detection opened on (what it is isolated on)."""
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
        # young: the same event, not a payload; isolated from its first ``ISOLATION`` s, as a
        # collision is (since, the identifier took part of it for a payload, and what it left
        # over the arm crosses on joints the contact does not load)
        assert self.threshold is not None
        now = ratio if seen is r else np.abs(seen) / self.threshold
        crossed_r = self._found_collision(d, t, self._onset_peak / self.threshold, now)
        self._isolated = self._isolated or crossed_r  # (r has crossed)
        if (ratio > 1.0).any() and (self._first is None or self._run >= self._first):
            # the first actuator test (and the early peak the whole detection's test reads)
            # was a payload's to skip: tested from here, as a detection w opened is once r crosses
            self._rebase_fits(r)
            self._first = self._run + self.persist_samples
        self._continue(t, r, u, ratio, crossed, d, seen)
        return None

    def _departs(self, r: Array, phi_m: Array | None, ratio: Array) -> bool:
        """While a payload detection lasts: the residual above threshold and off the payload
        column for ``DEPART`` samples in a row (something else happens)."""
        if phi_m is not None:
            along = _column_part(r, phi_m)
            if along > self._along_peak[0]:
                self._along_peak = (along, self._now)
                if self.active is not None and self._reopened is None:
                    # the change the detection's own rise implies (a contact's tail that
                    # re-opened it is no part of the grasp)
                    self.active.details["residual_mass"] = implied_mass(r, phi_m)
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


def implied_mass(r: Array, phi_m: Array) -> float:
    """r·φ_m / |φ_m|²: the payload mass change r's part along the payload column stands for
    (kg; the identifier's columns have the residual's sign: a grasp's r is +Δm φ_m)."""
    return float(r.dot(phi_m)) / max(float(phi_m.dot(phi_m)), 1e-300)


def _column_part(r: Array, phi_m: Array) -> float:
    """|r · φ_m| / |φ_m|: the size of r's part along the payload column (N·m)."""
    return abs(float(r.dot(phi_m))) / max(math.sqrt(float(phi_m.dot(phi_m))), 1e-300)
