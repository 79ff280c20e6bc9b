"""The optimiser's compiled kernels: per-design quantities and their Jacobians for a batch of designs.

A design is given in unit coordinates ``u`` in ``[0, 1]^d`` over the spec's parameter box,
``x_i = min_i + u_i (max_i - min_i)``; the base design supplies every other parameter and the
spec's ``consistent`` fields are recomputed from ``x``, exactly as the survey kernel builds a
design (:func:`jaxmoto.survey.kernel._chunk_kernel`).  :func:`batch_quantities` returns every
per-design quantity of :func:`jaxmoto.survey.kernel.design_quantities` -- the survey's own
definition, so an optimum is a design that a survey would store with that value -- and its
Jacobian ``d q / d u`` by forward-mode autodiff (``jax.jacfwd``: one pass per varied parameter,
cheaper than reverse mode for the few parameters of a design; the stability boundaries are
differentiated by the implicit-function theorem, never through their refinement).

The objective and constraints are not compiled in: they are cheap host-side combinations of these
quantities, so that one compiled program (per model, varied parameters, ``consistent`` fields and
batch shape) serves every objective, and JAX's persistent compilation cache can reuse it.

An invalid design (the model's ``validity``) gives NaN for every quantity, its stable widths
included (those are 0, not NaN, for a valid design without a stable interval); the kernel hands the
solvers the base design instead, so no NaN reaches them, and its Jacobian there is 0.
"""

from __future__ import annotations

import jax
import optax

from ..survey.kernel import design_quantities

__all__ = ["ADAM", "adam_init", "adam_update", "batch_quantities", "design_from_unit"]


def design_from_unit(u, lo, hi, base, *, model, varied, consistent_fields):
    """The model's parameter pytree at unit coordinates ``u`` (``(d,)``) of the box ``[lo, hi]``."""
    return model.replace(base, {n: lo[i] + u[i] * (hi[i] - lo[i]) for i, n in enumerate(varied)}, consistent_fields)


def _batch_quantities(u, lo, hi, base, speeds, *, model, varied, consistent_fields):
    def one(ui):
        p = design_from_unit(ui, lo, hi, base, model=model, varied=varied, consistent_fields=consistent_fields)
        q = design_quantities(model, p, base, speeds)
        return q, q

    jac, q = jax.vmap(jax.jacfwd(one, has_aux=True))(u)
    return q, jac


#: ``(q, jac) = batch_quantities(u, lo, hi, base, speeds, model=, varied=, consistent_fields=)``:
#: ``u`` ``(B, d)`` unit coordinates; ``q[name]`` ``(B,)`` (m/s) and ``jac[name]`` ``(B, d)`` (m/s per unit
#: of ``u``: multiply by ``1 / (max_i - min_i)`` for m/s per parameter unit).  Compiled once per model,
#: varied parameters, consistent fields and batch shape.
batch_quantities = jax.jit(_batch_quantities, static_argnames=("model", "varied", "consistent_fields"))


#: Adam's direction (``optax.scale_by_adam``: bias-corrected first moment over the root of the
#: second, per coordinate); the step length (the learning-rate schedule and each run's backtracking
#: factor) is applied by the caller, so that one compiled update serves every schedule.
ADAM = optax.scale_by_adam()


def _adam_update(grads, state):
    # optax's bias correction raises a float to the int32 step count, which JAX's strict dtype
    # promotion (a caller's choice, e.g. the test suite's) refuses; the promotion is exact here.
    with jax.numpy_dtype_promotion("standard"):
        return ADAM.update(grads, state)


def _adam_init(params):
    with jax.numpy_dtype_promotion("standard"):
        return ADAM.init(params)


#: ``(direction, state) = adam_update(grads, state)`` on ``(starts, d)`` arrays (Adam is per coordinate).
adam_update = jax.jit(_adam_update)
adam_init = jax.jit(_adam_init)
