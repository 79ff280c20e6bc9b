"""Stability of straight running: eigenvalues, classes, boundaries and critical speeds.

Each (design, speed, control) point is classified from the eigenvalues of the state matrix
(:func:`jaxmoto.state_matrix`):

* ``STABLE`` (0): no eigenvalue has a positive real part;
* ``DIVERGENT`` (1): a real eigenvalue has a positive real part (and no complex pair does);
* ``OSCILLATORY`` (2): a complex pair has a positive real part (and no real eigenvalue does);
* ``BOTH`` (3): both;
* ``INVALID`` (-1): the design or speed is non-physical (:func:`jaxmoto.validity`).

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
import itertools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._checks import as_float64, check_choice
from .hurwitz import charpoly_at_speed, hurwitz_determinant, poly_det, routh_count
from .model import CONTROLS, STATES, _checked, _checked_speeds, poly_matrix_kernel, state_space_kernel
from .params import Params, as_float64_params
from .steady import curvature_coefficients_kernel

__all__ = [
    "IM_RTOL",
    "RE_RTOL",
    "Boundary",
    "StabilityClass",
    "StrategyCase",
    "classify",
    "critical_speeds",
    "eigenvalue_sweep",
    "eigenvalues",
    "stability_boundaries",
    "stable_intervals",
    "strategy_case",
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
#: Most boundaries reported per design and control (enough for every design seen so far: 2).
MAX_BOUNDARIES = 8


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


class StrategyCase(enum.IntEnum):
    """Steering strategy of section 4.5, from the closed-form critical speeds.

    ``A``: U_c' < U_c (free control's critical speed below fixed control's; steer by free
    control at low speeds); ``B``: equal within the tolerance of :func:`strategy_case`;
    ``C``: U_c' > U_c.  Where a critical speed does not exist the case is undefined and a named
    outcome is returned instead: ``FIXED_UNDERSTEER`` (P1 >= 0, no U_c),
    ``FREE_UNDERSTEER`` (P2 >= 0, no U_c'), ``BOTH_UNDERSTEER``.
    """

    INVALID = -1
    A = 0
    B = 1
    C = 2
    FIXED_UNDERSTEER = 3
    FREE_UNDERSTEER = 4
    BOTH_UNDERSTEER = 5


class Boundary(NamedTuple):
    """A stability boundary in speed."""

    speed: float  #: m/s
    kind: str  #: "divergence" or "oscillatory"
    destabilising: bool  #: True if eigenvalues enter the right half-plane as speed increases


# ---------------------------------------------------------------------------------------
# Kernels (pure jnp; one design and speed; vmapped at the boundaries below)


def sorted_eigenvalues(A):
    """Eigenvalues of ``A`` sorted by decreasing real part (then decreasing imaginary part)."""
    lam = jnp.linalg.eigvals(A)
    order = jnp.lexsort((-lam.imag, -lam.real))
    return lam[order]


def eigenvalues_kernel(p: Params, U, control: str):
    """Eigenvalues of the state matrix, sorted by decreasing real part (then imaginary part)."""
    return sorted_eigenvalues(state_space_kernel(p, U, control)[0])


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


def classify_kernel(p: Params, U, control: str):
    return class_from_counts(*counts_from_eigenvalues(eigenvalues_kernel(p, U, control)))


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


def poly_kernel(p: Params, control: str):
    """Characteristic polynomial of one design as a polynomial in lambda and U (``Q[a, b]``)."""
    E = poly_matrix_kernel(p, control)
    return poly_det(E, len(STATES[control]), 2 * len(E))  # U P: U-degree <= 2 per row


def boundaries_from_poly(Q, grid, *, n_grid=None, max_boundaries=MAX_BOUNDARIES, n_iter=N_REFINE):
    """Stability boundaries from a characteristic polynomial in closed form in speed.

    ``Q[a, b]`` (:func:`jaxmoto.hurwitz.poly_det`) gives the coefficients at any U by Horner.
    Brackets are the cells of ``grid`` where the Routh count changes (``n_grid``: the counts on
    ``grid``, if the caller has them); in each, a safeguarded Illinois (regula falsi) iteration
    finds the zero of a smooth function that changes sign exactly there: the constant
    coefficient (det A) for an odd change of the count -- a real eigenvalue through the origin --
    and the Hurwitz determinant Delta_(n-1) for an even one -- a complex pair through the
    imaginary axis.  If that function unexpectedly has no sign change across the cell, bisection
    on the count is used instead.  Returns ``(speed, kind, direction)`` arrays of length
    ``max_boundaries``: speed in m/s (NaN where unused), :class:`BoundaryKind` codes and +1
    (destabilising with increasing speed) / -1 / 0.
    """
    deg = Q.shape[0] - 1

    count = jax.vmap(lambda U: routh_count(charpoly_at_speed(Q, U)))
    n = count(grid) if n_grid is None else n_grid
    idx = jnp.nonzero(n[1:] != n[:-1], size=max_boundaries, fill_value=-1)[0]
    used = idx >= 0
    safe = jnp.where(used, idx, 0)
    jump = n[safe + 1] - n[safe]
    odd = jump % 2 != 0

    def f_one(U, is_odd):
        c = charpoly_at_speed(Q, U)
        return jnp.where(is_odd, c[-1], hurwitz_determinant(c, deg - 1))

    def f(U):
        return jax.vmap(f_one)(U, odd)

    a, b = grid[safe], grid[safe + 1]
    fa, fb = f(a), f(b)
    ok = fa * fb < 0
    lo, hi, n_lo = a, b, n[safe]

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
    kind = jnp.where(odd, BoundaryKind.DIVERGENCE, BoundaryKind.OSCILLATORY)
    speed = jnp.where(used, speed, jnp.nan)
    kind = jnp.where(used, kind, BoundaryKind.NONE).astype(jnp.int8)
    direction = jnp.where(used, jnp.sign(jump), 0).astype(jnp.int8)
    return speed, kind, direction


def boundaries_kernel(p: Params, grid, control: str):
    """Stability boundaries of one Yeh & Chen design and control (:func:`boundaries_from_poly`)."""
    return boundaries_from_poly(poly_kernel(p, control), grid)


def boundaries_to_list(speed, kind, direction) -> list[Boundary]:
    """Convert :func:`boundaries_from_poly` arrays of one design to :class:`Boundary` tuples."""
    out = []
    for s, k, d in zip(np.asarray(speed), np.asarray(kind), np.asarray(direction), strict=True):
        if np.isfinite(s):
            out.append(Boundary(float(s), BoundaryKind(int(k)).name.lower(), bool(d > 0)))
    return out


def closed_form_critical_speeds_kernel(p: Params):
    """U_c (eq (10)) and U_c' (eq (20)) from P1 and P2: ``sqrt(-1/P)``, NaN if ``P >= 0``."""
    cc = curvature_coefficients_kernel(p)

    def crit(P):
        return jnp.where(P < 0, jnp.sqrt(-1.0 / jnp.where(P < 0, P, -1.0)), jnp.nan)

    return crit(cc.P1), crit(cc.P2)


def strategy_kernel(Uc, Ucp, rtol=1e-3):
    """:class:`StrategyCase` code from U_c and U_c' (NaN = does not exist)."""
    has_c, has_cp = jnp.isfinite(Uc), jnp.isfinite(Ucp)
    close = jnp.abs(Ucp - Uc) <= rtol * jnp.maximum(Uc, Ucp)
    case = jnp.where(close, StrategyCase.B, jnp.where(Ucp < Uc, StrategyCase.A, StrategyCase.C))
    case = jnp.where(~has_c & has_cp, StrategyCase.FIXED_UNDERSTEER, case)
    case = jnp.where(has_c & ~has_cp, StrategyCase.FREE_UNDERSTEER, case)
    case = jnp.where(~has_c & ~has_cp, StrategyCase.BOTH_UNDERSTEER, case)
    return case.astype(jnp.int8)


# ---------------------------------------------------------------------------------------
# Jitted entry points, defined once.

_eig_jit = jax.jit(eigenvalues_kernel, static_argnames="control")
_classify_jit = jax.jit(classify_kernel, static_argnames="control")
_boundaries_jit = jax.jit(boundaries_kernel, static_argnames="control")
_closed_form_jit = jax.jit(closed_form_critical_speeds_kernel)


def _eig_sweep(p, speeds, control):
    return jax.vmap(lambda U: eigenvalues_kernel(p, U, control))(speeds)


_eig_sweep_jit = jax.jit(_eig_sweep, static_argnames="control")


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


def eigenvalues(p: Params, U, control: str):
    """Eigenvalues (1/s, complex128) of the state matrix, sorted by decreasing real part.

    Parameters
    ----------
    p : Params
        One design.
    U : float
        Forward speed, m/s (> 0).
    control : {"fixed", "free"}
        Steering control: 4 eigenvalues for fixed, 6 for free.
    """
    p, U, control = _checked(p, U, control)
    return _eig_jit(p, U, control=control)


def eigenvalue_sweep(p: Params, speeds, control: str):
    """Eigenvalues over many speeds at once: ``(len(speeds), n)`` complex array, each row sorted
    by decreasing real part (as :func:`eigenvalues`), for root loci and Figs 8 and 10.

    Parameters
    ----------
    p : Params
        One design.
    speeds : array
        Forward speeds, m/s (> 0).
    control : {"fixed", "free"}
        Steering control.
    """
    p, speeds, control = _checked_speeds(p, speeds, control)
    return _eig_sweep_jit(p, speeds, control=control)


def classify(p: Params, U, control: str) -> StabilityClass:
    """:class:`StabilityClass` of one (design, speed, control) point (see module docstring).

    Parameters
    ----------
    p : Params
        One design.
    U : float
        Forward speed, m/s (> 0).
    control : {"fixed", "free"}
        Steering control.
    """
    p, U, control = _checked(p, U, control)
    return StabilityClass(int(_classify_jit(p, U, control=control)))


def _design(p, speed_range, step):
    p = as_float64_params(p)
    grid = speed_grid(speed_range, step)
    _checked(p, float(grid[0]), "free")
    return p, grid


def stability_boundaries(p: Params, control: str, speed_range=SPEED_RANGE, *, step: float = GRID_STEP):
    """Every stability boundary of one design and control within ``speed_range``.

    Parameters
    ----------
    p : Params
        One design.
    control : {"fixed", "free"}
        Steering control.
    speed_range : (float, float)
        Speeds searched, m/s (default 0.5-60).
    step : float
        Bracketing grid spacing, m/s; crossings closer than this are not separated.

    Returns
    -------
    list of :class:`Boundary`, in increasing speed.
    """
    control = check_choice(control, "control", CONTROLS)
    p, grid = _design(p, speed_range, step)
    return boundaries_to_list(*_boundaries_jit(p, jnp.asarray(grid), control=control))


def stable_intervals(p: Params, control: str, speed_range=SPEED_RANGE, *, step: float = GRID_STEP):
    """Speed intervals ``[(low, high), ...]`` (m/s) within ``speed_range`` where ``control`` is stable.

    Parameters
    ----------
    p : Params
        One design.
    control : {"fixed", "free"}
        Steering control.
    speed_range : (float, float)
        Speeds searched, m/s (default 0.5-60); an interval touching an end of the range is
        cut there.
    step : float
        Bracketing grid spacing, m/s.
    """
    control = check_choice(control, "control", CONTROLS)
    p, grid = _design(p, speed_range, step)
    bounds = stability_boundaries(p, control, speed_range, step=step)
    stable = lambda U: classify(p, U, control) == StabilityClass.STABLE  # noqa: E731
    return intervals_between(bounds, grid[0], grid[-1], stable)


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


def critical_speeds(p: Params, speed_range=SPEED_RANGE, *, step: float = GRID_STEP) -> dict[str, float]:
    """The paper's critical speeds (m/s) of one design; NaN where none lies in ``speed_range``.

    * ``"fixed"``: U_c, eq (10), ``sqrt(-1/P1)``: the only speed where a real eigenvalue of fixed
      control crosses zero (det A is proportional to 1 + P1 U^2);
    * ``"free_divergence"``: U_c', eq (20), ``sqrt(-1/P2)``, likewise for free control;
    * ``"free_oscillatory"``: U_c'', the lowest speed where a complex pair of free control
      crosses the imaginary axis, refined by regula falsi on the Hurwitz determinant (to < 1e-6 m/s).

    Parameters
    ----------
    p : Params
        One design.
    speed_range : (float, float)
        Speeds searched, m/s (default 0.5-60).
    step : float
        Bracketing grid spacing for U_c'', m/s.
    """
    p, grid = _design(p, speed_range, step)
    lo, hi = float(grid[0]), float(grid[-1])
    Uc, Ucp = (float(x) for x in _closed_form_jit(p))

    def in_range(u):
        return u if lo <= u <= hi else math.nan

    osc = [b.speed for b in stability_boundaries(p, "free", speed_range, step=step) if b.kind == "oscillatory"]
    return {
        "fixed": in_range(Uc),
        "free_divergence": in_range(Ucp),
        "free_oscillatory": osc[0] if osc else math.nan,
    }


def strategy_case(p: Params, *, rtol: float = 1e-3) -> str:
    """Steering strategy of section 4.5: "A", "B", "C" or a named outcome.

    Uses the closed-form critical speeds U_c = sqrt(-1/P1) and U_c' = sqrt(-1/P2) (whatever
    their size): ``"A"`` if U_c' < U_c, ``"B"`` if ``|U_c' - U_c| <= rtol * max(U_c, U_c')``,
    ``"C"`` if U_c' > U_c; ``"fixed_understeer"`` if P1 >= 0 (no U_c), ``"free_understeer"`` if
    P2 >= 0 (no U_c'), ``"both_understeer"`` if neither exists.

    Parameters
    ----------
    p : Params
        One design.
    rtol : float
        Relative tolerance for case B (default 1e-3).
    """
    p = as_float64_params(p)
    _checked(p, 1.0, "free")
    rtol = float(as_float64(rtol, "rtol"))
    if not rtol >= 0:
        raise ValueError(f"rtol must be >= 0, got {rtol}")
    Uc, Ucp = _closed_form_jit(p)
    return _case_name(int(strategy_kernel(Uc, Ucp, rtol)))


def _case_name(code: int) -> str:
    case = StrategyCase(code)
    return case.name if case in (StrategyCase.A, StrategyCase.B, StrategyCase.C) else case.name.lower()
