"""Measurement realism, in the sensor path: noise, encoder quantisation, control delay, and the
velocity sources a controller can be given. Each is off unless configured."""

from __future__ import annotations

import math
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


class FilteredDifference:
    """Velocity from the measured position: (q[k] − q[k−1]) / T through a first-order low-pass
    with cut-off ``cutoff_hz`` (exact discretisation). Starts at zero velocity."""

    def __init__(self, cutoff_hz: float, q0: Array) -> None:
        if not cutoff_hz > 0:
            raise ValueError("velocity cutoff_hz must be positive")
        self.cutoff_hz = float(cutoff_hz)
        self.q_prev = np.asarray(q0, dtype=np.float64).copy()
        self.value = np.zeros_like(self.q_prev)
        self._dt, self._alpha = 0.0, 0.0

    def step(self, q: Array, dt: float) -> Array:
        if dt != self._dt:
            self._dt, self._alpha = dt, 1.0 - math.exp(-2.0 * math.pi * self.cutoff_hz * dt)
        raw = (q - self.q_prev) / dt
        self.q_prev = q
        self.value = self.value + self._alpha * (raw - self.value)
        return self.value


class DelayLine:
    """A control delay of ``periods`` whole sampling periods: the torque computed at sample k is
    applied at sample k + periods (zero torque before the first one arrives)."""

    def __init__(self, periods: int, n: int) -> None:
        if periods < 0:
            raise ValueError("delay must be a whole number of periods >= 0")
        self.periods = int(periods)
        self.queue: deque[Array] = deque(np.zeros(n) for _ in range(self.periods))

    def push(self, u: Array) -> Array:
        if self.periods == 0:
            return u
        self.queue.append(u)
        return self.queue.popleft()
