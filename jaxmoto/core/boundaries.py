r"""Stability boundaries in speed that no speed grid can miss (pure jnp, no LAPACK).

A boundary is a speed where the number ``N(U)`` of right-half-plane eigenvalues changes.  ``N``
can change only at a real root of ``D0(U) = c_n(U)`` (a real eigenvalue through zero) or of the
Hurwitz determinant ``D1(U) = Delta_(n-1)(U)`` (a complex pair through the imaginary axis; also
zero where a real pair ``+-r`` passes, which changes nothing), with the leading coefficient
``c_0 > 0`` throughout (``det M > 0``).  So, for one design and control on ``[lo, hi]``
(:func:`find_boundaries`):

1. **Isolate** every root of ``D0`` and ``D1`` in ``(lo, hi)`` -- Descartes' rule of signs on
   their Bernstein coefficients with de Casteljau halving (:mod:`jaxmoto.core.isolation`).
   This uses no grid: two roots 1e-7 m/s apart are separated, a window narrower than any grid
   is seen.
2. **Narrow** each isolating interval to the cell of the speed grid where the boundary
   function changes sign (the grid's signs come free with its Routh counts,
   :func:`jaxmoto.core.polynomial.boundary_signs`); the grid is only a starting bracket here, so
   it changes how fast the refinement starts, never which roots are found.
3. **Refine** each root by a safeguarded Illinois (regula falsi) iteration on ``D0`` or ``D1``
   evaluated directly from the coefficients at ``U`` (:func:`_refine`), to ~1e-13 m/s.
4. **Verify** by the Routh count of the pieces between consecutive candidate roots: a
   candidate is a boundary only if ``N`` differs on its two sides; its kind is the parity of
   the change (odd: divergence; even: oscillatory), its direction the sign.  Roots of ``D1``
   that are ``+-r`` real pairs drop out, and so do tangencies (double roots that rounding split
   into a pair closer than :data:`PAIR_FLOOR`).  Stable intervals are the pieces with ``N = 0``.
   If a polynomial has more roots than its candidate slots, or the isolation's budget ran out,
   nothing above the first root left out is verified or reported (``BoundarySet.count`` then
   exceeds the stored boundaries).

Derivatives: the boundary speeds are differentiable in ``Q`` (so in the parameters) by the
implicit-function theorem at the root, ``dU* = -(df/dQ . dQ) / (df/dU)`` (:func:`_refine`, a
``jax.custom_jvp``), never through the iterations.  NaN in forward mode where a slot is unused,
where the refinement had no sign change to work on, or where ``df/dU = 0``; in reverse mode
those slots contribute nothing.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp

from .isolation import boundary_polynomials, elevate, isolate
from .polynomial import boundary_signs, charpoly_at_speed, hurwitz_determinant, routh_count
from .stability import MAX_BOUNDARIES, MAX_INTERVALS, BoundaryKind

__all__ = ["N_BISECT_FIRST", "N_REFINE", "BoundarySet", "boundaries_from_poly", "find_boundaries", "grid_signs"]


#: Refinement steps of :func:`_refine` (3 bisections, then Illinois): from a grid cell the result
#: no longer changes after ten (2,048 random Yeh & Chen designs, free control: 10 steps within
#: 7e-15 m/s of 40, 8 steps 7e-11 m/s).
N_REFINE = 12


#: Plain bisections before regula falsi in :func:`_refine` (they tame very unequal end values).
N_BISECT_FIRST = 3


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


def grid_signs(Q, grid):
    """``(count, D0 >= 0, D1 >= 0)`` on each speed of ``grid`` (:func:`~jaxmoto.core.polynomial.boundary_signs`)."""
    return jax.vmap(lambda U: boundary_signs(charpoly_at_speed(Q, U)))(grid)


def _boundary_function(Q, U, odd):
    """``D0(U)`` (the constant coefficient) where ``odd``, else ``D1(U)`` (Delta_(n-1)), evaluated
    from the coefficients at ``U``.  Both are computed (one program for both polynomials' roots:
    half the compile time of two, for a few more flops)."""
    c = charpoly_at_speed(Q, U)
    return jnp.where(odd, c[-1], hurwitz_determinant(c, Q.shape[0] - 2))


def _narrow(a, z, sign_a, grid, S, which):
    """The grid cell (cut to ``[a, z]``) where a function with one root in ``[a, z]`` and sign
    ``sign_a`` at ``a`` changes sign, from its signs on ``grid`` (``S[which]``, bool, >= 0; one
    row per boundary function); ``[a, z]`` itself where no grid point lies inside.  O(grid) once
    per function, then a search per interval."""
    G = grid.shape[0]
    change = S[:, :-1] != S[:, 1:]
    idx = jnp.arange(G - 1, dtype=jnp.int32)
    next_change = jax.lax.cummin(jnp.where(change, idx, jnp.int32(G)), axis=1, reverse=True)
    ia = jnp.searchsorted(grid, a, side="right").astype(jnp.int32)  # first grid point above a
    iz = jnp.searchsorted(grid, z, side="left").astype(jnp.int32)  # grid points inside: ia .. iz - 1
    inside = ia < iz
    first = jnp.clip(ia, 0, G - 1)
    differs = S[which, first] != (sign_a > 0)
    j = next_change[which, jnp.clip(ia, 0, G - 2)]
    cell = (j >= ia) & (j + 1 < iz)  # the sign changes between two grid points inside
    last = grid[jnp.clip(iz - 1, 0, G - 1)]
    lo = jnp.where(inside & ~differs, jnp.where(cell, grid[jnp.clip(j, 0, G - 1)], last), a)
    hi = jnp.where(inside, jnp.where(differs, grid[first], jnp.where(cell, grid[jnp.clip(j + 1, 0, G - 1)], z)), z)
    return lo, hi


@functools.partial(jax.custom_jvp, nondiff_argnums=(7,))
def _refine(Q, a, b, fa, fb, used, odd, n_iter):
    """Root speeds (m/s, NaN where unused) in the brackets ``[a, b]`` (``fa``, ``fb``: the
    boundary function there): the end where it is exactly zero (a root on a grid point or a
    halving point), else Illinois regula falsi on :func:`_boundary_function` where it changes
    sign across the bracket, else the bracket's midpoint.  Differentiated implicitly
    (:func:`_refine_jvp`)."""

    def f(U):
        return jax.vmap(_boundary_function, in_axes=(None, 0, 0))(Q, U, odd)

    ok = fa * fb < 0
    at_end = jnp.where(fa == 0, a, b)

    def step(i, state):
        a, fa, b, fb, best, fbest = state
        den = jnp.where(fb != fa, fb - fa, 1.0)
        secant = jnp.where(fb != fa, b - fb * (b - a) / den, 0.5 * (a + b))
        x = jnp.where(i < N_BISECT_FIRST, 0.5 * (a + b), secant)
        x = jnp.clip(x, jnp.minimum(a, b), jnp.maximum(a, b))
        fx = f(x)
        swap = fx * fb < 0
        a, fa = jnp.where(swap, b, a), jnp.where(swap, fb, jnp.where(i < N_BISECT_FIRST, fa, 0.5 * fa))
        b, fb = x, fx
        better = jnp.abs(fx) < jnp.abs(fbest)
        return a, fa, b, fb, jnp.where(better, x, best), jnp.where(better, fx, fbest)

    first_best = jnp.where(jnp.abs(fa) < jnp.abs(fb), a, b)
    state = (a, fa, b, fb, first_best, jnp.minimum(jnp.abs(fa), jnp.abs(fb)))
    best = jax.lax.fori_loop(0, n_iter, step, state)[4]
    speed = jnp.where(ok, best, jnp.where((fa == 0) | (fb == 0), at_end, 0.5 * (a + b)))
    return jnp.where(used, speed, jnp.nan)


@_refine.defjvp
def _refine_jvp(n_iter, primals, tangents):
    """Implicit-function theorem at the root: ``dU* = -(df/dQ . dQ) / (df/dU)``.

    Only ``f`` is differentiated, at ``U*``; the brackets and kinds carry no derivative.  Slots
    without a smooth root get NaN by a select, not a product, so that in reverse mode their
    zero cotangents stay zero.
    """
    Q, a, b, fa, fb, used, odd = primals
    dQ = tangents[0]
    U = _refine(Q, a, b, fa, fb, used, odd, n_iter)

    def f(Q, U):
        return jax.vmap(_boundary_function, in_axes=(None, 0, 0))(Q, U, odd)

    valid = used & (fa * fb <= 0) & ((fa != 0) | (fb != 0))  # a root there (a sign change or an exact zero)
    U_safe = jax.lax.stop_gradient(jnp.where(valid, U, a))  # finite everywhere: no NaN in the linear map
    df_dU = jax.jvp(lambda U: f(Q, U), (U_safe,), (jnp.ones_like(U_safe),))[1]
    valid = valid & (df_dU != 0)
    scale = jnp.where(valid, -1.0 / jnp.where(valid, df_dU, 1.0), 0.0)
    df = jax.jvp(lambda Q: f(Q, U_safe), (Q,), (dQ,))[1]
    return U, jnp.where(valid, df * scale, jnp.nan)


def _roots(Q, Q0, a, z, sign_a, resolved, grid, S, odd, n_iter):
    """Refined roots from isolating intervals (``odd``: a root of D0, else of D1): the refinement
    starts from the narrowed grid cell where the function, evaluated directly, changes sign
    across it, else from the isolating interval itself (one evaluation for all four ends)."""
    used = jnp.isfinite(a)
    a, z = jnp.where(used, a, 1.0), jnp.where(used, z, 2.0)  # unused slots: any finite bracket
    an, zn = _narrow(a, z, sign_a, grid, S, jnp.where(odd, 0, 1))
    R = a.shape[0]
    f = jax.vmap(_boundary_function, in_axes=(None, 0, 0))(Q0, jnp.concatenate([an, zn, a, z]), jnp.tile(odd, 4))
    fan, fzn, fa, fz = f[:R], f[R : 2 * R], f[2 * R : 3 * R], f[3 * R :]
    fine = resolved & (fan * fzn <= 0)  # a sign change, or an exact zero at an end
    return _refine(Q, jnp.where(fine, an, a), jnp.where(fine, zn, z), jnp.where(fine, fan, fa),
                   jnp.where(fine, fzn, fz), used, odd, n_iter)  # fmt: skip


def _same_degree(D0, D1):
    """``D0`` and ``D1`` (Bernstein coefficients) stacked at their common (the higher) degree."""
    D = max(D0.shape[-1], D1.shape[-1]) - 1
    return jnp.stack([elevate(D0, D), elevate(D1, D)])


def find_boundaries(Q, lo, hi, grid, signs=None, *, max_boundaries: int = MAX_BOUNDARIES,
                    n_iter: int = N_REFINE) -> BoundarySet:  # fmt: skip
    """Every stability boundary in ``(lo, hi)`` m/s of one design and control (module docstring).

    ``Q[a, b]``: the characteristic polynomial's coefficient of ``lambda^a U^b``
    (:meth:`jaxmoto.LinearModel.charpoly_in_speed`); ``grid``: increasing speeds in ``[lo, hi]``
    that start the refinement (any grid: what is found does not depend on it); ``signs``:
    :func:`grid_signs` on ``grid`` if the caller has them.  Differentiable in ``Q``.
    """
    Q0 = jax.lax.stop_gradient(Q)
    D0, D1 = boundary_polynomials(Q0, lo, hi)
    if signs is None:
        signs = grid_signs(Q0, grid)
    _, s0, s1 = signs
    R = max_boundaries + EXTRA_SLOTS
    # Both polynomials at one degree (elevation is exact and never adds sign changes), so that
    # one while_loop isolates both.
    a, z, sa, ok, n_found, n_open, cut = jax.vmap(lambda b: isolate(b, lo, hi, max_roots=R))(_same_degree(D0, D1))
    # Past ``cut`` a root may be missing (more than R of one polynomial, or the isolation's
    # budget): nothing there is verified or reported, and ``count`` says so.
    cut = jnp.min(cut)
    # One slot always unused (NaN, NaN tangent): the fill of the boundary arrays below, so that
    # their empty slots have NaN tangents in forward mode as the single-point API documents.
    nan = jnp.full(1, jnp.nan, a.dtype)
    odd = jnp.concatenate([jnp.ones(R, bool), jnp.zeros(R + 1, bool)])  # D0's roots, D1's, the spare
    sign_a = jnp.concatenate([sa[0], sa[1], jnp.ones(1, sa.dtype)])
    resolved = jnp.concatenate([ok[0], ok[1], jnp.zeros(1, bool)])
    speed = _roots(Q, Q0, jnp.concatenate([a[0], a[1], nan]), jnp.concatenate([z[0], z[1], nan]), sign_a, resolved,
                   grid, jnp.stack([s0, s1]), odd, n_iter)  # fmt: skip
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
    pick = jnp.nonzero(is_b, size=K, fill_value=K - 1)[0]
    found = jnp.sum(is_b, dtype=jnp.int32)
    filled = jnp.arange(K, dtype=jnp.int32) < found
    speed_all = speed[pick]  # past ``found``: the unused slot, NaN with a NaN tangent
    jump_all = jnp.where(filled, jump[pick], 0)
    after_all = jnp.where(filled, N[1:][pick], 0)
    kind = jnp.where(jump_all % 2 != 0, BoundaryKind.DIVERGENCE, BoundaryKind.OSCILLATORY)
    kind = jnp.where(jump_all != 0, kind, BoundaryKind.NONE).astype(jnp.int8)
    direction = jnp.sign(jump_all).astype(jnp.int8)
    lost = jnp.sum(jnp.maximum(n_found - R, 0) + n_open, dtype=jnp.int32)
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


def boundaries_from_poly(Q, grid, *, max_boundaries: int = MAX_BOUNDARIES, n_iter: int = N_REFINE):
    """``(speed, kind, direction)`` of :func:`find_boundaries` on ``[grid[0], grid[-1]]``."""
    b = find_boundaries(Q, grid[0], grid[-1], grid, max_boundaries=max_boundaries, n_iter=n_iter)
    return b.speed, b.kind, b.direction
