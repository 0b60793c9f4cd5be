"""The paper's two-link arm in closed form (Section 4, eqs. 42–45).

With the printed coefficients this is the paper's model exactly; with the coefficients of a rigid
arm (:func:`smc_pin.dynamics.two_link.rigid_coefficients`) it is the analytic twin of the
generated URDF and serves as the test oracle of the Pinocchio pipeline. It implements the same
interface as a loaded robot (:class:`smc_pin.dynamics.interface.DynamicsModel`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import cast

import numpy as np

from smc_pin.dynamics.interface import Array, PayloadSplit


@dataclass(frozen=True)
class TwoLinkCoefficients:
    """The robot's own coefficients of eqs. (42)–(44), without the payload terms.

    ``H11 = h11_const + h11_cos c2``, ``H12 = h12_const + h12_cos c2``, ``H22 = h22``,
    ``C = c sin(q2) [[-q̇2, -q̇1-q̇2], [q̇1, 0]]``,
    ``G = g [g1_s1 s1 + g1_s12 s12, g2_s12 s12]``.
    """

    h11_const: float = 9.77
    h11_cos: float = 2.02
    h12_const: float = 1.26
    h12_cos: float = 1.01
    h22: float = 1.12
    c: float = 1.01
    g1_s1: float = 8.1
    g1_s12: float = 1.13
    g2_s12: float = 1.13

    def as_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)


#: The coefficients printed in the paper.
PAPER_COEFFICIENTS = TwoLinkCoefficients()


class TwoLinkClosedForm:
    """Eqs. (42)–(45): a planar two-link arm in a vertical plane, hanging down at q = 0.

    The payload is a point mass at the tip (distance ``l1`` then ``l2``), which is what the paper's
    payload terms are for ``l1 = l2 = 1``.
    """

    nq = 2
    nv = 2

    def __init__(
        self,
        coefficients: TwoLinkCoefficients = PAPER_COEFFICIENTS,
        *,
        g: float = 9.81,
        l1: float = 1.0,
        l2: float = 1.0,
        friction: tuple[float, float] | Array = (10.0, 10.0),
        torque_limit: tuple[float, float] | Array = (150.0, 75.0),
    ) -> None:
        self.coefficients = coefficients
        self.g = float(g)
        self.l1 = float(l1)
        self.l2 = float(l2)
        self.friction: Array = np.array(friction, dtype=np.float64)
        self.torque_limit: Array = np.array(torque_limit, dtype=np.float64)
        self.joint_names = ["joint1", "joint2"]
        self.name = "two_link_closed_form"
        self.has_payload = True

    def mass_matrix(self, q: Array, m_p: float = 0.0) -> Array:
        k, c2 = self.coefficients, np.cos(q[1])
        l1, l2 = self.l1, self.l2
        h11 = k.h11_const + k.h11_cos * c2 + m_p * (l1 * l1 + l2 * l2 + 2 * l1 * l2 * c2)
        h12 = k.h12_const + k.h12_cos * c2 + m_p * (l2 * l2 + l1 * l2 * c2)
        h22 = k.h22 + m_p * l2 * l2
        return np.array([[h11, h12], [h12, h22]])

    def coriolis(self, q: Array, v: Array, m_p: float = 0.0) -> Array:
        h = (self.coefficients.c + m_p * self.l1 * self.l2) * np.sin(q[1])
        return h * np.array([[-v[1], -v[0] - v[1]], [v[0], 0.0]])

    def gravity(self, q: Array, m_p: float = 0.0) -> Array:
        k = self.coefficients
        s1, s12 = np.sin(q[0]), np.sin(q[0] + q[1])
        return self.g * np.array(
            [
                k.g1_s1 * s1 + k.g1_s12 * s12 + m_p * (self.l1 * s1 + self.l2 * s12),
                k.g2_s12 * s12 + m_p * self.l2 * s12,
            ]
        )

    def mass_matrix_inverse(self, q: Array, m_p: float = 0.0) -> Array:
        return cast(Array, np.linalg.inv(self.mass_matrix(q, m_p)))

    def bias(self, q: Array, v: Array, m_p: float = 0.0) -> Array:
        return self.coriolis(q, v, m_p) @ v + self.gravity(q, m_p)

    def inverse_dynamics(self, q: Array, v: Array, a: Array, m_p: float = 0.0) -> Array:
        return self.mass_matrix(q, m_p) @ a + self.bias(q, v, m_p)

    def forward_dynamics(self, q: Array, v: Array, tau: Array, m_p: float = 0.0) -> Array:
        return cast(Array, np.linalg.solve(self.mass_matrix(q, m_p), tau - self.bias(q, v, m_p)))

    def inverse_dynamics_affine(self, q: Array, v: Array, a: Array) -> tuple[Array, Array]:
        """``(H1 a + C1 v + G1, H2 a + C2 v + G2)`` (eqs. 7–9)."""
        tau0 = self.inverse_dynamics(q, v, a, 0.0)
        return tau0, self.inverse_dynamics(q, v, a, 1.0) - tau0

    def momentum_affine(self, q: Array, v: Array) -> tuple[Array, Array, Array, Array]:
        """``(H1 v, H2 v, C1ᵀv − G1, C2ᵀv − G2)``: the generalized momentum and its rate terms,
        split by eqs. (7)–(9) (friction excluded)."""
        p1, f1 = self.mass_matrix(q) @ v, self.coriolis(q, v).T @ v - self.gravity(q)
        p = self.mass_matrix(q, 1.0) @ v
        f = self.coriolis(q, v, 1.0).T @ v - self.gravity(q, 1.0)
        return p1, p - p1, f1, f - f1

    def payload_split(self, q: Array, v: Array) -> PayloadSplit:
        H1, C1, G1 = self.mass_matrix(q), self.coriolis(q, v), self.gravity(q)
        return PayloadSplit(
            H1=H1,
            H2=self.mass_matrix(q, 1.0) - H1,
            C1=C1,
            C2=self.coriolis(q, v, 1.0) - C1,
            G1=G1,
            G2=self.gravity(q, 1.0) - G1,
        )

    def perturbed(self, error: float, seed: int | None = None) -> TwoLinkClosedForm:
        """A copy with every robot coefficient and friction scaled by ``1 + error``.

        With a ``seed`` each is scaled by ``1 ± error`` with a random sign. The payload terms stay
        exact: they are what the identifier estimates.
        """
        error = float(error)
        if not np.isfinite(error) or error <= -1.0:
            raise ValueError(f"model error must be a finite number > -1, got {error}")
        names = list(self.coefficients.as_dict())
        if seed is None:
            factors = np.full(len(names) + 2, 1.0 + error)
        else:
            rng = np.random.default_rng(seed)
            factors = 1.0 + error * rng.choice([-1.0, 1.0], size=len(names) + 2)
        values = self.coefficients.as_dict()
        scaled = {n: values[n] * f for n, f in zip(names, factors[: len(names)], strict=True)}
        coeffs = TwoLinkCoefficients(**scaled)
        return TwoLinkClosedForm(
            coeffs,
            g=self.g,
            l1=self.l1,
            l2=self.l2,
            friction=self.friction * factors[len(names) :],
            torque_limit=self.torque_limit.copy(),
        )

    def neutral(self) -> Array:
        return np.zeros(2)
