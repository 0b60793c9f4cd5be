"""What the controller side detects: a fault (:class:`Detection`, from
:class:`~smc_pin.control.detection.FaultDetector` and the measurement checks), and on-line
payload changes (a grasp, a release) from the estimate m̂_p alone (:class:`PayloadChangeDetector`).

The detector compares the estimate, smoothed over ``smoothing`` seconds, with its value
``window`` seconds earlier. A change of at least ``threshold`` kg within the window, and at
least ``noise_factor`` times the estimate's usual wander within a window (learnt over about a
second while nothing happens: a noisy estimate must move further to be believed), is an
event; slow drifts (a payload that decays over seconds) move the estimate far less within one
window and are not events. It stays quiet until the estimate has first settled (the start-up
transient from p̂(0) is not a payload change), and after an event until the estimate settles
again (its change within a window small for a whole window). A change must last a quarter of
a window to count (a burst of noise does not); the event's ``t`` is when it began to be seen,
its ``from`` the estimate a window before, its ``to`` the settled value after.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, get_args

from smc_pin.dynamics.interface import Array

DetectionKind = Literal["collision", "payload", "actuator", "sensor"]
DETECTION_KINDS: tuple[str, ...] = get_args(DetectionKind)


@dataclass
class Detection:
    """One detected fault.

    ``t``: when it was detected (s); ``kind``: one of :data:`DETECTION_KINDS`; ``joint``: the
    isolated joint (0-based, in the controller's joint order; None for a payload change, which
    loads them all) and ``joint_name``; ``magnitude``: the identified size, N·m for a collision
    (the peak of the identified external joint torque r over the joints; per joint in
    ``details["torque_peak"]``), the gain g for an actuator, kg for a payload
    (the change of m̂_p the residual implies, when the detector knows it), and for a sensor
    (its ``details["mode"]``: ``non-finite``, ``freeze`` or ``jump``) the number of bad
    samples, or the rad its measurement is off by (``offset``: a jump that lasted; ``step``: a
    step below ``jump``, or ``glitch`` when it lasted one sample); ``end_t``: when it cleared
    (None while it lasts); :attr:`classified_t`: when it took its kind.
    """

    t: float
    kind: str
    joint: int | None
    joint_name: str | None
    magnitude: float
    end_t: float | None = None
    details: dict[str, Any] = field(default_factory=dict)

    @property
    def classified_t(self) -> float:
        """When the detection took the kind it has now (s): ``t`` unless it changed since (a
        collision classified an actuator fault or an actuator's bias, a payload change found a
        collision, an actuator fault refuted): its reaction and accommodation date from then."""
        return float(self.details.get("classified", self.t))

    def take_torque_peak(self, peak: Array) -> None:
        """A collision's identified external torque: the residual's peak per joint over the
        detection (``details["torque_peak"]``, N·m) and its largest (``magnitude``), the
        quantity the true contact's is measured by (its peak over the joints)."""
        self.details["torque_peak"] = peak.tolist()
        self.magnitude = float(peak.max())

    def as_dict(self) -> dict[str, Any]:
        """The record ``summary.json`` lists (a sensor detection's with its ``mode``)."""
        out = {
            "t": self.t, "kind": self.kind, "joint": self.joint, "joint_name": self.joint_name,
            "magnitude": self.magnitude, "end_t": self.end_t, "classified_t": self.classified_t,
        }  # fmt: skip
        if self.kind == "sensor":
            out["mode"] = self.details.get("mode")
        return out


@dataclass
class PayloadEvent:
    t: float  # s, when the change was detected
    from_mass: float  # kg, the settled estimate before
    to_mass: float  # kg, the settled estimate after

    def as_dict(self) -> dict[str, float]:
        return {"t": self.t, "from": self.from_mass, "to": self.to_mass}


class PayloadChangeDetector:
    """State ``events`` (a list of :class:`PayloadEvent`) and ``armed`` (whether a change would
    now be reported).

    A change is reported once the estimate has settled at its new level, dated at the sample
    it started (``t``), and only when both levels are physical: a level whose unprojected
    value (``m_raw``, smoothed) lies more than ``threshold`` beyond ``[m_min, m_max]`` is not a
    mass but a model error that the projection hides (the shipped two-link with its 10% error
    swings to the bound 0 and back, which is no payload leaving and returning). The estimate's
    transient between the levels may leave the bounds.
    """

    def __init__(
        self, *, period: float, threshold: float = 0.3, window: float = 0.2,
        smoothing: float = 0.02, noise_factor: float = 6.0, m_min: float = 0.0,
        m_max: float = math.inf,
    ) -> None:  # fmt: skip
        if not (threshold > 0 and window > 0 and smoothing > 0):
            raise ValueError("events: threshold, window and smoothing must be positive")
        self.period = float(period)
        self.threshold = float(threshold)
        self.lag = max(1, int(round(window / period)))
        self.alpha = 1.0 - math.exp(-self.period / smoothing)
        self.noise_factor = float(noise_factor)
        self.confirm = max(1, self.lag // 4)  # samples a change must last to be one
        self._wander_alpha = 1.0 - math.exp(-self.period / 1.0)  # over about a second
        self.low, self.high = float(m_min) - self.threshold, float(m_max) + self.threshold
        self.reset()

    def reset(self) -> None:
        self.events: list[PayloadEvent] = []
        self.armed = False
        self._smooth: float | None = None
        self._raw: float | None = None
        self._history: deque[float] = deque(maxlen=self.lag + 1)
        self._raw_history: deque[float | None] = deque(maxlen=self.lag + 1)
        self._settling = True  # waiting for the estimate to settle (start-up, after a change)
        self._quiet = 0  # consecutive quiet samples while settling
        self._quiet_sum = 0.0
        self._wander = 0.0  # mean |change within a window| while armed and quiet
        self._crossed: tuple[float, float, float] | None = None  # (t, before, sign) of a crossing
        self._persist = 0
        self._pending: PayloadEvent | None = None  # a change waiting for its new level
        self._physical = True  # the level before the pending change was a mass

    def step(self, t: float, m_hat: float, m_raw: float | None = None) -> PayloadEvent | None:
        """One sample of the estimate (and of its unprojected value, when there is one); returns
        the event reported now, if any."""
        s = m_hat if self._smooth is None else self._smooth + self.alpha * (m_hat - self._smooth)
        self._smooth = s
        if m_raw is not None and math.isfinite(m_raw):  # (NaN: not solved yet)
            raw = m_raw if self._raw is None else self._raw + self.alpha * (m_raw - self._raw)
            self._raw = raw
        history = self._history
        history.append(s)
        self._raw_history.append(self._raw)
        if len(history) <= self.lag:
            return None
        change = s - history[0]
        if self._settling:
            # settled: the change within a window stays small for a whole window
            quiet = abs(change) < 0.25 * self.threshold
            self._quiet = self._quiet + 1 if quiet else 0
            self._quiet_sum = self._quiet_sum + abs(change) if quiet else 0.0
            if self._quiet >= self.lag:
                return self._settled(s)
            return None
        # the estimate's own wander within a window, learnt while nothing happens: a noisy
        # estimate needs a larger change to be believed
        if abs(change) >= max(self.threshold, self.noise_factor * self._wander):
            if self._crossed is None:  # the first sample of a possible change
                self._crossed = (t, history[0], math.copysign(1.0, change))
                self._physical = self._is_mass(self._raw_history[0])  # the level before
            t0, before, sign = self._crossed
            self._persist = self._persist + 1 if math.copysign(1.0, change) == sign else 0
            if self._persist >= self.confirm:  # it lasted: a change, not a noise burst
                self._pending = PayloadEvent(t=t0, from_mass=before, to_mass=math.nan)
                self._settling, self.armed, self._quiet = True, False, 0
                self._crossed, self._persist = None, 0
            return None
        self._crossed, self._persist = None, 0
        self._wander += self._wander_alpha * (abs(change) - self._wander)
        return None

    def _is_mass(self, raw: float | None) -> bool:
        return raw is None or self.low <= raw <= self.high

    def _settled(self, level: float) -> PayloadEvent | None:
        """The estimate settled: arm again; a pending change between physical levels is one."""
        self._settling = False
        self.armed = True
        self._wander = max(self._wander, self._quiet_sum / self._quiet)
        event, self._pending = self._pending, None
        if event is None or not (self._physical and self._is_mass(self._raw)):
            return None
        event.to_mass = level
        self.events.append(event)
        return event

    def scan(
        self, t: Sequence[float] | Array, m_hat: Sequence[float] | Array,
        m_raw: Sequence[float] | Array | None = None,
    ) -> list[int]:  # fmt: skip
        """From the start (:meth:`reset`), :meth:`step` over a recorded estimate: the samples at
        which an event was reported (``events`` holds them). The same events as on-line."""
        self.reset()
        raw = [None] * len(t) if m_raw is None else [float(x) for x in m_raw]
        return [k for k, (tk, mk, rk) in enumerate(zip(t, m_hat, raw, strict=True))
                if self.step(float(tk), float(mk), rk) is not None]  # fmt: skip
