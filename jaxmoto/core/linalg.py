"""Small dense linear algebra in unrolled jnp: no LAPACK call inside compiled kernels.

Why: LAPACK's ``getrf``/``geev`` custom calls have hung XLA's CPU runtime when they share a
program with a ``while_loop``, and the unrolled forms run unchanged on a GPU.  The matrices are
small (n <= 8 or so) and, where solved, have a positive-definite symmetric part (the models'
mass matrices, a validity rule), for which elimination without pivoting is stable.
"""

from __future__ import annotations

import jax.numpy as jnp

__all__ = ["det_small", "positive_definite", "solve_no_pivot", "solve_small"]


def det_small(A):
    """Determinant of a small (n <= 4) matrix by cofactor expansion: pure arithmetic, no LAPACK."""
    n = A.shape[-1]
    if n == 1:
        return A[..., 0, 0]
    total = 0.0
    for j in range(n):
        minor = jnp.delete(jnp.delete(A, 0, axis=-2), j, axis=-1)
        total = total + (-1) ** j * A[..., 0, j] * det_small(minor)
    return total


def solve_small(A, B):
    """``A^-1 B`` for a small matrix via the adjugate.

    LAPACK-free on purpose: the ``getrf``/``geev`` custom calls have hung XLA's CPU runtime inside
    larger programs, and this keeps the kernels portable to GPUs.  For the positive-definite
    mass matrices here (condition number ~1e3) the adjugate loses only ~cond * eps.
    """
    n = A.shape[-1]
    cof = jnp.stack(
        [
            jnp.stack([(-1) ** (i + j) * det_small(jnp.delete(jnp.delete(A, i, 0), j, 1)) for j in range(n)])
            for i in range(n)
        ]
    )
    return (cof.T @ B) / det_small(A)


def positive_definite(M):
    """Whether the symmetric part of M is positive definite: every pivot of an unrolled LDL^T > 0."""
    S = 0.5 * (M + M.T)
    n = S.shape[0]
    rows = [[S[i, j] for j in range(n)] for i in range(n)]
    ok = jnp.asarray(True)
    for k in range(n):
        piv = rows[k][k]
        ok = ok & (piv > 0)
        safe = jnp.where(piv > 0, piv, 1.0)
        for i in range(k + 1, n):
            f = rows[i][k] / safe
            rows[i] = [rows[i][j] - f * rows[k][j] for j in range(n)]
    return ok


def solve_no_pivot(M, B):
    """``M^-1 B`` by Gaussian elimination without pivoting, unrolled in jnp (no LAPACK call: it has
    hung XLA's CPU runtime inside larger programs, and this runs on any backend).  Stable for the
    matrices it is used on, whose symmetric part is positive definite (the validity rule)."""
    n = M.shape[0]
    a = [[M[i, j] for j in range(n)] for i in range(n)]
    b = [B[i] for i in range(n)]
    for k in range(n):
        for i in range(k + 1, n):
            f = a[i][k] / a[k][k]
            a[i] = [a[i][j] - f * a[k][j] for j in range(n)]
            b[i] = b[i] - f * b[k]
    x = [None] * n
    for i in range(n - 1, -1, -1):
        acc = b[i]
        for j in range(i + 1, n):
            acc = acc - a[i][j] * x[j]
        x[i] = acc / a[i][i]
    return jnp.stack(x)
