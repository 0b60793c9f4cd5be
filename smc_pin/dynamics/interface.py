"""What every dynamics model in smc-pin offers: the URDF robot and the paper's closed form alike.

The plant is eq. (5) of the paper,

    H(q, m_p) q̈ + C(q, q̇, m_p) q̇ + F q̇ + G(q, m_p) = u + B_d d,

with H, C, G affine in the payload mass m_p (eqs. 7–9). Friction F is *not* part of the rigid-body
terms below: ``inverse_dynamics`` and ``forward_dynamics`` exclude it, and ``friction`` holds the
diagonal of F.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
#: a mask (which samples, joints or equations)
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class PayloadSplit:
    """The affine split of eqs. (7)–(9).

    ``H = H1 + m_p H2``, ``C = C1 + m_p C2``, ``G = G1 + m_p G2``.
    """

    H1: Array
    H2: Array
    C1: Array
    C2: Array
    G1: Array
    G2: Array

    def mass_matrix(self, m_p: float) -> Array:
        return self.H1 + m_p * self.H2

    def coriolis(self, m_p: float) -> Array:
        return self.C1 + m_p * self.C2

    def gravity(self, m_p: float) -> Array:
        return self.G1 + m_p * self.G2


@runtime_checkable
class DynamicsModel(Protocol):
    """Rigid-body dynamics with a payload of known shape and unknown mass ``m_p``."""

    nq: int
    nv: int
    joint_names: list[str]
    friction: Array
    torque_limit: Array

    def mass_matrix(self, q: Array, m_p: float = 0.0) -> Array: ...

    def coriolis(self, q: Array, v: Array, m_p: float = 0.0) -> Array: ...

    def gravity(self, q: Array, m_p: float = 0.0) -> Array: ...

    def mass_matrix_inverse(self, q: Array, m_p: float = 0.0) -> Array:
        """H(q, m_p)⁻¹, full and symmetric."""
        ...

    def bias(self, q: Array, v: Array, m_p: float = 0.0) -> Array: ...

    def inverse_dynamics(self, q: Array, v: Array, a: Array, m_p: float = 0.0) -> Array: ...

    def forward_dynamics(self, q: Array, v: Array, tau: Array, m_p: float = 0.0) -> Array: ...

    def inverse_dynamics_affine(self, q: Array, v: Array, a: Array) -> tuple[Array, Array]:
        """``(τ at m_p = 0, ∂τ/∂m_p)``: inverse dynamics is affine in the payload mass."""
        ...

    def momentum_affine(self, q: Array, v: Array) -> tuple[Array, Array, Array, Array]:
        """``(H1 v, H2 v, C1ᵀv − G1, C2ᵀv − G2)``: the momentum and its rate terms, split."""
        ...

    def payload_split(self, q: Array, v: Array) -> PayloadSplit: ...

    def perturbed(self, error: float, seed: int | None = None) -> DynamicsModel: ...


#: rad/s (or m/s): the velocity scale of the smooth dry friction F_c tanh(q̇ / v_s) that the
#: algorithms compensate when a model has dry friction (a calibrated one, or a URDF's
#: ``friction``)
DRY_FRICTION_VELOCITY = 0.01


def dry_friction_of(model: object) -> Array | None:
    """The model's dry (Coulomb) friction per joint, or None when it has none (the algorithms
    then skip the term: the common case pays one test)."""
    fc = getattr(model, "coulomb_friction", None)
    if fc is None or not np.any(fc):
        return None
    return np.asarray(fc, dtype=np.float64)


def dry_friction_velocity_of(model: object) -> float:
    """v_s of the model's smooth dry friction: its ``coulomb_velocity`` (the plant's, when the
    model is the plant's dynamics), or ``DRY_FRICTION_VELOCITY``."""
    return float(getattr(model, "coulomb_velocity", DRY_FRICTION_VELOCITY))


def dry_friction_torque(fc: Array, v: Array, v_s: float = DRY_FRICTION_VELOCITY) -> Array:
    """F_c tanh(q̇ / v_s): the smooth dry friction torque at the velocity ``v``."""
    return fc * np.tanh(v / v_s)
