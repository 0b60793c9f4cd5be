"""Velocity sources computed from the measured position alone (what a controller board has).

The observer's x̂2 is the paper's source; :class:`FilteredDifference` is the usual alternative.
"""

from __future__ import annotations

import math
from typing import Literal, get_args

import numpy as np

from smc_pin.dynamics.interface import Array

#: where the controller's velocity comes from: the observer's x̂2 (the paper), a filtered finite
#: difference of the measured q, or a velocity the caller measures (a tachometer; in simulation
#: the plant's true velocity)
VelocitySource = Literal["observer", "finite_difference", "measured"]
VELOCITY_SOURCES: tuple[str, ...] = get_args(VelocitySource)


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
