"""Characteristic polynomials and Routh-Hurwitz counts, in pure jnp (no LAPACK).

Why: counting right-half-plane eigenvalues from the characteristic polynomial needs no
eigenvalue solver, so it runs inside ``lax`` loops (boundary bisection) and on a GPU, where
JAX's ``eig`` is either unavailable or a one-matrix-at-a-time cuSOLVER call, and it avoids the
LAPACK ``geev`` custom call, which we have seen hang XLA's CPU runtime when called inside a
vmapped ``while_loop``.

* :func:`charpoly` -- Householder reduction to upper Hessenberg form (backward stable), then La
  Budde's recurrence for the characteristic polynomial of a Hessenberg matrix, O(n^3).
* :func:`routh_count` -- the number of roots with positive real part: sign changes in the first
  column of the Routh array.  A zero pivot (a root on the imaginary axis, or a degenerate
  array) is replaced by a tiny positive number (the epsilon method), which counts roots on the
  axis as stable.  The polynomial is first rescaled, ``s -> sigma s`` with ``sigma`` the
  geometric size of its roots, so the array stays within floating-point range.
"""

from __future__ import annotations

import jax.numpy as jnp

__all__ = ["charpoly", "hessenberg", "routh_count"]


def hessenberg(A):
    """Upper Hessenberg matrix similar to ``A`` (Householder reflections; static size n <= ~10)."""
    n = A.shape[-1]
    H = A
    for k in range(n - 2):
        x = H[k + 1 :, k]
        alpha = jnp.linalg.norm(x)
        sign = jnp.where(x[0] >= 0, 1.0, -1.0)
        v = x.at[0].add(sign * alpha)
        vnorm2 = jnp.dot(v, v)
        # A zero column needs no reflection (v = 0); avoid dividing by zero.
        beta = jnp.where(vnorm2 > 0, 2.0 / jnp.where(vnorm2 > 0, vnorm2, 1.0), 0.0)
        # H <- P H P with P = I - beta v v^T acting on rows/columns k+1..n-1.
        sub = H[k + 1 :, :]
        sub = sub - beta * jnp.outer(v, v @ sub)
        H = H.at[k + 1 :, :].set(sub)
        sub = H[:, k + 1 :]
        sub = sub - beta * jnp.outer(sub @ v, v)
        H = H.at[:, k + 1 :].set(sub)
    return H


def charpoly(A):
    """Coefficients ``c`` of ``det(s I - A) = c[0] s^n + c[1] s^(n-1) + ... + c[n]``, ``c[0] = 1``.

    Highest degree first (``numpy.polyval`` order).  La Budde's recurrence on the Hessenberg form
    ``H``: ``p_0 = 1``, ``p_k = (s - h_kk) p_(k-1) - sum_i h_ik (prod_(m=i+1..k) h_(m,m-1)) p_(i-1)``.
    """
    H = hessenberg(A)
    n = H.shape[-1]
    # p[k] holds p_k with coefficients highest first, padded on the left to length n + 1.
    p = [jnp.zeros(n + 1, H.dtype).at[n].set(1.0)]
    for k in range(1, n + 1):
        hk = H[k - 1, k - 1]
        # (s - hk) p_(k-1): shift left by one (multiply by s), subtract hk p_(k-1).
        prev = p[k - 1]
        acc = jnp.roll(prev, -1) - hk * prev
        prod = 1.0
        for i in range(k - 1, 0, -1):
            prod = prod * H[i, i - 1]
            acc = acc - H[i - 1, k - 1] * prod * p[i - 1]
        p.append(acc)
    return p[n]


def routh_count(c):
    """Number of roots of ``c[0] s^n + ... + c[n]`` (``c[0] > 0``) with positive real part."""
    n = c.shape[-1] - 1
    c = c / c[0]
    # Rescale s -> sigma s: coefficient k gets sigma^-k; sigma = |c_n|^(1/n) balances the
    # constant term against the leading one (positive scaling keeps the count).
    mag = jnp.abs(c[1:])
    logs = jnp.where(mag > 0, jnp.log(jnp.where(mag > 0, mag, 1.0)) / jnp.arange(1, n + 1, dtype=c.dtype), -jnp.inf)
    log_sigma = jnp.max(logs)
    log_sigma = jnp.where(jnp.isfinite(log_sigma), log_sigma, 0.0)
    c = c * jnp.exp(-log_sigma * jnp.arange(n + 1, dtype=c.dtype))
    width = n // 2 + 1
    r0 = jnp.zeros(width, c.dtype).at[: (n + 2) // 2].set(c[0::2])
    r1 = jnp.zeros(width, c.dtype).at[: (n + 1) // 2].set(c[1::2])
    tiny = 1e-14  # epsilon method; the scaled coefficients are O(1)
    first = [r0[0], jnp.where(r1[0] == 0, tiny, r1[0])]
    r1 = r1.at[0].set(first[1])
    for _ in range(n - 1):
        piv = r1[0]
        nxt = (piv * jnp.roll(r0, -1) - r0[0] * jnp.roll(r1, -1)) / piv
        nxt = nxt.at[-1].set(0.0)
        nxt = nxt.at[0].set(jnp.where(nxt[0] == 0, tiny, nxt[0]))
        r0, r1 = r1, nxt
        first.append(nxt[0])
    col = jnp.stack(first)
    return jnp.sum(jnp.signbit(col[1:]) != jnp.signbit(col[:-1]))
