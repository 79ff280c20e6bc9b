"""The survey engine: a definition (:mod:`~jaxmoto.survey.spec`), its designs
(:mod:`~jaxmoto.survey.sampling`), the model it runs (:mod:`~jaxmoto.survey.registry`), the kernel
of one chunk (:mod:`~jaxmoto.survey.kernel`) and the run (:mod:`~jaxmoto.survey.run`, the pipeline
above the executors and writers: :func:`jaxmoto.run_survey`, not re-exported here).

Names are loaded on first use, so that importing one submodule does not import the others.
"""

_NAMES = {
    "SpecError": "spec",
    "SurveySpec": "spec",
    "design_values": "sampling",
    "get_model": "registry",
    "MODELS": "registry",
    "base_design_results": "kernel",
    "compute_chunk": "kernel",
}

__all__ = sorted(_NAMES)


def __getattr__(name):
    if name in _NAMES:
        import importlib

        return getattr(importlib.import_module(f".{_NAMES[name]}", __name__), name)
    raise AttributeError(f"module 'jaxmoto.survey' has no attribute {name!r}")
