"""A full disk (issue #14): refused before computing, or a clear error, no crash, no side files,
nothing lost -- resume afterwards gives the uninterrupted result.

Faults are injected two ways: in-process at ``jaxmoto.outputs.storage._pwrite``, the one call that writes
survey files, and for real in a fresh ``python -m jaxmoto`` whose RLIMIT_FSIZE makes the kernel
refuse writes past a size (EFBIG once SIGXFSZ is ignored), which checks that the process neither
crashes nor prints a traceback.
"""

import errno
import json
import os
import shlex
import subprocess
import sys

import h5py
import numpy as np
import pytest
from survey_files import assert_same, read_all

import jaxmoto.outputs.space as space
import jaxmoto.outputs.storage as store
from jaxmoto.cli import EXIT_IO_ERROR, main
from jaxmoto.outputs.space import NotEnoughSpace, SurveyWriteError, final_bytes, space_needed, staged_bytes
from jaxmoto.survey.run import run_survey
from jaxmoto.survey.spec import SurveySpec

TOML = """
name = "full"
model = "yeh_chen_1990"
consistent = ["H", "j", "Z1"]
chunk = 4
[speeds]
start = 2.0
stop = 30.0
count = 16
bracket_step = 0.5
[sampling]
method = "grid"
[parameters]
t = { min = 0.05, max = 0.11, count = 4 }
eps = { min = 0.35, max = 0.6, count = 4 }
[store]
eigenvalues = true
"""
N_CHUNKS = 4
TIMESTAMPS = {"created", "finished"}


@pytest.fixture(scope="module")
def spec_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("spec") / "full.toml"
    path.write_text(TOML)
    return path


@pytest.fixture(scope="module")
def reference(spec_file, tmp_path_factory):
    path = tmp_path_factory.mktemp("ref") / "ref.h5"
    run_survey(SurveySpec.from_toml(spec_file), path, progress=False)
    return path, read_all(path), read_attrs(path)


def read_attrs(path):
    """Attributes of the file and of every object in it, without the timestamps."""
    out = {}
    with h5py.File(path, "r") as f:
        for name, obj in [("/", f), *_objects(f)]:
            out[name] = {k: _plain(v, f) for k, v in obj.attrs.items() if k not in TIMESTAMPS}
    return out


def _objects(f):
    found = []
    f.visititems(lambda name, obj: found.append((name, obj)))
    return found


def _plain(v, f):
    """``v`` as plain Python; object references (the dimension scales' ``DIMENSION_LIST`` and
    ``REFERENCE_LIST``) as the names of the objects they point at, which two files can share."""
    if isinstance(v, h5py.Reference):
        return f[v].name if v else None
    if isinstance(v, np.ndarray) and (v.dtype == object or v.dtype.names):
        return [_plain(x, f) for x in v.tolist()]
    if isinstance(v, list | tuple):
        return [_plain(x, f) for x in v]
    return v.tolist() if isinstance(v, np.ndarray) else v


def assert_identical(path, reference):
    _, raw, attrs = reference
    assert_same(read_all(path), raw)
    assert read_attrs(path) == attrs


def side_files(folder):
    """What a failed run left besides the survey file and its (harmless) lock."""
    return sorted(p.name for p in folder.iterdir() if p.suffix in (".creating", ".finalizing"))


def fail_writes(monkeypatch, suffix, armed=lambda: True, size=None):
    """Make writes to files ending in ``suffix`` (only those of ``size`` bytes, if given) fail as
    a filling disk does: the first one short (half written), then ENOSPC."""
    real = store._pwrite
    calls = []

    def pwrite(fd, data, offset):
        hit = size is None or len(data) == size
        if not (os.readlink(f"/proc/self/fd/{fd}").endswith(suffix) and armed() and hit):
            return real(fd, data, offset)
        calls.append(offset)
        if len(calls) == 1 and len(data) > 1:
            return real(fd, memoryview(data)[: len(data) // 2], offset)
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(store, "_pwrite", pwrite)
    return calls


def test_a_full_disk_while_creating_leaves_nothing_and_a_rerun_gives_the_full_result(
    spec_file, reference, tmp_path, monkeypatch
):
    out = tmp_path / "s.h5"
    spec = SurveySpec.from_toml(spec_file)
    fail_writes(monkeypatch, ".creating")
    computed = []
    with pytest.raises(SurveyWriteError) as info:
        run_survey(spec, out, progress=False, on_chunk=computed.append)
    e = info.value
    assert (e.stage, e.errno, e.resumable, e.chunks_safe) == ("create", errno.ENOSPC, False, 0)
    assert str(out) in str(e) and "No space left on device" in str(e)
    assert computed == [] and not out.exists() and side_files(tmp_path) == []
    monkeypatch.undo()  # space freed
    run_survey(spec, out, progress=False)
    assert_identical(out, reference)


@pytest.mark.parametrize("where", ["chunk data", "completion flag"])
def test_a_full_disk_while_writing_a_chunk_keeps_the_chunks_before_it_and_resume_completes(
    where, spec_file, reference, tmp_path, monkeypatch
):
    out = tmp_path / "s.h5"
    spec = SurveySpec.from_toml(spec_file)
    state = {"after_chunk_1": False}
    # "chunk data": the first write of chunk 2's rows fails; "completion flag": its rows are
    # written, the write of its 1-byte completion flag fails, so it must not count as saved.
    calls = fail_writes(monkeypatch, out.name, armed=lambda: state["after_chunk_1"],
                        size=1 if where == "completion flag" else None)  # fmt: skip

    def tick(k):
        state["after_chunk_1"] |= k == 1

    with pytest.raises(SurveyWriteError) as info:
        run_survey(spec, out, progress=False, on_chunk=tick)
    e = info.value
    assert calls, "the fault was never reached"
    assert (e.stage, e.chunk, e.chunks_safe, e.resumable) == ("write", 2, 2, True)
    assert "2 of 4 chunks are computed and saved" in str(e)
    assert side_files(tmp_path) == []
    monkeypatch.undo()
    with h5py.File(out, "r") as f:  # the file opens and says what it holds
        assert f.attrs["stage"] == "running" and f["chunks/complete"][()].tolist() == [1, 1, 0, 0]
    run_survey(spec, out, resume=True, progress=False)
    assert_identical(out, reference)


def _fail_finalize(spec, out, monkeypatch):
    fail_writes(monkeypatch, ".finalizing")
    with pytest.raises(SurveyWriteError) as info:
        run_survey(spec, out, progress=False)
    monkeypatch.undo()
    return info.value


def test_a_full_disk_while_finalizing_keeps_every_chunk_and_resume_only_compresses(
    spec_file, reference, tmp_path, monkeypatch
):
    out = tmp_path / "s.h5"
    spec = SurveySpec.from_toml(spec_file)
    e = _fail_finalize(spec, out, monkeypatch)
    assert (e.stage, e.chunks_safe, e.n_chunks, e.errno) == ("finalize", N_CHUNKS, N_CHUNKS, errno.ENOSPC)
    assert "all 4 chunks are computed and saved" in str(e)
    assert side_files(tmp_path) == []
    with h5py.File(out, "r") as f:
        assert f.attrs["stage"] == "running" and f["chunks/complete"][()].all()
    computed = []
    run_survey(spec, out, resume=True, progress=False, on_chunk=computed.append)
    assert computed == []  # nothing recomputed
    assert_identical(out, reference)


def test_the_space_estimate_bounds_the_staged_and_the_final_file(spec_file, reference, tmp_path, monkeypatch):
    spec = SurveySpec.from_toml(spec_file)
    out = tmp_path / "s.h5"
    _fail_finalize(spec, out, monkeypatch)  # leaves the staged file
    staged = staged_bytes(spec, spec.model_info)
    assert os.path.getsize(out) <= staged
    # this small survey's compressed file is larger than its staged one (chunk indexes): the
    # bound must not assume compression helps
    assert os.path.getsize(out) < os.path.getsize(reference[0]) <= final_bytes(spec, spec.model_info)
    assert space_needed(out, spec, spec.model_info, resume=True) == final_bytes(spec, spec.model_info)
    # resuming a staged file needs only the compressed copy; a fresh run needs the staged file too
    assert space_needed(out, spec, spec.model_info, resume=True) + staged == space_needed(
        out, spec, spec.model_info, resume=False
    )


def test_a_run_that_does_not_fit_is_refused_before_computing_and_force_runs_it(
    spec_file, reference, tmp_path, monkeypatch
):
    spec = SurveySpec.from_toml(spec_file)
    out = tmp_path / "new" / "s.h5"  # its folder does not exist yet: the parent's filesystem counts
    assert space.free_bytes(out.parent) > 0
    seen = []
    monkeypatch.setattr(space, "free_bytes", lambda folder: seen.append(folder) or 1000)
    computed = []
    with pytest.raises(NotEnoughSpace, match=r"needs about .* MB in .*new, 0\.0 MB free") as info:
        run_survey(spec, out, progress=False, on_chunk=computed.append)
    assert info.value.needed == space_needed(out, spec, spec.model_info, resume=False)
    assert computed == [] and not out.exists() and seen
    run_survey(spec, out, progress=False, force=True)
    assert_identical(out, reference)


def test_resume_needs_only_the_space_of_the_compressed_copy(spec_file, reference, tmp_path, monkeypatch):
    spec = SurveySpec.from_toml(spec_file)
    out = tmp_path / "s.h5"
    _fail_finalize(spec, out, monkeypatch)
    just_enough = space_needed(out, spec, spec.model_info, resume=True)
    monkeypatch.setattr(space, "free_bytes", lambda folder: just_enough)
    with pytest.raises(NotEnoughSpace):  # a fresh run into the same place would not fit
        run_survey(spec, tmp_path / "other.h5", progress=False)
    run_survey(spec, out, resume=True, progress=False)
    assert_identical(out, reference)


def test_the_cli_refuses_with_one_line_and_the_io_exit_status(spec_file, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(space, "free_bytes", lambda folder: 60_000)
    out = tmp_path / "s.h5"
    assert main(["survey", str(spec_file), "--out", str(out), "--no-progress"]) == EXIT_IO_ERROR
    err = capsys.readouterr().err.splitlines()
    assert err[-1].startswith("error: the survey needs about ")
    assert err[-1].endswith(", 0.1 MB free; --force runs anyway")
    assert str(tmp_path) in err[-1] and not out.exists()


def test_the_cli_reports_a_write_error_with_what_is_saved_and_the_command_that_continues(
    spec_file, reference, tmp_path, monkeypatch, capsys
):
    out = tmp_path / "s.h5"
    fail_writes(monkeypatch, ".finalizing")
    assert main(["survey", str(spec_file), "--out", str(out), "--no-progress"]) == EXIT_IO_ERROR
    monkeypatch.undo()
    err = capsys.readouterr().err.splitlines()
    assert err[-3] == f"error: cannot write the compressed copy of {out}: No space left on device (ENOSPC)"
    assert err[-2] == f"all 4 chunks are computed and saved in {out}; free space, then continue with:"
    cmd = shlex.split(err[-1])
    assert cmd[cmd.index("jaxmoto") + 1 :] == ["survey", str(spec_file), "--out", str(out), "--resume"]
    assert main(cmd[cmd.index("jaxmoto") + 1 :]) == 0
    assert_identical(out, reference)


# -- a real write failure, in a fresh process -------------------------------------------------

LIMITED = """
import os, resource, signal, sys
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # ignored across exec: write() fails with EFBIG instead
limit = int(sys.argv[1])
resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))
os.execv(sys.executable, [sys.executable, "-m", "jaxmoto", *sys.argv[2:]])
"""


def _run(cmd, *, cache=True):
    """``cmd`` in a fresh process; with ``cache`` it shares the session's compilation cache, as a
    user's rerun would: the reference run (this worker) has written its kernel there (conftest),
    so a rerun that computes chunks loads it instead of compiling it again."""
    env = dict(os.environ) if cache else {**os.environ, "JAXMOTO_CACHE_DIR": "off"}
    return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)


def _cli(args, limit):
    return _run([sys.executable, "-c", LIMITED, str(limit), *args], cache=False)  # no cache files under the limit


def _check_clean_failure(proc, out):
    assert proc.returncode == EXIT_IO_ERROR, proc.stderr
    assert "Traceback" not in proc.stderr and "Exception ignored" not in proc.stderr
    errors = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and str(out) in errors[0] and "File too large (EFBIG)" in errors[0]
    assert side_files(out.parent) == []
    return shlex.split(proc.stderr.splitlines()[-1])  # the command it says to run


# Slow tier: a fresh process that computes every chunk (it loads the kernel from the session's
# cache, unless JAXMOTO_TEST_CACHE_WRITES=0); the fast tier keeps the real failure at finalize,
# whose rerun only compresses.
@pytest.mark.slow
def test_a_real_write_failure_at_creation_exits_cleanly_and_the_printed_command_completes(
    spec_file, reference, tmp_path
):
    out = tmp_path / "s.h5"
    spec = SurveySpec.from_toml(spec_file)
    proc = _cli(["survey", str(spec_file), "--out", str(out), "--no-progress", "--force"],
                limit=staged_bytes(spec, spec.model_info) // 4)  # fmt: skip
    cmd = _check_clean_failure(proc, out)
    assert "nothing was computed" in proc.stderr and not out.exists()
    rerun = _run(cmd)
    assert rerun.returncode == 0, rerun.stderr
    assert_identical(out, reference)


def test_a_real_write_failure_at_finalize_exits_cleanly_and_the_printed_command_completes(
    spec_file, reference, tmp_path, monkeypatch
):
    out = tmp_path / "s.h5"
    _fail_finalize(SurveySpec.from_toml(spec_file), out, monkeypatch)  # the staged file, every chunk done
    proc = _cli(["survey", str(spec_file), "--out", str(out), "--resume", "--no-progress"], limit=4096)
    cmd = _check_clean_failure(proc, out)
    assert "cannot write the compressed copy" in proc.stderr and "all 4 chunks" in proc.stderr
    assert cmd[-1] == "--resume"
    with h5py.File(out, "r") as f:  # still the readable staged file
        assert json.loads(f.attrs["survey"])["name"] == "full" and f.attrs["stage"] == "running"
    rerun = _run(cmd)
    assert rerun.returncode == 0, rerun.stderr
    assert_identical(out, reference)
