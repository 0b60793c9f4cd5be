"""The Slotine–Li adaptive controller, adapting the payload (and disturbance) through the split.

With e = q − y_r, the reference velocity v_r = ẏ_r − Λ e, a_r = ÿ_r − Λ ė and s = q̇ − v_r:

    u   = Ĥ(m̂) a_r + Ĉ(q, q̇, m̂) v_r + Ĝ(m̂) + F̂ q̇ − B_d d̂ − K_D s
    p̂'  = −Γ Yᵀ s,    Y = [ H2 a_r + C2 v_r + G2 ,  −B_d ],    p̂ = [m̂_p, d̂] clipped to bounds

(Slotine and Li, 1987). The regressor column of m_p is the payload split of eqs. (7)–(9); the
skew-symmetry of dH/dt − 2C, which the Lyapunov argument needs, holds for Pinocchio's C. The
velocity is whatever the velocity source gives (observer, filtered difference, or the truth).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from smc_pin.control.base import CONTROLLERS, Controller
from smc_pin.control.gains import GainLike, diag_gain
from smc_pin.dynamics.interface import (
    Array,
    DynamicsModel,
    dry_friction_of,
    dry_friction_torque,
    dry_friction_velocity_of,
)


@CONTROLLERS.register("slotine_li")
class SlotineLi(Controller):
    """State ``p_hat`` (the adapted [m̂_p, d̂...]); ``s_c`` holds the last s, ``eta`` is zero.

    ``adapts_estimate``: the estimate in the loop is this controller's ``p_hat``, not an
    identifier's (a loop reports and feeds back this one).
    """

    adapts_estimate = True

    def __init__(
        self,
        model: DynamicsModel,
        *,
        psi: GainLike,
        kd: GainLike,
        gamma: GainLike,
        disturbance_input: Array,
        p0: Sequence[float] | Array,
        p_min: Sequence[float] | Array,
        p_max: Sequence[float] | Array,
    ) -> None:
        n = model.nv
        self.model = model
        self.n = n
        self.psi = diag_gain(psi, n, "psi")
        self.kd = diag_gain(kd, n, "kd")
        self.disturbance_input = np.asarray(disturbance_input, dtype=np.float64)
        n_p = 1 + self.disturbance_input.shape[1]
        self.gamma = diag_gain(gamma, n_p, "adapt_gamma")
        if np.any(self.psi <= 0) or np.any(self.kd <= 0) or np.any(self.gamma < 0):
            raise ValueError("slotine_li gains psi, kd must be positive and adapt_gamma >= 0")
        self.p0 = np.asarray(p0, dtype=np.float64).copy()
        self.p_hat = self.p0.copy()
        self.p_min = np.asarray(p_min, dtype=np.float64)
        self.p_max = np.asarray(p_max, dtype=np.float64)
        self._dry = dry_friction_of(model)
        self._dry_vs = dry_friction_velocity_of(model)
        self.eta = np.zeros(n)
        self.s_c = np.zeros(n)

    def reset(self, eta0: GainLike | None = None) -> None:
        """Back to p̂(0); η is always zero here (``eta0`` is accepted for the interface)."""
        self.p_hat = self.p0.copy()
        self.s_c = np.zeros(self.n)

    def step(
        self,
        q: Array,
        dq: Array,
        y_r: Array,
        dy_r: Array,
        ddy_r: Array,
        dt: float,
        m_p: float = 0.0,
        d: Array | None = None,
    ) -> Array:
        """The torque at this sample, then one Euler step of the adaptation law.

        ``m_p`` and ``d`` (the identifier's estimates) are ignored: this controller uses its own.
        """
        e, de = q - y_r, dq - dy_r
        v_r = dy_r - self.psi * e
        a_r = ddy_r - self.psi * de
        s = de + self.psi * e
        self.s_c = s
        m_hat, d_hat = float(self.p_hat[0]), self.p_hat[1:]
        zero = np.zeros(self.n)
        model = self.model
        tau_m = model.inverse_dynamics(q, zero, a_r, m_hat) + model.coriolis(q, dq, m_hat) @ v_r
        tau_1 = model.inverse_dynamics(q, zero, a_r, m_hat + 1.0)
        tau_1 = tau_1 + model.coriolis(q, dq, m_hat + 1.0) @ v_r
        y_m = tau_1 - tau_m  # H2 a_r + C2 v_r + G2 (affine in m_p)
        u = tau_m + model.friction * dq - self.disturbance_input @ d_hat - self.kd * s
        if self._dry is not None:
            u = u + dry_friction_torque(self._dry, dq, self._dry_vs)
        regressor = np.column_stack([y_m, -self.disturbance_input])
        p = self.p_hat - dt * self.gamma * (regressor.T @ s)
        self.p_hat = np.minimum(np.maximum(p, self.p_min), self.p_max)
        return u
