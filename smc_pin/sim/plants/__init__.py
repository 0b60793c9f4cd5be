"""Plants: the simulated robot the controller acts on, behind one interface.

A plant holds the true state (q, q̇) and advances one control period under a torque held over it
(a zero-order hold), applying the scenario's true payload mass m_p(t) and disturbance B_d d(t).
Its model of the robot is its own: the Pinocchio plant integrates the rigid-body model by RK4
(optionally the controller's model itself), the MuJoCo plant compiles the same URDF in another
physics engine, with effects the controller's model does not have (armature, dry friction,
joint limits).

One module per engine (:mod:`.pinocchio`, :mod:`.mujoco`), each a class that satisfies
:class:`~smc_pin.sim.plants.base.Plant`; :data:`PLANTS` maps ``plant.engine`` to its class. The
engines' modules are imported when their plant is asked for (MuJoCo's import alone is a fifth of
a second that a Pinocchio run need not pay).
"""

from __future__ import annotations

from collections.abc import Callable

from smc_pin.registry import Registry
from smc_pin.sim.plants.base import Plant, Scenario, StageSignals

__all__ = ["PLANTS", "Plant", "Scenario", "StageSignals"]


def _pinocchio() -> type[Plant]:
    from smc_pin.sim.plants.pinocchio import PinocchioPlant

    return PinocchioPlant


def _mujoco() -> type[Plant]:
    from smc_pin.sim.plants.mujoco import MuJoCoPlant

    return MuJoCoPlant


#: ``plant.engine`` -> a function returning the plant's class (its engine imported on demand)
PLANTS: Registry[Callable[[], type[Plant]]] = Registry("plant engine")
PLANTS.add("pinocchio", _pinocchio)
PLANTS.add("mujoco", _mujoco)
