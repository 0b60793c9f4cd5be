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
from smc_pin.dynamics.robot import RobotModel, frame_id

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
        frame = model.frames[frame_id(model, str(robot.payload_frame))]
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
        self._copies: list[tuple[pin.Model, pin.Data]] | None = None

    def momentum_columns(self, q: Array, v: Array) -> tuple[Array, Array]:
        """(P, F), n × 4 each: the payload's share, per unit of [m, m c_x, m c_y, m c_z], of
        the momentum H v and of the rate terms Cᵀv − G (see
        :meth:`~smc_pin.dynamics.robot.RobotModel.momentum_affine`). Each column is the
        difference of two copies of the model whose carrying body differs by that unit (the
        terms are linear in the body's parameters)."""
        copies = self._copies or self._make_copies()
        zero = np.zeros_like(v)
        terms = []
        for model, data in copies:
            g = pin.computeGeneralizedGravity(model, data, q)
            terms.append((pin.rnea(model, data, q, zero, v) - g,
                          v.dot(pin.computeCoriolisMatrix(model, data, q, v)) - g))  # fmt: skip
        (p0, f0), (p1, f1) = terms[0], terms[1]
        P = np.empty((v.size, 4))
        F = np.empty((v.size, 4))
        P[:, 0], F[:, 0] = p1 - p0, f1 - f0
        for j in range(1, 4):
            P[:, j], F[:, j] = terms[j + 1][0] - p1, terms[j + 1][1] - f1
        return P, F

    def _make_copies(self) -> list[tuple[pin.Model, pin.Data]]:
        """The model with no payload, with 1 kg at the frame's origin (its shape's rotational
        inertia), and that plus each unit first moment."""
        robot = self.robot
        robot._set_payload(0.0)
        base = np.array(robot.model.inertias[self.joint].toDynamicParameters())
        unit = self._map[:, 0]
        bodies = [base, base + unit] + [base + unit + self._map[:, j] for j in range(1, 4)]
        copies = []
        for body in bodies:
            model = pin.Model(robot.model)
            model.inertias[self.joint] = pin.Inertia.FromDynamicParameters(body)
            copies.append((model, model.createData()))
        self._copies = copies
        return copies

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
