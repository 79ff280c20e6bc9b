"""Characteristic polynomials and Routh-Hurwitz counts, in pure jnp (no LAPACK).

Why: counting right-half-plane eigenvalues from the characteristic polynomial needs no
eigenvalue solver, so it runs inside ``lax`` loops (boundary bisection) and on a GPU, where
JAX's ``eig`` is either unavailable or a one-matrix-at-a-time cuSOLVER call, and it avoids the
LAPACK ``geev`` custom call, which we have seen hang XLA's CPU runtime when called inside a
vmapped ``while_loop``.

* :func:`charpoly` -- Householder reduction to upper Hessenberg form (backward stable), then La
  Budde's recurrence for the characteristic polynomial of a Hessenberg matrix, O(n^3).
* :func:`poly_det` -- the determinant of a matrix whose entries are polynomials in the Laplace
  variable lambda and the speed U (Leibniz expansion with 2-D polynomial products).  A model's
  ``det E(lambda, U)`` is a positive multiple of its characteristic polynomial, computed once per
  design: afterwards each speed costs one Horner evaluation per coefficient
  (:func:`charpoly_at_speed`), so classifying 200 speeds costs little more than the counts.
* :func:`sturm_positive_roots` -- the number of distinct positive real roots (a Sturm sequence),
  which with the Routh count separates divergent (a real root in the right half-plane) from
  oscillatory (a complex pair there) points: :func:`rhp_counts`.
* :func:`routh_count` -- the number of roots with positive real part: sign changes in the first
  column of the Routh array.  A zero pivot (a root on the imaginary axis, or a degenerate
  array) is replaced by a tiny positive number (the epsilon method), which counts roots on the
  axis as stable.  The polynomial is first rescaled, ``s -> sigma s`` with ``sigma`` the
  geometric size of its roots, so the array stays within floating-point range.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

__all__ = [
    "charpoly",
    "charpoly_at_speed",
    "hessenberg",
    "poly_det",
    "rhp_counts",
    "routh_count",
    "sturm_positive_roots",
]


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
    c = _balance(c)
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


def _polymul2(a, b):
    """Product of two bivariate polynomials given as coefficient arrays ``[i, j]`` of x^i y^j.

    One static scatter-add of the outer product (the index map is computed in NumPy at trace
    time), which keeps the traced program small.
    """
    (na, ma), (nb, mb) = a.shape, b.shape
    rows, cols = na + nb - 1, ma + mb - 1
    i, j, k, l = np.meshgrid(np.arange(na), np.arange(ma), np.arange(nb), np.arange(mb), indexing="ij")
    target = ((i + k) * cols + (j + l)).ravel()
    prod = (a[:, :, None, None] * b[None, None, :, :]).ravel()
    return jnp.zeros(rows * cols, prod.dtype).at[target].add(prod).reshape(rows, cols)


def poly_det(E, lam_degree=None):
    """Determinant of a matrix of bivariate polynomials.

    ``E[i, j, a, b]`` is the coefficient of ``lambda^a U^b`` in entry (i, j) (n <= 4).  Returns
    ``Q[a, b]``, the coefficients of ``det E`` (``lam_degree + 1`` rows if given: higher powers of
    lambda, known to vanish, are dropped).
    """
    import itertools

    n = E.shape[0]
    total = None
    for perm in itertools.permutations(range(n)):
        sign = 1.0
        for i in range(n):
            for j in range(i + 1, n):
                if perm[i] > perm[j]:
                    sign = -sign
        term = E[0, perm[0]]
        for i in range(1, n):
            term = _polymul2(term, E[i, perm[i]])
        term = sign * term
        total = term if total is None else total + term
    return total if lam_degree is None else total[: lam_degree + 1]


def charpoly_at_speed(Q, U):
    """Characteristic-polynomial coefficients at speed ``U``, highest power of lambda first.

    ``Q[a, b]`` from :func:`poly_det`; each coefficient is a Horner evaluation in U.
    """
    coeff = Q[:, -1]
    for b in range(Q.shape[1] - 2, -1, -1):
        coeff = coeff * U + Q[:, b]
    return coeff[::-1]


def _balance(c):
    """Monic, with s -> sigma s so that the coefficients are O(1) (positive scaling: counts kept)."""
    n = c.shape[-1] - 1
    c = c / c[0]
    mag = jnp.abs(c[1:])
    k = jnp.arange(1, n + 1, dtype=c.dtype)
    logs = jnp.where(mag > 0, jnp.log(jnp.where(mag > 0, mag, 1.0)) / k, -jnp.inf)
    log_sigma = jnp.max(logs)
    log_sigma = jnp.where(jnp.isfinite(log_sigma), log_sigma, 0.0)
    return c * jnp.exp(-log_sigma * jnp.arange(n + 1, dtype=c.dtype))


def sturm_positive_roots(c):
    """Number of distinct real roots in (0, inf) of ``c[0] s^n + ... + c[n]`` (``c[0] > 0``).

    Sturm sequence ``p0 = p``, ``p1 = p'``, ``p_(k+1) = -rem(p_(k-1), p_k)`` in the generic case
    where each remainder drops the degree by one (a near-degenerate sequence -- nearly repeated
    roots -- is where this and any eigenvalue solver become unreliable alike); count = sign
    variations at 0 minus at infinity.  Each member is rescaled by its largest coefficient.
    """
    c = _balance(c)
    n = c.shape[-1] - 1
    seq = [c, c[:-1] * jnp.arange(n, 0, -1, dtype=c.dtype)]
    for _ in range(n - 1):
        a, b = seq[-2], seq[-1]  # deg(a) = deg(b) + 1
        alpha = a[0] / b[0]
        beta = (a[1] - alpha * b[1]) / b[0]
        bpad = jnp.concatenate([b, jnp.zeros(1, b.dtype)])
        r = a[2:] - alpha * bpad[2:] - beta * bpad[1:-1]
        r = -r
        r = r / jnp.maximum(jnp.max(jnp.abs(r)), 1e-300)
        seq.append(r)
    at_zero = jnp.stack([q[-1] for q in seq])
    at_inf = jnp.stack([q[0] for q in seq])

    def variations(v):
        nz = v != 0
        s = jnp.sign(v)
        # Compare each nonzero sign with the previous nonzero sign.
        last = jnp.zeros((), v.dtype)
        count = 0
        for i in range(v.shape[0]):
            flip = nz[i] & (last != 0) & (s[i] != last)
            count = count + flip.astype(jnp.int32)
            last = jnp.where(nz[i], s[i], last)
        return count

    return jnp.maximum(variations(at_zero) - variations(at_inf), 0)


def rhp_counts(c):
    """``(n_rhp, n_real_rhp)``: roots with positive real part (Routh) and, of those, real ones (Sturm)."""
    n = routh_count(c)
    r = jnp.minimum(sturm_positive_roots(c).astype(n.dtype), n)
    return n, r
