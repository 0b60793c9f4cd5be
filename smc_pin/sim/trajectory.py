"""References from sampled trajectories: a trajectory file, a planner's samples.

:class:`SampledReference` passes through every row exactly and is C² between them: through q
alone a cubic spline (not-a-knot); with q̇ (and q̈) given, a piecewise quintic matching q, q̇ and
q̈ at every row (q̈ from the spline of q̇ when absent), from scipy's Bernstein polynomials. Before
its first row it holds the first position, after its last the last, at rest.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from smc_pin.control.base import Reference
from smc_pin.dynamics.interface import Array


class SampledReference(Reference):
    """A trajectory given at times ``t`` (strictly increasing, at any rate): q, optionally q̇
    and q̈, each (rows × n)."""

    def __init__(
        self, t: Sequence[float] | Array, q: Array, dq: Array | None = None,
        ddq: Array | None = None,
    ) -> None:  # fmt: skip
        from scipy.interpolate import BPoly, CubicSpline

        self.t = np.asarray(t, dtype=np.float64)
        self.q = np.atleast_2d(np.asarray(q, dtype=np.float64))
        if self.t.ndim != 1 or self.t.size < 2 or self.q.shape[0] != self.t.size:
            raise ValueError(f"a trajectory needs at least 2 rows, one time per row "
                             f"({self.t.size} times, {self.q.shape[0]} rows)")  # fmt: skip
        bad = np.flatnonzero(np.diff(self.t) <= 0)
        if bad.size:
            k = int(bad[0]) + 1
            raise ValueError(f"row {k + 1}: t = {self.t[k]:.9g} s does not come after the row "
                             f"before ({self.t[k - 1]:.9g} s)")  # fmt: skip
        self.n = self.q.shape[1]
        if dq is None:
            ends = "not-a-knot" if self.t.size >= 4 else "natural"
            spline = CubicSpline(self.t, self.q, axis=0, bc_type=ends)
            self._eval = [spline, spline.derivative(1), spline.derivative(2)]
            return
        dq = np.asarray(dq, dtype=np.float64)
        if ddq is None:
            ddq = CubicSpline(self.t, dq, axis=0)(self.t, 1)
        ddq = np.asarray(ddq, dtype=np.float64)
        rows = [np.stack([self.q[:, j], dq[:, j], ddq[:, j]], axis=1) for j in range(self.n)]
        polys = [BPoly.from_derivatives(self.t, r) for r in rows]
        self._joint_polys = [(p, p.derivative(1), p.derivative(2)) for p in polys]
        self._eval = []

    def sample(self, t: Array) -> tuple[Array, Array, Array]:
        t = np.asarray(t, dtype=np.float64)
        inside = (t >= self.t[0]) & (t <= self.t[-1])
        tc = np.clip(t, self.t[0], self.t[-1])
        if self._eval:
            y, dy, ddy = (np.asarray(f(tc)) for f in self._eval)
        else:
            y, dy, ddy = (np.stack([polys[order](tc) for polys in self._joint_polys], axis=-1)
                          for order in range(3))  # fmt: skip
        rest = ~inside[..., None]
        return y, np.where(rest, 0.0, dy), np.where(rest, 0.0, ddy)

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])
