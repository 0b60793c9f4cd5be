"""Identification from the generalized momentum, and the per-joint momentum residual.

With the momentum p = H(q) q̇ and Ḣ = C + Cᵀ (the skew property), the robot's equation
H q̈ + C q̇ + F q̇ + G = u + B_d d (eq. 5) reads ṗ = u + B_d d + Cᵀq̇ − G − F q̇: no
acceleration. With the payload split of eqs. (7)–(9) (p = p1 + m_p p2, f = f1 + m_p f2,
f1 = C1ᵀq̇ − G1 − F q̇, f2 = C2ᵀq̇ − G2) and the sampled loop's zero-order hold (u[k−1] acts over
[t_{k−1}, t_k]), one period gives the exact regression

    y_k = (p1[k] − p1[k−1]) / T − u[k−1] − ½ (f1[k−1] + f1[k])
    φ_k = [ −(p2[k] − p2[k−1]) / T + ½ (f2[k−1] + f2[k]),  B_d ]
    y_k = φ_k [m_p, d]ᵀ  (+ τ_ext: whatever torque the model misses)

Pairing u[k] with p[k] instead of u[k−1] is the classic one-sample bug: its error grows as the
filter below gets faster. :class:`MomentumRegression` low-passes y and φ with the same
first-order filter (time constant ``tau``; the equation is linear, so it survives the filter), so
that the momentum's difference quotient becomes a filtered derivative and nothing is
differentiated twice. :class:`MomentumIdentifier` solves the filtered equation for [m_p, d] by
least squares over the n joint equations (per sample, or summed over a sliding window), with the
projection onto the bounds and the conditioning test of eq. (32)'s identifier.

:class:`MomentumResidual` is the momentum observer (De Luca and Mattone, 2005) in its sampled
form: r_k = r_{k−1} + (1 − e^{−K_O T}) (y_k − φ_k p̂ − r_{k−1}), a first-order estimate, per joint,
of the torque the model misses after the identified payload and disturbance. Fed back as −r it
rejects that torque joint by joint, which the one disturbance channel d̂ shared by every joint
cannot.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence

import numpy as np

from smc_pin.control.base import IDENTIFIERS
from smc_pin.control.identifier import (
    ProjectedEstimate,
    TorqueBalance,
    estimate_layout,
    solve_normal,
)
from smc_pin.dynamics.interface import (
    Array,
    DynamicsModel,
    dry_friction_of,
    dry_friction_torque,
    dry_friction_velocity_of,
)
from smc_pin.dynamics.payload_moments import PayloadMoments
from smc_pin.dynamics.robot import RobotModel


class MomentumRegression:
    """y_k and the payload column of φ_k (above), raw and low-passed, from (q, q̇, u[k−1]).

    State: the previous sample's momentum terms and the filters. ``step`` returns False at the
    first sample after a reset (there is no previous one yet).
    """

    def __init__(
        self, model: DynamicsModel, *, period: float, tau: float, filtered: bool = True,
        moments: PayloadMoments | None = None,
    ) -> None:  # fmt: skip
        self.filtered = filtered  # False: the raw y, φ only (the residual needs no filter)
        #: with the payload's first moments as unknowns: its four columns ``phi4`` (and
        #: ``phi4_f``); ``phi_m`` stays the column at the configured COM, the payload the
        #: controller's model assumes (the residual is what that model misses)
        self.moments = moments
        if not tau > 0:
            raise ValueError(f"momentum tau must be positive, got {tau}")
        self.model = model
        self.period = float(period)
        self.tau = float(tau)
        self.alpha = 1.0 - math.exp(-self.period / self.tau)
        self._dry = dry_friction_of(model)
        self._dry_vs = dry_friction_velocity_of(model)
        self.n = model.nv
        self.reset()

    def reset(self) -> None:
        self._prev: tuple[Array, Array, Array, Array] | None = None
        self.valid = False  # y, φ hold a sample's values (not before the second sample)
        self.y = np.zeros(self.n)  # raw y_k
        self.phi_m = np.zeros(self.n)  # raw payload column of φ_k
        self.y_f: Array | None = None  # filtered
        self.phi_m_f: Array | None = None
        self.phi4 = np.zeros((self.n, 4))
        self.phi4_f: Array | None = None
        self._prev4: tuple[Array, Array] | None = None

    def skip(self) -> None:
        """A sample missed: the next one starts the difference anew (the filters keep their
        state)."""
        self._prev = None
        self._prev4 = None
        self.valid = False

    def error(self, p: Array, disturbance_input: Array) -> Array:
        """y − φ_m m_p − B_d d: what the estimate p = [m_p, d] leaves of the last sample's y."""
        return self.y - self.phi_m * p[0] - disturbance_input.dot(p[1:])

    def step(self, q: Array, v: Array, u_prev: Array) -> bool:
        """Advance with the sample (q[k], q̇[k]) and the torque held over the period before it."""
        p1, p2, f1, f2 = self.model.momentum_affine(q, v)
        f1 = f1 - self.model.friction * v
        if self._dry is not None:
            f1 = f1 - dry_friction_torque(self._dry, v, self._dry_vs)
        prev, self._prev = self._prev, (p1, p2, f1, f2)
        if self.moments is not None:
            prev4, self._prev4 = self._prev4, self.moments.momentum_columns(q, v)
        if prev is None:
            return False
        q1, q2, g1, g2 = prev
        T = self.period
        self.y = (p1 - q1) / T - u_prev - 0.5 * (g1 + f1)
        self.phi_m = (q2 - p2) / T + 0.5 * (g2 + f2)
        if self.moments is not None and prev4 is not None and self._prev4 is not None:
            (P0, F0), (P1, F1) = prev4, self._prev4
            self.phi4 = (P0 - P1) / T + 0.5 * (F0 + F1)
        self.valid = True
        if not self.filtered:
            return True
        if self.moments is not None:
            if self.phi4_f is None:
                self.phi4_f = self.phi4.copy()
            else:
                self.phi4_f = self.phi4_f + self.alpha * (self.phi4 - self.phi4_f)
        if self.y_f is None or self.phi_m_f is None:  # start the filters on the first values
            self.y_f, self.phi_m_f = self.y.copy(), self.phi_m.copy()
        else:
            a = self.alpha
            self.y_f = self.y_f + a * (self.y - self.y_f)
            self.phi_m_f = self.phi_m_f + a * (self.phi_m - self.phi_m_f)
        return True


@IDENTIFIERS.register("momentum")
class MomentumIdentifier(ProjectedEstimate):
    """[m_p, d] from the filtered momentum balance: least squares over the n joint equations,
    per sample (``window`` = 0) or summed over the last ``window`` seconds, projected onto
    [p_min, p_max]. State ``p_hat``, ``ill_conditioned_steps``, ``last_well_conditioned``."""

    needs_acceleration = False

    def __init__(
        self,
        model: DynamicsModel,
        *,
        disturbance_input: Array,
        period: float,
        p0: Sequence[float] | Array,
        p_min: Sequence[float] | Array,
        p_max: Sequence[float] | Array,
        tau: float = 0.05,
        window: float = 0.0,
        min_rcond: float = 1e-3,
        min_column_norm: float = 1e-9,
        first_moments: bool = False,
        com_reach: float = 0.5,
    ) -> None:
        if not window >= 0:
            raise ValueError(f"momentum window must be >= 0 s, got {window}")
        self.model = model
        self.disturbance_input, self.p0, self.p_min, self.p_max = estimate_layout(
            model, disturbance_input, p0, p_min, p_max
        )
        n, self.n_p = model.nv, len(self.p0)
        # with ``first_moments`` the unknowns are [m_p, m c, d] (``p_hat`` stays [m_p, d]; the
        # moments are ``first_moments``, the COM ``com_hat``), each m c within ``com_reach`` m
        # times the largest mass of the frame's origin
        moments = None
        if first_moments:
            if not isinstance(model, RobotModel):
                raise ValueError("first_moments needs a URDF model (RobotModel)")
            if self.n_p + 3 > n:
                raise ValueError(
                    f"{self.n_p + 3} unknowns (m_p, its three first moments and "
                    f"{self.n_p - 1} disturbance channels) but only {n} equations"
                )
            moments = PayloadMoments(model)
        self.n_unknowns = self.n_p + (3 if moments is not None else 0)
        reach = float(com_reach) * max(abs(self.p_max[0]), abs(self.p_min[0]))
        self._lower = np.concatenate([self.p_min[:1], [-reach] * (self.n_unknowns - self.n_p),
                                      self.p_min[1:]])  # fmt: skip
        self._upper = np.concatenate([self.p_max[:1], [reach] * (self.n_unknowns - self.n_p),
                                      self.p_max[1:]])  # fmt: skip
        self.regression = MomentumRegression(model, period=period, tau=tau, moments=moments)
        self.min_rcond = float(min_rcond)
        self.min_column_norm = float(min_column_norm)
        self.window_samples = max(1, int(round(window / period))) if window > 0 else 1
        # [φ_f | y_f] in one buffer, its disturbance columns fixed (B_d filtered is B_d)
        self._augmented = np.empty((n, self.n_unknowns + 1), order="F")
        self._augmented[:, self.n_unknowns - self.n_p + 1 : self.n_unknowns] = (
            self.disturbance_input
        )
        self.reset()

    def reset(self) -> None:
        self.regression.reset()
        self.p_hat = self.p0.copy()
        self.ill_conditioned_steps = 0
        self.last_well_conditioned = True
        self._grams: deque[Array] = deque()
        self._gram_sum = np.zeros((self.n_unknowns + 1, self.n_unknowns + 1))
        moments = self.regression.moments
        self.first_moments: Array | None = (
            None if moments is None else self.p0[0] * moments.default_com
        )
        self._com: Array | None = None if moments is None else moments.default_com.copy()

    def skip(self) -> None:
        """A sample missed: the momentum's next difference starts anew."""
        self.regression.skip()

    def step(self, q: Array, v: Array, a: Array | None, u_prev: Array) -> Array:
        """One sample: q[k], the velocity q̇[k] (any source), and u[k−1], the torque held over
        [t_{k−1}, t_k] (``a`` is not used: nothing is differentiated)."""
        reg = self.regression
        if not reg.step(q, v, u_prev):
            return self.p_hat
        aug = self._augmented
        if reg.moments is not None:
            aug[:, :4] = reg.phi4_f
        else:
            aug[:, 0] = reg.phi_m_f
        aug[:, self.n_unknowns] = reg.y_f
        if self.rows is not None:
            aug = aug[self.rows]
        gram = aug.T.dot(aug)  # .dot: half the call cost of @ on these shapes
        if self.window_samples > 1:
            self._grams.append(gram)
            self._gram_sum = self._gram_sum + gram
            if len(self._grams) > self.window_samples:
                self._gram_sum = self._gram_sum - self._grams.popleft()
            gram = self._gram_sum
        if reg.moments is None:
            return self.accept(gram.tolist())
        return self._accept_moments(gram.tolist())

    def _accept_moments(self, gram: list[list[float]]) -> Array:
        """:meth:`accept` for [m_p, m c, d]: the moments kept apart from ``p_hat`` (the
        controller, the observer and the residual go on with m̂_p at the configured COM)."""
        p = solve_normal(gram, self.n_unknowns, self.min_rcond, self.min_column_norm)
        if p is None:
            self.ill_conditioned_steps += 1
            self.last_well_conditioned = False
            return self.p_hat
        self.p_raw = np.concatenate([p[:1], p[4:]])
        p = np.minimum(np.maximum(p, self._lower), self._upper)
        self.p_hat = np.concatenate([p[:1], p[4:]])
        self.first_moments = p[1:4].copy()
        self.last_well_conditioned = True
        if p[0] > 1e-3 * max(abs(self.p_max[0]), 1e-300):  # a COM of a mass, not of noise
            self._com = p[1:4] / p[0]
        return self.p_hat

    @property
    def com_hat(self) -> Array | None:
        """The payload's COM estimate in its frame (m), with ``first_moments``."""
        return self._com


class MomentumResidual:
    """The momentum observer's residual r (per joint, N·m): what the model misses after the
    estimate [m̂_p, d̂], through a first-order lag of bandwidth ``gain`` (K_O, 1/s).

    Its regression is its own (:class:`MomentumRegression`, unfiltered), the momentum
    identifier's (shared: the identifier's step advances it), or eq. (32)'s at the same
    sample (a :class:`~smc_pin.control.identifier.TorqueBalance`, ``after_identifier``: the
    residual of sample k is then stepped after the observer's and the identifier's steps, from
    the observer's x̂2[k + 1], and used at sample k + 1, as the momentum form would compute it
    there).

    ``friction_velocity`` (:meth:`step`): the velocity the model's friction (viscous and dry)
    is taken at instead of the regression's ``v``; the controller passes the observer's x̂1'
    on eq. (32)'s regression. Under a torque the model misses (a contact, a lost actuator)
    x̂2 lags q̇ by about Γ1/Γ2 times the acceleration it causes, and F̂ x̂2 then cancels part of
    the residual, most on a light joint with friction (the Kinova's last joint: r's peak 0.15
    of a contact's true torque, 0.85 with x̂1'), while x̂1 stays on q and its rate on q̇ (its
    noise Γ1 times the encoder's)."""

    def __init__(
        self,
        model: DynamicsModel,
        *,
        disturbance_input: Array,
        period: float,
        gain: float,
        regression: MomentumRegression | TorqueBalance | None = None,
    ) -> None:
        if not gain > 0:
            raise ValueError(f"residual_gain must be positive, got {gain}")
        self.gain = float(gain)
        self.beta = 1.0 - math.exp(-self.gain * period)
        self.disturbance_input = np.asarray(disturbance_input, dtype=np.float64)
        # the identifier's when given (its step advances it), else its own
        self.after_identifier = isinstance(regression, TorqueBalance)
        self._own: MomentumRegression | None = None
        if regression is None:
            self._own = regression = MomentumRegression(
                model, period=period, tau=1.0, filtered=False
            )
        self.regression: MomentumRegression | TorqueBalance = regression
        self.r = np.zeros(model.nv)
        friction = np.asarray(model.friction, dtype=np.float64)
        self._viscous = friction if friction.any() else None
        self._dry = dry_friction_of(model)
        self._dry_vs = dry_friction_velocity_of(model)
        # r ← (1 − β) r + β (e + F̂ (v_f − v)) as [β I, β F̂, −β F̂, (1 − β) I] [e; v_f; v; r]
        # (with a friction velocity and viscous friction)
        n, beta = model.nv, self.beta
        self._blend = None if self._viscous is None else np.hstack([
            beta * np.eye(n), np.diag(beta * self._viscous), np.diag(-beta * self._viscous),
            (1.0 - beta) * np.eye(n),
        ])  # fmt: skip

    def reset(self) -> None:
        if self._own is not None:
            self._own.reset()
        self.r = np.zeros_like(self.r)

    def skip(self) -> None:
        """A sample missed: r is held, its regression restarts (a shared one is the
        identifier's to restart)."""
        if self._own is not None:
            self._own.skip()

    def step(
        self,
        q: Array,
        v: Array,
        u_prev: Array,
        p_hat: Array,
        friction_velocity: Array | None = None,
    ) -> Array:
        """Advance one sample; ``p_hat`` is the estimate the controller compensates;
        ``friction_velocity``: the velocity the model's friction is taken at, when not ``v``
        (the regression's, at ``v``, is replaced: see the class)."""
        reg = self.regression
        if self._own is not None:
            self._own.step(q, v, u_prev)
        if reg.valid:
            e = reg.error(p_hat, self.disturbance_input)
            if friction_velocity is not None:  # e + F̂ (v_f − v) + dry(v_f) − dry(v)
                if self._dry is not None:
                    e += dry_friction_torque(self._dry, friction_velocity, self._dry_vs)
                    e -= dry_friction_torque(self._dry, v, self._dry_vs)
                if self._blend is not None:
                    # the viscous term and the lag in one product (fewer numpy calls than the
                    # four element-wise operations on a few joints)
                    self.r = self._blend.dot(np.concatenate((e, friction_velocity, v, self.r)))
                    return self.r
            # r + β (e − r) in place on e (a new array: a returned r keeps its value)
            e -= self.r
            e *= self.beta
            e += self.r
            self.r = e
        return self.r


def residual_loop_damping(gamma1: float, gamma2: float, gain: float) -> float:
    """The damping ratio of the loop the observer told the residual closes (``1.0`` when its
    poles are real): s³ + Γ1 s² + Γ2 s + K_O Γ2 (stable for K_O < Γ1). A lightly damped loop
    rings after every step of the torque the model misses (a grasp, a release, a collision):
    Γ1 = 200, Γ2 = 1e4 give ζ = 0.23 at K_O = 80 and 0.06 at K_O = 150."""
    roots = np.roots([1.0, gamma1, gamma2, gain * gamma2])
    complex_roots = roots[np.abs(roots.imag) > 1e-9 * np.abs(roots)]
    if complex_roots.size == 0:
        return 1.0
    return float(np.min(-complex_roots.real / np.abs(complex_roots)))


def residual_gain_for_damping(gamma1: float, gamma2: float, damping: float) -> float:
    """The largest K_O whose loop (:func:`residual_loop_damping`) has at least ``damping``."""
    low, high = 0.0, float(gamma1)  # the damping falls as K_O grows to Γ1 (where it is 0)
    for _ in range(60):
        mid = 0.5 * (low + high)
        low, high = (
            (mid, high) if residual_loop_damping(gamma1, gamma2, mid) >= damping else (low, mid)
        )
    return low
