r"""Stability boundaries in speed that no speed grid can miss (pure jnp, no LAPACK).

A boundary is a speed where the number ``N(U)`` of right-half-plane eigenvalues changes.  ``N``
can change only at a real root of ``D0(U) = c_n(U)`` (a real eigenvalue through zero) or of the
Hurwitz determinant ``D1(U) = Delta_(n-1)(U)`` (a complex pair through the imaginary axis; also
zero where a real pair ``+-r`` passes, which changes nothing), with the leading coefficient
``c_0 > 0`` throughout (``det M > 0``).  So, for one design and control on ``[lo, hi]``
(:func:`find_boundaries`):

1. **Reduce** both to ``U^s P(v)`` with ``v = (U / hi)^g`` (:func:`~jaxmoto.core.isolation.reduced_polynomials`:
   the powers of U that the model's structure allows, so the Yeh & Chen free control's D1 has
   degree 20 in v, not 35 in U), and isolate every root of ``P0`` and ``P1`` in the range --
   Descartes' rule of signs on their Bernstein coefficients with de Casteljau halving
   (:mod:`jaxmoto.core.isolation`).  No grid is used: two roots 1e-7 m/s apart are separated, a
   window narrower than any grid is seen.
2. **Refine** each root on its polynomial in v by a Newton iteration kept inside the isolating
   interval (:func:`_solve`: bisection wherever Newton would leave it or stall), ``N_REFINE``
   steps, then map it to ``U = hi v^(1/g)``: within 4e-13 m/s of the roots of D0 and D1
   evaluated directly from the coefficients at U (2,048 random Yeh & Chen designs, both
   controls).
3. **Verify** by the Routh count of the pieces between consecutive candidate roots: a
   candidate is a boundary only if ``N`` differs on its two sides; its kind is the parity of
   the change (odd: divergence; even: oscillatory), its direction the sign.  Roots of ``D1``
   that are ``+-r`` real pairs drop out, and so do tangencies (double roots that rounding split
   into a pair closer than :data:`PAIR_FLOOR`).  Stable intervals are the pieces with ``N = 0``.
   If a polynomial has more roots than its candidate slots, or the isolation's budget ran out,
   nothing above the first root left out is verified or reported (``BoundarySet.count`` then
   exceeds the stored boundaries).

Derivatives: the boundary speeds are differentiable in ``Q`` (so in the parameters) by the
implicit-function theorem at the root, ``dU* = -(df/dQ . dQ) / (df/dU)`` with D0 or D1
evaluated directly from ``Q`` at U (:func:`_at_root`, a ``jax.custom_jvp``), never through the
iterations.  NaN in forward mode where a slot is unused, where the refinement had no sign change
to work on, or where ``df/dU = 0``; in reverse mode those slots contribute nothing.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .isolation import Reduced, boundary_structure, elevate, isolate, reduced_polynomials, sign_changes, to_bernstein
from .polynomial import charpoly_at_speed, hurwitz_determinant, routh_count
from .stability import MAX_BOUNDARIES, MAX_INTERVALS, BoundaryKind

__all__ = ["N_REFINE", "BoundarySet", "boundaries_from_poly", "find_boundaries"]


#: Newton steps of :func:`_solve` from the isolating interval's midpoint: on 2,048 random Yeh &
#: Chen designs (free control, P1 of degree 20) 16 give the same boundaries as 30 Illinois steps
#: to 4e-13 m/s, 12 still miss 5 of 4,415 by up to 1.4e-4 m/s.
N_REFINE = 16


#: Candidate roots kept per boundary function beyond ``max_boundaries``: D1 also vanishes where a
#: real pair +-r passes, which is no boundary.  Roots beyond these are counted in
#: ``BoundarySet.count`` (a recorded truncation), not returned.
EXTRA_SLOTS = 4


#: Two consecutive boundaries of the same kind and opposite directions closer than this
#: (relative to the speed) are one tangency split by rounding, not a window: a double root of
#: D1 moves apart by about sqrt(eps * conditioning), measured up to 1.8e-6 m/s at 6.1 m/s.
PAIR_FLOOR = 1e-6


class BoundarySet(NamedTuple):
    """Stability boundaries of one design and control (arrays; vmap adds leading axes)."""

    speed: jax.Array  #: (max_boundaries,) m/s, increasing, NaN-padded
    kind: jax.Array  #: (max_boundaries,) int8 :class:`~jaxmoto.core.stability.BoundaryKind`
    direction: jax.Array  #: (max_boundaries,) int8, +1 destabilising with speed, -1, 0 unused
    count: jax.Array  #: int16: boundaries found; more than the stored ones: truncated
    intervals: jax.Array  #: (MAX_INTERVALS, 2) m/s, stable [low, high] rows, NaN-padded


def _boundary_function(Q, U, odd):
    """``D0(U)`` (the constant coefficient) where ``odd``, else ``D1(U)`` (Delta_(n-1)), evaluated
    from the coefficients at ``U``: what the implicit derivative (:func:`_at_root_jvp`)
    differentiates.  Both are computed and one selected per slot (one vmapped program)."""
    c = charpoly_at_speed(Q, U)
    return jnp.where(odd, c[-1], hurwitz_determinant(c, Q.shape[0] - 2))


def _horner(P, v):
    """``(p, dp/dv)`` of ``p(v) = sum_i P[..., i] v^i`` (lowest power first), in one pass."""
    p, dp = P[..., -1], jnp.zeros_like(v)
    for i in range(P.shape[-1] - 2, -1, -1):
        dp = dp * v + p
        p = p * v + P[..., i]
    return p, dp


def _solve(P, a, z, n_iter: int):
    """Roots of the polynomials ``P`` (one row of monomial coefficients per slot) in their
    brackets ``[a, z]``: the end where one is exactly zero (a root on a halving point), else a
    Newton iteration kept inside the bracket where it changes sign across it (a bisection
    wherever the Newton step would leave the bracket or shrink it less than halving would:
    never slower than bisection, quadratic near a simple root), else the bracket's midpoint.
    Returns ``(root, found)``, ``found`` where a sign change or an exact zero was there."""
    fa, fz = _horner(P, a)[0], _horner(P, z)[0]
    ok = fa * fz < 0
    neg, pos = jnp.where(fa < 0, a, z), jnp.where(fa < 0, z, a)  # the ends where p < 0 and p > 0

    def step(_, state):
        neg, pos, x, dx_old, f, df, best, fbest = state
        newton = x - f / jnp.where(df != 0, df, 1.0)
        inside = (df != 0) & ((newton - neg) * (newton - pos) < 0)
        fast = jnp.abs(2.0 * f) <= jnp.abs(dx_old * df)
        take = inside & fast
        x_new = jnp.where(take, newton, 0.5 * (neg + pos))
        dx_old = jnp.where(take, x - newton, 0.5 * (pos - neg))
        f, df = _horner(P, x_new)
        neg, pos = jnp.where(f < 0, x_new, neg), jnp.where(f > 0, x_new, pos)
        # The best iterate is kept: once converged, a rounding-sized step can fail the test
        # above and the next iterate is a bisection of a bracket with a far end.
        better = jnp.abs(f) < fbest
        return neg, pos, x_new, dx_old, f, df, jnp.where(better, x_new, best), jnp.where(better, jnp.abs(f), fbest)

    x0 = 0.5 * (a + z)
    f0, df0 = _horner(P, x0)
    neg, pos = jnp.where(f0 < 0, x0, neg), jnp.where(f0 > 0, x0, pos)
    best = jax.lax.fori_loop(0, n_iter, step, (neg, pos, x0, z - a, f0, df0, x0, jnp.abs(f0)))[6]
    zero_end = (fa == 0) | (fz == 0)
    root = jnp.where(ok, best, jnp.where(zero_end, jnp.where(fa == 0, a, z), 0.5 * (a + z)))
    return root, ok | zero_end


@jax.custom_jvp
def _at_root(Q, U, found, odd):
    """``U`` (m/s), a root of the boundary function (``odd``: D0, else D1) where ``found``:
    differentiated implicitly in ``Q`` (:func:`_at_root_jvp`), never through the iterations."""
    return U


@_at_root.defjvp
def _at_root_jvp(primals, tangents):
    """Implicit-function theorem at the root: ``dU* = -(df/dQ . dQ) / (df/dU)``, with ``f``
    evaluated directly from ``Q`` at ``U*`` (:func:`_boundary_function`).

    Slots without a smooth root get NaN by a select, not a product, so that in reverse mode their
    zero cotangents stay zero.
    """
    Q, U, found, odd = primals
    dQ = tangents[0]

    def f(Q, U):
        return jax.vmap(_boundary_function, in_axes=(None, 0, 0))(Q, U, odd)

    valid = found & jnp.isfinite(U)
    U_safe = jax.lax.stop_gradient(jnp.where(valid, U, 1.0))  # finite everywhere: no NaN in the linear map
    df_dU = jax.jvp(lambda U: f(Q, U), (U_safe,), (jnp.ones_like(U_safe),))[1]
    valid = valid & (df_dU != 0)
    scale = jnp.where(valid, -1.0 / jnp.where(valid, df_dU, 1.0), 0.0)
    df = jax.jvp(lambda Q: f(Q, U_safe), (Q,), (dQ,))[1]
    return U, jnp.where(valid, df * scale, jnp.nan)


def _to_speed(v, r: Reduced, hi):
    """Speed ``U = hi v^(1/g)`` of a point ``v`` of a :class:`Reduced` polynomial's variable."""
    return hi * (v if r.g == 1 else jnp.sqrt(v) if r.g == 2 else v ** (1.0 / r.g))


def _isolate_linear(b, v0, max_roots: int):
    """:func:`~jaxmoto.core.isolation.isolate`'s result for a polynomial of degree 0 or 1: a root
    in ``(v0, 1)`` exactly where its Bernstein coefficients change sign."""
    V = sign_changes(b)
    one_root = (jnp.arange(max_roots) == 0) & (V == 1)
    nan = jnp.full(max_roots, jnp.nan, b.dtype)
    zero = jnp.int32(0)
    return (jnp.where(one_root, v0, nan), jnp.where(one_root, 1.0, nan), one_root, V.astype(jnp.int32), zero,
            jnp.ones((), b.dtype))  # fmt: skip


def find_boundaries(Q, lo, hi, *, support=None, max_boundaries: int = MAX_BOUNDARIES,
                    n_iter: int = N_REFINE) -> BoundarySet:  # fmt: skip
    """Every stability boundary in ``(lo, hi)`` m/s (``0 <= lo < hi``) of one design and control
    (module docstring).

    ``Q[a, b]``: the characteristic polynomial's coefficient of ``lambda^a U^b``
    (:meth:`jaxmoto.LinearModel.charpoly_in_speed`); ``support``: where ``Q`` may be nonzero
    (:meth:`jaxmoto.LinearModel.charpoly_support`; default all of it, which is correct but
    slower: higher degrees).  Differentiable in ``Q``.
    """
    Q0 = jax.lax.stop_gradient(Q)
    support = np.ones(Q.shape, bool) if support is None else np.asarray(support, bool)
    r0, r1 = boundary_structure(support)
    P0, P1 = reduced_polynomials(Q0, hi, support)
    # Candidate slots per polynomial: no more than its degree (then nothing can be left out).
    R = max_boundaries + EXTRA_SLOTS
    R0, R1 = min(R, r0.m), min(R, r1.m)
    one = jnp.ones((), Q0.dtype)
    starts = jnp.stack([(lo / hi) ** r0.g * one, (lo / hi) ** r1.g * one])
    bern = [to_bernstein(P, v0) for P, v0 in ((P0, starts[0]), (P1, starts[1]))]
    linear = [r.m <= 1 for r in (r0, r1)]  # one root at most: nothing to halve, no loop
    looped = [i for i in (0, 1) if not linear[i]]
    D = max([1] + [(r0, r1)[i].m for i in looped])
    # The polynomials that need halving at one degree (elevation is exact and never adds sign
    # changes), so that one while_loop isolates them, each on its own interval of v.
    iso = [None, None]
    if looped:
        res = jax.vmap(lambda b, v0: isolate(b, v0, one, max_roots=max(R0, R1, 1)))(
            jnp.stack([elevate(bern[i], D) for i in looped]), starts[jnp.array(looped)])  # fmt: skip
        for k, i in enumerate(looped):
            iso[i] = tuple(x[k] for x in res)
    for i in (0, 1):
        if linear[i]:
            iso[i] = _isolate_linear(bern[i], starts[i], max(R0, R1, 1))
    a, z, ok, n_found, n_open, cut = (jnp.stack(x) for x in zip(*iso, strict=True))
    # Past ``cut`` a root may be missing (more than R of one polynomial, or the isolation's
    # budget): nothing there is verified or reported, and ``count`` says so.
    cut = jnp.minimum(_to_speed(cut[0], r0, hi), _to_speed(cut[1], r1, hi))
    # Each root refined in v on its polynomial (a Horner evaluation: cheap), then mapped to speed.
    pad = [jnp.pad(x, (0, D + 1 - x.shape[0])) for x in (P0, P1)]
    odd = jnp.concatenate([jnp.ones(R0, bool), jnp.zeros(R1, bool)])  # D0's roots, then D1's
    coeff = jnp.where(odd[:, None], pad[0][None, :], pad[1][None, :])
    va, vz = jnp.concatenate([a[0][:R0], a[1][:R1]]), jnp.concatenate([z[0][:R0], z[1][:R1]])
    used = jnp.isfinite(va)
    resolved = jnp.concatenate([ok[0][:R0], ok[1][:R1]]) & used
    va, vz = jnp.where(used, va, starts[1]), jnp.where(used, vz, 1.0)  # unused slots: any finite bracket
    v, found = _solve(coeff, va, vz, n_iter)
    found = found & resolved  # a cluster's interval (two or more roots, unresolved) has no single root
    U = jnp.where(odd, _to_speed(v, r0, hi), _to_speed(v, r1, hi))
    U = jnp.clip(U, lo, hi)
    # One slot always unused (NaN, NaN tangent): the fill of the boundary arrays below, so that
    # their empty slots have NaN tangents in forward mode as the single-point API documents.
    no = jnp.zeros(1, bool)
    speed = _at_root(Q, jnp.concatenate([jnp.where(used, U, jnp.nan), jnp.full(1, jnp.nan, U.dtype)]),
                     jnp.concatenate([found, no]), jnp.concatenate([odd, no]))  # fmt: skip
    used = jnp.isfinite(speed)
    key = jax.lax.stop_gradient(jnp.where(used & (speed < cut), speed, jnp.inf))
    order = jnp.argsort(key)
    speed, key = speed[order], key[order]
    # The Routh count on each piece between consecutive candidates (and the range's ends).
    edges = jnp.concatenate([jnp.asarray(lo, key.dtype)[None], jnp.minimum(key, cut), cut[None]])
    mids = 0.5 * (edges[:-1] + edges[1:])
    N = jax.vmap(lambda U: routh_count(charpoly_at_speed(Q0, U)))(mids)
    jump = N[1:] - N[:-1]
    is_b = jnp.isfinite(key) & (key > lo) & (key < jnp.minimum(hi, cut)) & (jump != 0)
    K = key.shape[0]
    # A double root (a tangency) is split by rounding into two roots ~sqrt(eps) apart, with a
    # count between them that follows the rounding: two consecutive boundaries of the same kind
    # and opposite directions closer than PAIR_FLOOR (relative) are that, and neither is kept.
    pick = jnp.nonzero(is_b, size=K, fill_value=K - 1)[0]  # slot K - 1 is unused (key inf)
    s, j = key[pick], jump[pick]
    close = (s[1:] - s[:-1] < PAIR_FLOOR * jnp.maximum(1.0, s[:-1])) & (j[1:] == -j[:-1]) & (j[:-1] != 0)
    drop = jnp.concatenate([close, jnp.zeros(1, bool)]) | jnp.concatenate([jnp.zeros(1, bool), close])
    real = jnp.arange(K, dtype=jnp.int32) < jnp.sum(is_b, dtype=jnp.int32)  # picked slots holding a boundary
    is_b = is_b & ~jnp.zeros(K, bool).at[pick].max(drop & real)
    Kout = max(K, max_boundaries)  # fewer candidates than stored boundaries: the spare fills the rest
    pick = jnp.nonzero(is_b, size=Kout, fill_value=K - 1)[0]
    found = jnp.sum(is_b, dtype=jnp.int32)
    filled = jnp.arange(Kout, dtype=jnp.int32) < found
    speed_all = speed[pick]  # past ``found``: the unused slot, NaN with a NaN tangent
    jump_all = jnp.where(filled, jump[pick], 0)
    after_all = jnp.where(filled, N[1:][pick], 0)
    kind = jnp.where(jump_all % 2 != 0, BoundaryKind.DIVERGENCE, BoundaryKind.OSCILLATORY)
    kind = jnp.where(jump_all != 0, kind, BoundaryKind.NONE).astype(jnp.int8)
    direction = jnp.sign(jump_all).astype(jnp.int8)
    lost = jnp.sum(jnp.maximum(n_found - jnp.array([R0, R1], jnp.int32), 0) + n_open, dtype=jnp.int32)
    intervals = _intervals(lo, cut, speed_all, after_all, N[0], found)
    return BoundarySet(speed_all[:max_boundaries], kind[:max_boundaries], direction[:max_boundaries],
                       (found + lost).astype(jnp.int16), intervals)  # fmt: skip


def _intervals(lo, hi, speed, after, first, found):
    """Stable ``[low, high]`` rows (``MAX_INTERVALS``, NaN-padded) of the pieces cut by the
    boundaries ``speed[:found]``, whose counts are ``first`` below the first and ``after[k]``
    above boundary ``k``."""
    K = speed.shape[0]
    k = jnp.arange(K + 1, dtype=jnp.int32)
    lo_e = jnp.concatenate([jnp.asarray(lo, speed.dtype)[None], speed])
    hi_e = jnp.concatenate([speed, jnp.zeros(1, speed.dtype)])
    hi_e = jnp.where(k == found, hi, hi_e)
    counts = jnp.concatenate([jnp.asarray(first)[None], after])
    stable = (k <= found) & (counts == 0)
    order = jnp.argsort(~stable, stable=True)[:MAX_INTERVALS]
    rows = jnp.stack([lo_e[order], hi_e[order]], axis=1)
    return jnp.where(stable[order][:, None], rows, jnp.nan)


def boundaries_from_poly(Q, lo, hi, *, support=None, max_boundaries: int = MAX_BOUNDARIES, n_iter: int = N_REFINE):
    """``(speed, kind, direction)`` arrays of :func:`find_boundaries` on ``[lo, hi]`` (m/s)."""
    b = find_boundaries(Q, lo, hi, support=support, max_boundaries=max_boundaries, n_iter=n_iter)
    return b.speed, b.kind, b.direction
