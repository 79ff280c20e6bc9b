"""The optimisation file's schema (``python -m jaxmoto optimize``): the one owner of its dataset names.

``python -m jaxmoto optimize SPEC.toml`` (:func:`jaxmoto.optimize`, written by
:mod:`jaxmoto.optimization.store`) writes a small file of its own, not a survey file: its root attribute
``file_kind`` is ``"optimisation"`` and its ``schema_version`` counts
:data:`OPTIMISATION_SCHEMA_VERSION` (independent of the survey's).  ``E`` evaluations (iterations + 1;
0 is the starts), ``K`` gradient runs, ``T`` reported designs, best first; ``<q>`` a quantity name
(``critical_speed/<name>``, ``stable_width/<control>``, ``distance_to_base``) -- a path with a slash
is a nested group.  Datasets carry ``units`` and ``meaning``::

    /                          attrs: jaxmoto_version, file_kind ("optimisation"), schema_version,
                                      created, model, survey (the definition as JSON, [objective]
                                      included), objective (one line), quantity, mode ("max" | "min" |
                                      "target"), target (NaN unless mode is target), varied_parameters
                                      (JSON), best (JSON: varied parameter -> value), value (kernel),
                                      independent_value, tolerance (m/s), n_sampled,
                                      n_sampled_feasible, seconds (JSON: sampling, descent, check),
                                      bounded_by (only where the optimum sits at an end of the speed
                                      range: jaxmoto.optimization.bounds)
    /history/value             (E,)  float64  best feasible objective quantity so far (NaN: none yet)
    /history/feasible_runs     (E,)  int32    runs at a feasible design
    /history/penalty           (E,)  float64  weight of the constraint violations
    /history/learning_rate     (E,)  float64  step, as a fraction of each parameter's range
    /history/seconds           (E,)  float64  s, wall time since the start (sampling included)
    /history/rejected_steps    (E,)  float64  runs whose step hit a non-finite loss or gradient (taken back)
    /starts/<parameter>        (K,)  float64  where each gradient run started
    /top/<parameter>           (T,)  float64  varied parameters of the reported designs
    /top/kernel/<q>            (T,)  float64  every quantity by the survey kernel
    /top/independent/<q>       (T,)  float64  the same by LAPACK eigenvalues + brentq
    /top/feasible, /top/verified (T,) uint8   constraints hold (kernel); both routes agree and hold
    /top/note                  (T,)  string   why a design is not verified ("" if it is)

The file is written to ``<path>.creating``, flushed and renamed over ``path``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..core.protocol import LinearModel

import numpy as np

from .schema import DatasetSpec

__all__ = ["OPTIMISATION_KIND", "OPTIMISATION_SCHEMA_VERSION", "optimisation_layout"]


#: Version of the optimisation file's layout (its own ``schema_version``; see the module docstring).
OPTIMISATION_SCHEMA_VERSION = 1

#: ``file_kind`` root attribute of an optimisation file.
OPTIMISATION_KIND = "optimisation"


def optimisation_layout(model: LinearModel, varied, objective_quantity: str, quantities, n_evals: int,
                        n_starts: int, n_top: int) -> list[DatasetSpec]:  # fmt: skip
    """Every dataset of an optimisation file (module docstring), in creation order."""
    units = {i.name: i.unit for i in model.parameter_info}

    def qunit(q):
        return "1" if q == "distance_to_base" else "m/s"

    hist = [("value", "f8", qunit(objective_quantity), f"best feasible {objective_quantity} so far"),
            ("feasible_runs", "i4", "1", "gradient runs at a feasible design"),
            ("penalty", "f8", "1", "weight of the constraint violations in the loss"),
            ("learning_rate", "f8", "1", "step length, as a fraction of each parameter's range"),
            ("seconds", "f8", "s", "wall time since the optimisation started (sampling included)"),
            ("rejected_steps", "f8", "1", "runs whose step hit a non-finite loss or gradient")]  # fmt: skip
    out = [DatasetSpec(f"history/{k}", (n_evals,), t, np.nan, u, m, dims=("evaluation",)) for k, t, u, m in hist]
    out += [DatasetSpec(f"starts/{n}", (n_starts,), "f8", np.nan, units[n], f"{n} where each gradient run started",
                        dims=("run",)) for n in varied]  # fmt: skip
    out += [DatasetSpec(f"top/{n}", (n_top,), "f8", np.nan, units[n], f"{n} of the reported designs, best first",
                        dims=("top",)) for n in varied]  # fmt: skip
    for route, what in (("kernel", "by the survey kernel"), ("independent", "by LAPACK eigenvalues and brentq")):
        out += [DatasetSpec(f"top/{route}/{q}", (n_top,), "f8", np.nan, qunit(q), f"{q} {what}", dims=("top",))
                for q in quantities]  # fmt: skip
    out += [DatasetSpec("top/feasible", (n_top,), "u1", 0, "1", "constraints hold by the kernel's quantities",
                        dims=("top",)),
            DatasetSpec("top/verified", (n_top,), "u1", 0, "1", "both routes agree and the constraints hold",
                        dims=("top",)),
            DatasetSpec("top/note", (n_top,), "str", "", "1", "why the design is not verified",
                        dims=("top",))]  # fmt: skip
    return out
