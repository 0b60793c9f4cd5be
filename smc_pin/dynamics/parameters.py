"""The robot's own dynamic parameters: their regressor, what data can identify, and a least-squares
fit that changes the nominal model as little as the data allow.

Inverse dynamics is linear in the parameters: τ = Y(q, q̇, q̈) π, with π per body the ten
parameters ``[m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]`` about the joint frame
(Pinocchio's ``computeJointTorqueRegressor`` and ``Inertia.toDynamicParameters`` order), and per
joint, appended, the viscous friction (column q̇_i), the dry friction (sign q̇_i) and, when asked
for, the armature (q̈_i). Only some combinations of π move any torque: the identifiable (base)
part is the row space of the stacked regressor, found here by its singular value decomposition
(numerically the same subspace as QR with column pivoting gives, without the choice of which
parameters to keep).

:func:`fit` solves for the parameters by least squares in that subspace only, starting from the
nominal: the correction is the minimum-norm δπ with Y (π_nom + δπ) = τ in the least-squares sense,
so the nominal is kept wherever the data say nothing. H, C, G depend on the identifiable part
only, so a model corrected this way predicts torques, and splits a payload, as well as the data
allow. Nothing here simulates or reads files: a caller gives measured (q, q̇, q̈, τ).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from smc_pin.dynamics.interface import Array, BoolArray
from smc_pin.dynamics.robot import RobotModel

#: names of a body's ten parameters, in order
BODY_PARAMETERS = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")


@dataclass(frozen=True)
class Layout:
    """Which columns of the regressor are which parameters.

    Per joint after the bodies: the viscous and dry friction of the motor driving it, then, when
    asked for, its armature and a constant torque offset. ``coupling`` (n × n, None: the
    identity) maps joint motion to each motor's motion reduced to its own joint: row k is
    motor k's, with 1 on the diagonal; a coupled wrist (motor 6 turning q5 + q6) has a second
    1 in that row, and that motor's friction and rotor inertia then act on both joints."""

    bodies: list[str]  # the joint moving each body
    joints: list[str]
    armature: bool
    offset: bool = False
    coupling: Array | None = field(default=None, compare=False)

    @property
    def n_inertial(self) -> int:
        return 10 * len(self.bodies)

    @property
    def per_joint(self) -> tuple[str, ...]:
        """The names of the joint parameters, in order (after the bodies)."""
        return (
            ("viscous", "coulomb")
            + (("armature",) if self.armature else ())
            + (("offset",) if self.offset else ())
        )

    @property
    def size(self) -> int:
        return self.n_inertial + len(self.joints) * len(self.per_joint)

    def index(self, kind: str) -> slice:
        """The columns of one joint parameter (``viscous``, ``coulomb``, ``armature``,
        ``offset``), one per joint."""
        n = len(self.joints)
        start = self.n_inertial + n * self.per_joint.index(kind)
        return slice(start, start + n)

    def names(self) -> list[str]:
        out = [f"{b}.{p}" for b in self.bodies for p in BODY_PARAMETERS]
        return out + [f"{j}.{kind}" for kind in self.per_joint for j in self.joints]


def layout(
    robot: RobotModel, armature: bool = False, offset: bool = False,
    coupling: Array | None = None,
) -> Layout:  # fmt: skip
    model = robot.model
    bodies = [model.names[j] for j in range(1, model.njoints)]
    return Layout(bodies, robot.joint_names, armature, offset, coupling)


def nominal_parameters(robot: RobotModel, armature: bool = False, offset: bool = False) -> Array:
    """π of the robot's model (payload at 0 kg): inertial parameters, viscous friction, its
    dry friction (the URDF's), armature and offset (0: the model has none)."""
    robot._set_payload(0.0)
    model = robot.model
    inertial = [np.array(model.inertias[j].toDynamicParameters()) for j in range(1, model.njoints)]
    parts = [*inertial, robot.friction, robot.coulomb_friction]
    parts += [np.zeros(robot.nv)] * (int(armature) + int(offset))
    return np.concatenate(parts)


def regressor(
    robot: RobotModel, q: Array, v: Array, a: Array, armature: bool = False,
    velocity_deadband: float = 1e-3, offset: bool = False, coupling: Array | None = None,
) -> Array:  # fmt: skip
    """Y(q, q̇, q̈) with τ = Y π for π in :func:`nominal_parameters`' layout (n × size).

    The dry-friction column is sign of the motor's velocity, taken as 0 within
    ``velocity_deadband`` rad/s of rest (where the sign of a measured velocity is noise). With
    a ``coupling`` S (see :class:`Layout`), motor k moves at w_k = (S q̇)_k and its friction and
    rotor inertia give the joints S[k]ᵀ times its own torque."""
    model, data = robot.model, robot.data
    y_inertial = np.array(pin.computeJointTorqueRegressor(model, data, q, v, a))
    if coupling is None:
        w, wa, into = v, a, np.eye(v.size)
    else:
        w, wa, into = coupling @ v, coupling @ a, coupling.T
    sign = np.where(np.abs(w) > velocity_deadband, np.sign(w), 0.0)
    parts = [y_inertial, into * w, into * sign]
    if armature:
        parts.append(into * wa)
    if offset:
        parts.append(np.eye(v.size))
    return np.hstack(parts)


@dataclass
class Fit:
    """The result of :func:`fit`."""

    parameters: Array  # π, full (the nominal corrected within the identifiable subspace)
    nominal: Array
    rank: int  # the number of identifiable combinations (base parameters)
    condition_number: float  # of the stacked regressor on its identifiable subspace
    basis: Array  # rank × size: the identifiable directions (rows, orthonormal)
    base: Array  # basis @ parameters: the identified combinations
    base_std: Array  # their standard deviations, from the residual
    #: per parameter, the standard deviation of its identifiable part (0 for a parameter the
    #: data do not see at all)
    parameter_std: Array
    residual_rms: Array  # per joint, N·m, of the fitted parameters on the fitting data
    residual_rms_nominal: Array  # the same for the nominal parameters
    #: per row, True where the row was left out as an outlier (``outlier_threshold``)
    outliers: BoolArray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    #: rank × size, S Vᵀ of the weighted equations: the weighted sum of squared residuals of
    #: any π is ||whitened (π − parameters)||² plus that of ``parameters`` (the data's whole
    #: say, in a matrix of the parameters' size; see :mod:`smc_pin.dynamics.physical`)
    whitened: Array = field(default_factory=lambda: np.zeros((0, 0)))
    n_equations: int = 0  # the equations fitted (rows used, outliers left out)
    weighted_ssr: float = 0.0  # the weighted residual's sum of squares of ``parameters``
    #: the unconstrained least-squares parameters, when ``parameters`` was moved away from them
    unconstrained: Array | None = None


def per_joint_rms(residual: Array, n_joints: int, used: BoolArray | None = None) -> Array:
    """The RMS of a stacked residual (samples·n, joint-major within a sample) per joint, over
    the rows in ``used`` (all when None); NaN for a joint without a row."""
    joint = np.tile(np.arange(n_joints), residual.size // n_joints)
    if used is not None:
        joint, residual = joint[used], residual[used]
    count = np.bincount(joint, minlength=n_joints)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.sqrt(np.bincount(joint, residual**2, minlength=n_joints) / count)


#: reweighting passes of :func:`fit` (weights from the last pass's residual per joint); with
#: outlier rejection, more until the outliers settle, at most ``MAX_PASSES``
WEIGHT_PASSES = 3
MAX_PASSES = 12


# longer than ~60 lines: the reweighting and outlier passes share their state; split, each part
# would pass it all
def fit(
    Y: Array, tau: Array, nominal: Array, n_joints: int, rcond: float = 1e-8,
    weighted: bool = True, used: BoolArray | None = None,
    outlier_threshold: float | None = None, outlier_window: int = 1,
) -> Fit:  # fmt: skip
    """Least squares of ``Y π = tau`` (Y stacked over samples: (samples·n) × size, tau the
    matching torques) within the identifiable subspace, starting from ``nominal``; only the
    rows in ``used`` (a boolean per row; all when None) enter the fit and its residuals.

    ``weighted``: each joint's equations are weighted by the inverse of that joint's residual
    RMS, from an unweighted first pass and then ``WEIGHT_PASSES`` times from the last (weighted
    least squares, as in Gautier's base-parameter identification): a wrist whose torques are
    known to a few 1e-3 N·m is then not traded for the larger errors of a shoulder that shares
    its parameters. Every joint needs a row in ``used``.

    ``outlier_threshold`` (with ``weighted``): in each reweighting pass, a sample where any
    joint's residual exceeds that many of the joint's residual RMS is left out, with the
    ``outlier_window`` samples centred on it (the equations a filter spread it over), unless
    that would leave out more than ``MAX_OUTLIER_SHARE`` of the samples (then the residual is
    not a few outliers but a model that does not fit, and every row is kept). ``Fit.outliers``
    says which rows were left out.

    Raises:
        ValueError: no identifiable direction, or fewer equations than identifiable
            parameters.
    """
    Y = np.asarray(Y, dtype=np.float64)
    tau = np.asarray(tau, dtype=np.float64).ravel()
    if Y.shape[0] != tau.size or Y.shape[1] != nominal.size:
        raise ValueError(f"regressor {Y.shape} does not match {tau.size} torques, "
                         f"{nominal.size} parameters")  # fmt: skip
    given = np.ones(tau.size, dtype=bool) if used is None else np.asarray(used, dtype=bool)
    used = given
    all_joints = np.tile(np.arange(n_joints), tau.size // n_joints)
    joint = all_joints[used]
    nominal_residual = tau - Y @ nominal
    Yu, r0 = Y[used], nominal_residual[used]  # the equations fitted; their nominal residual
    U, s, Vt = np.linalg.svd(Yu, full_matrices=False)
    if s.size == 0 or s[0] == 0:
        raise ValueError("the regressor is zero: the data excite no parameter")
    rank = int(np.sum(s > rcond * s[0]))
    if Yu.shape[0] <= rank:
        raise ValueError(f"{Yu.shape[0]} equations for {rank} identifiable parameters")
    condition = float(s[0] / s[rank - 1])
    weights = np.ones(Yu.shape[0])
    # minimum-norm correction: δπ = V_r S_r⁻¹ U_rᵀ W r0 (W Y = U S Vᵀ; W Y and Y share a row space)
    params = nominal + Vt[:rank].T @ ((U[:, :rank].T @ r0) / s[:rank])
    outliers = np.zeros(tau.size, dtype=bool)
    residual = tau - Y @ params  # of every row, kept up to date with params
    for passes in range(MAX_PASSES if weighted else 0):
        if outlier_threshold is None:
            if passes == WEIGHT_PASSES:
                break
        else:
            # flagged against the RMS of the last pass's inliers, until the set settles
            flagged = _outlier_rows(residual, n_joints, given, used, outlier_threshold,
                                    outlier_window)  # fmt: skip
            changed = not np.array_equal(flagged, outliers)
            if passes >= WEIGHT_PASSES and not changed:
                break
            if changed:  # (the stacked regressor's rows copied again only when they change)
                outliers, used = flagged, given & ~flagged
                joint, Yu, r0 = all_joints[used], Y[used], nominal_residual[used]
        sigma = per_joint_rms(residual, n_joints, used)
        sigma = np.maximum(sigma, 1e-9 * float(sigma.max()) + 1e-300)
        weights = 1.0 / sigma[joint]
        U, s, Vt = np.linalg.svd(Yu * weights[:, None], full_matrices=False)
        params = nominal + Vt[:rank].T @ ((U[:, :rank].T @ (weights * r0)) / s[:rank])
        residual = tau - Y @ params
    basis = Vt[:rank]
    weighted_residual = weights * (r0 - Yu @ (params - nominal))
    sigma2 = float(weighted_residual @ weighted_residual) / max(Yu.shape[0] - rank, 1)
    return Fit(
        parameters=params, nominal=nominal.copy(), rank=rank, condition_number=condition,
        basis=basis, base=basis @ params, base_std=np.sqrt(sigma2) / s[:rank],
        parameter_std=np.sqrt(sigma2 * np.sum((basis / s[:rank, None]) ** 2, axis=0)),
        residual_rms=per_joint_rms(residual, n_joints, used),
        residual_rms_nominal=per_joint_rms(nominal_residual, n_joints, used),
        outliers=outliers, whitened=s[:rank, None] * basis, n_equations=int(Yu.shape[0]),
        weighted_ssr=float(weighted_residual @ weighted_residual),
    )  # fmt: skip


#: at most this share of the samples is left out as outliers (see :func:`fit`)
MAX_OUTLIER_SHARE = 0.2


def _outlier_rows(
    residual: Array,
    n_joints: int,
    given: BoolArray,
    inliers: BoolArray,
    threshold: float,
    window: int,
) -> BoolArray:
    """The rows of the samples (all joints of a sample) where a joint's residual in a ``given``
    row exceeds ``threshold`` times its RMS over the ``inliers``, widened to ``window``
    samples; none when that would be more than ``MAX_OUTLIER_SHARE`` of the samples or leave a
    joint without an equation."""
    from scipy.ndimage import maximum_filter1d

    sigma = per_joint_rms(residual, n_joints, inliers)
    z = np.abs(residual.reshape(-1, n_joints)) / np.maximum(sigma, 1e-300)
    flagged = ((z > threshold) & given.reshape(-1, n_joints)).any(axis=1)
    flagged = maximum_filter1d(flagged.astype(np.uint8), size=max(int(window), 1)) > 0
    left = given.reshape(-1, n_joints) & ~flagged[:, None]
    if flagged.mean() > MAX_OUTLIER_SHARE or not left.any(axis=0).all():
        flagged[:] = False  # not a few outliers, or a joint would keep no equation
    return np.repeat(flagged, n_joints)


def apply(robot: RobotModel, params: Array, lay: Layout) -> RobotModel:
    """A copy of ``robot`` whose bodies and friction are ``params`` (the payload keeps its
    shape, on top of the corrected body). Armature, when in the layout, is returned by
    :func:`armature_of`; the rigid-body model has none."""
    robot._set_payload(0.0)
    twin = robot.perturbed(0.0)
    model = twin.model
    for b in range(len(lay.bodies)):
        model.inertias[b + 1] = pin.Inertia.FromDynamicParameters(params[10 * b : 10 * b + 10])
    twin.friction = params[lay.index("viscous")].copy()
    twin.coulomb_friction = params[lay.index("coulomb")].copy()
    twin._bind(model)
    return twin


def armature_of(params: Array, lay: Layout) -> Array | None:
    """The armature per joint in ``params`` (None when the layout has none)."""
    return params[lay.index("armature")].copy() if lay.armature else None


def offset_of(params: Array, lay: Layout) -> Array | None:
    """The constant torque offset per joint in ``params`` (None when the layout has none)."""
    return params[lay.index("offset")].copy() if lay.offset else None
