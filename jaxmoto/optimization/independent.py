"""The independent route: every reported optimum is re-evaluated with LAPACK eigenvalues and brentq.

The optimiser's quantities come from the survey kernel (characteristic polynomial, Routh counts,
root isolation; no eigenvalues).  Before a design is reported, :func:`independent_quantities`
recomputes them another way, on the host:

1. the state matrices ``A(U)`` of each control (:func:`jaxmoto.core.modes.state_matrix_sweep`)
   on a grid of ``speeds.bracket_step`` m/s (the stored speed grid if it is finer) refined
   ``REFINE`` times, and their eigenvalues by NumPy (LAPACK ``geev``);
2. ``N(U)``, the number of eigenvalues with a strictly positive real part, at every grid speed; a
   boundary lies in each cell where ``N`` changes, and is found by :func:`scipy.optimize.brentq`
   (``xtol`` 1e-13 m/s) on the ``k``-th largest real part of the eigenvalues, ``k = N(a)`` if ``N``
   increases across the cell ``[a, b]`` and ``N(a) - 1`` if it decreases: an order statistic of a
   continuous set of eigenvalues is continuous, and it changes sign exactly where the count passes
   ``k``.  Its kind is *oscillatory* if the eigenvalue nearest the imaginary axis there is complex
   (``|Im| > IM_RTOL`` of the spectral radius), else *divergence*; its direction is the sign of
   the change of ``N``;
3. the stable intervals are the pieces between boundaries (and the ends of the speed range) with
   ``N = 0`` at their midpoint; ``stable_width/<control>`` is the widest (0 if none), and
   ``critical_speed/<name>`` is the lowest boundary of the critical speed's control and kind (and
   direction, if it has one): :data:`CRITICAL_SPEEDS` for the built-in Yeh & Chen model, whose
   kernel uses the closed forms U_c = sqrt(-1/P1) and U_c' = sqrt(-1/P2) (the only positive roots of
   det A of fixed and free control), ``model.critical_speeds`` for any other.

Two quantities agree when both are NaN or ``|kernel - independent| <= ATOL``.  ``ATOL`` = 1e-6 m/s:
the kernel refines a boundary to ~1e-13 m/s and brentq to 1e-13 m/s, so a larger difference means
the two routes see different boundaries -- typically two crossings closer together than this
check's own grid, which the kernel (whose boundaries do not depend on a grid) resolves.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.optimize import brentq

from ..core.modes import state_matrix_sweep
from ..core.protocol import CriticalSpeed, LinearModel
from ..core.stability import IM_RTOL

__all__ = ["ATOL", "CRITICAL_SPEEDS", "REFINE", "agree", "independent_quantities", "route_grid"]


#: Largest difference (m/s) between the kernel's and the independent route's value of a quantity.
ATOL = 1e-6

#: The independent route brackets on :meth:`SurveySpec.bracket_grid` refined this many times.
REFINE = 4

#: Critical speeds of the built-in models whose kernel uses closed forms, as boundaries.
CRITICAL_SPEEDS = {
    "yeh_chen_1990": {
        "fixed": CriticalSpeed("fixed", "divergence"),
        "free_divergence": CriticalSpeed("free", "divergence"),
        "free_oscillatory": CriticalSpeed("free", "oscillatory"),
    }
}


def route_grid(spec) -> np.ndarray:
    """The independent route's grid (m/s): :meth:`SurveySpec.bracket_grid` (else the stored grid),
    each cell split ``REFINE`` times."""
    g = spec.bracket_grid()
    g = spec.speed_grid() if g is None else g
    return np.linspace(g[0], g[-1], (len(g) - 1) * REFINE + 1)


def _eig(model, p, speeds, control) -> np.ndarray:
    A = np.asarray(state_matrix_sweep(model, p, np.asarray(speeds, dtype=np.float64), control))
    return np.linalg.eigvals(A)


def _eig_at(model, p, U, control) -> np.ndarray:
    """Eigenvalues at one speed (one compiled shape for every call)."""
    return _eig(model, p, [U], control)[0]


def _boundaries(model: LinearModel, p, grid, control) -> list[tuple[float, str, int]]:
    """``[(speed m/s, "divergence" | "oscillatory", +1 destabilising / -1), ...]`` in increasing speed."""
    lam = _eig(model, p, grid, control)
    n = np.sum(lam.real > 0, axis=-1)
    out = []
    for i in np.flatnonzero(n[1:] != n[:-1]):
        a, b = grid[i], grid[i + 1]
        up = n[i + 1] > n[i]
        k = int(n[i]) if up else int(n[i]) - 1

        def f(U, k=k):
            re = np.sort(_eig_at(model, p, U, control).real)[::-1]
            return re[k]

        fa, fb = f(a), f(b)
        if not fa * fb <= 0:  # the count changed by more than one order statistic can follow
            U = 0.5 * (a + b)
        else:
            U = brentq(f, a, b, xtol=1e-13, rtol=4 * np.finfo(float).eps)
        w = _eig_at(model, p, U, control)
        near = w[np.argmin(np.abs(w.real))]
        cplx = abs(near.imag) > IM_RTOL * max(1.0, float(np.max(np.abs(w))))
        out.append((float(U), "oscillatory" if cplx else "divergence", 1 if up else -1))
    return out


def _critical_definitions(model: LinearModel) -> dict:
    return CRITICAL_SPEEDS.get(model.name) or dict(model.critical_speeds)


def independent_quantities(model: LinearModel, p, grid) -> dict:
    """Every per-design quantity of ``p`` (one valid design) by the independent route, on ``grid`` (m/s).

    Returns ``{quantity name: float}`` (NaN where a critical speed does not lie on the grid's range,
    or the model's critical speed has no definition as a boundary) and, under ``"boundaries"``,
    ``{control: [(speed, kind, direction), ...]}`` and ``"stable_intervals"``: ``{control: [(low, high), ...]}``.
    """
    lo, hi = float(grid[0]), float(grid[-1])
    q, bounds, intervals = {}, {}, {}
    for c in model.controls:
        bs = _boundaries(model, p, grid, c)
        edges = [lo] + [b[0] for b in bs] + [hi]
        mids = [0.5 * (x + y) for x, y in itertools.pairwise(edges)]
        stable = [not np.any(_eig_at(model, p, m, c).real > 0) for m in mids]
        iv = [(x, y) for x, y, s in zip(edges[:-1], edges[1:], stable, strict=True) if s and y > x]
        bounds[c], intervals[c] = bs, iv
        q[f"stable_width/{c}"] = max((y - x for x, y in iv), default=0.0)
    defs = _critical_definitions(model)
    for name in model.critical_speed_names:
        cs = defs.get(name)
        hits = [] if cs is None else [U for U, kind, d in bounds[cs.control]
                                      if kind == cs.kind and (cs.direction is None or d == cs.direction)]  # fmt: skip
        q[f"critical_speed/{name}"] = min(hits) if hits else float("nan")
    q["boundaries"], q["stable_intervals"] = bounds, intervals
    return q


def agree(a: float, b: float, atol: float = ATOL) -> bool:
    """Both NaN, or within ``atol`` (m/s)."""
    if np.isnan(a) or np.isnan(b):
        return bool(np.isnan(a) and np.isnan(b))
    return abs(a - b) <= atol
