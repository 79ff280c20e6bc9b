"""How a survey file's datasets are stored: the staged layout a running survey writes into, the
finished layout it ends as, and the guarded file both are written through.

Staged (``stage = "running"``, :func:`write_layout` with ``finished=False``).  Every dataset is
contiguous, its space allocated and filled when the file is created, so each chunk's rows have
fixed byte offsets (``H5Dget_offset``).  :class:`StagedRows` writes them there with ``pwrite`` --
no HDF5 call, so no HDF5 metadata ever changes while a survey runs.

Finished (``stage = "complete"``, ``finished=True``).  Every dataset of
:func:`~jaxmoto.outputs.schema.layout` is chunked by survey chunk: one HDF5 chunk holds the rows of
one survey chunk (``chunk_size`` designs x every speed x every mode), halved only while it would
exceed 64 MiB.  :class:`FinishedFile` writes each chunk once, already encoded, with
``H5Dwrite_chunk``, as the survey computes it.  The filters:

* **codes and per-design data** (``points/class``, everything under ``designs/``): deflate (zlib
  level 1, no shuffle), HDF5's built-in filter, which every HDF5 and netCDF-4 reader has;
* **per-point floating-point data** (``points/max_real``, ``points/eigenvalues``,
  ``points/gains``): no filter.

Why (``python benchmarks/filters.py``; CPU seconds to write, since the machine is shared; size
against raw).  The per-point floats of a 1M-point survey with eigenvalues stored (185 MB) compress
to 0.53-0.66 with deflate, shuffle + deflate or shuffle + lzf, but at 15-30 MB/s of CPU: 6-10 s,
against 0.5 s for writing them raw, which costs more than writing the extra ~80 MB on any disk
faster than ~15 MB/s.  zstd (0.54) and blosc-lz4 (0.71) are fast, but only through hdf5plugin, a
plugin every reader (h5py, netCDF-C, MATLAB, h5dump) would then need; lzf is h5py's alone.  Class
codes shrink to 0.03 and per-design data to 0.27 at 130-200 and 30-40 MB/s (level 1; level 4
gives 0.022 and 0.27 at half the speed; shuffle does not help here), and they are small.

A write that fails (a full disk, a quota, an I/O error) is kept from HDF5 by :class:`_GuardedFile`
(see :mod:`jaxmoto.outputs.space`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..core.protocol import LinearModel

import contextlib
import errno
import os
import zlib
from pathlib import Path

import h5py
import numpy as np
from h5py import h5d, h5p

from .schema import DatasetSpec, _chunk_shape, _fill, cf_attributes, dimensions, paths, side_datasets

__all__ = ["DEFLATE_LEVEL", "FinishedFile", "StagedRows", "compressed", "write_layout"]

#: zlib level of the compressed datasets of a finished file (see the module docstring).
DEFLATE_LEVEL = 1

#: The ``NAME`` of a netCDF-4 dimension scale that is not also a variable (netCDF-C's and
#: h5netcdf's marker; the size follows, ``%10d``).
NOT_A_VARIABLE = "This is a netCDF dimension but not a netCDF variable."


def compressed(d: DatasetSpec) -> bool:
    """Whether dataset ``d`` is deflate-compressed in a finished file: all but the per-point
    floating-point datasets, which compress little at a high cost (module docstring)."""
    return not (d.path.startswith("points/") and np.dtype(d.dtype).kind in "fc")


def _set_meta(ds, d: DatasetSpec):
    for k, v in cf_attributes(d).items():
        ds.attrs[k] = v


def _alloc_early():
    dcpl = h5p.create(h5p.DATASET_CREATE)
    dcpl.set_alloc_time(h5d.ALLOC_TIME_EARLY)  # fixed offsets: chunks are written without HDF5
    return dcpl


def write_layout(f, io: _GuardedFile, spec, model: LinearModel, datasets: list[DatasetSpec], *, finished: bool):
    """Create every dimension scale and dataset of a survey file in ``f``, each with its
    attributes and its axes attached to the scales of ``f`` (references in ``DIMENSION_LIST``
    point into the file that holds them).  ``finished`` False: the staged layout (contiguous,
    all space allocated now, fill values); True: the finished one (chunked by survey chunk,
    filtered, nothing written yet but the speed coordinate)."""
    scales = {}
    side = {d.path: d for d in side_datasets(spec)}
    for dimid, dim in enumerate(dimensions(spec, model)):
        if dim.path is None:  # no data, so no storage: h5netcdf's and netCDF-C's own layout
            scale = f.create_dataset(dim.name, shape=(dim.size,), dtype=">f4")
            scale.make_scale(f"{NOT_A_VARIABLE}{dim.size:10d}")
        else:  # a coordinate variable: points/speed
            d = side[dim.path]
            scale = f.create_dataset(d.path, data=np.asarray(spec.speed_grid(), dtype=d.dtype))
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
        if d.path not in f:  # the chunk record: small, contiguous, in both layouts
            ds = f.create_dataset(d.path, shape=d.shape, dtype=d.dtype, fillvalue=_fill(d), dcpl=_alloc_early())
            attach(ds, d)
    for d in datasets:
        if finished:
            rows = _chunk_shape(d.shape, np.dtype(d.dtype).itemsize, spec.chunk)
            gzip = {"compression": "gzip", "compression_opts": DEFLATE_LEVEL} if compressed(d) else {}
            ds = f.create_dataset(d.path, shape=d.shape, dtype=d.dtype, fillvalue=_fill(d), chunks=rows, **gzip)
        else:
            ds = f.create_dataset(d.path, shape=d.shape, dtype=d.dtype, fillvalue=_fill(d), dcpl=_alloc_early())
        attach(ds, d)


class StagedRows:
    """The rows of a staged file's datasets, read and written at their byte offsets through
    ``io`` (``pread``/``pwrite``, no HDF5 call: HDF5 metadata never changes).

    Parameters
    ----------
    f : h5py.File
        The staged file, open for reading (only to find the offsets; it may be closed after).
    io : _GuardedFile
        The same file, open for writing.
    paths : list of str
        The datasets to address; each must be contiguous with its space allocated.
    """

    def __init__(self, f, io: _GuardedFile, paths):
        self.io, self.where = io, {}
        for p in paths:
            ds = f[p]
            offset = ds.id.get_offset()
            if ds.chunks is not None or offset is None:
                raise ValueError(f"{p} of {f.filename} is not contiguous with its space allocated, as a "
                                 "running jaxmoto survey file's datasets are")  # fmt: skip
            row = ds.dtype.itemsize * int(np.prod(ds.shape[1:], dtype=np.int64))
            self.where[p] = (int(offset), ds.dtype, ds.shape, row)  # the file's own type and byte order

    def write(self, path: str, lo: int, rows):
        """Write ``rows`` (one row per leading index, or a scalar) from row ``lo`` on."""
        offset, dtype, shape, row = self.where[path]
        a = np.ascontiguousarray(rows, dtype=dtype).reshape(-1, *shape[1:])
        if lo < 0 or lo + a.shape[0] > shape[0]:
            raise IndexError(f"rows {lo}..{lo + a.shape[0]} of {path} (shape {shape})")
        self.io.seek(offset + lo * row)
        self.io.write(a.reshape(-1).view(np.uint8))

    def read(self, path: str, lo: int, n: int) -> np.ndarray:
        """Rows ``lo .. lo + n - 1`` of ``path``."""
        offset, dtype, shape, row = self.where[path]
        b = os.pread(self.io.fd, n * row, offset + lo * row)
        if len(b) != n * row:
            raise OSError(errno.EIO, f"short read of {path} in {self.io.path}")
        return np.frombuffer(b, dtype).reshape(n, *shape[1:])


class FinishedFile:
    """The finished survey file, built next to the staged one while the survey runs: each chunk
    encoded once (:func:`compressed`) and written as the HDF5 chunk(s) of its rows.

    It is not crash-safe -- allocating compressed chunks changes HDF5 metadata -- and it does not
    need to be: the staged file stays the record of what is computed, so after any interruption
    this file is discarded and :meth:`commit` copies from the staged file whatever it lacks.

    Parameters
    ----------
    path : path-like
        Where to build it (``<file>.finalizing``); replaced by :meth:`commit`.
    spec, model, datasets
        The survey, its model and :func:`~jaxmoto.outputs.schema.layout`.
    attrs : dict
        Root attributes.
    """

    def __init__(self, path, spec, model: LinearModel, datasets: list[DatasetSpec], attrs: dict):
        self.path, self.spec, self.datasets = Path(path), spec, datasets
        self.f = None
        self.io = _GuardedFile(self.path, "w")
        try:
            self.f = h5py.File(self.io, "w")
            for k, v in attrs.items():
                self.f.attrs[k] = v
            write_layout(self.f, self.io, spec, model, datasets, finished=True)
            self.ids = {d.path: self.f[d.path].id for d in datasets}
            self.rows = {d.path: self.f[d.path].chunks[0] for d in datasets}
        except BaseException as exc:
            self.discard()
            if self.io.error is not None:  # what HDF5 raised after dropped writes is a consequence
                raise self.io.error from exc
            raise
        self.done = np.zeros(spec.n_chunks, bool)

    def write_chunk(self, k: int, rows: dict[str, np.ndarray]):
        """Write survey chunk ``k`` (``rows``: dataset path -> its rows; a dataset left out gets
        fill values, as in the staged file)."""
        lo = k * self.spec.chunk
        n = min(self.spec.chunk, self.spec.n_designs - lo)
        for d in self.datasets:
            block, r = rows.get(d.path), self.rows[d.path]
            for a in range(0, n, r):
                if block is not None and a + r <= n:
                    piece = np.ascontiguousarray(block[a : a + r], dtype=d.dtype)
                else:  # an edge chunk is stored whole, padded with fill values
                    piece = np.full((r, *d.shape[1:]), _fill(d), dtype=d.dtype)
                    if block is not None:
                        piece[: n - a] = block[a:n]
                data = piece.reshape(-1).view(np.uint8)
                if compressed(d):
                    data = zlib.compress(data, DEFLATE_LEVEL)  # what HDF5's deflate filter decodes
                self.ids[d.path].write_direct_chunk((lo + a,) + (0,) * (len(d.shape) - 1), data)
            self.io.check()
        self.done[k] = True

    def commit(self, path, staged: StagedRows, attrs: dict):
        """Copy the chunks this file lacks from ``staged`` (none after an uninterrupted run), the
        chunk record, set ``attrs``, and atomically replace ``path`` with it."""
        for k in np.flatnonzero(~self.done):
            lo = int(k) * self.spec.chunk
            n = min(self.spec.chunk, self.spec.n_designs - lo)
            self.write_chunk(int(k), {d.path: staged.read(d.path, lo, n) for d in self.datasets})
        for p in (paths.chunk_complete, paths.chunk_seconds):
            self.f[p][:] = staged.read(p, 0, self.spec.n_chunks)
        for k, v in attrs.items():
            self.f.attrs[k] = v
        self.f.close()
        self.f = None
        self.io.sync()  # the copy is on disk before it replaces the staged file
        self.io.close()
        self.io.check()
        os.replace(self.path, path)

    def discard(self):
        """Close and remove it (never raises: it is given up because something else failed)."""
        if self.f is not None:
            with contextlib.suppress(Exception):
                self.f.close()
            self.f = None
        self.io.close()
        with contextlib.suppress(OSError):
            self.path.unlink()


#: The one place survey files are written (through :class:`_GuardedFile`); tests replace it to
#: inject a full disk.
_pwrite = os.pwrite


class _GuardedFile:
    """A file for h5py's ``fileobj`` driver (and for :class:`StagedRows`) whose writes never fail
    towards HDF5.

    After a failed write HDF5's state is broken: closing the file fails as well, its ids stay
    open and the interpreter dies at exit (a segmentation fault after screens of "Exception
    ignored" tracebacks, seen on a full disk).  So the first OSError is kept in ``error`` and
    later writes are dropped; the writer calls :meth:`check` after each step and closes the
    HDF5 file normally.  Reads and writes are unbuffered ``pread``/``pwrite`` calls, as HDF5's
    own POSIX driver makes them, so what a SIGKILL leaves is what the calls made so far wrote.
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
