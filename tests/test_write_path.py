"""The write path: chunks go into the staged file as raw bytes at fixed offsets (no HDF5 metadata
changes while running) and, encoded once, into the finished file; finalize writes metadata only."""

import itertools
import os
import signal

import h5py
import numpy as np
import pytest

import jaxmoto.outputs.hdf5 as hdf5
import jaxmoto.outputs.storage as storage
from jaxmoto.outputs.schema import layout
from jaxmoto.survey.run import SurveyInterrupted, run_survey
from jaxmoto.survey.spec import SurveySpec


@pytest.fixture(scope="module")
def spec_dict(chunk4_survey):
    """The chunk-of-4 survey (conftest): 8 chunks, the last one short."""
    return chunk4_survey()


def record_writes(monkeypatch):
    """Every write to a survey file: (file name, offset, bytes, whether finalize was running)."""
    writes, state = [], {"finalizing": False}
    real_write, real_finalize = storage._pwrite, hdf5.SurveyWriter.finalize

    def pwrite(fd, data, offset):
        writes.append((os.readlink(f"/proc/self/fd/{fd}"), offset, len(data), state["finalizing"]))
        return real_write(fd, data, offset)

    def finalize(self):
        state["finalizing"] = True
        try:
            return real_finalize(self)
        finally:
            state["finalizing"] = False

    monkeypatch.setattr(storage, "_pwrite", pwrite)
    monkeypatch.setattr(hdf5.SurveyWriter, "finalize", finalize)
    return writes


def chunk_extents(path, paths):
    """Byte ranges [start, end) of every stored HDF5 chunk of ``paths``."""
    out = []
    with h5py.File(path, "r") as f:
        for p in paths:
            ds = f[p].id
            for i in range(ds.get_num_chunks()):
                info = ds.get_chunk_info(i)
                out.append((info.byte_offset, info.byte_offset + info.size))
    return out


def test_finalize_writes_metadata_only_not_the_rows(spec_dict, tmp_path, monkeypatch):
    spec = SurveySpec.from_dict(spec_dict)
    datasets = [d.path for d in layout(spec, spec.model_info)]
    out = tmp_path / "s.h5"
    writes = record_writes(monkeypatch)
    run_survey(spec, out, progress=False)
    extents = chunk_extents(out, datasets)
    assert len(extents) == len(datasets) * spec.n_chunks  # one HDF5 chunk per survey chunk
    at_finalize = [(o, n) for name, o, n, fin in writes if fin and name.endswith(".finalizing")]
    assert at_finalize  # headers, chunk indexes, attributes: metadata (for this tiny survey, more than its data)
    overlap = [(o, n) for o, n in at_finalize for s, e in extents if o < e and o + n > s]
    assert overlap == [], "finalize rewrote chunk data"


def test_a_resumed_run_copies_only_the_chunks_done_before_the_interruption(spec_dict, tmp_path, monkeypatch):
    spec = SurveySpec.from_dict(spec_dict)
    datasets = {d.path for d in layout(spec, spec.model_info)}
    out = tmp_path / "s.h5"

    def interrupt(k):
        if k == 0:  # run_survey's handler: stop once chunk 1, already in flight, is written too
            signal.raise_signal(signal.SIGINT)

    with pytest.raises(SurveyInterrupted):
        run_survey(spec, out, progress=False, on_chunk=interrupt)
    assert not (tmp_path / "s.h5.finalizing").exists()  # an interrupted finished file is not kept
    with h5py.File(out, "r") as f:
        assert f["chunks/complete"][()].tolist() == [1, 1, 0, 0, 0, 0, 0, 0]
    reads, real = [], storage.StagedRows.read

    def read(self, path, lo, n):
        reads.append((path, lo, n))
        return real(self, path, lo, n)

    monkeypatch.setattr(storage.StagedRows, "read", read)
    run_survey(spec, out, resume=True, progress=False)
    rows = [(p, lo, n) for p, lo, n in reads if p in datasets and p != "designs/valid"]
    assert sorted(rows) == sorted((p, lo, spec.chunk) for p in datasets - {"designs/valid"} for lo in (0, 4))
    with h5py.File(out, "r") as f:
        assert f.attrs["stage"] == "complete" and f["chunks/complete"][()].all()


def test_while_running_only_the_datasets_raw_bytes_change(spec_dict, tmp_path):
    """The staged file's HDF5 metadata is written once, at creation: a chunk changes only bytes
    inside datasets' allocated storage, so a SIGKILL can never tear the metadata."""
    spec = SurveySpec.from_dict(spec_dict)
    out = tmp_path / "s.h5"
    snapshots = []

    def snap(k):
        snapshots.append(np.frombuffer(out.read_bytes(), np.uint8))
        if k == 5:
            signal.raise_signal(signal.SIGINT)

    with pytest.raises(SurveyInterrupted):
        run_survey(spec, out, progress=False, on_chunk=snap)
    with h5py.File(out, "r") as f:
        storage_of = []
        f.visititems(lambda n, o: storage_of.append((o.id.get_offset(), o.id.get_storage_size()))
                     if isinstance(o, h5py.Dataset) and o.id.get_offset() is not None else None)  # fmt: skip
    inside = np.zeros(snapshots[0].size, bool)
    for offset, size in storage_of:
        inside[offset : offset + size] = True
    changed = np.zeros_like(inside)
    for a, b in itertools.pairwise(snapshots):
        assert a.size == b.size  # nothing allocated after creation
        changed |= a != b
    assert changed.any() and not (changed & ~inside).any()
