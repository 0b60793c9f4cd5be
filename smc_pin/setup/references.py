"""The reference of a config (``reference``): one builder per kind, and the check of any
reference against the robot's position, velocity and torque limits before the run."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from smc_pin.dynamics.interface import DynamicsModel
from smc_pin.dynamics.robot import RobotModel
from smc_pin.errors import ConfigError
from smc_pin.setup.common import _resolve_path, _vector
from smc_pin.setup.schema import Config
from smc_pin.setup.trajectory_files import read_trajectory
from smc_pin.sim.cartesian import CartesianReference, plan_cartesian
from smc_pin.sim.planning import LimitedWaypointReference
from smc_pin.sim.references import (
    REFERENCES,
    ExpressionReference,
    Reference,
    SinusoidReference,
    WaypointReference,
    check_limits,
)
from smc_pin.sim.signals import Signal
from smc_pin.sim.trajectory import SampledReference

Builder = Callable[[Config, RobotModel, Path], Reference]


def _joints(robot: RobotModel) -> str:
    return f"one per joint of {robot.name}: {', '.join(robot.joint_names)}"


def _expressions(cfg: Config, robot: RobotModel, base: Path) -> Reference:
    q = cfg.reference.q if cfg.reference is not None else None
    assert q is not None
    if len(q) != robot.nv:
        raise ConfigError(f"reference.q: expected {robot.nv} signals ({_joints(robot)}), "
                          f"got {len(q)}")  # fmt: skip
    return ExpressionReference([Signal(s) for s in q])


def _sinusoid(cfg: Config, robot: RobotModel, base: Path) -> Reference:
    s = cfg.reference.sinusoid if cfg.reference is not None else None
    assert s is not None
    keys = ("offset", "amplitude", "frequency", "phase")
    return SinusoidReference(**{k: _vector(getattr(s, k), robot.nv, f"reference.sinusoid.{k}")
                                for k in keys})  # fmt: skip


def _waypoints(cfg: Config, robot: RobotModel, base: Path) -> Reference:
    w = cfg.reference.waypoints if cfg.reference is not None else None
    assert w is not None
    n = robot.nv
    bad = [i for i, q in enumerate(w.q) if len(q) != n]
    if bad:
        raise ConfigError(f"reference.waypoints.q[{bad[0]}]: expected {n} values "
                          f"({_joints(robot)}), got {len(w.q[bad[0]])}")  # fmt: skip
    q = np.asarray(w.q, dtype=np.float64)
    low, high = robot.position_lower, robot.position_upper
    outside = (q < low) | (q > high)
    if outside.any():
        i, j = (int(x) for x in np.argwhere(outside)[0])
        raise ConfigError(
            f"reference.waypoints.q[{i}]: joint {robot.joint_names[j]!r} at {q[i, j]:.4g} rad is "
            f"outside its limits [{low[j]:.4g}, {high[j]:.4g}]"
        )
    try:
        if w.t is not None:
            if len(w.t) != len(w.q):
                raise ValueError(f"waypoints: {len(w.t)} times for {len(w.q)} waypoints")
            return WaypointReference(w.t, w.q, repeat=w.repeat)
        assert w.max_velocity is not None and w.max_acceleration is not None
        return LimitedWaypointReference(
            w.q, _vector(w.max_velocity, n, "reference.waypoints.max_velocity"),
            _vector(w.max_acceleration, n, "reference.waypoints.max_acceleration"),
            None if w.max_jerk is None else _vector(w.max_jerk, n, "reference.waypoints.max_jerk"),
            w.velocities,
        )  # fmt: skip
    except ValueError as exc:
        raise ConfigError(f"reference.{exc}") from None


def _cartesian(cfg: Config, robot: RobotModel, base: Path) -> Reference:
    c = cfg.reference.cartesian if cfg.reference is not None else None
    assert c is not None
    start = c.start if c.start is not None else cfg.plant.q0
    if start is None:
        raise ConfigError("reference.cartesian.start: the joint configuration the path starts "
                          "from (or plant.q0)")  # fmt: skip
    q0 = _vector(start, robot.nv, "reference.cartesian.start")
    for key in ("orientations", "dwell", "payload"):
        given = getattr(c, key)
        if given is not None and len(given) != len(c.points):
            raise ConfigError(f"reference.cartesian.{key}: {len(given)} values for "
                              f"{len(c.points)} points")  # fmt: skip
    try:
        return plan_cartesian(robot, q0, c.frame, c.points, c.max_velocity, c.max_acceleration,
                              c.orientations, rate=c.rate, dwell=c.dwell)  # fmt: skip
    except ValueError as exc:
        raise ConfigError(f"reference.{exc}") from None


def _file(cfg: Config, robot: RobotModel, base: Path) -> Reference:
    f = cfg.reference.file if cfg.reference is not None else None
    assert f is not None
    t, q, dq, ddq = read_trajectory(Path(_resolve_path(f, base)), robot.joint_names)
    return SampledReference(t, q, dq, ddq)


#: how each kind of reference is built, by its key in ``reference`` (the names of
#: :data:`~smc_pin.sim.references.REFERENCES`)
REFERENCE_BUILDERS: dict[str, Builder] = {
    "q": _expressions, "sinusoid": _sinusoid, "waypoints": _waypoints, "cartesian": _cartesian,
    "file": _file,
}  # fmt: skip


def build_reference(cfg: Config, robot: RobotModel, base_dir: Path = Path(".")) -> Reference:
    """The reference of ``cfg`` for ``robot`` (not checked against the limits yet: see
    :func:`check_reference`)."""
    rc = cfg.reference
    if rc is None:
        raise ConfigError(
            "reference: a run needs one (q, sinusoid, waypoints, cartesian or file); only "
            "`smc-pin calibrate --from-log` and `smc-pin identify` work without"
        )
    kind = next(k for k in REFERENCES.names() if getattr(rc, k, None) is not None)
    return REFERENCE_BUILDERS[kind](cfg, robot, base_dir)


def payload_from_reference(cfg: Config, reference: Reference) -> str | None:
    """The payload schedule a Cartesian path sets (``reference.cartesian.payload``), or None."""
    c = cfg.reference.cartesian if cfg.reference is not None else None
    if c is None or c.payload is None or not isinstance(reference, CartesianReference):
        return None
    return reference.payload_signal(c.payload)


def check_reference(
    cfg: Config, robot: RobotModel, model: DynamicsModel, reference: Reference,
    payload: Callable[[np.ndarray], np.ndarray],
) -> list[str]:  # fmt: skip
    """The reference against the URDF's position and velocity limits and, by RNEA on
    ``model`` with the payload ``payload(t)``, its torque limits, over the run: an error, or
    (``reference.on_limit: warn``) the warnings."""
    rc = cfg.reference
    if rc is None or not rc.check_limits:
        return []
    t = np.arange(0.0, cfg.sim.duration + 1e-12, min(cfg.sim.control_dt, 0.01))
    problems = []
    try:
        check_limits(reference, t, robot.position_lower, robot.position_upper,
                     robot.velocity_limit, robot.joint_names)  # fmt: skip
    except ValueError as exc:
        problems.append(str(exc))
    y, dy, ddy = reference.sample(t)
    m = np.broadcast_to(payload(t), t.shape)
    limit = robot.torque_limit
    friction = getattr(model, "friction", np.zeros(robot.nv))
    tau = np.array(
        [model.inverse_dynamics(y[k], dy[k], ddy[k], float(m[k])) for k in range(t.size)]
    )
    tau += friction * dy
    over = np.abs(tau) > limit
    if over.any():
        k, j = (int(x) for x in np.argwhere(over)[0])
        problems.append(
            f"the torque the reference needs on joint {robot.joint_names[j]!r} is "
            f"{tau[k, j]:.4g} N·m at t = {t[k]:.3f} s (with the payload {m[k]:.3g} kg), beyond "
            f"its limit {limit[j]:.4g} N·m by {abs(tau[k, j]) - limit[j]:.3g}"
        )
    if problems and rc.on_limit == "error":
        raise ConfigError(f"reference: {problems[0]} (set reference.on_limit: warn to run "
                          "anyway, or reference.check_limits: false)")  # fmt: skip
    return [f"reference: {p}" for p in problems]
