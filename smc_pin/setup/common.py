"""What the set-up builders share: paths resolved against the config, values checked once,
and an algorithm's ValueError turned into a ConfigError that names the config section."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from smc_pin.control.gains import diag_gain
from smc_pin.dynamics.interface import Array, DynamicsModel
from smc_pin.dynamics.robot import RobotModel
from smc_pin.errors import ConfigError
from smc_pin.setup.schema import Config
from smc_pin.sim.plants import Scenario


def _resolve_path(value: str, base: Path) -> str:
    p = _expand_user(Path(value))
    return str(p if p.is_absolute() else (base / p).resolve())


def _expand_user(p: Path) -> Path:
    """``~`` and ``~user`` expanded where they name a home folder, else the path as written."""
    try:
        return p.expanduser()
    except RuntimeError:  # "~nobody": no such user
        return p


def _looks_like_path(value: str) -> bool:
    return "/" in value or value.lower().endswith((".urdf", ".xml"))


def _vector(value: Any, n: int, key: str) -> Array:
    try:
        return diag_gain(value, n, key)
    except ValueError as exc:
        raise ConfigError(f"{exc}") from None


def _guard(section: str, fn: Callable[[], Any]) -> Any:
    """Run ``fn``; a ValueError from an algorithm's checks becomes a ConfigError on ``section``."""
    try:
        return fn()
    except ValueError as exc:
        raise ConfigError(f"{section}.{exc}") from None


@dataclass
class Parts:
    """What the builders of the tables share, each value validated once (by :func:`build`)."""

    cfg: Config
    robot: RobotModel
    plant_model: DynamicsModel  # the Pinocchio plant's dynamics
    model: DynamicsModel  # the controller's, observer's and identifier's model
    scenario: Scenario
    q0: Array
    p0: list[float]  # p̂(0), p_min, p_max of [m_p, d]
    p_min: list[float]
    p_max: list[float]
    warnings: list[str] = field(default_factory=list)  # what the builders found (not errors)

    @property
    def b_d(self) -> Array:
        return self.scenario.disturbance_input
