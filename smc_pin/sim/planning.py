"""Joint waypoints under velocity, acceleration and jerk limits: time-optimal, jerk-limited
segments planned by Ruckig (its community edition; intermediate waypoints in one plan need its
cloud service, which is not used: each segment is planned on its own, from rest or a chosen
pass-through velocity at its start to rest or the next one at its end).

:class:`LimitedWaypointReference` evaluates the planned segments exactly at any time
(``Trajectory.at_time``), holding the last waypoint after the end.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from smc_pin.control.base import Reference
from smc_pin.dynamics.interface import Array


def _per_joint(value: float | Sequence[float] | Array, n: int, key: str) -> Array:
    arr = np.broadcast_to(np.asarray(value, dtype=np.float64), (n,)).copy()
    if not np.all(arr > 0):
        raise ValueError(f"{key}: every limit must be > 0, got {arr.tolist()}")
    return arr


class LimitedWaypointReference(Reference):
    """Through ``q[0]`` (the start), ``q[1]``, ... under the limits (scalars or per joint);
    ``velocities`` (optional, one per waypoint) the velocity at each waypoint (default rest).
    ``max_jerk`` None: no jerk limit (acceleration steps)."""

    def __init__(
        self,
        q: Sequence[Sequence[float]] | Array,
        max_velocity: float | Sequence[float] | Array,
        max_acceleration: float | Sequence[float] | Array,
        max_jerk: float | Sequence[float] | Array | None = None,
        velocities: Sequence[Sequence[float]] | Array | None = None,
    ) -> None:
        from ruckig import InputParameter, Result, Ruckig, Trajectory

        self.q = np.asarray(q, dtype=np.float64)
        if self.q.ndim != 2 or self.q.shape[0] < 2:
            raise ValueError("waypoints.q: need at least 2 waypoints (the first is the start)")
        W, n = self.q.shape
        self.n = n
        vmax = _per_joint(max_velocity, n, "waypoints.max_velocity")
        amax = _per_joint(max_acceleration, n, "waypoints.max_acceleration")
        jmax = (np.full(n, np.inf) if max_jerk is None
                else _per_joint(max_jerk, n, "waypoints.max_jerk"))  # fmt: skip
        v = np.zeros((W, n)) if velocities is None else np.asarray(velocities, dtype=np.float64)
        if v.shape != (W, n):
            raise ValueError(f"waypoints.velocities: expected {W} rows of {n}, got {v.shape}")
        if np.any(np.abs(v) > vmax * (1 + 1e-12)):
            i, j = (int(x) for x in np.argwhere(np.abs(v) > vmax)[0])
            raise ValueError(f"waypoints.velocities[{i}][{j}]: {v[i, j]:g} exceeds "
                             f"max_velocity {vmax[j]:g}")  # fmt: skip
        self.limits = (vmax, amax, jmax)
        otg = Ruckig(n)
        self.segments: list[tuple[float, Trajectory]] = []
        start = 0.0
        for i in range(W - 1):
            inp = InputParameter(n)
            inp.current_position, inp.current_velocity = self.q[i].tolist(), v[i].tolist()
            inp.current_acceleration = [0.0] * n
            inp.target_position, inp.target_velocity = self.q[i + 1].tolist(), v[i + 1].tolist()
            inp.target_acceleration = [0.0] * n
            inp.max_velocity, inp.max_acceleration = vmax.tolist(), amax.tolist()
            inp.max_jerk = jmax.tolist()
            traj = Trajectory(n)
            result = otg.calculate(inp, traj)
            if result not in (Result.Working, Result.Finished):
                raise ValueError(f"waypoints: no motion from waypoint {i} to {i + 1} within the "
                                 f"limits ({result})")  # fmt: skip
            self.segments.append((start, traj))
            start += float(traj.duration)
        #: when each waypoint is reached (s)
        self.times = np.array([s for s, _ in self.segments] + [start])

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def sample(self, t: Array) -> tuple[Array, Array, Array]:
        t = np.asarray(t, dtype=np.float64)
        flat = np.atleast_1d(t).ravel()
        y, dy, ddy = (np.empty((flat.size, self.n)) for _ in range(3))
        starts = self.times[:-1]
        index = np.clip(np.searchsorted(starts, flat, side="right") - 1, 0, len(starts) - 1)
        for k, (tk, i) in enumerate(zip(flat, index, strict=True)):
            s0, traj = self.segments[i]
            local = min(max(tk - s0, 0.0), float(traj.duration))
            y[k], dy[k], ddy[k] = traj.at_time(local)
        after = flat >= self.times[-1]
        y[after], dy[after], ddy[after] = self.q[-1], 0.0, 0.0
        shape = t.shape + (self.n,)
        return y.reshape(shape), dy.reshape(shape), ddy.reshape(shape)
