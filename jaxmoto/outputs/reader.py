"""Reading survey files back: NumPy arrays (:func:`open_survey`) or plain h5py."""

from __future__ import annotations

import contextlib
import dataclasses
import json
from pathlib import Path

import h5py
import numpy as np

from .schema import SCHEMA_VERSION

__all__ = ["NotASurveyFile", "SurveyResult", "file_stage", "open_survey"]


def file_stage(path) -> str | None:
    """The ``stage`` attribute of a survey file (``"running"`` or ``"complete"``), ``None`` if it
    does not exist or is not a survey file (the writer then gives the precise error)."""
    try:
        with _open_survey_file(Path(path)) as f:
            return str(f.attrs["stage"])
    except (OSError, ValueError):
        return None


class NotASurveyFile(ValueError):
    """A file that is not a (readable) jaxmoto survey file."""


@contextlib.contextmanager
def _open_survey_file(path: Path):
    """``h5py.File(path, "r")`` with one-line errors for a missing, non-HDF5 or foreign file."""
    if not path.exists():
        raise FileNotFoundError(f"no such file: {path}")
    if not h5py.is_hdf5(path):
        raise NotASurveyFile(f"{path} is not an HDF5 file")
    with h5py.File(path, "r") as f:
        missing = [k for k in ("schema_version", "survey", "stage") if k not in f.attrs]
        missing += [g for g in ("designs", "points", "chunks/complete") if g not in f]
        if missing:
            raise NotASurveyFile(f"{path} is an HDF5 file but not a jaxmoto survey (no {missing[0]!r})")
        if int(f.attrs["schema_version"]) > SCHEMA_VERSION:
            from .. import __version__

            raise NotASurveyFile(f"{path} has schema version {int(f.attrs['schema_version'])}; jaxmoto "
                                 f"{__version__} reads up to {SCHEMA_VERSION}: upgrade jaxmoto")  # fmt: skip
        yield f


@dataclasses.dataclass
class SurveyResult:
    """A survey file read back into NumPy arrays (see :func:`open_survey`)."""

    path: Path
    attrs: dict
    designs: dict  #: parameter -> (D,), plus "valid", "critical_speed" {...}, "strategy_case", ...
    points: dict  #: "speed" (S,), "class" {control: (D, S)}, "max_real", "eigenvalues", "gains"
    complete: np.ndarray  #: (C,) bool, chunk completion record

    @property
    def survey(self) -> dict:
        """The survey definition the file was written from."""
        return json.loads(self.attrs["survey"])

    def to_xarray(self):
        """The per-point and per-design arrays as an :class:`xarray.Dataset` (needs xarray)."""
        try:
            import xarray as xr
        except ImportError as exc:
            raise ImportError("SurveyResult.to_xarray needs xarray: pip install xarray") from exc
        speed = self.points["speed"]
        data = {}
        for name in self.attrs["parameter_names"]:
            data[name] = ("design", self.designs[name])
        data["valid"] = ("design", self.designs["valid"])
        for k, v in self.designs.get("critical_speed", {}).items():
            data[f"critical_speed_{k}"] = ("design", v)
        if "strategy_case" in self.designs:
            data["strategy_case"] = ("design", self.designs["strategy_case"])
        for group in ("class", "max_real"):
            for c, v in self.points.get(group, {}).items():
                data[f"{group}_{c}"] = (("design", "speed"), v)
        for c, v in self.points.get("eigenvalues", {}).items():
            data[f"eigenvalues_{c}"] = (("design", "speed", f"mode_{c}"), v)
        ds = xr.Dataset(data, coords={"speed": speed, "design": np.arange(len(self.designs["valid"]))})
        ds.attrs.update({k: v for k, v in self.attrs.items() if isinstance(v, (str, int, float))})
        return ds


def _read_group(g) -> dict:
    out = {}
    for k, v in g.items():
        out[k] = _read_group(v) if isinstance(v, h5py.Group) else v[()]
    return out


def open_survey(path, *, xarray: bool = False):
    """Read a survey file into NumPy arrays.

    Parameters
    ----------
    path : str or Path
        An HDF5 file written by ``python -m jaxmoto survey``.
    xarray : bool
        Return an :class:`xarray.Dataset` instead (requires xarray).

    Returns
    -------
    SurveyResult (or xarray.Dataset).  Plain h5py reads the same file; see the layout in
    :mod:`jaxmoto.outputs.hdf5`.  Rows of chunks not marked complete hold fill values.
    """
    path = Path(path)
    with _open_survey_file(path) as f:
        attrs = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in f.attrs.items()}
        attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in attrs.items()}
        res = SurveyResult(path, attrs, _read_group(f["designs"]), _read_group(f["points"]),
                           f["chunks/complete"][:].astype(bool))  # fmt: skip
    return res.to_xarray() if xarray else res
