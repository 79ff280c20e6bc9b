"""Input checks shared by the public functions.

The library never changes JAX's global configuration: whoever calls jaxmoto (the CLI, a
survey script, the test-suite's conftest) enables float64 with
``jax.config.update("jax_enable_x64", True)``.  The public functions check what they are
handed and refuse float32, because the model's eigenvalues span five orders of magnitude
(about -700 to +3 1/s at low speed) and single precision loses the small ones that decide
stability.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

X64_HINT = (
    "jaxmoto needs float64: call jax.config.update('jax_enable_x64', True) before using it "
    "(the jaxmoto CLI and survey scripts do this for you)"
)


def is_traced(x) -> bool:
    """True if ``x`` is a JAX tracer (we are inside jit/vmap/grad), so its value is unknown."""
    return isinstance(x, jax.core.Tracer)


def require_x64() -> None:
    """Raise if JAX would silently turn Python floats into float32."""
    if not jax.config.jax_enable_x64:
        raise TypeError(X64_HINT)


def require_one_design(leaves: dict) -> None:
    """Raise ``ValueError`` if any parameter leaf is an array: the single-point API takes one
    design (a batch would otherwise fail deep in a kernel with a shape error)."""
    shaped = [f"{k} {jnp.shape(x)}" for k, x in leaves.items() if jnp.ndim(x) != 0]
    if shaped:
        raise ValueError(
            "one design expected (scalar parameters; use jax.vmap for batches), got shapes " + ", ".join(shaped)
        )


def check_names(names, known, where: str, model: str) -> None:
    """Raise ``TypeError`` naming every entry of ``names`` not in ``known`` (a model's symbols)."""
    unknown = [n for n in names if n not in known]
    if unknown:
        raise TypeError(
            f"{where}: unknown parameter name(s) {', '.join(map(repr, unknown))}; "
            f"the {model} parameters are {' '.join(known)}"
        )


def as_float64(x, name: str):
    """Return ``x`` as a float64 JAX array, refusing lower-precision floating input.

    Integers and Python floats are promoted; float16/float32 arrays are an error, since
    silently widening them would hide a precision loss that already happened.
    """
    require_x64()
    if isinstance(x, (list, tuple)):
        try:
            x = np.asarray(x, dtype=np.float64)
        except (TypeError, ValueError):
            raise TypeError(f"{name} must be a sequence of real numbers, got {x!r}") from None
    dtype = getattr(x, "dtype", None)
    if dtype is not None:
        dtype = np.dtype(dtype)
        if dtype.kind == "f" and dtype.itemsize < 8:
            raise TypeError(f"{name} has dtype {dtype}, but jaxmoto requires float64. {X64_HINT}")
        if dtype.kind == "c":
            raise TypeError(f"{name} is complex ({dtype}); a real float64 value is required")
        if dtype.kind not in "fiub":
            raise TypeError(f"{name} has dtype {dtype}; a real float64 value is required")
    elif not isinstance(x, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a real number or array, got {type(x).__name__}")
    return jnp.asarray(x, dtype=jnp.float64)


def check_choice(value, name: str, choices: Iterable[str]) -> str:
    choices = tuple(choices)
    if value not in choices:
        raise ValueError(f"unknown {name} {value!r}; expected one of {', '.join(map(repr, choices))}")
    return value


#: Programs that take longer than this to compile are kept in the persistent cache.  Not JAX's
#: default of 1 s: a survey's start-up also compiles small programs (the descriptor's structural
#: zeros for each control, the spec's validity check) at 0.13-0.35 s each, ~0.55 s of every run,
#: which cache hits (10-20 ms each) save.  Lower still would save a few ms per program at the
#: price of many more cache files (the folder is not pruned; deleting it is always safe).
CACHE_MIN_COMPILE_SECONDS = 0.1


def configure_jax(cache_dir: str | os.PathLike | None = None) -> None:
    """Set up JAX for a jaxmoto entry point (CLI, survey scripts, worker processes).

    Enables float64 and XLA's persistent compilation cache: compiling a survey kernel takes
    about 10 s, and every worker process and every run would otherwise pay it again.  The
    library never calls this at import; entry points do.

    Parameters
    ----------
    cache_dir : str or path, optional
        Cache folder; default ``$JAXMOTO_CACHE_DIR`` or ``~/.cache/jaxmoto/xla``.  ``"off"``
        disables the cache.
    """
    import jax

    jax.config.update("jax_enable_x64", True)
    cache_dir = cache_dir or os.environ.get("JAXMOTO_CACHE_DIR") or Path.home() / ".cache" / "jaxmoto" / "xla"
    if str(cache_dir) == "off":
        return
    jax.config.update("jax_compilation_cache_dir", str(cache_dir))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", CACHE_MIN_COMPILE_SECONDS)
