"""Per-design quantities: the scalars of one design that surveys store, differentiate and optimise.

A quantity is named by its dataset path under ``/designs`` (:mod:`jaxmoto.outputs.schema`):

* ``critical_speed/<name>`` -- a named critical speed of the model (m/s; NaN where none lies in
  the survey's speed range), ``<name>`` one of ``model.critical_speed_names``;
* ``stable_width/<control>`` -- the width of the widest stable speed interval of a control within
  the survey's speed range (m/s; 0 where there is none),
  :func:`jaxmoto.core.stability.widest_stable_width`.

:func:`design_quantities` computes them all for one design with the survey kernel
(:func:`jaxmoto.survey.kernel.design_kernel`, pure jnp, read by
:func:`~jaxmoto.survey.kernel.kernel_quantity`: the values a survey stores under these paths, and
differentiates for ``[store] gradients``), so they are jit-, vmap- and grad-able:
a boundary's derivative is the implicit-function theorem's at the root, never the refinement's.
An invalid design gives NaN for every quantity (its stable width included).
"""

from __future__ import annotations

from ..core.protocol import LinearModel
from .kernel import design_kernel, kernel_quantity
from .spec_schema import SpecError

__all__ = ["check_quantity", "design_quantities", "quantity_names"]


def quantity_names(model: LinearModel) -> tuple[str, ...]:
    """Every per-design quantity of ``model``, in a fixed order: critical speeds, then stable widths."""
    return tuple(f"critical_speed/{n}" for n in model.critical_speed_names) + tuple(
        f"stable_width/{c}" for c in model.controls
    )


def check_quantity(model: LinearModel, name, where: str = "quantity") -> str:
    """``name`` if it is a quantity of ``model``, else :class:`SpecError` naming ``where`` and the choices."""
    names = quantity_names(model)
    if name not in names:
        raise SpecError(f"{where} = {name!r} is not a per-design quantity of {model.name}; "
                        f"expected one of: {', '.join(names)}")  # fmt: skip
    return name


def design_quantities(model: LinearModel, p, base, speeds, bracket=None) -> dict:
    """``{quantity name: scalar}`` of one design ``p`` on the speed grid ``speeds`` (m/s).

    ``base``: a valid design substituted for an invalid ``p`` inside the kernel (whose outputs are
    then NaN); ``bracket``: the grid boundaries are bracketed on (``None``: ``speeds``), as in
    :func:`jaxmoto.survey.kernel.design_kernel`.
    """
    out = design_kernel(model, p, base, speeds, bracket, {})
    return {n: kernel_quantity(out, n) for n in quantity_names(model)}
