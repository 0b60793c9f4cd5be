"""Reading a URDF into a :class:`~smc_pin.dynamics.robot.RobotModel`: the file, a shipped robot or
the paper's arm; its elements checked (misspellings, impossible inertias, unsupported joints)
before Pinocchio sees it, and urdfdom's C++ messages turned into errors that name the link."""

from __future__ import annotations

import contextlib
import difflib
import os
import sys
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin
from lxml import etree

from smc_pin.dynamics.catalog import find_shipped_robot
from smc_pin.dynamics.inertia import inertia_problem
from smc_pin.dynamics.interface import Array
from smc_pin.dynamics.robot import RobotModel
from smc_pin.errors import FrameError, RobotLoadError, listing, suggest

#: URDF joint types that have nq == nv == 1 once continuous joints are read as unbounded revolute.
_SUPPORTED_JOINTS = {"revolute", "continuous", "prismatic", "fixed"}


#: the URDF elements each element may hold (a misspelt one is refused: urdfdom would ignore it and
#: run with a default, e.g. a body without its mass); extensions (gazebo, mujoco, drake, ...) pass
_CHILDREN = {
    "link": {"inertial", "visual", "collision"},
    "inertial": {"origin", "mass", "inertia"},
    "joint": {"origin", "parent", "child", "axis", "limit", "dynamics", "mimic",
              "safety_controller", "calibration"},
}  # fmt: skip


_INERTIA = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


@contextlib.contextmanager
def _captured_stderr() -> Iterator[list[str]]:
    """Capture what C++ code (urdfdom) writes to file descriptor 2; the text is in the list
    once the block ends. Nothing reaches the console."""
    out: list[str] = []
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield out
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            out.append(tmp.read().decode("utf-8", "replace"))


# longer than ~60 lines: one walk of the XML tree, each check beside the element it reads
def check_urdf_elements(xml_text: str, origin: str, ignore: Sequence[str] = ()) -> list[str]:
    """Refuse misspelt elements and physically impossible inertials, naming the element, the link
    and the line (urdfdom would accept them silently or run with defaults). Returns notes on the
    other elements nothing reads (said, not refused: e.g. an ``<origin>`` directly in a link);
    the joints in ``ignore`` (locked ones) are not noted."""

    try:
        root = etree.fromstring(xml_text.encode("utf-8"))
    except etree.XMLSyntaxError as exc:
        raise RobotLoadError(f"{origin}: not a well-formed URDF (XML error: {exc})") from None
    notes: list[str] = []
    for element in root.iter():
        allowed = _CHILDREN.get(element.tag) if isinstance(element.tag, str) else None
        if allowed is None or element.getparent() is None:
            continue
        if element.tag == "joint" and element.getparent().tag != "robot":
            continue  # e.g. a <joint> inside <transmission>
        for child in element:
            if not isinstance(child.tag, str) or child.tag in allowed:
                continue
            owner = element.get("name", element.getparent().get("name", ""))
            what = (
                f"{origin}: line {child.sourceline}: <{child.tag}> is not a URDF element of "
                f"<{element.tag}> {owner!r}"
            )
            close = difflib.get_close_matches(child.tag, allowed, n=1, cutoff=0.75)
            if close:  # a misspelling: what was meant is missing, and would default
                meant = f" Did you mean: {close[0]}?"
                raise RobotLoadError(f"{what}.{meant} (allowed: {', '.join(sorted(allowed))})")
            notes.append(f"{what}: nothing reads it")
    for tag, why in (("mimic", "each such joint moves on its own here"),
                     ("safety_controller", "not used"), ("calibration", "not used")):  # fmt: skip
        joints = [j.get("name", "?") for j in root.iter("joint") if j.find(tag) is not None]
        joints = [j for j in joints if j not in ignore]
        if joints:
            notes.append(f"{origin}: <{tag}> of joint(s) {listing(joints, 8)}: {why}")
    for link in root.iter("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        name, where = link.get("name", "?"), f"{origin}: line {inertial.sourceline}: link"
        mass = inertial.find("mass")
        if mass is None or mass.get("value") is None:
            raise RobotLoadError(f"{where} {name!r}: <inertial> has no <mass value=...>")
        try:
            m = float(mass.get("value"))
            inertia = inertial.find("inertia")
            values = (
                {k: float(inertia.get(k, "0")) for k in _INERTIA} if inertia is not None else {}
            )
        except (TypeError, ValueError) as exc:
            raise RobotLoadError(f"{where} {name!r}: {exc}") from None
        if not np.isfinite(m) or m < 0:
            raise RobotLoadError(f"{where} {name!r}: mass {m:g} kg is negative or not finite")
        if not values:
            continue
        I = np.array([[values["ixx"], values["ixy"], values["ixz"]],
                      [values["ixy"], values["iyy"], values["iyz"]],
                      [values["ixz"], values["iyz"], values["izz"]]])  # fmt: skip
        problem = inertia_problem(I)
        if problem.startswith("violates"):  # common in the wild (point-like bodies): said
            notes.append(f"{where} {name!r}: its inertia {problem}: not a physical body")
        elif problem:
            raise RobotLoadError(f"{where} {name!r}: its inertia {problem}")
    return notes


def _prepare_urdf(xml_text: str, origin: str, locked: Sequence[str] = ()) -> tuple[str, list[str]]:
    """Check the URDF's joints, read continuous joints as unbounded revolute ones and make the
    ``locked`` ones fixed.

    A continuous joint has the same dynamics as a revolute joint; Pinocchio would represent its
    angle by (cos, sin) (nq = 2, nv = 1), which the paper's state space x1 = q ∈ R^n cannot hold.
    Reading it as revolute with infinite position limits keeps q an angle, exactly.

    A joint locked at its neutral value (0: the joint's origin) is a fixed joint at that origin;
    fixing it in the URDF, rather than with ``pin.buildReducedModel``, also works when a link
    is named like the joint (SO-100's ``gripper``), which the reduction refuses.
    """
    try:
        root = ET.fromstring(xml_text)
    except ET.ParseError as exc:
        raise RobotLoadError(f"{origin}: not a well-formed URDF (XML error: {exc})") from exc
    if root.tag != "robot":
        raise RobotLoadError(f"{origin}: the root element is <{root.tag}>, a URDF needs <robot>")
    continuous: list[str] = []
    movable: list[str] = []
    for joint in root.iter("joint"):
        if joint.get("type") is None and joint.find("parent") is None:
            continue  # e.g. a <joint> inside <transmission>
        name, jtype = joint.get("name", "?"), joint.get("type", "")
        if jtype != "fixed":
            movable.append(name)
        if name in locked:
            joint.set("type", "fixed")
            continue
        if jtype not in _SUPPORTED_JOINTS:
            raise RobotLoadError(
                f"{origin}: joint {name!r} is of type {jtype!r}; smc-pin supports "
                f"{', '.join(sorted(_SUPPORTED_JOINTS))} joints (a floating or planar joint has "
                "a configuration that is not a vector of joint coordinates)"
            )
        if jtype == "continuous":
            continuous.append(name)
            joint.set("type", "revolute")
            limit = joint.find("limit")
            if limit is None:
                limit = ET.SubElement(joint, "limit")
            limit.set("lower", "-1e10")
            limit.set("upper", "1e10")
            limit.set("effort", limit.get("effort", "0"))
            limit.set("velocity", limit.get("velocity", "0"))
    unknown = [j for j in locked if j not in movable]
    if unknown:
        raise FrameError(
            f"{origin} has no joint {unknown[0]!r} to lock.{suggest(unknown[0], movable)} "
            f"Joints: {listing(movable, 60)}.",
            argument="locked_joints",
        )
    return ET.tostring(root, encoding="unicode"), continuous


# longer than ~60 lines: its docstring is the loading contract; the body is four steps
def load_robot(
    source: str | Path,
    payload_frame: str | None = None,
    payload_com: Sequence[float] = (0.0, 0.0, 0.0),
    payload_inertia: Sequence[Sequence[float]] | Array | None = None,
    package_dirs: Sequence[str | Path] | None = None,
    locked_joints: Sequence[str] = (),
    *,
    friction: Sequence[float] | Array | float | None = None,
    torque_limit: Sequence[float] | Array | float | None = None,
    require_regular: bool = True,
) -> RobotModel:
    """Load a URDF robot into Pinocchio, with a payload of known shape on ``payload_frame``.

    Args:
        source: a URDF path, ``"two_link"`` (the paper's arm, generated in memory), or the name of a
            robot shipped by example-robot-data (``"ur5"``, ``"panda"``, a URDF file stem, ...).
        payload_frame: any Pinocchio frame (link, joint or fixed frame) the payload is attached to.
        payload_com: the payload's centre of mass in that frame's coordinates (m).
        payload_inertia: its rotational inertia per kilogram about its COM (default: point mass).
        package_dirs: folders that ``package://`` mesh URIs resolve against (for the viewer).
        locked_joints: joint names fixed at their neutral value (e.g. a gripper's fingers).
        friction: viscous friction per joint, overriding the URDF's ``<dynamics damping>``.
        torque_limit: per-joint torque bound, overriding the URDF's ``<limit effort>``.
        require_regular: refuse a robot whose H(q) is singular (a moving body with no inertia):
            no controller runs on it; identification from a log does (False).

    Raises:
        RobotLoadError: missing or malformed URDF, unsupported joint, no movable joint.
        UnknownRobotError: an unknown robot name (the message lists close matches).
        FrameError: an unknown payload frame or locked joint (the message lists what exists).
    """
    name, xml_text, source_dir, dirs = _read_source(source, package_dirs)
    locked = list(locked_joints)
    prepared, continuous = _prepare_urdf(xml_text, f"URDF of {name!r}", locked)
    notes = check_urdf_elements(xml_text, f"URDF of {name!r}", ignore=locked)
    model = _checked(_pinocchio_model(prepared, name, continuous), locked, name)

    try:
        robot = RobotModel(
            model,
            name=name,
            urdf_xml=xml_text,
            package_dirs=dirs,
            payload_frame=payload_frame,
            payload_com=payload_com,
            payload_inertia=payload_inertia,
            friction=friction,
            torque_limit=torque_limit,
            locked_joints=locked,
            continuous_joints=continuous,
            prepared_xml=prepared,
            source_dir=source_dir,
        )
    except ValueError as exc:
        # RobotModel's checks start their message with the argument's name
        first = str(exc).split(":")[0].split()[0] if str(exc) else ""
        known = ("payload_com", "payload_inertia", "friction", "torque_limit")
        argument = first if first in known else None
        raise RobotLoadError(f"robot {name!r}: {exc}", argument=argument) from exc
    robot.notes = notes + robot.notes
    singular = robot.singular_joint() if require_regular else None
    if singular is not None:
        raise RobotLoadError(
            f"robot {name!r}: H(q) is singular at q = 0: joint {singular!r} moves no inertia (its "
            "link and everything beyond it have no <inertial>, or zero mass and inertia); a "
            "massless leaf on a fixed joint is fine, a massless body on a moving joint is not"
        )
    return robot


def _read_source(
    source: str | Path, package_dirs: Sequence[str | Path] | None
) -> tuple[str, str, Path | None, list[Path]]:
    """``(name, URDF text, its folder, package dirs)`` of a path, ``two_link`` or a shipped name."""
    dirs = [Path(p) for p in (package_dirs or ())]
    text = str(source)
    try:
        path = Path(text).expanduser()
    except RuntimeError:  # "~nobody": no such user's home; the name as written
        path = Path(text)
    if text.lower().replace("-", "_") == "two_link" and not path.is_file():
        # imported here: yourdfpy imports trimesh (0.4 s), which only the paper's arm needs
        from smc_pin.dynamics.two_link import two_link_urdf

        return "two_link", two_link_urdf(), None, dirs
    # a shipped robot's bare name is that robot, even where a folder of that name exists (a
    # results folder called ``ur5``, say); a file of that name is the file
    if path.suffix.lower() in {".urdf", ".xml"} or path.is_file() or "/" in text:
        if path.is_dir():
            raise RobotLoadError(f"{path} is a folder, not a URDF file")
        if not path.is_file():
            raise RobotLoadError(f"URDF file not found: {path}")
        try:
            xml_text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise RobotLoadError(f"cannot read URDF file {path}: {exc}") from exc
        return path.stem, xml_text, path.resolve().parent, [*dirs, path.resolve().parent]
    shipped = find_shipped_robot(text)
    xml_text = shipped.urdf.read_text(encoding="utf-8")
    return shipped.name, xml_text, shipped.urdf.parent, [*dirs, shipped.package_dir]


def _pinocchio_model(prepared: str, name: str, continuous: list[str]) -> pin.Model:
    """Pinocchio's model of the prepared URDF; urdfdom's complaints are errors, not noise."""
    try:
        with _captured_stderr() as noise:  # urdfdom's C++ messages, for the error only
            full = pin.buildModelFromXML(prepared)
    except (RuntimeError, ValueError) as exc:
        said = " ".join(line.strip() for line in "".join(noise).splitlines() if line.strip())
        raise RobotLoadError(
            f"Pinocchio cannot build a model from the URDF of {name!r}: {exc}"
            + (f" (urdfdom: {said})" if said else "")
        ) from None
    said = "".join(noise).strip()
    if said:  # urdfdom complained and went on: the model is not what the file says
        raise RobotLoadError(
            f"the URDF of {name!r} is malformed: "
            + " ".join(line.strip() for line in said.splitlines() if line.strip())
        )
    for jname in continuous:
        if full.existJointName(jname):
            jid = full.getJointId(jname)
            idx = full.joints[jid].idx_q
            full.lowerPositionLimit[idx] = -np.inf
            full.upperPositionLimit[idx] = np.inf
    return full


def _checked(model: pin.Model, locked: list[str], name: str) -> pin.Model:
    """The model (its ``locked`` joints already fixed), checked for use."""
    if model.nv == 0:
        raise RobotLoadError(f"robot {name!r} has no movable joint (after locking {locked})")
    if not np.all(np.isfinite([model.inertias[j].mass for j in range(model.njoints)])):
        raise RobotLoadError(f"robot {name!r}: a body's inertial parameters are not finite")
    if model.nq != model.nv:  # pragma: no cover - excluded by _prepare_urdf
        raise RobotLoadError(f"robot {name!r}: nq={model.nq} != nv={model.nv} is not supported")
    return model
