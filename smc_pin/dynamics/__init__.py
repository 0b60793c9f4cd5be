"""Dynamics layer: robot models and their payload split (eqs. 5, 7–9, 42–45)."""

from smc_pin.dynamics.catalog import find_shipped_robot, package_dir, shipped_robot_names
from smc_pin.dynamics.closed_form import PAPER_COEFFICIENTS, TwoLinkClosedForm, TwoLinkCoefficients
from smc_pin.dynamics.interface import DynamicsModel, PayloadSplit
from smc_pin.dynamics.robot import RobotModel
from smc_pin.dynamics.urdf import load_robot

__all__ = [
    "PAPER_COEFFICIENTS",
    "DynamicsModel",
    "PayloadSplit",
    "RobotModel",
    "TwoLinkClosedForm",
    "TwoLinkCoefficients",
    "find_shipped_robot",
    "load_robot",
    "package_dir",
    "shipped_robot_names",
]
