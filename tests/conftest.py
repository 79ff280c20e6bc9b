"""Test configuration: float64 and strict dtype promotion for the tests, not the library."""

import os
import tempfile

import jax

jax.config.update("jax_enable_x64", True)
# Subprocesses and worker processes started by the tests share one compilation cache, fresh
# for each session (a cache that outlives a run would hide compile-time regressions).
os.environ.setdefault("JAXMOTO_CACHE_DIR", tempfile.mkdtemp(prefix="jaxmoto-test-xla-"))
jax.config.update("jax_compilation_cache_dir", os.environ["JAXMOTO_CACHE_DIR"])
jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
# Strict promotion makes an accidental float32 (or weak-type) mix an error in the tests.
jax.config.update("jax_numpy_dtype_promotion", "strict")
