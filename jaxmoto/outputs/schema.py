"""The survey file's schema: the one owner of dataset names (:class:`paths`), their shapes,
types, units and meanings (:func:`layout`), code tables and limits.

The layout these functions declare is documented in ``docs/file-format.md``, whose tables are
generated from them (:mod:`jaxmoto.outputs.layout_doc`; ``python -m jaxmoto.outputs.layout_doc
--check`` compares, and a test keeps them equal), together with the file's netCDF-4/CF conventions,
its crash safety and the history of :data:`SCHEMA_VERSION`.  Chunk ``k`` holds designs
``[k * chunk_size, (k + 1) * chunk_size)``.  The optimisation file has its own layout:
:mod:`jaxmoto.outputs.optimisation_schema`.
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
    "OLDEST_READABLE_SCHEMA",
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


#: Version of the file layout; each version's changes: ``docs/file-format.md`` (Schema versions).
SCHEMA_VERSION = 6

#: The oldest schema version :func:`jaxmoto.open_survey` reads: version 5's layout is this one's.
#: Older files are refused with their version named (nothing before 5 was released).
OLDEST_READABLE_SCHEMA = 5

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
