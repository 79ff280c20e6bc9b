"""Stability of the Yeh & Chen motorcycle at the single-point API: the generic functions of
:mod:`jaxmoto.core.analysis` bound to :data:`jaxmoto.yeh_chen.model.YEH_CHEN` (one route for every
model: ``jaxmoto.critical_speeds(p)`` is the same call), plus the strategy case of section 4.5.

Derivatives: see :mod:`jaxmoto.core.analysis` (Derivatives) and :func:`jaxmoto.elasticities`; U_c
and U_c' are closed forms, U_c'' and the other boundaries come by the implicit-function theorem.
"""

from __future__ import annotations

import jax

from .._checks import as_float64
from ..core import analysis
from ..core.stability import StabilityClass
from .closed_forms import StrategyCase, closed_form_critical_speeds_kernel, strategy_kernel
from .equations import _checked
from .model import YEH_CHEN
from .params import Params, as_float64_params

__all__ = [
    "classify",
    "critical_speeds",
    "eigenvalue_sweep",
    "eigenvalues",
    "stability_boundaries",
    "stable_intervals",
    "strategy_case",
]


_closed_form_jit = jax.jit(closed_form_critical_speeds_kernel)


def eigenvalues(p: Params, U, control: str):
    """Eigenvalues (1/s, complex128) of the state matrix, sorted by decreasing real part
    (:func:`jaxmoto.core.analysis.eigenvalues`).

    Parameters
    ----------
    p : Params
        One design.
    U : float or 1-D array
        Forward speed(s), m/s (> 0); an array is one compiled call for every speed, giving a
        ``(len(U), n)`` array.
    control : {"fixed", "free"}
        Steering control: 4 eigenvalues for fixed, 6 for free.
    """
    return analysis.eigenvalues(YEH_CHEN, as_float64_params(p), U, control)


def eigenvalue_sweep(p: Params, speeds, control: str):
    """Eigenvalues over many speeds at once: ``(len(speeds), n)``, each row as :func:`eigenvalues`.

    Parameters
    ----------
    p : Params
        One design.
    speeds : 1-D array
        Forward speeds, m/s (> 0).
    control : {"fixed", "free"}
        Steering control.
    """
    speeds = as_float64(speeds, "speeds")
    if speeds.ndim != 1:
        raise ValueError(f"speeds must be 1-D, got shape {speeds.shape}")
    return analysis.eigenvalues(YEH_CHEN, as_float64_params(p), speeds, control)


def classify(p: Params, U, control: str) -> StabilityClass:
    """:class:`StabilityClass` of one (design, speed, control) point.

    Parameters
    ----------
    p : Params
        One design.
    U : float
        Forward speed, m/s (> 0).
    control : {"fixed", "free"}
        Steering control.
    """
    return analysis.classify(YEH_CHEN, as_float64_params(p), U, control)


def stability_boundaries(p: Params, control: str, speed_range=None):
    """Every stability boundary of one design and control within ``speed_range``.

    Parameters
    ----------
    p : Params
        One design.
    control : {"fixed", "free"}
        Steering control.
    speed_range : (float, float), optional
        Speeds searched, m/s (default 0.5-60, the model's).

    Returns
    -------
    list of :class:`Boundary`, in increasing speed.
    """
    return analysis.stability_boundaries(YEH_CHEN, as_float64_params(p), control, speed_range)


def stable_intervals(p: Params, control: str, speed_range=None):
    """Speed intervals ``[(low, high), ...]`` (m/s) within ``speed_range`` where ``control`` is stable.

    Parameters
    ----------
    p : Params
        One design.
    control : {"fixed", "free"}
        Steering control.
    speed_range : (float, float), optional
        Speeds searched, m/s (default 0.5-60); an interval touching an end of the range is cut there.
    """
    return analysis.stable_intervals(YEH_CHEN, as_float64_params(p), control, speed_range)


def critical_speeds(p: Params, speed_range=None) -> dict[str, float]:
    """The paper's critical speeds (m/s) of one design; NaN where none lies in ``speed_range``.

    * ``"fixed"``: U_c, eq (10), ``sqrt(-1/P1)``: the only speed where a real eigenvalue of fixed
      control crosses zero (det A is proportional to 1 + P1 U^2);
    * ``"free_divergence"``: U_c', eq (20), ``sqrt(-1/P2)``, likewise for free control;
    * ``"free_oscillatory"``: U_c'', the lowest speed where a complex pair of free control
      crosses the imaginary axis, a root of the Hurwitz determinant (to < 1e-6 m/s).

    Parameters
    ----------
    p : Params
        One design.
    speed_range : (float, float), optional
        Speeds searched, m/s (default 0.5-60).

    Returns
    -------
    dict of floats; under ``jax.grad``/``jax.jacfwd``/``jax.vmap`` a dict of scalar JAX arrays
    (differentiable; NaN with NaN derivative where a speed does not exist).
    """
    return analysis.critical_speeds(YEH_CHEN, as_float64_params(p), speed_range)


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
