"""Which model a survey runs: built-in names, import paths ``"package.module:MODEL"``, or the object."""

from __future__ import annotations

from ..core.protocol import LinearModel
from ..whipple.model import WHIPPLE
from ..yeh_chen.model import YEH_CHEN

__all__ = ["MODELS", "get_model", "model_path"]


MODELS: dict[str, LinearModel] = {m.name: m for m in (YEH_CHEN, WHIPPLE)}


def get_model(name) -> LinearModel:
    """The model called ``name``: a built-in name (:data:`MODELS`), an import path
    ``"package.module:OBJECT"`` resolved on ``sys.path`` (as entry points are), or a
    :class:`jaxmoto.LinearModel` itself.  A clear error otherwise."""
    if isinstance(name, LinearModel):
        return name
    if not isinstance(name, str):
        raise ValueError(f"a model is a name or a jaxmoto.LinearModel, got {type(name).__name__}")
    if name in MODELS:
        return MODELS[name]
    if ":" not in name:
        raise ValueError(f"unknown model {name!r}; built-in models: {', '.join(MODELS)}, or give an import path "
                         "'package.module:MODEL' of a jaxmoto.LinearModel")  # fmt: skip
    return _import_model(name)


def model_path(model) -> str:
    """How a survey file names ``model``: its built-in name, or ``"module:ATTRIBUTE"`` where the
    module that defines its descriptor holds it (what :func:`get_model` resolves again, in
    worker processes and on ``--resume``)."""
    if isinstance(model, str):
        return model
    if MODELS.get(model.name) is model:
        return model.name
    import sys

    module = getattr(model.descriptor, "__module__", None)
    for attr, value in vars(sys.modules.get(module, object)).items():
        if value is model:
            return f"{module}:{attr}"
    raise ValueError(f"model {model.name!r}: cannot find it as a module attribute next to its descriptor "
                     f"(module {module!r}); define the LinearModel at module level")  # fmt: skip


def _import_model(path: str) -> LinearModel:
    import importlib

    module, _, attr = path.partition(":")
    try:
        obj = importlib.import_module(module)
    except ImportError as exc:
        raise ValueError(f"{path!r}: cannot import {module!r} ({exc}); is it on sys.path?") from None
    except Exception as exc:  # the module exists but its own code fails: say so, not just its message
        raise ValueError(f"{path!r}: the model module {module!r} failed on import: {type(exc).__name__}: {exc}") \
            from exc
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise ValueError(f"{path!r}: {module!r} has no attribute {attr!r}") from None
    if not isinstance(obj, LinearModel):
        raise ValueError(f"{path!r} is a {type(obj).__name__}, not a jaxmoto.LinearModel")
    return obj
