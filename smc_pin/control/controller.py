"""Sliding-mode controllers of the eq. (12), (15), (18) family.

The paper's adaptive-gain smooth sliding-mode controller:

    Ŝ_c = x̂2 − ẏ_r + ψ (x1 − y_r)
    η'  = −λ_c η − ρ_c |Ŝ_c|
    û   = Ĉ x̂2 + F̂ x̂2 + Ĝ + Ĥ [ −ψ Ŝ_c + η tanh(k_c Ŝ_c) + ÿ_r − ψ (x̂2 − ẏ_r) ] − B_d d̂

The printed eq. (18) closes Ĥ's bracket before ``+ ÿ_r − ψ(x̂2 − ẏ_r)``; eq. (16) and the units
say the whole desired acceleration is multiplied by Ĥ, as above. ``Ĉ x̂2 + Ĝ + Ĥ a`` is one RNEA
call. With η ≡ 0 the law is computed torque with PD gains ψ², 2ψ. The ``− B_d d̂`` feed-forward
is an extension of the paper and can be switched off.

The baselines of the same family differ only in the switching term η f(k Ŝ_c): computed torque
(η ≡ 0), classical SMC (f = sign, constant η) and smooth SMC (f = tanh, constant η).
"""

from __future__ import annotations

import numpy as np

from smc_pin.control.base import CONTROLLERS, Controller
from smc_pin.control.gains import GainAdaptation, GainLike, diag_gain
from smc_pin.dynamics.interface import (
    Array,
    DynamicsModel,
    dry_friction_of,
    dry_friction_torque,
    dry_friction_velocity_of,
)


class SlidingModeController(Controller):
    """The eq. (18) family: û = model torque + Ĥ [−ψ Ŝ_c + η f(k Ŝ_c) + ÿ_r − ψ (x̂2 − ẏ_r)].

    - ``switching``: f = tanh (the paper's k-tanh) or sign (the classical relay);
    - ``adaptive``: η follows eq. (15) (the paper's λ-modification) or stays at η(0) (a constant
      gain; η(0) = 0 gives computed torque with PD gains ψ², 2ψ).

    State ``eta`` (the diagonal of η, ≤ 0); ``s_c`` holds the last sliding surface. The estimate
    [m̂_p, d̂] is the caller's (the identifier's, through ``step``): ``adapts_estimate`` is False.
    """

    def __init__(
        self,
        model: DynamicsModel,
        *,
        psi: GainLike,
        k: float = 1.0,
        switching: str = "tanh",
        adaptive: bool = True,
        lambda_c: GainLike = 1.0,
        rho_c: GainLike = 1.0,
        disturbance_input: Array | None = None,
        disturbance_feedforward: bool = True,
    ) -> None:
        if switching not in ("tanh", "sign"):
            raise ValueError(f"switching {switching!r}: allowed tanh, sign")
        n = model.nv
        self.model = model
        self.n = n
        self.psi = diag_gain(psi, n, "psi")
        if not (k > 0 and np.all(self.psi > 0)):
            raise ValueError("controller gains psi and k must be positive")
        self.k = float(k)
        self.switching = switching
        self._switch = np.tanh if switching == "tanh" else np.sign
        self.adaptive = adaptive
        self.adaptation = GainAdaptation(
            diag_gain(lambda_c, n, "lambda"), diag_gain(rho_c, n, "rho")
        )
        self.disturbance_input = np.ones((n, 1)) if disturbance_input is None else disturbance_input
        self.disturbance_feedforward = disturbance_feedforward
        self._dry = dry_friction_of(model)
        self._dry_vs = dry_friction_velocity_of(model)
        self.eta0 = np.zeros(n)
        self.eta = np.zeros(n)
        self.s_c = np.zeros(n)

    def reset(self, eta0: GainLike | None = None) -> None:
        """Set η(0), which must be ≤ 0 (η = 0 with ρ_c = 0 gives computed torque); without an
        argument, back to the η(0) of the last call."""
        if eta0 is not None:
            eta0 = diag_gain(eta0, self.n, "eta0")
            if np.any(eta0 > 0):
                raise ValueError("eta0 must not be positive")
            self.eta0 = eta0
        self.eta = self.eta0.copy()
        self.s_c = np.zeros(self.n)

    def desired_acceleration(
        self, q: Array, dq_hat: Array, y_r: Array, dy_r: Array, ddy_r: Array
    ) -> Array:
        """The bracket of eq. (18); also stores Ŝ_c (eq. 12) in ``s_c``."""
        de = dq_hat - dy_r
        self.s_c = de + self.psi * (q - y_r)
        # −ψ Ŝ_c + η f(k_c Ŝ_c) + ÿ_r − ψ (x̂2 − ẏ_r), with the two ψ terms gathered
        return self.eta * self._switch(self.k * self.s_c) + ddy_r - self.psi * (self.s_c + de)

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
        if self._dry is not None:  # the model's dry friction, compensated (smooth)
            u = u + dry_friction_torque(self._dry, dq_hat, self._dry_vs)
        if self.disturbance_feedforward and d is not None:
            u = u - self.disturbance_input.dot(d)  # .dot: half the call cost of @ here
        if self.adaptive:  # eq. (15)
            self.eta = self.adaptation.step(self.eta, abs(self.s_c), dt)
        return u


@CONTROLLERS.register("adaptive_smc")
class AdaptiveSmoothSMC(SlidingModeController):
    """The paper's controller: k-tanh switching with the adaptive gain of eq. (15)."""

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
        super().__init__(
            model, psi=psi, k=k, switching="tanh", adaptive=True, lambda_c=lambda_c,
            rho_c=rho_c, disturbance_input=disturbance_input,
            disturbance_feedforward=disturbance_feedforward,
        )  # fmt: skip


@CONTROLLERS.register("computed_torque")
class ComputedTorque(SlidingModeController):
    """Feedback linearisation with PD gains ψ², 2ψ: the paper's law with η ≡ 0."""

    def __init__(
        self,
        model: DynamicsModel,
        *,
        psi: GainLike,
        disturbance_input: Array | None = None,
        disturbance_feedforward: bool = True,
    ) -> None:
        super().__init__(
            model, psi=psi, adaptive=False, disturbance_input=disturbance_input,
            disturbance_feedforward=disturbance_feedforward,
        )  # fmt: skip
        self.reset(0.0)


class ConstantGainSMC(SlidingModeController):
    """Sliding mode with a constant switching gain K (η ≡ −K, rad/s²): the classical baselines."""

    switching_function = "tanh"

    def __init__(
        self,
        model: DynamicsModel,
        *,
        psi: GainLike,
        gain: GainLike,
        k: float = 1.0,
        disturbance_input: Array | None = None,
        disturbance_feedforward: bool = True,
    ) -> None:
        super().__init__(
            model, psi=psi, k=k, switching=self.switching_function, adaptive=False,
            disturbance_input=disturbance_input, disturbance_feedforward=disturbance_feedforward,
        )  # fmt: skip
        self.reset(-np.asarray(gain, dtype=float))


@CONTROLLERS.register("sign_smc")
class SignSMC(ConstantGainSMC):
    """Classical sliding mode: f = sign, constant gain (it chatters by design)."""

    switching_function = "sign"


@CONTROLLERS.register("tanh_smc")
class TanhSMC(ConstantGainSMC):
    """Smooth sliding mode: f = tanh, constant gain."""

    switching_function = "tanh"


def saturate(u: Array, limit: Array, neg_limit: Array | None = None) -> Array:
    """``|u_i| ≤ u_max,i``; a loop passes ``neg_limit = −limit`` computed once.

    Two ufuncs: np.clip's wrapper costs more than the clipping.
    """
    return np.minimum(np.maximum(u, -limit if neg_limit is None else neg_limit), limit)
