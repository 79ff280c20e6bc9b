"""Writing survey files: one HDF5 file per survey, chunk by chunk (layout: :mod:`jaxmoto.outputs.schema`).

Crash safety.  The file is created under a temporary name and renamed once its layout exists.
While a survey runs (``stage = "running"``) every dataset is contiguous with all
its space allocated when the file is created, so writing a chunk changes raw data only -- no
HDF5 metadata -- and the file is flushed after each chunk's data and again after its
completion flag.  A SIGKILL at any moment therefore leaves a file that opens, in which every
chunk marked complete is intact (rows of incomplete chunks hold fill values: NaN, or -2 for
class codes).  When the last chunk is done the file is rewritten chunked and gzip-compressed
(HDF5 chunks aligned with survey chunks) to a temporary file that atomically replaces it
(``stage = "complete"``).  A second writer on the same file gets a clear error (an exclusive
:class:`filelock.FileLock` on ``<file>.lock`` -- ``flock`` on Unix -- released by the OS if the
writer dies).

netCDF-4.  Both the staged and the finished file are netCDF-4 files (schema 4): every
:func:`~jaxmoto.outputs.schema.dimensions` entry is an HDF5 dimension scale named after it, with a
``_Netcdf4Dimid``, attached to the axes it labels when the dataset is created -- so writing chunks
still changes no metadata.  The finished file is rebuilt from the schema, scales first, and its
datasets are attached to its own scales (references in ``DIMENSION_LIST`` point into the file
that holds them, so they are never copied from the staged file).

A write that fails (a full disk, a quota, an I/O error) is kept from HDF5 by :class:`_GuardedFile`
(see :mod:`jaxmoto.outputs.space`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..core.protocol import LinearModel

import contextlib
import datetime as _dt
import errno
import json
import os
from pathlib import Path

import filelock
import h5py
import numpy as np
from h5py import h5d, h5p

from .schema import (
    SCHEMA_VERSION,
    DatasetSpec,
    _chunk_shape,
    _fill,
    cf_attributes,
    dimensions,
    global_attributes,
    invalid_counts,
    layout,
    side_datasets,
)
from .space import SurveyWriteError

__all__ = ["SurveyFileLocked", "SurveyWriter", "writer_lock"]


class SurveyFileLocked(RuntimeError):
    """Another process is writing this survey file."""


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def _set_meta(ds, d: DatasetSpec):
    for k, v in cf_attributes(d).items():
        ds.attrs[k] = v


#: The ``NAME`` of a netCDF-4 dimension scale that is not also a variable (netCDF-C's and
#: h5netcdf's marker; the size follows, ``%10d``).
NOT_A_VARIABLE = "This is a netCDF dimension but not a netCDF variable."


def _alloc_early():
    dcpl = h5p.create(h5p.DATASET_CREATE)
    dcpl.set_alloc_time(h5d.ALLOC_TIME_EARLY)  # no metadata changes while writing
    return dcpl


def _write_layout(f, io: _GuardedFile, spec, model: LinearModel, datasets: list[DatasetSpec], src=None):
    """Create every dimension scale and dataset of a survey file in ``f``, each with its
    attributes and its axes attached to the scales of ``f``.  ``src`` None: the staged layout
    (contiguous, all space allocated now, fill values); else the finished copy of the staged
    file ``src``: chunked, gzip-compressed, the data copied survey chunk by survey chunk."""
    scales = {}
    side = {d.path: d for d in side_datasets(spec)}
    for dimid, dim in enumerate(dimensions(spec, model)):
        if dim.path is None:  # no data, so no storage: h5netcdf's and netCDF-C's own layout
            scale = f.create_dataset(dim.name, shape=(dim.size,), dtype=">f4")
            scale.make_scale(f"{NOT_A_VARIABLE}{dim.size:10d}")
        else:  # a coordinate variable: points/speed
            d = side[dim.path]
            data = spec.speed_grid() if src is None else src[d.path][()]
            scale = f.create_dataset(d.path, data=np.asarray(data, dtype=d.dtype))
            _set_meta(scale, d)
            scale.make_scale(dim.name)
        scale.attrs["_Netcdf4Dimid"] = np.int32(dimid)
        scales[dim.name] = scale
        io.check()

    def attach(ds, d: DatasetSpec):
        _set_meta(ds, d)
        for axis, name in enumerate(d.dims):
            ds.dims[axis].attach_scale(scales[name])
        io.check()  # the disk is full: stop allocating

    for d in side.values():
        if d.path not in f:  # the chunk record: small, contiguous
            if src is None:
                ds = f.create_dataset(d.path, shape=d.shape, dtype=d.dtype, fillvalue=_fill(d), dcpl=_alloc_early())
            else:
                ds = f.create_dataset(d.path, data=src[d.path][()].astype(d.dtype), fillvalue=_fill(d))
            attach(ds, d)
    rows = spec.chunk
    for d in datasets:
        if src is None:
            ds = f.create_dataset(d.path, shape=d.shape, dtype=d.dtype, fillvalue=_fill(d), dcpl=_alloc_early())
        else:
            ds = f.create_dataset(d.path, shape=d.shape, dtype=d.dtype, fillvalue=_fill(d),
                                  chunks=_chunk_shape(d.shape, np.dtype(d.dtype).itemsize, rows),
                                  compression="gzip", compression_opts=4, shuffle=True)  # fmt: skip
            s = src[d.path]
            for lo in range(0, d.shape[0], rows):
                ds[lo : lo + rows] = s[lo : lo + rows]
                io.check()
        attach(ds, d)


@contextlib.contextmanager
def writer_lock(path: Path):
    """Exclusive lock on ``<path>.lock`` for the lifetime of a writer; clear error if taken.

    A :class:`filelock.FileLock` (``flock`` on Unix, released by the OS when the holder dies);
    the holder writes its pid into the lock file so that the error can name it."""
    lock_path = Path(str(path) + ".lock")
    lock_path.parent.mkdir(parents=True, exist_ok=True)  # the lock is taken before the file exists
    lock = filelock.FileLock(lock_path, timeout=0)
    try:
        lock.acquire()
    except filelock.Timeout:
        raise SurveyFileLocked(
            f"{path} is being written by another process ({_lock_holder(lock_path) or 'pid unknown'}); "
            "two writers on one survey file would corrupt it"
        ) from None
    try:
        with contextlib.suppress(OSError):  # the pid is for the message only
            lock_path.write_text(f"pid {os.getpid()}")
        yield
    finally:
        lock.release()


def _lock_holder(lock_path: Path) -> str:
    try:
        return lock_path.read_text(errors="replace")[:64].strip()
    except OSError:
        return ""


#: The one place survey files are written (through :class:`_GuardedFile`); tests replace it to
#: inject a full disk.
_pwrite = os.pwrite


class _GuardedFile:
    """A file for h5py's ``fileobj`` driver whose writes never fail towards HDF5.

    After a failed write HDF5's state is broken: closing the file fails as well, its ids stay
    open and the interpreter dies at exit (a segmentation fault after screens of "Exception
    ignored" tracebacks, seen on a full disk).  So the first OSError is kept in ``error`` and
    later writes are dropped; the writer calls :meth:`check` after each step and closes the
    HDF5 file normally.  Reads and writes are unbuffered ``pread``/``pwrite`` calls, as HDF5's
    own POSIX driver makes them, so the crash-safety argument of the module docstring holds.
    """

    def __init__(self, path, mode: str):
        self.path = Path(path)
        self.fd = os.open(path, {"r+": os.O_RDWR, "w": os.O_RDWR | os.O_CREAT | os.O_TRUNC}[mode], 0o644)
        self.pos = 0
        self.error: OSError | None = None

    def _keep(self, exc: OSError):
        if self.error is None:
            self.error = exc

    def seek(self, pos, whence=os.SEEK_SET):
        base = {os.SEEK_SET: 0, os.SEEK_CUR: self.pos, os.SEEK_END: os.fstat(self.fd).st_size}[whence]
        self.pos = base + pos
        return self.pos

    def tell(self):
        return self.pos

    def read(self, size=-1):
        if size is None or size < 0:
            size = max(0, os.fstat(self.fd).st_size - self.pos)
        b = os.pread(self.fd, size, self.pos)
        self.pos += len(b)
        return b

    def readinto(self, buf):
        n = os.preadv(self.fd, [buf], self.pos)
        self.pos += n
        return n

    def write(self, buf):
        mv = memoryview(buf).cast("B")
        n, off = mv.nbytes, self.pos
        self.pos += n
        if self.error is None:
            try:
                while mv:  # pwrite may write less than asked (a filesystem filling up)
                    k = _pwrite(self.fd, mv, off)
                    if k <= 0:
                        raise OSError(errno.EIO, "write made no progress")
                    mv, off = mv[k:], off + k
            except OSError as exc:
                self._keep(exc)
        return n

    def truncate(self, size=None):
        if self.error is None:
            try:
                os.ftruncate(self.fd, self.pos if size is None else size)
            except OSError as exc:
                self._keep(exc)
        return size

    def flush(self):
        pass  # every write is already a system call; durability is sync()'s job

    def sync(self):
        """fsync: a filesystem that reports a full disk only then (NFS) reports it here."""
        if self.error is None and self.fd >= 0:
            try:
                os.fsync(self.fd)
            except OSError as exc:
                if exc.errno != errno.EINVAL:  # a file that cannot be synced, not a failed write
                    self._keep(exc)

    def close(self):
        """Close the descriptor (idempotent, never raises: a failure is kept in ``error``)."""
        if self.fd >= 0:
            fd, self.fd = self.fd, -1
            try:
                os.close(fd)
            except OSError as exc:
                self._keep(exc)

    def check(self):
        """Raise the kept error, if a write failed."""
        if self.error is not None:
            raise self.error


def _cause(exc: BaseException, io: _GuardedFile | None) -> OSError | None:
    """The operating system's error behind a failed write step (None: not an I/O failure)."""
    if io is not None and io.error is not None:
        return io.error  # whatever HDF5 raised after dropped writes is a consequence of it
    return exc if isinstance(exc, OSError) and exc.errno is not None else None


def _discard(path: Path):
    with contextlib.suppress(OSError):  # best effort: the error being reported matters more
        path.unlink()


class SurveyWriter:
    """Creates or reopens a survey file and writes chunks into it (see the module docstring)."""

    def __init__(self, path, spec, model: LinearModel, *, resume: bool, overwrite: bool = False, base_results=None):
        """``base_results``: a callable returning the base design's results
        (:func:`jaxmoto.survey.base_design_results`), called only when the file is created."""
        from .. import __version__

        self.path = Path(path)
        self.spec, self.model = spec, model
        self.datasets = layout(spec, model)
        self.attrs = {
            "jaxmoto_version": __version__,
            "schema_version": SCHEMA_VERSION,
            "model": model.name,
            "model_reference": model.reference,
            "survey": spec.to_json(),
            "parameter_names": list(model.parameter_names),
            "varied_parameters": list(spec.varied),
            "controls": list(model.controls),
            "n_designs": spec.n_designs,
            "n_speeds": spec.speeds.count,
            "chunk_size": spec.chunk,
            "n_chunks": spec.n_chunks,
            **global_attributes(spec, model),
        }
        self.base_results = base_results
        self.already_complete = False
        if self.path.exists() and not resume and not overwrite:
            raise FileExistsError(
                f"{self.path} exists; pass --resume to continue it, --overwrite to replace it, "
                "or choose another --out (run_survey: resume=True, overwrite=True or another path)"
            )
        if self.path.exists() and resume:
            self._reopen()
        else:
            self._create()

    # -- creation and resume -----------------------------------------------------------
    def _create(self):
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(str(self.path) + ".creating")
        base = dict(self.base_results()) if self.base_results is not None else None  # before any file exists
        io = None
        try:
            io = _GuardedFile(tmp, "w")
            with h5py.File(io, "w") as f:
                for k, v in self.attrs.items():
                    f.attrs[k] = v
                if base is not None:
                    f.attrs["base_design"] = json.dumps(base.pop("design"))
                    f.attrs["base_results"] = json.dumps(base)
                f.attrs["created"] = _now()
                f.attrs["stage"] = "running"
                _write_layout(f, io, self.spec, self.model, self.datasets)
            io.close()
            io.check()
            os.replace(tmp, self.path)  # the file appears only once its layout is complete
        except Exception as exc:
            if io is not None:
                io.close()
            _discard(tmp)
            if (cause := _cause(exc, io)) is None:
                raise
            raise SurveyWriteError(self.path, cause, "create", 0, self.spec.n_chunks) from cause
        self.done = np.zeros(self.spec.n_chunks, bool)
        self._open()

    def _reopen(self):
        try:
            with h5py.File(self.path, "r") as f:
                stored = f.attrs["survey"]
                stage = f.attrs["stage"]
                done = f["chunks/complete"][:].astype(bool)
        except (OSError, KeyError) as exc:
            raise RuntimeError(f"cannot resume {self.path}: it is not a readable jaxmoto survey file ({exc})") from exc
        if stored != self.spec.to_json():
            raise ValueError(
                f"cannot resume {self.path}: it was written for a different survey definition "
                "(compare its 'survey' attribute); use the same spec or another --out"
            )
        self.done = done
        if stage == "complete":
            self.already_complete = True
            self.f = None
            return
        self._open()

    def _open(self):
        self.io = _GuardedFile(self.path, "r+")
        try:
            self.f = h5py.File(self.io, "r+")
        except BaseException:
            self.io.close()
            raise
        self.h = {d.path: self.f[d.path] for d in self.datasets}

    # -- writing -----------------------------------------------------------------------
    def pending(self) -> list[int]:
        return [int(k) for k in np.flatnonzero(~self.done)]

    def write_chunk(self, k: int, rows: dict[str, np.ndarray], seconds: float):
        """Write chunk ``k`` (``rows`` maps dataset paths to arrays), flush, then mark it complete."""
        lo = k * self.spec.chunk
        try:
            for path, arr in rows.items():
                self.h[path][lo : lo + arr.shape[0]] = arr
            self.f.flush()
            self.io.check()  # the data is in the file before the flag says so
            self.f["chunks/seconds"][k] = seconds
            self.f["chunks/complete"][k] = 1
            self.f.flush()
            self.io.check()
        except Exception as exc:
            if (cause := _cause(exc, self.io)) is None:
                raise
            self.close()  # later writes are dropped: the file stays as it was before this chunk
            raise SurveyWriteError(self.path, cause, "write", int(self.done.sum()), self.spec.n_chunks, k) from cause
        self.done[k] = True

    def close(self) -> OSError | None:
        """Close the staged file; returns the error of a write that failed, if any.  Never
        raises for one (see :class:`_GuardedFile`), so it is safe in ``finally`` blocks."""
        if self.f is None:
            return None
        self.f.close()
        self.f, self.h = None, {}
        self.io.close()
        return self.io.error

    def finalize(self):
        """Rewrite the completed file chunked and compressed, atomically (stage "complete")."""
        if (failed := self.close()) is not None:
            raise SurveyWriteError(self.path, failed, "write", int(self.done.sum()), self.spec.n_chunks)
        if self.already_complete:
            return
        tmp = Path(str(self.path) + ".finalizing")
        io = None
        try:
            io = _GuardedFile(tmp, "w")
            with h5py.File(self.path, "r") as src, h5py.File(io, "w") as dst:
                for k, v in src.attrs.items():
                    dst.attrs[k] = v
                for k in ("schema_version", *global_attributes(self.spec, self.model)):
                    dst.attrs[k] = self.attrs[k]  # a file staged by an older jaxmoto is rebuilt to this schema
                dst.attrs["stage"] = "complete"
                dst.attrs["finished"] = _now()
                dst.attrs["invalid_designs"] = json.dumps(invalid_counts(src["designs/valid"][()]))
                _write_layout(dst, io, self.spec, self.model, self.datasets, src=src)
            io.sync()  # the copy is on disk before it replaces the staged file
            io.close()
            io.check()
            os.replace(tmp, self.path)
        except Exception as exc:
            if io is not None:
                io.close()
            _discard(tmp)  # the staged file, complete, stays for resume
            if (cause := _cause(exc, io)) is None:
                raise
            raise SurveyWriteError(self.path, cause, "finalize", int(self.done.sum()), self.spec.n_chunks) from cause
