"""HDF5 store: schema, crash safety (SIGKILL at random moments), resume, writer lock, Ctrl-C."""

import json
import os
import random
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest
from survey_files import assert_same, read_all

from jaxmoto.executors import LocalExecutor
from jaxmoto.outputs.hdf5 import SurveyFileLocked, writer_lock
from jaxmoto.outputs.reader import open_survey
from jaxmoto.outputs.schema import layout
from jaxmoto.outputs.storage import compressed
from jaxmoto.survey.run import SurveyInterrupted, run_survey
from jaxmoto.survey.spec import SurveySpec

DRIVER = """
import json, sys
import jaxmoto
jaxmoto.configure_jax()
from jaxmoto.survey.run import SurveyInterrupted, run_survey
from jaxmoto.survey.spec import SurveySpec
spec = SurveySpec.from_dict(json.loads(sys.argv[1]))
def tick(k):
    print("chunk", k, flush=True)
print("start", flush=True)
try:
    run_survey(spec, sys.argv[2], resume=sys.argv[3] == "resume", progress=False, on_chunk=tick)
except KeyboardInterrupt as exc:  # SurveyInterrupted: every computed chunk is written
    print(exc, flush=True)
    sys.exit(exc.exit_status)
print("done", flush=True)
"""


@pytest.fixture(scope="module")
def spec_dict(sobol_survey):
    """The Sobol survey (conftest): gains too, so the crash tests cover the gain datasets as well."""
    return sobol_survey()


@pytest.fixture(scope="module")
def reference(spec_dict, tmp_path_factory):
    path = tmp_path_factory.mktemp("ref") / "ref.h5"
    run_survey(SurveySpec.from_dict(spec_dict), path, progress=False)
    return path, read_all(path)


def test_schema_has_every_documented_dataset_with_units_and_codes(spec_dict, reference):
    path, _ = reference
    spec = SurveySpec.from_dict(spec_dict)
    with h5py.File(path, "r") as f:
        assert f.attrs["stage"] == "complete" and f.attrs["schema_version"] == 6
        assert json.loads(f.attrs["survey"]) == spec.to_dict()
        for key in ("jaxmoto_version", "created", "finished", "model", "parameter_names", "n_chunks"):
            assert key in f.attrs
        for d in layout(spec, spec.model_info):
            ds = f[d.path]
            assert ds.shape == d.shape and ds.dtype == np.dtype(d.dtype), d.path
            assert ds.attrs["units"] and ds.attrs["meaning"]
            # one HDF5 chunk per survey chunk; deflate on all but the per-point floats
            assert ds.chunks == (min(spec.chunk, d.shape[0]), *d.shape[1:]), d.path
            assert ds.compression == ("gzip" if compressed(d) else None), d.path
            if d.codes is not None:
                assert {int(k) for k in json.loads(ds.attrs["codes"])} >= set(np.unique(ds[()]).tolist())
        # The contract's minimum layout.
        for name in (
            "designs/t",
            "designs/eps",
            "designs/m1",
            "designs/valid",
            "designs/strategy_case",
            "designs/critical_speed/fixed",
            "designs/critical_speed/free_divergence",
            "designs/critical_speed/free_oscillatory",
            "designs/stable_width/fixed",
            "designs/stable_width/free",
            "points/speed",
            "points/class/fixed",
            "points/class/free",
            "points/max_real/fixed",
            "points/eigenvalues/free",
            "chunks/complete",
        ):
            assert name in f, name
        assert f["points/eigenvalues/free"].dtype == np.complex128
        assert f["points/class/free"].dtype == np.int8
        assert json.loads(f["points/class/free"].attrs["codes"])["2"] == "oscillatory"
        assert np.all(f["chunks/complete"][()] == 1)


def test_every_dataset_of_the_file_has_the_shape_and_type_the_layout_declares(reference):
    # The documented layout is what other people's code is written against: docs/file-format.md's
    # tables are generated from schema.layout (tests/test_docs.py keeps them equal); here the file
    # written is held to that layout.
    path, _ = reference
    spec = SurveySpec.from_dict(json.loads(open_survey(path).attrs["survey"]))
    declared = layout(spec, spec.model_info)
    assert len(declared) >= 8
    with h5py.File(path, "r") as f:
        for d in declared:
            assert f[d.path].shape == d.shape and f[d.path].dtype == np.dtype(d.dtype), d.path


def test_open_survey_returns_arrays_and_an_xarray_datatree(reference):
    path, raw = reference
    r = open_survey(path)
    np.testing.assert_array_equal(r.points["class"]["free"], raw["points/class/free"])
    assert r.complete.all() and r.survey["name"] == "crash"
    with open_survey(path, xarray=True) as tree:
        assert tree["points/class/free"].dims == ("design", "speed")
        assert tree["points/class"].sizes == {"design": 30, "speed": 8}
        np.testing.assert_array_equal(tree["points/class/free"].values, raw["points/class/free"])
    assert r.to_xarray()["points/class/free"].dims == ("design", "speed")


def test_a_second_writer_gets_a_clear_error(spec_dict, tmp_path):
    path = tmp_path / "s.h5"
    with writer_lock(path), pytest.raises(SurveyFileLocked, match=rf"another process \(pid {os.getpid()}\)"):
        run_survey(SurveySpec.from_dict(spec_dict), path, progress=False)
    assert not path.exists()


def test_existing_file_needs_resume_or_overwrite(spec_dict, reference, tmp_path):
    path, _ = reference
    with pytest.raises(FileExistsError, match="--resume"):
        run_survey(SurveySpec.from_dict(spec_dict), path, progress=False)


def test_resume_refuses_a_different_survey_definition(spec_dict, reference):
    path, _ = reference
    other = SurveySpec.from_dict({**spec_dict, "sampling": {"method": "sobol", "count": 30, "seed": 6}})
    with pytest.raises(ValueError, match="different survey definition"):
        run_survey(other, path, resume=True, progress=False)


def test_resume_refuses_a_running_file_of_another_schema_version(spec_dict, reference, tmp_path):
    # A run left unfinished by an older jaxmoto (schema 4 had no stable_width datasets) cannot be
    # completed by this one: one clear line instead of a KeyError on the first missing dataset.
    path, _ = reference
    old = tmp_path / "old.h5"
    old.write_bytes(path.read_bytes())
    with h5py.File(old, "r+") as f:
        f.attrs["stage"], f.attrs["schema_version"], f.attrs["jaxmoto_version"] = "running", 4, "0.0.old"
    with pytest.raises(ValueError, match=r"started by jaxmoto 0\.0\.old \(file schema 4\).*--overwrite"):
        run_survey(SurveySpec.from_dict(spec_dict), old, resume=True, progress=False)


def test_resuming_a_complete_file_changes_nothing(spec_dict, reference, tmp_path):
    path, raw = reference
    copy = tmp_path / "copy.h5"
    copy.write_bytes(path.read_bytes())
    run_survey(SurveySpec.from_dict(spec_dict), copy, resume=True, progress=False)
    assert_same(read_all(copy), raw)


def _spawn(spec_dict, path, mode="new"):
    return subprocess.Popen([sys.executable, "-c", DRIVER, json.dumps(spec_dict), str(path), mode],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip


def _kill_after(proc, after_chunk, delay):
    """SIGKILL ``delay`` s after the driver reports chunk ``after_chunk`` (-1: after "start")."""
    want = "start" if after_chunk < 0 else f"chunk {after_chunk}"
    for line in proc.stdout:
        if line.strip() == want:
            break
    time.sleep(delay)
    proc.send_signal(signal.SIGKILL)
    proc.wait()


def _check_partial(path, raw):
    if not path.exists():  # killed before the layout existed: nothing was lost
        return 0
    got = read_all(path)  # the file opens
    done = np.flatnonzero(got["chunks/complete"] == 1)
    for k in done:
        rows = slice(3 * k, 3 * k + 3)
        for name, ref in raw.items():
            if name.startswith(("designs/", "points/")) and name != "points/speed":
                assert np.array_equal(got[name][rows], ref[rows], equal_nan=ref.dtype.kind in "fc"), (k, name)
    return len(done)


# Each seed kills a fresh process at another moment; one is the fast tier's check, the other two
# (each a process start with JAX import and kernel load) run in the slow tier.
@pytest.mark.parametrize("seed", [0, pytest.param(1, marks=pytest.mark.slow), pytest.param(2, marks=pytest.mark.slow)])
def test_sigkill_at_a_random_moment_leaves_a_readable_file_and_resume_gives_the_same_result(
    spec_dict, seed, reference, tmp_path
):
    _, raw = reference
    rng = random.Random(seed)
    path = tmp_path / "killed.h5"
    proc = _spawn(spec_dict, path)
    # Anywhere from compilation to the final rewrite: after a random chunk, a random delay
    # shorter than a chunk (~10 ms here) or, for the last one, into the finalisation.
    _kill_after(proc, rng.choice([-1, 0, 3, 6, 9]), rng.uniform(0.0, 0.03))
    _check_partial(path, raw)
    run_survey(SurveySpec.from_dict(spec_dict), path, resume=True, progress=False)
    assert_same(read_all(path), raw)


@pytest.mark.slow
def test_many_random_sigkills_never_corrupt_the_file(spec_dict, reference, tmp_path):
    """Stress version (the slow tier): repeated SIGKILLs of the same run, then resume."""
    _, raw = reference
    path = tmp_path / "stress.h5"
    rng = random.Random(42)
    for i in range(int(os.environ.get("JAXMOTO_KILLS", "12"))):
        proc = _spawn(spec_dict, path, "resume" if path.exists() else "new")
        done = int(h5py.File(path, "r")["chunks/complete"][()].sum()) if path.exists() else 0
        # after "start" (compiling/creating) or after a random chunk still to come, plus a
        # random fraction of a chunk (or of the final rewrite)
        k = rng.choice([-1, *range(done, 10)])
        _kill_after(proc, k, rng.uniform(0.0, 0.02))
        _check_partial(path, raw)
        if path.exists() and h5py.File(path, "r").attrs["stage"] == "complete":
            break
        del i
    run_survey(SurveySpec.from_dict(spec_dict), path, resume=True, progress=False)
    assert_same(read_all(path), raw)


@pytest.mark.slow  # a fresh process; the fast tier has Ctrl-C in a pool run here and in test_interrupt
def test_ctrl_c_stops_after_the_current_chunk_and_resume_completes(spec_dict, reference, tmp_path):
    _, raw = reference
    path = tmp_path / "int.h5"
    proc = _spawn(spec_dict, path)
    for line in proc.stdout:
        if line.strip() == "chunk 1":
            break
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "interrupted by SIGINT" in out
    with h5py.File(path, "r") as f:
        assert f.attrs["stage"] == "running"
        assert 2 <= f["chunks/complete"][()].sum() < 10
    run_survey(SurveySpec.from_dict(spec_dict), path, resume=True, progress=False)
    assert_same(read_all(path), raw)


def test_ctrl_c_in_a_pool_run_writes_every_chunk_already_in_flight(spec_dict, reference, tmp_path):
    _, raw = reference
    path = tmp_path / "pool.h5"

    sent = []

    def interrupt(k):
        if not sent:  # once: a second Ctrl-C stops without waiting for the chunks in flight (issue 21)
            sent.append(k)
            os.kill(os.getpid(), signal.SIGINT)  # what Ctrl-C does; run_survey's handler sets its stop flag

    # 2 workers keep 2 x 2 chunks in flight; after the interrupt none is submitted, all 4 are written.
    with pytest.raises(SurveyInterrupted, match="6 of 10 chunks left"):
        run_survey(
            SurveySpec.from_dict(spec_dict), path, executor=LocalExecutor(workers=2), progress=False, on_chunk=interrupt
        )
    with h5py.File(path, "r") as f:
        assert f["chunks/complete"][()].sum() == 4
    run_survey(SurveySpec.from_dict(spec_dict), path, resume=True, progress=False)
    assert_same(read_all(path), raw)


def test_a_survey_into_a_folder_that_does_not_exist_yet_creates_it(spec_dict, tmp_path):
    path = tmp_path / "results" / "new" / "survey.h5"  # as the CLI's default results/<name>/<name>.h5
    run_survey(SurveySpec.from_dict(spec_dict), path, progress=False)
    assert open_survey(path).complete.all()
