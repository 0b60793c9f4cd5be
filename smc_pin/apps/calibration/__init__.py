"""``smc-pin calibrate``: plan an excitation, run or read it, fit the robot, write a calibration."""

from smc_pin.apps.calibration.command import calibrate
from smc_pin.apps.calibration.data import prepare

__all__ = ["calibrate", "prepare"]
