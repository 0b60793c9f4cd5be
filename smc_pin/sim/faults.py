"""Faults injected on the plant side: what the simulated arm, its actuators and its sensors do
that the controller is not told.

- :class:`CollisionFault`: a force (N, world frame) at a frame's origin or at a point in it, a
  half-sine over ``duration``; it acts on the joints as Jᵀ F (J the point's linear Jacobian);
- :class:`ActuatorFault`: from ``t`` (for ``duration``, or for good) joint ``joint`` delivers
  ``gain`` times its command plus ``bias`` (N·m), or is ``locked`` (its brake holds it where it is:
  a constraint on that joint alone, the plant's ``hold_joints``: the brake's torque keeps it
  still, and an impulse on it stops it when caught moving);
- :class:`SensorFault`: joint ``joint``'s measurement is ``nan``, ``freeze`` (held at its value at
  ``t``) or ``offset`` (plus ``value`` rad), for ``duration`` or for good.

:class:`FaultInjector` applies them in the simulated loop: :meth:`~FaultInjector.measure` on the
measurement, :meth:`~FaultInjector.actuate` on the torque, and gives the true external joint
torque (the collision's Jᵀ F, logged as ``tau_ext``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from smc_pin.dynamics.interface import Array
from smc_pin.dynamics.robot import RobotModel, frame_id


@dataclass(frozen=True)
class CollisionFault:
    t: float
    duration: float
    frame: str
    force: tuple[float, float, float]
    point: tuple[float, float, float] = (0.0, 0.0, 0.0)
    kind: str = "collision"

    def active(self, t: float) -> bool:
        return self.t <= t < self.t + self.duration

    def scale(self, t: float) -> float:
        """The half-sine's value at ``t`` (0 outside the contact)."""
        return math.sin(math.pi * (t - self.t) / self.duration) if self.active(t) else 0.0


@dataclass(frozen=True)
class ActuatorFault:
    t: float
    joint: int
    gain: float = 1.0
    bias: float = 0.0
    locked: bool = False
    duration: float | None = None
    kind: str = "actuator"

    def active(self, t: float) -> bool:
        return self.t <= t and (self.duration is None or t < self.t + self.duration)


@dataclass(frozen=True)
class SensorFault:
    t: float
    joint: int
    mode: str = "nan"
    value: float = 0.0
    duration: float | None = None
    kind: str = "sensor"

    def active(self, t: float) -> bool:
        return self.t <= t and (self.duration is None or t < self.t + self.duration)


Fault = CollisionFault | ActuatorFault | SensorFault
SENSOR_MODES = ("nan", "freeze", "offset")


class FaultInjector:
    """The faults of a run, applied sample by sample (each a pure function of t and the state,
    apart from a frozen sensor's held value).

    Args:
        faults: the faults, any order.
        robot: the robot (its kinematics give a collision's Jacobian; its joint order is the
            faults' joint indices).
    """

    def __init__(self, faults: Sequence[Fault], robot: RobotModel) -> None:
        self.faults = list(faults)
        self.robot = robot
        self.n = robot.nv
        for f in self.faults:
            if isinstance(f, SensorFault) and f.mode not in SENSOR_MODES:
                raise ValueError(f"sensor fault mode {f.mode!r}: allowed {', '.join(SENSOR_MODES)}")
            if isinstance(f, CollisionFault) and not f.duration > 0:
                raise ValueError("collision duration must be positive")
            if isinstance(f, CollisionFault) and not robot.model.existFrame(f.frame):
                raise ValueError(f"collision frame {f.frame!r}: the robot has no such frame")
        self._model = pin.Model(robot.model)  # kinematics only: a copy, its inertias untouched
        self._data = self._model.createData()
        self.reset()
        self.collisions = [f for f in self.faults if isinstance(f, CollisionFault)]
        self.actuators = [f for f in self.faults if isinstance(f, ActuatorFault)]
        self.sensors = [f for f in self.faults if isinstance(f, SensorFault)]

    def link_joints(self) -> dict[str, str]:
        """Each collision frame's link joint: the frame's parent joint, by name (a frame on a
        link fixed to the base has none)."""
        model = self.robot.model
        out = {}
        for f in self.collisions:
            parent = model.frames[frame_id(model, f.frame)].parentJoint
            if parent > 0:
                out[f.frame] = model.names[parent]
        return out

    def reset(self) -> None:
        self._frozen: dict[int, float] = {}
        self._locks: dict[int, float] = {}

    def external_torque(self, t: float, q: Array) -> Array:
        """The collisions' joint torque Jᵀ F at the state q (N·m)."""
        tau = np.zeros(self.n)
        active = [f for f in self.collisions if f.active(t)]
        if not active:
            return tau
        model, data = self._model, self._data
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        for f in active:
            fid = frame_id(model, f.frame)
            J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            force = f.scale(t) * np.asarray(f.force, dtype=np.float64)
            arm = data.oMf[fid].rotation @ np.asarray(f.point, dtype=np.float64)
            # the point's linear Jacobian is J_lin − [arm]× J_ang:
            # Jᵀ F = J_linᵀ F + J_angᵀ (arm × F)
            tau += J[:3].T @ force + J[3:].T @ np.cross(arm, force)
        return tau

    def actuate(self, t: float, u: Array, q: Array) -> tuple[Array, Array]:
        """(the torque the plant receives, the true external joint torque) for the command u."""
        applied = np.array(u, dtype=np.float64)
        for f in self.actuators:
            if f.active(t):
                applied[f.joint] = 0.0 if f.locked else f.gain * applied[f.joint] + f.bias
        tau_ext = self.external_torque(t, q)
        return applied + tau_ext, tau_ext

    def locked(self, t: float, q: Array) -> dict[int, float]:
        """The joints whose brake holds them now, and where (the position at the lock)."""
        held = {f.joint for f in self.actuators if f.locked and f.active(t)}
        for joint in [j for j in self._locks if j not in held]:  # released: forgotten
            del self._locks[joint]
        return {j: self._locks.setdefault(j, float(q[j])) for j in sorted(held)}

    def measure(self, t: float, q: Array) -> Array:
        """The measurement of the true (or noisy) ``q`` under the sensor faults."""
        if not self.sensors:
            return q
        out = np.array(q, dtype=np.float64)
        frozen = {f.joint for f in self.sensors if f.mode == "freeze" and f.active(t)}
        for joint in [j for j in self._frozen if j not in frozen]:  # thawed: forgotten
            del self._frozen[joint]
        for f in self.sensors:
            if not f.active(t):
                continue
            if f.mode == "nan":
                out[f.joint] = np.nan
            elif f.mode == "offset":
                out[f.joint] += f.value
            else:  # freeze: the value at the fault's start, held
                out[f.joint] = self._frozen.setdefault(f.joint, float(q[f.joint]))
        return out


#: s after an injected fault ends within which a detection still counts as its own
MATCH_WINDOW = 0.5
#: s after a fault's onset within which a detection of another kind on another joint is still
#: its own, found misclassified and misisolated (an actuator's loss whose response crossed
#: first on a distal joint, as a collision), when nothing closer matched it
ANY_JOINT_WINDOW = 0.2
#: the detection kinds of a fault (a payload change is the identifier's: never a fault's match)
FAULT_KINDS = ("collision", "actuator", "sensor")


def _end(f: Fault, t_end: float) -> float:
    duration = getattr(f, "duration", None)
    return t_end if duration is None else f.t + duration


def _spans(injected: Sequence[Fault], t_end: float) -> list[float]:
    """Until when a detection may be each fault's: ``MATCH_WINDOW`` s after its end, a
    collision's not past the next collision's onset (a detection then is the new contact's,
    not the last one's tail) unless they overlap."""
    out = []
    for k, f in enumerate(injected):
        until = _end(f, t_end) + MATCH_WINDOW
        if isinstance(f, CollisionFault):
            later = [g.t for g in injected[k + 1 :] if isinstance(g, CollisionFault) and g.t > f.t]
            if later:
                until = min(until, max(min(later), _end(f, t_end)))
        out.append(until)
    return out


def fault_report(
    faults: FaultInjector | None, detections: Sequence[Any], log: dict[str, Array],
    joint_names: Sequence[str], thresholds: Sequence[float] | None = None,
    schedule: Sequence[tuple[float, Sequence[float]]] = (),
) -> dict[str, Any]:  # fmt: skip
    """``summary.json``'s ``faults``: one event per injected fault, with the detection that
    matches it (``_matches``: the first in its window of its kind, else of another fault's
    kind on its joint, detected and misclassified; ``detected_*`` null when missed), and
    ``false_alarms``: the detections of kind collision, actuator or sensor that match no
    injected fault (payload detections are the identifier's: ``payload_events``), less the
    tails the detector found of an earlier push (``details["tail_of"]``: counted once).

    A collision's ``joint`` is the joint of the link it acts on (its frame's parent joint: the
    most distal joint it can load), its ``magnitude`` the peak of its true external torque
    over the joints (N·m), to compare with the detection's (the residual's peak over the
    joints, through its lag), and its ``loaded_joint`` the most distal joint whose true
    external torque exceeds that joint's detection threshold (10% of the peak without
    thresholds): what a residual can isolate (a force along a joint's axis loads it with
    nothing); an actuator's magnitude is its gain (with a ``bias``, N·m, its ``bias_estimate``
    when matched); a sensor's the number of samples it spoils
    (``mode: nan``) or its offset (rad); ``after_end: true`` when due after the run ended.
    ``schedule``: (from when, thresholds) pairs in time order, when the thresholds changed over
    the run (learnt again): a collision is judged against those in force at its onset (the
    first pair's before it), ``thresholds`` when there is none.
    """
    t = log["t"]
    t_end = float(t[-1]) + (float(t[1] - t[0]) if len(t) > 1 else 0.0) if len(t) else 0.0
    link_joint = faults.link_joints() if faults is not None else {}
    events = []
    injected = sorted(faults.faults if faults is not None else [], key=lambda f: f.t)
    matches, used = _matches(injected, detections, t_end)
    for k, f in enumerate(injected):
        if isinstance(f, CollisionFault):
            level = _in_force(schedule, f.t) if schedule else thresholds
            truth = _collision_truth(f, log, joint_names, link_joint, level)
        else:
            truth = _truth(f, log, joint_names, t_end)
        event: dict[str, Any] = {"t": f.t, "kind": f.kind, **truth}
        event.update({"after_end": True} if f.t >= t_end else {})  # (not injected: not missed)
        match = matches[k]
        if match is None:
            event.update(detected_t=None, detected_kind=None, detected_joint=None,
                         magnitude_estimate=None, delay=None, classified_t=None)  # fmt: skip
        else:
            d = detections[match]
            event.update(detected_t=d.t, detected_kind=d.kind, detected_joint=d.joint_name,
                         magnitude_estimate=d.magnitude, delay=d.t - f.t,
                         classified_t=d.classified_t,
                         **_bias_estimate(event, d))  # fmt: skip
            if d.kind == "sensor":  # what the magnitude is: bad samples, or rad
                event["detected_mode"] = d.details.get("mode")
        events.append(event)
    false = [d.as_dict() for i, d in enumerate(detections)
             if i not in used and d.kind in FAULT_KINDS and "tail_of" not in d.details]  # fmt: skip
    return {
        "events": events,
        "false_alarms": len(false),
        "false_alarm_detections": false,
        "detections": [d.as_dict() for d in detections],
    }


def _in_force(schedule: Sequence[tuple[float, Sequence[float]]], t: float) -> Sequence[float]:
    """The thresholds of ``schedule`` in force at ``t``: the last pair from at or before it,
    else the first."""
    level = schedule[0][1]
    for since, thresholds in schedule:
        if since > t:
            break
        level = thresholds
    return level


def _collision_truth(
    f: CollisionFault, log: dict[str, Array], joint_names: Sequence[str],
    link_joint: dict[str, str], thresholds: Sequence[float] | None,
) -> dict[str, Any]:  # fmt: skip
    """A collision's link joint, the peak of its true external torque over the joints and its
    loaded joint (the most distal one whose peak reaches its threshold, or 10% of the peak)."""
    t, tau = log["t"], log.get("tau_ext")
    joint = link_joint.get(f.frame)
    if tau is None or not len(t):
        return {"joint": joint, "magnitude": None, "loaded_joint": None}
    window = (t >= f.t) & (t < f.t + f.duration)
    if not window.any():
        return {"joint": joint, "magnitude": 0.0, "loaded_joint": None}
    peak = np.abs(tau[window]).max(axis=0)
    level = np.asarray(thresholds) if thresholds is not None else 0.1 * peak.max()
    loaded = np.flatnonzero(peak >= level) if peak.max() > 0 else np.zeros(0, dtype=int)
    return {
        "joint": joint, "magnitude": float(peak.max()),
        "loaded_joint": joint_names[int(loaded[-1])] if loaded.size else None,
    }  # fmt: skip


def _matches(
    injected: Sequence[Fault], detections: Sequence[Any], t_end: float
) -> tuple[dict[int, int | None], set[int]]:
    """Each injected fault's detection (by their indices), and the detections so used, the
    first from the fault's start to ``MATCH_WINDOW`` s after its end (a collision's not past
    the next collision's onset, :func:`_spans`): of the fault's own kind on its own joint
    first (two actuators failing at once each take their own), then of its kind on any joint
    (isolated elsewhere), then, for the faults left, of another fault's kind on its joint (any
    joint for a collision: detected, misclassified, ``detected_kind`` says as what; not a
    false alarm), then of another fault's kind on any joint within ``ANY_JOINT_WINDOW`` of
    its onset."""
    matches: dict[int, int | None] = {}
    used: set[int] = set()
    spans = _spans(injected, t_end)
    for rule in ("own", "kind", "joint", "any"):
        for k, f in enumerate(injected):
            if matches.get(k) is None:
                found = matches[k] = _match(f, detections, used, spans[k], rule)
                if found is not None:
                    used.add(found)
    # a sensor fault's further detections on its joint within its span are its own (an
    # offset's step back at its end, the value's return after a freeze or a jump), no alarms
    for k, f in enumerate(injected):
        if isinstance(f, SensorFault) and matches.get(k) is not None:
            used.update(
                i for i, d in enumerate(detections)
                if d.kind == "sensor" and d.joint == f.joint and f.t <= d.t <= spans[k]
            )  # fmt: skip
    return matches, used


def _match(
    f: Fault, detections: Sequence[Any], used: set[int], until: float, rule: str = "own"
) -> int | None:
    """The first detection not ``used`` from ``f``'s start to ``until`` (its index), or None:
    of ``f``'s kind on ``f``'s joint (``own``; any joint for a collision, whose link loads
    several), of ``f``'s kind on any joint (``kind``), or of another fault's
    kind on ``f``'s joint (``joint``; any joint for a collision), or on any joint within
    ``ANY_JOINT_WINDOW`` of ``f``'s onset (``any``)."""
    joint = getattr(f, "joint", None)
    if rule == "any":
        until, joint = min(until, f.t + ANY_JOINT_WINDOW), None
    for i, d in enumerate(detections):
        if i in used or not f.t <= d.t <= until:
            continue
        on_joint = joint is None or d.joint == joint
        if rule in ("joint", "any"):
            if d.kind in FAULT_KINDS and on_joint:
                return i
        elif d.kind == f.kind and (on_joint or rule == "kind"):
            return i
    return None


def _bias_estimate(event: dict[str, Any], d: Any) -> dict[str, Any]:
    """An injected bias's estimate (its detection's ``details["bias"]``), when it has one."""
    return {"bias_estimate": d.details.get("bias")} if "bias" in event else {}


def _truth(
    f: Fault, log: dict[str, Array], joint_names: Sequence[str], t_end: float
) -> dict[str, Any]:
    """An actuator's or a sensor's joint (by name) and magnitude."""
    if isinstance(f, ActuatorFault):
        truth: dict[str, Any] = {
            "joint": joint_names[f.joint], "magnitude": 0.0 if f.locked else f.gain,
        }  # fmt: skip
        if f.bias and not f.locked:
            truth["bias"] = f.bias  # N·m, matched with the detection's details["bias"]
        return truth
    assert isinstance(f, SensorFault)
    if f.mode == "offset":
        return {"joint": joint_names[f.joint], "magnitude": f.value}
    t = log["t"]
    period = float(t[1] - t[0]) if len(t) > 1 else 1.0
    samples = (min(_end(f, t_end), t_end) - f.t) / period
    return {"joint": joint_names[f.joint], "magnitude": float(round(samples))}
