"""jaxmoto: a JAX-vectorised parameter-space survey engine for the linear motorcycle handling
model of Yeh & Chen (1990), "Handling Analysis of a Motorcycle with Added Cambering of the Front
Frame", Vehicle System Dynamics 19, 49-70.

Importing jaxmoto changes no global JAX setting and imports neither matplotlib nor rerun.
Enable float64 first: ``jax.config.update("jax_enable_x64", True)``.
"""

from ._checks import configure_jax
from .core import Boundary, CriticalSpeed, LinearModel, ParamInfo, StabilityClass, Validity
from .core.sensitivity import elasticities
from .yeh_chen import (
    CONTROLS,
    INPUTS,
    PARAMETERS,
    STATES,
    CurvatureCoefficients,
    EquationsOfMotion,
    HandlingDiagram,
    Params,
    StrategyCase,
    check_valid,
    classify,
    consistent,
    critical_speeds,
    curvature_coefficients,
    eigenvalue_sweep,
    eigenvalues,
    equations_of_motion,
    fixed_control_terms,
    free_control_terms,
    handling_diagram,
    input_matrix,
    response_sweep,
    roll_ratio_zero_speed,
    semi_direct_steering,
    sideslip_zero_speed,
    stability_boundaries,
    stable_intervals,
    state_matrix,
    state_space,
    steady_state,
    strategy_case,
    validity,
    weir_125cc,
)

__version__ = "0.1.0"

# Survey, storage and the Whipple model are loaded on first use (as scipy loads its
# submodules), so that ``import jaxmoto`` stays light: no h5py, scipy or tqdm until needed;
# matplotlib and rerun are only ever imported by jaxmoto.outputs' figure and rerun modules.
_LAZY = {
    "open_survey": ("outputs.reader", "open_survey"),
    "SurveyResult": ("outputs.reader", "SurveyResult"),
    "SurveySpec": ("survey.spec", "SurveySpec"),
    "SpecError": ("survey.spec", "SpecError"),
    "run_survey": ("survey.run", "run_survey"),
    "SurveyInterrupted": ("survey.run", "SurveyInterrupted"),
    "LocalExecutor": ("executors", "LocalExecutor"),
    "DaskExecutor": ("executors", "DaskExecutor"),
    "sobol_indices": ("outputs.sobol", "sobol_indices"),
    "optimize": ("optimization.run", "optimize"),
    "OptimizeResult": ("optimization.run", "OptimizeResult"),
    "frequency_response": ("core.response", "frequency_response"),
    "simulate": ("core.response", "simulate"),
    "FrequencyResponse": ("core.response", "FrequencyResponse"),
    "Simulation": ("core.response", "Simulation"),
    "modes": ("core.modes", "modes"),
    "Modes": ("core.modes", "Modes"),
}
_SUBMODULES = ("core", "executors", "optimization", "outputs", "survey", "whipple", "yeh_chen")


def __getattr__(name):
    import importlib

    if name in _LAZY:
        module, attr = _LAZY[name]
        return getattr(importlib.import_module(f".{module}", __name__), attr)
    if name in _SUBMODULES:
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'jaxmoto' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY) | set(_SUBMODULES))


__all__ = [
    "CONTROLS",
    "INPUTS",
    "PARAMETERS",
    "STATES",
    "Boundary",
    "CriticalSpeed",
    "CurvatureCoefficients",
    "DaskExecutor",
    "EquationsOfMotion",
    "FrequencyResponse",
    "HandlingDiagram",
    "LinearModel",
    "LocalExecutor",
    "Modes",
    "OptimizeResult",
    "ParamInfo",
    "Params",
    "Simulation",
    "SpecError",
    "StabilityClass",
    "StrategyCase",
    "SurveyInterrupted",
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
    "elasticities",
    "equations_of_motion",
    "fixed_control_terms",
    "free_control_terms",
    "frequency_response",
    "handling_diagram",
    "input_matrix",
    "modes",
    "open_survey",
    "optimize",
    "response_sweep",
    "roll_ratio_zero_speed",
    "run_survey",
    "semi_direct_steering",
    "sideslip_zero_speed",
    "simulate",
    "sobol_indices",
    "stability_boundaries",
    "stable_intervals",
    "state_matrix",
    "state_space",
    "steady_state",
    "strategy_case",
    "validity",
    "weir_125cc",
]
