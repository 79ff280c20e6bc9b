"""Per-design quantities: the scalars of one design that surveys store, differentiate and optimise.

A quantity is named by its dataset path under ``/designs`` (:mod:`jaxmoto.outputs.schema`):

* ``critical_speed/<name>`` -- a named critical speed of the model (m/s; NaN where none lies in
  the survey's speed range), ``<name>`` one of ``model.critical_speed_names``;
* ``stable_width/<control>`` -- the width of the widest stable speed interval of a control within
  the survey's speed range (m/s; 0 where there is none),
  :func:`jaxmoto.core.stability.widest_stable_width`.

This module is the quantities' names and their check only (model metadata, no kernel), so that
the spec can check them without importing the kernel.  :func:`jaxmoto.survey.kernel.design_quantities`
computes them all for one design with the survey kernel (:func:`~jaxmoto.survey.kernel.design_kernel`,
pure jnp, read by :func:`~jaxmoto.survey.kernel.kernel_quantity`: the values a survey stores under
these paths, and differentiates for ``[store] gradients``), so they are jit-, vmap- and grad-able:
a boundary's derivative is the implicit-function theorem's at the root, never the refinement's.
An invalid design gives NaN for every quantity (its stable width included).
"""

from __future__ import annotations

from ..core.protocol import LinearModel
from .spec_schema import SpecError

__all__ = ["check_quantity", "quantity_names"]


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
