"""Writing survey files: one HDF5 file per survey, chunk by chunk (layout: :mod:`jaxmoto.outputs.schema`;
storage and filters: :mod:`jaxmoto.outputs.storage`).

Crash safety.  The file is created under a temporary name and renamed once its layout exists.
While a survey runs (``stage = "running"``, the *staged* file) every dataset is contiguous with
all its space allocated when the file is created, and a chunk's rows are written with ``pwrite``
at their fixed byte offsets -- no HDF5 call, so no HDF5 metadata changes -- first the data, then
the chunk's wall time and completion flag.  A SIGKILL at any moment therefore leaves a file that
opens, in which every chunk marked complete is intact (rows of incomplete chunks hold fill values:
NaN, or -2 for class codes).  Each write is a system call, so what a killed process wrote is in
the kernel's page cache; nothing is buffered in the process.

The finished file is built next to it at the same time (``<file>.finalizing``,
:class:`~jaxmoto.outputs.storage.FinishedFile`): each chunk's rows are encoded once -- deflate
for codes and per-design data, raw for the per-point floats -- and written as that chunk's HDF5
chunks.  When the last chunk is done, finalize writes the chunk record and the closing attributes
(``stage = "complete"``, ``finished``, ``invalid_designs``) into it, syncs it and renames it over
the staged file: metadata and a rename, no second pass over the data.  The finished file is not
crash-safe while it grows, and it is never trusted: after Ctrl-C, an error or a SIGKILL it is
discarded, and the finalize of the resumed run copies the chunks it lacks from the staged file
(for those chunks, the full pass of earlier versions).  A write to it that fails (a full disk)
drops it the same way, so the survey goes on into the staged file, whose space is allocated, and
finalize tries again.  A second writer on the same file gets a clear error (an exclusive
:class:`filelock.FileLock` on ``<file>.lock`` -- ``flock`` on Unix -- released by the OS if the
writer dies).

netCDF-4.  Both the staged and the finished file are netCDF-4 files (schema 4): every
:func:`~jaxmoto.outputs.schema.dimensions` entry is an HDF5 dimension scale named after it, with a
``_Netcdf4Dimid``, attached to the axes it labels when the dataset is created -- so writing chunks
still changes no metadata of the staged file.  Each file has its own scales, and its datasets are
attached to them (references in ``DIMENSION_LIST`` point into the file that holds them).

A write that fails (a full disk, a quota, an I/O error) is kept from HDF5 by
:class:`~jaxmoto.outputs.storage._GuardedFile` (see :mod:`jaxmoto.outputs.space`).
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

from .schema import SCHEMA_VERSION, global_attributes, invalid_counts, layout, paths
from .space import FINISHED_SUFFIX, OutputNotWritable, SurveyWriteError
from .storage import FinishedFile, StagedRows, _GuardedFile, write_layout

__all__ = ["SurveyFileLocked", "SurveyWriter", "check_target", "writer_lock"]

#: errno values that say a folder cannot be written at all (not a full disk): read-only, no permission.
_NOT_WRITABLE = {errno.EROFS, errno.EACCES, errno.EPERM}

#: The chunk record of the staged file, written after each chunk's rows.
_RECORD = (paths.chunk_seconds, paths.chunk_complete)


class SurveyFileLocked(RuntimeError):
    """Another process is writing this survey file."""


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def check_target(path: Path, *, resume: bool, overwrite: bool) -> None:
    """Refuse, before anything is made (a lock file, a folder, a compiled kernel), a survey file
    path that cannot be one or that the options do not allow: ``ValueError`` or ``FileExistsError``."""
    path = Path(path)
    if resume and overwrite:
        raise ValueError("--resume and --overwrite contradict each other: --resume continues the file, "
                         "--overwrite replaces it; pass one (run_survey: resume=True or overwrite=True)")  # fmt: skip
    if path.is_dir():
        raise ValueError(f"{path} is a directory; --out takes the path of the survey file, e.g. {path / 'survey.h5'}")
    if path.exists() and not resume and not overwrite:
        raise FileExistsError(
            f"{path} exists; pass --resume to continue it, --overwrite to replace it, "
            "or choose another --out (run_survey: resume=True, overwrite=True or another path)"
        )


@contextlib.contextmanager
def writer_lock(path: Path):
    """Exclusive lock on ``<path>.lock`` for the lifetime of a writer; clear error if taken.

    A :class:`filelock.FileLock` (``flock`` on Unix, released by the OS when the holder dies);
    the holder writes its pid into the lock file so that the error can name it."""
    lock_path = Path(str(path) + ".lock")
    lock = filelock.FileLock(lock_path, timeout=0)
    try:
        lock_path.parent.mkdir(parents=True, exist_ok=True)  # the lock is taken before the file exists
        lock.acquire()
    except filelock.Timeout:
        raise SurveyFileLocked(
            f"{path} is being written by another process ({_lock_holder(lock_path) or 'pid unknown'}); "
            "two writers on one survey file would corrupt it"
        ) from None
    except OSError as exc:  # after Timeout, an OSError too
        if exc.errno not in _NOT_WRITABLE:
            raise
        folder = lock_path.parent
        while not folder.exists() and folder != folder.parent:  # the one that refused a new folder
            folder = folder.parent
        raise OutputNotWritable(folder, exc) from None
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
        self.io: _GuardedFile | None = None  # the staged file, written through StagedRows
        self.finished: FinishedFile | None = None  # built next to it (module docstring)
        self._build = True  # False once a write to the finished file failed: finalize rebuilds it
        check_target(self.path, resume=resume, overwrite=overwrite)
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
                write_layout(f, io, self.spec, self.model, self.datasets, finished=False)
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
                done = f[paths.chunk_complete][:].astype(bool)
                version = int(f.attrs.get("schema_version", 0))
                made_by = f.attrs.get("jaxmoto_version", "?")
        except (OSError, KeyError) as exc:
            raise RuntimeError(f"cannot resume {self.path}: it is not a readable jaxmoto survey file ({exc})") from exc
        if stage != "complete" and version != SCHEMA_VERSION:
            # A running file of another layout (e.g. schema 4, before stable_width) lacks datasets this
            # version writes; its chunks cannot be completed consistently.
            raise ValueError(
                f"cannot resume {self.path}: it was started by jaxmoto {made_by} (file schema {version}) and "
                f"this jaxmoto writes schema {SCHEMA_VERSION}; finish it with that version, or start again "
                "with --overwrite"
            )
        if stored != self.spec.to_json():
            raise ValueError(
                f"cannot resume {self.path}: it was written for a different survey definition "
                "(compare its 'survey' attribute); use the same spec or another --out"
            )
        self.done = done
        if stage == "complete":
            self.already_complete = True
            return
        self._open()

    def _open(self):
        """Find the byte offset of every dataset of the staged file (HDF5 reads its layout once);
        from here on the file is written with ``pwrite`` alone."""
        self.io = _GuardedFile(self.path, "r+")
        try:
            with h5py.File(self.path, "r") as f:
                self.staged = StagedRows(f, self.io, [d.path for d in self.datasets] + list(_RECORD))
                self.stored_attrs = dict(f.attrs)
        except BaseException:
            self.io.close()
            raise

    # -- writing -----------------------------------------------------------------------
    def pending(self) -> list[int]:
        return [int(k) for k in np.flatnonzero(~self.done)]

    def write_chunk(self, k: int, rows: dict[str, np.ndarray], seconds: float):
        """Write chunk ``k`` (``rows`` maps dataset paths to arrays), then mark it complete; then
        add it to the finished file being built."""
        lo = k * self.spec.chunk
        try:
            for path, arr in rows.items():
                self.staged.write(path, lo, arr)
            self.io.check()  # the data is in the file before the flag says so
            self.staged.write(paths.chunk_seconds, k, seconds)
            self.staged.write(paths.chunk_complete, k, 1)
            self.io.check()
        except Exception as exc:
            if (cause := _cause(exc, self.io)) is None:
                raise
            self.close()  # later writes are dropped: the file stays as it was before this chunk
            raise SurveyWriteError(self.path, cause, "write", int(self.done.sum()), self.spec.n_chunks, k) from cause
        self.done[k] = True
        if self._build:
            try:
                if self.finished is None:
                    self.finished = self._new_finished()
                self.finished.write_chunk(k, rows)
            except Exception as exc:
                if self._drop_finished(exc) is None:
                    raise
                self._build = False  # e.g. a full disk: the staged file has its space, go on

    def _new_finished(self) -> FinishedFile:
        attrs = dict(self.stored_attrs)
        for k in ("schema_version", *global_attributes(self.spec, self.model)):
            attrs[k] = self.attrs[k]  # a file staged by an older jaxmoto is rebuilt to this schema
        path = Path(str(self.path) + FINISHED_SUFFIX)
        return FinishedFile(path, self.spec, self.model, self.datasets, attrs)

    def _drop_finished(self, exc: BaseException) -> OSError | None:
        """Discard the finished file after ``exc``; the operating system's error behind it, if any."""
        finished, self.finished = self.finished, None
        if finished is not None:
            finished.discard()
        return _cause(exc, finished.io if finished is not None else None)

    def close(self) -> OSError | None:
        """Close the staged file and discard an unfinished finished file; returns the error of a
        write to the staged file that failed, if any.  Never raises for one (see
        :class:`~jaxmoto.outputs.storage._GuardedFile`), so it is safe in ``finally`` blocks."""
        if self.finished is not None:
            self.finished.discard()
            self.finished = None
        if self.io is None:
            return None
        self.io.close()
        return self.io.error

    def finalize(self):
        """Complete the finished file (the chunk record and closing attributes, plus any chunks
        it lacks, copied from the staged file) and rename it over the staged one (stage "complete")."""
        if self.already_complete:
            return
        if self.io.error is not None:
            failed = self.close()
            raise SurveyWriteError(self.path, failed, "write", int(self.done.sum()), self.spec.n_chunks)
        try:
            if self.finished is None:  # resumed, or a write to it failed: build it from the staged file
                self.finished = self._new_finished()
            valid = self.staged.read(paths.valid, 0, self.spec.n_designs)
            attrs = {"stage": "complete", "finished": _now(), "invalid_designs": json.dumps(invalid_counts(valid))}
            self.finished.commit(self.path, self.staged, attrs)
            self.finished = None
        except Exception as exc:
            if (cause := self._drop_finished(exc)) is None:  # the staged file, complete, stays for resume
                raise
            self.close()
            raise SurveyWriteError(self.path, cause, "finalize", int(self.done.sum()), self.spec.n_chunks) from cause
        self.close()
