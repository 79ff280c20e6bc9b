"""The paper's closed-form critical speeds and the steering strategy case of section 4.5.

U_c = sqrt(-1/P1), eq (10), and U_c' = sqrt(-1/P2), eq (20), from the curvature coefficients of
:mod:`jaxmoto.yeh_chen.steady`; the strategy case compares them.
"""

from __future__ import annotations

import enum

import jax.numpy as jnp

from .params import Params
from .steady import curvature_coefficients_kernel

__all__ = ["STRATEGY_CODES", "StrategyCase", "closed_form_critical_speeds_kernel", "strategy_kernel"]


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


#: Code table of the stored ``/designs/strategy_case`` (CF ``flag_meanings``): the case letters and
#: the named outcomes in lower case.
STRATEGY_CODES = {int(c): (c.name if c.name in "ABC" else c.name.lower()) for c in StrategyCase}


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
