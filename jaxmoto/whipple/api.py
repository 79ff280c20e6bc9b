"""Single-point API of the Whipple benchmark: matrices, eigenvalues, classes, boundaries,
stable intervals and the weave and capsize speeds (generic machinery of :mod:`jaxmoto.core.analysis`).

Derivatives: :func:`state_matrix`, :func:`eigenvalues` (distinct eigenvalues only),
:func:`stability_boundaries`, :func:`stable_intervals` and :func:`critical_speeds` are
differentiable in the parameters with JAX (``jax.grad``, ``jax.jacfwd``, under ``jax.vmap``); the
weave and capsize speeds by the implicit-function theorem at the boundary.  Under a
transformation they return JAX arrays (NaN where a speed does not exist, with NaN derivative);
see :mod:`jaxmoto.core.analysis` (Derivatives) and :func:`jaxmoto.elasticities`.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from .._checks import as_float64, is_traced, require_one_design
from ..core import analysis
from ..core.boundaries import boundaries_from_poly
from ..core.stability import (
    GRID_STEP,
    Boundary,
    StabilityClass,
    class_from_counts,
    counts_from_eigenvalues,
    sorted_eigenvalues,
)
from .matrices import (
    CanonicalMatrices,
    _canonical_jit,
    _describe_invalid,
    state_space_kernel,
    validity_kernel,
)
from .model import WHIPPLE
from .params import SPEED_RANGE, WhippleParams, _as_float64_params

__all__ = [
    "canonical_matrices",
    "classify",
    "critical_speeds",
    "eigenvalues",
    "stability_boundaries",
    "stable_intervals",
    "state_matrix",
]


def boundaries_kernel(p: WhippleParams, grid):
    """Unchecked stability boundaries ``(speed, kind, direction)`` of one design on ``grid`` (m/s):
    :func:`jaxmoto.core.boundaries.boundaries_from_poly` of the model's characteristic polynomial."""
    return boundaries_from_poly(WHIPPLE.charpoly_in_speed(p, "free"), grid, support=WHIPPLE.charpoly_support("free"))


def eigenvalues_kernel(p: WhippleParams, v):
    """Eigenvalues of the state matrix, sorted by decreasing real part (then imaginary part)."""
    return sorted_eigenvalues(state_space_kernel(p, v)[0])


def classify_kernel(p: WhippleParams, v):
    """:class:`~jaxmoto.core.stability.StabilityClass` code (int8) with jaxmoto.core.stability's tolerances."""
    return class_from_counts(*counts_from_eigenvalues(eigenvalues_kernel(p, v)))


_state_space_jit = jax.jit(state_space_kernel)


_eig_jit = jax.jit(eigenvalues_kernel)


_eig_sweep_jit = jax.jit(jax.vmap(eigenvalues_kernel, in_axes=(None, 0)))


_classify_jit = jax.jit(classify_kernel)


_validity_jit = jax.jit(validity_kernel)


def _checked(p: WhippleParams, v=None):
    """Convert to float64 and raise ``ValueError`` for a non-physical design or speed.

    Value checks are skipped for traced inputs (inside jit/vmap): there the kernels return
    NaN or meaningless numbers, and :func:`validity_kernel` gives the reason.
    """
    p = _as_float64_params(p)
    v = None if v is None else as_float64(v, "v")
    leaves = p.to_dict()
    if not any(is_traced(x) for x in leaves.values()):
        require_one_design(leaves)
        code = int(_validity_jit(p))
        if code != 0:
            raise ValueError(f"non-physical input: {_describe_invalid(p, code)}")
    if v is not None and not is_traced(v):
        if jnp.ndim(v) != 0:
            raise ValueError(f"one speed expected (a scalar; use jax.vmap for batches), got shape {v.shape}")
        if not math.isfinite(float(v)):
            raise ValueError(f"non-physical input: forward speed v = {float(v)} is not finite")
        if not float(v) >= 0:
            raise ValueError(f"non-physical input: forward speed v = {float(v)} m/s must be >= 0")
    return p, v


def canonical_matrices(p: WhippleParams) -> CanonicalMatrices:
    """``(M, C1, K0, K2)`` of ``M q'' + v C1 q' + (g K0 + v^2 K2) q = f``, Appendix A.

    Parameters
    ----------
    p : WhippleParams
        One design (scalar leaves, SI units; see :data:`PARAMETERS`); use ``jax.vmap`` over
        :func:`canonical_matrices_kernel` for batches.

    Returns
    -------
    CanonicalMatrices
        Four (2, 2) float64 arrays; rows are the lean and steer equations, columns
        ``q = (phi, delta)``: M in kg m^2, C1 in kg m, K0 in kg m, K2 in kg (so that
        every term is N m).  For :func:`meijaard_2007` they are the published values of
        section 4 / eq. (A 23).
    """
    p, _ = _checked(p)
    return _canonical_jit(p)


def state_matrix(p: WhippleParams, v):
    """State matrix A (4, 4) of the linearised Whipple bicycle at forward speed v.

    States ``(phi, delta, phi_dot, delta_dot)`` (rad, rad, rad/s, rad/s; :data:`STATES`):
    lean angle (positive leaning right), steer angle (positive turning right) and their
    rates.  Pure jnp: jit- and vmap-able over ``p`` and ``v``.

    Parameters
    ----------
    p : WhippleParams
        One design (scalar leaves, SI units).
    v : float
        Forward speed, m/s (>= 0; v = 0 is valid for this model).

    Returns
    -------
    (4, 4) float64 array, 1/s and 1/s^2 entries.
    """
    p, v = _checked(p, v)
    return _state_space_jit(p, v)[0]


def eigenvalues(p: WhippleParams, v):
    """Eigenvalues (1/s, complex128) of :func:`state_matrix`, sorted by decreasing real part.

    Parameters
    ----------
    p : WhippleParams
        One design (scalar leaves, SI units).
    v : float or 1-D array
        Forward speed(s), m/s (>= 0); an array is one compiled call for every speed.

    Returns
    -------
    (4,) complex128 array, or (len(v), 4) for an array of speeds: for the benchmark, the weave
    pair, capsize and castering modes.
    """
    speeds = as_float64(v, "v")
    if jnp.ndim(speeds) == 1 and not is_traced(speeds):
        p, _ = _checked(p)
        if not bool(jnp.all(jnp.isfinite(speeds) & (speeds >= 0))):
            raise ValueError(f"non-physical input: every forward speed v must be finite and >= 0 m/s, got {speeds}")
        return _eig_sweep_jit(p, speeds)
    p, v = _checked(p, v)
    return _eig_jit(p, v)


def classify(p: WhippleParams, v) -> StabilityClass:
    """:class:`jaxmoto.StabilityClass` of one (design, speed) point.

    Same tolerance rules as :mod:`jaxmoto.core.stability` (a point exactly on a boundary is
    ``STABLE``).

    Parameters
    ----------
    p : WhippleParams
        One design (scalar leaves, SI units).
    v : float
        Forward speed, m/s (>= 0).
    """
    p, v = _checked(p, v)
    return StabilityClass(int(_classify_jit(p, v)))


def stability_boundaries(p: WhippleParams, speed_range=SPEED_RANGE, *, step: float = GRID_STEP) -> list[Boundary]:
    """Every stability boundary of one design within ``speed_range``.

    Every root of det A and of the Hurwitz determinant in the range is isolated (no grid
    decides what is found), refined by bracketed Newton, and kept where the exact Routh count of
    right-half-plane eigenvalues changes across it (:func:`jaxmoto.core.boundaries.find_boundaries`).

    Parameters
    ----------
    p : WhippleParams
        One design (scalar leaves, SI units).
    speed_range : (float, float)
        Speeds searched, m/s (default 0.5-10); ``0 < low < high``.
    step : float
        No effect: boundaries are found without a speed grid (kept so that existing calls run).

    Returns
    -------
    list of :class:`jaxmoto.Boundary`, in increasing speed.  For the benchmark: the weave
    speed (``"oscillatory"``, stabilising) and the capsize speed (``"divergence"``,
    destabilising).
    """
    return analysis.stability_boundaries(WHIPPLE, _as_float64_params(p), "free", speed_range, step=step)


def stable_intervals(p: WhippleParams, speed_range=SPEED_RANGE, *, step: float = GRID_STEP):
    """Speed intervals ``[(low, high), ...]`` (m/s) within ``speed_range`` where the bicycle is stable.

    Parameters
    ----------
    p : WhippleParams
        One design (scalar leaves, SI units).
    speed_range : (float, float)
        Speeds searched, m/s (default 0.5-10); an interval touching an end of the range is
        cut there.
    step : float
        No effect: boundaries are found without a speed grid (kept so that existing calls run).

    Returns
    -------
    list of (float, float).  For the benchmark: ``[(weave speed, capsize speed)]``.
    """
    return analysis.stable_intervals(WHIPPLE, _as_float64_params(p), "free", speed_range, step=step)


def critical_speeds(p: WhippleParams, speed_range=SPEED_RANGE, *, step: float = GRID_STEP) -> dict[str, float]:
    """Weave and capsize speeds (m/s) of one design; NaN where none lies in ``speed_range``.

    * ``"weave"``: the lowest speed where a complex pair crosses into the left half-plane as
      speed increases (lowest stabilising ``"oscillatory"`` boundary); 4.29238253634111 m/s
      for the benchmark;
    * ``"capsize"``: the lowest speed where a real eigenvalue crosses into the right
      half-plane as speed increases (lowest destabilising ``"divergence"`` boundary);
      6.02426201538837 m/s for the benchmark.

    Both are found without a speed grid and refined by bracketed Newton
    (:func:`jaxmoto.core.boundaries.find_boundaries`) to well below 1e-8 m/s.

    Parameters
    ----------
    p : WhippleParams
        One design (scalar leaves, SI units).
    speed_range : (float, float)
        Speeds searched, m/s (default 0.5-10).
    step : float
        No effect: boundaries are found without a speed grid (kept so that existing calls run).

    Returns
    -------
    dict with float values for keys ``"weave"`` and ``"capsize"``; under ``jax.grad``,
    ``jax.jacfwd`` or ``jax.vmap`` scalar JAX arrays (differentiable; NaN with NaN derivative
    where a speed does not exist).
    """
    return analysis.critical_speeds(WHIPPLE, _as_float64_params(p), speed_range, step=step)
