"""Control layer: the paper's observer, controller and identifier (they know nothing of files).

Each family has one abstract base and one registry (:mod:`smc_pin.control.base`); importing this
package registers every controller and identifier it ships.
"""

from smc_pin.control.actuator_fit import ActuatorFit
from smc_pin.control.anchored import AnchoredResidual
from smc_pin.control.base import CONTROLLERS, IDENTIFIERS, Controller, Identifier, Reference
from smc_pin.control.controller import (
    AdaptiveSmoothSMC,
    ComputedTorque,
    ConstantGainSMC,
    SignSMC,
    SlidingModeController,
    TanhSMC,
    saturate,
)
from smc_pin.control.decoupled import DecoupledResidual
from smc_pin.control.detection import DETECTION_KINDS, Detection, FaultDetector
from smc_pin.control.identifier import EstimateFilter, ProjectedIdentifier, TorqueBalance
from smc_pin.control.momentum import MomentumIdentifier, MomentumResidual
from smc_pin.control.observer import SlidingObserver
from smc_pin.control.observer_controller import ObserverController, ObserverStart
from smc_pin.control.residual_response import ResidualResponse
from smc_pin.control.slotine_li import SlotineLi
from smc_pin.control.stiction import StictionAllowance
from smc_pin.control.velocity import VELOCITY_SOURCES, FilteredDifference, VelocitySource

__all__ = [
    "CONTROLLERS",
    "DETECTION_KINDS",
    "IDENTIFIERS",
    "VELOCITY_SOURCES",
    "ActuatorFit",
    "AdaptiveSmoothSMC",
    "AnchoredResidual",
    "ComputedTorque",
    "ConstantGainSMC",
    "Controller",
    "DecoupledResidual",
    "Detection",
    "EstimateFilter",
    "FaultDetector",
    "FilteredDifference",
    "Identifier",
    "MomentumIdentifier",
    "MomentumResidual",
    "ObserverController",
    "ObserverStart",
    "ProjectedIdentifier",
    "Reference",
    "ResidualResponse",
    "SignSMC",
    "SlidingModeController",
    "SlidingObserver",
    "SlotineLi",
    "StictionAllowance",
    "TanhSMC",
    "TorqueBalance",
    "VelocitySource",
    "saturate",
]
