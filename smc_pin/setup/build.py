"""From a validated config to the objects of a run.

This package (with :mod:`smc_pin.apps.run`, which runs and writes) is the only place that knows
about configs *and* the algorithms; the algorithms never see a config. Each value is validated
once, where it is built, and an algorithm's ValueError becomes a ConfigError that names the
section. One module per part: :mod:`.robot` (the robot and the models), :mod:`.scenario` (what
the plant applies and the reference), :mod:`.control` (the controller side), :mod:`.plants`."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from smc_pin.control.events import PayloadChangeDetector
from smc_pin.control.observer_controller import ObserverController
from smc_pin.dynamics.interface import Array, DynamicsModel
from smc_pin.dynamics.robot import RobotModel
from smc_pin.errors import ConfigError
from smc_pin.setup.common import Parts, _resolve_path, _vector
from smc_pin.setup.control import build_events, build_observer_controller, parameter_bounds
from smc_pin.setup.detection import warmup_warnings
from smc_pin.setup.loading import apply_overrides, load_config, parse_config
from smc_pin.setup.plants import build_plant
from smc_pin.setup.references import build_reference, check_reference, payload_from_reference
from smc_pin.setup.robot import build_models, build_robot, resolved_package_dirs, resolved_urdf
from smc_pin.setup.scenario import (
    _check_signals,
    build_faults,
    build_scenario,
)
from smc_pin.setup.schema import Config
from smc_pin.sim.faults import FaultInjector
from smc_pin.sim.plants import Plant, Scenario
from smc_pin.sim.references import Reference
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
    #: the faults injected on the plant side (``plant.faults``), None for none
    faults: FaultInjector | None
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
                          events=self.events, faults=self.faults)  # fmt: skip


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
    """The simulation's own settings (``sim``, ``sensor``, the measured velocity)."""
    sc = cfg.sim
    if sc.duration / sc.control_dt > 5e7:
        raise ConfigError(
            f"sim: duration / control_dt = {sc.duration / sc.control_dt:.3g} samples (at most 5e7)"
        )
    return LoopSettings(
        duration=sc.duration,
        control_dt=sc.control_dt,
        state_bound=sc.state_bound,
        measured_velocity=cfg.velocity.source == "measured",
        noise_std=_vector(cfg.sensor.noise_std, n, "sensor.noise_std"),
        quantization=_vector(cfg.sensor.quantization, n, "sensor.quantization"),
        delay=cfg.sensor.delay,
        seed=cfg.sensor.seed,
    )


def build_parts(cfg: Config, base_dir: Path, meshes: bool = True) -> tuple[Parts, Reference, Array]:
    """What the controller side and the plant are built from: the robot, its models, the
    scenario, the reference, the start (q0, dq0 checked) and the parameter bounds.
    ``meshes``: check that the URDF's mesh files exist (a replay of a log needs none)."""
    if cfg.robot.payload_frame is None:
        raise ConfigError(
            "robot.payload_frame: a run needs the frame its payload is attached to "
            "(`smc-pin robots NAME` suggests one)"
        )
    robot = build_robot(cfg, base_dir, meshes=meshes)
    n = robot.nv
    plant_model, controller_model = build_models(cfg, robot, base_dir)
    reference = build_reference(cfg, robot, base_dir)
    scenario = build_scenario(cfg, robot, payload_from_reference(cfg, reference))
    limit_warnings = check_reference(cfg, robot, robot, reference, scenario.payload_mass)
    q0 = reference.sample(np.zeros(1))[0][0] if cfg.plant.q0 is None else cfg.plant.q0
    q0 = _vector(q0, n, "plant.q0")
    dq0 = _vector(cfg.plant.dq0, n, "plant.dq0")
    check_start(cfg, robot, q0, dq0)
    _check_signals(cfg, scenario, reference)
    p0, p_min, p_max = parameter_bounds(cfg, scenario.disturbance_input.shape[1])
    parts = Parts(cfg, robot, plant_model, controller_model, scenario, q0, p0, p_min, p_max,
                  warnings=limit_warnings)  # fmt: skip
    return parts, reference, dq0


def build(cfg: Config, base_dir: Path) -> Setup:
    """Load the robot and build the controller side, the plant and the loop's settings."""
    parts, reference, dq0 = build_parts(cfg, base_dir)
    robot, q0 = parts.robot, parts.q0
    controller, warnings = build_observer_controller(parts, reference)
    plant, plant_warnings = build_plant(parts)
    settings = build_settings(cfg, robot.nv)
    resolved = cfg.to_dict()
    resolved["robot"]["urdf"] = resolved_urdf(cfg, base_dir)
    resolved["robot"]["package_dirs"] = resolved_package_dirs(cfg, base_dir)
    if cfg.reference is not None and cfg.reference.file is not None:  # rerunnable from anywhere
        resolved["reference"]["file"] = _resolve_path(cfg.reference.file, base_dir)
    q_hat0 = q0 if cfg.observer.q_hat0 is None else cfg.observer.q_hat0
    resolved["observer"]["q_hat0"] = np.asarray(q_hat0, dtype=float).tolist()
    resolved["plant"]["q0"] = q0.tolist()
    resolved["identifier"].update(p0=parts.p0, p_min=parts.p_min, p_max=parts.p_max)
    return Setup(
        config=cfg, robot=robot, controller_model=parts.model, scenario=parts.scenario,
        reference=reference, controller=controller, plant=plant,
        events=build_events(parts),
        faults=build_faults(cfg, robot),
        settings=settings, q0=q0, dq0=dq0, resolved=resolved,
        warnings=parts.warnings + warnings + plant_warnings + warmup_warnings(cfg),
        notes=list(robot.notes),
    )  # fmt: skip


def _read(path: str | Path | dict[str, Any], overrides: Sequence[str]) -> tuple[Config, Path]:
    """A config file, or a mapping (its paths resolve against the current folder)."""
    if isinstance(path, dict):
        return parse_config(apply_overrides(path, list(overrides)), "config"), Path.cwd()
    return load_config(path, list(overrides))


def load_setup(path: str | Path | dict[str, Any], overrides: Sequence[str] = ()) -> Setup:
    """:func:`build` from a config file, or from a mapping (paths resolve against the
    current folder)."""
    return build(*_read(path, overrides))


def observer_controller_from_config(
    path: str | Path | dict[str, Any], overrides: Sequence[str] = ()
) -> ObserverController:
    """The ObserverController of a config, as ``smc-pin run`` builds it, reset at the config's
    q0 (the plant's ``plant.q0``, or the reference at t = 0); with its payload-change detector
    on-line (a robot's loop has no log to scan). No plant is built."""
    parts, reference, _ = build_parts(*_read(path, overrides))
    controller, _ = build_observer_controller(parts, reference)
    controller.events = build_events(parts)
    controller.reset(parts.q0)
    return controller
