"""Stability of straight running: eigenvalues, classes, boundaries and critical speeds.

Each (design, speed, control) point is classified from the eigenvalues of the state matrix
(:meth:`jaxmoto.LinearModel.state_space`):

* ``STABLE`` (0): no eigenvalue has a positive real part;
* ``DIVERGENT`` (1): a real eigenvalue has a positive real part (and no complex pair does);
* ``OSCILLATORY`` (2): a complex pair has a positive real part (and no real eigenvalue does);
* ``BOTH`` (3): both;
* ``INVALID`` (-1): the design or speed is non-physical (the model's validity rules).

Tolerance: with ``s = max(1, max |lambda|)`` (1/s), a real part counts as positive when
``Re lambda > RE_RTOL * s`` (``RE_RTOL = 1e-10``, well above LAPACK's backward error of a few
``eps * ||A||`` but far below any physically meaningful growth rate), and an eigenvalue is
complex when ``|Im lambda| > IM_RTOL * s`` (``IM_RTOL = 1e-8``: a real double root splits
into a pair of size ~ sqrt(eps) s under round-off, so smaller imaginary parts are not a
reliable sign of oscillation).  A point exactly on a boundary is therefore ``STABLE``.

Boundaries in speed are where the number of eigenvalues in the right half-plane, ``N(U)``,
changes; a real eigenvalue crossing zero changes ``N`` by one (its parity flips with the sign of
``det A``), a complex pair crossing the imaginary axis by two.  A real pair turning complex is
not a boundary.  Boundaries are bracketed on a speed grid where the Routh count of the
characteristic polynomial changes and refined by regula falsi on det A (a real crossing) or the
Hurwitz determinant Delta_(n-1) (a complex pair), with bisection on the count as the fallback
(:func:`boundaries_from_poly`), to well below 1e-6 m/s; two crossings closer together than the
grid spacing are not resolved.
"""

from __future__ import annotations

import enum
import functools
import itertools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .polynomial import charpoly_at_speed, hurwitz_determinant, routh_count

__all__ = [
    "GRID_STEP",
    "IM_RTOL",
    "MAX_BOUNDARIES",
    "MAX_INTERVALS",
    "RE_RTOL",
    "SPEED_RANGE",
    "Boundary",
    "BoundaryKind",
    "StabilityClass",
    "boundaries_from_poly",
    "boundaries_to_list",
    "class_from_counts",
    "counts_from_eigenvalues",
    "intervals_between",
    "intervals_from_grid",
    "lowest_where",
    "sorted_eigenvalues",
    "speed_grid",
    "widest_stable_width",
]


RE_RTOL = 1e-10


IM_RTOL = 1e-8


#: Default speed range (m/s) for critical speeds, boundaries and intervals.
SPEED_RANGE = (0.5, 60.0)


#: Default grid spacing (m/s) used to bracket boundaries before they are refined.
GRID_STEP = 0.05


#: Refinement steps of :func:`boundaries_from_poly`: the regula falsi converges to ~1e-13 m/s in
#: ten (measured on 58,000 boundaries of 20,000 random designs); the count-bisection fallback,
#: needed for about 0.05 % of them, reaches (cell) / 2**20, below 3e-7 m/s for 0.25 m/s cells.
N_REFINE = 20


#: Plain bisections before regula falsi in :func:`boundaries_from_poly`.
N_BISECT_FIRST = 3


#: Most boundaries reported per design and control, by the single-point API and by surveys alike
#: (Table 1 has 2 with fixed and 3 with free control in 0.5-60 m/s; a survey also stores the grid
#: count of sign changes, so truncation is visible).
MAX_BOUNDARIES = 8
#: Stable intervals per design and control: boundaries cut the speed range into at most
#: ``MAX_BOUNDARIES + 1`` pieces, and no two neighbouring pieces are both stable.
MAX_INTERVALS = MAX_BOUNDARIES // 2 + 1


class StabilityClass(enum.IntEnum):
    """Class code of a (design, speed, control) point; stored as int8."""

    INVALID = -1
    STABLE = 0
    DIVERGENT = 1
    OSCILLATORY = 2
    BOTH = 3


class BoundaryKind(enum.IntEnum):
    """What crosses the imaginary axis at a stability boundary."""

    NONE = 0
    DIVERGENCE = 1  #: a real eigenvalue passes through the origin
    OSCILLATORY = 2  #: a complex pair crosses the imaginary axis


class Boundary(NamedTuple):
    """A stability boundary in speed."""

    speed: float  #: m/s
    kind: str  #: "divergence" or "oscillatory"
    destabilising: bool  #: True if eigenvalues enter the right half-plane as speed increases


def sorted_eigenvalues(A):
    """Eigenvalues of ``A`` sorted by decreasing real part (then decreasing imaginary part)."""
    lam = jnp.linalg.eigvals(A)
    order = jnp.lexsort((-lam.imag, -lam.real))
    return lam[order]


def counts_from_eigenvalues(lam, re_tol=None, xp=jnp):
    """``(n_real_rhp, n_complex_rhp)`` with the tolerances of the module docstring.

    ``lam`` has the eigenvalues on its last axis (any leading batch axes); ``re_tol=0`` counts
    strictly positive real parts.  ``xp=numpy`` applies the same rules in NumPy (the benchmark's
    baseline).
    """
    scale = xp.maximum(1.0, xp.max(xp.abs(lam), axis=-1, keepdims=True))
    tol = RE_RTOL * scale if re_tol is None else re_tol
    unstable = lam.real > tol
    cplx = xp.abs(lam.imag) > IM_RTOL * scale
    return xp.sum(unstable & ~cplx, axis=-1), xp.sum(unstable & cplx, axis=-1)


def class_from_counts(n_real, n_cplx, xp=jnp):
    """Class code (int8) from right-half-plane counts (``xp=numpy`` for NumPy arrays)."""
    return (xp.where(n_real > 0, 1, 0) + xp.where(n_cplx > 0, 2, 0)).astype(xp.int8)


def intervals_from_grid(grid, n_grid, speed, max_intervals):
    """Stable speed intervals ``(max_intervals, 2)`` (NaN-padded) from boundary speeds and the
    right-half-plane counts on the bracketing grid, without evaluating the model again.

    Each boundary was found in its own grid cell, so the count on the piece after a boundary is
    the grid count at the right end of that boundary's cell.
    """
    finite = jnp.isfinite(speed)
    b = jnp.sort(jnp.where(finite, speed, jnp.inf))
    nb = jnp.sum(finite)
    cell = jnp.clip(jnp.searchsorted(grid, b) - 1, 0, grid.size - 2)
    after = n_grid[cell + 1]
    lo = jnp.concatenate([grid[:1], b])
    hi = jnp.concatenate([b, grid[-1:]])
    hi = jnp.where(jnp.arange(hi.size) == nb, grid[-1], hi)
    counts = jnp.concatenate([n_grid[:1], after])
    stable = (jnp.arange(lo.size) <= nb) & (counts == 0)
    order = jnp.argsort(~stable, stable=True)[:max_intervals]
    return jnp.where(stable[order][:, None], jnp.stack([lo[order], hi[order]], axis=1), jnp.nan)


def lowest_where(speed, mask):
    """The lowest of ``speed[mask]`` (1-D boundary slots), NaN where ``mask`` is all False.

    Picked by ``argmin`` and an index: the derivative is that one slot's by construction, so
    another slot's NaN tangent cannot leak in.
    """
    i = jnp.argmin(jnp.where(mask, speed, jnp.inf))
    return jnp.where(jnp.any(mask), speed[i], jnp.nan)


def widest_stable_width(intervals):
    """Width (m/s) of the widest stable interval of ``intervals`` (``(..., k, 2)`` rows
    ``[low, high]``, NaN-padded, as :func:`intervals_from_grid` gives); 0 where there is none.

    ``max_k (high_k - low_k)``: differentiable almost everywhere, its derivative that of the
    widest interval's ends (boundaries: implicit-function theorem; an end at the edge of the
    speed range: 0).  Where two intervals are equally wide the derivative is that of the first.
    The widest interval is picked by ``argmax`` and read by a gather rather than by ``max``, whose
    derivative multiplies every slot's tangent by an indicator: a NaN tangent of another interval
    (an end the count-bisection fallback gave, :func:`boundaries_from_poly`) would give NaN * 0.
    """
    width = intervals[..., 1] - intervals[..., 0]
    width = jnp.where(jnp.isnan(width), 0.0, width)
    k = jnp.argmax(width, axis=-1)
    return jnp.take_along_axis(width, k[..., None], axis=-1)[..., 0]


def _boundary_function(Q, U, odd):
    """The smooth function whose zero is a boundary: det A (the constant coefficient ``c[-1]``)
    for an odd change of the Routh count, the Hurwitz determinant Delta_(n-1) for an even one."""
    deg = Q.shape[0] - 1
    c = charpoly_at_speed(Q, U)
    return jnp.where(odd, c[-1], hurwitz_determinant(c, deg - 1))


def boundaries_from_poly(Q, grid, *, n_grid=None, max_boundaries=MAX_BOUNDARIES, n_iter=N_REFINE):
    """Stability boundaries from a characteristic polynomial in closed form in speed.

    ``Q[a, b]`` (:func:`jaxmoto.core.polynomial.poly_det`) gives the coefficients at any U by Horner.
    Brackets are the cells of ``grid`` where the Routh count changes (``n_grid``: the counts on
    ``grid``, if the caller has them); in each, a safeguarded Illinois (regula falsi) iteration
    finds the zero of a smooth function that changes sign exactly there: the constant
    coefficient (det A) for an odd change of the count -- a real eigenvalue through the origin --
    and the Hurwitz determinant Delta_(n-1) for an even one -- a complex pair through the
    imaginary axis.  If that function unexpectedly has no sign change across the cell, bisection
    on the count is used instead.  Returns ``(speed, kind, direction)`` arrays of length
    ``max_boundaries``: speed in m/s (NaN where unused), :class:`BoundaryKind` codes and +1
    (destabilising with increasing speed) / -1 / 0.

    Derivatives: the speeds are differentiable in ``Q`` (so, through
    :meth:`jaxmoto.LinearModel.charpoly_in_speed`, in the parameters) by the implicit-function
    theorem, never through the iterations: a boundary ``U*`` is a root of ``f(Q, U) = 0`` (the
    function above), so ``dU* = -(df/dQ . dQ) / (df/dU)`` at ``U*`` (:func:`_refine`, a
    ``jax.custom_jvp``; the values are those of the plain iteration, bit for bit).  The tangent
    is NaN in forward mode (``jax.jvp``, ``jax.jacfwd``) where a slot is unused, where the
    count-bisection fallback gave the speed (no smooth root there) or where ``df/dU = 0`` (a
    double root); in reverse mode (``jax.grad``, ``jax.vjp``) those slots contribute nothing,
    so that a gradient of the boundaries that exist is not poisoned by the empty slots.  Works
    under ``vmap`` and adds no LAPACK call.
    """
    count = jax.vmap(lambda U: routh_count(charpoly_at_speed(Q, U)))
    n = count(grid) if n_grid is None else n_grid
    idx = jnp.nonzero(n[1:] != n[:-1], size=max_boundaries, fill_value=-1)[0]
    used = idx >= 0
    safe = jnp.where(used, idx, 0)
    jump = n[safe + 1] - n[safe]
    odd = jump % 2 != 0
    speed = _refine(Q, grid[safe], grid[safe + 1], odd, n[safe], used, n_iter)
    kind = jnp.where(odd, BoundaryKind.DIVERGENCE, BoundaryKind.OSCILLATORY)
    kind = jnp.where(used, kind, BoundaryKind.NONE).astype(jnp.int8)
    direction = jnp.where(used, jnp.sign(jump), 0).astype(jnp.int8)
    return speed, kind, direction


def _regula_falsi_ok(Q, a, b, odd):
    """Whether the smooth function changes sign across each bracket (the regula falsi route)."""
    f = jax.vmap(_boundary_function, in_axes=(None, 0, 0))
    return f(Q, a, odd) * f(Q, b, odd) < 0


@functools.partial(jax.custom_jvp, nondiff_argnums=(6,))
def _refine(Q, a, b, odd, n_lo, used, n_iter):
    """Boundary speeds (m/s, NaN where unused) in the brackets ``[a, b]``: Illinois regula falsi
    on :func:`_boundary_function` where it changes sign across the bracket, else bisection on
    the Routh count (``n_lo``: the count at ``a``).  Differentiated implicitly (see
    :func:`_refine_jvp`)."""
    count = jax.vmap(lambda U: routh_count(charpoly_at_speed(Q, U)))

    def f(U):
        return jax.vmap(_boundary_function, in_axes=(None, 0, 0))(Q, U, odd)

    fa, fb = f(a), f(b)
    ok = fa * fb < 0
    lo, hi = a, b

    def step(i, state):
        a, fa, b, fb, best, fbest, lo, hi = state
        # A few bisections first (they tame very unequal end values), then Illinois regula
        # falsi (superlinear); the returned root is the iterate with the smallest |f|.
        den = jnp.where(fb != fa, fb - fa, 1.0)
        secant = jnp.where(fb != fa, b - fb * (b - a) / den, 0.5 * (a + b))
        x = jnp.where(i < N_BISECT_FIRST, 0.5 * (a + b), secant)
        x = jnp.clip(x, jnp.minimum(a, b), jnp.maximum(a, b))
        fx = f(x)
        swap = fx * fb < 0
        a, fa = jnp.where(swap, b, a), jnp.where(swap, fb, jnp.where(i < N_BISECT_FIRST, fa, 0.5 * fa))
        b, fb = x, fx
        better = jnp.abs(fx) < jnp.abs(fbest)
        best, fbest = jnp.where(better, x, best), jnp.where(better, fx, fbest)
        # Bisection on the count (the fallback), advanced in step.
        mid = 0.5 * (lo + hi)
        same = count(mid) == n_lo
        lo, hi = jnp.where(same, mid, lo), jnp.where(same, hi, mid)
        return a, fa, b, fb, best, fbest, lo, hi

    first_best = jnp.where(jnp.abs(fa) < jnp.abs(fb), a, b)
    state = (a, fa, b, fb, first_best, jnp.minimum(jnp.abs(fa), jnp.abs(fb)), lo, hi)
    _, _, _, _, best, _, lo, hi = jax.lax.fori_loop(0, n_iter, step, state)
    speed = jnp.where(ok, best, 0.5 * (lo + hi))
    return jnp.where(used, speed, jnp.nan)


@_refine.defjvp
def _refine_jvp(n_iter, primals, tangents):
    """Implicit-function theorem at the root: ``dU* = -(df/dQ . dQ) / (df/dU)``.

    The iterations are not differentiated: the primal is :func:`_refine` itself (so higher
    derivatives go through this rule again) and only ``f`` is differentiated, at ``U*``: its
    directional derivative in ``Q`` by ``jax.jvp`` and its slope in ``U`` by ``jax.jvp`` with a
    unit tangent.  The brackets, kinds and counts carry no derivative (a root does not move with
    its bracket).  Slots without a smooth root get NaN by a select, not a product, so that in
    reverse mode their zero cotangents stay zero.
    """
    Q, a, b, odd, n_lo, used = primals
    dQ = tangents[0]
    U = _refine(Q, a, b, odd, n_lo, used, n_iter)
    valid = used & _regula_falsi_ok(Q, a, b, odd)
    U_safe = jax.lax.stop_gradient(jnp.where(valid, U, a))  # finite everywhere: no NaN in the linear map

    def f(Q, U):
        return jax.vmap(_boundary_function, in_axes=(None, 0, 0))(Q, U, odd)

    df_dU = jax.jvp(lambda U: f(Q, U), (U_safe,), (jnp.ones_like(U_safe),))[1]
    valid = valid & (df_dU != 0)
    scale = jnp.where(valid, -1.0 / jnp.where(valid, df_dU, 1.0), 0.0)
    df = jax.jvp(lambda Q: f(Q, U_safe), (Q,), (dQ,))[1]
    return U, jnp.where(valid, df * scale, jnp.nan)


def boundaries_to_list(speed, kind, direction) -> list[Boundary]:
    """Convert :func:`boundaries_from_poly` arrays of one design to :class:`Boundary` tuples."""
    out = []
    for s, k, d in zip(np.asarray(speed), np.asarray(kind), np.asarray(direction), strict=True):
        if np.isfinite(s):
            out.append(Boundary(float(s), BoundaryKind(int(k)).name.lower(), bool(d > 0)))
    return out


def speed_grid(speed_range=SPEED_RANGE, step: float = GRID_STEP) -> np.ndarray:
    """The bracketing grid: ``speed_range`` split into steps of at most ``step`` m/s."""
    lo, hi = _check_range(speed_range)
    n = max(2, math.ceil((hi - lo) / step) + 1)
    return np.linspace(lo, hi, n)


def _check_range(speed_range):
    try:
        lo, hi = (float(x) for x in speed_range)
    except (TypeError, ValueError):
        raise ValueError(f"speed_range must be a pair (low, high) in m/s, got {speed_range!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise ValueError(f"speed_range must satisfy 0 < low < high (m/s), got {speed_range!r}")
    return lo, hi


def intervals_between(bounds, lo, hi, is_stable) -> list[tuple[float, float]]:
    """Stable intervals of ``[lo, hi]`` cut at the boundary speeds; ``is_stable(U)`` tests a
    speed inside each piece (any model).  Adjacent stable pieces are merged."""
    edges = [float(lo)] + [b.speed for b in bounds] + [float(hi)]
    out: list[tuple[float, float]] = []
    for a, b in itertools.pairwise(edges):
        if b > a and is_stable(0.5 * (a + b)):
            if out and out[-1][1] == a:
                out[-1] = (out[-1][0], b)
            else:
                out.append((a, b))
    return out
