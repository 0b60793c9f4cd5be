"""Rotational inertias and body parameters: what makes one physical, and Pinocchio's conversion
that also takes a massless body."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from smc_pin.dynamics.interface import Array

#: kg·m²: a principal moment (or triangle slack) this far below 0 is round-off, physical (a
#: published URDF has a 1e-7 kg·m² antenna at −3.5e-8)
ROUND_OFF = 1e-7


def inertia_problem(I: Array) -> str:
    """Why a rotational inertia about the COM is not physical, or ``""``: it must be positive
    semi-definite and its principal moments must satisfy the triangle inequality, each to
    ``ROUND_OFF`` (a body on the boundary within round-off is physical)."""
    if not np.all(np.isfinite(I)):
        return "is not finite"
    eig = np.linalg.eigvalsh(0.5 * (I + I.T))
    tol = ROUND_OFF * max(1.0, float(np.abs(eig).max()))
    if eig[0] < -tol:
        return f"is not positive semi-definite (principal moments {moments(eig)} kg·m²)"
    a, b, c = eig
    if a + b < c - tol:
        return (
            f"violates the triangle inequality: principal moments {moments(eig)} kg·m², "
            f"{a:.4g} + {b:.4g} < {c:.4g}"
        )
    return ""


def inertia_from_parameters(params: Array) -> pin.Inertia:
    """``pin.Inertia.FromDynamicParameters`` that also takes a massless body (its COM is then
    undefined and Pinocchio's conversion gives NaN): zero mass, the rotational inertia kept."""
    if params[0] > 0:
        return pin.Inertia.FromDynamicParameters(params)
    ixx, ixy, iyy, ixz, iyz, izz = params[4:]
    rotational = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    return pin.Inertia(0.0, np.zeros(3), rotational)


def moments(eig: Array) -> str:
    """Values as the messages show them: ``a, b, c``."""
    return ", ".join(f"{x:.4g}" for x in eig)
