"""Small dense linear algebra written out symbolically, for generated C on hot paths."""
from __future__ import annotations

import casadi as ca


def ldl_solve(A: ca.SX, b: ca.SX) -> ca.SX:
    """x with A x = b for a symmetric positive definite A, by A = L diag(d) Lᵀ (no pivoting,
    no square roots): about n³/6 + n² operations, against several times that for
    ``casadi.solve``'s symbolic QR.  Only the lower triangle of A is read.  ``b`` may have
    several columns (one factorisation for all)."""
    if b.shape[1] != 1:
        L, d = _ldl_factor(A)
        return ca.horzcat(*[_ldl_back(L, d, b[:, j]) for j in range(b.shape[1])])
    L, d = _ldl_factor(A)
    return _ldl_back(L, d, b)


def _ldl_factor(A):
    n = A.shape[0]
    L = [[None] * n for _ in range(n)]
    d = [None] * n
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s = s - L[j][k] * L[j][k] * d[k]
        d[j] = s
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s = s - L[i][k] * L[j][k] * d[k]
            L[i][j] = s / d[j]
    return L, d


def _ldl_back(L, d, b):
    n = len(d)
    y = [None] * n
    for i in range(n):                       # L y = b
        s = b[i]
        for k in range(i):
            s = s - L[i][k] * y[k]
        y[i] = s
    x = [None] * n
    for i in reversed(range(n)):             # diag(d) Lᵀ x = y
        s = y[i] / d[i]
        for k in range(i + 1, n):
            s = s - L[k][i] * x[k]
        x[i] = s
    return ca.vertcat(*x)
