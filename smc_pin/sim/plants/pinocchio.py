"""The rigid-body plant of eq. (5), integrated by RK4 through Pinocchio's ABA.

    H(q, m_p) q̈ + C(q, q̇, m_p) q̇ + F q̇ + τ_c(q̇) + G(q, m_p) = u + B_d d

with the true, time-varying m_p(t) and d(t) read at every RK4 stage, the torque u held over the
period (zero-order hold) and ``substeps`` RK4 steps per period. F is the viscous friction of the
model (the URDF's ``damping`` unless the config overrides it). τ_c is dry (Coulomb) friction
from the URDF's ``friction`` attribute, smoothed as ``F_c tanh(q̇ / v_s)`` so that an explicit
integrator can take it (an exact stick–slip model needs event detection RK4 does not have);
``coulomb=False`` switches it off. The plant has no joint stops.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from smc_pin.dynamics.interface import Array, DynamicsModel, dry_friction_torque
from smc_pin.sim.plants.base import Plant, Scenario, StageSignals


def rk4_step(
    fd: Callable[[Array, Array, Array, float], Array],
    F: Array,
    q: Array,
    v: Array,
    tau: Array,
    h: float,
    m_p: tuple[float, float, float],
    ext: tuple[Array, Array, Array],
) -> tuple[Array, Array]:
    """One RK4 step of q̈ = fd(q, q̇, τ + B_d d − F q̇, m_p); m_p/ext at t, t + h/2, t + h.

    The increments are taken on the velocity alone (k_q of a stage is the v of the stage before),
    which is the same RK4 with half the array arithmetic; and since v2 + v3 = 2v + (h/2)(a1 + a2)
    and v4 = v + h a3, the position increment v + 2(v2 + v3) + v4 is 6v + h (a1 + a2 + a3).
    """
    u1 = tau + ext[1]
    half = 0.5 * h
    a1 = fd(q, v, tau + ext[0] - F * v, m_p[0])
    v2 = v + half * a1
    a2 = fd(q + half * v, v2, u1 - F * v2, m_p[1])
    v3 = v + half * a2
    a3 = fd(q + half * v2, v3, u1 - F * v3, m_p[1])
    v4 = v + h * a3
    a4 = fd(q + h * v3, v4, tau + ext[2] - F * v4, m_p[2])
    a23 = a2 + a3
    q_next = q + h * (v + (h / 6.0) * (a1 + a23))
    v_next = v + (h / 6.0) * (a1 + 2.0 * a23 + a4)
    return q_next, v_next


def with_dry_friction(
    fd: Callable[[Array, Array, Array, float], Array], dry: Callable[[Array], Array]
) -> Callable[[Array, Array, Array, float], Array]:
    """``fd`` with the dry friction torque taken off the torque: the RK4 step above then
    integrates it too (a separate wrapper, so that the plant without dry friction, the
    common case, pays nothing for it)."""

    def forward(q: Array, v: Array, tau: Array, m_p: float) -> Array:
        return fd(q, v, tau - dry(v), m_p)

    return forward


def with_locked_joints(
    fd: Callable[[Array, Array, Array, float], Array],
    inverse: Callable[[Array, float], Array],
    locked: list[int],
) -> Callable[[Array, Array, Array, float], Array]:
    """``fd`` with the joints ``locked`` held by their brakes: the brake's torque λ on those
    joints alone keeps their acceleration zero, q̈ = H⁻¹(τ − b + E λ) with
    λ = −(E' H⁻¹ E)⁻¹ E' q̈_free (E the locked joints' columns of the identity); the other
    joints move as the arm with those joints rigid does."""

    def forward(q: Array, v: Array, tau: Array, m_p: float) -> Array:
        a = fd(q, v, tau, m_p)
        columns = inverse(q, m_p)[:, locked]
        brake = np.linalg.solve(columns[locked], -a[locked])
        return a + columns @ brake

    return forward


class PinocchioPlant(Plant):
    """RK4 on a :class:`~smc_pin.dynamics.interface.DynamicsModel` (the URDF robot or the
    paper's closed form). A model with ``prepare_payloads`` (a
    :class:`~smc_pin.dynamics.robot.RobotModel`) is handed each block of stage masses m_p(t)
    before the plant integrates through it.

    Args:
        model: the plant's dynamics (its ``friction`` is the viscous F).
        scenario: the true m_p(t) and B_d d(t).
        period: the control period T over which a torque is held.
        substeps: RK4 steps per period.
        coulomb: dry friction F_c per joint (N·m; zeros for none).
        coulomb_velocity: v_s of the smooth model ``F_c tanh(q̇ / v_s)`` (rad/s).
    """

    # the state as plain attributes, rebound by each advance (read on every sample)
    q: Array = np.zeros(0)
    v: Array = np.zeros(0)

    def __init__(
        self,
        model: DynamicsModel,
        scenario: Scenario,
        *,
        period: float,
        substeps: int = 1,
        coulomb: Array | None = None,
        coulomb_velocity: float = 0.01,
    ) -> None:
        if substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        if not coulomb_velocity > 0:
            raise ValueError("coulomb_velocity must be positive")
        self.model = model
        self.scenario = scenario
        self.nv = model.nv
        self.joint_names = list(model.joint_names)
        self.torque_limit = model.torque_limit.copy()
        self.period = float(period)
        self.substeps = int(substeps)
        self.h = self.period / self.substeps
        self.coulomb = np.zeros(self.nv) if coulomb is None else np.asarray(coulomb, float).copy()
        self.coulomb_velocity = float(coulomb_velocity)
        Fc, vs = self.coulomb, self.coulomb_velocity
        self.dry: Callable[[Array], Array] | None = (
            (lambda v: dry_friction_torque(Fc, v, vs)) if self.coulomb.any() else None
        )
        self._forward = (
            with_dry_friction(model.forward_dynamics, self.dry) if self.dry is not None else None
        )
        # a model that can compute the payload's parameters of a block of stage masses at once
        # (a RobotModel) is given each block as it is loaded
        self._prepare: Callable[[list[float]], None] | None = getattr(
            model, "prepare_payloads", None
        )
        self.q = np.zeros(self.nv)
        self.v = np.zeros(self.nv)
        self.t0, self.k = 0.0, 0
        self._stages = StageSignals(scenario, self.h / 2)
        self._locked: list[int] = []  # the joints a brake holds (hold_joints)
        self._free_forward = self._forward  # the dynamics without a brake

    @property
    def t(self) -> float:
        return self.t0 + self.k * self.period

    def reset(self, q0: Array, dq0: Array, t0: float = 0.0) -> None:
        self.q = np.asarray(q0, dtype=np.float64).copy()
        self.v = np.asarray(dq0, dtype=np.float64).copy()
        self.t0, self.k = float(t0), 0
        self._stages = StageSignals(self.scenario, self.h / 2, t0)
        self._locked, self._forward = [], self._free_forward

    def hold_joints(self, positions: dict[int, float]) -> None:
        """The joints of ``positions`` held by their brakes from now on (those no longer in it
        released): a joint caught moving is stopped by an impulse on its own joint, which
        changes the others' velocities as it would (Δq̇ = H⁻¹ E ι, with E' q̇ = 0 after), and
        the plant integrates the arm with those joints rigid (:func:`with_locked_joints`)."""
        locked = sorted(positions)
        q, v = self.q.copy(), self.v.copy()
        if locked != self._locked:
            self._locked = locked
            if not locked:
                self._forward = self._free_forward
            else:
                fd = self._free_forward or self.model.forward_dynamics
                self._forward = with_locked_joints(fd, self.model.mass_matrix_inverse, locked)
                m_now = float(self.scenario.payload(np.array([self.t]))[0])
                columns = self.model.mass_matrix_inverse(q, m_now)[:, locked]
                v = v + columns @ np.linalg.solve(columns[locked], -v[locked])
        for j, value in positions.items():  # (what the integration's error moved, back)
            q[j], v[j] = value, 0.0
        self.q, self.v = q, v

    def advance(self, u: Array) -> None:
        """Integrate over [t_k, t_k + T] with the torque held (RK4, ``substeps``)."""
        sub = self.substeps
        base = 2 * sub * self.k  # every RK4 stage time is a multiple of h/2
        stages = self._stages
        if stages.first <= base and base + 2 * sub < stages.end:
            off = base - stages.first
        else:
            off = stages.load(base, base + 2 * sub)
            if self._prepare is not None:
                self._prepare(stages.mass)
        m, ext, h = stages.mass, stages.torque, self.h
        # the model's method looked up here (not kept): a wrapper on it (the bench counts the
        # calls) must see them
        model = self.model
        fd = model.forward_dynamics if self._forward is None else self._forward
        F = model.friction
        q, v = self.q, self.v
        for j in range(sub):
            i = off + 2 * j
            q, v = rk4_step(
                fd, F, q, v, u, h, (m[i], m[i + 1], m[i + 2]),
                (ext[i], ext[i + 1], ext[i + 2]),
            )  # fmt: skip
        self.q, self.v = q, v
        self.k += 1
