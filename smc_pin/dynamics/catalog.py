"""Robots shipped by the ``example-robot-data`` package, found on disk.

example-robot-data is a data-only distribution: its URDFs and meshes live under
``<site-packages>/cmeel.prefix/share/example-robot-data/robots``. URDF mesh URIs read
``package://example-robot-data/robots/...``, so the *package dir* to hand to Pinocchio is the
``share`` folder above it. Nothing here touches the network.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

from smc_pin.errors import RobotLoadError, UnknownRobotError, listing, suggest

#: Short names of the arms and legged robots most people ask for, relative to ``robots/``.
#: Every other shipped URDF is reachable by its file stem (e.g. ``"ur5_gripper"``).
SHORT_NAMES: dict[str, str] = {
    # arms
    "ur3": "ur_description/urdf/ur3_robot.urdf",
    "ur5": "ur_description/urdf/ur5_robot.urdf",
    "ur10": "ur_description/urdf/ur10_robot.urdf",
    "panda": "panda_description/urdf/panda.urdf",
    "kinova": "kinova_description/robots/kinova.urdf",
    "xarm7": "xarm_description/urdf/xarm7.urdf",
    "z1": "z1_description/urdf/z1.urdf",
    "so100": "so_arm_description/urdf/so100.urdf",
    "so101": "so_arm_description/urdf/so101.urdf",
    "talos_arm": "talos_data/robots/talos_left_arm.urdf",
    "double_pendulum": "double_pendulum_description/urdf/double_pendulum.urdf",
    "double_pendulum_continuous": (
        "double_pendulum_description/urdf/double_pendulum_continuous.urdf"
    ),
    "asr_twodof": "asr_twodof_description/urdf/TwoDofs.urdf",
    "finger_edu": "finger_edu_description/robots/finger_edu.urdf",
    "baxter": "baxter_description/urdf/baxter.urdf",
    # legged robots (loaded with a fixed base)
    "a1": "a1_description/urdf/a1.urdf",
    "go1": "go1_description/urdf/go1.urdf",
    "go2": "go2_description/urdf/go2.urdf",
    "b1": "b1_description/urdf/b1.urdf",
    "laikago": "laikago_description/urdf/laikago.urdf",
    "anymal": "anymal_b_simple_description/robots/anymal.urdf",
    "anymal_c": "anymal_c_simple_description/urdf/anymal.urdf",
    "hyq": "hyq_description/robots/hyq_no_sensors.urdf",
    "solo": "solo_description/robots/solo.urdf",
    "solo12": "solo_description/robots/solo12.urdf",
    "bolt": "bolt_description/robots/bolt.urdf",
    "quadruped": "quadruped_description/urdf/quadruped.urdf",
    # humanoids
    "talos": "talos_data/robots/talos_reduced.urdf",
    "g1": "g1_description/urdf/g1_29dof_rev_1_0.urdf",
    "romeo": "romeo_description/urdf/romeo_small.urdf",
    "icub": "icub_description/robots/icub_reduced.urdf",
}

#: The short names of the arms (fixed-base manipulators, a finger and pendulums included): the
#: robots ``smc-pin init`` is tested on
ARMS: tuple[str, ...] = (
    "ur3", "ur5", "ur10", "panda", "kinova", "xarm7", "z1", "so100", "so101", "talos_arm",
    "double_pendulum", "double_pendulum_continuous", "asr_twodof", "finger_edu", "baxter",
)  # fmt: skip


@dataclass(frozen=True)
class ShippedRobot:
    """One URDF of example-robot-data: its short name, file and package dir."""

    name: str
    urdf: Path
    package_dir: Path


@functools.lru_cache(maxsize=1)
def _robots_root() -> Path:
    import importlib.metadata  # here: 20 ms that only a robot lookup needs

    try:
        files = importlib.metadata.files("example-robot-data")
    except importlib.metadata.PackageNotFoundError as exc:  # pragma: no cover - install error
        raise RobotLoadError(
            "the 'example-robot-data' distribution is not installed; "
            "install smc-pin with its dependencies (pip install -e .)"
        ) from exc
    for f in files or ():
        parts = Path(str(f)).parts
        if "robots" in parts and parts[-1].endswith(".urdf"):
            i = parts.index("robots")
            root = Path(f.locate()).parents[len(parts) - i - 2]
            if root.name == "robots" and root.is_dir():
                return root
    raise RobotLoadError("example-robot-data is installed but ships no robots/ folder")


@functools.lru_cache(maxsize=1)
def _all_urdfs() -> dict[str, Path]:
    """Every shipped URDF by file stem, plus the short names."""
    root = _robots_root()
    found: dict[str, Path] = {}
    for path in sorted(root.rglob("*.urdf")):
        found.setdefault(path.stem, path)
    for name, rel in SHORT_NAMES.items():
        path = root / rel
        if path.is_file():
            found[name] = path
    return found


def package_dir() -> Path:
    """The folder that ``package://example-robot-data/...`` URIs resolve against."""
    return _robots_root().parents[1]


def shipped_robot_names(short_only: bool = False) -> list[str]:
    """Names accepted by :func:`find_shipped_robot`, short names first."""
    names = [n for n in SHORT_NAMES if n in _all_urdfs()]
    if short_only:
        return names
    return names + sorted(n for n in _all_urdfs() if n not in SHORT_NAMES)


def find_shipped_robot(name: str) -> ShippedRobot:
    """Locate the URDF of a robot shipped by example-robot-data.

    Raises:
        UnknownRobotError: the name is not shipped; the message lists close matches.
    """
    urdfs = _all_urdfs()
    key = name.strip().lower().replace("-", "_")
    if key not in urdfs:
        raise UnknownRobotError(
            f"unknown robot {name!r}: it is neither a URDF file nor a robot shipped by "
            f"example-robot-data.{suggest(key, urdfs)} Short names: "
            f"{listing(shipped_robot_names(short_only=True))}."
        )
    return ShippedRobot(name=key, urdf=urdfs[key], package_dir=package_dir())
