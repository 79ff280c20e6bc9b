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
from math import comb, gcd
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .polynomial import poly_det, poly_det_support

__all__ = ["MAX_DEPTH", "STACK", "Reduced", "bernstein_matrix", "boundary_polynomials", "boundary_structure", "elevate",
           "isolate", "reduced_polynomials", "sign_changes", "to_bernstein"]  # fmt: skip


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


class Reduced(NamedTuple):
    """A boundary polynomial written as ``D(U) = U^s P((U / hi)^g)``: ``s`` and ``g`` static, from
    the structural support, ``P`` of degree ``m`` (:func:`boundary_structure`)."""

    s: int  #: power of U factored out (a root at U = 0 only, outside every speed range)
    g: int  #: the gcd of the remaining powers: P is a polynomial in v = (U / hi)^g
    m: int  #: degree of P: at most m roots, so at most m boundaries of this kind


def _reduce(powers) -> Reduced:
    powers = sorted(int(b) for b in powers)
    if len(powers) < 2:
        return Reduced(powers[0] if powers else 0, 1, 0)
    s = powers[0]
    g = functools.reduce(gcd, (b - s for b in powers[1:]))
    return Reduced(s, g, (powers[-1] - s) // g)


def _hurwitz_entries(n: int):
    """``(r, j, m)`` of the nonzero entries ``H[r, j] = c_m`` (``m = 2 j - r + 1``) of the Hurwitz
    matrix whose determinant is Delta_(n-1)."""
    k = n - 1
    return [(r, j, 2 * j - r + 1) for r in range(k) for j in range(k) if 0 <= 2 * j - r + 1 <= n]


@functools.lru_cache(maxsize=64)
def _structure(shape: tuple, packed: bytes):
    support = np.unpackbits(np.frombuffer(packed, np.uint8), count=shape[0] * shape[1]).reshape(shape).astype(bool)
    n = shape[0] - 1
    powers = [tuple(np.nonzero(support[n - j])[0]) for j in range(n + 1)]  # of c_j
    d0 = _reduce(powers[n])
    if n < 2:
        return powers, d0, Reduced(0, 1, 0), ()
    K = [[set() for _ in range(n - 1)] for _ in range(n - 1)]
    for r, j, m in _hurwitz_entries(n):
        K[r][j] = {(0, b) for b in powers[m]}
    d1_powers = np.nonzero(poly_det_support(K, 0, n * shape[1])[0])[0]
    return powers, d0, _reduce(d1_powers), tuple(d1_powers)


def boundary_structure(support) -> tuple[Reduced, Reduced]:
    """``(D0, D1)`` as :class:`Reduced` forms, from the structural support of ``Q`` (bool, its
    shape; :meth:`jaxmoto.LinearModel.charpoly_support`).  Host-side, static, cached."""
    support = np.asarray(support, bool)
    return _structure(support.shape, np.packbits(support).tobytes())[1:3]


def reduced_polynomials(Q, hi, support=None):
    """Monomial coefficients (lowest power first) of ``P0`` and ``P1`` in ``v = (U / hi)^g``, where
    ``D0 = c_n = U^s0 P0`` and ``D1 = Delta_(n-1) = U^s1 P1`` (:class:`Reduced`,
    :func:`boundary_structure`), each up to a positive factor: for ``U > 0`` each has the sign of
    its boundary function, and its roots are the function's at ``U = hi v^(1/g)``.

    ``Q[a, b]``: coefficient of ``lambda^a U^b`` (:func:`jaxmoto.core.polynomial.poly_det`), so
    ``c_j(U) = sum_b Q[n - j, b] U^b``; ``support``: where ``Q`` may be nonzero (default: all of
    it).  The expansion of Delta_(n-1) runs on the scalar coefficients that the support allows
    (Laplace, each minor once: a few hundred multiply-adds for the models here, fused by XLA into
    elementwise loops), after ``U = hi u`` and a division by the largest ``|Q[a, b] hi^b|``
    (positive factors: signs unchanged, magnitudes far from overflow).  One design; vmap for more.
    """
    support = np.ones(Q.shape, bool) if support is None else np.asarray(support, bool)
    powers, r0, r1, d1_powers = _structure(support.shape, np.packbits(support).tobytes())
    n = Q.shape[0] - 1
    Qs = Q * hi ** jnp.arange(Q.shape[1], dtype=Q.dtype)
    Qs = Qs / jnp.max(jnp.abs(Qs))
    c = [{b: Qs[n - j, b] for b in powers[j]} for j in range(n + 1)]
    zero = jnp.zeros((), Qs.dtype)

    def reduce(coeff: dict, r: Reduced):
        return jnp.stack([coeff.get(r.s + r.g * i, zero) for i in range(r.m + 1)])

    if n < 2:  # Delta_0 = 1: no complex pair to cross
        return reduce(c[n], r0), jnp.ones(1, dtype=Qs.dtype)
    if not d1_powers:  # Delta_(n-1) structurally zero (no odd powers of lambda): no D1 roots to isolate
        return reduce(c[n], r0), jnp.zeros(1, dtype=Qs.dtype)
    E = [[{} for _ in range(n - 1)] for _ in range(n - 1)]
    for row, j, m in _hurwitz_entries(n):
        E[row][j] = {(0, b): x for b, x in c[m].items()}
    D1 = poly_det(E, 0, int(max(d1_powers)))[0]
    return reduce(c[n], r0), reduce(dict(enumerate(D1)), r1)


def to_bernstein(P, v0):
    """Bernstein coefficients on ``[v0, 1]`` of the polynomial with monomial coefficients ``P``
    (a positive conversion, :func:`bernstein_matrix`), divided by the largest in magnitude."""
    b = P @ bernstein_matrix(v0, jnp.ones((), P.dtype), P.shape[-1] - 1)
    scale = jnp.max(jnp.abs(b))
    return b / jnp.where(scale > 0, scale, 1.0)


def boundary_polynomials(Q, lo, hi, support=None):
    """Bernstein coefficients of :func:`reduced_polynomials`' ``P0`` and ``P1``, each on its
    ``[(lo / hi)^g, 1]``."""
    r0, r1 = boundary_structure(np.ones(Q.shape, bool) if support is None else support)
    P0, P1 = reduced_polynomials(Q, hi, support)
    return to_bernstein(P0, (lo / hi) ** r0.g), to_bernstein(P1, (lo / hi) ** r1.g)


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

    Returns ``(a, z, resolved, n_found, n_open, cut)``: the first ``max_roots`` intervals
    ``[a, z]`` in increasing order (NaN-padded), each holding exactly one root (``resolved`` True:
    one sign change) or an unresolved cluster (False: ``max_depth`` halvings and still two or
    more); ``n_found`` the intervals found (more than ``max_roots``: the rest are not returned);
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
    places = jnp.arange(STACK, dtype=jnp.int32)
    lo, hi = jnp.asarray(lo, dtype), jnp.asarray(hi, dtype)

    # State: the pending stack (coefficients, ends, depths; the lowest interval on top), its
    # size, the recorded intervals, found / lost counts, the cut, the iteration.  Every read and
    # write is a one-hot select, never a gather or scatter: under vmap those are XLA's slow path
    # on CPU, while selects and small matrix products stay elementwise loops.
    def body(state):
        (sc, sa, sz, sd, sp), (oa, oz, ok), found, lost, cut, it = state
        top = places == sp - 1
        c = jnp.sum(jnp.where(top[:, None], sc, 0.0), axis=0)
        a, z = jnp.sum(jnp.where(top, sa, 0.0)), jnp.sum(jnp.where(top, sz, 0.0))
        dep = jnp.sum(jnp.where(top, sd, 0), dtype=jnp.int32)
        sp = sp - 1
        V = sign_changes(c)
        split = (V >= 2) & (dep < max_depth)
        mid = 0.5 * (a + z)
        # Two candidates, the lower first: the halves, or the popped interval itself (and none).
        cands = [(jnp.where(split, Lm @ c, c), a, jnp.where(split, mid, z), jnp.asarray(True)),
                 (Rm @ c, mid, z, split)]  # fmt: skip
        d2 = jnp.where(split, dep + 1, dep)
        many_prev = jnp.asarray(False)
        recs, pushes = [], []
        for cq, aq, zq, live in cands:
            Vq = sign_changes(cq)
            deep = d2 >= max_depth
            one = live & ((Vq == 1) | ((Vq >= 2) & deep))
            many = live & (Vq >= 2) & ~deep
            recs.append((one & ~many_prev, aq, zq, Vq == 1))
            pushes.append((many | (one & many_prev), cq, aq, zq))
            many_prev = many_prev | many
        for rec, aq, zq, single in recs:  # recorded in increasing order
            hit = rec & (slots == found)
            oa, oz, ok = jnp.where(hit, aq, oa), jnp.where(hit, zq, oz), jnp.where(hit, single, ok)
            cut = jnp.where(rec & (found >= max_roots), jnp.minimum(cut, aq), cut)
            found = found + rec.astype(jnp.int32)
        for push, cq, aq, zq in pushes[::-1]:  # the upper first, so that the lower is on top
            fits = push & (sp < STACK)
            at = fits & (places == sp)
            sc, sa, sz = jnp.where(at[:, None], cq[None, :], sc), jnp.where(at, aq, sa), jnp.where(at, zq, sz)
            sd = jnp.where(at, d2, sd)
            lost = lost + (push & ~fits).astype(jnp.int32)
            cut = jnp.where(push & ~fits, jnp.minimum(cut, aq), cut)
            sp = sp + fits.astype(jnp.int32)
        return (sc, sa, sz, sd, sp), (oa, oz, ok), found, lost, cut, it + 1

    def cond(state):
        return (state[0][4] > 0) & (state[5] < max_iter)

    zero = jnp.int32(0)
    first = places == 0
    stack = (jnp.where(first[:, None], b[None, :], 0.0), jnp.where(first, lo, 0.0), jnp.where(first, hi, 0.0),
             jnp.zeros(STACK, jnp.int32), jnp.int32(1))  # fmt: skip
    nan = jnp.full(max_roots, jnp.nan, dtype)
    out = (nan, nan, jnp.zeros(max_roots, bool))
    (_, sa, _, _, sp), out, found, lost, cut, _ = jax.lax.while_loop(cond, body, (stack, out, zero, zero, hi, zero))
    pending = places < sp  # left when the halving budget ran out
    cut = jnp.minimum(cut, jnp.min(jnp.where(pending, sa, jnp.inf)))
    out_a, out_z, out_ok = out
    return out_a, out_z, out_ok, found, lost + sp, cut
