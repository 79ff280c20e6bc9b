"""Test configuration: float64 and strict dtype promotion for the tests, not the library."""

import jax

jax.config.update("jax_enable_x64", True)
# Strict promotion makes an accidental float32 (or weak-type) mix an error in the tests.
jax.config.update("jax_numpy_dtype_promotion", "strict")
