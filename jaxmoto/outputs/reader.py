"""Reading survey files back: NumPy arrays (:func:`open_survey`), a lazy :class:`xarray.DataTree`
(``open_survey(path, xarray=True)``: the file is netCDF-4), or plain h5py."""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import json
from pathlib import Path

import h5py
import numpy as np

from .schema import OLDEST_READABLE_SCHEMA, SCHEMA_VERSION, dims_of, paths

__all__ = ["NotASurveyFile", "SurveyResult", "file_stage", "open_survey"]

#: HDF5 attributes that carry the netCDF-4 dimension-scale bookkeeping, not a variable's metadata.
_SCALE_ATTRS = frozenset({"DIMENSION_LIST", "REFERENCE_LIST", "CLASS", "NAME", "_Netcdf4Dimid", "_Netcdf4Coordinates"})


def file_stage(path) -> str | None:
    """The ``stage`` attribute of a survey file (``"running"`` or ``"complete"``), ``None`` if it
    does not exist or is not a survey file (the writer then gives the precise error)."""
    try:
        with _open_survey_file(Path(path)) as f:
            return str(f.attrs["stage"])
    except (OSError, ValueError):
        return None


class NotASurveyFile(ValueError):
    """A file that is not a (readable) jaxmoto survey file, or one of a schema version not read."""


@contextlib.contextmanager
def _open_survey_file(path: Path):
    """``h5py.File(path, "r")`` with one-line errors for a missing, non-HDF5 or foreign file."""
    if not path.exists():  # errno and filename set: the CLI's one line names the file
        raise FileNotFoundError(errno.ENOENT, "no such file", str(path))
    if not h5py.is_hdf5(path):
        raise NotASurveyFile(f"{path} is not an HDF5 file")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:  # HDF5's own text ("truncated file: eof = ...") names no file
        what = "truncated (cut short, e.g. by an interrupted copy)" if "truncated" in str(exc) else "damaged"
        raise NotASurveyFile(f"{path} is {what}: HDF5 cannot open it") from None
    with f:
        missing = [k for k in ("schema_version", "survey", "stage") if k not in f.attrs]
        missing += [g for g in ("designs", "points", paths.chunk_complete) if g not in f]
        if missing:
            raise NotASurveyFile(f"{path} is an HDF5 file but not a jaxmoto survey (no {missing[0]!r})")
        version = int(f.attrs["schema_version"])
        if not OLDEST_READABLE_SCHEMA <= version <= SCHEMA_VERSION:
            from .. import __version__

            what = "upgrade jaxmoto" if version > SCHEMA_VERSION else "run the survey again with this jaxmoto"
            raise NotASurveyFile(f"{path} has schema version {version}; jaxmoto {__version__} reads schema "
                                 f"{OLDEST_READABLE_SCHEMA} to {SCHEMA_VERSION}: {what}")  # fmt: skip
        yield f


@dataclasses.dataclass
class SurveyResult:
    """A survey file read back into NumPy arrays (see :func:`open_survey`)."""

    path: Path
    attrs: dict
    designs: dict  #: parameter -> (D,), plus "valid", "critical_speed" {...}, "strategy_case", ...
    points: dict  #: "speed" (S,), "class" {control: (D, S)}, "max_real", "eigenvalues", "gains"
    complete: np.ndarray  #: (C,) bool, chunk completion record
    variable_attrs: dict = dataclasses.field(default_factory=dict)  #: dataset path -> its attributes

    @property
    def survey(self) -> dict:
        """The survey definition the file was written from."""
        return json.loads(self.attrs["survey"])

    def to_xarray(self):
        """These arrays as an in-memory :class:`xarray.DataTree` laid out as the file: a node per
        group (``designs``, ``designs/critical_speed``, ``points/class``, ...), a variable per
        dataset with the file's named dimensions (``design``, ``speed``, ``boundary``,
        ``interval``, ``interval_end``, ``mode_<control>``, ``chunk``) and attributes, ``speed`` a
        coordinate of ``points``; the chunk record is ``chunks/complete``.  The same tree as
        ``open_survey(path, xarray=True)``, which reads the file lazily instead."""
        xr = _import_xarray()
        nodes: dict[str, dict] = {}

        def add(prefix, group):
            for k, v in group.items():
                path = f"{prefix}/{k}"
                if isinstance(v, dict):
                    add(path, v)
                    continue
                attrs = self.variable_attrs.get(path, {})
                nodes.setdefault(prefix, {})[k] = xr.Variable(dims_of(path, np.ndim(v)), v, attrs)

        add("designs", self.designs)
        add("points", self.points)
        nodes["chunks"] = {"complete": xr.Variable(("chunk",), self.complete.astype(np.uint8),
                                                   self.variable_attrs.get(paths.chunk_complete, {}))}  # fmt: skip
        speed = nodes["points"].pop("speed")
        tree = {"/": xr.Dataset(attrs=self.attrs)}
        for path, variables in nodes.items():
            coords = {"speed": speed} if path == "points" else None
            tree[path] = xr.Dataset(variables, coords=coords)
        return xr.DataTree.from_dict(tree)


def _import_xarray():
    try:
        import xarray
    except ImportError as exc:  # the xarray extra
        raise ImportError("the xarray view of a survey needs xarray and h5netcdf: "
                          "pip install 'jaxmoto[xarray]'") from exc  # fmt: skip
    return xarray


def _read_group(g, attrs: dict) -> dict:
    """``g``'s datasets as NumPy arrays (nested dicts per group); their attributes into ``attrs``."""
    out = {}
    for k, v in g.items():
        if isinstance(v, h5py.Group):
            out[k] = _read_group(v, attrs)
            continue
        out[k] = v[()]
        attrs[v.name.lstrip("/")] = {a: _attr(x) for a, x in v.attrs.items() if a not in _SCALE_ATTRS}
    return out


def _attr(v):
    return v.decode() if isinstance(v, bytes) else v


def open_survey(path, *, xarray: bool = False):
    """Read a survey file into NumPy arrays, or open it as a lazy :class:`xarray.DataTree`.

    Parameters
    ----------
    path : str or Path
        An HDF5 file written by ``python -m jaxmoto survey``.
    xarray : bool
        Return ``xarray.open_datatree(path, engine="h5netcdf")`` instead: every array, lazily
        (nothing is read until used), with named dimensions and its attributes; the file stays
        open until the tree is closed (``with open_survey(p, xarray=True) as tree: ...``).

    Returns
    -------
    SurveyResult (or xarray.DataTree).  Plain h5py, h5netcdf or netCDF4 read the same file; see
    the layout in :mod:`jaxmoto.outputs.schema`.  Rows of chunks not marked complete hold fill values.

    Raises
    ------
    NotASurveyFile
        Not an HDF5 file, truncated or damaged, not a survey file, or of a schema version other
        than :data:`~jaxmoto.outputs.schema.OLDEST_READABLE_SCHEMA` to ``SCHEMA_VERSION`` (the
        message names both).
    """
    path = Path(path)
    with _open_survey_file(path) as f:
        attrs = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in f.attrs.items()}
        attrs = {k: _attr(v) for k, v in attrs.items()}
        if not xarray:
            var_attrs: dict = {}
            designs, points = _read_group(f["designs"], var_attrs), _read_group(f["points"], var_attrs)
            var_attrs[paths.chunk_complete] = {a: _attr(x) for a, x in f[paths.chunk_complete].attrs.items()
                                            if a not in _SCALE_ATTRS}  # fmt: skip
            res = SurveyResult(path, attrs, designs, points, f[paths.chunk_complete][:].astype(bool), var_attrs)
    if xarray:
        return _import_xarray().open_datatree(path, engine="h5netcdf")
    return res
