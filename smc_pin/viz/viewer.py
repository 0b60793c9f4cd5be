"""See the arm move: a MeshCat scene of the robot, a ghost of its reference, and the payload.

One scene (:class:`RobotScene`), two outputs:

- :class:`~smc_pin.viz.live.LiveViewer` (:mod:`smc_pin.viz.live`): a MeshCat server on
  127.0.0.1 (see :mod:`smc_pin.viz.server`), the robot streamed at real time (``speed`` factor)
  with a text line showing t;
- :func:`record_html` / :func:`write_html`: a self-contained HTML replay of a whole run that opens
  in any browser with no server and no network (:mod:`smc_pin.viz.static`).

The robot is drawn from its URDF visuals (meshes through the package dirs), the ghost is the same
geometry, translucent, at the reference configuration, and the payload is a sphere on its frame
whose volume follows m_p(t).
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from importlib.util import find_spec
from pathlib import Path
from typing import Any, NamedTuple, Protocol, TypeVar

import meshcat
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
from meshcat.animation import Animation

from smc_pin.dynamics.interface import Array
from smc_pin.dynamics.robot import RobotModel, frame_id
from smc_pin.files import write_text_atomic
from smc_pin.viz.static import RecordingWindow


def _meshcat_visualize() -> Any:
    """``pinocchio.visualize.meshcat_visualizer``, imported without its viser sibling's trimesh.

    ``pinocchio.visualize`` imports every backend; its viser one imports trimesh (and through it
    scipy: 0.8 s measured, half of the package's import) before it finds out that viser is not
    installed. When viser is absent that import buys nothing, so it is refused for the duration
    (a ``None`` entry in ``sys.modules`` makes ``import trimesh`` raise ImportError, which the
    viser module catches); trimesh imports normally afterwards.
    """
    if "pinocchio.visualize" in sys.modules or "trimesh" in sys.modules or find_spec("viser"):
        import pinocchio.visualize.meshcat_visualizer as module

        return module
    sys.modules["trimesh"] = None  # type: ignore[assignment]
    try:
        import pinocchio.visualize.meshcat_visualizer as module
    finally:
        del sys.modules["trimesh"]
    return module


ROBOT_ROOT = "robot"
GHOST_ROOT = "ghost"
GHOST_COLOR = (0.3, 0.85, 0.4, 0.3)
PAYLOAD_COLOR = 0xD62728


class RobotScene:
    """The robot, its ghost and the payload on a meshcat ``Visualizer`` (live or recording)."""

    def __init__(
        self,
        vis: meshcat.Visualizer,
        robot: RobotModel,
        *,
        ghost: bool = True,
        payload_radius: float | None = None,
        payload_mass_ref: float = 1.0,
    ) -> None:
        MeshcatVisualizer = _meshcat_visualize().MeshcatVisualizer  # noqa: N806

        self.vis = vis
        self.robot = robot
        self.model, self.geom = robot.visual_model()
        self.data = self.model.createData()
        self.geom_data = pin.GeometryData(self.geom)
        self._scales = [
            np.asarray(obj.meshScale, dtype=float).ravel() for obj in self.geom.geometryObjects
        ]
        self._scaled = [not np.allclose(s, 1.0) for s in self._scales]
        self._names = [obj.name for obj in self.geom.geometryObjects]
        self.ghost = ghost
        loader = MeshcatVisualizer(self.model, None, self.geom)
        loader.initViewer(viewer=vis)
        loader.loadViewerModel(rootNodeName=ROBOT_ROOT)  # URDF materials and mesh textures
        if ghost:
            self._load_ghost()
        self.reach = self._reach()
        self.payload_frame_id: int | None = None
        if robot.payload_frame is not None:
            self.payload_frame_id = frame_id(self.model, robot.payload_frame)
            self.payload_radius = payload_radius or 0.05 * max(self.reach, 0.6)
            self.payload_mass_ref = max(float(payload_mass_ref), 1e-9)
            vis["payload"].set_object(
                mg.Sphere(1.0), mg.MeshLambertMaterial(color=PAYLOAD_COLOR, opacity=0.9)
            )
        self._set_camera()

    def mark_position(self, q: Array, joint: int | None) -> list[float]:
        """Where a detection is marked at the posture ``q``: the origin of ``joint`` (0-based
        in the robot's joint order), or the payload frame for one with no joint (a payload
        change; the first joint's origin without a payload frame)."""
        pin.framesForwardKinematics(self.model, self.data, q)
        if joint is not None or self.payload_frame_id is None:
            return [float(x) for x in self.data.oMi[(joint or 0) + 1].translation]
        return [float(x) for x in self.data.oMf[self.payload_frame_id].translation]

    # -- geometry ------------------------------------------------------------------------------
    def _load_ghost(self) -> None:
        """The same geometry, one translucent colour (mesh files as bare geometry, since a
        Collada object keeps its own materials in the viewer)."""
        loadPrimitive = _meshcat_visualize().loadPrimitive  # noqa: N806

        r, g, b, a = GHOST_COLOR
        color = int(r * 255) << 16 | int(g * 255) << 8 | int(b * 255)
        material = mg.MeshLambertMaterial(color=color, opacity=a, transparent=True)
        loaders = {
            ".dae": mg.DaeMeshGeometry.from_file,
            ".stl": mg.StlMeshGeometry.from_file,
            ".obj": mg.ObjMeshGeometry.from_file,
        }
        for obj in self.geom.geometryObjects:
            suffix = Path(obj.meshPath).suffix.lower()
            shape = loaders[suffix](obj.meshPath) if suffix in loaders else loadPrimitive(obj)
            if shape is not None:
                self.vis[f"{GHOST_ROOT}/visuals/{obj.name}"].set_object(shape, material)

    def _reach(self) -> float:
        q = pin.neutral(self.model)
        pin.framesForwardKinematics(self.model, self.data, q)
        return float(max((np.linalg.norm(f.translation) for f in self.data.oMf), default=1.0))

    def _set_camera(self) -> None:
        """Place the camera so the whole arm is in view (the orbit target stays the origin:
        meshcat 0.3.2 cannot move it)."""
        kinds = {self.model.joints[j].shortname() for j in range(1, self.model.njoints)}
        r = max(self.reach, 0.3)
        if kinds == {"JointModelRY"}:  # planar arm in the x-z plane: look along y
            position = r * np.array([0.0, -1.5, -0.25])
        else:
            position = r * np.array([1.0, -1.15, 0.75])
        # three.js is y-up: (x, y, z) of the world is (x, z, -y) of the camera's rotated frame
        self.vis["/Cameras/default/rotated/<object>"].set_property(
            "position", [float(position[0]), float(position[2]), float(-position[1])]
        )

    def payload_scale(self, m_p: float) -> float:
        """Sphere radius: ``payload_radius`` at ``payload_mass_ref``, volume ∝ m_p."""
        return self.payload_radius * float(np.cbrt(max(m_p, 0.0) / self.payload_mass_ref))

    def _place(self, target: Any, root: str, q: Array, animated: bool) -> None:
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateGeometryPlacements(self.model, self.data, self.geom, self.geom_data)
        for i, name in enumerate(self._names):
            M = self.geom_data.oMg[i]
            node = target[f"{root}/visuals/{name}"]
            if animated:  # animation tracks: position, rotation (x, y, z, w), and scale apart
                node.set_property("position", "vector3", M.translation.tolist())
                node.set_property(
                    "quaternion", "quaternion", pin.Quaternion(M.rotation).coeffs().tolist()
                )
                if self._scaled[i]:
                    node.set_property("scale", "vector3", self._scales[i].tolist())
            else:
                node.set_transform(M.homogeneous @ np.diag(np.append(self._scales[i], 1.0)))

    def _place_payload(self, target: Any, q: Array, m_p: float, animated: bool) -> None:
        if self.payload_frame_id is None:
            return
        pin.framesForwardKinematics(self.model, self.data, q)
        oMf = self.data.oMf[self.payload_frame_id]
        T = np.eye(4)
        T[:3, 3] = oMf.act(self.robot.payload_com)
        s = max(self.payload_scale(m_p), 1e-6)
        if animated:
            target["payload"].set_property("position", "vector3", T[:3, 3].tolist())
            target["payload"].set_property("scale", "vector3", [s, s, s])
        else:
            target["payload"].set_transform(T @ np.diag([s, s, s, 1.0]))

    def show(self, q: Array, q_ref: Array | None = None, m_p: float | None = None) -> None:
        """Place robot, ghost (at ``q_ref``) and payload (size from ``m_p``) once."""
        self._place(self.vis, ROBOT_ROOT, q, animated=False)
        if self.ghost and q_ref is not None:
            self._place(self.vis, GHOST_ROOT, q_ref, animated=False)
        if m_p is not None:
            self._place_payload(self.vis, q, m_p, animated=False)

    def add_frame(
        self, anim: Animation, frame: int, q: Array, q_ref: Array | None, m_p: float | None
    ) -> None:
        """Record one animation frame."""
        with anim.at_frame(self.vis, frame) as f:
            self._place(f, ROBOT_ROOT, q, animated=True)
            if self.ghost and q_ref is not None:
                self._place(f, GHOST_ROOT, q_ref, animated=True)
            if m_p is not None:
                self._place_payload(f, q, m_p, animated=True)


def frame_indices(t: Array, fps: float, speed: float = 1.0) -> Array:
    """Indices of the log samples nearest to frame times 0, speed/fps, 2 speed/fps, ..."""
    if len(t) == 0:
        return np.zeros(0, dtype=int)
    frames = np.arange(t[0], t[-1] + 1e-12, speed / fps)
    return np.minimum(np.searchsorted(t, frames - 1e-12), len(t) - 1)


def _mass_ref(log: Mapping[str, Array]) -> float:
    m = np.asarray(log.get("p_true", np.ones((1, 1))))[:, 0]
    return float(np.max(m)) if m.size and np.max(m) > 0 else 1.0


def record_html(
    robot: RobotModel,
    log: Mapping[str, Array],
    *,
    fps: float = 30.0,
    title: str = "",
    ghost: bool = True,
    payload_radius: float | None = None,
) -> str:
    """A self-contained HTML replay of ``log`` (keys ``t``, ``q``, ``q_ref``, ``p_true``; with
    ``detection_marks``, each detection marked while it lasts)."""
    window = RecordingWindow()
    vis = meshcat.Visualizer(window=window)
    scene = RobotScene(
        vis, robot, ghost=ghost, payload_radius=payload_radius, payload_mass_ref=_mass_ref(log)
    )
    t, q = np.asarray(log["t"]), np.asarray(log["q"])
    q_ref = np.asarray(log["q_ref"]) if "q_ref" in log else None
    m_p = np.asarray(log["p_true"])[:, 0] if "p_true" in log else None
    idx = frame_indices(t, fps)
    if len(idx):
        k0 = idx[0]
        scene.show(q[k0], None if q_ref is None else q_ref[k0], None if m_p is None else m_p[k0])
    anim = Animation(default_framerate=fps)
    for frame, k in enumerate(idx):
        scene.add_frame(
            anim, frame, q[k], None if q_ref is None else q_ref[k], None if m_p is None else m_p[k]
        )
    marks = log.get("detection_marks")
    if marks is not None and len(marks) and len(idx):
        _mark_detections(vis, scene, anim, np.asarray(marks, dtype=float), t, q, idx)
    vis.set_animation(anim, play=True, repetitions=1_000_000)
    return window.html(title=title)


#: m, the radius of the sphere that marks a detection (replay and live view), and its colour
MARK_RADIUS = 0.06
MARK_COLOR = 0xE02020


def mark_material() -> mg.MeshLambertMaterial:
    """The detection mark's material: translucent red."""
    return mg.MeshLambertMaterial(color=MARK_COLOR, opacity=0.55, transparent=True)


class Span(Protocol):
    """Something that opens at ``t`` and ends at ``end_t`` (None: still on), as a
    :class:`~smc_pin.control.events.Detection` does."""

    @property
    def t(self) -> float: ...

    @property
    def end_t(self) -> float | None: ...


SpanT = TypeVar("SpanT", bound=Span)


#: s (of the run's time): the least a detection stays marked, so that a short one (an encoder's
#: step, ended at its own sample; a burst of NaN samples) is seen between two frames
MARK_HOLD = 0.2


def open_at(spans: Sequence[SpanT], t: float) -> SpanT | None:
    """The latest of ``spans`` open at ``t`` (opened by then, not ended before, or opened less
    than ``MARK_HOLD`` before): the detection the replay and the live view mark."""
    for span in reversed(spans):
        end = span.end_t
        if span.t <= t and (end is None or t <= end or t <= span.t + MARK_HOLD):
            return span
    return None


class _Mark(NamedTuple):
    """A detection as the replay's log carries it (``detection_marks``)."""

    t: float
    end_t: float | None
    joint: int | None  # None: a payload change


def _mark_detections(vis: meshcat.Visualizer, scene: RobotScene, anim: Animation,
                     marks: Array, t: Array, q: Array, idx: Array) -> None:  # fmt: skip
    """A red sphere on the joint a detection isolated (on the payload frame for a payload
    change, ``joint`` −1) while it lasts: ``marks`` rows (t, end_t (NaN: to the end), joint)."""
    vis["detection"].set_object(mg.Sphere(MARK_RADIUS), mark_material())
    spans = [_Mark(float(m[0]), None if np.isnan(m[1]) else float(m[1]),
                   None if m[2] < 0 else int(m[2])) for m in marks]  # fmt: skip
    for frame, k in enumerate(idx):
        found = open_at(spans, float(t[k]))
        position, scale = [0.0, 0.0, 0.0], 1e-6
        if found is not None:
            position, scale = scene.mark_position(q[k], found.joint), 1.0
        with anim.at_frame(vis, frame) as f:
            f["detection"].set_property("position", "vector3", position)
            f["detection"].set_property("scale", "vector3", [scale, scale, scale])


def write_html(
    robot: RobotModel, log: Mapping[str, Array], path: str | Path, **kwargs: Any
) -> Path:
    """Write :func:`record_html` to ``path`` whole or not at all."""
    return write_text_atomic(Path(path), record_html(robot, log, **kwargs))
