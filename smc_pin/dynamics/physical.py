"""Physically consistent identification: the parameters the data ask for, among robots that can
exist.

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

from smc_pin.dynamics.interface import Array
from smc_pin.dynamics.parameters import Fit, Layout, nonnegative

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
