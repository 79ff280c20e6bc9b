"""The Yeh & Chen (1990) motorcycle as an instance of the model protocol (:class:`jaxmoto.LinearModel`).

Its descriptor is eqs (1)-(4) in first-order form (:func:`jaxmoto.yeh_chen.equations.descriptor_kernel`);
its extension points are the paper's reason codes, the closed-form critical speeds U_c and U_c' and the
strategy case, the steady-state gains, and the derived parameters that ``consistent`` recomputes.
"""

from __future__ import annotations

import jax.numpy as jnp

from ..core.extensions import Consistency, DesignOutput, PerDesign, ReasonCodes, SteadyState
from ..core.protocol import LinearModel
from ..core.stability import SPEED_RANGE, BoundaryKind, lowest_where
from .closed_forms import STRATEGY_CODES, closed_form_critical_speeds_kernel, strategy_kernel
from .equations import CONTROLS, INPUTS, STATES, descriptor_kernel, speed_terms_kernel, validity_kernel
from .mode_rules import name_modes
from .params import PARAMETERS, WEIR_125CC, Params, consistent, describe_invalid, weir_125cc
from .steady import INPUT_UNITS, OUTPUT_UNITS, OUTPUTS, steady_state_kernel

__all__ = ["YEH_CHEN"]


def _yeh_chen_design_speeds(p, controls, lo, hi):
    """U_c and U_c' in closed form (eqs (10), (20)) if within [lo, hi]; U_c'' from the boundaries."""
    Uc, Ucp = closed_form_critical_speeds_kernel(p)
    free = controls["free"]
    osc = free["boundary_kind"] == BoundaryKind.OSCILLATORY
    crit = {
        "fixed": jnp.where((Uc >= lo) & (Uc <= hi), Uc, jnp.nan),
        "free_divergence": jnp.where((Ucp >= lo) & (Ucp <= hi), Ucp, jnp.nan),
        "free_oscillatory": lowest_where(free["boundary_speed"], osc),
    }
    return {"critical_speed": crit, "strategy_case": strategy_kernel(Uc, Ucp)}


def _inputs(p, control):
    """The inputs :data:`INPUTS` [control] of eqs (1)-(4) in the descriptor's form (no U dependence):
    the forcing columns F of the velocity rows (v, r, phi_dot[, delta_dot]), zero in the angle rows.

    Free control: steering torque tau (N m) and twist theta (rad).  Fixed control: steer angle
    delta (rad) and twist theta, held at the given value; delta enters through its stiffness
    column (tyre side force, gravity and normal-load moments), not through a steer rate, so a
    varying delta is read as a sequence of held values (the paper's "fixed control")."""
    t = speed_terms_kernel(p, control)
    nq = t.K.shape[1]
    rows = jnp.array([0, 1] + [3 + 2 * i for i in range(nq)])
    zero = jnp.zeros((2 + 2 * nq,), dtype=t.F.dtype)
    return {name: {0: zero.at[rows].set(t.F[:, j])} for j, name in enumerate(INPUTS[control])}


YEH_CHEN = LinearModel(
    name="yeh_chen_1990",
    reference=(
        "E. C. Yeh and Y.-L. Chen, Handling analysis of a motorcycle with added cambering of the "
        "front frame, Vehicle System Dynamics 19 (1990) 49-70"
    ),
    parameters={i.name: (WEIR_125CC[i.name], i.unit, i.meaning) for i in PARAMETERS},
    states=STATES,
    descriptor=descriptor_kernel,
    controls=("fixed", "free"),
    domains={i.name: i.constraint for i in PARAMETERS},
    parameter_sets={"weir_125cc": weir_125cc},
    to_params=lambda d: Params(**d),
    from_params=lambda p: p.to_dict(),
    speed_range=SPEED_RANGE,
    params_type=Params,
    parameter_table=PARAMETERS,
    reason_codes=ReasonCodes(validity_kernel, describe_invalid),  # the generic rules with the paper's codes
    per_design=PerDesign(
        _yeh_chen_design_speeds,
        speed_docs={
            "fixed": "U_c, eq (10): a real eigenvalue of fixed control crosses zero",
            "free_divergence": "U_c', eq (20): a real eigenvalue of free control crosses zero",
            "free_oscillatory": "U_c'': lowest speed where a complex pair of free control crosses the imaginary axis",
        },
        outputs=(DesignOutput("strategy_case", "steering strategy case of section 4.5", STRATEGY_CODES),),
    ),
    steady_state=SteadyState(
        steady_state_kernel,
        gains={c: {i: OUTPUTS[c] for i in INPUTS[c]} for c in CONTROLS},
        input_units=INPUT_UNITS,
        output_units=OUTPUT_UNITS,
    ),
    consistency=Consistency(consistent, ("H", "j", "Z1", "c1")),
    inputs=_inputs,
    mode_names=name_modes,
)
