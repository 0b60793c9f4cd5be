"""MuJoCo as an independent plant: the robot's URDF compiled by another physics engine.

The same URDF the model loads (continuous joints read as unbounded revolute ones, locked joints
made fixed) is compiled by MuJoCo's URDF importer, with its visual and collision geometry
dropped and static bodies kept (``fusestatic="false"``: fusing mis-rotates child inertias). A
payload body is welded to the body of the payload frame's joint, at the payload's COM with its
rotational inertia; its mass and inertia follow m_p(t). The disturbance is applied as
generalized forces B_d d(t) and the torque through ``qfrc_applied``, both held over each MuJoCo
step (m_p and d at the step's midpoint: MuJoCo's RK4 cannot change an applied force between its
stages); ``timestep`` defaults to the control period / substeps.

What the controller's model does not have, and a real arm does, is set here: ``armature`` (rotor
inertia reflected through the gearbox, kg·m²), ``frictionloss`` (dry friction, N·m, solved by
MuJoCo's constraint solver; default: the URDF's ``friction`` attribute) and the joint limits as
constraints. Viscous friction is the model's F (the URDF's ``damping`` unless overridden).

Derived quantities the constraint solver scales with (``mj_setConst``) are computed once, with
the payload at m_p(t0); the dynamics use the current m_p at every step.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pinocchio as pin

from smc_pin.dynamics.interface import Array
from smc_pin.dynamics.robot import RobotModel
from smc_pin.sim.plants.base import Plant, Scenario, StageSignals

INTEGRATORS = {
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
}
PAYLOAD_BODY = "smc_pin_payload"
#: the name prefix of each joint's brake: an equality constraint holding the joint where it is,
#: inactive until a lock engages it (``hold_joints``)
BRAKE = "smc_pin_brake_"
#: s, the time constant of a brake's constraint (MuJoCo's ``solref``; at least two steps)
BRAKE_TIME = 0.002


def mujoco_urdf(robot: RobotModel) -> str:
    """The robot's URDF as MuJoCo's importer should read it: no geometry, static bodies kept,
    inertias as given, the robot's locked joints fixed (they are in its prepared URDF)."""
    root = ET.fromstring(robot._prepared_xml)
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                link.remove(element)
    for old in root.findall("mujoco"):
        root.remove(old)
    extension = ET.Element("mujoco")
    ET.SubElement(
        extension, "compiler", discardvisual="true", fusestatic="false", balanceinertia="false"
    )
    root.insert(0, extension)
    return ET.tostring(root, encoding="unicode")


def compile_robot(robot: RobotModel) -> tuple[mujoco.MjModel, int]:
    """The compiled MuJoCo model and the id of its payload body (-1 without a payload frame).

    The payload body is compiled with 1 kg; :class:`MuJoCoPlant` scales it to m_p(t).
    """
    try:
        spec = mujoco.MjSpec.from_string(mujoco_urdf(robot))
    except ValueError as exc:
        raise ValueError(f"MuJoCo cannot read the URDF of {robot.name!r}: {exc}") from None
    if robot.has_payload:
        joint = robot.model.names[robot._payload_joint]
        unit = pin.Inertia.FromDynamicParameters(robot._unit_params)
        inertia = np.array(unit.inertia)
        shape = (
            {"fullinertia": [inertia[0, 0], inertia[1, 1], inertia[2, 2],
                             inertia[0, 1], inertia[0, 2], inertia[1, 2]]}
            if np.any(inertia != 0.0)
            else {"inertia": [0.0, 0.0, 0.0]}
        )  # fmt: skip
        spec.joint(joint).parent.add_body(
            name=PAYLOAD_BODY, ipos=np.array(unit.lever), mass=1.0, explicitinertial=True, **shape
        )
    for joint in spec.joints:  # a brake per joint, off: a locked actuator engages its own
        spec.add_equality(name=BRAKE + joint.name, type=mujoco.mjtEq.mjEQ_JOINT,
                          name1=joint.name, active=False)  # fmt: skip
    try:
        model = spec.compile()
    except ValueError as exc:
        raise ValueError(f"MuJoCo cannot compile the URDF of {robot.name!r}: {exc}") from None
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, PAYLOAD_BODY)
    return model, int(body)


def _per_joint(value: float | Array | list[float], n: int, key: str) -> Array:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f"{key}: expected a value >= 0 or {n} of them (one per joint)")
    return arr


class MuJoCoPlant(Plant):
    """A robot compiled by MuJoCo from its URDF, with its own armature, dry friction and limits.

    Args:
        robot: the loaded robot (its URDF, locked joints, payload frame and viscous friction).
        scenario: the true m_p(t) and B_d d(t).
        period: the control period T over which a torque is held.
        substeps: MuJoCo steps per period when ``timestep`` is not given.
        integrator: ``rk4`` | ``implicitfast`` | ``euler``.
        timestep: MuJoCo's step (s); it must divide the period.
        armature, frictionloss, damping: per joint or one for all; frictionloss None: the
            URDF's dry friction; damping (N·m·s/rad, viscous) None: the robot's ``friction``.
        joint_limits: MuJoCo's limit constraints on (True) or off.
    """

    def __init__(
        self,
        robot: RobotModel,
        scenario: Scenario,
        *,
        period: float,
        substeps: int = 1,
        integrator: str = "rk4",
        timestep: float | None = None,
        armature: float | Array | list[float] = 0.0,
        frictionloss: float | Array | list[float] | None = None,
        joint_limits: bool = True,
        damping: float | Array | list[float] | None = None,
    ) -> None:
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator {integrator!r}: allowed {', '.join(INTEGRATORS)}")
        model, self._payload_body = compile_robot(robot)
        names = [model.joint(i).name for i in range(model.njnt)]
        if sorted(names) != sorted(robot.joint_names):
            raise ValueError(
                f"MuJoCo's joints of {robot.name!r} ({', '.join(names)}) are not the model's "
                f"({', '.join(robot.joint_names)})"
            )
        self.nv = robot.nv
        self.joint_names = list(robot.joint_names)
        self.torque_limit = robot.torque_limit.copy()
        self.scenario = scenario
        self.period = float(period)
        steps = self.period / timestep if timestep is not None else float(substeps)
        self.steps = int(round(steps))
        if self.steps < 1 or abs(steps - self.steps) > 1e-9 * steps:
            raise ValueError(
                f"timestep: {timestep:g} s does not divide the control period {self.period:g} s"
            )
        self.timestep = self.period / self.steps
        # the robot's joint order in MuJoCo's qpos/qvel (one coordinate per joint)
        ids = [names.index(j) for j in self.joint_names]
        self._qpos = np.array([model.jnt_qposadr[i] for i in ids])
        self._dof = np.array([model.jnt_dofadr[i] for i in ids])
        self._in_order = bool(np.array_equal(self._dof, np.arange(self.nv)))
        model.opt.integrator = INTEGRATORS[integrator]
        model.opt.timestep = self.timestep
        self.integrator = integrator
        self._joint_properties(
            model, robot.friction if damping is None else damping, armature, frictionloss,
            joint_limits,
        )  # fmt: skip
        self._brakes = np.array([
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_EQUALITY, BRAKE + j)
            for j in self.joint_names
        ])  # fmt: skip
        model.eq_solref[self._brakes] = [max(BRAKE_TIME, 2 * self.timestep), 1.0]
        self._locked: list[int] = []
        self.mj_model = model
        self.data = mujoco.MjData(model)
        self._unit_inertia = (
            np.array(model.body_inertia[self._payload_body]) if self._payload_body >= 0 else None
        )
        self.t0, self.k = 0.0, 0
        self._stages = StageSignals(scenario, self.timestep, self.timestep / 2)

    def _joint_properties(
        self, model: mujoco.MjModel, damping: float | Array | list[float],
        armature: float | Array | list[float], frictionloss: float | Array | list[float] | None,
        joint_limits: bool,
    ) -> None:  # fmt: skip
        """What the plant's joints have and the model may not: viscous and dry friction, rotor
        inertia, stops (each read back per joint in the robot's order)."""
        dof = self._dof
        model.dof_damping[dof] = _per_joint(damping, self.nv, "damping")
        model.dof_armature[dof] = _per_joint(armature, self.nv, "armature")
        if frictionloss is not None:
            model.dof_frictionloss[dof] = _per_joint(frictionloss, self.nv, "frictionloss")
        if not joint_limits:
            model.jnt_limited[:] = 0
        self.damping = np.array(model.dof_damping[dof])
        self.armature = np.array(model.dof_armature[dof])
        self.frictionloss = np.array(model.dof_frictionloss[dof])
        self.joint_limits = bool(joint_limits)

    @property
    def q(self) -> Array:
        qpos = self.data.qpos
        return qpos.copy() if self._in_order else qpos[self._qpos]

    @property
    def v(self) -> Array:
        qvel = self.data.qvel
        return qvel.copy() if self._in_order else qvel[self._dof]

    @property
    def t(self) -> float:
        return self.t0 + self.k * self.period

    def _set_payload(self, m_p: float) -> None:
        if self._unit_inertia is None:
            return
        self.mj_model.body_mass[self._payload_body] = m_p
        self.mj_model.body_inertia[self._payload_body] = m_p * self._unit_inertia

    def reset(self, q0: Array, dq0: Array, t0: float = 0.0) -> None:
        model, data = self.mj_model, self.data
        self.t0, self.k = float(t0), 0
        # held over each MuJoCo step: m_p and d at the step's midpoint (second order in the
        # step for smooth signals, as RK4's stages are; the step's start would be first order)
        self._stages = StageSignals(self.scenario, self.timestep, t0 + self.timestep / 2)
        self._set_payload(float(self.scenario.payload(np.array([t0]))[0]))
        mujoco.mj_resetData(model, data)
        mujoco.mj_setConst(model, data)  # the solver's scaling at m_p(t0); it resets qpos
        mujoco.mj_resetData(model, data)  # (the brakes off)
        self._locked = []
        data.qpos[self._qpos] = q0
        data.qvel[self._dof] = dq0
        data.time = t0
        mujoco.mj_forward(model, data)

    def hold_joints(self, positions: dict[int, float]) -> None:
        """The joints of ``positions`` held by their brakes from now on (those no longer in it
        released): each brake an equality constraint of MuJoCo's solver on its own joint,
        holding it at its position (a joint caught moving is stopped by the constraint's
        force, within ``BRAKE_TIME``, and the others move as the arm with it rigid)."""
        locked = sorted(positions)
        if locked == self._locked:
            return
        model, data = self.mj_model, self.data
        for j in self._locked:
            data.eq_active[self._brakes[j]] = 0
        for j in locked:
            brake = self._brakes[j]
            model.eq_data[brake, 0] = positions[j] - model.qpos0[self._qpos[j]]
            data.eq_active[brake] = 1
        self._locked = locked

    def advance(self, u: Array) -> None:
        """``steps`` MuJoCo steps with ``qfrc_applied = u + B_d d(t)`` and m_p(t) at each."""
        model, data, n = self.mj_model, self.data, self.steps
        first = n * self.k
        off = self._stages.load(first, first + n)
        m, ext = self._stages.mass, self._stages.torque
        applied = data.qfrc_applied
        for j in range(off, off + n):
            self._set_payload(m[j])
            if self._in_order:
                np.add(u, ext[j], out=applied)
            else:
                applied[self._dof] = u + ext[j]
            mujoco.mj_step(model, data)
        self.k += 1
