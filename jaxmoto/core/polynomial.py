"""Characteristic polynomials and Routh-Hurwitz counts, in pure jnp (no LAPACK).

Why: counting right-half-plane eigenvalues from the characteristic polynomial needs no
eigenvalue solver, so it runs inside ``lax`` loops and on a GPU (where JAX's ``eig`` is a
one-matrix-at-a-time cuSOLVER call), and it avoids the LAPACK custom calls, which we have seen
hang XLA's CPU runtime inside larger programs.

* :func:`poly_det` -- the determinant of a matrix whose entries are polynomials in the Laplace
  variable lambda and the speed U, by Laplace expansion over column subsets with each minor
  computed once.  Polynomials are sparse ``{(a, b): coefficient}`` dicts of lambda^a U^b, so
  coefficients that are structurally zero cost nothing at trace time.  A model's
  ``det E(lambda, U)`` is a positive multiple of its characteristic polynomial, computed once
  per design; afterwards each speed costs one Horner evaluation per coefficient
  (:func:`charpoly_at_speed`).
* :func:`routh_count` -- the number of roots with positive real part: sign changes in the first
  column of the Routh array.
* :func:`sturm_positive_roots` -- the number of distinct positive real roots (a Sturm
  sequence), which with the Routh count separates divergent (a real root in the right
  half-plane) from oscillatory (a complex pair there) points: :func:`rhp_counts`.
* :func:`hurwitz_determinant` -- the Hurwitz determinant Delta_k, a polynomial in the
  coefficients; Delta_(n-1) changes sign where a complex pair crosses the imaginary axis, and
  the constant coefficient where a real root does, which makes both smooth functions of speed
  to refine stability boundaries on.

The scalar recurrences are written on Python lists of scalars rather than small arrays: under
a double vmap XLA then fuses each one into a single elementwise loop (about 10x faster than
the array form on CPU).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

__all__ = [
    "charpoly_at_speed",
    "hurwitz_determinant",
    "poly_det",
    "poly_det_support",
    "rhp_counts",
    "routh_count",
    "routh_first_column",
    "sturm_positive_roots",
]


def _pmul(a: dict, b: dict) -> dict:
    out: dict = {}
    for (i, j), x in a.items():
        for (k, l), y in b.items():
            key = (i + k, j + l)
            out[key] = out[key] + x * y if key in out else x * y
    return out


def _padd(a: dict, b: dict, sign: float) -> dict:
    out = dict(a)
    for key, y in b.items():
        out[key] = out[key] + sign * y if key in out else sign * y
    return out


def poly_det(E, lam_degree: int, u_degree: int):
    """Determinant of an n x n matrix of polynomials in lambda and U, as a dense array.

    ``E[i][j]`` is a dict ``{(a, b): coefficient of lambda^a U^b}`` (absent keys are zero).
    Returns ``Q`` of shape ``(lam_degree + 1, u_degree + 1)``: ``det E = sum Q[a, b] lambda^a U^b``
    (terms beyond the given degrees, known to vanish, are dropped).
    """
    n = len(E)
    memo: dict = {}

    def minor(k, cols):  # determinant of rows k.. and the columns in ``cols``
        if k == n:
            return {(0, 0): 1.0}
        if cols not in memo:
            total: dict = {}
            for idx, j in enumerate(cols):
                if E[k][j]:
                    sub = minor(k + 1, cols[:idx] + cols[idx + 1 :])
                    total = _padd(total, _pmul(E[k][j], sub), -1.0 if idx % 2 else 1.0)
            memo[cols] = total
        return memo[cols]

    d = minor(0, tuple(range(n)))
    ref = next(iter(d.values()))
    zero = jnp.zeros_like(ref)
    rows = [jnp.stack([zero + d.get((a, b), 0.0) for b in range(u_degree + 1)]) for a in range(lam_degree + 1)]
    return jnp.stack(rows)


def poly_det_support(K, lam_degree: int, u_degree: int) -> np.ndarray:
    """Structural support of :func:`poly_det`: ``K[i][j]`` the set of keys ``(a, b)`` of ``E[i][j]``;
    ``S[a, b]`` is False where every term of the expansion misses ``lambda^a U^b`` (a coefficient
    that is zero whatever the values; True may still cancel to zero).  Host-side, static."""
    n = len(K)
    memo: dict = {}

    def minor(k, cols):
        if k == n:
            return {(0, 0)}
        if cols not in memo:
            memo[cols] = {(a + c, b + d) for idx, j in enumerate(cols) for (a, b) in K[k][j]
                          for (c, d) in minor(k + 1, cols[:idx] + cols[idx + 1 :])}  # fmt: skip
        return memo[cols]

    S = np.zeros((lam_degree + 1, u_degree + 1), bool)
    for a, b in minor(0, tuple(range(n))):
        if a <= lam_degree and b <= u_degree:
            S[a, b] = True
    return S


def charpoly_at_speed(Q, U):
    """Characteristic-polynomial coefficients at speed ``U``, highest power of lambda first.

    ``Q[a, b]`` from :func:`poly_det`; each coefficient is a Horner evaluation in U.
    """
    coeff = Q[:, -1]
    for b in range(Q.shape[1] - 2, -1, -1):
        coeff = coeff * U + Q[:, b]
    return coeff[::-1]


def routh_first_column(c):
    """First column of the Routh array of ``c[0] s^n + ... + c[n]`` (``c[0] > 0``), normalised by
    ``c[0]`` (a list of ``n + 1`` scalars, the first 1).

    A zero pivot (a root on the imaginary axis) is replaced by a tiny positive number (the
    epsilon method), which counts such roots as stable.  Entry ``k >= 1`` is
    ``Delta_k / Delta_(k-1)`` (Hurwitz determinants of the normalised polynomial), so the product
    of entries ``1..k`` is ``Delta_k / c[0]^k``.  Magnitudes stay within float64 range for the
    models here (coefficients up to ~(1000 1/s)^6), so no rescaling is done.
    """
    n = c.shape[-1] - 1
    cs = [c[i] / c[0] for i in range(n + 1)]
    width = n // 2 + 1
    r0 = cs[0::2] + [0.0] * (width - len(cs[0::2]))
    r1 = cs[1::2] + [0.0] * (width - len(cs[1::2]))
    first = [r0[0], r1[0]]
    for _ in range(n - 1):
        piv = jnp.where(r1[0] == 0, 1e-300, r1[0])
        f = r0[0] / piv
        nxt = [r0[j + 1] - f * r1[j + 1] for j in range(width - 1)] + [0.0]
        r0, r1 = [piv, *r1[1:]], nxt
        first.append(nxt[0])
    return first


def routh_count(c):
    """Number of roots of ``c[0] s^n + ... + c[n]`` (``c[0] > 0``) with positive real part:
    sign changes in the first column of the Routh array (:func:`routh_first_column`; an entry
    exactly 0 counts as positive, so that a root on the imaginary axis -- a structural zero
    eigenvalue, say -- is counted as stable)."""
    s = jnp.stack([x >= 0 for x in routh_first_column(c)])
    return jnp.sum(s[1:] != s[:-1])


def sturm_positive_roots(c):
    """Number of distinct real roots in (0, inf) of ``c[0] s^n + ... + c[n]`` (``c[0] > 0``).

    Sturm sequence ``p0 = p``, ``p1 = p'``, ``p_(k+1) = -rem(p_(k-1), p_k)`` in the generic case
    where each remainder drops the degree by one (a near-degenerate sequence -- nearly repeated
    roots -- is where this and any eigenvalue solver become unreliable alike); the count is the
    sign variations at 0 minus those at infinity.  Each remainder is rescaled by the modulus of
    its leading coefficient (a positive factor: signs kept).
    """
    n = c.shape[-1] - 1
    a = [c[i] / c[0] for i in range(n + 1)]
    b = [a[i] * (n - i) for i in range(n)]
    at_zero, at_inf = [a[-1], b[-1]], [a[0], b[0]]
    for _ in range(n - 1):
        alpha = a[0] / b[0]
        beta = (a[1] - alpha * b[1]) / b[0]
        bp = [*b, 0.0]
        r = [beta * bp[j + 1] + alpha * bp[j + 2] - a[j + 2] for j in range(len(a) - 2)]
        inv = 1.0 / jnp.abs(r[0])
        r = [x * inv for x in r]
        a, b = b, r
        at_zero.append(r[-1])
        at_inf.append(r[0])
    v0 = jnp.stack([x > 0 for x in at_zero])
    vi = jnp.stack([x > 0 for x in at_inf])
    return jnp.maximum(jnp.sum(v0[1:] != v0[:-1]) - jnp.sum(vi[1:] != vi[:-1]), 0)


def rhp_counts(c):
    """``(n_rhp, n_real_rhp)``: roots with positive real part (Routh) and, of those, real ones (Sturm)."""
    n = routh_count(c)
    r = jnp.minimum(sturm_positive_roots(c).astype(n.dtype), n)
    return n, r


def hurwitz_determinant(c, k: int):
    """Hurwitz determinant Delta_k of ``c[0] s^n + ... + c[n]``: leading k x k minor of the Hurwitz
    matrix ``H[i, j] = c[2 j - i + 1]`` (zero outside 0..n).  A polynomial in the coefficients
    (no division), so a smooth function of speed."""
    n = c.shape[-1] - 1

    def h(i, j):
        m = 2 * j - i + 1
        return {(0, 0): c[m]} if 0 <= m <= n else {}

    E = [[h(i, j) for j in range(k)] for i in range(k)]
    return poly_det(E, 0, 0)[0, 0]
