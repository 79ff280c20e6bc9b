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
term summed into each, so near a double root the signs are rounding (the count check downstream
and :data:`jaxmoto.core.boundaries.PAIR_FLOOR` deal with what that produces).  Exact zeros are
counted as positive: inside a coefficient list that can only add sign changes; a zero at an end
(a root exactly on ``lo``, ``hi`` or a halving point) leaves that root to the interval whose
other end has the opposite sign, and the refinement returns that end.
"""

from __future__ import annotations

import functools
import itertools
from math import comb

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["MAX_DEPTH", "STACK", "bernstein_matrix", "boundary_polynomials", "elevate", "isolate", "sign_changes"]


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


@functools.lru_cache(maxsize=32)
def _hurwitz_levels(n: int) -> tuple:
    """The Laplace expansion of the Hurwitz determinant Delta_(n-1) along its rows, level by level.

    Level ``r`` holds the minors of rows ``r..k-1`` (``k = n - 1``) over every column subset of
    size ``k - r``; each is a signed sum of ``H[r, j] = c_(2j - r + 1)`` times a minor of level
    ``r + 1``.  Per level: ``(m, sub, P)`` -- for each term the coefficient index ``m`` and the
    index of its sub-minor, and the (subsets x terms) matrix of signs that sums terms into minors.
    """
    k = n - 1
    levels = []
    below = {(): 0}  # column subsets of the level below -> row index
    for r in range(k - 1, -1, -1):
        subsets = [c for c in itertools.combinations(range(k), k - r)]
        m_idx, sub_idx, rows, signs = [], [], [], []
        for row, cols in enumerate(subsets):
            for idx, j in enumerate(cols):
                m = 2 * j - r + 1
                if 0 <= m <= n:
                    m_idx.append(m)
                    sub_idx.append(below[cols[:idx] + cols[idx + 1 :]])
                    rows.append(row)
                    signs.append(-1.0 if idx % 2 else 1.0)
        P = np.zeros((len(subsets), len(m_idx)))
        P[rows, np.arange(len(m_idx))] = signs
        levels.append((np.array(m_idx, dtype=np.int32), np.array(sub_idx, dtype=np.int32), P))
        below = {c: i for i, c in enumerate(subsets)}
    return tuple(levels)


def _hurwitz_scaled(scaled, n: int, d: int):
    """Scaled-Bernstein coefficients of Delta_(n-1) from those of ``c_0..c_n`` (``scaled``,
    ``(n + 1, d + 1)``): a few batched operations per level of :func:`_hurwitz_levels` (one
    gather of the terms, one batched convolution, one signed sum), so the program stays small."""
    minors = jnp.ones((1, 1), dtype=scaled.dtype)
    for m_idx, sub_idx, P in _hurwitz_levels(n):
        E, G = scaled[m_idx], minors[sub_idx]  # (T, d + 1), (T, L)
        idx, inside = _shift_index(d + 1, G.shape[-1])
        shifted = jnp.where(inside, G[:, idx], 0.0)  # (T, d + 1, L + d)
        minors = P @ jnp.einsum("ti,til->tl", E, shifted)
    return minors[0]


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
    if n < 2:  # Delta_0 = 1: no complex pair to cross
        return D0, jnp.ones(1, dtype=C.dtype)
    D1 = _hurwitz_scaled(C * _scale(d), n, d) / _scale((n - 1) * d)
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


#: Pending intervals an isolation keeps at once (each still showing two or more sign changes);
#: past it the rest is counted as unexamined (a recorded truncation, never a silent loss).
STACK = 8


def isolate(b, lo, hi, *, max_roots: int, max_depth: int = MAX_DEPTH, max_iter: int = 256):
    """Isolating intervals of the roots in ``(lo, hi)`` of the polynomial with Bernstein
    coefficients ``b`` on ``[lo, hi]`` (Descartes' rule and halving; module docstring).

    Returns ``(a, z, sign_a, resolved, n_found, n_open, cut)``: the first ``max_roots`` intervals
    ``[a, z]`` in increasing speed (NaN-padded), each holding exactly one root (``resolved`` True:
    one sign change) or an unresolved cluster (False: ``max_depth`` halvings and still two or
    more); ``sign_a`` the sign of the polynomial at ``a`` (its first Bernstein coefficient, +1 for
    0); ``n_found`` the intervals found (more than ``max_roots``: the rest are not returned);
    ``n_open`` intervals left unexamined (more than ``STACK`` pending, or ``max_iter`` halvings
    spent); ``cut``: every root below it is among the returned intervals (``hi`` unless
    something was left out).

    Only intervals with two or more sign changes are halved, and a halving records a half with
    one sign change at once unless a lower one is still pending (then it waits on the stack, so
    that intervals come out in increasing speed), so the common case -- every root alone in
    ``[lo, hi]`` or in one of its halves -- takes no or one pass of the ``while_loop`` (which vmap
    runs for the slowest design of a batch, on a small state).  No LAPACK inside.
    """
    D = b.shape[-1] - 1
    Lm, Rm = _subdivision(D)
    dtype = b.dtype
    slots = jnp.arange(max_roots, dtype=jnp.int32)
    inf = jnp.asarray(jnp.inf, dtype)

    def visit(stack, sp, out, found, lost, cut, c, a, z, dep, live):
        """The fate of candidate intervals ``[a[i], z[i]]`` (increasing; coefficients ``c[i]``,
        depths ``dep[i]``, ``live[i]``: a real candidate): no sign change -- dropped; one (or, at
        ``max_depth``, two or more: a cluster) -- recorded, unless a lower candidate is pending,
        then pushed after it; two or more -- pushed, the lowest on top."""
        V = sign_changes(c)
        deep = dep >= max_depth
        one = live & ((V == 1) | ((V >= 2) & deep))
        many = live & (V >= 2) & ~deep
        wait = (jnp.cumsum(many, dtype=jnp.int32) - many.astype(jnp.int32)) > 0  # a lower one is pending
        rec = one & ~wait
        psh = many | (one & wait)
        pos = found + jnp.cumsum(rec, dtype=jnp.int32) - rec.astype(jnp.int32)  # slot of each recorded interval
        keep = rec[:, None] & (slots[None, :] == pos[:, None])  # (candidates, slots)
        hit = jnp.any(keep, axis=0)

        def put(values, old):
            picked = jnp.sum(jnp.where(keep, values[:, None].astype(dtype), jnp.zeros((), dtype)), axis=0)
            return jnp.where(hit, picked.astype(old.dtype), old)

        out_a, out_z, out_s, out_ok = out
        out = (put(a, out_a), put(z, out_z), put(jnp.where(c[:, 0] >= 0, 1.0, -1.0), out_s), put(V == 1, out_ok))
        cut = jnp.minimum(cut, jnp.min(jnp.where(rec & (pos >= max_roots), a, inf)))
        # Pushed in reverse, so that the lowest is on top.
        at = sp + jnp.sum(psh, dtype=jnp.int32) - jnp.cumsum(psh, dtype=jnp.int32)
        fits = psh & (at < STACK)
        cut = jnp.minimum(cut, jnp.min(jnp.where(psh & ~fits, a, inf)))
        i = jnp.where(fits, at, STACK)  # out of range: the write is dropped
        sb, slo, shi, sdep = stack
        stack = (sb.at[i].set(c, mode="drop"), slo.at[i].set(a, mode="drop"), shi.at[i].set(z, mode="drop"),
                 sdep.at[i].set(dep, mode="drop"))  # fmt: skip
        return (stack, sp + jnp.sum(fits, dtype=jnp.int32), out, found + jnp.sum(rec, dtype=jnp.int32),
                lost + jnp.sum(psh & ~fits, dtype=jnp.int32), cut)  # fmt: skip

    stack = (jnp.zeros((STACK, D + 1), dtype), jnp.zeros(STACK, dtype), jnp.zeros(STACK, dtype),
             jnp.zeros(STACK, jnp.int32))  # fmt: skip
    zero = jnp.int32(0)
    nan = jnp.full(max_roots, jnp.nan, dtype)
    out = (nan, nan, jnp.ones(max_roots, dtype), jnp.zeros(max_roots, bool))
    lo, hi = jnp.asarray(lo, dtype), jnp.asarray(hi, dtype)
    pair = jnp.array([True, False])
    state = visit(stack, zero, out, zero, zero, hi, jnp.stack([b, b]), jnp.stack([lo, lo]), jnp.stack([hi, hi]),
                  jnp.zeros(2, jnp.int32), pair)  # fmt: skip

    def cond(state):
        return (state[0][1] > 0) & (state[1] < max_iter)

    def body(state):
        (stack, sp, out, found, lost, cut), it = state
        top = sp - 1  # pop the lowest pending interval: record it, or visit both its halves
        c, a, z, dep = stack[0][top], stack[1][top], stack[2][top], stack[3][top]
        split = (sign_changes(c) >= 2) & (dep < max_depth)
        mid = 0.5 * (a + z)
        cands = jnp.where(split, jnp.stack([Lm @ c, Rm @ c]), jnp.stack([c, c]))
        a2 = jnp.where(split, jnp.stack([a, mid]), jnp.stack([a, a]))
        z2 = jnp.where(split, jnp.stack([mid, z]), jnp.stack([z, z]))
        dep2 = jnp.where(split, dep + 1, dep) + jnp.zeros(2, jnp.int32)
        live = jnp.stack([jnp.asarray(True), split])
        return visit(stack, top, out, found, lost, cut, cands, a2, z2, dep2, live), it + 1

    (stack, sp, out, found, lost, cut), _ = jax.lax.while_loop(cond, body, (state, zero))
    pending = jnp.arange(STACK, dtype=jnp.int32) < sp  # left when the halving budget ran out
    cut = jnp.minimum(cut, jnp.min(jnp.where(pending, stack[1], inf)))
    out_a, out_z, out_s, out_ok = out
    return out_a, out_z, out_s, out_ok, found, lost + sp, cut
