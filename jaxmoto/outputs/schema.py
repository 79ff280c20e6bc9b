"""The survey file's schema: the one owner of dataset names, code tables and limits.

Layout (``D`` designs, ``S`` speeds, ``n`` states; every dataset carries ``units`` and
``meaning`` attributes, every code dataset a ``codes`` attribute, a JSON object mapping codes to
names)::

    /                                  attrs: jaxmoto_version, schema_version, created (ISO 8601 UTC),
                                              finished, stage ("running" | "complete"), model,
                                              model_reference, survey (the whole definition, JSON),
                                              parameter_names, varied_parameters, controls,
                                              n_designs, n_speeds, chunk_size, n_chunks,
                                              base_design (JSON: parameter -> value of the base
                                              design, overrides and consistent applied),
                                              base_results (JSON: its valid code, critical_speed,
                                              stable_intervals, strategy_case on this speed grid),
                                              invalid_designs (JSON: Validity name -> count; set
                                              when complete)
    /designs/<parameter>               (D,)      float64  every parameter, fixed ones included
    /designs/valid                     (D,)      int8     jaxmoto.Validity code, 0 = valid
    /designs/critical_speed/<name>     (D,)      float64  m/s, NaN = none in the speed range
                                                          Yeh & Chen: fixed, free_divergence,
                                                          free_oscillatory; Whipple: weave, capsize
    /designs/strategy_case             (D,)      int8     Yeh & Chen only; jaxmoto.StrategyCase
    /designs/stable_intervals/<ctrl>   (D, 5, 2) float64  m/s, [low, high] rows, NaN-padded
    /designs/boundaries/<ctrl>/speed   (D, 8)    float64  m/s, NaN-padded, increasing
    /designs/boundaries/<ctrl>/kind    (D, 8)    int8     1 divergence, 2 oscillatory, 0 none
    /designs/boundaries/<ctrl>/direction (D, 8)  int8     +1 destabilising with speed, -1, 0
    /designs/boundaries/<ctrl>/count   (D,)      int16    boundaries seen on the grid (> 8: truncated)
    /points/speed                      (S,)      float64  m/s
    /points/class/<ctrl>               (D, S)    int8     0 stable, 1 divergent, 2 oscillatory,
                                                          3 both, -1 invalid point
    /points/max_real/<ctrl>            (D, S)    float64  1/s, largest real part (if stored)
    /points/eigenvalues/<ctrl>         (D, S, n) complex128 1/s, sorted by decreasing real part
    /points/gains/<ctrl>/<input>/<output> (D, S) float64  steady-state gain per unit input
    /chunks/complete                   (C,)      uint8    1 once chunk k's rows are written
    /chunks/seconds                    (C,)      float64  wall time of each chunk's computation

Chunk ``k`` holds designs ``[k * chunk_size, (k + 1) * chunk_size)``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..core.protocol import LinearModel

import dataclasses

import numpy as np

from ..core.stability import MAX_BOUNDARIES, MAX_INTERVALS, BoundaryKind, StabilityClass
from ..core.validity import Validity
from ..yeh_chen.closed_forms import StrategyCase

__all__ = [
    "CLASS_CODES",
    "CLASS_UNSET",
    "DIRECTION_CODES",
    "KIND_CODES",
    "MAX_BOUNDARIES",
    "MAX_INTERVALS",
    "SCHEMA_VERSION",
    "STRATEGY_CODES",
    "VALIDITY_CODES",
    "DatasetSpec",
    "invalid_counts",
    "layout",
]


#: Version of the file layout.  2 added the root attributes ``base_design``, ``base_results`` and
#: ``invalid_designs``; 3 widened boundaries to 8 slots and stable intervals to 5 (one
#: ``MAX_BOUNDARIES`` for surveys and the single-point API).  Files of versions 1 and 2 still open.
SCHEMA_VERSION = 3


#: Fill value of class codes not yet computed.
CLASS_UNSET = -2


CLASS_CODES = {int(c): c.name.lower() for c in StabilityClass} | {CLASS_UNSET: "not computed"}


VALIDITY_CODES = {int(c): c.name.lower() for c in Validity}


STRATEGY_CODES = {int(c): (c.name if c.name in "ABC" else c.name.lower()) for c in StrategyCase}


KIND_CODES = {int(c): c.name.lower() for c in BoundaryKind}


DIRECTION_CODES = {1: "destabilising", -1: "stabilising", 0: "none"}


@dataclasses.dataclass(frozen=True)
class DatasetSpec:
    path: str
    shape: tuple[int, ...]
    dtype: str
    fill: object
    units: str
    meaning: str
    codes: dict | None = None


def layout(spec, model: LinearModel) -> list[DatasetSpec]:
    """Every dataset of a survey file, in creation order."""
    D, S = spec.n_designs, spec.speeds.count
    out = [DatasetSpec(f"designs/{i.name}", (D,), "f8", np.nan, i.unit, i.meaning) for i in model.parameter_info]
    out.append(DatasetSpec("designs/valid", (D,), "i1", -1, "1", "validity code, 0 = valid", VALIDITY_CODES))
    for name in model.critical_speed_names:
        out.append(DatasetSpec(f"designs/critical_speed/{name}", (D,), "f8", np.nan, "m/s",
                               model.critical_speed_docs[name] + "; NaN = none in the speed range"))  # fmt: skip
    if model.has_strategy:
        out.append(DatasetSpec("designs/strategy_case", (D,), "i1", -1, "1",
                               "steering strategy case of section 4.5", STRATEGY_CODES))  # fmt: skip
    for c in model.controls:
        out += [
            DatasetSpec(f"designs/stable_intervals/{c}", (D, MAX_INTERVALS, 2), "f8", np.nan, "m/s",
                        f"stable speed intervals [low, high] of {c} control, NaN-padded"),
            DatasetSpec(f"designs/boundaries/{c}/speed", (D, MAX_BOUNDARIES), "f8", np.nan, "m/s",
                        f"stability boundaries of {c} control in increasing speed, NaN-padded"),
            DatasetSpec(f"designs/boundaries/{c}/kind", (D, MAX_BOUNDARIES), "i1", 0, "1",
                        "what crosses the imaginary axis", KIND_CODES),
            DatasetSpec(f"designs/boundaries/{c}/direction", (D, MAX_BOUNDARIES), "i1", 0, "1",
                        "+1 destabilising with increasing speed, -1 stabilising", DIRECTION_CODES),
            DatasetSpec(f"designs/boundaries/{c}/count", (D,), "i2", -1, "1",
                        f"boundaries found on the speed grid (more than {MAX_BOUNDARIES}: truncated)"),
            DatasetSpec(f"points/class/{c}", (D, S), "i1", CLASS_UNSET, "1",
                        f"stability class of {c} control", CLASS_CODES),
        ]  # fmt: skip
        if spec.store.max_real or spec.store.eigenvalues:
            out.append(DatasetSpec(f"points/max_real/{c}", (D, S), "f8", np.nan, "1/s",
                                   f"largest real part of the eigenvalues of {c} control"))  # fmt: skip
        if spec.store.eigenvalues:
            n = model.n_states(c)
            out.append(DatasetSpec(f"points/eigenvalues/{c}", (D, S, n), "c16", np.nan, "1/s",
                                   f"eigenvalues of {c} control, sorted by decreasing real part"))  # fmt: skip
        if spec.store.gains:
            for inp, outputs in model.gains[c].items():
                for o in outputs:
                    units = f"{model.extras['gain_units']['outputs'][o]}/{model.extras['gain_units']['inputs'][inp]}"
                    out.append(DatasetSpec(f"points/gains/{c}/{inp}/{o}", (D, S), "f8", np.nan, units,
                                           f"steady-state {o} per unit {inp}, {c} control"))  # fmt: skip
    return out


def _fill(d: DatasetSpec):
    if d.dtype == "c16":
        return np.complex128(complex(np.nan, np.nan))
    return np.array(d.fill, dtype=d.dtype)[()]


def invalid_counts(valid: np.ndarray) -> dict[str, int]:
    """Designs that are not physical, by :class:`jaxmoto.Validity` reason (name -> count, nonzero
    counts only); ``valid`` holds the codes of computed designs."""
    codes, counts = np.unique(valid[valid != 0], return_counts=True)
    return {VALIDITY_CODES.get(int(c), str(int(c))): int(n) for c, n in zip(codes, counts, strict=True)}


def _chunk_shape(shape, itemsize, rows, target=1 << 20):
    """HDF5 chunk: whole rows beyond the first axis, a divisor of the survey chunk along it,
    about ``target`` bytes, so that each survey chunk maps onto its own HDF5 chunks."""
    per_row = itemsize * int(np.prod(shape[1:], dtype=np.int64))
    r = rows
    while r > 1 and r * per_row > target and r % 2 == 0:
        r //= 2
    return (max(1, min(r, shape[0])), *shape[1:])
