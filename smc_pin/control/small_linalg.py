"""Linear algebra on the tiny matrices of the identifier (n_p × n_p, n_p = 1 + k ≤ n).

numpy's general-purpose ``linalg`` wrappers cost 10–20 µs a call on a 2 × 2 matrix, more than the
arithmetic; these work on Python floats and cost a few µs.
"""

from __future__ import annotations

import math

import numpy as np


def cholesky_solve(A: list[list[float]], b: list[float]) -> list[float] | None:
    """Solve A x = b for a symmetric positive definite A; None if A is not (numerically) SPD.

    Closed forms for n = 1 and 2 (one unknown disturbance channel: the paper's case), Cholesky
    otherwise; the same criterion (positive pivots) everywhere.
    """
    n = len(b)
    if n == 1:
        return [b[0] / A[0][0]] if A[0][0] > 0.0 else None
    if n == 2:
        a, c, d = A[0][0], A[0][1], A[1][1]
        det = a * d - c * c
        if not (a > 0.0 and det > 0.0):
            return None
        return [(d * b[0] - c * b[1]) / det, (a * b[1] - c * b[0]) / det]
    L = [[0.0] * n for _ in range(n)]
    for i in range(n):
        for j in range(i + 1):
            s = A[i][j] - sum(L[i][k] * L[j][k] for k in range(j))
            if i == j:
                if not s > 0.0:
                    return None
                L[i][i] = math.sqrt(s)
            else:
                L[i][j] = s / L[j][j]
    y = [0.0] * n
    for i in range(n):
        y[i] = (b[i] - sum(L[i][k] * y[k] for k in range(i))) / L[i][i]
    x = [0.0] * n
    for i in reversed(range(n)):
        x[i] = (y[i] - sum(L[k][i] * x[k] for k in range(i + 1, n))) / L[i][i]
    return x


def equilibrated_rcond(A: list[list[float]]) -> float:
    """Reciprocal condition number of Φ from A = ΦᵀΦ, with Φ's columns scaled to unit norm.

    That is sqrt(λ_min / λ_max) of D A D, D = diag(A)^(-1/2): the cosine-based measure of how
    nearly collinear the columns are, whatever their units. Closed form for 2 × 2.
    """
    if len(A) == 1:
        return 1.0
    if len(A) == 2:
        c = min(abs(A[0][1]) / math.sqrt(A[0][0] * A[1][1]), 1.0)
        return math.sqrt((1.0 - c) / (1.0 + c))
    M = np.array(A)
    d = np.sqrt(np.diag(M))
    w = np.linalg.eigvalsh(M / np.outer(d, d))
    return math.sqrt(max(float(w[0]), 0.0) / float(w[-1]))
