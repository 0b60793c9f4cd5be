"""Diagonal gains given as a scalar or one value per joint."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from smc_pin.dynamics.interface import Array

GainLike = float | Sequence[float] | Array


def diag_gain(value: GainLike, n: int, name: str) -> Array:
    """The diagonal of a gain matrix as a float64 vector of length ``n``.

    Raises:
        ValueError: wrong length or a non-finite entry; the message names the gain.
    """
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"{name}: expected a scalar or {n} values (one per joint), got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: every value must be finite")
    return arr.copy()


def disturbance_map(b_d: Sequence[Sequence[float]] | Array | None, n: int, k: int) -> Array:
    """The n × k disturbance input map ``B_d``; ``None`` means one channel on every joint."""
    if b_d is None:
        if k != 1:
            raise ValueError(
                f"disturbance_input: with {k} disturbance channels give the {n} x {k} map"
            )
        return np.ones((n, 1))
    arr = np.asarray(b_d, dtype=np.float64)
    if arr.ndim == 1 and k == 1:
        arr = arr.reshape(n if arr.size == n else -1, 1)
    if arr.shape != (n, k):
        raise ValueError(
            f"disturbance_input: expected {n} x {k} (joints x channels), got shape {arr.shape}"
        )
    return arr


class GainAdaptation:
    """The λ-modification law of the paper's adaptive gains, ``θ' = −λ θ − ρ |s|`` (eqs. 3 and 4
    for the observer's Θ1, Θ2; eq. 15 for the controller's η), sampled by forward Euler:

        θ[k+1] = θ[k] − T (λ θ[k] + ρ |s[k]|) = (1 − T λ) θ[k] − T ρ |s[k]|

    ``lam`` and ``rho`` are arrays of the gain's shape; the two coefficient arrays of the right
    form are computed once per sampling period T.
    """

    def __init__(self, lam: Array, rho: Array) -> None:
        self.lam = np.asarray(lam, dtype=np.float64)
        self.rho = np.asarray(rho, dtype=np.float64)
        self._dt = 0.0  # the coefficients below are those of dt = 0
        self._decay, self._gain = np.ones_like(self.lam), np.zeros_like(self.rho)

    def rate(self, theta: Array, abs_s: Array) -> Array:
        """``θ' = −λ θ − ρ |s|``."""
        return -(self.lam * theta + self.rho * abs_s)

    def step(self, theta: Array, abs_s: Array, dt: float) -> Array:
        """θ after one forward-Euler step of length ``dt`` (a new array)."""
        if dt != self._dt:
            self._dt, self._decay, self._gain = dt, 1.0 - dt * self.lam, dt * self.rho
        return self._decay * theta - self._gain * abs_s
