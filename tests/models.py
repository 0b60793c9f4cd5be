"""Small hand-made dynamics models for unit tests."""

from __future__ import annotations

import numpy as np


class DoubleIntegrator:
    """H = I, C = 0, G = 0, F = 0; a 'payload' adds m_p to every diagonal of H."""

    nq = nv = 2
    joint_names = ["x", "y"]

    def __init__(self) -> None:
        self.friction = np.zeros(2)
        self.torque_limit = np.full(2, np.inf)

    def mass_matrix(self, q, m_p=0.0):
        return (1.0 + m_p) * np.eye(2)

    def mass_matrix_inverse(self, q, m_p=0.0):
        return np.eye(2) / (1.0 + m_p)

    def inverse_dynamics(self, q, v, a, m_p=0.0):
        return (1.0 + m_p) * np.asarray(a)

    def forward_dynamics(self, q, v, tau, m_p=0.0):
        return np.asarray(tau) / (1.0 + m_p)
