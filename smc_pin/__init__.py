"""smc-pin: adaptive-gain smooth sliding-mode observer-controller with online payload and
disturbance identification, on any URDF robot through Pinocchio."""

import time as _time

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
