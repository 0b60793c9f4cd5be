"""What the plant is told and the controller must follow: the scenario m_p(t), d(t), B_d and the
reference y_r(t), each checked over the run's horizon before anything runs."""

from __future__ import annotations

import numpy as np

from smc_pin.control.gains import disturbance_map
from smc_pin.dynamics.robot import RobotModel
from smc_pin.errors import ConfigError, suggest
from smc_pin.setup.common import _guard
from smc_pin.setup.schema import (
    ActuatorFaultConfig,
    CollisionFaultConfig,
    Config,
)
from smc_pin.sim.faults import ActuatorFault, CollisionFault, Fault, FaultInjector, SensorFault
from smc_pin.sim.plants import Scenario
from smc_pin.sim.references import Reference
from smc_pin.sim.signals import Signal


def build_scenario(cfg: Config, robot: RobotModel, payload: str | None = None) -> Scenario:
    """m_p(t), d(t) and B_d (``plant.payload_mass``, or ``payload`` when the reference sets
    it, e.g. a Cartesian pick-and-place; ``plant.disturbance[_input]``)."""
    n, k = robot.nv, len(cfg.plant.disturbance)
    b_d = _guard("plant", lambda: disturbance_map(cfg.plant.disturbance_input, n, k))
    if 1 + k > n:
        raise ConfigError(
            f"plant.disturbance: {k} channel(s) make n_p = {1 + k} unknowns for {n} equations "
            f"({robot.name} has {n} joints): Φ^T Φ would be singular. Use at most {n - 1}."
        )
    return Scenario(
        payload_mass=Signal(cfg.plant.payload_mass if payload is None else payload),
        disturbance=[Signal(s) for s in cfg.plant.disturbance],
        disturbance_input=b_d,
    )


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


def build_faults(cfg: Config, robot: RobotModel) -> FaultInjector | None:
    """The injected faults (``plant.faults``), their joints and frames checked; None for none."""
    if not cfg.plant.faults:
        return None
    names = robot.joint_names
    faults: list[Fault] = []
    for i, fc in enumerate(cfg.plant.faults):
        key = f"plant.faults[{i}]"
        if fc.t >= cfg.sim.duration:
            raise ConfigError(
                f"{key}.t: {fc.t:g} s is not before sim.duration = {cfg.sim.duration:g} s"
            )
        if isinstance(fc, CollisionFaultConfig):
            if not robot.model.existFrame(fc.frame):
                raise ConfigError(
                    f"{key}.frame: robot {robot.name!r} has no frame {fc.frame!r}."
                    f"{suggest(fc.frame, robot.frame_names)}"
                )
            px, py, pz = fc.point
            force = fc.peak_force()
            faults.append(CollisionFault(fc.t, fc.duration, fc.frame, force, (px, py, pz)))
            continue
        if fc.joint not in names:
            raise ConfigError(
                f"{key}.joint: robot {robot.name!r} has no joint {fc.joint!r} (joints: "
                f"{', '.join(names)}).{suggest(fc.joint, names)}"
            )
        j = names.index(fc.joint)
        if isinstance(fc, ActuatorFaultConfig):
            faults.append(ActuatorFault(fc.t, j, fc.gain, fc.bias, fc.locked, fc.duration))
        else:
            faults.append(SensorFault(fc.t, j, fc.mode, fc.value, fc.duration))
    return FaultInjector(faults, robot)
