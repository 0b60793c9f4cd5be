"""The payload's mass and first moments as unknowns: its affine split extended to
p = [m, m c_x, m c_y, m c_z] (c: its COM in the payload frame).

The joint torques are linear in the ten inertial parameters of the body carrying the payload
(Pinocchio's joint torque regressor), and the payload's parameters in its frame map linearly to
that body's joint frame (T below: a rigid displacement of a spatial inertia is linear in its ten
parameters). Of the payload's ten, the mass and the first moments are the unknowns; its
rotational inertia about the frame's origin is taken as m (I_kg + |c₀|² 1 − c₀ c₀ᵀ), the
configured shape at the configured COM c₀, so that everything stays linear (a payload's
rotational inertia moves the torques far less than its first moments). With h = m c₀ the columns
give back the mass-only split exactly.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from smc_pin.dynamics.interface import Array
from smc_pin.dynamics.robot import RobotModel

#: names of the estimated payload parameters
MOMENT_NAMES = ("m", "mcx", "mcy", "mcz")


class PayloadMoments:
    """Torque columns of [m, m c_x, m c_y, m c_z] for ``robot``'s payload frame.

    ``columns(q, v, a)`` is n × 4: the joint torque of the payload is ``columns @ p``."""

    def __init__(self, robot: RobotModel) -> None:
        if not robot.has_payload:
            raise ValueError(f"robot {robot.name!r} was loaded without a payload_frame")
        self.robot = robot
        model = robot.model
        frame = model.frames[model.getFrameId(str(robot.payload_frame))]
        self.joint = int(frame.parentJoint)
        self.T = _displacement_map(frame.placement)
        c0 = np.asarray(robot.payload_com, dtype=np.float64)
        I0 = np.asarray(robot.payload_inertia, dtype=np.float64) + (
            np.dot(c0, c0) * np.eye(3) - np.outer(c0, c0)
        )
        per_kg = np.array([1.0, 0.0, 0.0, 0.0, I0[0, 0], I0[0, 1], I0[1, 1], I0[0, 2], I0[1, 2],
                           I0[2, 2]])  # fmt: skip
        basis = np.zeros((10, 4))
        basis[:, 0] = per_kg
        basis[1:4, 1:4] = np.eye(3)
        self._map = self.T @ basis  # payload p -> the carrying body's ten parameters (joint frame)
        self.default_com = c0

    def columns(self, q: Array, v: Array, a: Array) -> Array:
        """n × 4: d τ / d [m, m c_x, m c_y, m c_z] at (q, q̇, q̈)."""
        robot = self.robot
        robot._set_payload(0.0)  # the regressor is linear: any body parameters do
        Y = np.asarray(pin.computeJointTorqueRegressor(robot.model, robot.data, q, v, a))
        block = Y[:, 10 * (self.joint - 1) : 10 * self.joint]
        return block @ self._map


def _displacement_map(placement: pin.SE3) -> Array:
    """10 × 10 T: the dynamic parameters of a body in the joint frame from those in a frame at
    ``placement`` (linear; found from ten bodies that span the space)."""
    rng = np.random.default_rng(0)
    inside: list[Array] = []
    outside: list[Array] = []
    while len(inside) < 10:
        m = rng.uniform(0.5, 2.0)
        c = rng.normal(0.0, 0.2, 3)
        A = rng.normal(0.0, 1.0, (3, 3))
        body = pin.Inertia(m, c, A @ A.T + 0.1 * np.eye(3))
        inside.append(np.array(body.toDynamicParameters()))
        outside.append(np.array(placement.act(body).toDynamicParameters()))
    P_in, P_out = np.array(inside).T, np.array(outside).T
    return np.asarray(P_out @ np.linalg.inv(P_in))
