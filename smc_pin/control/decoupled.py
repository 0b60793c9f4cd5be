"""The decoupled residual w = diag(H) H⁻¹ r: the fault detector's second statistic beside the
momentum residual r (:mod:`smc_pin.control.momentum`), and the sufficient test a quiet sample
needs (:meth:`DecoupledResidual.under`)."""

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
        # what :meth:`under` tests r with: the thresholds it was set for, 1 / threshold of r,
        # the ratios threshold_j / threshold_w,i (None: a zero threshold), the bound c on
        # ‖r / threshold‖² and the matrix it was computed on
        self._for: tuple[Array | None, Array | None] = (None, None)
        self._inverse = np.zeros(0)
        self._ratio: Array | None = None
        self._c = -1.0
        self._c_of: Array | None = None

    def step(self, q: Array, r: Array, m_p: float) -> Array:
        """w for the residual ``r`` at the posture ``q`` with the payload mass ``m_p``."""
        return self.stacked(q, r, m_p)[len(r) :]

    def stacked(self, q: Array, r: Array, m_p: float) -> Array:
        """[r; w] (2n) in one product with [I; diag(H) H⁻¹]: what a detector testing both
        statistics compares with their thresholds stacked."""
        return self.at(q, m_p).dot(r)

    def at(self, q: Array, m_p: float) -> Array:
        """The sample's [I; diag(H) H⁻¹] (2n × n), refreshed at (``q``, ``m_p``) every
        ``every`` calls: call it once a sample (:meth:`stacked` does), then :meth:`under` or
        a product with it."""
        matrix = self._stacked
        if matrix is None or self._count % self.every == 0:
            inertia = self.model.mass_matrix(q, m_p)
            n = len(inertia)
            if matrix is None or matrix.shape != (2 * n, n):
                matrix = np.zeros((2 * n, n))
                matrix[:n] = np.eye(n)
            else:
                matrix = matrix.copy()  # a new matrix: :meth:`under`'s bound knows it by identity
            inverse = self.model.mass_matrix_inverse(q, m_p)
            np.multiply(inertia.diagonal()[:, None], inverse, out=matrix[n:])
            self._stacked = matrix
        self._count += 1
        return matrix

    def under(self, r: Array, threshold: Array, threshold_w: Array) -> bool:
        """Whether |r| ≤ ``threshold`` and |w| ≤ ``threshold_w`` on every joint is certain
        without computing w (on the matrix of this sample's :meth:`at`): with z = r / threshold
        and S = diag(1 / threshold_w) diag(H) H⁻¹ diag(threshold), |z_j| ≤ ‖z‖ and
        |w_i| / threshold_w,i = |S_i z| ≤ ‖S_i‖ ‖z‖ (Cauchy–Schwarz), so ‖z‖² ≤ 1 / max(1,
        max_i ‖S_i‖²) is enough. False says nothing (test [r; w] itself); a NaN gives False.
        Two array operations where w and the test cost five: what a quiet sample needs."""
        matrix = self._stacked
        assert matrix is not None, "under needs the sample's matrix: call at() first"
        if self._for[0] is not threshold or self._for[1] is not threshold_w:
            # once for each pair of thresholds (learnt or given: a user may replace them)
            self._for = (threshold, threshold_w)
            self._c_of = None
            if (threshold > 0).all() and (threshold_w > 0).all():
                self._inverse = 1.0 / threshold
                self._ratio = threshold[None, :] / threshold_w[:, None]
            else:  # a zero threshold: never certain
                self._inverse, self._ratio, self._c = np.zeros(len(threshold)), None, -1.0
        if self._ratio is not None and self._c_of is not matrix:  # a refreshed matrix
            scaled = matrix[len(threshold) :] * self._ratio
            worst = max(1.0, float((scaled * scaled).sum(axis=1).max()))  # (ndarray methods)
            # (a margin far above the rounding of the products the exact test makes)
            self._c, self._c_of = (1.0 - 1e-9) / worst, matrix
        z = r * self._inverse
        return bool(z.dot(z) <= self._c)
