"""The control layer's extension points: one abstract base and one registry per family.

- :class:`Controller` (registry :data:`CONTROLLERS`, the config's ``controller.type``): a torque
  law u(q, q̇, y_r, ẏ_r, ÿ_r, p̂), the eq. (18) family and the baselines;
- :class:`Identifier` (registry :data:`IDENTIFIERS`, ``identifier.method``): an on-line estimate
  of p = [m_p, d], eq. (32) and the momentum regression;
- :class:`Reference`: y_r(t) and its two derivatives (the references themselves, and their
  registry, are the simulation layer's: :mod:`smc_pin.sim.references`).

A new entry subclasses its base and registers itself, e.g.
``@CONTROLLERS.register("my_smc") class MySMC(Controller): ...``; the schema then accepts its name.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np
import numpy.typing as npt

from smc_pin.control.gains import GainLike
from smc_pin.dynamics.interface import Array, DynamicsModel
from smc_pin.registry import Registry

__all__ = ["CONTROLLERS", "IDENTIFIERS", "Controller", "Identifier", "Reference"]


class Reference(ABC):
    """A joint reference: y_r, ẏ_r, ÿ_r at an array of times."""

    #: the number of joints
    n: int

    @abstractmethod
    def sample(self, t: Array) -> tuple[Array, Array, Array]:
        """``(y_r, ẏ_r, ÿ_r)`` at the times ``t``, each of shape ``(len(t), n)``."""


class Controller(ABC):
    """A torque law on the nominal model ``model``.

    State: ``eta`` (the switching gain η of eq. 15, zero for a law without one) and ``s_c`` (the
    last sliding surface, eq. 12). ``adapts_estimate``: True for a law that adapts its own
    estimate ``p_hat`` of [m_p, d] (Slotine–Li); the loop then reports and feeds back that one.
    """

    adapts_estimate: ClassVar[bool] = False
    model: DynamicsModel
    eta: Array
    s_c: Array
    #: the law's own estimate [m̂_p, d̂...] when ``adapts_estimate`` (else unused)
    p_hat: Array = np.zeros(0)

    @abstractmethod
    def reset(self, eta0: GainLike | None = None) -> None:
        """Back to the initial state (``eta0``: a new η(0), for the laws that have one)."""

    @abstractmethod
    def step(
        self, q: Array, dq: Array, y_r: Array, dy_r: Array, ddy_r: Array, dt: float,
        m_p: float = 0.0, d: Array | None = None,
    ) -> Array:  # fmt: skip
        """The commanded (unsaturated) torque at this sample from the measured ``q``, the
        velocity ``dq`` the loop uses, the reference and the fed-back estimate ``m_p``, ``d``;
        then the law's state advances over ``dt``."""


class Identifier(ABC):
    """An on-line identifier of p = [m_p, d].

    State: ``p_hat`` (the last estimate), ``last_well_conditioned`` (whether the last sample was
    usable) and ``ill_conditioned_steps`` (how many were not).

    ``needs_acceleration``: True for eq. (32), whose ``step(q, v, a, u)`` takes the
    finite-difference acceleration ``a`` paired with the torque of the same sample; False for one
    whose ``step(q, v, None, u_prev)`` takes the sample's velocity and the torque held over the
    period before it (the momentum identifier).
    """

    needs_acceleration: ClassVar[bool]
    p_hat: Array
    #: the estimate before its projection onto [p_min, p_max] (None: never solved yet)
    p_raw: Array | None = None
    last_well_conditioned: bool
    ill_conditioned_steps: int
    #: the joints whose torque balance is regressed (None: every one); a locked joint's is its
    #: lock's, which no payload or disturbance explains
    rows: npt.NDArray[np.bool_] | None = None

    @abstractmethod
    def reset(self) -> None:
        """Back to p̂(0), the ill-conditioning counter at zero."""

    @abstractmethod
    def step(self, q: Array, v: Array, a: Array | None, u: Array) -> Array:
        """One sample; returns the estimate ``p_hat``."""

    def skip(self) -> None:  # noqa: B027 - optional: most identifiers need nothing
        """A sample without a measurement (missed, or a sensor fault): the next ``step`` must
        not take it for the one before. The estimate is kept."""


#: ``controller.type`` -> the controller class
CONTROLLERS: Registry[type[Controller]] = Registry("controller")
#: ``identifier.method`` -> the identifier class
IDENTIFIERS: Registry[type[Identifier]] = Registry("identifier")
