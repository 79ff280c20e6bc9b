"""The linear motorcycle handling model of Yeh & Chen (1990), "Handling Analysis of a Motorcycle
with Added Cambering of the Front Frame", Vehicle System Dynamics 19, 49-70.

* :mod:`~jaxmoto.yeh_chen.params` -- :class:`Params` (the paper's symbols), Table 1;
* :mod:`~jaxmoto.yeh_chen.equations` -- eqs (1)-(4), state space, validity;
* :mod:`~jaxmoto.yeh_chen.steady` -- steady turning, eqs (5)-(8), (15)-(19);
* :mod:`~jaxmoto.yeh_chen.closed_forms` -- U_c, U_c' and the strategy case;
* :mod:`~jaxmoto.yeh_chen.model` -- the model as a :class:`jaxmoto.LinearModel`;
* :mod:`~jaxmoto.yeh_chen.stability` -- eigenvalues, classes, boundaries, critical speeds;
* :mod:`~jaxmoto.yeh_chen.handling` -- handling diagrams, semi-direct steering;
* :mod:`~jaxmoto.yeh_chen.modes` -- the modes' names, from the eigenvectors.

The generic single-point functions (``jaxmoto.critical_speeds(p)`` and the others) take its designs
as they take any model's; the names here add the paper's own analysis.
"""

from .closed_forms import StrategyCase
from .equations import (
    CONTROLS,
    INPUTS,
    STATES,
    EquationsOfMotion,
    check_valid,
    equations_of_motion,
    input_matrix,
    state_matrix,
    state_space,
    validity,
)
from .handling import HandlingDiagram, handling_diagram, semi_direct_steering
from .model import YEH_CHEN
from .params import PARAMETERS, Params, consistent, weir_125cc
from .stability import (
    classify,
    critical_speeds,
    eigenvalue_sweep,
    eigenvalues,
    stability_boundaries,
    stable_intervals,
    strategy_case,
)
from .steady import (
    CurvatureCoefficients,
    curvature_coefficients,
    fixed_control_terms,
    free_control_terms,
    response_sweep,
    roll_ratio_zero_speed,
    sideslip_zero_speed,
    steady_state,
)

__all__ = [
    "CONTROLS",
    "INPUTS",
    "PARAMETERS",
    "STATES",
    "YEH_CHEN",
    "CurvatureCoefficients",
    "EquationsOfMotion",
    "HandlingDiagram",
    "Params",
    "StrategyCase",
    "check_valid",
    "classify",
    "consistent",
    "critical_speeds",
    "curvature_coefficients",
    "eigenvalue_sweep",
    "eigenvalues",
    "equations_of_motion",
    "fixed_control_terms",
    "free_control_terms",
    "handling_diagram",
    "input_matrix",
    "response_sweep",
    "roll_ratio_zero_speed",
    "semi_direct_steering",
    "sideslip_zero_speed",
    "stability_boundaries",
    "stable_intervals",
    "state_matrix",
    "state_space",
    "steady_state",
    "strategy_case",
    "validity",
    "weir_125cc",
]
