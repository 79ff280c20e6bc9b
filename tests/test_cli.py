"""The command line as a new user meets it: exit statuses, messages, inspect of partial files,
the stored base design and invalid-design counts."""

import json
import signal
import subprocess
import sys

import h5py
import numpy as np
import pytest

import jaxmoto
from jaxmoto.cli import main
from jaxmoto.outputs.reader import open_survey
from jaxmoto.outputs.summary import summarise
from jaxmoto.survey import kernel
from jaxmoto.survey.run import SurveyInterrupted, run_survey
from jaxmoto.survey.spec import SurveySpec

# Wraps collect_chunk so that the test knows when chunk 0 is computed (chunk 1 is then in flight)
# and waits there for a line on stdin, which the test sends after its signal; then runs the real CLI.
DRIVER = """
import sys
import jaxmoto.survey.kernel as s
real = s.collect_chunk
def announced(chunk):
    out = real(chunk)
    print("chunk", chunk.k, flush=True)
    if chunk.k == 0:
        sys.stdin.readline()
    return out
s.collect_chunk = announced
from jaxmoto.cli import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.fixture(scope="module")
def spec_file(tmp_path_factory, cli_spec_toml):
    path = tmp_path_factory.mktemp("spec") / "cli.toml"
    path.write_text(cli_spec_toml)
    return path


@pytest.fixture(scope="module")
def finished(spec_file, tmp_path_factory):
    """An uninterrupted CLI run: (path, exit status, stderr)."""
    out = tmp_path_factory.mktemp("done") / "cli.h5"
    proc = subprocess.run([sys.executable, "-m", "jaxmoto", "survey", str(spec_file), "--out", str(out),
                           "--no-progress"], capture_output=True, text=True, timeout=300)  # fmt: skip
    return out, proc.returncode, proc.stderr


def read_all(path):
    with h5py.File(path, "r") as f:
        out = {}
        f.visititems(lambda name, obj: out.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
        return out


# SIGINT in the slow tier: the fast tier has SIGTERM here, and Ctrl-C (SIGINT) in test_interrupt and
# test_store; each case is a fresh CLI process that compiles or loads the kernel.
@pytest.mark.parametrize(("sig", "status"), [pytest.param(signal.SIGINT, 130, marks=pytest.mark.slow),
                                             (signal.SIGTERM, 143)])  # fmt: skip
def test_a_signal_stops_the_cli_with_the_shell_status_and_the_file_resumes_identically(
    sig, status, spec_file, finished, tmp_path
):
    out = tmp_path / "int.h5"
    proc = subprocess.Popen([sys.executable, "-c", DRIVER, "survey", str(spec_file), "--out", str(out),
                             "--no-progress"], stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)  # fmt: skip
    for line in proc.stdout:
        if line.strip() == "chunk 0":
            break
    proc.send_signal(sig)  # while the CLI waits with chunk 0 computed and chunk 1 in flight
    stdout, stderr = proc.communicate("go\n", timeout=120)
    assert proc.returncode == status, stderr
    assert "interrupted" not in stdout  # the message is for the user, on stderr
    assert f"interrupted by {signal.Signals(sig).name}" in stderr
    assert f"--out {out} --resume" in stderr
    with h5py.File(out, "r") as f:
        assert f.attrs["stage"] == "running"
        assert f["chunks/complete"][()].tolist() == [1, 1, 0, 0]  # chunk 0 and the one in flight
    assert main(["survey", str(spec_file), "--out", str(out), "--resume", "--no-progress"]) == 0
    want, got = read_all(finished[0]), read_all(out)
    assert set(want) == set(got)
    for k in set(want) - {"chunks/seconds"}:
        assert np.array_equal(want[k], got[k], equal_nan=want[k].dtype.kind in "fc"), k


@pytest.fixture(scope="module")
def interrupted(spec_file, tmp_path_factory):
    """A file with exactly one of its four chunks computed (Ctrl-C while the first is computed,
    before the next is dispatched)."""
    path = tmp_path_factory.mktemp("partial") / "partial.h5"
    spec = SurveySpec.from_toml(spec_file)
    real = kernel.dispatch_chunk

    def ctrl_c_after_the_first(spec, k):
        chunk = real(spec, k)
        signal.raise_signal(signal.SIGINT)
        return chunk

    with pytest.MonkeyPatch.context() as mp, pytest.raises(SurveyInterrupted) as info:
        mp.setattr(kernel, "dispatch_chunk", ctrl_c_after_the_first)
        run_survey(spec, path, progress=False)
    assert (info.value.chunks_left, info.value.n_chunks, info.value.exit_status) == (3, 4, 130)
    return path


def test_a_failed_dispatch_still_writes_the_chunk_in_flight_before_the_error(spec_file, tmp_path, monkeypatch):
    real = kernel.dispatch_chunk

    def fails_at_chunk_2(spec, k):
        if k == 2:
            raise MemoryError("no room for chunk 2")
        return real(spec, k)

    monkeypatch.setattr(kernel, "dispatch_chunk", fails_at_chunk_2)
    path = tmp_path / "failed.h5"
    with pytest.raises(MemoryError, match="chunk 2"):
        run_survey(SurveySpec.from_toml(spec_file), path, progress=False)
    with h5py.File(path, "r") as f:
        assert f["chunks/complete"][()].tolist() == [1, 1, 0, 0]  # chunk 1 was in flight: written


def test_ctrl_c_after_a_chunk_is_written_also_writes_the_chunk_in_flight_and_no_more(spec_file, tmp_path):
    # The local executor dispatches chunk k+1 before chunk k is written (writing overlaps
    # computing); a stop hands over the chunk in flight instead of throwing its work away.
    path = tmp_path / "in_flight.h5"
    with pytest.raises(SurveyInterrupted) as info:
        run_survey(SurveySpec.from_toml(spec_file), path, progress=False,
                   on_chunk=lambda k: signal.raise_signal(signal.SIGINT))  # fmt: skip
    assert (info.value.chunks_left, info.value.n_chunks) == (2, 4)
    with h5py.File(path, "r") as f:
        assert f["chunks/complete"][()].tolist() == [True, True, False, False]


def test_inspect_of_an_interrupted_file_counts_uncomputed_designs_as_not_computed(interrupted, finished):
    s = summarise(interrupted)
    assert s["chunks_complete"] == "1/4" and s["computed_designs"] == 3
    # The first chunk (t = 0.05, Ixz = -20, -6.92, -3) has one indefinite inertia tensor.
    assert s["valid_designs"] == 2 and s["invalid_designs"] == {"inertia_not_positive_definite": 1}
    assert s["strategy_cases"]["not computed"] == 9
    assert sum(s["strategy_cases"].values()) == 12 and s["strategy_cases"].get("invalid", 0) == 1
    for name, d in s["critical_speeds"].items():
        assert d["exists"].endswith("/3"), name
    assert s["class_fractions"]["free"]["not computed"] == pytest.approx(0.75)
    whole = summarise(finished[0])
    assert whole["computed_designs"] == 12 and whole["valid_designs"] == 8


def test_inspect_prints_how_to_continue_an_interrupted_file(interrupted, capsys):
    assert main(["inspect", str(interrupted)]) == 0
    text = capsys.readouterr().out
    assert "chunks complete 1/4" in text and "9 designs not computed" in text
    assert f"python -m jaxmoto survey cli.toml --out {interrupted} --resume" in text  # the file's own spec name
    assert "invalid 1 (inertia not positive definite 1)" in text


def test_invalid_designs_are_counted_by_reason_in_the_file_and_at_the_end_of_the_run(finished):
    path, status, stderr = finished
    assert status == 0, stderr
    with h5py.File(path, "r") as f:
        assert json.loads(f.attrs["invalid_designs"]) == {"inertia_not_positive_definite": 4}
    assert "invalid designs: 4 of 12 (inertia not positive definite 4)" in stderr


def test_the_base_design_after_consistent_is_stored_with_its_critical_speeds_and_stable_ranges(tmp_path):
    # Issue 9's numbers: with consistent = ["H", "j", "Z1"] the free-control stable range of the
    # base design is 5.893-8.397 m/s, not Table 1's 5.866-8.148.
    spec = SurveySpec.from_dict({"name": "base", "model": "yeh_chen_1990", "consistent": ["H", "j", "Z1"],
                                 "speeds": {"start": 1.0, "stop": 40.0, "count": 40},
                                 "sampling": {"method": "grid"},
                                 "parameters": {"t": {"values": [0.07, 0.09]}}})  # fmt: skip
    path = run_survey(spec, tmp_path / "base.h5", progress=False)
    r = open_survey(path)
    design = json.loads(r.attrs["base_design"])
    base = json.loads(r.attrs["base_results"])
    p = jaxmoto.yeh_chen.consistent(jaxmoto.weir_125cc(), ("H", "j", "Z1"))
    assert design == pytest.approx({k: float(v) for k, v in p.to_dict().items()}, rel=1e-15)
    (lo, hi), *_ = base["stable_intervals"]["free"]
    assert (lo, hi) == pytest.approx((5.893, 8.397), abs=5e-4)
    # The single-point API brackets on its own 0.05 m/s grid; both refine to far below 1e-9 m/s.
    assert [lo, hi] == pytest.approx(jaxmoto.stable_intervals(p, "free", (1.0, 40.0))[0], abs=1e-9)
    api = jaxmoto.critical_speeds(p, (1.0, 40.0))
    assert base["critical_speed"] == pytest.approx(api, abs=1e-9)
    assert base["strategy_case"] == jaxmoto.yeh_chen.strategy_case(p) == "A"
    assert summarise(path, r)["base"]["stable_intervals"]["free"] == base["stable_intervals"]["free"]


def test_inspect_of_a_missing_or_foreign_file_is_one_clear_line(tmp_path, capsys):
    text = tmp_path / "notes.h5"
    text.write_text("not hdf5")
    foreign = tmp_path / "other.h5"
    with h5py.File(foreign, "w") as f:
        f["x"] = [1.0]
    cases = [(tmp_path / "nope.h5", f"error: no such file: {tmp_path / 'nope.h5'}"), (text, "is not an HDF5 file"),
             (foreign, "is an HDF5 file but not a jaxmoto survey")]  # fmt: skip
    for path, message in cases:
        assert main(["inspect", str(path)]) == 2
        err = capsys.readouterr().err
        assert message in err and "Errno" not in err and len(err.strip().splitlines()) == 1, err


@pytest.mark.parametrize("command", ["survey", "optimize"])
def test_a_missing_spec_file_is_one_line_naming_it(command, tmp_path, capsys):
    missing = tmp_path / "nope.toml"
    assert main([command, str(missing)]) == 2
    err = capsys.readouterr().err
    assert err == f"error: no such file: {missing}\n", err


def test_an_existing_output_names_all_three_ways_out(spec_file, finished, capsys):
    assert main(["survey", str(spec_file), "--out", str(finished[0]), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "--resume" in err and "--overwrite" in err and "another --out" in err


def test_resume_of_a_finished_file_says_it_is_complete_and_how_many_points_it_holds(spec_file, finished, capsys):
    before = read_all(finished[0])
    assert main(["survey", str(spec_file), "--out", str(finished[0]), "--resume", "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert "already complete" in err and "144 points" in err
    after = read_all(finished[0])
    assert all(np.array_equal(before[k], after[k], equal_nan=before[k].dtype.kind in "fc") for k in before)


def test_inspect_of_a_schema_1_file_is_one_line_naming_its_version(finished, tmp_path, capsys):
    old = tmp_path / "v1.h5"
    old.write_bytes(finished[0].read_bytes())
    with h5py.File(old, "r+") as f:
        f.attrs["schema_version"] = 1
    assert main(["inspect", str(old)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{old} has schema version 1;" in err and "reads schema 5 to 6" in err, err


def test_inspect_of_a_truncated_file_says_so_and_names_it(finished, tmp_path, capsys):
    cut = tmp_path / "cut.h5"
    data = finished[0].read_bytes()
    cut.write_bytes(data[: len(data) // 2])  # an interrupted copy
    assert main(["inspect", str(cut)]) == 2
    err = capsys.readouterr().err
    assert err == f"error: {cut} is truncated (cut short, e.g. by an interrupted copy): HDF5 cannot open it\n", err


def test_inspect_into_a_closed_pipe_exits_quietly(finished):
    import os

    read, write = os.pipe()
    os.close(read)  # the reader has gone before anything is written: head -1 after its line
    try:
        proc = subprocess.run([sys.executable, "-m", "jaxmoto", "inspect", str(finished[0])], stdout=write,
                              stderr=subprocess.PIPE, text=True, timeout=120)  # fmt: skip
    finally:
        os.close(write)
    assert proc.returncode == 128 + signal.SIGPIPE and proc.stderr == "", proc.stderr
