"""``animation.html``: the self-contained replay of a run, from the robot and the log alone."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from smc_pin.dynamics.interface import Array
from smc_pin.dynamics.robot import RobotModel

if TYPE_CHECKING:
    from smc_pin.setup.schema import VizConfig


def write_animation(
    out_dir: Path, robot: RobotModel, viz: VizConfig, log: dict[str, Array]
) -> Path:
    """Write ``out_dir/animation.html`` (``viz``: fps, ghost, payload radius)."""
    from smc_pin.viz import write_html

    return write_html(
        robot,
        log,
        out_dir / "animation.html",
        fps=viz.fps,
        title=f"{robot.name}: {out_dir.name}",
        ghost=viz.ghost,
        payload_radius=viz.payload_radius,
    )
