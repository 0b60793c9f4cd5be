"""From a validated config to the objects of a run: one small builder per config section.

This module (with :mod:`smc_pin.apps.run`, which runs and writes) is the only place that knows about
configs *and* the algorithms; the algorithms never see a config. Each value is validated once,
where it is built, and an algorithm's ValueError becomes a ConfigError that names the section.

The extension points are tables, not if-chains: :data:`CONTROLLERS` (``controller.type``),
:data:`IDENTIFIERS` (``identifier.method``) and :data:`PLANTS` (``plant.engine``) map a config
name to the builder of that kind.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from smc_pin.control import (
    AdaptiveSmoothSMC,
    EstimateFilter,
    ProjectedIdentifier,
    SlidingModeController,
    SlidingObserver,
    SlotineLi,
    computed_torque,
)
from smc_pin.control.events import PayloadChangeDetector
from smc_pin.control.gains import diag_gain, disturbance_map
from smc_pin.control.momentum import MomentumIdentifier, MomentumResidual
from smc_pin.control.observer_controller import (
    Controller,
    Identifier,
    ObserverController,
    ObserverStart,
)
from smc_pin.dynamics import TwoLinkClosedForm, load_robot
from smc_pin.dynamics.interface import Array, DynamicsModel
from smc_pin.dynamics.robot import RobotModel
from smc_pin.errors import ConfigError, FrameError, RobotLoadError
from smc_pin.setup.schema import Config, load_config, parse_config
from smc_pin.sim.plants import Plant, Scenario
from smc_pin.sim.references import (
    ExpressionReference,
    Reference,
    SinusoidReference,
    WaypointReference,
    check_limits,
)
from smc_pin.sim.signals import Signal
from smc_pin.sim.simulation import ClosedLoop, LoopSettings


@dataclass
class Setup:
    """Every object of one run, built from a config (no state shared with another run)."""

    config: Config
    robot: RobotModel
    controller_model: DynamicsModel
    scenario: Scenario
    reference: Reference
    controller: ObserverController
    plant: Plant
    #: the payload-change detector, run by the simulation on the logged estimate (a robot's
    #: loop runs it on-line in the ObserverController: observer_controller_from_config)
    events: PayloadChangeDetector | None
    settings: LoopSettings
    q0: Array
    dq0: Array
    resolved: dict[str, Any]
    warnings: list[str] = field(default_factory=list)
    #: what the inputs say that nothing uses (said once, not a problem of the run)
    notes: list[str] = field(default_factory=list)

    @property
    def torque_limit(self) -> Array:
        return self.controller.torque_limit

    def closed_loop(self) -> ClosedLoop:
        """The run's closed loop (controller and plant reset, its log preallocated), ready to
        ``run`` or to step by hand."""
        return ClosedLoop(self.controller, self.plant, self.settings, self.q0, self.dq0,
                          events=self.events)  # fmt: skip


def _resolve_path(value: str, base: Path) -> str:
    p = _expand_user(Path(value))
    return str(p if p.is_absolute() else (base / p).resolve())


def _expand_user(p: Path) -> Path:
    """``~`` and ``~user`` expanded where they name a home folder, else the path as written."""
    try:
        return p.expanduser()
    except RuntimeError:  # "~nobody": no such user
        return p


def _looks_like_path(value: str) -> bool:
    return "/" in value or value.lower().endswith((".urdf", ".xml"))


def _vector(value: Any, n: int, key: str) -> Array:
    try:
        return diag_gain(value, n, key)
    except ValueError as exc:
        raise ConfigError(f"{exc}") from None


def _guard(section: str, fn: Callable[[], Any]) -> Any:
    """Run ``fn``; a ValueError from an algorithm's checks becomes a ConfigError on ``section``."""
    try:
        return fn()
    except ValueError as exc:
        raise ConfigError(f"{section}.{exc}") from None


# -- robot and models ------------------------------------------------------------------------------
def build_robot(cfg: Config, base_dir: Path) -> RobotModel:
    """The config's robot (``robot``), its meshes checked; paths resolve against ``base_dir``."""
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
        )
    except FrameError as exc:
        key = "robot.locked_joints" if "to lock" in str(exc) else "robot.payload_frame"
        raise ConfigError(f"{key}: {exc}") from None
    except RobotLoadError as exc:
        # the robot's own arguments (payload_com, payload_inertia, friction, torque_limit) are
        # named as the keys they came from; the rest is the URDF's
        argument = getattr(exc, "argument", None)
        raise ConfigError(f"robot.{argument or 'urdf'}: {exc}") from None
    missing = robot.missing_meshes()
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
    import yaml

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
    cfg: Config, robot: RobotModel, source: str | Path, key: str, friction: Any
) -> RobotModel:
    """Another URDF of the config's robot, loaded with its payload, locked joints and torque
    limits; errors name ``key``, and its joints must be the robot's."""
    rc = cfg.robot
    try:
        model = load_robot(
            source, payload_frame=rc.payload_frame, payload_com=rc.payload_com,
            payload_inertia=rc.payload_inertia, package_dirs=robot.package_dirs,
            locked_joints=rc.locked_joints, friction=friction, torque_limit=rc.torque_limit,
        )  # fmt: skip
    except (RobotLoadError, FrameError) as exc:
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
    cfg: Config, robot: RobotModel, base_dir: Path = Path(".")
) -> tuple[DynamicsModel, DynamicsModel]:
    """(the Pinocchio plant's dynamics, the controller's model) of ``plant.dynamics`` and
    ``model.dynamics``/``model.error``, or ``model.calibration`` (then the error describes the
    nominal the calibration started from and is not applied again)."""

    def closed_form(key: str) -> TwoLinkClosedForm:
        if robot.nv != 2:
            raise ConfigError(
                f"{key}: paper_closed_form is the two-link arm; {robot.name} has {robot.nv} joints"
            )
        return TwoLinkClosedForm()

    plant_model: DynamicsModel = robot
    if cfg.plant.dynamics == "paper_closed_form":
        if cfg.plant.engine != "pinocchio":
            raise ConfigError(
                f"plant.dynamics: paper_closed_form is integrated by the pinocchio engine, not "
                f"{cfg.plant.engine!r} (set plant.engine: pinocchio or plant.dynamics: urdf)"
            )
        plant_model = closed_form("plant.dynamics")
    base: DynamicsModel = {
        "plant": plant_model,
        "urdf": robot,
        "paper_closed_form": plant_model if cfg.model.dynamics != "paper_closed_form" else None,
    }[cfg.model.dynamics] or closed_form("model.dynamics")
    if cfg.model.calibration:
        model: DynamicsModel = calibrated_model(cfg, robot, base_dir)
    else:
        if cfg.model.urdf:
            base = other_urdf(cfg, robot, base_dir)
        model = base.perturbed(cfg.model.error, seed=cfg.model.seed)
    problems = model.physical_problems() if isinstance(model, RobotModel) else []
    if problems:
        raise ConfigError(
            f"model.error: the controller's model (error {cfg.model.error:g}, seed "
            f"{cfg.model.seed}) is not physical: {'; '.join(problems)}"
        )
    return plant_model, model


def build_scenario(cfg: Config, robot: RobotModel) -> Scenario:
    """m_p(t), d(t) and B_d (``plant.payload_mass``, ``plant.disturbance[_input]``)."""
    n, k = robot.nv, len(cfg.plant.disturbance)
    b_d = _guard("plant", lambda: disturbance_map(cfg.plant.disturbance_input, n, k))
    if 1 + k > n:
        raise ConfigError(
            f"plant.disturbance: {k} channel(s) make n_p = {1 + k} unknowns for {n} equations "
            f"({robot.name} has {n} joints): Φ^T Φ would be singular. Use at most {n - 1}."
        )
    return Scenario(
        payload_mass=Signal(cfg.plant.payload_mass),
        disturbance=[Signal(s) for s in cfg.plant.disturbance],
        disturbance_input=b_d,
    )


def build_reference(cfg: Config, robot: RobotModel) -> Reference:
    """The reference of ``cfg`` for ``robot``; checked against the joint limits unless told not."""
    rc, n, names = cfg.reference, robot.nv, robot.joint_names
    joints = f"one per joint of {robot.name}: {', '.join(names)}"
    reference: Reference
    if rc.q is not None:
        if len(rc.q) != n:
            raise ConfigError(f"reference.q: expected {n} signals ({joints}), got {len(rc.q)}")
        reference = ExpressionReference([Signal(s) for s in rc.q])
    elif rc.sinusoid is not None:
        s = rc.sinusoid
        parts = {
            key: _vector(getattr(s, key), n, f"reference.sinusoid.{key}")
            for key in ("offset", "amplitude", "frequency", "phase")
        }
        reference = SinusoidReference(**parts)
    else:
        w = rc.waypoints
        assert w is not None
        bad = [i for i, q in enumerate(w.q) if len(q) != n]
        if bad:
            raise ConfigError(
                f"reference.waypoints.q[{bad[0]}]: expected {n} values ({joints}), "
                f"got {len(w.q[bad[0]])}"
            )
        if len(w.t) != len(w.q):
            raise ConfigError(f"reference.waypoints: {len(w.t)} times for {len(w.q)} waypoints")
        try:
            reference = WaypointReference(w.t, w.q, repeat=w.repeat)
        except ValueError as exc:
            raise ConfigError(f"reference.{exc}") from None
    if rc.check_limits:
        t = np.arange(0.0, cfg.sim.duration + 1e-12, min(cfg.sim.control_dt, 0.01))
        try:
            check_limits(
                reference, t, robot.position_lower, robot.position_upper, robot.velocity_limit,
                names,
            )  # fmt: skip
        except ValueError as exc:
            raise ConfigError(
                f"reference: {exc} (set reference.check_limits: false to allow it)"
            ) from None
    return reference


def _check_signals(cfg: Config, scenario: Scenario, reference: Reference) -> None:
    """Every signal finite over the horizon, and the payload mass never negative."""
    t = np.arange(0.0, cfg.sim.duration + 1e-12, min(cfg.sim.control_dt, 0.01))
    with np.errstate(all="ignore"):
        named = [("plant.payload_mass", scenario.payload_mass(t))]
        named += [(f"plant.disturbance[{i}]", s(t)) for i, s in enumerate(scenario.disturbance)]
        kinds = ("", " (velocity)", " (acceleration)")
        for order, values in zip(kinds, reference.sample(t), strict=True):
            named.append((f"reference{order}", values))
    for key, values in named:
        values = np.broadcast_to(values, t.shape + np.shape(values)[1:])
        bad = ~np.isfinite(values)
        if bad.any():
            k = np.nonzero(bad.reshape(t.size, -1).any(axis=1))[0][0]
            raise ConfigError(f"{key}: not a finite number at t = {t[k]:.4g} s")
    m = np.broadcast_to(named[0][1], t.shape)
    if np.any(m < 0):
        k = int(np.argmax(m < 0))
        raise ConfigError(f"plant.payload_mass: negative ({m[k]:.4g} kg) at t = {t[k]:.4g} s")


# -- observer, controller, identifier ----------------------------------------------------------
def build_observer(cfg: Config, model: DynamicsModel, b_d: Array) -> SlidingObserver:
    """The sliding observer (``observer``), its sampled stability checked against ``sim``."""
    oc = cfg.observer
    observer: SlidingObserver = _guard(
        "observer",
        lambda: SlidingObserver(
            model, gamma1=oc.gamma1, gamma2=oc.gamma2, k=oc.k, lambda1=oc.lambda1,
            lambda2=oc.lambda2, rho1=oc.rho1, rho2=oc.rho2, disturbance_input=b_d,
            use_disturbance=oc.use_disturbance, integrator=oc.integrator,
        ),
    )  # fmt: skip
    # Forward Euler of the observer's linear part is stable only if Γ2 T < Γ1 (its discrete poles
    # have |z|² = 1 − Γ1 T + Γ2 T²); the Θ terms help only while they are large.
    gamma1, gamma2 = observer.gamma
    unstable = gamma2 * cfg.sim.control_dt >= gamma1
    if np.any(unstable):
        j = int(np.argmax(unstable))
        raise ConfigError(
            f"observer.gamma2: gamma2 * control_dt = {gamma2[j] * cfg.sim.control_dt:g} "
            f"is not below gamma1 = {gamma1[j]:g} (joint {model.joint_names[j]!r}): the "
            "sampled observer is unstable. Raise gamma1, lower gamma2 or shorten sim.control_dt."
        )
    return observer


def controller_psi_bound(cfg: Config, n: int) -> str | None:
    """ψ T must stay well below 1: the sampled PD (ψ², 2ψ) loses stability near ψ T ≈ 0.6."""
    psi = _vector(cfg.controller.psi, n, "controller.psi")
    worst = float(np.max(psi)) * cfg.sim.control_dt
    if worst >= 0.5:
        return (
            f"controller.psi: psi * control_dt = {worst:g} (at most 0.5): a sampled loop at "
            f"{1 / cfg.sim.control_dt:g} Hz cannot hold a {np.max(psi):g} rad/s bandwidth"
        )
    return None


def parameter_bounds(cfg: Config, k: int) -> tuple[list[float], list[float], list[float]]:
    """p̂(0), p_min, p_max of [m_p, d1..dk]: the config's, or 0, [0, −inf...], [inf...]."""
    ic = cfg.identifier
    p0 = ic.p0 if ic.p0 is not None else [0.0] * (1 + k)
    p_min = ic.p_min if ic.p_min is not None else [0.0] + [-math.inf] * k
    p_max = ic.p_max if ic.p_max is not None else [math.inf] * (1 + k)
    for key, arr in (("p0", p0), ("p_min", p_min), ("p_max", p_max)):
        if len(arr) != 1 + k:
            raise ConfigError(
                f"identifier.{key}: expected {1 + k} values "
                f"[m_p, {'d1' if k == 1 else f'd1..d{k}'}], got {len(arr)}"
            )
    return list(p0), list(p_min), list(p_max)


@dataclass
class Parts:
    """What the builders of the tables share, each value validated once (by :func:`build`)."""

    cfg: Config
    robot: RobotModel
    plant_model: DynamicsModel  # the Pinocchio plant's dynamics
    model: DynamicsModel  # the controller's, observer's and identifier's model
    scenario: Scenario
    q0: Array
    p0: list[float]  # p̂(0), p_min, p_max of [m_p, d]
    p_min: list[float]
    p_max: list[float]

    @property
    def b_d(self) -> Array:
        return self.scenario.disturbance_input


ControllerBuilder = Callable[[Parts], Controller]


def _adaptive_smc(parts: Parts) -> Controller:
    cc = parts.cfg.controller
    c = AdaptiveSmoothSMC(
        parts.model, k=cc.k, lambda_c=cc.lambda_, rho_c=cc.rho, psi=cc.psi,
        disturbance_input=parts.b_d, disturbance_feedforward=cc.disturbance_feedforward,
    )  # fmt: skip
    c.reset(cc.eta0)
    return c


def _computed_torque(parts: Parts) -> Controller:
    cc = parts.cfg.controller
    return computed_torque(
        parts.model, psi=cc.psi, disturbance_input=parts.b_d,
        disturbance_feedforward=cc.disturbance_feedforward,
    )  # fmt: skip


def _constant_smc(switching: str) -> ControllerBuilder:
    def build(parts: Parts) -> Controller:
        cc = parts.cfg.controller
        c = SlidingModeController(
            parts.model, k=cc.k, switching=switching, adaptive=False, psi=cc.psi,
            disturbance_input=parts.b_d, disturbance_feedforward=cc.disturbance_feedforward,
        )  # fmt: skip
        c.reset(-np.asarray(cc.gain, dtype=float))
        return c

    return build


def _slotine_li(parts: Parts) -> Controller:
    cc, model = parts.cfg.controller, parts.model
    if cc.kd == "auto":
        H = model.mass_matrix(parts.q0, float(parts.p0[0]))
        kd = diag_gain(cc.psi, model.nv, "psi") * np.diag(H)
    else:
        kd = cc.kd
    return SlotineLi(
        model, psi=cc.psi, kd=kd, gamma=cc.adapt_gamma, disturbance_input=parts.b_d,
        p0=parts.p0, p_min=parts.p_min, p_max=parts.p_max,
    )  # fmt: skip


#: ``controller.type`` -> its builder (every controller has ``step``, ``reset``, ``eta``, ``s_c``)
CONTROLLERS: dict[str, ControllerBuilder] = {
    "adaptive_smc": _adaptive_smc,
    "computed_torque": _computed_torque,
    "sign_smc": _constant_smc("sign"),
    "tanh_smc": _constant_smc("tanh"),
    "slotine_li": _slotine_li,
}


def _paper_identifier(parts: Parts) -> Identifier:
    return ProjectedIdentifier(  # type: ignore[return-value]
        parts.model, disturbance_input=parts.b_d, p0=parts.p0, p_min=parts.p_min,
        p_max=parts.p_max, min_rcond=parts.cfg.identifier.min_rcond,
    )  # fmt: skip


def _momentum_identifier(parts: Parts) -> Identifier:
    mc = parts.cfg.identifier.momentum
    return MomentumIdentifier(
        parts.model, disturbance_input=parts.b_d, period=parts.cfg.sim.control_dt,
        p0=parts.p0, p_min=parts.p_min, p_max=parts.p_max, tau=mc.tau, window=mc.window,
        min_rcond=parts.cfg.identifier.min_rcond,
    )  # fmt: skip


#: ``identifier.method`` -> its builder
IDENTIFIERS: dict[str, Callable[[Parts], Identifier]] = {
    "paper": _paper_identifier,
    "momentum": _momentum_identifier,
}


def build_residual(
    parts: Parts, identifier: Identifier | None, observer: SlidingObserver
) -> tuple[MomentumResidual | None, list[str]]:
    """The momentum residual: fed back with ``controller.residual_compensation``, and logged
    whenever the momentum identifier computes its regression anyway."""
    cfg = parts.cfg
    shared = identifier.regression if isinstance(identifier, MomentumIdentifier) else None
    if not cfg.controller.residual_compensation and shared is None:
        return None, []
    gain, T = cfg.identifier.residual_gain, cfg.sim.control_dt
    if cfg.controller.residual_compensation and gain * T > 1.0:
        raise ConfigError(
            f"identifier.residual_gain: residual_gain * control_dt = {gain * T:g} (at most 1): "
            f"a residual sampled at {1 / T:g} Hz cannot follow {gain:g} 1/s"
        )
    warnings: list[str] = []
    gamma1 = observer.gamma[0]
    if cfg.controller.residual_compensation and np.any(gain >= gamma1):
        j = int(np.argmin(gamma1))
        raise ConfigError(
            f"identifier.residual_gain: {gain:g} 1/s is not below observer.gamma1 = "
            f"{gamma1[j]:g} (joint {parts.model.joint_names[j]!r}): the observer told the "
            "residual is the loop s³ + Γ1 s² + Γ2 s + K_O Γ2, unstable for K_O ≥ Γ1. Lower "
            "identifier.residual_gain or raise observer.gamma1."
        )
    if cfg.controller.residual_compensation and np.any(gain > 0.8 * gamma1):
        warnings.append(
            f"identifier.residual_gain: {gain:g} 1/s is within 20% of the stability limit "
            f"observer.gamma1 = {float(np.min(gamma1)):g} (expect a lightly damped residual)"
        )
    residual = MomentumResidual(
        parts.model, disturbance_input=parts.b_d, period=T, gain=gain, regression=shared
    )
    return residual, warnings


def _feedback_warnings(cfg: Config, observer: SlidingObserver, names: list[str]) -> list[str]:
    fbo = cfg.identifier.feedback.observer
    if not cfg.identifier.enabled or fbo.mode == "off":
        return []
    tau_o = 0.0 if fbo.mode == "raw" else fbo.tau
    weak = tau_o * observer.gamma[0] <= 1.0
    if not np.any(weak):
        return []
    j = int(np.argmax(weak))
    return [
        f"identifier.feedback.observer: tau * gamma1 = {tau_o * observer.gamma[0][j]:g} <= 1 "
        f"on joint {names[j]!r}; the observer fed with its own estimate is a "
        "third-order loop that is stable only for tau > 1/gamma1 (expect chattering)"
    ]


def build_events(cfg: Config) -> PayloadChangeDetector | None:
    """The payload-change detector (``identifier.events``), None when off or nothing is
    identified."""
    ic, ec = cfg.identifier, cfg.identifier.events
    if not (ec.enabled and ic.enabled):
        return None
    return PayloadChangeDetector(
        period=cfg.sim.control_dt, threshold=ec.threshold, window=ec.window,
        smoothing=ec.smoothing,
    )  # fmt: skip


def build_observer_controller(
    parts: Parts, reference: Reference
) -> tuple[ObserverController, list[str]]:
    """The measurement-driven controller side (``observer``, ``controller``, ``identifier``,
    ``velocity``), and the warnings its settings deserve; without the payload-change detector
    (:func:`build_events`: the simulation runs it on the log, a robot's loop on-line)."""
    cfg, model = parts.cfg, parts.model
    observer = build_observer(cfg, model, parts.b_d)
    fast = controller_psi_bound(cfg, model.nv)
    if fast is not None:
        raise ConfigError(fast)
    oc = cfg.observer
    start = ObserverStart(oc.q_hat0, oc.dq_hat0, oc.theta1_0, oc.theta2_0)
    q_hat0 = parts.q0 if oc.q_hat0 is None else oc.q_hat0
    _guard("observer", lambda: observer.reset(q_hat0, oc.dq_hat0, oc.theta1_0, oc.theta2_0))
    controller = _guard("controller", lambda: CONTROLLERS[cfg.controller.type](parts))
    ic = cfg.identifier
    identifier = None
    if ic.enabled:  # beside a controller that adapts its own estimate, it feeds the observer
        identifier = _guard("identifier", lambda: IDENTIFIERS[ic.method](parts))
    fbc, fbo = ic.feedback.controller, ic.feedback.observer
    feedback = EstimateFilter(parts.p0, mode=fbc.mode if ic.enabled else "off", tau=fbc.tau)
    observer_feedback = EstimateFilter(
        parts.p0, mode=fbo.mode if ic.enabled else "off", tau=fbo.tau
    )
    residual, residual_warnings = build_residual(parts, identifier, observer)
    source = cfg.velocity.source
    controller_side = _guard(
        "velocity",
        lambda: ObserverController(
            controller=controller, observer=observer, reference=reference,
            period=cfg.sim.control_dt, torque_limit=parts.plant_model.torque_limit.copy(),
            identifier=identifier, feedback=feedback, observer_feedback=observer_feedback,
            velocity_source="measured" if source == "oracle" else source,
            velocity_cutoff_hz=cfg.velocity.cutoff_hz, pairing=ic.pairing,
            observer_start=start, p0=parts.p0, residual=residual,
            compensate_residual=cfg.controller.residual_compensation,
        ),
    )  # fmt: skip
    warnings = _feedback_warnings(cfg, observer, model.joint_names) + residual_warnings
    if cfg.metrics.after >= cfg.sim.duration:
        warnings.append(
            f"metrics.after: {cfg.metrics.after:g} s is not below sim.duration = "
            f"{cfg.sim.duration:g} s: no sample is measured (every metric is null); lower "
            "metrics.after"
        )
    return controller_side, warnings


# -- plants ------------------------------------------------------------------------------------
PlantBuilder = Callable[[Parts], tuple[Plant, list[str]]]


def _pinocchio_plant(parts: Parts) -> tuple[Plant, list[str]]:
    from smc_pin.sim.plants.pinocchio import PinocchioPlant

    cfg, robot, model = parts.cfg, parts.robot, parts.plant_model
    pc, warnings = cfg.plant, []
    urdf_coulomb = robot.coulomb_friction if model is robot else np.zeros(model.nv)
    coulomb = urdf_coulomb if pc.coulomb_friction == "smooth" else np.zeros(model.nv)
    if pc.coulomb_friction == "off" and urdf_coulomb.any():
        j = int(np.argmax(urdf_coulomb > 0))
        warnings.append(
            f"plant.coulomb_friction: off, so the URDF's <dynamics friction> (e.g. "
            f"{urdf_coulomb[j]:g} N·m on {robot.joint_names[j]!r}) is not applied"
        )
    h = cfg.sim.control_dt / cfg.sim.substeps
    if coulomb.any():
        # the smooth model's slope F_c / v_s is a stiff damping for explicit RK4 near q̇ = 0
        H = model.mass_matrix(parts.q0)
        stiff = h * coulomb / (pc.coulomb_velocity * np.diag(H))
        if np.max(stiff) > 2.0:
            j = int(np.argmax(stiff))
            warnings.append(
                f"plant.coulomb_velocity: the smooth Coulomb friction of joint "
                f"{robot.joint_names[j]!r} is stiff for RK4 at this step (h F_c / (v_s H_jj) = "
                f"{stiff[j]:.3g} > 2): raise plant.coulomb_velocity or sim.substeps"
            )
    plant = _guard(
        "plant",
        lambda: PinocchioPlant(
            model, parts.scenario, period=cfg.sim.control_dt, substeps=cfg.sim.substeps,
            coulomb=coulomb, coulomb_velocity=pc.coulomb_velocity,
        ),
    )  # fmt: skip
    return plant, warnings


def _mujoco_plant(parts: Parts) -> tuple[Plant, list[str]]:
    from smc_pin.sim.plants.mujoco import MuJoCoPlant

    cfg = parts.cfg
    mc = cfg.plant.mujoco
    plant = _guard(
        "plant.mujoco",
        lambda: MuJoCoPlant(
            parts.robot, parts.scenario, period=cfg.sim.control_dt, substeps=cfg.sim.substeps,
            integrator=mc.integrator, timestep=mc.timestep, armature=mc.armature,
            frictionloss=mc.frictionloss, joint_limits=mc.joint_limits,
        ),
    )  # fmt: skip
    return plant, []


#: ``plant.engine`` -> its builder
PLANTS: dict[str, PlantBuilder] = {
    "pinocchio": _pinocchio_plant,
    "mujoco": _mujoco_plant,
}


# -- the whole run -----------------------------------------------------------------------------
def check_start(cfg: Config, robot: RobotModel, q0: Array, dq0: Array) -> None:
    """The initial state within the robot's limits, the velocity filter within the sampling."""
    names = robot.joint_names
    for key, value, low, high in (
        ("plant.q0", q0, robot.position_lower, robot.position_upper),
        ("plant.dq0", dq0, -robot.velocity_limit, robot.velocity_limit),
    ):
        checked = high > low  # a limit of 0 (velocity) or lower == upper means "not given"
        bad = checked & ((value < low - 1e-9) | (value > high + 1e-9))
        if np.any(bad):
            j = int(np.argmax(bad))
            raise ConfigError(
                f"{key}: {value[j]:.6g} on joint {names[j]!r} is outside its limits "
                f"[{low[j]:.6g}, {high[j]:.6g}]"
            )
    nyquist = 0.5 / cfg.sim.control_dt
    if cfg.velocity.source == "finite_difference" and cfg.velocity.cutoff_hz >= nyquist:
        raise ConfigError(
            f"velocity.cutoff_hz: {cfg.velocity.cutoff_hz:g} Hz is not below the Nyquist "
            f"frequency {nyquist:g} Hz of sim.control_dt = {cfg.sim.control_dt:g} s"
        )


def build_settings(cfg: Config, n: int) -> LoopSettings:
    """The simulation's own settings (``sim``, ``sensor``, the oracle velocity)."""
    sc = cfg.sim
    if sc.duration / sc.control_dt > 5e7:
        raise ConfigError(
            f"sim: duration / control_dt = {sc.duration / sc.control_dt:.3g} samples (at most 5e7)"
        )
    return LoopSettings(
        duration=sc.duration,
        control_dt=sc.control_dt,
        state_bound=sc.state_bound,
        oracle_velocity=cfg.velocity.source == "oracle",
        noise_std=_vector(cfg.sensor.noise_std, n, "sensor.noise_std"),
        quantization=_vector(cfg.sensor.quantization, n, "sensor.quantization"),
        delay=cfg.sensor.delay,
        seed=cfg.sensor.seed,
    )


def build(cfg: Config, base_dir: Path) -> Setup:
    """Load the robot and build the controller side, the plant and the loop's settings."""
    robot = build_robot(cfg, base_dir)
    n = robot.nv
    plant_model, controller_model = build_models(cfg, robot, base_dir)
    scenario = build_scenario(cfg, robot)
    reference = build_reference(cfg, robot)
    q0 = reference.sample(np.zeros(1))[0][0] if cfg.plant.q0 is None else cfg.plant.q0
    q0 = _vector(q0, n, "plant.q0")
    dq0 = _vector(cfg.plant.dq0, n, "plant.dq0")
    check_start(cfg, robot, q0, dq0)
    _check_signals(cfg, scenario, reference)
    p0, p_min, p_max = parameter_bounds(cfg, scenario.disturbance_input.shape[1])
    parts = Parts(cfg, robot, plant_model, controller_model, scenario, q0, p0, p_min, p_max)
    controller, warnings = build_observer_controller(parts, reference)
    plant, plant_warnings = PLANTS[cfg.plant.engine](parts)
    settings = build_settings(cfg, n)
    resolved = cfg.to_dict()
    resolved["robot"]["urdf"] = resolved_urdf(cfg, base_dir)
    resolved["robot"]["package_dirs"] = resolved_package_dirs(cfg, base_dir)
    q_hat0 = q0 if cfg.observer.q_hat0 is None else cfg.observer.q_hat0
    resolved["observer"]["q_hat0"] = np.asarray(q_hat0, dtype=float).tolist()
    resolved["plant"]["q0"] = q0.tolist()
    resolved["identifier"].update(p0=p0, p_min=p_min, p_max=p_max)
    return Setup(
        config=cfg, robot=robot, controller_model=controller_model, scenario=scenario,
        reference=reference, controller=controller, plant=plant, events=build_events(cfg),
        settings=settings, q0=q0, dq0=dq0, resolved=resolved, warnings=warnings + plant_warnings,
        notes=list(robot.notes),
    )  # fmt: skip


def load_setup(path: str | Path | dict[str, Any], overrides: Sequence[str] = ()) -> Setup:
    """:func:`build` from a config file, or from a mapping (paths resolve against the
    current folder)."""
    if isinstance(path, dict):
        from smc_pin.setup.schema import apply_overrides

        cfg = parse_config(apply_overrides(path, list(overrides)), "config")
        return build(cfg, Path.cwd())
    cfg, base = load_config(path, list(overrides))
    return build(cfg, base)


def observer_controller_from_config(
    path: str | Path | dict[str, Any], overrides: Sequence[str] = ()
) -> ObserverController:
    """The ObserverController of a config, as ``smc-pin run`` builds it, reset at the config's
    q0 (the plant's ``plant.q0``, or the reference at t = 0)."""
    setup = load_setup(path, overrides)
    setup.controller.events = setup.events  # on-line: a robot's loop has no log to scan
    setup.controller.reset(setup.q0)
    return setup.controller
