"""Compiled programs kept across processes: a fresh process runs a program without tracing,
lowering or even asking XLA's compilation cache for it.

Why: with XLA's persistent compilation cache warm, a process still traces each program (Python
running every jnp call of the model, the polynomial determinant, the Routh and Sturm recurrences
and the boundary refinement), lowers it to StableHLO, hashes that into the cache key and only
then loads the executable.  For the single-design entry points (:func:`jaxmoto.critical_speeds`,
``python -m jaxmoto analyze``) tracing and lowering took 1.0-1.6 s, most of their cost beyond
importing JAX.  Here the executable itself is serialised (:mod:`jax.experimental.serialize_executable`)
into ``<jax_compilation_cache_dir>/jaxmoto-compiled/``, and a later process loads it and calls it.

Only an executable that XLA has just compiled is written.  One that JAX's compilation cache
supplied is not: serialising a *deserialised* CPU executable again gives a file that lacks some of
its kernels (jax/jaxlib 0.10.2: the reloaded program fails with ``NOT_FOUND: Function
compare_convert_fusion not found``; ``benchmarks/exported_stress.py --variants reserialise``
reproduces it).  So the file is written by the process that compiles the program first (when JAX
writes its own cache entry), and where it is missing while JAX's entry exists every process simply
takes the compilation-cache route.  Nothing is written where JAX would not write its own entry
either (a compile faster than ``jax_persistent_cache_min_compile_time_secs``; the test-suite sets
that to never).

The file name is a hash of everything the executable depends on: jax's and jaxlib's versions, the
backend and its platform version, the machine and its CPU flags (XLA compiles for the host's
instruction set), the source of every module of the jaxmoto package (an edited checkout, a branch
switch or an editable install never reuses a program of other code), the model (its name and the
source of every module that defines one of its callables), the program's tag, its static
arguments and the pytree structure, shapes, dtypes and weak types of its arguments.  A file that
cannot be loaded is ignored and replaced.  Loading a file runs code compiled from it: the folder is
trusted as XLA's compilation cache is.  Without a compilation cache (``jax_compilation_cache_dir``
unset, ``configure_jax("off")``) or with ``JAXMOTO_COMPILED_PROGRAMS=0`` nothing is kept: the
program is traced and compiled as usual.
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import os
import pickle
import platform
import sys
import threading
import time
from pathlib import Path

import jax

__all__ = ["ENV", "call_compiled", "model_source_hash", "package_source_hash"]

#: ``JAXMOTO_COMPILED_PROGRAMS=0`` turns the kept executables off (trace and compile every process).
ENV = "JAXMOTO_COMPILED_PROGRAMS"

_loaded: dict[str, object] = {}  # key -> jax.stages.Compiled, for the life of the process
_lock = threading.Lock()
_hits = threading.local()  # persistent-cache hits seen by this thread's compilations


def _count_hit(event: str, **kwargs) -> None:
    if event == "/jax/compilation_cache/cache_hits":
        _hits.n = getattr(_hits, "n", 0) + 1


@functools.cache
def _listen() -> None:
    jax.monitoring.register_event_listener(_count_hit)


def folder() -> Path | None:
    """Where executables are kept, or None (no compilation cache, or switched off by :data:`ENV`)."""
    base = jax.config.jax_compilation_cache_dir
    if os.environ.get(ENV) == "0" or not base:
        return None
    return Path(base) / "jaxmoto-compiled"


@functools.cache
def package_source_hash() -> str:
    """Hash of every ``.py`` file of the installed jaxmoto package (read once per process)."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


@functools.lru_cache(maxsize=32)
def model_source_hash(model) -> str:
    """Hash of the model's name and the source of every module defining one of its callables."""
    callables = model.callables()
    modules = sorted({getattr(f, "__module__", None) or "" for f in callables if callable(f)})
    h = hashlib.sha256(model.name.encode())
    for name in modules:
        module = sys.modules.get(name)
        try:
            h.update(name.encode() + b"\0" + inspect.getsource(module).encode() if module is not None else b"")
        except (OSError, TypeError):
            h.update(repr(model).encode())  # no source to hash: then only this process's identity is safe
    return h.hexdigest()


@functools.cache
def _machine() -> str:
    flags = ""
    try:
        with open("/proc/cpuinfo") as f:
            flags = next((line for line in f if line.startswith(("flags", "Features"))), "")
    except OSError:
        pass
    import jaxlib

    client = jax.devices()[0].client
    return "\n".join([jax.__version__, jaxlib.__version__, client.platform, client.platform_version,
                      platform.machine(), hashlib.sha256(flags.encode()).hexdigest()])  # fmt: skip


def key(tag: str, args: tuple, static: dict, model) -> str:
    """The file key of program ``tag`` for these arguments (module docstring)."""
    avals = jax.tree_util.tree_map(lambda x: (tuple(jax.numpy.shape(x)), str(jax.numpy.result_type(x)),
                                              bool(getattr(x, "weak_type", False))), args)  # fmt: skip
    opts = repr(sorted((k, v) for k, v in static.items() if k != "model"))
    parts = [_machine(), package_source_hash(), model_source_hash(model), tag, opts,
             repr(jax.tree_util.tree_structure(args)), repr(avals)]  # fmt: skip
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:32]


def _read(path: Path):
    from jax.experimental import serialize_executable

    try:
        payload, in_tree, out_tree = pickle.loads(path.read_bytes())
        return serialize_executable.deserialize_and_load(payload, in_tree, out_tree)
    except Exception:  # missing, truncated, foreign: compile again (and replace it if allowed)
        return None


def _min_compile_seconds() -> float:
    """JAX's threshold for writing a compilation-cache entry, which is ours too."""
    return jax.config.jax_persistent_cache_min_compile_time_secs


def _compile_and_keep(jitted, args, static, path: Path | None):
    _listen()
    lowered = jitted.lower(*args, **static)  # tracing may run (and load) small programs of its own
    hits = getattr(_hits, "n", 0)
    start = time.monotonic()
    compiled = lowered.compile()
    fresh = getattr(_hits, "n", 0) == hits  # XLA compiled it: serialising it is safe (module docstring)
    if path is not None and fresh and time.monotonic() - start >= _min_compile_seconds():
        from jax.experimental import serialize_executable

        try:
            data = pickle.dumps(serialize_executable.serialize(compiled))
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(f".{os.getpid()}-{threading.get_ident()}.tmp")  # threads share a pid
            tmp.write_bytes(data)
            os.replace(tmp, path)  # atomic: a concurrent reader never sees half a file
        except (OSError, ValueError, NotImplementedError, pickle.PicklingError):
            pass  # not serialisable, or a read-only/full folder: only costs the tracing next time
    return compiled


def call_compiled(tag: str, jitted, args: tuple, static: dict, *, model):
    """``jitted(*args, **static)`` through an executable kept across processes (module docstring):
    the same values as calling ``jitted``, which is what happens without a compilation cache.

    Parameters
    ----------
    tag : str
        Names the program in its file name and key (e.g. ``"analyze"``).
    jitted : callable
        A jitted function whose keyword arguments ``static`` are its static arguments.
    args : tuple
        Its array arguments (pytrees of arrays, not tracers).
    static : dict
        Its static arguments, ``model`` among them; their ``repr`` enters the key.
    model : jaxmoto.LinearModel
        The model (its source enters the key).
    """
    base = folder()
    if base is None:
        return jitted(*args, **static)
    k = key(tag, args, static, model)
    compiled = _loaded.get(k)
    if compiled is None:
        with _lock:  # one load or compile per program, whichever thread asks first
            compiled = _loaded.get(k)
            if compiled is None:
                path = base / f"{tag}-{k}.jaxexec"
                compiled = _read(path) if path.exists() else None
                if compiled is None:
                    compiled = _compile_and_keep(jitted, args, static, path)
                _loaded[k] = compiled
    return compiled(*args)
