"""Stability of the Yeh & Chen motorcycle at the single-point API: eigenvalues, classes,
boundaries, stable intervals, the paper's critical speeds and the strategy case.

Boundaries, intervals and critical speeds are the generic ones of :mod:`jaxmoto.core.analysis`
for :data:`jaxmoto.yeh_chen.model.YEH_CHEN` (the closed forms U_c and U_c' are its extras); see
:mod:`jaxmoto.core.stability` for the classes, tolerances and refinement.

Derivatives: :func:`eigenvalues` (distinct eigenvalues only), :func:`stability_boundaries`,
:func:`stable_intervals` and :func:`critical_speeds` are differentiable in the parameters with
JAX (``jax.grad``, ``jax.jacfwd``, under ``jax.vmap``): U_c and U_c' as closed forms, U_c'' and
the other boundaries by the implicit-function theorem; under a transformation they return JAX
arrays (NaN where a speed does not exist, with NaN derivative); see
:mod:`jaxmoto.core.analysis` (Derivatives) and :func:`jaxmoto.elasticities`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .._checks import as_float64, check_choice, is_traced
from ..core import analysis
from ..core.stability import (
    GRID_STEP,
    SPEED_RANGE,
    StabilityClass,
    class_from_counts,
    counts_from_eigenvalues,
    sorted_eigenvalues,
)
from .closed_forms import StrategyCase, closed_form_critical_speeds_kernel, strategy_kernel
from .equations import CONTROLS, _checked, _checked_speeds, state_space_kernel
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


def eigenvalues_kernel(p: Params, U, control: str):
    """Eigenvalues of the state matrix, sorted by decreasing real part (then imaginary part)."""
    return sorted_eigenvalues(state_space_kernel(p, U, control)[0])


def classify_kernel(p: Params, U, control: str):
    return class_from_counts(*counts_from_eigenvalues(eigenvalues_kernel(p, U, control)))


_eig_jit = jax.jit(eigenvalues_kernel, static_argnames="control")


_classify_jit = jax.jit(classify_kernel, static_argnames="control")


_closed_form_jit = jax.jit(closed_form_critical_speeds_kernel)


def _eig_sweep(p, speeds, control):
    return jax.vmap(lambda U: eigenvalues_kernel(p, U, control))(speeds)


_eig_sweep_jit = jax.jit(_eig_sweep, static_argnames="control")


def eigenvalues(p: Params, U, control: str):
    """Eigenvalues (1/s, complex128) of the state matrix, sorted by decreasing real part.

    Parameters
    ----------
    p : Params
        One design.
    U : float or 1-D array
        Forward speed(s), m/s (> 0); an array is one compiled call for every speed (as
        :func:`eigenvalue_sweep`), giving a ``(len(U), n)`` array.
    control : {"fixed", "free"}
        Steering control: 4 eigenvalues for fixed, 6 for free.
    """
    if isinstance(U, (list, tuple)) or (jnp.ndim(U) == 1 and not is_traced(U)):
        return eigenvalue_sweep(p, U, control)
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
        No effect: boundaries are found without a speed grid (kept so that existing calls run).

    Returns
    -------
    list of :class:`Boundary`, in increasing speed.
    """
    control = check_choice(control, "control", CONTROLS)
    return analysis.stability_boundaries(YEH_CHEN, as_float64_params(p), control, speed_range, step=step)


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
        No effect: boundaries are found without a speed grid (kept so that existing calls run).
    """
    control = check_choice(control, "control", CONTROLS)
    return analysis.stable_intervals(YEH_CHEN, as_float64_params(p), control, speed_range, step=step)


def critical_speeds(p: Params, speed_range=SPEED_RANGE, *, step: float = GRID_STEP) -> dict[str, float]:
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
    speed_range : (float, float)
        Speeds searched, m/s (default 0.5-60).
    step : float
        No effect: boundaries are found without a speed grid (kept so that existing calls run).

    Returns
    -------
    dict of floats; under ``jax.grad``/``jax.jacfwd``/``jax.vmap`` a dict of scalar JAX arrays
    (differentiable; NaN with NaN derivative where a speed does not exist).
    """
    return analysis.critical_speeds(YEH_CHEN, as_float64_params(p), speed_range, step=step)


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
