"""Joint references y_r(t) with exact first and second derivatives, for n joints.

- :class:`ExpressionReference`: one expression of t per joint (derivatives symbolic);
- :class:`SinusoidReference`: ``offset + amplitude sin(2π f t + phase)`` per joint;
- :class:`WaypointReference`: rest-to-rest minimum-jerk (quintic) segments through waypoints, with
  zero velocity and acceleration at every waypoint, holding the last one.

Each evaluates vectorised: ``sample(t) -> (y, dy, ddy)``, arrays of shape ``(len(t), n)``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from smc_pin.control.base import Reference
from smc_pin.dynamics.interface import Array
from smc_pin.registry import Registry
from smc_pin.sim.signals import Signal

__all__ = [
    "REFERENCES",
    "ExpressionReference",
    "Reference",
    "SinusoidReference",
    "WaypointReference",
    "check_limits",
]

#: the keys of the config's ``reference`` section -> the reference class each builds
REFERENCES: Registry[type[Reference]] = Registry("reference")


@REFERENCES.register("q")
class ExpressionReference(Reference):
    """One :class:`~smc_pin.sim.signals.Signal` per joint."""

    def __init__(self, signals: Sequence[Signal | str | float]) -> None:
        self.signals = [s if isinstance(s, Signal) else Signal(s) for s in signals]
        self.n = len(self.signals)

    def sample(self, t: Array) -> tuple[Array, Array, Array]:
        t = np.asarray(t, dtype=np.float64)

        def stack(order: int) -> Array:
            cols = [np.broadcast_to(s.derivative(order)(t), t.shape) for s in self.signals]
            return np.stack(cols, axis=-1).astype(np.float64)

        return stack(0), stack(1), stack(2)


@REFERENCES.register("sinusoid")
class SinusoidReference(Reference):
    """``y_i = offset_i + amplitude_i sin(2π frequency_i t + phase_i)`` (frequency in Hz)."""

    def __init__(
        self,
        offset: Sequence[float] | Array,
        amplitude: Sequence[float] | Array,
        frequency: Sequence[float] | Array,
        phase: Sequence[float] | Array,
    ) -> None:
        arrays = [np.asarray(x, dtype=np.float64) for x in (offset, amplitude, frequency, phase)]
        n = max(a.size for a in arrays)
        self.offset, self.amplitude, self.frequency, self.phase = (
            np.broadcast_to(a, (n,)).copy() for a in arrays
        )
        self.n = n

    def sample(self, t: Array) -> tuple[Array, Array, Array]:
        t = np.asarray(t, dtype=np.float64)[:, None]
        w = 2 * np.pi * self.frequency
        arg = w * t + self.phase
        s, c = np.sin(arg), np.cos(arg)
        return (
            self.offset + self.amplitude * s,
            self.amplitude * w * c,
            -self.amplitude * w * w * s,
        )


@REFERENCES.register("waypoints")
class WaypointReference(Reference):
    """Rest-to-rest minimum-jerk motion through ``q[i]`` reached at times ``times[i]``.

    Between consecutive waypoints ``y = q_a + (q_b − q_a) (10 s³ − 15 s⁴ + 6 s⁵)``,
    ``s = (t − t_a) / (t_b − t_a)``: the minimum-jerk (quintic) profile, with zero velocity and
    acceleration at both ends. Before the first time it holds the first waypoint, after the last it
    holds the last. ``repeat: true`` cycles through the waypoints back to the first.
    """

    def __init__(
        self, times: Sequence[float], q: Sequence[Sequence[float]], repeat: bool = False
    ) -> None:
        self.times = np.asarray(times, dtype=np.float64)
        self.q = np.asarray(q, dtype=np.float64)
        if self.q.ndim != 2 or self.q.shape[0] != self.times.size or self.times.size < 2:
            raise ValueError("waypoints: need at least 2 waypoints, one time per waypoint")
        if np.any(np.diff(self.times) <= 0):
            raise ValueError("waypoints: times must be strictly increasing")
        if repeat:
            period = self.times[-1] - self.times[0]
            step = period / (self.times.size - 1)
            self.times = np.append(self.times, self.times[-1] + step)
            self.q = np.vstack([self.q, self.q[:1]])
        self.repeat = repeat
        self.n = self.q.shape[1]

    def sample(self, t: Array) -> tuple[Array, Array, Array]:
        t = np.asarray(t, dtype=np.float64)
        if self.repeat:
            t0, period = self.times[0], self.times[-1] - self.times[0]
            t = np.where(t > t0, t0 + np.mod(t - t0, period), t)
        i = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, self.times.size - 2)
        ta, tb = self.times[i], self.times[i + 1]
        T = (tb - ta)[:, None]
        s = np.clip((t - ta)[:, None] / T, 0.0, 1.0)
        inside = ((t > ta) & (t < tb))[:, None]
        dq = self.q[i + 1] - self.q[i]
        p = s**3 * (10 - 15 * s + 6 * s * s)
        dp = 30 * s * s * (1 - s) ** 2 / T
        ddp = 60 * s * (1 - s) * (1 - 2 * s) / (T * T)
        y = self.q[i] + dq * p
        return y, np.where(inside, dq * dp, 0.0), np.where(inside, dq * ddp, 0.0)


def check_limits(
    reference: Reference,
    t: Array,
    lower: Array,
    upper: Array,
    velocity: Array,
    joint_names: Sequence[str],
    margin: float = 0.0,
) -> None:
    """Raise ValueError naming the joint, time and value where the reference leaves its limits.

    Velocity limits of 0 (not given in the URDF) are not checked.
    """
    y, dy, _ = reference.sample(t)
    if margin:
        span = np.where(np.isfinite(upper - lower), upper - lower, 0.0)
        lo, hi = lower + margin * span, upper - margin * span
    else:
        lo, hi = lower, upper
    for name, bad in (("position", (y < lo) | (y > hi)), ("velocity", None)):
        if bad is None:
            limit = np.where(velocity > 0, velocity, np.inf)
            bad = np.abs(dy) > limit
            arr, bounds = dy, [(-v, v) for v in limit]
        else:
            arr, bounds = y, list(zip(lo, hi, strict=True))
        if bad.any():
            k, j = (int(i) for i in np.unravel_index(int(np.argmax(bad)), bad.shape))
            raise ValueError(
                f"the {name} reference of joint {joint_names[j]!r} is {arr[k, j]:.4g} at "
                f"t = {t[k]:.3f} s, outside its limits [{bounds[j][0]:.4g}, {bounds[j][1]:.4g}]"
            )


def _register_sampled() -> None:
    """The references sampled before the run: a planned Cartesian path and a trajectory file."""
    from smc_pin.sim.cartesian import CartesianReference
    from smc_pin.sim.trajectory import SampledReference

    REFERENCES.add("cartesian", CartesianReference)
    REFERENCES.add("file", SampledReference)


_register_sampled()
