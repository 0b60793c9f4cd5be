"""A live MeshCat view of a robot: :class:`LiveViewer` (a server on 127.0.0.1, see
:mod:`smc_pin.viz.server`) shows a posture, replays a log, or streams a run as the simulation
computes it (:class:`Streamer`) at ``speed`` × real time, with a text line showing t. The scene
it draws is :class:`~smc_pin.viz.viewer.RobotScene`, the one the HTML replay records.
"""

from __future__ import annotations

import io
import time
from collections.abc import Callable, Mapping, Sequence
from types import TracebackType

import meshcat
import meshcat.geometry as mg
import numpy as np

from smc_pin.control.events import Detection
from smc_pin.dynamics.interface import Array
from smc_pin.dynamics.robot import RobotModel
from smc_pin.viz.server import MeshcatServer
from smc_pin.viz.viewer import MARK_RADIUS, RobotScene, frame_indices, mark_material, open_at

#: px of one line of the HUD's texture (512 wide)
HUD_LINE = 64


def _text_png(text: str) -> bytes:
    """The HUD's texture: one line of ``HUD_LINE`` px per line of ``text``."""
    from PIL import Image, ImageDraw, ImageFont

    lines = text.split("\n")
    img = Image.new("RGBA", (512, HUD_LINE * len(lines)), (0, 0, 0, 150))
    draw = ImageDraw.Draw(img)
    try:
        font = ImageFont.load_default(size=34)
    except TypeError:  # pragma: no cover - Pillow < 10.1
        font = ImageFont.load_default()
    for i, line in enumerate(lines):
        draw.text((14, 10 + HUD_LINE * i), line, fill=(255, 255, 255, 255), font=font)
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return buf.getvalue()


class LiveViewer:
    """A live MeshCat view of a robot, on a server bound to 127.0.0.1.

    ``with LiveViewer(robot) as viewer: print(viewer.url); viewer.show(q)``. The server ends with
    :meth:`close`, at the end of the ``with`` block, on error and on Ctrl-C.
    """

    def __init__(
        self,
        robot: RobotModel,
        *,
        ghost: bool = True,
        payload_radius: float | None = None,
        payload_mass_ref: float = 1.0,
        hud: bool = True,
        timeout: float = 10.0,
    ) -> None:
        self.server = MeshcatServer(timeout=timeout)
        try:
            self.scene = RobotScene(
                self.server.visualizer,
                robot,
                ghost=ghost,
                payload_radius=payload_radius,
                payload_mass_ref=payload_mass_ref,
            )
        except BaseException:
            self.server.close()
            raise
        self.hud = hud
        self._hud_text = ""
        self._mark_loaded = False  # the detection's sphere sent to the viewer
        #: the detection marked now (None: no mark shown)
        self.marked: Detection | None = None

    @property
    def url(self) -> str:
        return self.server.web_url

    @property
    def visualizer(self) -> meshcat.Visualizer:
        return self.server.visualizer

    def show(
        self,
        q: Array,
        q_ref: Array | None = None,
        m_p: float | None = None,
        t: float | None = None,
        detection: Detection | None = None,
    ) -> None:
        """Place the robot (and ghost, payload); with ``t``, update the HUD line. A
        ``detection`` is marked on its joint (a red sphere; on the payload frame for a payload
        change) and named on the HUD line; None clears the mark."""
        self.scene.show(q, q_ref, m_p)
        self.mark(q, detection)
        if self.hud and t is not None:
            text = f"t = {t:6.2f} s" + ("" if m_p is None else f"   m_p = {m_p:.2f} kg")
            if detection is not None:  # on a line of its own
                text += f"\n{detection.kind}" + (
                    "" if detection.joint_name is None else f" on {detection.joint_name}"
                )
            self.set_hud(text)

    def mark(self, q: Array, detection: Detection | None) -> None:
        """The red sphere of a detection at the posture ``q``, or none."""
        if detection is None:
            if self.marked is not None:
                self.visualizer["detection"].set_property("visible", False)
                self.marked = None
            return
        node = self.visualizer["detection"]
        if not self._mark_loaded:
            node.set_object(mg.Sphere(MARK_RADIUS), mark_material())
            self._mark_loaded = True
        T = np.eye(4)
        T[:3, 3] = self.scene.mark_position(q, detection.joint)
        node.set_transform(T)
        if self.marked is None:
            node.set_property("visible", True)
        self.marked = detection

    def set_hud(self, text: str) -> None:
        """A text panel above the robot (MeshCat has no 2-D overlay), one row per line."""
        if text == self._hud_text:
            return
        self._hud_text = text
        r = max(self.scene.reach, 0.3)
        w = 0.9 * r
        material = mg.MeshBasicMaterial(
            map=mg.ImageTexture(image=mg.PngImage(_text_png(text))), transparent=True
        )
        node = self.visualizer["hud"]
        node.set_object(mg.Box([w, 0.001, w / 8 * (text.count("\n") + 1)]), material)
        T = np.eye(4)
        T[:3, 3] = [0.0, 0.0, 0.45 * r]
        node.set_transform(T)

    def play(
        self,
        log: Mapping[str, Array],
        speed: float = 1.0,
        fps: float = 30.0,
        detections: Sequence[Detection] = (),
    ) -> None:
        """Replay a log at ``speed`` × real time, each of ``detections`` marked while it
        lasts."""
        t = np.asarray(log["t"])
        start = time.monotonic()
        for k in frame_indices(t, fps, speed=1.0):
            due = start + (t[k] - t[0]) / speed
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            self.show(
                log["q"][k],
                log["q_ref"][k] if "q_ref" in log else None,
                float(log["p_true"][k, 0]) if "p_true" in log else None,
                t=float(t[k]),
                detection=open_at(detections, float(t[k])),
            )

    def streamer(
        self,
        speed: float = 1.0,
        fps: float = 30.0,
        detections: Callable[[], Sequence[Detection]] | None = None,
    ) -> Streamer:
        """A simulation callback that shows the run as it is computed, at ``speed`` × real time
        (``detections``: what the controller has detected so far, marked while each lasts)."""
        return Streamer(self, speed=speed, fps=fps, detections=detections)

    def close(self) -> None:
        self.server.close()

    def __enter__(self) -> LiveViewer:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class Streamer:
    """Called by the simulation after each sample; draws a frame every 1/fps of simulated time
    and sleeps so that the run goes no faster than ``speed`` × real time. With ``detections``
    (called at each frame: e.g. ``lambda: controller.detections``), the latest detection open
    at the frame's time is marked (:meth:`LiveViewer.show`)."""

    def __init__(
        self,
        viewer: LiveViewer,
        speed: float = 1.0,
        fps: float = 30.0,
        detections: Callable[[], Sequence[Detection]] | None = None,
    ) -> None:
        if not speed > 0 or not fps > 0:
            raise ValueError("viewer speed and fps must be positive")
        self.viewer = viewer
        self.detections = detections
        self.speed = speed
        self.period = 1.0 / fps
        self.next_t = 0.0
        self.start: float | None = None

    def __call__(self, k: int, log: Mapping[str, Array]) -> None:
        t = float(log["t"][k])
        if t + 1e-12 < self.next_t:
            return
        if self.start is None:
            self.start = time.monotonic() - t / self.speed
        delay = self.start + t / self.speed - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        found = None if self.detections is None else open_at(self.detections(), t)
        self.viewer.show(
            log["q"][k], log["q_ref"][k], float(log["p_true"][k, 0]), t=t, detection=found
        )
        self.next_t = t + self.period * self.speed
