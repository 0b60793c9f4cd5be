"""The ``reference`` section: the kinds of motion a run follows (see
:mod:`smc_pin.setup.schema`)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from smc_pin.setup.schema_types import Gain, PositiveGain, SignalText, _Section


class SinusoidConfig(_Section):
    """``offset + amplitude sin(2π frequency t + phase)``; each a scalar or one per joint."""

    offset: Gain = 0.0
    """rad, the centre of each joint's motion."""
    amplitude: Gain
    """rad, the amplitude of each joint's motion."""
    frequency: PositiveGain
    """Hz, the frequency of each joint's motion."""
    phase: Gain = 0.0
    """rad, the phase of each joint's motion."""


class WaypointsConfig(_Section):
    """Joint waypoints, in one of two forms: ``t`` (each waypoint reached at its time,
    rest-to-rest minimum-jerk segments), or limits (``max_velocity``, ``max_acceleration``,
    optionally ``max_jerk``: time-optimal jerk-limited segments planned by Ruckig, the first
    waypoint the start)."""

    t: list[float] | None = Field(None, min_length=2)
    """s, the time each waypoint is reached, strictly increasing (the times form)."""
    q: list[list[float]] = Field(min_length=2)
    """rad, the waypoints, one value per joint each."""
    repeat: bool = False
    """Cycle through the waypoints back to the first."""
    max_velocity: PositiveGain | None = None
    """rad/s, one per joint or one for all (the limits form)."""
    max_acceleration: PositiveGain | None = None
    """rad/s², one per joint or one for all (the limits form)."""
    max_jerk: PositiveGain | None = None
    """rad/s³, one per joint or one for all; null: no jerk limit."""
    velocities: list[list[float]] | None = None
    """rad/s, the velocity at each waypoint (the limits form; default: at rest on each)."""

    @model_validator(mode="after")
    def _one_form(self) -> WaypointsConfig:
        limits = [k for k in ("max_velocity", "max_acceleration", "max_jerk", "velocities")
                  if getattr(self, k) is not None]  # fmt: skip
        if self.t is None and not {"max_velocity", "max_acceleration"} <= set(limits):
            raise ValueError(
                "give t (the time of each waypoint) or max_velocity and max_acceleration "
                "(time-optimal under those limits)"
            )
        if self.t is not None and limits:
            raise ValueError(f"t and {', '.join(limits)}: give the times or the limits, not both")
        return self


class CartesianConfig(_Section):
    """A tool path: straight segments through ``points``, time-scaled under the limits, turned
    into a joint trajectory before the run by differential inverse kinematics (pink)."""

    frame: str
    """The frame that follows the path (``robot.payload_frame`` is a natural choice)."""
    start: list[float] | None = None
    """rad, the joint configuration the path starts from (default: ``plant.q0``)."""
    points: list[list[float]] = Field(min_length=1)
    """m, [x, y, z] in the world frame, in order; the path starts where the frame is."""
    orientations: list[list[float]] | None = None
    """rad, [roll, pitch, yaw] in the world frame, one per point; null: the start's held."""
    max_velocity: float = Field(gt=0)
    """m/s along each segment."""
    max_acceleration: float = Field(gt=0)
    """m/s² along each segment."""
    dwell: list[float] | None = None
    """s at rest on each point (a grasp, a release), one per point."""
    payload: list[float] | None = None
    """kg carried from each point on (one per point: the payload attaches at a grasp and leaves
    at a place); replaces ``plant.payload_mass``."""
    rate: float = Field(100.0, gt=0, le=10000)
    """Hz, the inverse kinematics' samples (a C² spline between them)."""


class ReferenceConfig(_Section):
    q: list[SignalText] | None = Field(None, min_length=1)
    """One expression of t per joint (rad); its derivatives are symbolic."""
    sinusoid: SinusoidConfig | None = None
    waypoints: WaypointsConfig | None = None
    cartesian: CartesianConfig | None = None
    file: str | None = None
    """A trajectory file: a CSV with t, q_<joint>... (optionally dq_<joint>, ddq_<joint>), or a
    run's log.npz (its reference); relative to the config."""
    check_limits: bool = True
    """Check the reference against the URDF's position, velocity and torque limits (the torque
    by RNEA on the model with its payload)."""
    on_limit: Literal["error", "warn"] = "error"
    """What a reference outside the limits is: an error, or a warning and the run goes on."""

    @model_validator(mode="after")
    def _exactly_one(self) -> ReferenceConfig:
        kinds = ("q", "sinusoid", "waypoints", "cartesian", "file")
        given = [k for k in kinds if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(
                "give exactly one of q (expressions), sinusoid, waypoints, cartesian, file"
                + (f"; got {', '.join(given)}" if given else "")
            )
        return self
