r"""Local sensitivities: elasticities of a model's critical speeds with respect to its parameters.

The elasticity of a quantity ``q`` (a critical speed, m/s) with respect to a parameter ``p_i`` is

.. math::  E_i = \frac{\partial \ln q}{\partial \ln p_i} = \frac{p_i}{q}\,\frac{\partial q}{\partial p_i},

dimensionless: the relative change of ``q`` per relative change of ``p_i`` (``E_i = 0.5``: 1 %
more ``p_i`` raises ``q`` by 0.5 %), comparable across parameters of different units.  The
derivative is JAX's (``jax.jacfwd`` of :func:`jaxmoto.core.analysis.critical_speeds`): closed forms
(Yeh & Chen's U_c and U_c') are differentiated directly, boundaries by the implicit-function
theorem at the root (:func:`jaxmoto.core.boundaries.find_boundaries`), so the result is exact
to rounding, not a finite difference.  Every parameter is varied on its own, the others held at
their values (derived parameters, e.g. Yeh & Chen's H, j, Z1, c1, are not recomputed).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import jax
import numpy as np

from . import analysis
from .protocol import LinearModel

__all__ = ["elasticities"]


class _CriticalSpeeds(NamedTuple):
    """``p -> {name: critical speed}`` (hashable: a static argument of the jitted Jacobian)."""

    model: LinearModel
    speed_range: tuple

    def __call__(self, p):
        return analysis.critical_speeds(self.model, p, self.speed_range)


def _value_and_jacobian_kernel(values, model, q_of):
    def q(v):
        return q_of(model.to_params(v))

    # Forward mode: one program for every critical speed of the model (compiled once per model),
    # and a missing speed (NaN, with NaN derivative) cannot leak into the others' rows, as a
    # reverse-mode Jacobian's zero cotangents would.
    return q(values), jax.jacfwd(q)(values)


_value_and_jacobian = jax.jit(_value_and_jacobian_kernel, static_argnames=("model", "q_of"))


@analysis.model_first
def elasticities(model: LinearModel, p, quantity: str | Callable, *, speed_range=None) -> dict[str, float]:
    r"""Elasticities ``d ln q / d ln p_i`` of one design, largest first.

    .. math::  E_i = \frac{p_i}{q}\,\frac{\partial q}{\partial p_i}  \quad \text{(dimensionless)}

    Parameters
    ----------
    model : jaxmoto.LinearModel
        The model; may be left out when ``p`` is a parameter pytree that names it
        (``elasticities(p, quantity)``: :func:`jaxmoto.core.protocol.model_of`).
    p : pytree or mapping
        One design of ``model`` (SI units); checked like the single-point API (a non-physical
        design raises ``ValueError``).
    quantity : str or callable
        A critical speed of the model: a key of :func:`jaxmoto.core.analysis.critical_speeds`
        (``model.critical_speed_names``), e.g. ``"fixed"``, ``"free_divergence"``,
        ``"free_oscillatory"`` for Yeh & Chen (the keys of :func:`jaxmoto.critical_speeds`),
        ``"weave"``, ``"capsize"`` for the Whipple bicycle.  Or a function ``q(p) -> scalar``
        of the model's parameter pytree, differentiable with JAX (e.g.
        ``lambda p: jaxmoto.yeh_chen.steady_state(p, 10.0, "fixed")["delta"]["curvature"]``).
    speed_range : (float, float), optional
        Speeds searched for the critical speed, m/s (default the model's own
        :attr:`~jaxmoto.LinearModel.speed_range`: 0.5-60 m/s, Whipple 0.5-10 m/s).

    Returns
    -------
    dict
        ``{parameter name: elasticity}`` (dimensionless floats), ordered by decreasing
        ``|elasticity|``.  A parameter whose value is 0 has no logarithmic derivative: it is
        kept, with NaN, at the end of the table.  A parameter ``q`` does not depend on has 0.

    Raises
    ------
    ValueError
        If ``quantity`` is not a critical speed of the model, or it is NaN (does not exist in
        ``speed_range``) or zero for this design.
    """
    p, _, _ = analysis.checked(model, p, need_control=False)
    speed_range = analysis.speed_limits(model, speed_range)
    if callable(quantity):
        q_of = quantity
        label = getattr(quantity, "__name__", "quantity")
    else:
        names = model.critical_speed_names
        if quantity not in names:
            raise ValueError(f"unknown quantity {quantity!r} of {model.name}; expected a critical speed: "
                             f"{', '.join(map(repr, names))} (or a function q(p) -> scalar)")  # fmt: skip

        q_of = _CriticalSpeeds(model, speed_range)

        label = quantity
    values = model.as_dict(p)
    q, grad = _value_and_jacobian(values, model=model, q_of=q_of)
    if not callable(quantity):
        q, grad = q[quantity], grad[quantity]
    q = float(q)
    if not math.isfinite(q) or q == 0:
        where = f" within {tuple(speed_range)} m/s" if not callable(quantity) else ""
        raise ValueError(f"{label} of this {model.name} design is {q}{where}: it has no elasticities")
    out = {}
    for k in model.parameter_names:
        v = float(values[k])
        out[k] = v * float(grad[k]) / q + 0.0 if v != 0 else math.nan  # + 0.0: no -0.0
    return dict(sorted(out.items(), key=lambda kv: (np.isnan(kv[1]), -abs(kv[1]) if kv[1] == kv[1] else 0.0)))
