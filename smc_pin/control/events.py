"""On-line detection of payload changes (a grasp, a release) from the estimate m̂_p alone.

The detector compares the estimate, smoothed over ``smoothing`` seconds, with its value
``window`` seconds earlier. A change of at least ``threshold`` kg within the window is an
event; slow drifts (a payload that decays over seconds) move the estimate far less within one
window and are not events. It stays quiet until the estimate has first settled (the start-up
transient from p̂(0) is not a payload change), and after an event until the estimate settles
again (its change within a window small for a whole window); the event's ``to`` is the settled
value, its ``t`` the time the change was detected.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass


@dataclass
class PayloadEvent:
    t: float  # s, when the change was detected
    from_mass: float  # kg, the settled estimate before
    to_mass: float  # kg, the settled estimate after

    def as_dict(self) -> dict[str, float]:
        return {"t": self.t, "from": self.from_mass, "to": self.to_mass}


class PayloadChangeDetector:
    """State ``events`` (a list of :class:`PayloadEvent`, the last one's ``to`` filled in once
    the estimate has settled) and ``armed`` (whether a change would now be reported)."""

    def __init__(
        self, *, period: float, threshold: float = 0.3, window: float = 0.2,
        smoothing: float = 0.02,
    ) -> None:  # fmt: skip
        if not (threshold > 0 and window > 0 and smoothing > 0):
            raise ValueError("events: threshold, window and smoothing must be positive")
        self.period = float(period)
        self.threshold = float(threshold)
        self.lag = max(1, int(round(window / period)))
        self.alpha = 1.0 - math.exp(-self.period / smoothing)
        self.reset()

    def reset(self) -> None:
        self.events: list[PayloadEvent] = []
        self.armed = False
        self._smooth: float | None = None
        self._history: deque[float] = deque(maxlen=self.lag + 1)
        self._settling = True  # waiting for the estimate to settle (start-up, after an event)
        self._quiet = 0  # consecutive quiet samples while settling
        self._before = 0.0

    def step(self, t: float, m_hat: float) -> PayloadEvent | None:
        """One sample of the raw estimate; returns the event detected now, if any."""
        s = m_hat if self._smooth is None else self._smooth + self.alpha * (m_hat - self._smooth)
        self._smooth = s
        history = self._history
        history.append(s)
        if len(history) <= self.lag:
            return None
        change = s - history[0]
        if self._settling:
            # settled: the change within a window stays small for a whole window
            self._quiet = self._quiet + 1 if abs(change) < 0.25 * self.threshold else 0
            if self._quiet >= self.lag:
                self._settling = False
                self.armed = True
                if self.events and math.isnan(self.events[-1].to_mass):
                    self.events[-1].to_mass = s
            return None
        if abs(change) >= self.threshold:
            event = PayloadEvent(t=t, from_mass=history[0], to_mass=math.nan)
            self.events.append(event)
            self._settling, self.armed, self._quiet = True, False, 0
            return event
        return None
