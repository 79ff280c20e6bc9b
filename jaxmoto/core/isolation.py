r"""Root isolation of the two boundary polynomials in speed, in the Bernstein basis (pure jnp).

Why.  A stability boundary is a speed where the number of right-half-plane eigenvalues changes.
With the characteristic polynomial ``c_0(U) lambda^n + ... + c_n(U)`` exact in U (its
coefficients are polynomials in U, :meth:`jaxmoto.LinearModel.charpoly_in_speed`), that can only
happen at a real root of one of two univariate polynomials in U:

* ``D0(U) = c_n(U)`` (``= det(-A) c_0``): a real eigenvalue passes through zero;
* ``D1(U) = Delta_(n-1)(c(U))``, the Hurwitz determinant, which by Orlando's formula is
  ``(-1)^(n(n-1)/2) c_0^(n-1) prod_(i<j) (lambda_i + lambda_j)``: it vanishes where two eigenvalues
  sum to zero, so where a complex pair crosses the imaginary axis (and where a pair ``+-r`` of
  real eigenvalues passes, which is no crossing: :mod:`jaxmoto.core.boundaries` checks the count).

Sampling either on a speed grid misses two roots that fall in one grid cell.  Here every root in
``[lo, hi]`` is isolated instead, whatever the grid:

1. Each ``c_j`` is written in the Bernstein basis of degree ``d`` on ``[lo, hi]``
   (:func:`bernstein_matrix`: the blossom of ``U^b`` at ``lo`` and ``hi``, a sum of positive
   terms for ``0 < lo < hi``, so the conversion itself cancels nothing).
2. ``D1``'s Bernstein coefficients, of degree ``(n-1) d``, come from the Laplace expansion of the
   Hurwitz matrix with products of Bernstein polynomials: in the scaled basis
   ``binom(d, i) b_i`` a product is a plain convolution (:func:`boundary_polynomials`).
3. Descartes' rule of signs in the Bernstein basis: the number of sign changes ``V`` of a
   polynomial's Bernstein coefficients on an interval bounds the number of its roots in the
   open interval, with the same parity.  ``V = 0``: no root; ``V = 1``: exactly one.  Otherwise
   the interval is halved by de Casteljau's algorithm (convex combinations: stable) and both
   halves are examined, depth first (:func:`isolate`), down to ``MAX_DEPTH`` halvings
   (``(hi - lo) / 2^MAX_DEPTH``, below 1e-10 m/s on a 60 m/s range), where an interval still
   showing ``V >= 2`` is kept as an unresolved cluster (a double root: a tangency, or two roots
   closer than that width).

The guarantee is exact in exact arithmetic (Descartes' bound never under-counts).  In floating
point the Bernstein coefficients carry the rounding of the expansion, a few ulps of the largest
term summed into each; a sign is wrong only where a coefficient is that small, i.e. where the
polynomial nearly vanishes on a whole interval, which the count check downstream then sees as
a root that changes nothing.  Exact zeros are counted as positive, which can only add sign
changes (more halving, never a missed root).
"""

from __future__ import annotations

import functools
from math import comb

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["MAX_DEPTH", "bernstein_matrix", "boundary_polynomials", "elevate", "isolate", "sign_changes"]


#: Halvings of ``[lo, hi]`` before an interval with ``V >= 2`` is kept as an unresolved cluster:
#: ``60 m/s / 2^40 = 5e-11 m/s``.
MAX_DEPTH = 40


@functools.lru_cache(maxsize=32)
def _blossom_weights(d: int) -> np.ndarray:
    """``W[b, i, k] = binom(i, k) binom(d - i, b - k) / binom(d, b)``: the Bernstein coefficient
    ``i`` (degree ``d``, interval ``[lo, hi]``) of ``U^b`` is ``sum_k W[b, i, k] hi^k lo^(b - k)``."""
    W = np.zeros((d + 1, d + 1, d + 1))
    for b in range(d + 1):
        for i in range(d + 1):
            for k in range(min(i, b) + 1):
                if b - k <= d - i:
                    W[b, i, k] = comb(i, k) * comb(d - i, b - k) / comb(d, b)
    return W


def bernstein_matrix(lo, hi, d: int):
    """``T[b, i]``: Bernstein coefficient ``i`` of ``U^b`` in degree ``d`` on ``[lo, hi]`` (m/s).

    A polynomial ``sum_b q_b U^b`` has the Bernstein coefficients ``q @ T``.  Every term is
    positive for ``0 <= lo < hi``.
    """
    b = np.arange(d + 1)[:, None]
    k = np.arange(d + 1)[None, :]
    below = k <= b
    P = jnp.where(below, hi ** k.astype(np.float64) * lo ** np.where(below, b - k, 0).astype(np.float64), 0.0)
    return jnp.einsum("bik,bk->bi", _blossom_weights(d), P)


def _scale(d: int) -> np.ndarray:
    return np.array([comb(d, i) for i in range(d + 1)], dtype=np.float64)


@functools.lru_cache(maxsize=256)
def _shift_index(m: int, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Static gather for a convolution: row ``i`` of ``g`` shifted right by ``i`` (length ``m + k - 1``)."""
    lag = np.arange(m + k - 1)[None, :] - np.arange(m)[:, None]
    inside = (lag >= 0) & (lag < k)
    return np.where(inside, lag, 0), inside


def _convolve(f, g):
    """Coefficients of the product of two polynomials given by coefficient vectors (any basis in
    which the product is a convolution: the scaled Bernstein basis).  One gather and one dot, so
    that the Hurwitz expansion traces to few operations (compile time)."""
    idx, inside = _shift_index(f.shape[-1], g.shape[-1])
    return f @ jnp.where(inside, g[idx], 0.0)


def boundary_polynomials(Q, lo, hi):
    """Bernstein coefficients on ``[lo, hi]`` of ``D0(U) = c_n(U)`` (degree ``d``) and of the
    Hurwitz determinant ``D1(U) = Delta_(n-1)(c(U))`` (degree ``(n - 1) d``).

    ``Q[a, b]``: coefficient of ``lambda^a U^b`` (:func:`jaxmoto.core.polynomial.poly_det`), so
    ``c_j(U) = sum_b Q[n - j, b] U^b``.  The coefficients are divided by the largest Bernstein
    coefficient of any ``c_j`` first (a positive factor: signs unchanged, magnitudes kept far
    from overflow).  One design; vmap for more.
    """
    n, d = Q.shape[0] - 1, Q.shape[1] - 1
    C = Q[::-1] @ bernstein_matrix(lo, hi, d)  # row j: c_j, highest power of lambda first
    C = C / jnp.max(jnp.abs(C))
    D0 = C[n]
    scaled = [C[j] * _scale(d) for j in range(n + 1)]
    k = n - 1
    memo: dict = {}

    def minor(r, cols):  # scaled-Bernstein coefficients of the minor of rows r.. and columns cols
        if r == k:
            return jnp.ones(1, dtype=C.dtype)
        if cols not in memo:
            total = None
            for idx, j in enumerate(cols):
                m = 2 * j - r + 1  # Hurwitz matrix H[r, j] = c_(2j - r + 1), zero outside 0..n
                if 0 <= m <= n:
                    term = _convolve(scaled[m], minor(r + 1, cols[:idx] + cols[idx + 1 :]))
                    term = -term if idx % 2 else term
                    total = term if total is None else total + term
            memo[cols] = jnp.zeros((k - r) * d + 1, dtype=C.dtype) if total is None else total
        return memo[cols]

    D1 = minor(0, tuple(range(k))) / _scale(k * d) if k > 0 else jnp.ones(1, dtype=C.dtype)
    return D0, D1


@functools.lru_cache(maxsize=64)
def _elevation(d: int, D: int) -> np.ndarray:
    """``E[i, j] = binom(d, j) binom(D - d, i - j) / binom(D, i)``: degree-``d`` Bernstein
    coefficients ``b`` are ``E @ b`` in degree ``D`` (positive weights summing to 1 per row)."""
    E = np.zeros((D + 1, d + 1))
    for i in range(D + 1):
        for j in range(max(0, i - (D - d)), min(d, i) + 1):
            E[i, j] = comb(d, j) * comb(D - d, i - j) / comb(D, i)
    return E


def elevate(b, D: int):
    """Bernstein coefficients ``b`` (last axis) of a polynomial of degree ``len(b) - 1`` written in
    degree ``D``: exact, and never more sign changes (degree elevation is variation diminishing)."""
    d = b.shape[-1] - 1
    return b if d == D else b @ _elevation(d, D).T


def sign_changes(b):
    """Sign changes of a coefficient vector (last axis), zeros counted as positive."""
    s = b >= 0
    return jnp.sum(s[..., 1:] != s[..., :-1], axis=-1)


@functools.lru_cache(maxsize=32)
def _subdivision(D: int) -> tuple[np.ndarray, np.ndarray]:
    """De Casteljau at 1/2 as two matrices: ``left = L @ b``, ``right = R @ b`` (positive entries)."""
    L = np.zeros((D + 1, D + 1))
    R = np.zeros((D + 1, D + 1))
    for i in range(D + 1):
        for j in range(i + 1):
            L[i, j] = comb(i, j) / 2.0**i
        for j in range(i, D + 1):
            R[i, j] = comb(D - i, j - i) / 2.0 ** (D - i)
    return L, R


def isolate(b, lo, hi, *, max_roots: int, max_depth: int = MAX_DEPTH, max_iter: int = 256):
    """Isolating intervals of the roots in ``(lo, hi)`` of the polynomial with Bernstein
    coefficients ``b`` on ``[lo, hi]`` (depth-first halving; see the module docstring).

    Returns ``(a, z, sign_a, resolved, n_found, n_open)``: the first ``max_roots`` intervals
    ``[a, z]`` in increasing order (NaN-padded), each holding exactly one root (``resolved``
    True) or an unresolved cluster (False: ``MAX_DEPTH`` halvings and still ``V >= 2``);
    ``sign_a`` the sign of the polynomial at ``a`` (from its first Bernstein coefficient, +1 for
    0); ``n_found`` the intervals found (more than ``max_roots``: the rest are not returned);
    ``n_open`` the intervals left unexamined when ``max_iter`` halvings were spent (0 unless the
    budget ran out).  One polynomial; vmap for more (a ``while_loop``: no LAPACK inside).
    """
    D = b.shape[-1] - 1
    Lm, Rm = _subdivision(D)
    S = max_depth + 2
    dtype = b.dtype
    stack_b = jnp.zeros((S, D + 1), dtype).at[0].set(b)
    stack_lo = jnp.zeros(S, dtype).at[0].set(lo)
    stack_hi = jnp.zeros(S, dtype).at[0].set(hi)
    stack_depth = jnp.zeros(S, jnp.int32)
    nan = jnp.full(max_roots, jnp.nan, dtype)
    state = (stack_b, stack_lo, stack_hi, stack_depth, jnp.int32(1), nan, nan, jnp.ones(max_roots, dtype),
             jnp.zeros(max_roots, bool), jnp.int32(0), jnp.int32(0))  # fmt: skip

    def cond(state):
        return (state[4] > 0) & (state[10] < max_iter)

    def body(state):
        sb, slo, shi, sdep, sp, out_a, out_z, out_s, out_ok, found, it = state
        top = sp - 1
        c, a, z, dep = sb[top], slo[top], shi[top], sdep[top]
        V = sign_changes(c)
        deep = dep >= max_depth
        record = (V == 1) | ((V >= 2) & deep)
        split = (V >= 2) & ~deep
        slot = jnp.arange(max_roots, dtype=jnp.int32) == found
        keep = record & slot
        out_a = jnp.where(keep, a, out_a)
        out_z = jnp.where(keep, z, out_z)
        out_s = jnp.where(keep, jnp.where(c[0] >= 0, 1.0, -1.0), out_s)
        out_ok = jnp.where(keep, V == 1, out_ok)
        found = found + record.astype(jnp.int32)
        mid = 0.5 * (a + z)
        left, right = Lm @ c, Rm @ c
        # Split: the right half goes where the popped interval was, the left half on top of it
        # (examined next, so that intervals come out in increasing speed).
        sb = jnp.where(split, sb.at[top].set(right).at[top + 1].set(left), sb)
        slo = jnp.where(split, slo.at[top].set(mid).at[top + 1].set(a), slo)
        shi = jnp.where(split, shi.at[top].set(z).at[top + 1].set(mid), shi)
        sdep = jnp.where(split, sdep.at[top].set(dep + 1).at[top + 1].set(dep + 1), sdep)
        sp = jnp.where(split, sp + 1, sp - 1)
        return sb, slo, shi, sdep, sp, out_a, out_z, out_s, out_ok, found, it + 1

    state = jax.lax.while_loop(cond, body, state)
    _, _, _, _, sp, out_a, out_z, out_s, out_ok, found, _ = state
    return out_a, out_z, out_s, out_ok, found, sp
