"""jaxmoto: a JAX-vectorised parameter-space survey engine for the linear motorcycle handling
model of Yeh & Chen (1990), "Handling Analysis of a Motorcycle with Added Cambering of the Front
Frame", Vehicle System Dynamics 19, 49-70.

Importing jaxmoto changes no global JAX setting and imports neither matplotlib nor rerun.
Enable float64 first: ``jax.config.update("jax_enable_x64", True)``.
"""

from ._checks import configure_jax
from .model import (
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
from .params import PARAMETERS, ParamInfo, Params, Validity, consistent, weir_125cc
from .stability import (
    Boundary,
    StabilityClass,
    StrategyCase,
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
    HandlingDiagram,
    curvature_coefficients,
    fixed_control_terms,
    free_control_terms,
    handling_diagram,
    response_sweep,
    roll_ratio_zero_speed,
    semi_direct_steering,
    sideslip_zero_speed,
    steady_state,
)

__version__ = "0.1.0"

# Survey and storage are loaded on first use, so that ``import jaxmoto`` stays light (no h5py,
# scipy or tqdm until needed; matplotlib and rerun are only ever imported by plots and stream).
_LAZY = {"open_survey": "store", "SurveyResult": "store", "SurveySpec": "survey", "SpecError": "survey",
         "run_survey": "survey"}  # fmt: skip


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'jaxmoto' has no attribute {name!r}")


__all__ = [
    "CONTROLS",
    "INPUTS",
    "PARAMETERS",
    "STATES",
    "Boundary",
    "CurvatureCoefficients",
    "EquationsOfMotion",
    "HandlingDiagram",
    "ParamInfo",
    "Params",
    "SpecError",
    "StabilityClass",
    "StrategyCase",
    "SurveyResult",
    "SurveySpec",
    "Validity",
    "__version__",
    "check_valid",
    "classify",
    "configure_jax",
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
    "open_survey",
    "response_sweep",
    "roll_ratio_zero_speed",
    "run_survey",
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
