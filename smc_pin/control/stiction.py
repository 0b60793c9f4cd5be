"""The residual's part a joint's dry friction may leave near a velocity reversal: not a fault.

A model's dry friction F_c tanh(v / v_s) changes sign smoothly through v = 0; a real joint's
(or MuJoCo's ``frictionloss``) sticks there, holding any torque in [−F_c, F_c] until the
applied torque breaks it free. Around each reversal the momentum residual then carries up to
F_c of torque the model misses and no fault made (on the calibrated ``ur5_mujoco``: 0.5–2 N·m
on joints whose fault-free thresholds are 0.4–0.8 N·m). :class:`StictionAllowance` gives the
fault detector the residual with that band removed on a joint while its velocity is within
``band`` of zero, and for a few of the residual's time constants after (r lags the torque it
integrates); elsewhere the residual is unchanged. The price: a contact on a joint at a
reversal is seen only beyond its joint's F_c, and its identified torque is F_c short.
"""

from __future__ import annotations

import numpy as np

from smc_pin.dynamics.interface import Array


class StictionAllowance:
    """Per joint, the residual a reversal's dry friction may leave, removed.

    Args:
        dry_friction: F_c per joint (N·m), the model's dry friction (zero: none allowed).
        band: rad/s, the speed below which a joint may stick.
        residual_lag: the residual's first-order factor per sample (1 − e^{−K_O T}): the
            allowance decays at this rate once the joint has left the band.
    """

    def __init__(self, dry_friction: Array, *, band: float, residual_lag: float) -> None:
        if not band > 0:
            raise ValueError(f"stiction band must be positive (rad/s), got {band}")
        if not 0 < residual_lag <= 1:
            raise ValueError(f"residual_lag must be in (0, 1], got {residual_lag}")
        self.dry_friction = np.asarray(dry_friction, dtype=np.float64).copy()
        if np.any(~(self.dry_friction >= 0)):
            raise ValueError("dry_friction: every value must be >= 0 (N·m)")
        self.band, self.keep = float(band), 1.0 - float(residual_lag)
        self._dry = self.dry_friction.tolist()
        self.reset()

    def reset(self) -> None:
        self._allowance = [0.0] * len(self.dry_friction)
        self._any = False  # some allowance left

    @property
    def allowance(self) -> Array:
        """N·m per joint removed from the residual at the last sample."""
        return np.array(self._allowance)

    def step(self, v: Array, r: Array) -> Array:
        """The residual ``r`` with each joint's allowance removed (toward zero, never across
        it), given the joints' velocity ``v``; ``r`` itself when no joint is near a reversal
        or still within its allowance's decay. (On Python floats: on an arm's few joints a
        loop costs less than the dozen numpy calls of the same arithmetic.)"""
        band = self.band
        speeds = v.tolist()
        if not self._any and min(map(abs, speeds)) >= band:  # (a C-level map: no generator)
            return r
        keep, allowance, out = self.keep, self._allowance, r.tolist()
        left = False
        for j, (x, fc) in enumerate(zip(speeds, self._dry, strict=True)):
            # F_c near the reversal (the decayed allowance is below it), else the decay
            a = fc if -band < x < band else keep * allowance[j]
            if a < 1e-6 * fc:  # decayed: gone
                a = 0.0
            allowance[j] = a
            if a > 0.0:
                left = True
                rj = out[j]
                out[j] = rj - a if rj > a else (rj + a if rj < -a else 0.0)
        self._any = left
        return np.array(out)
