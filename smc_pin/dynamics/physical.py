"""Physically consistent identification: the parameters the data ask for, among robots that can
exist. :func:`body_problems` says why a parameter vector is not physical; :func:`make_physical`
moves a fit within what the data cannot see until it is (the data's optimum kept exactly, when a
physical point of it exists); :func:`physical_fit` otherwise solves the constrained problem.

A body is physical when its pseudo-inertia J = [[½ tr(Ī) 1 − Ī, m c], [(m c)ᵀ, m]] (Ī about the
joint frame) is positive semi-definite (Wensing, Kim & Slotine 2017): mass ≥ 0, inertia about the
COM positive semi-definite, the triangle inequality. Friction and armature are ≥ 0.

:func:`physical_fit` minimises, over physical parameters,

    ||W (Y π − τ)||² + λ ||N D (π − π_nom)||²

with the data's term taken from the unconstrained fit without the stacked equations (its
``whitened`` matrix: the weighted normal equations in a matrix of the parameters' size, so the
cost does not grow with the log), and a prior toward the nominal that acts only where the data see
nothing (N: the null space of the data in the scaled parameters D π), so that no direction the
data see is traded against it. The problem is convex (a least squares under linear matrix
inequalities): a conic solver (Clarabel, through cvxpy) finds its global optimum, bodies on the
boundary of the physical set included, which is where real data put them. The log-Cholesky
parametrisation of Rucker & Wensing (2022), every θ a physical body, was tried first: on the TX40
recording its trust-region solver was still 1% above the optimum after 500 evaluations (4 s),
crawling towards the boundary where θ → −∞; the conic solver takes a fraction of a second.

λ is ``prior_weight`` times the number of equations: moving an unseen parameter by its own scale
(D) costs ``prior_weight`` of the weighted residual of a fit whose equations each miss by one
standard deviation. Nothing here reads files.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from smc_pin.dynamics.inertia import inertia_problem
from smc_pin.dynamics.interface import Array, BoolArray
from smc_pin.dynamics.parameters import Fit, Layout

#: the default of ``calibration.prior_weight``
PRIOR_WEIGHT = 1e-3

#: a parameter whose direction lies this little (the norm of its column of the identifiable
#: basis) in what the data see is reported as unexcited
UNEXCITED = 0.1

#: m: the length that scales first moments (m·ℓ) and inertias (m·ℓ²) in the prior
LENGTH_SCALE = 0.1


@dataclass
class PhysicalFit:
    """The result of :func:`physical_fit`."""

    parameters: Array
    #: the weighted residual's sum of squares added by consistency, as a share of the
    #: unconstrained fit's (0: a physical optimum of the data exists)
    cost_increase: float
    unexcited: list[str] = field(default_factory=list)  # parameters kept near the nominal
    converged: bool = True
    message: str = ""


#: a fitted friction or armature below minus this is impossible; above it, noise around 0
FRICTION_TOLERANCE = 1e-3


def clip_noise(params: Array, lay: Layout, std: Array | None = None) -> Array:
    """Friction and armature fitted slightly below zero (noise around a true 0: within
    ``FRICTION_TOLERANCE``, or three of its standard deviations ``std``) set to 0."""
    out = params.copy()
    signed = nonnegative(lay)
    tolerance = np.full(lay.size, FRICTION_TOLERANCE)
    if std is not None:
        tolerance = np.maximum(tolerance, 3.0 * std)
    out[signed & (out < 0) & (out > -tolerance)] = 0.0
    return out


def nonnegative(lay: Layout) -> BoolArray:
    """Per parameter, True for a friction or an armature (≥ 0 for a physical robot)."""
    out = np.zeros(lay.size, dtype=bool)
    for kind in ("viscous", "coulomb", "armature"):
        if kind in lay.per_joint:
            out[lay.index(kind)] = True
    return out


def body_problems(params: Array, lay: Layout) -> list[str]:
    """Why each body of ``params`` is not physical (negative mass, an inertia about its COM that
    is not positive semi-definite or breaks the triangle inequality), and each negative friction
    or armature; an empty list when all are physical."""
    problems = []
    names = lay.names()
    for i in np.flatnonzero(nonnegative(lay)):
        if params[i] < -FRICTION_TOLERANCE:
            problems.append(f"{names[i]} = {params[i]:.4g} (negative)")
    for b, name in enumerate(lay.bodies):
        p = params[10 * b : 10 * b + 10]
        m, I_com = com_inertia(p)
        if m < 0:
            problems.append(f"the body of joint {name!r}: mass {m:.4g} kg")
            continue
        if m == 0:
            continue
        problem = inertia_problem(I_com)
        if problem:
            problems.append(f"the body of joint {name!r}: its inertia {problem}")
    return problems


def com_inertia(p: Array) -> tuple[float, Array]:
    """A body's mass and its rotational inertia about its COM, from its ten parameters."""
    m = float(p[0])
    c = p[1:4] / m if m > 0 else np.zeros(3)
    ixx, ixy, iyy, ixz, iyz, izz = p[4:]
    I_origin = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    return m, I_origin - m * (np.dot(c, c) * np.eye(3) - np.outer(c, c))


def _slack(params: Array, lay: Layout) -> Array:
    """Per body, the smallest of: mass, the least principal moment about the COM, and the
    triangle slacks a + b − c (≥ 0 for a physical body)."""
    out = []
    for b in range(len(lay.bodies)):
        m, I_c = com_inertia(params[10 * b : 10 * b + 10])
        if m <= 0:
            out.append(m)
            continue
        e = np.linalg.eigvalsh(0.5 * (I_c + I_c.T))
        out.append(min(m, e[0], e[0] + e[1] - e[2]))
    return np.array(out)


def make_physical(result: Fit, lay: Layout, margin: float = 1e-7) -> Array:
    """The fitted parameters moved, within what the data cannot see (the null space of the
    stacked regressor: the base parameters, and every prediction on the data, stay the same),
    until every body is physical (mass ≥ 0, inertia about the COM positive semi-definite, the
    triangle inequality) and every armature ≥ 0. The minimum-norm correction alone can break a
    body that the nominal had near its limit (a thin rod: I_xx + I_zz ≈ I_yy; a base link whose
    inertia about the axis is all the data see), or share a correction between a joint's
    armature and its link's inertia about the axis, which the data see only as their sum. The
    smallest move in those directions (SLSQP); the fitted parameters unchanged when none is
    found."""
    params = result.parameters
    n = len(lay.joints)
    arm = lay.index("armature") if lay.armature else slice(lay.size, lay.size)
    if np.all(_slack(params, lay) >= margin) and np.all(params[arm] >= 0):
        return params
    # the directions the data cannot see and that leave friction as fitted: the null space of
    # [basis; the friction rows]. An armature is free to move: the data see it only with its
    # link's inertia about the same axis (a joint near the base). First within the rotational
    # inertias (masses and first moments kept: the constraints are then smooth in the move),
    # then, if that finds nothing, in every direction the data cannot see.
    # (and the offsets, which the data see directly)
    kinds = [k for k in lay.per_joint for _ in range(n)]
    friction = np.eye(lay.size)[lay.n_inertial :][
        [i for i, k in enumerate(kinds) if k != "armature"]
    ]
    first_moments = np.eye(lay.size)[[10 * b + i for b in range(len(lay.bodies)) for i in range(4)]]
    for fixed, triangle in ((np.vstack([friction, first_moments]), True), (friction, False),
                            (friction, True)):  # fmt: skip
        moved = _physical_in_null_space(params, result.basis, fixed, lay, arm, margin, triangle)
        if moved is not None:
            return moved
    return params


def _physical_in_null_space(
    params: Array, basis: Array, fixed: Array, lay: Layout, arm: slice, margin: float,
    triangle: bool,
) -> Array | None:  # fmt: skip
    """The smallest move of ``params`` in the null space of [basis; fixed] that makes every
    body physical and every armature ≥ 0 (SLSQP), or None. The bodies' constraints: ``triangle``
    the least eigenvalue of Σ = ½ tr(I_c) 1 − I_c (Σ ⪰ 0 is the triangle inequality and makes
    I_c ⪰ 0; concave in the move when m and m c are held), else the least eigenvalue of I_c and
    the triangle slack λ1 + λ2 − λ3 (what SLSQP handles better when masses move)."""
    from scipy.optimize import minimize

    _, s, Vt = np.linalg.svd(np.vstack([basis, fixed]))
    N = Vt[int(np.sum(s > 1e-9 * s[0])) :].T
    if N.shape[1] == 0:
        return None

    # the armatures the move can change (one the data identify stays as fitted, a −1e-11 of
    # noise around 0 included: clip_noise takes that)
    movable = np.flatnonzero(np.linalg.norm(N[arm], axis=1) > 1e-9) + arm.start

    def slacks(z: Array) -> Array:  # per body: m and its inertia's; per armature: itself
        p = params + N @ z
        out = []
        for b in range(len(lay.bodies)):
            m, I_c = com_inertia(p[10 * b : 10 * b + 10])
            I_c = 0.5 * (I_c + I_c.T)
            if triangle:
                out += [m, np.linalg.eigvalsh(0.5 * np.trace(I_c) * np.eye(3) - I_c)[0]]
            else:
                e = np.linalg.eigvalsh(I_c)
                out += [m, e[0], e[0] + e[1] - e[2]]
        return np.concatenate([np.array(out) - 2 * margin, p[movable]])

    solution = minimize(
        lambda z: float(z @ z), np.zeros(N.shape[1]), jac=lambda z: 2 * z, method="SLSQP",
        constraints=[{"type": "ineq", "fun": slacks}], options={"maxiter": 500, "ftol": 1e-14},
    )  # fmt: skip
    moved = params + N @ solution.x
    physical = np.all(_slack(moved, lay) >= 0) and np.all(moved[movable] > -FRICTION_TOLERANCE)
    return moved if physical else None


def pseudo_inertia(p: Array) -> Array:
    """The 4 × 4 pseudo-inertia of a body's ten parameters (physical iff it is PSD)."""
    return np.array(pin.PseudoInertia.FromDynamicParameters(np.asarray(p, float)).toMatrix())


def nearest_physical_body(p: Array) -> Array:
    """The body nearest ``p`` (in its pseudo-inertia) with a PSD pseudo-inertia: the
    solver's answer freed of its round-off (an eigenvalue of −1e-10)."""
    J = pseudo_inertia(p)
    w, V = np.linalg.eigh(0.5 * (J + J.T))
    if w[0] >= 0:
        return np.asarray(p, float).copy()
    J = (V * np.maximum(w, 0.0)) @ V.T
    return np.array(pin.PseudoInertia.FromMatrix(J).toDynamicParameters())


def scales(nominal: Array, lay: Layout) -> Array:
    """Per parameter, the size the prior measures its move in: per body its nominal mass (at
    least 5% of the mean body's) times 1, ℓ, ℓ² for mass, first moments and inertias; friction
    and armature their nominal or 0.1 N·m(·s/rad, kg·m²), offsets 0.1 N·m."""
    B = len(lay.bodies)
    masses = nominal[: 10 * B : 10] if B else np.zeros(0)
    floor = 0.05 * max(float(np.mean(np.abs(masses))) if B else 1.0, 1e-3)
    out = np.empty(lay.size)
    for b in range(B):
        m = max(abs(float(nominal[10 * b])), floor)
        out[10 * b : 10 * b + 10] = m * np.array([1.0] + [LENGTH_SCALE] * 3
                                                 + [LENGTH_SCALE**2] * 6)  # fmt: skip
    tail = slice(lay.n_inertial, lay.size)
    out[tail] = np.maximum(np.abs(nominal[tail]), 0.1)
    return out


def unexcited(result: Fit, lay: Layout) -> list[str]:
    """The parameters the data do not see: their direction lies mostly outside the identifiable
    subspace (they are kept near the nominal by the prior)."""
    seen = np.linalg.norm(result.basis, axis=0)
    names = lay.names()
    return [names[i] for i in np.flatnonzero(seen < UNEXCITED)]


def physical_fit(result: Fit, lay: Layout, prior_weight: float = PRIOR_WEIGHT) -> PhysicalFit:
    """The physical parameters that best fit the data of ``result`` (an unconstrained
    :func:`~smc_pin.dynamics.parameters.fit`), with a prior of weight ``prior_weight`` toward
    ``result.nominal`` where the data see nothing (see the module's docstring)."""
    import cvxpy as cp

    unconstrained = result.unconstrained if result.unconstrained is not None else result.parameters
    A, nominal, B = result.whitened, result.nominal, len(lay.bodies)
    D = 1.0 / scales(nominal, lay)  # the problem is solved in z = D π: every entry near 1
    Az = A / D[None, :]
    _, s, Vt = np.linalg.svd(Az)
    null = Vt[int(np.sum(s > 1e-8 * s[0])) :] if s.size else np.eye(lay.size)
    lam = np.sqrt(prior_weight * max(result.n_equations, 1))
    # the objective divided by its data term's largest curvature (the optimum is the same): a
    # noise-free log's weights are huge, and the solver's tolerances are relative to 1
    unit = float(s[0]) if s.size and s[0] > 0 else 1.0
    Az, lam = Az / unit, lam / unit
    z = cp.Variable(lay.size)
    x = cp.multiply(1.0 / D, z)
    constraints = [z[np.flatnonzero(nonnegative(lay))] >= 0] if nonnegative(lay).any() else []
    for b in range(B):
        constraints.append(_pseudo_inertia_expression(x[10 * b : 10 * b + 10], cp) >> 0)
    data = Az @ z - (A @ unconstrained) / unit
    prior = null @ (z - D * nominal)
    problem = cp.Problem(cp.Minimize(cp.sum_squares(data) + lam**2 * cp.sum_squares(prior)),
                         constraints)  # fmt: skip
    try:
        problem.solve(solver="CLARABEL")
    except cp.SolverError as exc:
        return PhysicalFit(unconstrained.copy(), float("nan"), unexcited(result, lay), False,
                           f"the conic solver failed: {exc}")  # fmt: skip
    if z.value is None:
        return PhysicalFit(unconstrained.copy(), float("nan"), unexcited(result, lay), False,
                           f"the conic solver ended {problem.status}")  # fmt: skip
    params = np.asarray(z.value, dtype=np.float64) / D
    for b in range(B):
        params[10 * b : 10 * b + 10] = nearest_physical_body(params[10 * b : 10 * b + 10])
    signed = nonnegative(lay)
    params[signed] = np.maximum(params[signed], 0.0)
    moved = A @ (params - unconstrained)
    return PhysicalFit(
        parameters=params, cost_increase=float(moved @ moved) / max(result.weighted_ssr, 1e-300),
        unexcited=unexcited(result, lay), converged=problem.status == "optimal",
        message=str(problem.status),
    )  # fmt: skip


def _pseudo_inertia_expression(p: Any, cp: Any) -> Any:
    """The pseudo-inertia of a body's ten parameters as a cvxpy expression (symmetric)."""
    m, hx, hy, hz, ixx, ixy, iyy, ixz, iyz, izz = (p[i] for i in range(10))
    half = 0.5 * (ixx + iyy + izz)
    rows = [[half - ixx, -ixy, -ixz, hx], [-ixy, half - iyy, -iyz, hy],
            [-ixz, -iyz, half - izz, hz], [hx, hy, hz, m]]  # fmt: skip
    return cp.bmat([[cp.reshape(e, (1, 1), order="F") for e in row] for row in rows])
