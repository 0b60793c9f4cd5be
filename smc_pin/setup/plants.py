"""The plant of a config (``plant.engine``), looked up in :data:`~smc_pin.sim.plants.PLANTS`."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from smc_pin.dynamics.robot import RobotModel
from smc_pin.setup.common import Parts, _guard
from smc_pin.sim.plants import PLANTS, Plant

if TYPE_CHECKING:  # the engines are imported when their plant is built
    from smc_pin.sim.plants.mujoco import MuJoCoPlant
    from smc_pin.sim.plants.pinocchio import PinocchioPlant


# -- plants ------------------------------------------------------------------------------------
PlantBuilder = Callable[[Any, Parts], tuple[Plant, list[str]]]


def _pinocchio_plant(cls: type[PinocchioPlant], parts: Parts) -> tuple[Plant, list[str]]:
    cfg, robot, model = parts.cfg, parts.robot, parts.plant_model
    pc, warnings = cfg.plant, []
    urdf_coulomb = robot.coulomb_friction if model is robot else np.zeros(model.nv)
    coulomb = urdf_coulomb if pc.coulomb_friction == "smooth" else np.zeros(model.nv)
    if pc.coulomb_friction == "off" and urdf_coulomb.any():
        j = int(np.argmax(urdf_coulomb > 0))
        warnings.append(
            f"plant.coulomb_friction: off, so the URDF's <dynamics friction> (e.g. "
            f"{urdf_coulomb[j]:g} N·m on {robot.joint_names[j]!r}) is not applied"
        )
    h = cfg.sim.control_dt / cfg.sim.substeps
    if coulomb.any():
        # the smooth model's slope F_c / v_s is a stiff damping for explicit RK4 near q̇ = 0
        H = model.mass_matrix(parts.q0)
        stiff = h * coulomb / (pc.coulomb_velocity * np.diag(H))
        if np.max(stiff) > 2.0:
            j = int(np.argmax(stiff))
            warnings.append(
                f"plant.coulomb_velocity: the smooth Coulomb friction of joint "
                f"{robot.joint_names[j]!r} is stiff for RK4 at this step (h F_c / (v_s H_jj) = "
                f"{stiff[j]:.3g} > 2): raise plant.coulomb_velocity or sim.substeps"
            )
    plant = _guard(
        "plant",
        lambda: cls(
            model, parts.scenario, period=cfg.sim.control_dt, substeps=cfg.sim.substeps,
            coulomb=coulomb, coulomb_velocity=pc.coulomb_velocity,
        ),
    )  # fmt: skip
    return plant, warnings


def _mujoco_plant(cls: type[MuJoCoPlant], parts: Parts) -> tuple[Plant, list[str]]:
    cfg = parts.cfg
    mc = cfg.plant.mujoco
    plant = _guard(
        "plant.mujoco",
        lambda: cls(
            parts.plant_model if isinstance(parts.plant_model, RobotModel) else parts.robot,
            parts.scenario, period=cfg.sim.control_dt, substeps=cfg.sim.substeps,
            integrator=mc.integrator, timestep=mc.timestep, armature=mc.armature,
            frictionloss=mc.frictionloss, joint_limits=mc.joint_limits, damping=mc.damping,
        ),
    )  # fmt: skip
    return plant, []


#: how each plant engine takes its settings from ``plant`` and ``sim``, by the engine's name in
#: :data:`~smc_pin.sim.plants.PLANTS` (the class itself is imported only when it is built)
PLANT_SETTINGS: dict[str, PlantBuilder] = {
    "pinocchio": _pinocchio_plant,
    "mujoco": _mujoco_plant,
}


def build_plant(parts: Parts) -> tuple[Plant, list[str]]:
    """The plant ``plant.engine``, and the warnings its settings deserve."""
    engine = parts.cfg.plant.engine
    cls = PLANTS[engine]()
    return PLANT_SETTINGS[engine](cls, parts)
