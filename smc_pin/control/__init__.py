"""Control layer: the paper's observer, controller and identifier (they know nothing of files)."""

from smc_pin.control.controller import AdaptiveSmoothSMC, saturate
from smc_pin.control.identifier import EstimateFilter, ProjectedIdentifier
from smc_pin.control.observer import SlidingObserver

__all__ = [
    "AdaptiveSmoothSMC",
    "EstimateFilter",
    "ProjectedIdentifier",
    "SlidingObserver",
    "saturate",
]
