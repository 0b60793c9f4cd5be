"""Fault detection from the momentum residual: detection, isolation, classification and
identification (the pipeline of Haddadin, De Luca and Albu-Schäffer, 2017).

The momentum residual r (:class:`~smc_pin.control.momentum.MomentumResidual`, De Luca 2006) is,
per joint, the torque the model misses after the identified payload and disturbance
(y − φ_m m̂_p − B_d d̂, through a first-order lag of bandwidth K_O). Without a fault it stays at a
floor set by the model error, friction and noise; :class:`FaultDetector` learns that floor per
joint over a warm-up window (or is given thresholds) and then:

- **detects** a joint whose |r_j| crosses its threshold (hysteresis: it clears below
  ``hysteresis`` times the threshold);
- **isolates** a collision to the most distal joint above threshold (a contact on link i acts on
  joints 1..i only);
- **classifies**: ``payload`` when r lies along the payload column φ_m (a grasp loads every joint
  as a mass at the payload frame does: it is never a collision), ``actuator`` when the residual
  stays on one joint for ``persist`` seconds and is proportional to that joint's own torque
  (r_j ≈ (g − 1) u_j for an actuator delivering g times its command), ``collision`` otherwise;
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

from smc_pin.dynamics.interface import Array

DetectionKind = Literal["collision", "payload", "actuator", "sensor"]
DETECTION_KINDS: tuple[str, ...] = get_args(DetectionKind)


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
        persist: s a single-joint residual must last to be an actuator fault.
        alignment: |cos| between r and the payload column above which a detection is a payload.
    """

    def __init__(
        self, *, joint_names: Sequence[str], period: float,
        threshold: float | Sequence[float] | None = None, warmup: tuple[float, float] = (0.5, 1.5),
        factor: float = 4.0, min_threshold: float = 0.05, hysteresis: float = 0.5,
        persist: float = 0.1, alignment: float = 0.9,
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
        self.reset()

    def reset(self) -> None:
        """Back to learning the floor (or to the given thresholds), nothing detected."""
        self.threshold: Array | None = None if self.given is None else self.given.copy()
        self._floor = np.zeros(self.n)
        self.active: Detection | None = None
        self._peak = np.zeros(self.n)
        self._run = 0  # samples of the active detection
        self._ru = np.zeros(self.n)  # Σ r_j u_j and Σ u_j² while a detection lasts
        self._uu = np.zeros(self.n)

    @property
    def armed(self) -> bool:
        """Whether thresholds are set (after the warm-up, or given)."""
        return self.threshold is not None

    def step(self, t: float, r: Array, u: Array, phi_m: Array | None = None) -> Detection | None:
        """One sample of the residual ``r``, the torque ``u`` it was measured under and the
        payload column ``phi_m``; returns a detection that starts now, if any (the active one
        is updated in place and closed when the residuals clear)."""
        threshold = self.threshold
        if threshold is None:
            start, end = self.warmup
            if t >= start:
                np.maximum(self._floor, np.abs(r), out=self._floor)
            if t >= end:
                self.threshold = np.maximum(self.factor * self._floor, self.min_threshold)
            return None
        ratio = np.abs(r) / threshold
        active = self.active
        if active is not None:
            self._continue(t, r, u, ratio, active)
            return None
        above = ratio > 1.0
        if not above.any():
            return None
        joint = int(np.flatnonzero(above)[-1])  # the most distal joint above threshold
        kind = "payload" if self._along(r, phi_m) else "collision"
        self.active = Detection(
            t=t, kind=kind, joint=None if kind == "payload" else joint,
            joint_name=None if kind == "payload" else self.joint_names[joint],
            magnitude=float(abs(r[joint])),
        )  # fmt: skip
        self._peak = np.abs(r).copy()
        self._run = 1
        self._ru, self._uu = r * u, u * u
        return self.active

    def _continue(self, t: float, r: Array, u: Array, ratio: Array, d: Detection) -> None:
        self._run += 1
        np.maximum(self._peak, np.abs(r), out=self._peak)
        self._ru = self._ru + r * u
        self._uu = self._uu + u * u
        if d.kind == "collision" and d.joint is not None:
            d.magnitude = float(self._peak[d.joint])
            above = ratio > 1.0
            single = int(above.sum()) == 1 and bool(above[d.joint])
            if self._run >= self.persist_samples and single and self._uu[d.joint] > 0:
                # persistent on one joint: proportional to its own torque?
                j = d.joint
                g = 1.0 + self._ru[j] / self._uu[j]
                predicted = (g - 1.0) * u[j]
                if abs(r[j] - predicted) < 0.5 * max(abs(r[j]), 1e-12):
                    d.kind, d.magnitude = "actuator", float(g)
        elif d.kind == "actuator" and d.joint is not None:
            j = d.joint
            d.magnitude = float(1.0 + self._ru[j] / self._uu[j]) if self._uu[j] > 0 else 1.0
        if np.all(ratio < self.hysteresis):
            d.end_t = t
            self.active = None

    def _along(self, r: Array, phi_m: Array | None) -> bool:
        if phi_m is None:
            return False
        denom = math.sqrt(float(r.dot(r)) * float(phi_m.dot(phi_m)))
        return denom > 0 and abs(float(r.dot(phi_m))) / denom >= self.alignment
