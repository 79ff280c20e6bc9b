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
not a boundary.  They are found by :func:`jaxmoto.core.boundaries.find_boundaries`: every root
of det A and of the Hurwitz determinant Delta_(n-1) in the speed range is isolated (no speed
grid decides what is found), refined, and kept where the exact Routh count changes across it.
"""

from __future__ import annotations

import enum
import itertools
import math
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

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
    "boundaries_to_list",
    "check_range",
    "class_from_counts",
    "counts_from_eigenvalues",
    "intervals_between",
    "lowest_where",
    "sorted_eigenvalues",
    "speed_grid",
    "widest_stable_width",
]


RE_RTOL = 1e-10


IM_RTOL = 1e-8


#: Default speed range (m/s) for critical speeds, boundaries and intervals.
SPEED_RANGE = (0.5, 60.0)


#: Default grid spacing (m/s) of the grid that starts the refinement of boundaries (a performance
#: hint: which boundaries are found does not depend on it, :mod:`jaxmoto.core.boundaries`).
GRID_STEP = 0.05


#: Most boundaries reported per design and control, by the single-point API and by surveys alike
#: (Table 1 has 2 with fixed and 3 with free control in 0.5-60 m/s; a survey also stores the
#: count of boundaries found, so truncation is visible).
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


def lowest_where(speed, mask):
    """The lowest of ``speed[mask]`` (1-D boundary slots), NaN where ``mask`` is all False.

    Picked by ``argmin`` and an index: the derivative is that one slot's by construction, so
    another slot's NaN tangent cannot leak in.
    """
    i = jnp.argmin(jnp.where(mask, speed, jnp.inf))
    return jnp.where(jnp.any(mask), speed[i], jnp.nan)


def widest_stable_width(intervals):
    """Width (m/s) of the widest stable interval of ``intervals`` (``(..., k, 2)`` rows
    ``[low, high]``, NaN-padded, as :func:`jaxmoto.core.boundaries.find_boundaries` gives); 0 where there is none.

    ``max_k (high_k - low_k)``: differentiable almost everywhere, its derivative that of the
    widest interval's ends (boundaries: implicit-function theorem; an end at the edge of the
    speed range: 0).  Where two intervals are equally wide the derivative is that of the first.
    The widest interval is picked by ``argmax`` and read by a gather rather than by ``max``, whose
    derivative multiplies every slot's tangent by an indicator: a NaN tangent of another interval
    (an end whose refinement had no sign change, :mod:`jaxmoto.core.boundaries`) would give NaN * 0.
    """
    width = intervals[..., 1] - intervals[..., 0]
    width = jnp.where(jnp.isnan(width), 0.0, width)
    k = jnp.argmax(width, axis=-1)
    return jnp.take_along_axis(width, k[..., None], axis=-1)[..., 0]


def boundaries_to_list(speed, kind, direction) -> list[Boundary]:
    """Convert :func:`jaxmoto.core.boundaries.boundaries_from_poly` arrays of one design to :class:`Boundary` tuples."""
    out = []
    for s, k, d in zip(np.asarray(speed), np.asarray(kind), np.asarray(direction), strict=True):
        if np.isfinite(s):
            out.append(Boundary(float(s), BoundaryKind(int(k)).name.lower(), bool(d > 0)))
    return out


def speed_grid(speed_range=SPEED_RANGE, step: float = GRID_STEP) -> np.ndarray:
    """The bracketing grid: ``speed_range`` split into steps of at most ``step`` m/s."""
    lo, hi = check_range(speed_range)
    n = max(2, math.ceil((hi - lo) / step) + 1)
    return np.linspace(lo, hi, n)


def check_range(speed_range) -> tuple[float, float]:
    """``(low, high)`` floats of a speed range (m/s); a ``ValueError`` unless ``0 < low < high``."""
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
