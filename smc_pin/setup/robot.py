"""The robot of a config and the models built from it: the plant's dynamics and the
controller's nominal (``model.error``, ``model.urdf`` or ``model.calibration``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from smc_pin.dynamics import TwoLinkClosedForm, load_robot
from smc_pin.dynamics.interface import DynamicsModel
from smc_pin.dynamics.robot import RobotModel
from smc_pin.errors import ConfigError, RobotLoadError
from smc_pin.setup.common import _looks_like_path, _resolve_path
from smc_pin.setup.schema import Config


# -- robot and models ------------------------------------------------------------------------------
def build_robot(
    cfg: Config, base_dir: Path, offline: bool = False, meshes: bool | None = None
) -> RobotModel:
    """The config's robot (``robot``), its meshes checked; paths resolve against ``base_dir``.

    ``offline`` (a calibration from a log): its meshes are not needed, and a moving body with
    no inertia (H(q) singular) is accepted: it is what the identification finds. ``meshes``:
    check the mesh files (default: unless offline)."""
    rc = cfg.robot
    try:
        robot = load_robot(
            resolved_urdf(cfg, base_dir),
            payload_frame=rc.payload_frame,
            payload_com=rc.payload_com,
            payload_inertia=rc.payload_inertia,
            package_dirs=resolved_package_dirs(cfg, base_dir),
            locked_joints=rc.locked_joints,
            friction=rc.friction,
            torque_limit=rc.torque_limit,
            require_regular=not offline,
        )
    except RobotLoadError as exc:
        # the robot's own arguments (payload_frame, locked_joints, payload_com, ...) are named
        # as the keys they came from; the rest is the URDF's
        raise ConfigError(f"robot.{exc.argument or 'urdf'}: {exc}") from None
    check = not offline if meshes is None else meshes
    missing = robot.missing_meshes() if check else []
    if missing:
        raise ConfigError(
            f"robot.urdf: the URDF of {robot.name!r} names {len(missing)} mesh file(s) that do not "
            f"exist, first {missing[0]!r} (package dirs searched: {robot.package_dirs or 'none'}; "
            "add the folder holding the package to robot.package_dirs)"
        )
    return robot


def resolved_package_dirs(cfg: Config, base_dir: Path) -> list[str]:
    """``robot.package_dirs`` made absolute against the config's folder."""
    return [_resolve_path(p, base_dir) for p in cfg.robot.package_dirs]


def resolved_urdf(cfg: Config, base_dir: Path) -> str:
    """``robot.urdf`` as the resolved config saves it: a path made absolute, or a name."""
    urdf = cfg.robot.urdf
    return _resolve_path(urdf, base_dir) if _looks_like_path(urdf) else urdf


def calibration_folder(value: str, base_dir: Path) -> Path:
    """The folder ``model.calibration`` names (it may name its calibration.yaml)."""
    path = Path(_resolve_path(value, base_dir))
    folder = path.parent if path.suffix in (".yaml", ".yml") else path
    for name in ("calibration.yaml", "calibrated.urdf"):
        if not (folder / name).is_file():
            raise ConfigError(
                f"model.calibration: {folder} is not a calibration folder ({name} is missing; "
                "smc-pin calibrate writes one)"
            )
    return folder


def calibrated_model(cfg: Config, robot: RobotModel, base_dir: Path) -> RobotModel:
    """The robot with the parameters of ``model.calibration``: its calibrated.urdf (links,
    viscous and dry friction) and the armature of its calibration.yaml."""

    folder = calibration_folder(str(cfg.model.calibration), base_dir)
    try:
        doc = yaml.safe_load((folder / "calibration.yaml").read_text(encoding="utf-8"))
        joints = {j["name"]: j for j in doc["joints"]}
    except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
        raise ConfigError(f"model.calibration: {folder / 'calibration.yaml'}: {exc}") from None
    if sorted(joints) != sorted(robot.joint_names):
        raise ConfigError(
            f"model.calibration: {folder} calibrates the joints {', '.join(joints)}, not "
            f"{robot.name}'s ({', '.join(robot.joint_names)})"
        )
    # its friction is the fitted one (the URDF's <dynamics>), not robot.friction
    model = _twin_robot(cfg, robot, folder / "calibrated.urdf", "model.calibration", None)
    for i, name in enumerate(model.joint_names):
        model.model.armature[model.model.joints[i + 1].idx_v] = float(joints[name]["armature"])
    model.calibration = str(folder)  # type: ignore[attr-defined]
    return model


def _twin_robot(
    cfg: Config, robot: RobotModel, source: str | Path, key: str, friction: Any,
    payload_com: Any = None,
) -> RobotModel:  # fmt: skip
    """Another URDF of the config's robot, loaded with its payload, locked joints and torque
    limits; errors name ``key``, and its joints must be the robot's."""
    rc = cfg.robot
    try:
        model = load_robot(
            source, payload_frame=rc.payload_frame,
            payload_com=rc.payload_com if payload_com is None else payload_com,
            payload_inertia=rc.payload_inertia, package_dirs=robot.package_dirs,
            locked_joints=rc.locked_joints, friction=friction, torque_limit=rc.torque_limit,
        )  # fmt: skip
    except RobotLoadError as exc:
        raise ConfigError(f"{key}: {exc}") from None
    if model.joint_names != robot.joint_names:
        raise ConfigError(
            f"{key}: its joints ({', '.join(model.joint_names)}) are not the robot's "
            f"({', '.join(robot.joint_names)})"
        )
    return model


def other_urdf(cfg: Config, robot: RobotModel, base_dir: Path) -> RobotModel:
    """``model.urdf``: the controller's nominal from another URDF of the same robot."""
    source = _resolve_path(str(cfg.model.urdf), base_dir)
    return _twin_robot(cfg, robot, source, "model.urdf", cfg.robot.friction)


def build_models(
    cfg: Config, robot: RobotModel, base_dir: Path = Path("."), offline: bool = False
) -> tuple[DynamicsModel, DynamicsModel]:
    """(the Pinocchio plant's dynamics, the controller's model) of ``plant.dynamics`` and
    ``model.dynamics``/``model.error``, or ``model.calibration`` (then the error describes the
    nominal the calibration started from and is not applied again). ``offline``: a model that
    is not physical is accepted (a calibration from a log starts from it)."""

    def closed_form(key: str) -> TwoLinkClosedForm:
        if robot.nv != 2:
            raise ConfigError(
                f"{key}: paper_closed_form is the two-link arm; {robot.name} has {robot.nv} joints"
            )
        return TwoLinkClosedForm()

    plant_model: DynamicsModel = robot
    if cfg.plant.payload_com is not None:  # the true payload's COM, not the configured one
        if cfg.plant.dynamics != "urdf":
            raise ConfigError("plant.payload_com: needs plant.dynamics: urdf")
        plant_model = _twin_robot(cfg, robot, resolved_urdf(cfg, base_dir), "plant.payload_com",
                                  cfg.robot.friction, cfg.plant.payload_com)  # fmt: skip
    if cfg.plant.dynamics == "paper_closed_form":
        if cfg.plant.engine != "pinocchio":
            raise ConfigError(
                f"plant.dynamics: paper_closed_form is integrated by the pinocchio engine, not "
                f"{cfg.plant.engine!r} (set plant.engine: pinocchio or plant.dynamics: urdf)"
            )
        plant_model = closed_form("plant.dynamics")
    base: DynamicsModel = {
        # (the plant's dynamics with the payload the controller assumes)
        "plant": robot if cfg.plant.payload_com is not None else plant_model,
        "urdf": robot,
        "paper_closed_form": plant_model if cfg.model.dynamics != "paper_closed_form" else None,
    }[cfg.model.dynamics] or closed_form("model.dynamics")
    if cfg.model.calibration:
        model: DynamicsModel = calibrated_model(cfg, robot, base_dir)
    else:
        if cfg.model.urdf:
            base = other_urdf(cfg, robot, base_dir)
        model = base.perturbed(cfg.model.error, seed=cfg.model.seed)
    if cfg.model.dynamics == "plant" and isinstance(model, RobotModel):
        # the plant's dynamics, its smooth dry friction included
        model.coulomb_velocity = cfg.plant.coulomb_velocity
    problems = model.physical_problems() if isinstance(model, RobotModel) else []
    if problems and not offline:  # (a calibration from a log starts from it, and says so)
        raise ConfigError(
            f"model.error: the controller's model (error {cfg.model.error:g}, seed "
            f"{cfg.model.seed}) is not physical: {'; '.join(problems)}"
        )
    return plant_model, model
