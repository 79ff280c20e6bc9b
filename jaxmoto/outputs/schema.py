"""The survey file's schema: the one owner of dataset names, code tables and limits.

Layout (``D`` designs, ``S`` speeds, ``n`` states, ``C`` chunks; every dataset carries ``units``
(UDUNITS strings), ``meaning`` and the same text as CF ``long_name``; every code dataset a ``codes``
attribute, a JSON object mapping codes to names, and CF ``flag_values``/``flag_meanings``, the
names as words: ``not computed`` -> ``not_computed``)::

    /                                  attrs: jaxmoto_version, schema_version, created (ISO 8601 UTC),
                                              finished, stage ("running" | "complete"), model,
                                              model_reference, survey (the whole definition, JSON),
                                              parameter_names, varied_parameters, controls,
                                              n_designs, n_speeds, chunk_size, n_chunks,
                                              base_design (JSON: parameter -> value of the base
                                              design, overrides and consistent applied),
                                              base_results (JSON: its valid code, critical_speed,
                                              stable_intervals, stable_width (schema >= 5),
                                              strategy_case on this speed grid),
                                              invalid_designs (JSON: Validity name -> count; set
                                              when complete); CF: Conventions ("CF-1.10"), title,
                                              source, references
    /design, /interval, /interval_end, /boundary, /mode_<ctrl>, /chunk
                                       netCDF dimensions without data (see below)
    /designs/<parameter>               (D,)      float64  every parameter, fixed ones included
    /designs/valid                     (D,)      int8     jaxmoto.Validity code, 0 = valid, -1 not computed
    /designs/critical_speed/<name>     (D,)      float64  m/s, NaN = none in the speed range
                                                          Yeh & Chen: fixed, free_divergence,
                                                          free_oscillatory; Whipple: weave, capsize
    /designs/<output>                  (D,)      int8     the model's categorical outputs (LinearModel.per_design):
                                                          Yeh & Chen: strategy_case (jaxmoto.yeh_chen.StrategyCase)
    /designs/stable_intervals/<ctrl>   (D, 5, 2) float64  m/s, [low, high] rows, NaN-padded
    /designs/stable_width/<ctrl>       (D,)      float64  m/s, width of the widest stable interval
                                                          in the speed range, 0 = none, NaN = invalid
                                                          or not computed (schema >= 5)
    /designs/gradient/<quantity>/<param> (D,)    float64  d quantity / d param, "m/s/<param units>"
                                                          ("m/s/(kg m^2)"), for each [store] gradients
                                                          quantity ("critical_speed/fixed",
                                                          "stable_width/free") and each varied
                                                          parameter; total derivative through the
                                                          consistent fields; NaN where the quantity
                                                          is NaN (if stored, schema >= 5)
    /designs/boundaries/<ctrl>/speed   (D, 8)    float64  m/s, NaN-padded, increasing
    /designs/boundaries/<ctrl>/kind    (D, 8)    int8     1 divergence, 2 oscillatory, 0 none
    /designs/boundaries/<ctrl>/direction (D, 8)  int8     +1 destabilising with speed, -1, 0
    /designs/boundaries/<ctrl>/count   (D,)      int16    boundaries found in the speed range, whatever
                                                          the grid (more than stored: truncated; schema >= 6)
    /points/speed                      (S,)      float64  m/s; the coordinate variable of dimension speed
    /points/class/<ctrl>               (D, S)    int8     0 stable, 1 divergent, 2 oscillatory,
                                                          3 both, -1 invalid point, -2 not computed
    /points/max_real/<ctrl>            (D, S)    float64  1/s, largest real part (if stored)
    /points/eigenvalues/<ctrl>         (D, S, n) complex128 1/s, sorted by decreasing real part
    /points/gains/<ctrl>/<input>/<output> (D, S) float64  steady-state gain per unit input
    /chunks/complete                   (C,)      uint8    1 once chunk k's rows are written
    /chunks/seconds                    (C,)      float64  wall time of each chunk's computation
                                                          (in one process, the chunk loop's wait
                                                          for it: the times add up to the loop's)

Optional (schema 5), written into a finished file only by ``python -m jaxmoto sensitivity``
(:func:`jaxmoto.outputs.sobol.store_sobol_indices`), one group per quantity, ``P`` varied
parameters; a second run for the same quantity replaces the group::

    /sensitivity/<quantity>/           attrs: quantity (e.g. "critical_speed/fixed"), estimator,
                                              n_base (base samples used), n_base_dropped,
                                              nan (the NaN policy), conf_level, num_resamples,
                                              seed, salib_version, created (ISO 8601 UTC)
    /sensitivity/<quantity>/parameter  (P,)      string   parameter names, the coordinate of
                                                          dimension parameter (its own scale)
    /sensitivity/<quantity>/S1         (P,)      float64  1, first-order Sobol index
    /sensitivity/<quantity>/ST         (P,)      float64  1, total-order Sobol index
    /sensitivity/<quantity>/S1_conf    (P,)      float64  1, half-width of S1's bootstrap
                                                          confidence interval (level conf_level)
    /sensitivity/<quantity>/ST_conf    (P,)      float64  1, the same for ST

netCDF-4 (schema >= 4).  The file is a netCDF-4 file: each axis of each dataset is attached to an
HDF5 dimension scale named after its dimension (:func:`dimensions`, :func:`dims_of`) --
``design`` (D), ``speed`` (S), ``interval`` (5), ``interval_end`` (2: low, high), ``boundary``
(8), ``mode_<ctrl>`` (n, if eigenvalues are stored), ``chunk`` (C).  ``speed``'s scale is
``/points/speed``; the others are netCDF's "dimension but not a variable" datasets at the root
(float32, never written, so no storage; their ``NAME`` says so), where every group sees them.
Every scale has a ``_Netcdf4Dimid``.  Complex eigenvalues are HDF5's compound ``{r, i}`` (h5py's,
which h5netcdf reads as complex128 and netCDF4-python with ``auto_complex=True``).  So
``xarray.open_datatree(path, engine="h5netcdf")`` opens the whole file lazily: a node per group,
a variable per dataset with named dimensions, ``speed`` a coordinate of ``/points``.

Chunk ``k`` holds designs ``[k * chunk_size, (k + 1) * chunk_size)``.

The optimisation file of ``python -m jaxmoto optimize`` has its own layout: :mod:`jaxmoto.outputs.optimisation_schema`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..core.protocol import LinearModel

import dataclasses
import json
import re

import numpy as np

from ..core.stability import MAX_BOUNDARIES, MAX_INTERVALS, BoundaryKind, StabilityClass
from ..core.validity import Validity

__all__ = [
    "BOUNDARY_KEYS",
    "CHUNK_CODES",
    "CLASS_CODES",
    "CLASS_UNSET",
    "DIRECTION_CODES",
    "KIND_CODES",
    "MAX_BOUNDARIES",
    "MAX_INTERVALS",
    "NETCDF_MIN_SCHEMA",
    "QUANTITY_UNITS",
    "SCHEMA_VERSION",
    "SENSITIVITY_GROUP",
    "VALIDITY_CODES",
    "DatasetSpec",
    "Dimension",
    "cf_attributes",
    "dimensions",
    "dims_of",
    "flag_meanings",
    "global_attributes",
    "gradient_datasets",
    "invalid_counts",
    "layout",
    "paths",
    "sensitivity_datasets",
    "side_datasets",
]


#: Version of the file layout.  2 added the root attributes ``base_design``, ``base_results`` and
#: ``invalid_designs``; 3 widened boundaries to 8 slots and stable intervals to 5 (one
#: ``MAX_BOUNDARIES`` for surveys and the single-point API); 4 made the file a valid netCDF-4 file
#: with CF attributes (dimension scales attached to every dataset, ``long_name`` and CF ``units``
#: on every variable, ``flag_values``/``flag_meanings`` on every code dataset, the root attributes
#: ``Conventions``, ``title``, ``source``, ``references``; gain units of compound inputs in
#: parentheses: ``rad/(N m)``), so that ``xarray.open_datatree(path, engine="h5netcdf")`` opens it.
#: The datasets, their shapes, types and values are those of version 3.  5 added
#: ``/designs/stable_width/<control>`` (every survey: the widest stable speed interval's width), the
#: optional ``/designs/gradient/<quantity>/<parameter>`` (``[store] gradients``: derivatives of
#: per-design quantities with respect to the varied parameters), the ``stable_width`` entry of the
#: root attribute ``base_results``, and the optional ``/sensitivity/<quantity>`` group (Sobol
#: indices written by ``python -m jaxmoto sensitivity``).  6: every boundary in the speed range,
#: whatever the grid (:mod:`jaxmoto.core.boundaries`), so ``/designs/boundaries/<ctrl>/count``
#: counts the boundaries found (not the grid's sign changes), and the ``valid`` code 13,
#: ``equations_undefined`` (a non-finite descriptor); the layout is version 5's.  Files of
#: versions 1-4 still open with :func:`jaxmoto.open_survey` (NumPy; without the datasets they
#: predate); the xarray view needs version 4.
SCHEMA_VERSION = 6

#: The first schema version that is a netCDF-4 file (``open_survey(path, xarray=True)``).
NETCDF_MIN_SCHEMA = 4

#: The CF conventions the file follows.
CONVENTIONS = "CF-1.10"


#: Fill value of class codes not yet computed.
CLASS_UNSET = -2


CLASS_CODES = {int(c): c.name.lower() for c in StabilityClass} | {CLASS_UNSET: "not computed"}


VALIDITY_CODES = {int(c): c.name.lower() for c in Validity}


KIND_CODES = {int(c): c.name.lower() for c in BoundaryKind}


DIRECTION_CODES = {1: "destabilising", -1: "stabilising", 0: "none"}


CHUNK_CODES = {0: "pending", 1: "complete"}


#: The group of :func:`sensitivity_datasets` (optional, schema 5).
SENSITIVITY_GROUP = "sensitivity"


class paths:  # a namespace, lower case as it reads: schema.paths.critical_speed("fixed")
    """The one owner of dataset names: every path of a survey file is built here, and the kernel's
    rows, the layout, the tallies and the readers all take them from here."""

    valid = "designs/valid"
    speed = "points/speed"
    chunk_complete = "chunks/complete"
    chunk_seconds = "chunks/seconds"

    @staticmethod
    def parameter(name: str) -> str:
        return f"designs/{name}"

    @staticmethod
    def critical_speed(name: str) -> str:
        return f"designs/critical_speed/{name}"

    @staticmethod
    def design_output(name: str) -> str:
        """A model's categorical per-design output (:class:`jaxmoto.core.extensions.DesignOutput`)."""
        return f"designs/{name}"

    @staticmethod
    def quantity(quantity: str) -> str:
        """A per-design quantity of :mod:`jaxmoto.survey.quantities` (``"critical_speed/fixed"``,
        ``"stable_width/free"``)."""
        return f"designs/{quantity}"

    @staticmethod
    def gradient(quantity: str, name: str) -> str:
        return f"designs/gradient/{quantity}/{name}"

    @staticmethod
    def stable_intervals(control: str) -> str:
        return f"designs/stable_intervals/{control}"

    @staticmethod
    def stable_width(control: str) -> str:
        return f"designs/stable_width/{control}"

    @staticmethod
    def boundaries(control: str, key: str) -> str:
        """``key``: ``speed``, ``kind``, ``direction`` or ``count``."""
        return f"designs/boundaries/{control}/{key}"

    @staticmethod
    def point_class(control: str) -> str:
        return f"points/class/{control}"

    @staticmethod
    def max_real(control: str) -> str:
        return f"points/max_real/{control}"

    @staticmethod
    def eigenvalues(control: str) -> str:
        return f"points/eigenvalues/{control}"

    @staticmethod
    def gain(control: str, inp: str, output: str) -> str:
        return f"points/gains/{control}/{inp}/{output}"


#: The per-control boundary datasets, in the order the layout creates them.
BOUNDARY_KEYS = ("speed", "kind", "direction", "count")


def flag_meanings(codes: dict) -> str:
    """CF ``flag_meanings``: the names of ``codes`` in code order, blank-separated words
    (``"not computed"`` -> ``"not_computed"``)."""
    return " ".join(re.sub(r"[^A-Za-z0-9_.+-]+", "_", str(codes[k]).strip()) for k in sorted(codes))


@dataclasses.dataclass(frozen=True)
class Dimension:
    """A netCDF dimension: an HDF5 dimension scale named after it.  ``path`` is its coordinate
    variable (``points/speed``); without one it is a netCDF "dimension but not a variable" at the
    root, ``/<name>``, which holds no data (no storage is allocated)."""

    name: str
    size: int
    meaning: str
    path: str | None = None

    @property
    def h5path(self) -> str:
        return self.path or self.name


@dataclasses.dataclass(frozen=True)
class DatasetSpec:
    path: str
    shape: tuple[int, ...]
    dtype: str
    fill: object
    units: str
    meaning: str
    codes: dict | None = None
    dims: tuple[str, ...] = ()  #: netCDF dimension names, one per axis (see :func:`dimensions`)


def _per_unit(units: str) -> str:
    """``units`` as a UDUNITS divisor: ``N m`` -> ``(N m)`` (``rad/N m`` would mean ``(rad/N) m``)."""
    return f"({units})" if " " in units.strip() else units


def layout(spec, model: LinearModel) -> list[DatasetSpec]:
    """Every dataset of a survey file written chunk by chunk, in creation order (the coordinate
    ``points/speed`` and the ``chunks/`` record are :func:`side_datasets`)."""
    D, S = spec.n_designs, spec.speeds.count
    d1, d2 = ("design",), ("design", "speed")
    out = [DatasetSpec(paths.parameter(i.name), (D,), "f8", np.nan, i.unit, i.meaning, dims=d1)
           for i in model.parameter_info]  # fmt: skip
    valid_codes = VALIDITY_CODES | {-1: "not computed"}  # -1: the fill value, rows of chunks still to come
    out.append(DatasetSpec(paths.valid, (D,), "i1", -1, "1", "validity code, 0 = valid", valid_codes, d1))
    for name in model.critical_speed_names:
        doc = model.critical_speed_docs[name] + "; NaN = none in the speed range"
        out.append(DatasetSpec(paths.critical_speed(name), (D,), "f8", np.nan, "m/s", doc, dims=d1))
    for o in model.design_outputs:  # the model's own categorical outputs, with its code tables
        out.append(DatasetSpec(paths.design_output(o.name), (D,), "i1", o.fill, "1", o.doc, dict(o.codes), d1))
    out += gradient_datasets(spec, model)
    db = ("design", "boundary")
    for c in model.controls:
        out += [
            DatasetSpec(paths.stable_intervals(c), (D, MAX_INTERVALS, 2), "f8", np.nan, "m/s",
                        f"stable speed intervals [low, high] of {c} control, NaN-padded",
                        dims=("design", "interval", "interval_end")),
            DatasetSpec(paths.stable_width(c), (D,), "f8", np.nan, QUANTITY_UNITS,
                        f"width of the widest stable speed interval of {c} control in the speed range; "
                        "0 = none, NaN = invalid design", dims=d1),
            DatasetSpec(paths.boundaries(c, "speed"), (D, MAX_BOUNDARIES), "f8", np.nan, "m/s",
                        f"stability boundaries of {c} control in increasing speed, NaN-padded", dims=db),
            DatasetSpec(paths.boundaries(c, "kind"), (D, MAX_BOUNDARIES), "i1", 0, "1",
                        "what crosses the imaginary axis", KIND_CODES, db),
            DatasetSpec(paths.boundaries(c, "direction"), (D, MAX_BOUNDARIES), "i1", 0, "1",
                        "+1 destabilising with increasing speed, -1 stabilising", DIRECTION_CODES, db),
            DatasetSpec(paths.boundaries(c, "count"), (D,), "i2", -1, "1",
                        f"boundaries found in the speed range (more than the {MAX_BOUNDARIES} stored: truncated)",
                        dims=d1),
            DatasetSpec(paths.point_class(c), (D, S), "i1", CLASS_UNSET, "1",
                        f"stability class of {c} control", CLASS_CODES, d2),
        ]  # fmt: skip
        if spec.store.max_real or spec.store.eigenvalues:
            out.append(DatasetSpec(paths.max_real(c), (D, S), "f8", np.nan, "1/s",
                                   f"largest real part of the eigenvalues of {c} control", dims=d2))  # fmt: skip
        if spec.store.eigenvalues:
            n = model.n_states(c)
            out.append(DatasetSpec(paths.eigenvalues(c), (D, S, n), "c16", np.nan, "1/s",
                                   f"eigenvalues of {c} control, sorted by decreasing real part",
                                   dims=(*d2, f"mode_{c}")))  # fmt: skip
        if spec.store.gains:
            steady = model.steady_state
            for inp, outputs in steady.gains[c].items():
                for o in outputs:
                    units = f"{steady.output_units[o]}/{_per_unit(steady.input_units[inp])}"
                    out.append(DatasetSpec(paths.gain(c, inp, o), (D, S), "f8", np.nan, units,
                                           f"steady-state {o} per unit {inp}, {c} control", dims=d2))  # fmt: skip
    return out


#: Units of every per-design quantity (critical speeds, stable widths): all are speeds.
QUANTITY_UNITS = "m/s"


def _per_parameter(units: str) -> str:
    """UDUNITS of a derivative of a quantity (m/s) per unit of a parameter with ``units``:
    ``m/s/kg``, ``m/s/(kg m^2)``, ``m/s/(N/rad)`` (a compound divisor in parentheses: ``m/s/N/rad``
    would divide by rad too); ``m/s`` for a dimensionless parameter (``"1"``)."""
    units = units.strip()
    if units == "1":
        return QUANTITY_UNITS
    return f"{QUANTITY_UNITS}/" + (f"({units})" if " " in units or "/" in units else units)


def gradient_datasets(spec, model: LinearModel) -> list[DatasetSpec]:
    """``designs/gradient/<quantity>/<parameter>`` for each ``spec.store.gradients`` quantity and
    each varied parameter (fixed parameters are not varied, so not differentiated)."""
    D = spec.n_designs
    infos = {i.name: i for i in model.parameter_info}
    total = f", total derivative through the consistent fields {', '.join(spec.consistent)}" if spec.consistent else ""
    return [DatasetSpec(paths.gradient(q, n), (D,), "f8", np.nan, _per_parameter(infos[n].unit),
                        f"derivative of {q} with respect to {n} ({infos[n].meaning}){total}; NaN where {q} is NaN",
                        dims=("design",))
            for q in spec.store.gradients for n in spec.varied]  # fmt: skip


def side_datasets(spec) -> list[DatasetSpec]:
    """The datasets besides :func:`layout`: the speed coordinate (written at creation) and the
    chunk completion record (written once per chunk, after its rows)."""
    C = spec.n_chunks
    return [
        DatasetSpec(paths.speed, (spec.speeds.count,), "f8", np.nan, "m/s", "forward speed of each point column",
                    dims=("speed",)),
        DatasetSpec(paths.chunk_complete, (C,), "u1", 0, "1", "1 once the chunk's rows are written and flushed",
                    CHUNK_CODES, ("chunk",)),
        DatasetSpec(paths.chunk_seconds, (C,), "f8", 0, "s", "wall time of the chunk's computation", dims=("chunk",)),
    ]  # fmt: skip


def dimensions(spec, model: LinearModel) -> list[Dimension]:
    """The netCDF dimensions of a survey file, in ``_Netcdf4Dimid`` order.  Each is an HDF5
    dimension scale named after it, attached to every axis it labels (netCDF-4's own layout): a
    dimension visible from a group is one in that group or above, so all but ``speed`` (whose
    coordinate variable is ``points/speed``) live at the root."""
    out = [
        Dimension("design", spec.n_designs, "design index: row of every designs/ and points/ dataset"),
        Dimension("speed", spec.speeds.count, "forward speed", "points/speed"),
        Dimension("interval", MAX_INTERVALS, "stable speed interval slot, NaN-padded"),
        Dimension("interval_end", 2, "end of a stable speed interval: 0 low, 1 high"),
        Dimension("boundary", MAX_BOUNDARIES, "stability boundary slot, in increasing speed, NaN-padded"),
    ]
    if spec.store.eigenvalues:
        out += [Dimension(f"mode_{c}", model.n_states(c), f"eigenvalue of {c} control, by decreasing real part")
                for c in model.controls]  # fmt: skip
    out.append(Dimension("chunk", spec.n_chunks, "survey chunk (rows [k * chunk_size, (k + 1) * chunk_size))"))
    return out


def dims_of(path: str, ndim: int) -> tuple[str, ...]:
    """The netCDF dimension names of dataset ``path`` (with ``ndim`` axes) -- those
    :func:`layout` and :func:`side_datasets` give it, for files of any schema version."""
    parts = path.strip("/").split("/")
    if parts[0] == SENSITIVITY_GROUP:
        return ("parameter",)
    if parts[0] == "chunks":
        return ("chunk",)
    if path.strip("/") == "points/speed":
        return ("speed",)
    if parts[0] == "points":
        return ("design", "speed", f"mode_{parts[-1]}")[:ndim]
    if parts[1:2] == ["stable_intervals"]:
        return ("design", "interval", "interval_end")
    return ("design", "boundary")[:ndim]


def cf_attributes(d: DatasetSpec) -> dict:
    """A dataset's attributes: ``units`` and ``meaning`` (jaxmoto's contract), CF ``long_name``,
    and for a code dataset ``codes`` (JSON: code -> name) with CF ``flag_values``/``flag_meanings``."""
    out = {"units": d.units, "long_name": d.meaning, "meaning": d.meaning}
    if d.codes is not None:
        out["codes"] = json.dumps({str(k): v for k, v in d.codes.items()})
        out["flag_values"] = np.array(sorted(d.codes), dtype=d.dtype)
        out["flag_meanings"] = flag_meanings(d.codes)
    return out


def global_attributes(spec, model: LinearModel) -> dict:
    """CF root attributes (besides jaxmoto's own)."""
    from .. import __version__

    return {
        "Conventions": CONVENTIONS,
        "title": f"jaxmoto survey {spec.name!r}: stability of {spec.n_designs} designs of the {model.name} "
        f"model at {spec.speeds.count} speeds",
        "source": f"jaxmoto {__version__} (linear {model.name} model)",
        "references": model.reference,
    }


def sensitivity_datasets(quantity: str, n_parameters: int) -> list[DatasetSpec]:
    """The datasets of ``/sensitivity/<quantity>/`` (Sobol indices of one per-design quantity over
    ``n_parameters`` varied parameters); ``parameter`` is the coordinate of dimension ``parameter``."""
    g, P, d = f"{SENSITIVITY_GROUP}/{quantity}", (n_parameters,), ("parameter",)
    what = {"S1": f"first-order Sobol index of {quantity}: share of its variance due to the parameter alone",
            "ST": f"total-order Sobol index of {quantity}: share of its variance involving the parameter",
            "S1_conf": "half-width of the bootstrap confidence interval of S1 (level: group attribute conf_level)",
            "ST_conf": "half-width of the bootstrap confidence interval of ST (level: group attribute conf_level)",
            }  # fmt: skip
    return [DatasetSpec(f"{g}/parameter", P, "str", "", "1", "varied parameter", dims=d)] + [
        DatasetSpec(f"{g}/{k}", P, "f8", np.nan, "1", v, dims=d) for k, v in what.items()
    ]


def _fill(d: DatasetSpec):
    if d.dtype == "c16":
        return np.complex128(complex(np.nan, np.nan))
    return np.array(d.fill, dtype=d.dtype)[()]


def invalid_counts(valid: np.ndarray) -> dict[str, int]:
    """Designs that are not physical, by :class:`jaxmoto.Validity` reason (name -> count, nonzero
    counts only); ``valid`` holds the codes of computed designs."""
    codes, counts = np.unique(valid[valid != 0], return_counts=True)
    return {VALIDITY_CODES.get(int(c), str(int(c))): int(n) for c, n in zip(codes, counts, strict=True)}


def _chunk_shape(shape, itemsize, rows, target=1 << 26):
    """HDF5 chunk of a finished file: whole rows beyond the first axis and, along it, the survey
    chunk (``rows``), halved while over ``target`` bytes (64 MiB), so that each survey chunk maps
    onto its own HDF5 chunks -- one, unless it is that large."""
    per_row = itemsize * int(np.prod(shape[1:], dtype=np.int64))
    r = rows
    while r > 1 and r * per_row > target and r % 2 == 0:
        r //= 2
    return (max(1, min(r, shape[0])), *shape[1:])
