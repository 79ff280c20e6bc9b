"""jaxmoto: a JAX-vectorised parameter-space survey engine for linear vehicle models.

A model supplies its matrices (:class:`jaxmoto.LinearModel`: ``descriptor(p, control) -> (M,
{k: A_k})``); the engine does the rest, the same for every model.  The single-point API is
model-first: ``jaxmoto.critical_speeds(model, p)``, where the model may be left out when the design
names it (``jaxmoto.critical_speeds(jaxmoto.weir_125cc())``, Yeh & Chen 1990;
``jaxmoto.critical_speeds(jaxmoto.whipple.meijaard_2007())``, the Whipple bicycle).  What only one
model has lives in its package (:mod:`jaxmoto.yeh_chen`: the paper's handling analysis;
:mod:`jaxmoto.whipple`: the benchmark's canonical matrices and BicycleParameters files).

Importing jaxmoto changes no global JAX setting and imports neither matplotlib nor rerun.
Enable float64 first: ``jax.config.update("jax_enable_x64", True)``.
"""

from ._checks import configure_jax
from .core import Boundary, CriticalSpeed, LinearModel, ParamInfo, StabilityClass, Validity
from .core.analysis import (
    check_valid,
    classify,
    critical_speeds,
    eigenvalues,
    stability_boundaries,
    stable_intervals,
    state_matrix,
    validity,
)
from .core.sensitivity import elasticities
from .yeh_chen import weir_125cc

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
    "OptimizeResult": ("optimization.result", "OptimizeResult"),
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
    from . import yeh_chen

    if name in yeh_chen.__all__:  # a name only the motorcycle has: it lives in its package
        raise AttributeError(f"module 'jaxmoto' has no attribute {name!r}: it is Yeh & Chen's, "
                             f"jaxmoto.yeh_chen.{name}")  # fmt: skip
    raise AttributeError(f"module 'jaxmoto' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY) | set(_SUBMODULES))


__all__ = [
    "Boundary",
    "CriticalSpeed",
    "DaskExecutor",
    "FrequencyResponse",
    "LinearModel",
    "LocalExecutor",
    "Modes",
    "OptimizeResult",
    "ParamInfo",
    "Simulation",
    "SpecError",
    "StabilityClass",
    "SurveyInterrupted",
    "SurveyResult",
    "SurveySpec",
    "Validity",
    "__version__",
    "check_valid",
    "classify",
    "configure_jax",
    "critical_speeds",
    "eigenvalues",
    "elasticities",
    "frequency_response",
    "modes",
    "open_survey",
    "optimize",
    "run_survey",
    "simulate",
    "sobol_indices",
    "stability_boundaries",
    "stable_intervals",
    "state_matrix",
    "validity",
    "weir_125cc",
]
