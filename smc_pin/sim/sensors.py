"""Measurement realism on the simulation side: noise, encoder quantisation and control delay.
Each is off unless configured. (The filtered-difference velocity source is the controller's own:
:mod:`smc_pin.control.velocity`.)"""

from __future__ import annotations

from collections import deque

import numpy as np

from smc_pin.dynamics.interface import Array


class PositionSensor:
    """q_measured = quantise(q + N(0, std²)): Gaussian noise (seeded), then encoder counts."""

    def __init__(self, noise_std: Array, quantization: Array, seed: int = 0) -> None:
        self.noise_std = np.asarray(noise_std, dtype=np.float64)
        self.quantization = np.asarray(quantization, dtype=np.float64)
        if np.any(self.noise_std < 0) or np.any(self.quantization < 0):
            raise ValueError("sensor noise_std and quantization must be >= 0")
        self.rng = np.random.default_rng(seed)
        self._quantize = bool(np.any(self.quantization > 0))
        self._step = np.where(self.quantization > 0, self.quantization, 1.0)

    def measure(self, q: Array) -> Array:
        y = q + self.noise_std * self.rng.standard_normal(q.shape)
        if self._quantize:
            y = np.where(self.quantization > 0, np.round(y / self._step) * self._step, y)
        return y


class DelayLine:
    """A control delay of ``periods`` whole sampling periods: the torque computed at sample k is
    applied at sample k + periods (zero torque before the first one arrives)."""

    def __init__(self, periods: int, n: int) -> None:
        if periods < 0:
            raise ValueError("delay must be a whole number of periods >= 0")
        self.periods = int(periods)
        self.queue: deque[Array] = deque(np.zeros(n) for _ in range(self.periods))

    @property
    def next(self) -> Array | None:
        """The torque the next :meth:`push` returns (None without delay): it was computed
        ``periods`` samples ago, so it is known before this sample's torque is."""
        return self.queue[0] if self.periods else None

    def push(self, u: Array) -> Array:
        if self.periods == 0:
            return u
        self.queue.append(u)
        return self.queue.popleft()
