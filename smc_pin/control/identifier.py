"""Projected least-squares identification of p = [m_p, d] (eqs. 19–41, solved by eq. 32).

At each sample, with a first-order finite difference ``a`` of the observer's x̂2 (as the paper
says),

    Φ p = ω,   Φ = [ Ĥ2 a + Ĉ2 x̂2 + Ĝ2 ,  −B_d ]              (n × n_p)
               ω = u − Ĥ1 a − Ĉ1 x̂2 − F̂ x̂2 − Ĝ1              (n)

``Ĥ2 a + Ĉ2 x̂2 + Ĝ2`` is RNEA with a 1 kg payload minus RNEA without it, and
``Ĥ1 a + Ĉ1 x̂2 + Ĝ1`` is the latter. Eq. (32): ``p̂ = clip((ΦᵀΦ)⁻¹ Φᵀ ω, p_min, p_max)``.

Which sample ``a`` is paired with is the caller's choice (``pairing`` in the simulation):

- ``"consistent"`` (default): ``a = (x̂2[k+1] − x̂2[k]) / T`` with q[k], x̂2[k], u[k], the sample the
  difference was integrated from. With the observer's Euler step this is exactly the acceleration
  the observer applied at sample k, and p̂ is then p̂_model + (ΦᵀΦ)⁻¹Φᵀ Ĥ (observer correction).
- ``"current"``: ``a = (x̂2[k] − x̂2[k−1]) / T`` with q[k], x̂2[k], u[k]. The torque u[k] has not yet
  acted on the difference, so ω carries ``u[k] − u[k−1]``; fed back raw this is a dead-beat loop on
  a delayed signal and the torque chatters between its limits (measured: total variation about
  16 000 N·m/s on the two-link, against 21 with the low-pass).

ΦᵀΦ is singular for ``n_p > n`` (refused) and may become ill-conditioned along a trajectory: when
the column-equilibrated reciprocal condition number of Φ falls below ``min_rcond``, or a column
vanishes, the step keeps the last estimate and counts it (``ill_conditioned_steps``).

Fed back raw into the controller, p̂ closes a high-gain discrete loop through the
finite-difference acceleration and the torque chatters between its limits (see the notes). The
fed-back value goes through :class:`EstimateFilter`, a first-order low-pass by default.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from smc_pin.control.base import IDENTIFIERS, Identifier
from smc_pin.control.small_linalg import cholesky_solve, equilibrated_rcond
from smc_pin.dynamics.interface import (
    Array,
    DynamicsModel,
    dry_friction_of,
    dry_friction_torque,
    dry_friction_velocity_of,
)


class ProjectedEstimate(Identifier):
    """What the least-squares identifiers share: the estimate ``p_hat`` of [m_p, d], projected
    onto [p_min, p_max], and the count of ill-conditioned samples."""

    n_p: int
    p_hat: Array
    p_min: Array
    p_max: Array
    min_rcond: float
    min_column_norm: float
    ill_conditioned_steps: int
    last_well_conditioned: bool

    def accept(self, gram: list[list[float]]) -> Array:
        """Solve the normal equations of the Gram matrix of [Φ | ω] and project the solution onto
        [p_min, p_max]; an ill-conditioned sample keeps the last estimate and is counted."""
        p = solve_normal(gram, self.n_p, self.min_rcond, self.min_column_norm)
        if p is None:
            self.ill_conditioned_steps += 1
            self.last_well_conditioned = False
        else:
            self.p_raw = p
            self.p_hat = np.minimum(np.maximum(p, self.p_min), self.p_max)
            self.last_well_conditioned = True
        return self.p_hat


@IDENTIFIERS.register("paper")
class ProjectedIdentifier(ProjectedEstimate):
    """State ``p_hat`` (the last estimate) and ``ill_conditioned_steps`` (a counter).

    ``needs_acceleration``: its ``step`` takes the finite-difference acceleration ``a`` and the
    torque of the same sample (the loop pairs them, ``pairing``)."""

    needs_acceleration = True

    def __init__(
        self,
        model: DynamicsModel,
        *,
        disturbance_input: Array,
        p0: Sequence[float] | Array,
        p_min: Sequence[float] | Array,
        p_max: Sequence[float] | Array,
        min_rcond: float = 1e-3,
        min_column_norm: float = 1e-9,
    ) -> None:
        self.model = model
        self.disturbance_input, self.p0, self.p_min, self.p_max = estimate_layout(
            model, disturbance_input, p0, p_min, p_max
        )
        n = model.nv
        self.n_p = len(self.p0)
        self.p_hat = self.p0.copy()
        self.min_rcond = float(min_rcond)
        self.min_column_norm = float(min_column_norm)
        self._dry = dry_friction_of(model)
        self._dry_vs = dry_friction_velocity_of(model)
        self.ill_conditioned_steps = 0
        self.last_well_conditioned = True
        # [Φ | ω] in one column-major buffer: the columns written each sample are contiguous, the
        # disturbance columns never change, and one product gives both ΦᵀΦ and Φᵀω
        self._augmented = np.empty((n, self.n_p + 1), order="F")
        self._augmented[:, 1 : self.n_p] = -self.disturbance_input
        self._phi = self._augmented[:, : self.n_p]
        self._omega = self._augmented[:, self.n_p]

    def reset(self) -> None:
        """Back to p̂(0), with the ill-conditioning counter at zero."""
        self.p_hat = self.p0.copy()
        self.ill_conditioned_steps = 0
        self.last_well_conditioned = True

    def regression(self, q: Array, dq_hat: Array, a: Array, u: Array) -> tuple[Array, Array]:
        """Φ and ω of the linear regression Φ p = ω at one sample (views of a buffer that the
        next call overwrites)."""
        # RNEA is affine in m_p (eqs. 7–9): τ(m) = τ(0) + m φ, both parts from one call
        tau0, phi_m = self.model.inverse_dynamics_affine(q, dq_hat, a)
        phi, omega = self._phi, self._omega
        phi[:, 0] = phi_m
        # ω = u − τ(0) − F x̂2
        np.subtract(u, tau0, out=omega)
        omega -= self.model.friction * dq_hat
        if self._dry is not None:
            omega -= dry_friction_torque(self._dry, dq_hat, self._dry_vs)
        return phi, omega

    def step(self, q: Array, dq_hat: Array, a: Array | None, u: Array) -> Array:
        """Eq. (32) at one sample: q, x̂2, the finite-difference acceleration and applied torque."""
        if a is None:
            raise ValueError("eq. (32) needs the acceleration a (needs_acceleration is True)")
        self.regression(q, dq_hat, a, u)
        aug = self._augmented if self.rows is None else self._augmented[self.rows]
        # [Φ | ω]ᵀ [Φ | ω] = [[ΦᵀΦ, Φᵀω], [ωᵀΦ, ωᵀω]]
        return self.accept(aug.T.dot(aug).tolist())


class TorqueBalance:
    """Eq. (32)'s regression at the sample it was solved for, as the momentum residual reads a
    regression (:class:`~smc_pin.control.momentum.MomentumRegression`'s sign:
    y = φ_m m_p + B_d d + τ_ext): y = −ω = Ĥ1 a + Ĉ1 x̂2 + Ĝ1 + F̂ x̂2 − u, φ_m = −(Ĥ2 a + Ĉ2 x̂2 + Ĝ2).

    With the consistent pairing, a = (x̂2[k+1] − x̂2[k]) / T and u[k] is the momentum balance
    over [t_k, t_{k+1}] in its acceleration form (the momentum's difference quotient with the
    same velocities, to first order in T): the residual costs no model call beyond the
    identifier's own. The identifier's step computes it; read after that step, before the
    next."""

    def __init__(self, identifier: ProjectedIdentifier) -> None:
        self.identifier = identifier
        self.model = identifier.model
        self.valid = True  # read only after the identifier's step
        self._coefficients = np.empty(identifier.n_p + 1)
        self._coefficients[-1] = -1.0

    def error(self, p: Array, disturbance_input: Array) -> Array:
        """y − φ_m m_p − B_d d (``disturbance_input`` is the identifier's B_d): one product
        with eq. (32)'s [Φ | ω], Φ [m_p, d] − ω."""
        c = self._coefficients
        c[:-1] = p
        return self.identifier._augmented.dot(c)

    @property
    def phi_m(self) -> Array:
        """The payload column (a new array at each read)."""
        return -self.identifier._phi[:, 0]


def estimate_layout(
    model: DynamicsModel,
    disturbance_input: Array,
    p0: Sequence[float] | Array,
    p_min: Sequence[float] | Array,
    p_max: Sequence[float] | Array,
) -> tuple[Array, Array, Array, Array]:
    """B_d, p̂(0), p_min, p_max of an identifier of [m_p, d], checked: n_p = 1 + k ≤ n unknowns,
    one value each, p_min ≤ p_max."""
    n, k = disturbance_input.shape
    if n != model.nv:
        raise ValueError(f"disturbance_input has {n} rows, the model has {model.nv} joints")
    n_p = 1 + k
    if n_p > n:
        raise ValueError(
            f"{n_p} unknowns (m_p and {k} disturbance channels) but only {n} equations: "
            "Φ^T Φ is singular; use at most n - 1 disturbance channels"
        )
    arrays = [np.asarray(a, dtype=np.float64).copy() for a in (p0, p_min, p_max)]
    for name, arr in zip(("p0", "p_min", "p_max"), arrays, strict=True):
        if arr.shape != (n_p,):
            raise ValueError(f"{name}: expected {n_p} values [m_p, d...], got {arr.size}")
    if np.any(arrays[1] > arrays[2]):
        raise ValueError("p_min must not exceed p_max")
    return np.asarray(disturbance_input, dtype=np.float64), arrays[0], arrays[1], arrays[2]


def solve_normal(
    gram: list[list[float]], n_p: int, min_rcond: float, min_column_norm: float
) -> Array | None:
    """(ΦᵀΦ) p = Φᵀω from the Gram matrix of [Φ | ω] (as nested lists), or None when Φ is
    ill-conditioned: a column below ``min_column_norm``, a column-equilibrated reciprocal
    condition number below ``min_rcond``, or a non-finite result."""
    diag = [gram[i][i] for i in range(n_p)]
    # the squared column norms are ≥ 0: their sum is finite exactly when each one is
    if not math.isfinite(sum(diag)) or min(diag) < min_column_norm**2:
        return None
    # rows of [[ΦᵀΦ, Φᵀω]]: the helpers read only the first n_p columns of A
    A = gram[:n_p] if n_p <= 2 else [row[:n_p] for row in gram[:n_p]]
    if equilibrated_rcond(A) < min_rcond:
        return None
    p = cholesky_solve(A, [row[n_p] for row in gram[:n_p]])
    # a sum of finite values is finite unless it overflows, which is as useless an estimate
    if p is None or not math.isfinite(sum(p)):
        return None
    return np.array(p)


class EstimateFilter:
    """What the controller (and optionally the observer) is fed of the estimate p̂.

    ``mode``:
      - ``"lowpass"``: first-order low-pass with time constant ``tau`` (exact discretisation,
        ``p_f += (1 − e^{−T/τ}) (p̂ − p_f)``); the documented default.
      - ``"raw"``: p̂ itself, each sample (the paper's literal scheme; it chatters, see the notes).
      - ``"off"``: the initial value ``p0`` throughout (identification runs open loop).
    """

    MODES = ("lowpass", "raw", "off")

    def __init__(self, p0: Sequence[float] | Array, *, mode: str = "lowpass", tau: float = 0.05):
        if mode not in self.MODES:
            raise ValueError(f"feedback mode {mode!r}: allowed {', '.join(self.MODES)}")
        if mode == "lowpass" and not tau > 0:
            raise ValueError("feedback tau must be positive")
        self.mode = mode
        self.tau = float(tau)
        self.p0 = np.asarray(p0, dtype=np.float64).copy()
        self.value = self.p0.copy()
        self._dt, self._alpha = 0.0, 0.0

    def reset(self) -> None:
        """Back to the initial value ``p0``."""
        self.value = self.p0.copy()

    def step(self, p_hat: Array, dt: float) -> Array:
        """Update with the newest estimate; returns the value to feed back."""
        if self.mode == "raw":
            self.value = p_hat.copy()
        elif self.mode == "lowpass":
            if dt != self._dt:  # the gain of the exact discretisation, computed once per period
                self._dt, self._alpha = dt, 1.0 - math.exp(-dt / self.tau)
            self.value = self.value + self._alpha * (p_hat - self.value)
        return self.value
