"""Adaptive-gain smooth sliding-mode controller: eqs. (12), (15) and (18) of the paper.

    Ŝ_c = x̂2 − ẏ_r + ψ (x1 − y_r)
    η'  = −λ_c η − ρ_c |Ŝ_c|
    û   = Ĉ x̂2 + F̂ x̂2 + Ĝ + Ĥ [ −ψ Ŝ_c + η tanh(k_c Ŝ_c) + ÿ_r − ψ (x̂2 − ẏ_r) ] − B_d d̂

The printed eq. (18) closes Ĥ's bracket before ``+ ÿ_r − ψ(x̂2 − ẏ_r)``; eq. (16) and the units
say the whole desired acceleration is multiplied by Ĥ, as above. ``Ĉ x̂2 + Ĝ + Ĥ a`` is one RNEA
call. With η ≡ 0 the law is computed torque with PD gains ψ², 2ψ. The ``− B_d d̂`` feed-forward
is an extension of the paper and can be switched off.
"""

from __future__ import annotations

import numpy as np

from smc_pin.control.gains import GainLike, diag_gain
from smc_pin.dynamics.interface import Array, DynamicsModel


class AdaptiveSmoothSMC:
    """State ``eta`` (the diagonal of η, negative); ``s_c`` holds the last sliding surface."""

    def __init__(
        self,
        model: DynamicsModel,
        *,
        psi: GainLike,
        k: float,
        lambda_c: GainLike = 1.0,
        rho_c: GainLike = 1.0,
        disturbance_input: Array | None = None,
        disturbance_feedforward: bool = True,
    ) -> None:
        n = model.nv
        self.model = model
        self.n = n
        self.psi = diag_gain(psi, n, "psi")
        if not (k > 0 and np.all(self.psi > 0)):
            raise ValueError("controller gains psi and k must be positive")
        self.k = float(k)
        self.lambda_c = diag_gain(lambda_c, n, "lambda")
        self.rho_c = diag_gain(rho_c, n, "rho")
        self.disturbance_input = np.ones((n, 1)) if disturbance_input is None else disturbance_input
        self.disturbance_feedforward = disturbance_feedforward
        self.eta = np.zeros(n)
        self.s_c = np.zeros(n)

    def reset(self, eta0: GainLike) -> None:
        """Set η(0); it must be ≤ 0 (η = 0 with ρ_c = 0 gives computed torque)."""
        self.eta = diag_gain(eta0, self.n, "eta0")
        if np.any(self.eta > 0):
            raise ValueError("eta0 must not be positive")

    def desired_acceleration(
        self, q: Array, dq_hat: Array, y_r: Array, dy_r: Array, ddy_r: Array
    ) -> Array:
        """The bracket of eq. (18); also stores Ŝ_c (eq. 12) in ``s_c``."""
        de = dq_hat - dy_r
        self.s_c = de + self.psi * (q - y_r)
        # −ψ Ŝ_c + η tanh(k_c Ŝ_c) + ÿ_r − ψ (x̂2 − ẏ_r), with the two ψ terms gathered
        return self.eta * np.tanh(self.k * self.s_c) + ddy_r - self.psi * (self.s_c + de)

    def step(
        self,
        q: Array,
        dq_hat: Array,
        y_r: Array,
        dy_r: Array,
        ddy_r: Array,
        dt: float,
        m_p: float = 0.0,
        d: Array | None = None,
    ) -> Array:
        """The torque of eq. (18) at this sample, then advance η by eq. (15) over ``dt``.

        Returns the commanded (unsaturated) torque.
        """
        a_des = self.desired_acceleration(q, dq_hat, y_r, dy_r, ddy_r)
        u = self.model.inverse_dynamics(q, dq_hat, a_des, m_p) + self.model.friction * dq_hat
        if self.disturbance_feedforward and d is not None:
            u = u - self.disturbance_input @ d
        self.eta = self.eta - dt * (self.lambda_c * self.eta + self.rho_c * np.abs(self.s_c))
        return u


def saturate(u: Array, limit: Array) -> Array:
    """``|u_i| ≤ u_max,i`` (two ufuncs: np.clip's wrapper costs more than the clipping)."""
    return np.minimum(np.maximum(u, -limit), limit)
