"""Programs kept across processes for the survey's chunk kernel and ``analyze``.

By default (:func:`call_exported_program`) the compiled executable is kept
(:func:`jaxmoto.core.programs.call_compiled`): a later process neither traces, lowers nor looks
the program up in XLA's compilation cache.  With ``JAXMOTO_EXPORTED_KERNEL=1`` the *traced*
program is kept instead, as a serialised :mod:`jax.export` module: a later process skips the
tracing, still lowers the deserialised module and gets the executable from the compilation cache.

The exported module's file name is a hash of what the traced program depends on: JAX's version and
the backend, the source of every module of the jaxmoto package (so that a changed checkout, an
editable install or a branch switch never reuses a program of other code), the model (its import
path and the source of every module that defines one of its callables: descriptor, parameter
conversions, extras), the static options and the shapes and dtypes of the arguments.  A file that
cannot be read is ignored and rewritten.  Without a compilation cache
(``jax_compilation_cache_dir`` unset, or ``configure_jax("off")``) nothing is kept and the
kernel is traced as usual.
"""

from __future__ import annotations

import functools
import hashlib
import os
import threading
from pathlib import Path

import jax

from ..core.programs import call_compiled, model_source_hash, package_source_hash

__all__ = ["call_exported", "call_exported_program"]


#: ``JAXMOTO_EXPORTED_KERNEL=1`` keeps the exported (traced) module instead of the compiled
#: executable.  It was opt-in for a crash: XLA aborted (SIGABRT, once a segmentation fault) inside
#: ``executable.serialize()`` in JAX's ``put_executable_and_time`` in long test sessions.  The
#: suspect, deserialised ``Exported`` objects evicted from :func:`_load`'s ``lru_cache``, is not it:
#: JAX's own dispatch cache holds every ``Exported`` it has called, so an eviction frees nothing, and
#: ``benchmarks/exported_stress.py`` (80 programs in one process, 40 loaded back after eviction)
#: ran clean; the same abort came in a full test run with this route off (commit 83672a5).
ENV = "JAXMOTO_EXPORTED_KERNEL"


def _folder() -> Path | None:
    base = jax.config.jax_compilation_cache_dir
    if os.environ.get(ENV) != "1" or not base:
        return None
    return Path(base) / "jaxmoto-exported"


def _key(args, model, consistent_fields, opts) -> str:
    from .. import __version__

    shapes = jax.tree_util.tree_map(lambda x: (tuple(x.shape), str(x.dtype)), args)
    parts = [__version__, jax.__version__, jax.default_backend(), package_source_hash(), model_source_hash(model),
             repr(consistent_fields), repr(opts), repr(jax.tree_util.tree_structure(args)), repr(shapes)]  # fmt: skip
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:32]


@functools.lru_cache(maxsize=16)
def _load(path: Path):
    from jax import export

    try:
        return export.deserialize(bytearray(path.read_bytes()))
    except Exception:  # a truncated or foreign file: trace again and overwrite it
        return None


def call_exported(jitted, varied: dict, base: dict, speeds, *, model, consistent_fields, opts):
    """``jitted(varied, base, speeds, **static)`` (the chunk kernel on plain dicts) through
    :func:`call_exported_program` (tag ``"chunk"``); the same values as tracing it."""
    static = {"model": model, "consistent_fields": consistent_fields, "opts": opts}
    return call_exported_program("chunk", jitted, (varied, base, speeds), static, model=model)


def call_exported_program(tag: str, jitted, args: tuple, static: dict, *, model):
    """``jitted(*args, **static)`` through a program kept across processes: by default the compiled
    executable (:func:`jaxmoto.core.programs.call_compiled`), with ``JAXMOTO_EXPORTED_KERNEL=1``
    the serialised exported module of this module's docstring (atomic write, a damaged file
    replaced).

    Parameters
    ----------
    tag : str
        Names the program in its file name and key (``"chunk"``, ``"analyze"``).
    jitted : callable
        A jitted function whose keyword arguments ``static`` are its static arguments.
    args : tuple
        Its array arguments (pytrees of arrays).
    static : dict
        Its static arguments, ``model`` among them; their ``repr`` enters the key.
    model : jaxmoto.LinearModel
        The model (its source enters the key).
    """
    folder = _folder()
    if folder is None:
        return call_compiled(tag, jitted, args, static, model=model)
    opts = repr(sorted((k, v) for k, v in static.items() if k != "model"))
    path = folder / f"{tag}-{_key(args, model, tag, opts)}.jaxexport"
    exported = _load(path) if path.exists() else None
    if exported is None:
        from jax import export

        _load.cache_clear()
        exported = export.export(jitted)(*args, **static)
        try:
            folder.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(f".{os.getpid()}-{threading.get_ident()}.tmp")  # threads share a pid
            tmp.write_bytes(exported.serialize())
            os.replace(tmp, path)  # atomic: a concurrent reader never sees half a file
        except (OSError, ImportError):
            pass  # a read-only or full cache folder (or no flatbuffers) only costs the tracing next time
    return exported.call(*args)
