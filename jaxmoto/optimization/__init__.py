"""Inverse design: :func:`jaxmoto.optimize` (:mod:`.run`) optimises a spec's ``[objective]`` over its
parameter ranges with JAX gradients of the survey kernel's per-design quantities (:mod:`.kernels`),
and confirms each optimum by an independent route (:mod:`.independent`); :mod:`.store` writes the
result to HDF5 (the optimisation file of :mod:`jaxmoto.outputs.optimisation_schema`; its sink is
:class:`.store.OptimisationFile`), :mod:`.stream` streams the convergence to rerun.

What it returns and raises is :mod:`.result`.  Names are loaded on first use.
"""

_NAMES = {
    "optimize": "run",
    "OptimizeResult": "result",
    "OptimizeError": "result",
    "Design": "result",
    "independent_quantities": "independent",
    "OptimisationFile": "store",
    "write_result": "store",
    "read_result": "store",
}

__all__ = sorted(_NAMES)


def __getattr__(name):
    if name in _NAMES:
        import importlib

        return getattr(importlib.import_module(f".{_NAMES[name]}", __name__), name)
    raise AttributeError(f"module 'jaxmoto.optimization' has no attribute {name!r}")
