"""smc-pin: adaptive-gain smooth sliding-mode observer-controller with online payload and
disturbance identification, on any URDF robot through Pinocchio."""

import time as _time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

STARTED_AT = _time.perf_counter()  # before the heavy imports: the CLI's start-up clock

from smc_pin.control import ObserverController, ObserverStart  # noqa: E402
from smc_pin.dynamics import (  # noqa: E402
    PAPER_COEFFICIENTS,
    DynamicsModel,
    PayloadSplit,
    RobotModel,
    TwoLinkClosedForm,
    TwoLinkCoefficients,
    load_robot,
    shipped_robot_names,
)
from smc_pin.errors import (  # noqa: E402
    ConfigError,
    FrameError,
    RobotLoadError,
    SignalError,
    SimulationDiverged,
    SmcPinError,
    UnknownRobotError,
)

__version__ = "0.1.0"


def _observer_controller_from_config(
    path: str | Path | dict[str, Any], overrides: Sequence[str] = ()
) -> ObserverController:
    """:meth:`ObserverController.from_config`, built by the set-up layer (imported on first use:
    the control layer knows nothing of configs)."""
    from smc_pin.setup.build import observer_controller_from_config

    return observer_controller_from_config(path, overrides)


ObserverController.config_builder = _observer_controller_from_config

__all__ = [
    "PAPER_COEFFICIENTS",
    "ConfigError",
    "DynamicsModel",
    "FrameError",
    "ObserverController",
    "ObserverStart",
    "PayloadSplit",
    "RobotLoadError",
    "RobotModel",
    "SignalError",
    "SimulationDiverged",
    "SmcPinError",
    "TwoLinkClosedForm",
    "TwoLinkCoefficients",
    "UnknownRobotError",
    "__version__",
    "load_robot",
    "shipped_robot_names",
]
