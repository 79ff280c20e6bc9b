"""The chunk kernel, traced once and kept across processes as a serialised :mod:`jax.export` module.

Why: XLA's persistent compilation cache saves compiling, but every process still traces the
kernel -- Python running every jnp call of the model, the polynomial determinant, the Routh and
Sturm recurrences and the boundary refinement -- which takes about 1.2 s with lowering, most
of a small survey's fixed cost beyond the interpreter's start-up.  The traced program is
exported (StableHLO, with its pytree structure and shapes), serialised next to the compilation
cache, and on the next run deserialised and called: no tracing, and the compilation cache then
supplies the executable.

The file name is a hash of what the traced program depends on: JAX's version and the backend,
the source of every module of the jaxmoto package (so that a changed checkout, an editable
install or a branch switch never reuses a program of other code), the model (its import path
and the source of every module that defines one of its callables: descriptor, parameter
conversions, extras), the static options and the shapes and dtypes of the arguments.  A file that
cannot be read is ignored and rewritten.  Without a compilation cache
(``jax_compilation_cache_dir`` unset, or ``configure_jax("off")``) nothing is kept and the
kernel is traced as usual.  It is opt-in: set ``JAXMOTO_EXPORTED_KERNEL=1`` (see :data:`ENV` for
why).
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import os
import sys
import threading
from pathlib import Path

import jax

__all__ = ["call_exported", "call_exported_program"]


#: Opt-in (``JAXMOTO_EXPORTED_KERNEL=1``), because XLA can crash the process while JAX's persistent
#: compilation cache writes the executable compiled from a deserialised program: a segmentation
#: fault (once, earlier, SIGABRT) inside ``executable.serialize()`` in ``put_executable_and_time``,
#: called from ``Exported.call``.  Seen twice in full test sessions (the second time with this on
#: by default, in ``tests/test_write_path.py`` after ~650 tests in one process), never in 77
#: short CLI runs on fresh caches, three of every four at once.  With it on, a 65,536-point
#: survey took 2.35 s instead of 3.50 s (``python -m jaxmoto bench``: tracing is the difference).
ENV = "JAXMOTO_EXPORTED_KERNEL"


def _folder() -> Path | None:
    base = jax.config.jax_compilation_cache_dir
    if os.environ.get(ENV) != "1" or not base:
        return None
    return Path(base) / "jaxmoto-exported"


@functools.lru_cache(maxsize=1)
def _package_source_hash() -> str:
    """Hash of every ``.py`` file of the installed jaxmoto package (read once per process)."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


@functools.lru_cache(maxsize=32)
def _model_source_hash(model) -> str:
    from .registry import model_path

    callables = [model.descriptor, model.to_params, model.from_params, *model.extras.values()]
    modules = sorted({getattr(f, "__module__", None) or "" for f in callables if callable(f)})
    h = hashlib.sha256(model_path(model).encode())
    for name in modules:
        module = sys.modules.get(name)
        try:
            h.update(name.encode() + b"\0" + inspect.getsource(module).encode() if module is not None else b"")
        except (OSError, TypeError):
            h.update(repr(model).encode())  # no source to hash: then only this process's identity is safe
    return h.hexdigest()


def _key(args, model, consistent_fields, opts) -> str:
    from .. import __version__

    shapes = jax.tree_util.tree_map(lambda x: (tuple(x.shape), str(x.dtype)), args)
    parts = [__version__, jax.__version__, jax.default_backend(), _package_source_hash(), _model_source_hash(model),
             repr(consistent_fields), repr(opts), repr(jax.tree_util.tree_structure(args)), repr(shapes)]  # fmt: skip
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:32]


@functools.lru_cache(maxsize=16)
def _load(path: Path):
    from jax import export

    try:
        return export.deserialize(bytearray(path.read_bytes()))
    except Exception:  # a truncated or foreign file: trace again and overwrite it
        return None


def call_exported(jitted, varied: dict, base: dict, speeds, bracket, *, model, consistent_fields, opts):
    """``jitted(varied, base, speeds, bracket, **static)`` (the chunk kernel on plain dicts), through the
    exported program when one is cached (see the module docstring); the same values as tracing it."""
    folder = _folder()
    kw = {"model": model, "consistent_fields": consistent_fields, "opts": opts}
    args = (varied, base, speeds, bracket)
    if folder is None:
        return jitted(*args, **kw)
    path = folder / f"chunk-{_key(args, model, consistent_fields, opts)}.jaxexport"
    exported = _load(path) if path.exists() else None
    if exported is None:
        from jax import export

        _load.cache_clear()
        exported = export.export(jitted)(*args, **kw)
        try:
            folder.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(f".{os.getpid()}-{threading.get_ident()}.tmp")  # threads share a pid
            tmp.write_bytes(exported.serialize())
            os.replace(tmp, path)  # atomic: a concurrent reader never sees half a file
        except (OSError, ImportError):
            pass  # a read-only or full cache folder (or no flatbuffers) only costs the tracing next time
    return exported.call(*args)


def call_exported_program(tag: str, jitted, args: tuple, static: dict, *, model):
    """``jitted(*args, **static)`` through an exported program cached as :func:`call_exported`
    does (same opt-in, key and atomic write), for programs other than the chunk kernel.

    Parameters
    ----------
    tag : str
        Names the program in its file name and key (e.g. ``"analyze"``).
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
        return jitted(*args, **static)
    opts = repr(sorted((k, v) for k, v in static.items() if k != "model"))
    path = folder / f"{tag}-{_key(args, model, tag, opts)}.jaxexport"
    exported = _load(path) if path.exists() else None
    if exported is None:
        from jax import export

        _load.cache_clear()
        exported = export.export(jitted)(*args, **static)
        try:
            folder.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(f".{os.getpid()}-{threading.get_ident()}.tmp")
            tmp.write_bytes(exported.serialize())
            os.replace(tmp, path)
        except (OSError, ImportError):
            pass
    return exported.call(*args)
