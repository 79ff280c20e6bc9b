"""Test configuration: float64 and strict dtype promotion for the tests, not the library."""

import os
import tempfile

import jax
import pytest

jax.config.update("jax_enable_x64", True)
# Subprocesses and worker processes started by the tests share one compilation cache, fresh
# for each session (a cache that outlives a run would hide compile-time regressions).
os.environ.setdefault("JAXMOTO_CACHE_DIR", tempfile.mkdtemp(prefix="jaxmoto-test-xla-"))
jax.config.update("jax_compilation_cache_dir", os.environ["JAXMOTO_CACHE_DIR"])
# The pytest process reads that cache but never writes to it: XLA's executable serialisation has
# aborted the process (SIGABRT in compilation_cache.put_executable_and_time, jax 0.10.2) after a
# few hundred compilations in one long session -- in a full run of this suite, inside
# test_sensitivity, and in an earlier session's after ~650 tests -- while short CLI processes never
# did.  Subprocesses (CLI runs, worker processes) still write it, so kernels are shared across them.
NEVER = 1e9
jax.config.update("jax_persistent_cache_min_compile_time_secs", NEVER)


@pytest.fixture(autouse=True)
def _no_cache_writes_in_the_test_process(monkeypatch):
    """In-process entry points (``cli.main``, ``configure_jax`` at a test module's import) would
    lower the threshold to jaxmoto's own (``CACHE_MIN_COMPILE_SECONDS``): keep it at NEVER here."""
    import jaxmoto._checks

    monkeypatch.setattr(jaxmoto._checks, "CACHE_MIN_COMPILE_SECONDS", NEVER)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", NEVER)
# Strict promotion makes an accidental float32 (or weak-type) mix an error in the tests.
jax.config.update("jax_numpy_dtype_promotion", "strict")


def _random_yeh_chen_designs(n, seed, *, base=None, names=None, spread=0.2, damper=None):
    """``n`` valid Yeh & Chen designs (H, j, Z1 made consistent): the parameters ``names`` (default
    every one but g and B) of ``base`` (default Table 1) each scaled by a factor drawn uniformly in
    [1 - spread, 1 + spread], and the steering damper B drawn in ``damper`` (a range, N m s/rad) if
    given.  Invalid draws are redrawn, so the designs are physical by construction."""
    import numpy as np

    import jaxmoto

    base = jaxmoto.weir_125cc() if base is None else base
    names = [k for k in base.to_dict() if k not in ("g", "B")] if names is None else list(names)
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        d = {k: getattr(base, k) * rng.uniform(1 - spread, 1 + spread) for k in names}
        if damper is not None:
            d["B"] = rng.uniform(*damper)
        p = jaxmoto.consistent(base.replace(**d))
        if int(jaxmoto.validity(p)) == 0:
            out.append(p)
    return out


@pytest.fixture(scope="session")
def random_designs():
    """Factory of random valid Yeh & Chen designs: ``random_designs(n, seed, base=, names=, spread=, damper=)``."""
    return _random_yeh_chen_designs
