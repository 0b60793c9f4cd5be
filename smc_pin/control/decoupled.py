"""The decoupled residual w = diag(H) H⁻¹ r: the fault detector's second statistic beside the
momentum residual r (:mod:`smc_pin.control.momentum`)."""

from __future__ import annotations

import numpy as np

from smc_pin.dynamics.interface import Array, DynamicsModel


class DecoupledResidual:
    """w = diag(H) H⁻¹ r: the residual decoupled over the joints, in N·m (the detector's second
    statistic).

    The momentum residual's noise is the observer's velocity noise through the momentum: r
    carries H δv̇, correlated over the joints by H and largest on the heavy proximal joints,
    whose thresholds it sets. H⁻¹ r is the acceleration the residual implies, where that noise
    is the velocity estimate's own, per joint; scaled back by each joint's own inertia H_jj it
    is a torque again (w = r when H is diagonal), so that the thresholds' floor
    (``min_threshold``) keeps its unit. The matrix diag(H) H⁻¹ at (q, m̂_p) is refreshed every
    ``every`` samples (the posture moves little in between).
    """

    def __init__(self, model: DynamicsModel, every: int = 10) -> None:
        if every < 1:
            raise ValueError(f"every must be at least 1, got {every}")
        self.model, self.every = model, int(every)
        self.reset()

    def reset(self) -> None:
        self._count = 0
        self._stacked: Array | None = None  # [I; diag(H) H⁻¹] (2n × n)

    def step(self, q: Array, r: Array, m_p: float) -> Array:
        """w for the residual ``r`` at the posture ``q`` with the payload mass ``m_p``."""
        return self.stacked(q, r, m_p)[len(r) :]

    def stacked(self, q: Array, r: Array, m_p: float) -> Array:
        """[r; w] (2n) in one product with [I; diag(H) H⁻¹]: what a detector testing both
        statistics compares with their thresholds stacked."""
        matrix = self._stacked
        if matrix is None or self._count % self.every == 0:
            n = len(r)
            if matrix is None or matrix.shape != (2 * n, n):
                matrix = np.zeros((2 * n, n))
                matrix[:n] = np.eye(n)
            inverse = self.model.mass_matrix_inverse(q, m_p)
            np.multiply(self.model.mass_matrix(q, m_p).diagonal()[:, None], inverse, out=matrix[n:])
            self._stacked = matrix
        self._count += 1
        return matrix.dot(r)

    @property
    def matrix(self) -> Array | None:
        """diag(H) H⁻¹ as :meth:`stacked` last used it (None before its first call)."""
        stacked = self._stacked
        return None if stacked is None else stacked[stacked.shape[1] :]

    def allowed(self, stacked: Array, allowed: Array, allowance: Array) -> Array:
        """[r; w] from :meth:`stacked` on the residual as it is, with r replaced by ``allowed``
        (r less a stiction ``allowance`` of up to a_j N·m on each joint j near a reversal: see
        :class:`~smc_pin.control.stiction.StictionAllowance`) and w less what those joints'
        dry friction f makes of it, M_{:,J} f with M = diag(H) H⁻¹: f the torques on the joints
        J near a reversal that explain their own w (M_JJ f = w_J), each within its allowance.

        w is not taken of the allowed r: r's noise is coupled over the joints by H, which w
        undoes; an allowance that removes one joint's share of that noise and keeps the others'
        breaks the pattern, and H⁻¹ makes the rest a torque on a neighbour (the calibrated
        ``ur5_mujoco``'s elbow at a reversal: w on ``shoulder_lift`` at 1.07 times its
        threshold, r there at 0.34). Nor is each w_i moved by the most the allowances could
        make of it: that hid contacts on other joints for longer."""
        matrix = self._stacked
        assert matrix is not None, "stacked() first"
        n = len(allowed)
        out = stacked.copy()
        out[:n] = allowed
        near = np.flatnonzero(allowance > 0.0)
        if near.size:
            m = matrix[n:]
            w = out[n:]
            f = np.linalg.solve(m[np.ix_(near, near)], w[near])
            bound = allowance[near]
            np.clip(f, -bound, bound, out=f)
            w -= m[:, near].dot(f)
        return out
