"""Single-point API of the Whipple benchmark: the generic functions of :mod:`jaxmoto.core.analysis`
bound to :data:`jaxmoto.whipple.model.WHIPPLE` with the paper's spelling (speed ``v``, default range
0.5-10 m/s, the model's), plus its canonical matrices.  ``jaxmoto.critical_speeds(p)`` is the same call.

Derivatives: see :mod:`jaxmoto.core.analysis` (Derivatives) and :func:`jaxmoto.elasticities`; the
weave and capsize speeds come by the implicit-function theorem at the boundary.
"""

from __future__ import annotations

from ..core import analysis
from ..core.stability import Boundary, StabilityClass
from .matrices import CanonicalMatrices, _canonical_jit
from .model import WHIPPLE
from .params import WhippleParams, _as_float64_params

__all__ = [
    "canonical_matrices",
    "classify",
    "critical_speeds",
    "eigenvalues",
    "stability_boundaries",
    "stable_intervals",
    "state_matrix",
]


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
    p, _, _ = analysis.checked(WHIPPLE, _as_float64_params(p), need_control=False)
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
    return analysis.state_matrix(WHIPPLE, _as_float64_params(p), v)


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
    return analysis.eigenvalues(WHIPPLE, _as_float64_params(p), v)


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
    return analysis.classify(WHIPPLE, _as_float64_params(p), v)


def stability_boundaries(p: WhippleParams, speed_range=None) -> list[Boundary]:
    """Every stability boundary of one design within ``speed_range``.

    Every root of det A and of the Hurwitz determinant in the range is isolated (no grid
    decides what is found), refined by bracketed Newton, and kept where the exact Routh count of
    right-half-plane eigenvalues changes across it (:func:`jaxmoto.core.boundaries.find_boundaries`).

    Parameters
    ----------
    p : WhippleParams
        One design (scalar leaves, SI units).
    speed_range : (float, float), optional
        Speeds searched, m/s (default 0.5-10); ``0 < low < high``.

    Returns
    -------
    list of :class:`jaxmoto.Boundary`, in increasing speed.  For the benchmark: the weave
    speed (``"oscillatory"``, stabilising) and the capsize speed (``"divergence"``,
    destabilising).
    """
    return analysis.stability_boundaries(WHIPPLE, _as_float64_params(p), "free", speed_range)


def stable_intervals(p: WhippleParams, speed_range=None):
    """Speed intervals ``[(low, high), ...]`` (m/s) within ``speed_range`` where the bicycle is stable.

    Parameters
    ----------
    p : WhippleParams
        One design (scalar leaves, SI units).
    speed_range : (float, float), optional
        Speeds searched, m/s (default 0.5-10); an interval touching an end of the range is
        cut there.

    Returns
    -------
    list of (float, float).  For the benchmark: ``[(weave speed, capsize speed)]``.
    """
    return analysis.stable_intervals(WHIPPLE, _as_float64_params(p), "free", speed_range)


def critical_speeds(p: WhippleParams, speed_range=None) -> dict[str, float]:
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
    speed_range : (float, float), optional
        Speeds searched, m/s (default 0.5-10).

    Returns
    -------
    dict with float values for keys ``"weave"`` and ``"capsize"``; under ``jax.grad``,
    ``jax.jacfwd`` or ``jax.vmap`` scalar JAX arrays (differentiable; NaN with NaN derivative
    where a speed does not exist).
    """
    return analysis.critical_speeds(WHIPPLE, _as_float64_params(p), speed_range)
