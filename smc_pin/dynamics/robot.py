"""A URDF robot in Pinocchio, with a payload of known shape and unknown mass on a named frame.

The payload is a rigid body of mass ``m_p`` whose centre of mass and normalised rotational inertia
are fixed in the frame it is attached to. A body's 10 inertial parameters
``(m, m c, I)`` are then linear in ``m_p``, and CRBA/RNEA are linear in the inertial parameters, so
``H = H1 + m_p H2`` (eqs. 7–9 of the paper) holds exactly for any URDF. The payload is applied by
setting the inertia of its parent joint in place (no model is rebuilt per call). Reading a URDF
into one is :func:`smc_pin.dynamics.urdf.load_robot`.

What the model is beyond its dynamics (its physical checks, its payload frame's suggestion, its
meshes and visual model) is :mod:`smc_pin.dynamics.robot_checks`.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from smc_pin.dynamics.inertia import inertia_from_parameters, moments
from smc_pin.dynamics.interface import DRY_FRICTION_VELOCITY, Array, PayloadSplit
from smc_pin.dynamics.robot_checks import RobotChecks
from smc_pin.errors import FrameError, listing, suggest


def _as_vector(x: Sequence[float] | Array | float, n: int, what: str) -> Array:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"{what}: expected {n} values, got shape {arr.shape}")
    return arr.copy()


class RobotModel(RobotChecks):
    """Rigid-body dynamics of a URDF robot with a payload, computed by Pinocchio.

    Implements :class:`smc_pin.dynamics.interface.DynamicsModel`. ``friction`` and
    ``torque_limit`` are plain arrays that may be edited.
    """

    # longer than ~60 lines: one place binds the model, its payload and its checked arguments (a
    # third is the docstring)
    def __init__(
        self,
        model: pin.Model,
        *,
        name: str,
        urdf_xml: str,
        package_dirs: Sequence[str | Path] = (),
        payload_frame: str | None = None,
        payload_com: Sequence[float] = (0.0, 0.0, 0.0),
        payload_inertia: Sequence[Sequence[float]] | Array | None = None,
        friction: Sequence[float] | Array | float | None = None,
        torque_limit: Sequence[float] | Array | float | None = None,
        locked_joints: Sequence[str] = (),
        continuous_joints: Sequence[str] = (),
        prepared_xml: str | None = None,
        source_dir: Path | None = None,
    ) -> None:
        self.model = model
        #: what the URDF says that nothing uses, said once (the run's warnings carry it)
        self.notes: list[str] = []
        self.source_dir = source_dir
        self._prepared_xml = prepared_xml if prepared_xml is not None else urdf_xml
        self.name = name
        self.urdf_xml = urdf_xml
        self.package_dirs = [str(p) for p in package_dirs]
        self.locked_joints = list(locked_joints)
        self.continuous_joints = list(continuous_joints)
        self.nq: int = model.nq
        self.nv: int = model.nv
        self.joint_names: list[str] = [model.names[i] for i in range(1, model.njoints)]
        #: "rad" for a revolute joint, "m" for a prismatic one (its torque is then a force, N)
        self.joint_units: list[str] = [
            "m" if model.joints[i].shortname().startswith("JointModelP") else "rad"
            for i in range(1, model.njoints)
        ]
        self.frame_names: list[str] = [f.name for f in model.frames]
        self.friction: Array = (
            np.array(model.damping, dtype=np.float64)
            if friction is None
            else _as_vector(friction, self.nv, "friction")
        )
        urdf_damping = np.array(model.damping, dtype=np.float64)
        if friction is not None and np.any(urdf_damping != self.friction) and urdf_damping.any():
            self.notes.append(
                f"robot {name!r}: the URDF's <dynamics damping> ({moments(urdf_damping)}) is "
                "replaced by robot.friction"
            )
        #: dry (Coulomb) friction per joint, N·m: the URDF's ``<dynamics friction>``. The
        #: models' algorithms exclude it; a plant may apply it.
        self.coulomb_friction: Array = np.array(model.friction, dtype=np.float64)
        #: rad/s, v_s of F_c tanh(q̇ / v_s) where an algorithm compensates that dry friction
        self.coulomb_velocity = DRY_FRICTION_VELOCITY
        if torque_limit is None:
            lim = np.array(model.effortLimit, dtype=np.float64)
            lim[~(lim > 0)] = np.inf  # an effort of 0 in a URDF means "not given"
        else:
            lim = _as_vector(torque_limit, self.nv, "torque_limit")
            if np.any(lim <= 0):
                raise ValueError("torque_limit must be positive")
        self.torque_limit: Array = lim
        self.position_lower: Array = np.array(model.lowerPositionLimit, dtype=np.float64)
        self.position_upper: Array = np.array(model.upperPositionLimit, dtype=np.float64)
        self.velocity_limit: Array = np.array(model.velocityLimit, dtype=np.float64)

        self.payload_frame = payload_frame
        self.payload_com: Array = _as_vector(payload_com, 3, "payload_com")
        if payload_inertia is None:
            inertia = np.zeros((3, 3))
        else:
            inertia = np.asarray(payload_inertia, dtype=np.float64)
            if inertia.shape != (3, 3) or not np.allclose(inertia, inertia.T):
                raise ValueError("payload_inertia must be a symmetric 3x3 matrix (per kg)")
            if np.linalg.eigvalsh(inertia).min() < -1e-12:
                raise ValueError("payload_inertia must be positive semi-definite")
        self.payload_inertia: Array = inertia
        self._payload_joint = 0
        self._unit_params = np.zeros(10)
        if payload_frame is not None:
            self._attach_payload(payload_frame)
        self._bind(model)

    def _bind(self, model: pin.Model) -> None:
        """Use ``model`` (this robot's, or an edited copy of it: ``perturbed``, a calibration):
        its data, the payload body's own parameters, no payload, no cached payload inertias."""
        self.model = model
        self.data = model.createData()
        #: the model's inertias (a view that writes into the model), looked up once
        self._inertias = model.inertias
        self._base_params = np.array(model.inertias[self._payload_joint].toDynamicParameters())
        self._m_p = 0.0
        self._affine: tuple[tuple[pin.Model, pin.Data], tuple[pin.Model, pin.Data]] | None = None
        self._prepared: dict[float, Array] = {}
        self._zero = np.zeros(model.nv)
        # the triangle CRBA leaves stale, and its mirror, as flat indices of an n × n matrix
        lower = np.tril_indices(model.nv, -1)
        self._lower = np.ravel_multi_index(lower, (model.nv, model.nv))
        self._upper = np.ravel_multi_index((lower[1], lower[0]), (model.nv, model.nv))

    # -- payload -----------------------------------------------------------------------------
    def _attach_payload(self, frame: str) -> None:
        if not self.model.existFrame(frame):
            raise FrameError(
                f"robot {self.name!r} has no frame {frame!r} for the payload."
                f"{suggest(frame, self.frame_names)} "
                f"Available frames: {listing(self.frame_names, 60)}.",
                argument="payload_frame",
            )
        f = self.model.frames[frame_id(self.model, frame)]
        if f.parentJoint == 0:
            raise FrameError(
                f"payload frame {frame!r} of robot {self.name!r} is fixed to the base: a payload "
                "there does not move and cannot be identified. Choose a frame on a moving link.",
                argument="payload_frame",
            )
        self._payload_joint = int(f.parentJoint)
        placement: pin.SE3 = f.placement
        com_in_joint = placement.act(self.payload_com)
        rot = placement.rotation
        unit = pin.Inertia(1.0, com_in_joint, rot @ self.payload_inertia @ rot.T)
        self._unit_params = np.array(unit.toDynamicParameters())

    @property
    def has_payload(self) -> bool:
        """True when a payload frame was given."""
        return self._payload_joint != 0

    def _set_payload(self, m_p: float) -> None:
        """Write the payload-augmented inertia of mass ``m_p`` into the Pinocchio model in place.

        RNEA and ABA test ``m_p != self._m_p`` before calling this (the hot path: most calls
        keep the payload). The ten dynamic parameters are affine in m_p; forming them with two
        small temporaries measured faster than ``out=`` into a kept buffer (1.15 vs 1.5 µs).
        """
        if m_p == self._m_p:
            return
        m_p = float(m_p)
        # masses prepared ahead (a plant's m_p(t)) have their parameters; other models have none
        params = self._prepared.get(m_p) if self._prepared else None
        if params is None:
            if not self._payload_joint and m_p != 0.0:
                raise self._no_payload_frame()
            params = self._base_params + m_p * self._unit_params
        # a massless body (no payload on a massless link) has no COM: Pinocchio's conversion
        # would give NaN; inertia_from_parameters handles it, needed at m_p = 0 only (a
        # payload of positive mass makes the body massive; the common case needs no test)
        self._inertias[self._payload_joint] = (
            inertia_from_parameters(params) if m_p == 0.0
            else pin.Inertia.FromDynamicParameters(params)
        )  # fmt: skip
        self._m_p = m_p

    def _no_payload_frame(self) -> ValueError:
        """The error for a payload mass on a robot loaded without a payload frame."""
        return ValueError(f"robot {self.name!r} was loaded without a payload_frame; m_p must be 0")

    def prepare_payloads(self, masses: Sequence[float]) -> None:
        """Compute the payload body's parameters for these masses at once (one vectorised
        expression, the same values as one by one); a payload update to one of them then
        costs the inertia's construction alone. For a caller that knows its masses ahead (a
        plant's m_p(t) on its integration grid); replaces the masses prepared before."""
        m = np.asarray(masses, dtype=np.float64)
        if not self._payload_joint and np.any(m != 0.0):
            raise self._no_payload_frame()
        rows = self._base_params + m[:, None] * self._unit_params
        # m_p = 0 stays on the general path (a massless body needs its own conversion)
        self._prepared = {x: row for x, row in zip(m.tolist(), rows, strict=True) if x != 0.0}

    # -- dynamics ----------------------------------------------------------------------------
    def mass_matrix(self, q: Array, m_p: float = 0.0) -> Array:
        """H(q, m_p), full and symmetric (CRBA fills the upper triangle only)."""
        self._set_payload(m_p)
        return self._symmetric(pin.crba(self.model, self.data, q))

    def mass_matrix_inverse(self, q: Array, m_p: float = 0.0) -> Array:
        """H(q, m_p)⁻¹, full and symmetric (Pinocchio's ABA-based inverse: no factorisation)."""
        self._set_payload(m_p)
        return self._symmetric(pin.computeMinverse(self.model, self.data, q))

    def _symmetric(self, upper: Array) -> Array:
        """A new symmetric matrix from the upper triangle Pinocchio fills (its lower one is
        stale): a flat index copy, where ``np.triu`` twice, or a 2-D index, costs several
        times the algorithm."""
        M = np.array(upper, order="C")
        flat = M.reshape(-1)  # a view (C order)
        flat[self._lower] = flat[self._upper]
        return M

    def coriolis(self, q: Array, v: Array, m_p: float = 0.0) -> Array:
        """C(q, v, m_p) with C v the Coriolis/centrifugal torques and dH/dt − 2C skew."""
        self._set_payload(m_p)
        return np.array(pin.computeCoriolisMatrix(self.model, self.data, q, v))

    def gravity(self, q: Array, m_p: float = 0.0) -> Array:
        """G(q, m_p)."""
        self._set_payload(m_p)
        return np.array(pin.computeGeneralizedGravity(self.model, self.data, q))

    def bias(self, q: Array, v: Array, m_p: float = 0.0) -> Array:
        """C(q, v, m_p) v + G(q, m_p) (one RNEA with zero acceleration)."""
        self._set_payload(m_p)
        return np.array(pin.nonLinearEffects(self.model, self.data, q, v))

    def inverse_dynamics(self, q: Array, v: Array, a: Array, m_p: float = 0.0) -> Array:
        """H a + C v + G by RNEA (friction excluded)."""
        if m_p != self._m_p:
            self._set_payload(m_p)
        return pin.rnea(self.model, self.data, q, v, a)  # a new array, not a view of data.tau

    def forward_dynamics(self, q: Array, v: Array, tau: Array, m_p: float = 0.0) -> Array:
        """H⁻¹ (tau − C v − G) by ABA (friction excluded: pass ``tau − F v``)."""
        if m_p != self._m_p:
            self._set_payload(m_p)
        return pin.aba(self.model, self.data, q, v, tau)  # a new array, not a view of data.ddq

    def inverse_dynamics_affine(self, q: Array, v: Array, a: Array) -> tuple[Array, Array]:
        """RNEA split by eqs. (7)–(9): ``(H1 a + C1 v + G1, H2 a + C2 v + G2)``, so that
        ``inverse_dynamics(q, v, a, m_p)`` is the first plus ``m_p`` times the second.

        Two RNEA calls on private copies of the model that hold 0 kg and 1 kg of payload: the
        model's own payload is not touched, so a caller that alternates payloads (the
        controller, the observer) pays no inertia update for this. The copies are made at the
        first call; edit ``model`` before it (``perturbed`` makes its own).
        """
        (m0, d0), (m1, d1) = self._affine or self._affine_pair()
        tau0 = pin.rnea(m0, d0, q, v, a)
        return tau0, pin.rnea(m1, d1, q, v, a) - tau0

    def _affine_pair(self) -> tuple[tuple[pin.Model, pin.Data], tuple[pin.Model, pin.Data]]:
        """The private copies of the model with 0 kg and 1 kg of payload (made at first use)."""
        if self._affine is None:
            pair = []
            for m_p in (0.0, 1.0):
                self._set_payload(m_p)
                copy_ = pin.Model(self.model)
                pair.append((copy_, copy_.createData()))
            self._affine = (pair[0], pair[1])
        return self._affine

    def momentum_affine(self, q: Array, v: Array) -> tuple[Array, Array, Array, Array]:
        """``(H1 v, H2 v, C1ᵀv − G1, C2ᵀv − G2)``: the generalized momentum H v and the terms of
        its rate ṗ = u + Cᵀv − G − F v (+ B_d d), split by eqs. (7)–(9); friction excluded.

        On the 0 kg / 1 kg copies: per copy one RNEA with the velocity as the acceleration and
        zero velocity (H v + G), the gravity and the Coriolis matrix.
        """
        (m0, d0), (m1, d1) = self._affine or self._affine_pair()
        zero = self._zero
        # (the bindings return new arrays, not views of the data; v·C is Cᵀv, one call)
        g0 = pin.computeGeneralizedGravity(m0, d0, q)
        g1 = pin.computeGeneralizedGravity(m1, d1, q)
        p0 = pin.rnea(m0, d0, q, zero, v) - g0
        f0 = v.dot(pin.computeCoriolisMatrix(m0, d0, q, v)) - g0
        p1 = pin.rnea(m1, d1, q, zero, v) - g1
        f1 = v.dot(pin.computeCoriolisMatrix(m1, d1, q, v)) - g1
        return p0, p1 - p0, f0, f1 - f0

    def payload_split(self, q: Array, v: Array) -> PayloadSplit:
        """H1, H2, C1, C2, G1, G2 from the nominal model and the model with a 1 kg payload."""
        H1, C1, G1 = self.mass_matrix(q, 0.0), self.coriolis(q, v, 0.0), self.gravity(q, 0.0)
        H, C, G = self.mass_matrix(q, 1.0), self.coriolis(q, v, 1.0), self.gravity(q, 1.0)
        self._set_payload(0.0)
        return PayloadSplit(H1=H1, H2=H - H1, C1=C1, C2=C - C1, G1=G1, G2=G - G1)

    # -- model error ---------------------------------------------------------------------------
    def perturbed(self, error: float, seed: int | None = None) -> RobotModel:
        """A copy whose link inertial parameters and friction carry a relative error.

        Without a seed every inertial parameter of every body (mass, first moment, rotational
        inertia: the 10 dynamic parameters) and every friction coefficient is scaled by
        ``1 + error``: each body the same body, heavier. With a seed each body's mass, its
        centre of mass (from the joint) and its rotational inertia about the centre of mass are
        scaled by ``1 ± error`` with independent random signs, and each friction coefficient
        likewise: every perturbed body stays physical (scaling the 10 parameters one by one
        does not: a negative inertia, a broken triangle inequality). The payload is not
        perturbed: it is what the identifier estimates.
        """
        error = float(error)
        if not np.isfinite(error) or error <= -1.0:
            raise ValueError(f"model error must be a finite number > -1, got {error}")
        rng = np.random.default_rng(seed) if seed is not None else None

        def sign() -> float:
            return float(rng.choice([-1.0, 1.0])) if rng is not None else 1.0

        self._set_payload(0.0)
        model = pin.Model(self.model)
        for j in range(1, model.njoints):
            body = model.inertias[j]
            if rng is None and body.mass > 0:
                params = np.array(body.toDynamicParameters())
                model.inertias[j] = pin.Inertia.FromDynamicParameters(params * (1.0 + error))
                continue
            mass, lever = body.mass * (1 + sign() * error), np.array(body.lever)
            lever = lever * (1 + sign() * error) if rng is not None else lever
            model.inertias[j] = pin.Inertia(
                mass, lever, np.array(body.inertia) * (1 + sign() * error)
            )
        twin = copy.copy(self)
        twin._bind(model)
        twin.friction = self.friction * (
            np.full(self.nv, 1.0 + error) if rng is None
            else 1.0 + error * rng.choice([-1.0, 1.0], size=self.nv)
        )  # fmt: skip
        twin.torque_limit = self.torque_limit.copy()
        return twin

    def __repr__(self) -> str:
        payload = f", payload on {self.payload_frame!r}" if self.has_payload else ""
        return f"RobotModel({self.name!r}, nv={self.nv}{payload})"


def frame_id(model: pin.Model, name: str) -> int:
    """The id of the frame ``name``; when several frames share it (a URDF naming a joint and a
    link alike), the link's (BODY) frame, else the first."""
    ids = [i for i, f in enumerate(model.frames) if f.name == name]
    if not ids:
        return int(model.getFrameId(name))  # (its own error: no such frame)
    bodies = [i for i in ids if model.frames[i].type == pin.FrameType.BODY]
    return (bodies or ids)[0]
