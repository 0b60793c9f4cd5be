"""Exception types raised by smc-pin.

Every error a user can cause by bad input derives from :class:`SmcPinError`, so the CLI can print
one clear paragraph instead of a traceback.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class SmcPinError(Exception):
    """Base class of every error caused by bad input or a failed run."""


class RobotLoadError(SmcPinError):
    """A URDF could not be found, parsed or turned into a model this package supports.

    ``argument``: the :func:`~smc_pin.dynamics.load_robot` argument at fault (``payload_frame``,
    ``locked_joints``, ``payload_com``, ...), or None when the URDF itself is.
    """

    def __init__(self, message: str, *, argument: str | None = None) -> None:
        super().__init__(message)
        self.argument = argument


class UnknownRobotError(RobotLoadError):
    """A robot short name that example-robot-data does not ship."""


class FrameError(RobotLoadError):
    """A payload frame or locked joint that the model does not have."""


class ConfigError(SmcPinError):
    """A configuration file or value that is missing, malformed or inconsistent."""


class SignalError(ConfigError):
    """A signal expression that does not parse or evaluate."""


class SimulationDiverged(SmcPinError):
    """The closed loop produced a non-finite or out-of-bound value."""


def suggest(name: str, choices: Iterable[str], limit: int = 5) -> str:
    """Return ``" Did you mean: a, b?"`` for the closest matches of ``name``, or ``""``."""
    close = difflib.get_close_matches(name, list(choices), n=limit, cutoff=0.5)
    return f" Did you mean: {', '.join(close)}?" if close else ""


def listing(choices: Iterable[str], limit: int = 40) -> str:
    """Comma-separated ``choices``, shortened to ``limit`` items."""
    items = list(choices)
    text = ", ".join(items[:limit])
    if len(items) > limit:
        text += f", ... ({len(items) - limit} more)"
    return text
