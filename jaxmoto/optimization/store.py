"""The optimisation file: an :class:`~jaxmoto.optimization.result.OptimizeResult` in HDF5, and back.

The layout (dataset names, types, units) is :mod:`jaxmoto.outputs.optimisation_schema`
(:func:`~jaxmoto.outputs.optimisation_schema.optimisation_layout`), with its own ``schema_version``.
The file is written to ``<path>.creating``, flushed, closed and renamed over ``path``, so a reader
never sees half a file.
"""

from __future__ import annotations

import datetime
import json
import os
from pathlib import Path
from typing import TYPE_CHECKING

import h5py
import numpy as np

from ..outputs.optimisation_schema import OPTIMISATION_KIND, OPTIMISATION_SCHEMA_VERSION, optimisation_layout
from ..outputs.sinks import Sink

if TYPE_CHECKING:
    from .result import OptimizeResult

__all__ = ["OptimisationFile", "is_optimisation_file", "read_result", "summarise_result", "write_result"]


class OptimisationFile(Sink):
    """The optimiser's HDF5 sink (:mod:`jaxmoto.outputs.sinks`): :func:`jaxmoto.optimize` hands
    it the run, and it writes the result to ``path`` at ``finish`` (:func:`write_result`).

    Parameters
    ----------
    path : str or Path
        The optimisation file.
    overwrite : bool
        Replace an existing file; without it, one is refused at ``start``, before anything is computed.
    """

    def __init__(self, path, *, overwrite: bool = False):
        self.path, self.overwrite = Path(path), overwrite

    def start(self, spec, out=None) -> None:
        """Refuse a path that cannot be written: a folder, or an existing file without ``overwrite``.

        Parameters
        ----------
        spec : jaxmoto.SurveySpec
            The optimisation's definition (unused).
        out : Path, optional
            The run's output (unused: :attr:`path` is where this sink writes).
        """
        del spec, out
        if self.path.is_dir():
            raise ValueError(f"{self.path} is a directory; --out takes the path of the optimisation file")
        if self.path.exists() and not self.overwrite:
            raise FileExistsError(f"{self.path} exists: pass --overwrite or another --out (optimize: "
                                  "overwrite=True or another out)")  # fmt: skip

    def finish(self, result: OptimizeResult) -> None:
        """Write ``result`` (:func:`write_result`).

        Parameters
        ----------
        result : OptimizeResult
            What the optimisation found.
        """
        write_result(result, self.path)


def _column(result: OptimizeResult, path: str) -> np.ndarray:
    top = result.top
    head, _, rest = path.partition("/")
    if head == "history":
        return np.asarray(result.history[rest])
    if head == "starts":
        return np.asarray(result.starts[rest])
    route, _, q = rest.partition("/")
    if route in ("kernel", "independent"):
        return np.array([getattr(d, "quantities" if route == "kernel" else "independent").get(q, np.nan)
                         for d in top], dtype=np.float64)  # fmt: skip
    if rest in ("feasible", "verified"):
        return np.array([getattr(d, rest) for d in top], dtype=np.uint8)
    if rest == "note":
        return np.array([d.note for d in top], dtype=object)
    return np.array([d.values[rest] for d in top], dtype=np.float64)


def write_result(result: OptimizeResult, path) -> Path:
    """Write ``result`` to ``path`` (HDF5; the optimisation file of :mod:`jaxmoto.outputs.schema`)."""
    from .. import __version__

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    spec, obj = result.spec, result.objective
    quantities = list(result.top[0].quantities)
    tmp = path.with_name(path.name + ".creating")
    with h5py.File(tmp, "w") as f:
        attrs = {
            "jaxmoto_version": __version__, "file_kind": OPTIMISATION_KIND,
            "schema_version": OPTIMISATION_SCHEMA_VERSION,
            "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "model": spec.model_info.name, "survey": spec.to_json(), "objective": obj.describe(),
            "quantity": obj.quantity, "mode": obj.mode, "target": np.nan if obj.target is None else obj.target,
            "varied_parameters": json.dumps(list(spec.varied)), "best": json.dumps(result.best),
            "value": result.value, "independent_value": result.independent_value, "tolerance": result.tolerance,
            "n_sampled": result.n_sampled, "n_sampled_feasible": result.n_sampled_feasible,
            "seconds": json.dumps({k: round(v, 3) for k, v in result.seconds.items()}),
        }  # fmt: skip
        if result.bounded_by:  # the optimum sits at an end of the speed range: the reader must know
            attrs["bounded_by"] = result.bounded_by
        f.attrs.update(attrs)
        n_evals, n_runs = len(result.history["value"]), len(next(iter(result.starts.values())))
        layout = optimisation_layout(spec.model_info, spec.varied, obj.quantity, quantities, n_evals, n_runs,
                                     len(result.top))  # fmt: skip
        for d in layout:
            data = _column(result, d.path)
            dtype = h5py.string_dtype() if d.dtype == "str" else d.dtype
            ds = f.create_dataset(d.path, data=data.astype(dtype) if d.dtype != "str" else data, dtype=dtype)
            ds.attrs.update({"units": d.units, "meaning": d.meaning, "long_name": d.meaning})
        f.flush()
    os.replace(tmp, path)
    return path


def read_result(path) -> dict:
    """An optimisation file as ``{"attrs": {...}, "<dataset path>": array, ...}`` (NumPy; strings decoded)."""
    out = {}
    with h5py.File(path, "r") as f:
        if f.attrs.get("file_kind") != OPTIMISATION_KIND:
            raise ValueError(f"{path} is not a jaxmoto optimisation file (no file_kind = {OPTIMISATION_KIND!r})")
        out["attrs"] = {k: (v.item() if isinstance(v, np.generic) else v) for k, v in f.attrs.items()}

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                out[name] = obj.asstr()[()] if h5py.check_string_dtype(obj.dtype) else obj[()]

        f.visititems(visit)
    return out


def is_optimisation_file(path) -> bool:
    """Whether ``path`` is an optimisation file (False for anything else, readable or not)."""
    try:
        with h5py.File(path, "r") as f:
            return f.attrs.get("file_kind") == OPTIMISATION_KIND
    except OSError:
        return False


def summarise_result(path) -> dict:
    """What ``python -m jaxmoto inspect`` reports of an optimisation file: its objective, the best
    value by both routes, the best design's varied parameters and the sampling counts."""
    with h5py.File(path, "r") as f:
        a = dict(f.attrs)
    survey = json.loads(a["survey"])
    out = {
        "file": str(path), "kind": "optimisation", "bytes": os.path.getsize(path), "survey": survey["name"],
        "model": str(a["model"]), "objective": str(a["objective"]), "quantity": str(a["quantity"]),
        "value": float(a["value"]), "independent_value": float(a["independent_value"]),
        "tolerance": float(a["tolerance"]), "best": json.loads(a["best"]), "n_sampled": int(a["n_sampled"]),
        "n_sampled_feasible": int(a["n_sampled_feasible"]),
        "speed_range": [float(survey["speeds"]["start"]), float(survey["speeds"]["stop"])],
    }  # fmt: skip
    if "bounded_by" in a:  # an optimum at the end of the speed range (optimization.run: bounded_by)
        out["bounded_by"] = str(a["bounded_by"])
    return out
