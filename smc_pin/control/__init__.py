"""Control layer: the paper's observer, controller and identifier (they know nothing of files)."""

from smc_pin.control.controller import (
    AdaptiveSmoothSMC,
    SlidingModeController,
    computed_torque,
    saturate,
)
from smc_pin.control.identifier import EstimateFilter, ProjectedIdentifier
from smc_pin.control.observer import SlidingObserver
from smc_pin.control.observer_controller import ObserverController, ObserverStart
from smc_pin.control.slotine_li import SlotineLi
from smc_pin.control.velocity import FilteredDifference

__all__ = [
    "AdaptiveSmoothSMC",
    "EstimateFilter",
    "FilteredDifference",
    "ObserverController",
    "ObserverStart",
    "ProjectedIdentifier",
    "SlidingModeController",
    "SlidingObserver",
    "SlotineLi",
    "computed_torque",
    "saturate",
]
