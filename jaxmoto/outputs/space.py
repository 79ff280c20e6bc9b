"""Disk space a survey needs, and the errors of a full disk.

A full disk.  Before computing, :func:`check_space` compares what the run needs -- the staged
file (:func:`staged_bytes`; all its space is allocated at creation) plus the finished file built
next to it while the survey runs (:func:`final_bytes`: a worst case, the raw data as if nothing
compressed -- deflate grows nothing by more than 0.1 % -- plus HDF5's chunk indexes) -- with the
free space of the output filesystem, and refuses with :class:`NotEnoughSpace` (``force=True``
skips this).  Files are written through :class:`~jaxmoto.outputs.storage._GuardedFile`, so a
write that fails anyway (ENOSPC, EDQUOT, EIO, EFBIG) never reaches HDF5, which does not survive
one (closing fails too and the interpreter crashes at exit): the first error is kept, later
writes are dropped -- the file on disk stays as a SIGKILL at that moment would leave it.  A failed
write to the staged file, or at creation, raises :class:`SurveyWriteError` after removing the
``.creating`` side file; one to the finished file (``.finalizing``) discards it, the survey goes
on into the staged file, and finalize builds the finished file again from it, raising
:class:`SurveyWriteError` if that fails too.  The staged file, with every chunk marked complete,
is kept for ``resume``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..core.protocol import LinearModel

import errno
import os
from pathlib import Path

import h5py
import numpy as np

from .schema import _chunk_shape, layout

__all__ = [
    "FINISHED_SUFFIX",
    "NotEnoughSpace",
    "OutputNotWritable",
    "SurveyWriteError",
    "check_space",
    "final_bytes",
    "free_bytes",
    "space_needed",
    "staged_bytes",
]


#: The finished file is built at ``<file>`` + this while the survey runs, then renamed to ``<file>``.
FINISHED_SUFFIX = ".finalizing"


class SurveyWriteError(OSError):
    """Writing a survey file failed: a full disk (ENOSPC), a quota (EDQUOT), an I/O error (EIO).

    Attributes: ``path`` (the survey file), ``cause`` (the operating system's error, also
    ``errno``/``strerror``), ``stage`` ("create": no file was made and nothing computed; "write":
    writing chunk ``chunk``, or closing the file if None; "finalize": completing the finished file),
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


class OutputNotWritable(OSError):
    """The output folder cannot be written (read-only filesystem, no permission): nothing was
    created or computed.  The command line exits 74, as for a failed write."""

    def __init__(self, folder, cause: OSError):
        self.folder, self.cause = Path(folder), cause
        super().__init__(cause.errno, cause.strerror or str(cause), str(folder))

    def __str__(self):
        code = errno.errorcode.get(self.errno)
        return (f"cannot write in {self.folder}: {self.strerror}" + (f" ({code})" if code else "")
                + "; nothing was created; choose another --out or make the folder writable")  # fmt: skip


def _mb(n: int) -> str:
    return f"{n / 1e6:.1f} MB" if n < 100e6 else f"{n / 1e6:,.0f} MB"


def staged_bytes(spec, model: LinearModel) -> int:
    """Bytes of the staged (running) file: every dataset's raw data, all allocated at creation,
    plus an allowance for HDF5 metadata (object headers, attributes, the survey definition)."""
    ds = layout(spec, model)
    data = sum(np.dtype(d.dtype).itemsize * int(np.prod(d.shape, dtype=np.int64)) for d in ds)
    data += 8 * spec.speeds.count + 9 * spec.n_chunks  # points/speed, chunks/complete, chunks/seconds
    return data + 64 * 1024 + 2048 * (len(ds) + 3) + 2 * len(spec.to_json())


def final_bytes(spec, model: LinearModel) -> int:
    """Upper bound on the bytes of the finished file: every dataset's raw data as if it did not
    compress at all (the per-point floats are stored raw; deflate grows nothing by more than 0.1 %
    plus a few bytes per chunk), plus HDF5's object header and chunk index per dataset (which
    outweigh the data of a small survey).  Honest rather than tight: class codes compress to
    about 3 %, per-design data to about 30 %."""
    out = 64 * 1024 + 2 * len(spec.to_json()) + 3 * 4096 + 17 * spec.n_chunks + 8 * spec.speeds.count
    for d in layout(spec, model):
        raw = np.dtype(d.dtype).itemsize * int(np.prod(d.shape, dtype=np.int64))
        rows = _chunk_shape(d.shape, np.dtype(d.dtype).itemsize, spec.chunk)[0]
        n_chunks = -(-d.shape[0] // rows)
        out += raw + raw // 1000 + 4096 + 4096 * -(-n_chunks // 32)
    return out


def space_needed(path, spec, model: LinearModel, *, resume: bool) -> int:
    """Bytes a run into ``path`` still needs on its filesystem: the staged file (unless
    ``resume`` finds it, already allocated) plus the finished file built next to it
    (:func:`final_bytes`), less what a finished file left by a killed run holds (it is
    truncated when the run starts)."""
    stage = _stage(Path(path)) if resume else None
    if stage == "complete":
        return 0
    need = final_bytes(spec, model) + (0 if stage == "running" else staged_bytes(spec, model))
    try:
        need -= os.stat(str(path) + FINISHED_SUFFIX).st_blocks * 512
    except OSError:  # none left behind
        pass
    return max(0, need)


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


def check_space(path, spec, model: LinearModel, *, resume: bool):
    """Raise :class:`NotEnoughSpace` if the filesystem of ``path`` cannot hold the run."""
    needed = space_needed(path, spec, model, resume=resume)
    folder = Path(path).absolute().parent
    free = free_bytes(folder)
    if needed > free:
        raise NotEnoughSpace(folder, needed, free)
