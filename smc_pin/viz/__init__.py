"""MeshCat views: live on 127.0.0.1, or a self-contained HTML replay."""

from typing import Any

from smc_pin.dynamics.interface import Array
from smc_pin.dynamics.robot import RobotModel
from smc_pin.viz.live import LiveViewer
from smc_pin.viz.viewer import RobotScene, record_html, write_html


def show(
    robot: RobotModel, q: Array, q_ref: Array | None = None, m_p: float | None = None, **kwargs: Any
) -> LiveViewer:
    """Open a live viewer showing ``robot`` at ``q``; returns it (call ``close()`` when done)."""
    viewer = LiveViewer(robot, **kwargs)
    viewer.show(q, q_ref, m_p)
    return viewer


def record(robot: RobotModel, log: dict[str, Array], **kwargs: Any) -> str:
    """The HTML replay of a run log as a string (see :func:`record_html`)."""
    return record_html(robot, log, **kwargs)


__all__ = ["LiveViewer", "RobotScene", "record", "record_html", "show", "write_html"]
