"""The plant interface and the scenario every plant applies (m_p(t), d(t), B_d)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from smc_pin.dynamics.interface import Array
from smc_pin.sim.signals import Signal


@dataclass
class Scenario:
    """What acts on the robot besides the torque: m_p(t) and d(t) entering through B_d."""

    payload_mass: Signal
    disturbance: Sequence[Signal]
    disturbance_input: Array  # B_d, (n, k)

    def payload(self, t: Array) -> Array:
        """m_p at the times ``t``."""
        return np.broadcast_to(self.payload_mass(t), np.shape(t)).astype(np.float64)

    def disturbances(self, t: Array) -> Array:
        """d at the times ``t``, (len(t), k)."""
        return np.stack(
            [np.broadcast_to(s(t), np.shape(t)) for s in self.disturbance], axis=-1
        ).astype(np.float64)

    def parameters(self, t: Array) -> Array:
        """[m_p, d] at the times ``t``: what the identifier estimates, (len(t), 1 + k)."""
        return np.column_stack([self.payload(t), self.disturbances(t)])


class StageSignals:
    """m_p(t) and B_d d(t) on a regular grid ``i * step``, evaluated ahead in vectorised blocks
    (a plant reads a few values per integration step: Python floats and rows of a list index
    faster than numpy scalars)."""

    BLOCK = 8192

    def __init__(self, scenario: Scenario, step: float, t0: float = 0.0) -> None:
        self.scenario, self.step, self.t0 = scenario, float(step), float(t0)
        self.first, self.end = 0, 0  # the grid points held: first <= i < end
        self.mass: list[float] = []
        self.torque: list[Array] = []

    def load(self, first: int, last: int) -> int:
        """Make the grid points ``first..last`` readable; returns the list offset of ``first``.

        A caller on the hot path tests ``self.first <= first and last < self.end`` itself and
        computes the offset ``first - self.first`` without the call."""
        if not (self.first <= first and last < self.end):
            count = max(self.BLOCK, last - first + 1)
            t: Array = self.t0 + np.arange(first, first + count, dtype=np.float64) * self.step
            self.mass = self.scenario.payload(t).tolist()
            self.torque = list(self.scenario.disturbances(t) @ self.scenario.disturbance_input.T)
            self.first, self.end = first, first + count
        return first - self.first


class Plant(ABC):
    """A simulated robot: state ``q``, ``v`` at time ``t``; one control period per advance."""

    nv: int
    joint_names: list[str]
    period: float
    scenario: Scenario

    @property
    @abstractmethod
    def q(self) -> Array:
        """The joint positions now."""

    @property
    @abstractmethod
    def v(self) -> Array:
        """The joint velocities now."""

    @property
    @abstractmethod
    def t(self) -> float:
        """The time now (s)."""

    @abstractmethod
    def reset(self, q0: Array, dq0: Array, t0: float = 0.0) -> None:
        """Set the state at ``t0``."""

    @abstractmethod
    def hold_joints(self, positions: dict[int, float]) -> None:
        """The joints a brake holds from now on (index -> where it holds them), the others
        free (a joint no longer in ``positions`` is released): a constraint on each held
        joint alone, the brake's torque keeping it still and stopping it when caught moving;
        the loop calls it after each period while any joint is or was held."""

    @abstractmethod
    def advance(self, u: Array) -> None:
        """Integrate over [t, t + period] with the torque ``u`` held; ``t`` moves on a period."""
