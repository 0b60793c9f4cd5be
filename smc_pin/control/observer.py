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

import numpy as np

from smc_pin.control.gains import GainAdaptation, GainLike, diag_gain
from smc_pin.dynamics.interface import (
    Array,
    DynamicsModel,
    dry_friction_of,
    dry_friction_torque,
    dry_friction_velocity_of,
)


class SlidingObserver:
    """Observer state, each row pair stacked as one (2, n) array so that eqs. (3), (4) and (11) are
    one array expression each:

    - ``x_hat``: rows x̂1, x̂2 (also readable as ``q_hat``, ``dq_hat``);
    - ``theta``: rows diag Θ1, diag Θ2 (also readable as ``theta1``, ``theta2``).

    The gains are stacked the same way: ``gamma`` = [Γ1; Γ2], and ``adaptation`` holds
    [λ1; λ2], [ρ1; ρ2] (eqs. 3, 4). A step replaces the state arrays rather than writing into
    them, so a row read before a step (e.g. the x̂2[k] of the identifier's finite difference)
    keeps its value.
    """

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
        self.gamma = np.vstack([diag_gain(gamma1, n, "gamma1"), diag_gain(gamma2, n, "gamma2")])
        if not (k > 0 and np.all(self.gamma > 0)):
            raise ValueError("observer gains gamma1, gamma2 and k must be positive")
        self.k = float(k)
        self.adaptation = GainAdaptation(
            np.vstack([diag_gain(lambda1, n, "lambda1"), diag_gain(lambda2, n, "lambda2")]),
            np.vstack([diag_gain(rho1, n, "rho1"), diag_gain(rho2, n, "rho2")]),
        )
        self.disturbance_input = np.ones((n, 1)) if disturbance_input is None else disturbance_input
        self.use_disturbance = use_disturbance
        self._dry = dry_friction_of(model)
        self._dry_vs = dry_friction_velocity_of(model)
        self.x_hat = np.zeros((2, n))
        self.theta = np.zeros((2, n))
        #: the last step's rates [x̂1'; x̂2'] (2, n), at the state it started from: x̂1' =
        #: x̂2 − Γ1 S_o + Θ1 tanh(k_o S_o) follows q̇ where x̂2 lags it (a torque the model
        #: misses); the momentum residual takes the friction at it
        self.rate = np.zeros((2, n))

    # the rows by name (views of the current state)
    @property
    def q_hat(self) -> Array:
        """x̂1, the estimate of q."""
        return self.x_hat[0]

    @property
    def dq_hat(self) -> Array:
        """x̂2, the estimate of q̇."""
        return self.x_hat[1]

    @property
    def theta1(self) -> Array:
        """diag Θ1 (eq. 3)."""
        return self.theta[0]

    @property
    def theta2(self) -> Array:
        """diag Θ2 (eq. 4)."""
        return self.theta[1]

    def reset(
        self,
        q_hat: GainLike,
        dq_hat: GainLike,
        theta1: GainLike,
        theta2: GainLike,
    ) -> None:
        """Set the initial state; Θ1(0), Θ2(0) must be negative (Remark 1)."""
        self.x_hat = np.vstack([diag_gain(q_hat, self.n, "q_hat0"),
                                diag_gain(dq_hat, self.n, "dq_hat0")])  # fmt: skip
        self.theta = np.vstack([diag_gain(theta1, self.n, "theta1_0"),
                                diag_gain(theta2, self.n, "theta2_0")])  # fmt: skip
        if np.any(self.theta >= 0):
            raise ValueError("theta1_0 and theta2_0 must be negative (Remark 1 of the paper)")
        self.rate = np.zeros((2, self.n))

    def _estimate_rate(self, q: Array, u: Array, m_p: float, d: Array) -> tuple[Array, Array]:
        """The right-hand side of eq. (11), (2, n), and |S_o|, which drives eqs. (3), (4)."""
        x_hat, dq_hat = self.x_hat, self.x_hat[1]
        s_o = q - x_hat[0]  # = −S_o: the gains below enter with their signs folded in
        switch = np.tanh(self.k * s_o)  # = −tanh(k_o S_o)
        tau = u - self.model.friction * dq_hat
        if self._dry is not None:
            tau = tau - dry_friction_torque(self._dry, dq_hat, self._dry_vs)
        if self.use_disturbance:
            tau = tau + self.disturbance_input.dot(d)  # .dot: half the call cost of @
        model_acc = self.model.forward_dynamics(q, dq_hat, tau, m_p)
        # x̂1' = Γ1 (−S_o) − Θ1 (−tanh) + x̂2,   x̂2' = Γ2 (−S_o) − Θ2 (−tanh) + model_acc
        x_hat_dot = self.gamma * s_o - self.theta * switch
        x_hat_dot[0] += dq_hat
        x_hat_dot[1] += model_acc
        return x_hat_dot, abs(s_o)  # the operator: np.abs's lookup costs more than the work

    def step(self, q: Array, u: Array, dt: float, m_p: float = 0.0, d: Array | None = None) -> None:
        """Advance one sampling period ``dt`` with the measured ``q``, the applied torque ``u``
        and the model's payload/disturbance estimates ``m_p``, ``d``."""
        d = np.zeros(self.disturbance_input.shape[1]) if d is None else d
        x_hat_dot, abs_s = self._estimate_rate(q, u, m_p, d)
        self.rate = x_hat_dot
        x_hat = self.x_hat + dt * x_hat_dot
        if self.integrator == "semi_implicit" and self.model.friction.any():
            # (H + T F) x̂2⁺ = H (x̂2 + T (x̂2' + H⁻¹ F x̂2)): the friction term at the new velocity
            H = self.model.mass_matrix(q, m_p)
            F = self.model.friction
            rhs = H @ x_hat[1] + dt * F * self.x_hat[1]
            x_hat[1] = np.linalg.solve(H + dt * np.diag(F), rhs)
        self.x_hat = x_hat
        self.theta = self.adaptation.step(self.theta, abs_s, dt)
