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
