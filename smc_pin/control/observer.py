"""Adaptive-gain smooth sliding observer: eqs. (3), (4) and (11) of the paper.

    S_o   = x̂1 − x1
    x̂1'  = −Γ1 S_o + Θ1 tanh(k_o S_o) + x̂2
    x̂2'  = −Γ2 S_o + Θ2 tanh(k_o S_o) − Ĥ⁻¹ [Ĉ x̂2 + F̂ x̂2 + Ĝ − u − B_d d̂]
    Θ1'   = −λ1 Θ1 − ρ1 |S_o|,    Θ2' = −λ2 Θ2 − ρ2 |S_o|

Ĥ, Ĉ, Ĝ are the observer's model at ``(x1, x̂2, m̂_p)``; the bracket is one ABA call. The
``B_d d̂`` term is an extension (eq. 11 has no disturbance estimate) and can be switched off. The
observer is sampled: each :meth:`step` advances it by one control period with forward Euler,
which is how it would run on a controller board.

Forward Euler needs ``Γ2 T < Γ1`` (checked by the config) and, through the model term
``−Ĥ⁻¹F̂ x̂2``, ``T λ_max(Ĥ⁻¹F̂) < 2``. A light joint with viscous friction breaks the second
(xArm7's last joint: F/H ≈ 14 000 s⁻¹ at T = 1 ms). ``integrator="semi_implicit"`` takes the
friction term at the new velocity, ``(Ĥ + T F̂) x̂2[k+1] = Ĥ (x̂2[k] + T (...))``, which is
unconditionally stable in it and equals Euler when F̂ = 0.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from smc_pin.control.gains import GainLike, diag_gain
from smc_pin.dynamics.interface import Array, DynamicsModel


class SlidingObserver:
    """State ``q_hat`` (x̂1), ``dq_hat`` (x̂2), ``theta1``, ``theta2`` (diagonals of Θ1, Θ2)."""

    def __init__(
        self,
        model: DynamicsModel,
        *,
        gamma1: GainLike,
        gamma2: GainLike,
        k: float,
        lambda1: GainLike = 1.0,
        lambda2: GainLike = 1.0,
        rho1: GainLike = 1.0,
        rho2: GainLike = 1.0,
        disturbance_input: Array | None = None,
        use_disturbance: bool = True,
        integrator: str = "euler",
    ) -> None:
        if integrator not in ("euler", "semi_implicit"):
            raise ValueError(f"integrator {integrator!r}: allowed euler, semi_implicit")
        self.integrator = integrator
        n = model.nv
        self.model = model
        self.n = n
        self.gamma1 = diag_gain(gamma1, n, "gamma1")
        self.gamma2 = diag_gain(gamma2, n, "gamma2")
        if not (k > 0 and np.all(self.gamma1 > 0) and np.all(self.gamma2 > 0)):
            raise ValueError("observer gains gamma1, gamma2 and k must be positive")
        self.k = float(k)
        self.lambda1 = diag_gain(lambda1, n, "lambda1")
        self.lambda2 = diag_gain(lambda2, n, "lambda2")
        self.rho1 = diag_gain(rho1, n, "rho1")
        self.rho2 = diag_gain(rho2, n, "rho2")
        self.disturbance_input = np.ones((n, 1)) if disturbance_input is None else disturbance_input
        self.use_disturbance = use_disturbance
        self.q_hat = np.zeros(n)
        self.dq_hat = np.zeros(n)
        self.theta1 = np.zeros(n)
        self.theta2 = np.zeros(n)

    def reset(
        self,
        q_hat: Sequence[float] | Array,
        dq_hat: Sequence[float] | Array,
        theta1: GainLike,
        theta2: GainLike,
    ) -> None:
        """Set the initial state; Θ1(0), Θ2(0) must be negative (Remark 1)."""
        self.q_hat = diag_gain(q_hat, self.n, "q_hat0")
        self.dq_hat = diag_gain(dq_hat, self.n, "dq_hat0")
        self.theta1 = diag_gain(theta1, self.n, "theta1_0")
        self.theta2 = diag_gain(theta2, self.n, "theta2_0")
        if np.any(self.theta1 >= 0) or np.any(self.theta2 >= 0):
            raise ValueError("theta1_0 and theta2_0 must be negative (Remark 1 of the paper)")

    def derivatives(
        self, q: Array, u: Array, m_p: float, d: Array
    ) -> tuple[Array, Array, Array, Array]:
        """Right-hand sides of eqs. (11), (3), (4) at the current state."""
        s_o = q - self.q_hat  # = −S_o: the gains below enter with their signs folded in
        switch = np.tanh(self.k * s_o)  # = −tanh(k_o S_o)
        tau = u - self.model.friction * self.dq_hat
        if self.use_disturbance:
            tau = tau + self.disturbance_input @ d
        model_acc = self.model.forward_dynamics(q, self.dq_hat, tau, m_p)
        dq_hat_dot = self.gamma2 * s_o - self.theta2 * switch + model_acc
        q_hat_dot = self.gamma1 * s_o - self.theta1 * switch + self.dq_hat
        abs_s = np.abs(s_o)
        theta1_dot = -(self.lambda1 * self.theta1 + self.rho1 * abs_s)
        theta2_dot = -(self.lambda2 * self.theta2 + self.rho2 * abs_s)
        return q_hat_dot, dq_hat_dot, theta1_dot, theta2_dot

    def step(self, q: Array, u: Array, dt: float, m_p: float = 0.0, d: Array | None = None) -> None:
        """Advance one sampling period ``dt`` with the measured ``q``, the applied torque ``u``
        and the model's payload/disturbance estimates ``m_p``, ``d``."""
        d = np.zeros(self.disturbance_input.shape[1]) if d is None else d
        q_hat_dot, dq_hat_dot, theta1_dot, theta2_dot = self.derivatives(q, u, m_p, d)
        if self.integrator == "semi_implicit" and self.model.friction.any():
            # (H + T F) x̂2⁺ = H (x̂2 + T (x̂2' + H⁻¹ F x̂2)): the friction term at the new velocity
            H = self.model.mass_matrix(q, m_p)
            F = self.model.friction
            explicit = self.dq_hat + dt * dq_hat_dot
            rhs = H @ explicit + dt * F * self.dq_hat
            new_dq_hat = np.linalg.solve(H + dt * np.diag(F), rhs)
        else:
            new_dq_hat = self.dq_hat + dt * dq_hat_dot
        self.q_hat = self.q_hat + dt * q_hat_dot
        self.dq_hat = new_dq_hat
        self.theta1 = self.theta1 + dt * theta1_dot
        self.theta2 = self.theta2 + dt * theta2_dot
