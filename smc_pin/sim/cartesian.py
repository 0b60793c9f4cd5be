"""Cartesian paths turned into joint trajectories before the run.

The tool frame moves on straight segments from where it starts (the joint start ``q0``) through
``points`` (m, world frame), each segment time-scaled rest to rest under ``max_velocity`` (m/s)
and ``max_acceleration`` (m/s²) by Ruckig (one degree of freedom: the distance along the
segment), the orientation turned from one given orientation to the next (roll, pitch, yaw in
rad, world frame) along the same fraction, or held at the start's. Differential inverse
kinematics with pink (a frame task, a posture task toward ``q0`` for the redundancy, the URDF's
position and velocity limits; QPs by daqp through qpsolvers) follows that motion at ``rate``
samples per second, several QP steps per sample until the frame is within ``TOLERANCE`` of its
target; a :class:`~smc_pin.sim.trajectory.SampledReference` (C² through the samples) is the
joint reference. A point the frame cannot reach, or a part of the path the limits cannot keep, is
an error that names the point.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from smc_pin.dynamics.interface import Array
from smc_pin.dynamics.robot import RobotModel, frame_id
from smc_pin.sim.trajectory import SampledReference

#: m: the frame within this of its target at every sample, or the path is refused
TOLERANCE = 1e-4
#: QP steps at most per sample
MAX_STEPS = 20
#: m per rad: how a turn counts against the speed on a segment that also turns
TURN_LENGTH = 0.1


class CartesianReference(SampledReference):
    """The joint reference of a Cartesian path, and when it is where: ``arrivals[i]`` (s) the
    frame reaches point i (``arrivals[0]``: the start, at 0), ``departures[i]`` it leaves it
    (after its dwell); ``targets`` the straight-line path at the IK's samples; ``error_max``
    the IK's largest distance from it (m)."""

    arrivals: Array
    departures: Array
    targets: Array
    error_max: float

    def payload_signal(self, masses: Sequence[float]) -> str:
        """The payload mass as an expression of t: ``masses[i]`` kg from the arrival at point
        i on (0 before the first point)."""
        terms, before = [], 0.0
        for tp, m in zip(self.arrivals[1:], masses, strict=True):
            if m != before:
                terms.append(f"({float(m) - before!r})*step(t - {float(tp)!r})")
            before = float(m)
        return " + ".join(terms) if terms else "0"


def rpy_matrix(rpy: Sequence[float]) -> Array:
    return np.asarray(pin.rpy.rpyToMatrix(*[float(x) for x in rpy]))


class StraightPath:
    """Straight segments between ``positions`` (the start first), each time-scaled rest to rest
    along its length under the limits (Ruckig on one degree of freedom; a turn counts
    ``TURN_LENGTH`` m per rad), the orientation turned along the same fraction; ``rests`` s at
    each point. ``arrivals[i]``, ``departures[i]``: when the frame reaches and leaves point i."""

    def __init__(self, positions: Array, rotations: list[Array], rests: Array,
                 max_velocity: float, max_acceleration: float) -> None:  # fmt: skip
        from ruckig import InputParameter, Result, Ruckig, Trajectory

        self.positions, self.rotations = positions, rotations
        otg = Ruckig(1)
        self.scalings: list[tuple[float, Trajectory]] = []
        arrivals, departures = [0.0], [0.0]
        for i in range(len(positions) - 1):
            turn = float(np.linalg.norm(pin.log3(rotations[i].T @ rotations[i + 1])))
            length = max(float(np.linalg.norm(positions[i + 1] - positions[i])),
                         TURN_LENGTH * turn)  # fmt: skip
            inp = InputParameter(1)
            inp.current_position, inp.target_position = [0.0], [length]
            inp.max_velocity, inp.max_acceleration = [max_velocity], [max_acceleration]
            inp.max_jerk = [np.inf]
            traj = Trajectory(1)
            if length > 0 and otg.calculate(inp, traj) not in (Result.Working, Result.Finished):
                raise ValueError(f"cartesian.points[{i}]: no time-scaling of the segment to it")
            self.scalings.append((length, traj))
            arrivals.append(departures[-1] + (float(traj.duration) if length > 0 else 0.0))
            departures.append(arrivals[-1] + float(rests[i]))
        self.arrivals, self.departures = np.array(arrivals), np.array(departures)

    def at(self, t: float) -> tuple[pin.SE3, int]:
        """The frame's target at ``t`` and the index of the point it is heading to."""
        # the segment toward point i runs from departures[i] to arrivals[i + 1]
        last = len(self.scalings) - 1
        i = min(max(int(np.searchsorted(self.departures, t, side="right")) - 1, 0), last)
        length, traj = self.scalings[i]
        local = min(max(t - self.departures[i], 0.0), float(traj.duration))
        s = float(traj.at_time(local)[0][0]) if length else 0.0
        f = s / length if length > 0 else 1.0
        a, b = self.positions[i], self.positions[i + 1]
        Ra, Rb = self.rotations[i], self.rotations[i + 1]
        return pin.SE3(Ra @ pin.exp3(f * pin.log3(Ra.T @ Rb)), a + f * (b - a)), i


# longer than ~60 lines: each argument checked with its own message, then the IK loop over the
# samples
def plan_cartesian(
    robot: RobotModel, q0: Array, frame: str, points: Sequence[Sequence[float]],
    max_velocity: float, max_acceleration: float,
    orientations: Sequence[Sequence[float]] | None = None, rate: float = 100.0,
    posture_cost: float = 1e-3, dwell: Sequence[float] | None = None,
) -> CartesianReference:  # fmt: skip
    """Plan the path (see the module's docstring); raises ValueError naming the point."""
    import pink
    from pink.tasks import FrameTask, PostureTask

    if not (max_velocity > 0 and max_acceleration > 0):
        raise ValueError("cartesian: max_velocity and max_acceleration must be > 0")
    model = robot.model
    if not model.existFrame(frame):
        raise ValueError(f"cartesian.frame: no frame {frame!r} in {robot.name}")
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 1:
        raise ValueError("cartesian.points: a list of [x, y, z] (m), at least one")
    data = model.createData()
    fid = frame_id(model, frame)
    pin.framesForwardKinematics(model, data, q0)
    start = data.oMf[fid].copy()
    positions = np.vstack([start.translation, pts])
    if orientations is None:
        rotations = [start.rotation] * len(positions)
    else:
        if len(orientations) != len(pts):
            raise ValueError(f"cartesian.orientations: {len(orientations)} for {len(pts)} points")
        rotations = [start.rotation, *(rpy_matrix(o) for o in orientations)]
    rests = np.zeros(len(pts)) if dwell is None else np.asarray(dwell, dtype=np.float64)
    if rests.shape != (len(pts),) or np.any(rests < 0):
        raise ValueError(f"cartesian.dwell: one time >= 0 per point ({len(pts)}), got {dwell}")
    path = StraightPath(positions, rotations, rests, max_velocity, max_acceleration)
    end = path.departures[-1]
    t = np.arange(0.0, end + 0.5 / rate, 1.0 / rate)
    t = np.unique(np.round(np.concatenate([t[t < end], path.arrivals, path.departures, [end]]), 12))
    # (every arrival and departure is a sample: the reference is on each point exactly)

    configuration = pink.Configuration(model, model.createData(), np.array(q0, dtype=float))
    task = FrameTask(frame, position_cost=1.0, orientation_cost=1.0)
    posture = PostureTask(cost=posture_cost)
    posture.set_target(np.array(q0, dtype=float))
    Q = np.empty((t.size, model.nq))
    targets = np.empty((t.size, 3))
    worst = 0.0
    dt = 1.0 / rate
    for k, tk in enumerate(t):
        goal, i = path.at(float(tk))
        task.set_target(goal)
        targets[k] = goal.translation
        for _ in range(MAX_STEPS):
            error = float(np.linalg.norm(configuration.get_transform_frame_to_world(frame)
                                         .translation - goal.translation))  # fmt: skip
            if error < 0.1 * TOLERANCE:
                break
            velocity = pink.solve_ik(configuration, [task, posture], dt, solver="daqp",
                                     safety_break=False)  # fmt: skip
            configuration.integrate_inplace(velocity, dt)
        error = float(np.linalg.norm(configuration.get_transform_frame_to_world(frame)
                                     .translation - goal.translation))  # fmt: skip
        if error > TOLERANCE:
            reached = configuration.get_transform_frame_to_world(frame).translation
            raise ValueError(
                f"cartesian.points[{i}] {pts[i].tolist()}: the frame {frame!r} stays "
                f"{1000 * error:.3g} mm from its path at t = {tk:.3f} s (at "
                f"{np.round(reached, 4).tolist()}): out of reach, or the joints' position or "
                "velocity limits cannot keep it (lower cartesian.max_velocity, or move the point)"
            )
        worst = max(worst, error)
        Q[k] = configuration.q
    reference = CartesianReference(t, Q)
    reference.arrivals, reference.departures = path.arrivals, path.departures
    reference.targets, reference.error_max = targets, worst
    return reference
