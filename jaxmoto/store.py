"""HDF5 storage of survey results: one file per survey, written chunk by chunk.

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
    /designs/stable_intervals/<ctrl>   (D, 4, 2) float64  m/s, [low, high] rows, NaN-padded
    /designs/boundaries/<ctrl>/speed   (D, 4)    float64  m/s, NaN-padded, increasing
    /designs/boundaries/<ctrl>/kind    (D, 4)    int8     1 divergence, 2 oscillatory, 0 none
    /designs/boundaries/<ctrl>/direction (D, 4)  int8     +1 destabilising with speed, -1, 0
    /designs/boundaries/<ctrl>/count   (D,)      int16    boundaries seen on the grid (> 4: truncated)
    /points/speed                      (S,)      float64  m/s
    /points/class/<ctrl>               (D, S)    int8     0 stable, 1 divergent, 2 oscillatory,
                                                          3 both, -1 invalid point
    /points/max_real/<ctrl>            (D, S)    float64  1/s, largest real part (if stored)
    /points/eigenvalues/<ctrl>         (D, S, n) complex128 1/s, sorted by decreasing real part
    /points/gains/<ctrl>/<input>/<output> (D, S) float64  steady-state gain per unit input
    /chunks/complete                   (C,)      uint8    1 once chunk k's rows are written
    /chunks/seconds                    (C,)      float64  wall time of each chunk's computation

Chunk ``k`` holds designs ``[k * chunk_size, (k + 1) * chunk_size)``.

Crash safety.  The file is created under a temporary name and renamed once its layout exists.
While a survey runs (``stage = "running"``) every dataset is contiguous with all
its space allocated when the file is created, so writing a chunk changes raw data only -- no
HDF5 metadata -- and the file is flushed after each chunk's data and again after its
completion flag.  A SIGKILL at any moment therefore leaves a file that opens, in which every
chunk marked complete is intact (rows of incomplete chunks hold fill values: NaN, or -2 for
class codes).  When the last chunk is done the file is rewritten chunked and gzip-compressed
(HDF5 chunks aligned with survey chunks) to a temporary file that atomically replaces it
(``stage = "complete"``).  A second writer on the same file gets a clear error (an exclusive
``flock`` on ``<file>.lock``, released by the OS if the writer dies).

A full disk.  Before computing, :func:`check_space` compares what the run needs -- the staged
file (:func:`staged_bytes`; all its space is allocated at creation) plus the compressed copy
(:func:`final_bytes`: a worst case, the raw data as if it did not compress -- gzip grows nothing
by more than 0.1 % -- plus HDF5's chunk indexes) -- with the free space of the output
filesystem, and refuses with
:class:`NotEnoughSpace` (``force=True`` skips this).  Files are written through
:class:`_GuardedFile`, so a write that fails anyway (ENOSPC, EDQUOT, EIO, EFBIG) never reaches
HDF5, which does not survive one (closing fails too and the interpreter crashes at exit): the
first error is kept, later writes are dropped -- the file on disk stays as a SIGKILL at that
moment would leave it -- and the writer raises :class:`SurveyWriteError` after removing its
``.creating`` or ``.finalizing`` side file.  The staged file, with every chunk marked complete,
is kept for ``resume``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime as _dt
import errno
import fcntl
import json
import os
from pathlib import Path

import h5py
import numpy as np
from h5py import h5d, h5p

from .models import MAX_BOUNDARIES, MAX_INTERVALS, SurveyModel
from .params import Validity
from .stability import BoundaryKind, StabilityClass, StrategyCase
from .steady import INPUT_UNITS, OUTPUT_UNITS

__all__ = [
    "SCHEMA_VERSION",
    "NotASurveyFile",
    "NotEnoughSpace",
    "SurveyFileLocked",
    "SurveyResult",
    "SurveyWriteError",
    "open_survey",
]

#: Version of the file layout.  2 added the root attributes ``base_design``, ``base_results``
#: and ``invalid_designs``; version 1 files (without them) still open.
SCHEMA_VERSION = 2
#: Fill value of class codes not yet computed.
CLASS_UNSET = -2

CLASS_CODES = {int(c): c.name.lower() for c in StabilityClass} | {CLASS_UNSET: "not computed"}
VALIDITY_CODES = {int(c): c.name.lower() for c in Validity}
STRATEGY_CODES = {int(c): (c.name if c.name in "ABC" else c.name.lower()) for c in StrategyCase}
KIND_CODES = {int(c): c.name.lower() for c in BoundaryKind}
DIRECTION_CODES = {1: "destabilising", -1: "stabilising", 0: "none"}


class SurveyFileLocked(RuntimeError):
    """Another process is writing this survey file."""


class SurveyWriteError(OSError):
    """Writing a survey file failed: a full disk (ENOSPC), a quota (EDQUOT), an I/O error (EIO).

    Attributes: ``path`` (the survey file), ``cause`` (the operating system's error, also
    ``errno``/``strerror``), ``stage`` ("create": no file was made and nothing computed; "write":
    writing chunk ``chunk``, or closing the file if None; "finalize": the compressed rewrite),
    ``chunks_safe`` of ``n_chunks`` chunks saved in ``path``, and ``resumable``: whether ``path``
    exists, so that ``resume=True`` (``--resume``) continues from those chunks once there is space.
    """

    def __init__(self, path, cause: OSError, stage: str, chunks_safe: int, n_chunks: int, chunk: int | None = None):
        super().__init__(cause.errno, cause.strerror or str(cause), str(path))
        self.path, self.cause, self.stage = Path(path), cause, stage
        self.chunks_safe, self.n_chunks, self.chunk = chunks_safe, n_chunks, chunk

    @property
    def resumable(self) -> bool:
        return self.stage != "create"

    @property
    def headline(self) -> str:
        """What failed, on which file, and why."""
        what = {
            "create": f"cannot create {self.path}",
            "write": f"cannot write {'' if self.chunk is None else f'chunk {self.chunk} '}to {self.path}",
            "finalize": f"cannot write the compressed copy of {self.path}",
        }[self.stage]
        code = errno.errorcode.get(self.errno)
        return f"{what}: {self.strerror}" + (f" ({code})" if code else "")

    @property
    def saved(self) -> str:
        """What is safe on disk."""
        if not self.resumable:
            return "nothing was computed and no file was left behind"
        n = "all" if self.chunks_safe == self.n_chunks else f"{self.chunks_safe} of"
        return f"{n} {self.n_chunks} chunks are computed and saved in {self.path}"

    def __str__(self):
        then = "resume=True continues it" if self.resumable else "run it again"
        return f"{self.headline}; {self.saved}; free space, then {then}"


class NotEnoughSpace(OSError):
    """The output filesystem has less free space than the survey needs (:func:`check_space`)."""

    def __init__(self, folder, needed: int, free: int):
        self.folder, self.needed, self.free = Path(folder), needed, free
        super().__init__(errno.ENOSPC, f"the survey needs about {_mb(needed)} in {folder}, {_mb(free)} free")

    def __str__(self):
        return self.strerror


@dataclasses.dataclass(frozen=True)
class DatasetSpec:
    path: str
    shape: tuple[int, ...]
    dtype: str
    fill: object
    units: str
    meaning: str
    codes: dict | None = None


def layout(spec, model: SurveyModel) -> list[DatasetSpec]:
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
                    units = f"{OUTPUT_UNITS[o]}/{INPUT_UNITS[inp]}"
                    out.append(DatasetSpec(f"points/gains/{c}/{inp}/{o}", (D, S), "f8", np.nan, units,
                                           f"steady-state {o} per unit {inp}, {c} control"))  # fmt: skip
    return out


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def _set_meta(ds, d: DatasetSpec):
    ds.attrs["units"] = d.units
    ds.attrs["meaning"] = d.meaning
    if d.codes is not None:
        ds.attrs["codes"] = json.dumps({str(k): v for k, v in d.codes.items()})


@contextlib.contextmanager
def writer_lock(path: Path):
    """Exclusive lock on ``<path>.lock`` for the lifetime of a writer; clear error if taken."""
    lock_path = Path(str(path) + ".lock")
    lock_path.parent.mkdir(parents=True, exist_ok=True)  # the lock is taken before the file exists
    fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            other = os.pread(fd, 64, 0).decode(errors="replace").strip()
            raise SurveyFileLocked(
                f"{path} is being written by another process ({other or 'pid unknown'}); "
                "two writers on one survey file would corrupt it"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()}".encode(), 0)
        yield
    finally:
        os.close(fd)


#: The one call through which survey files are written: the seam where tests inject a full disk.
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


def _mb(n: int) -> str:
    return f"{n / 1e6:.1f} MB" if n < 100e6 else f"{n / 1e6:,.0f} MB"


def staged_bytes(spec, model: SurveyModel) -> int:
    """Bytes of the staged (running) file: every dataset's raw data, all allocated at creation,
    plus an allowance for HDF5 metadata (object headers, attributes, the survey definition)."""
    ds = layout(spec, model)
    data = sum(np.dtype(d.dtype).itemsize * int(np.prod(d.shape, dtype=np.int64)) for d in ds)
    data += 8 * spec.speeds.count + 9 * spec.n_chunks  # points/speed, chunks/complete, chunks/seconds
    return data + 64 * 1024 + 2048 * (len(ds) + 3) + 2 * len(spec.to_json())


def final_bytes(spec, model: SurveyModel) -> int:
    """Upper bound on the bytes of the finished (compressed) file: every dataset's raw data as if
    it did not compress at all, plus 0.1 % (gzip's worst-case growth), plus HDF5's object header
    and chunk index per dataset (which outweigh the data of a small survey).  Honest rather than
    tight: stored eigenvalues typically compress to about 60 %."""
    out = 64 * 1024 + 2 * len(spec.to_json()) + 3 * 4096 + 17 * spec.n_chunks + 8 * spec.speeds.count
    for d in layout(spec, model):
        raw = np.dtype(d.dtype).itemsize * int(np.prod(d.shape, dtype=np.int64))
        rows = _chunk_shape(d.shape, np.dtype(d.dtype).itemsize, spec.chunk)[0]
        n_chunks = -(-d.shape[0] // rows)
        out += raw + raw // 1000 + 4096 + 4096 * -(-n_chunks // 32)
    return out


def space_needed(path, spec, model: SurveyModel, *, resume: bool) -> int:
    """Bytes a run into ``path`` still needs on its filesystem: the staged file (unless
    ``resume`` finds it, already allocated) plus the compressed copy that finalize writes next
    to it before replacing it (:func:`final_bytes`)."""
    stage = _stage(Path(path)) if resume else None
    if stage == "complete":
        return 0
    return final_bytes(spec, model) + (0 if stage == "running" else staged_bytes(spec, model))


def _stage(path: Path) -> str | None:
    try:
        with h5py.File(path, "r") as f:
            return str(f.attrs["stage"])
    except (OSError, KeyError):  # no file yet (or not a survey file: resume reports that)
        return None


def free_bytes(folder) -> int:
    """Free bytes for this user on the filesystem of ``folder`` (or of its nearest existing parent)."""
    folder = Path(folder).absolute()
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    st = os.statvfs(folder)
    return st.f_bavail * st.f_frsize


def check_space(path, spec, model: SurveyModel, *, resume: bool):
    """Raise :class:`NotEnoughSpace` if the filesystem of ``path`` cannot hold the run."""
    needed = space_needed(path, spec, model, resume=resume)
    folder = Path(path).absolute().parent
    free = free_bytes(folder)
    if needed > free:
        raise NotEnoughSpace(folder, needed, free)


class SurveyWriter:
    """Creates or reopens a survey file and writes chunks into it (see the module docstring)."""

    def __init__(self, path, spec, model: SurveyModel, *, resume: bool, overwrite: bool = False, base_results=None):
        """``base_results``: a callable returning the base design's results
        (:func:`jaxmoto.survey.base_design_results`), called only when the file is created."""
        from . import __version__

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
                for d in self.datasets:
                    dcpl = h5p.create(h5p.DATASET_CREATE)
                    dcpl.set_alloc_time(h5d.ALLOC_TIME_EARLY)  # no metadata changes while writing
                    ds = f.create_dataset(d.path, shape=d.shape, dtype=d.dtype, fillvalue=_fill(d), dcpl=dcpl)
                    _set_meta(ds, d)
                    io.check()  # the disk is full: stop allocating
                sp = f.create_dataset("points/speed", data=self.spec.speed_grid())
                sp.attrs["units"], sp.attrs["meaning"] = "m/s", "forward speed of each point column"
                for name, dtype in (("complete", "u1"), ("seconds", "f8")):
                    dcpl = h5p.create(h5p.DATASET_CREATE)
                    dcpl.set_alloc_time(h5d.ALLOC_TIME_EARLY)
                    f.create_dataset(f"chunks/{name}", shape=(self.spec.n_chunks,), dtype=dtype, dcpl=dcpl,
                                     fillvalue=0)  # fmt: skip
                f["chunks/complete"].attrs["meaning"] = "1 once the chunk's rows are written and flushed"
                f["chunks/seconds"].attrs["units"] = "s"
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
        rows_per_chunk = self.spec.chunk
        io = None
        try:
            io = _GuardedFile(tmp, "w")
            with h5py.File(self.path, "r") as src, h5py.File(io, "w") as dst:
                for k, v in src.attrs.items():
                    dst.attrs[k] = v
                dst.attrs["stage"] = "complete"
                dst.attrs["finished"] = _now()
                dst.attrs["invalid_designs"] = json.dumps(invalid_counts(src["designs/valid"][()]))
                for d in self.datasets:
                    s = src[d.path]
                    ds = dst.create_dataset(d.path, shape=d.shape, dtype=d.dtype, fillvalue=_fill(d),
                                            chunks=_chunk_shape(d.shape, s.dtype.itemsize, rows_per_chunk),
                                            compression="gzip", compression_opts=4, shuffle=True)  # fmt: skip
                    for lo in range(0, d.shape[0], rows_per_chunk):
                        ds[lo : lo + rows_per_chunk] = s[lo : lo + rows_per_chunk]
                        io.check()
                    for k, v in s.attrs.items():
                        ds.attrs[k] = v
                for name in ("points/speed", "chunks/complete", "chunks/seconds"):
                    src.copy(src[name], dst, name=name)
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


def invalid_counts(valid: np.ndarray) -> dict[str, int]:
    """Designs that are not physical, by :class:`jaxmoto.Validity` reason (name -> count, nonzero
    counts only); ``valid`` holds the codes of computed designs."""
    codes, counts = np.unique(valid[valid != 0], return_counts=True)
    return {VALIDITY_CODES.get(int(c), str(int(c))): int(n) for c, n in zip(codes, counts, strict=True)}


def _fill(d: DatasetSpec):
    if d.dtype == "c16":
        return np.complex128(complex(np.nan, np.nan))
    return np.array(d.fill, dtype=d.dtype)[()]


def _chunk_shape(shape, itemsize, rows, target=1 << 20):
    """HDF5 chunk: whole rows beyond the first axis, a divisor of the survey chunk along it,
    about ``target`` bytes, so that each survey chunk maps onto its own HDF5 chunks."""
    per_row = itemsize * int(np.prod(shape[1:], dtype=np.int64))
    r = rows
    while r > 1 and r * per_row > target and r % 2 == 0:
        r //= 2
    return (max(1, min(r, shape[0])), *shape[1:])


# ---------------------------------------------------------------------------------------
# Reading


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
            from . import __version__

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
    :mod:`jaxmoto.store`.  Rows of chunks not marked complete hold fill values.
    """
    path = Path(path)
    with _open_survey_file(path) as f:
        attrs = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in f.attrs.items()}
        attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in attrs.items()}
        res = SurveyResult(path, attrs, _read_group(f["designs"]), _read_group(f["points"]),
                           f["chunks/complete"][:].astype(bool))  # fmt: skip
    return res.to_xarray() if xarray else res
